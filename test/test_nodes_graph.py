"""The controller nodes over real DDS: sim, parameter and servo each in its own process.

Each graph has a domain id of its own on loopback; the test side is an rclpy node in this
process, in a Context of its own on that domain. Lockstep runs send the goal before the loop
starts (sim and servo first, the goal, then the parameter node), so the goal is active from
tick 0 and two runs are comparable tick by tick.
"""

import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from conftest import next_domain_id
from geometry_msgs.msg import PoseStamped
from graph import ContextNode, Proc, executable
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
import yaml

from puma_osc.core import goals, robot
from puma_osc.core.model import build_model
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.core.status import Status
from puma_osc.experiment.process import Process
from puma_osc.nodes.record import reader_qos
from puma_osc.ros import qos
from puma_osc.ros.osc_msgs import decode_state

pytestmark = pytest.mark.dds

CONFIG = Path(__file__).resolve().parents[1] / 'config'
PAPER = yaml.safe_load((CONFIG / 'experiments' / 'paper.yaml').read_text())
NS = 1_000_000_000
TICK_NS = 10_000_000  # lockstep control period
V_MAX = 0.381  # [m/s], Table 1
PEER_DEPTH = 20_000  # samples the test's readers keep (minutes of a lockstep run)
SETTLE_S = 1.0  # [s] of sim time after the nominal end of a move
WAIT_S = 180.0  # [s] wall, the failsafe of every wait on an event (a loaded machine is slow)
GOAL_DOWN = PAPER['goals'][0]  # 0.30 m straight down from the start pose, pitch pi/2
PLANE_Y = GOAL_DOWN['xyz'][1]
X_START = OperationalSpaceModel(build_model(), 'planar').forward(robot.Q_PAPER_START)
GOAL_UP_FROM_BOTTOM = {'xyz': [X_START[0], PLANE_Y, X_START[1]], 'pitch': float(X_START[2])}


def env_for_graph() -> dict:
    """Environment of one graph: loopback discovery, a domain id of its own."""
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(next_domain_id()),
               PYTHONUNBUFFERED='1')
    return env


def ros_args(params: dict) -> list:
    out = []
    for key, value in params.items():
        out += ['-p', f'{key}:={value}']
    return out


class Peer(ContextNode):
    """The test's node on a graph's domain: goals out; /osc/state, torques, joint states in."""

    def __init__(self, env: dict, name: str, joint_states: bool = True):
        super().__init__(env, name)
        self.records = []  # every /osc/state record, decoded, in arrival order
        self.by_stamp = {}  # stamp_ns -> (first record, raw data bytes, labels)
        self.moves = {}  # goal_seq -> {stamp_ns: first record}
        self.torques = []  # (stamp_ns, receive time [ns, system clock])
        self.q = {}  # joint-state stamp_ns -> (position, velocity), first sample
        self.statuses = {}  # goal stamp_ns -> status dict
        self.goal_pub = self.node.create_publisher(PoseStamped, '/osc/goal', qos.GOAL)
        n = self.node
        # Deep readers: a lockstep graph outruns this Python executor on a busy machine, and a
        # reader of the publishers' depth would drop the oldest samples (KEEP_LAST).
        n.create_subscription(Float64MultiArray, '/osc/state', self._on_state,
                              reader_qos(qos.STATE, PEER_DEPTH))
        n.create_subscription(JointState, '/joint_torques', self._on_torque,
                              reader_qos(qos.JOINT_TORQUES, PEER_DEPTH))
        n.create_subscription(String, '/osc/goal_status', self._on_status, qos.GOAL_STATUS)
        if joint_states:
            n.create_subscription(JointState, '/joint_states', self._on_joint_state,
                                  reader_qos(qos.JOINT_STATES, PEER_DEPTH))

    def _on_state(self, msg):
        r = decode_state(msg)
        self.records.append(r)
        labels = tuple((d.label, d.size, d.stride) for d in msg.layout.dim)
        self.by_stamp.setdefault(r['stamp_ns'], (r, bytes(msg.data), labels))
        self.moves.setdefault(int(r['goal_seq'][0]), {}).setdefault(r['stamp_ns'], r)

    def _on_torque(self, msg, info):
        stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        self.torques.append((stamp, info['received_timestamp']))

    def _on_status(self, msg):
        s = json.loads(msg.data)
        self.statuses[int(s['stamp_ns'])] = s

    def _on_joint_state(self, msg):
        stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        self.q.setdefault(stamp, (np.array(msg.position), np.array(msg.velocity)))

    # -- helpers ----------------------------------------------------------------------------

    @property
    def last(self):
        return self.records[-1] if self.records else None

    def last_stamp(self) -> int:
        return self.records[-1]['stamp_ns'] if self.records else -1

    def latest_q(self):
        return self.q[max(self.q)] if self.q else None

    def send_goal(self, xyz, pitch=None, quaternion=None, frame_id='base_link') -> int:
        """Publish one goal; returns its stamp [ns] (the key of its /osc/goal_status)."""
        msg = PoseStamped()
        msg.header.frame_id = frame_id
        stamp = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, NS)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz)
        quat = quaternion if quaternion is not None else goals.pitch_quaternion(pitch)
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in quat)
        self.goal_pub.publish(msg)
        return stamp

    def goal_status(self, goal: dict, timeout: float = WAIT_S, **kwargs) -> dict:
        stamp = self.send_goal(goal['xyz'], goal.get('pitch'), **kwargs)
        assert self.spin_until(lambda: stamp in self.statuses, timeout), 'no /osc/goal_status'
        return self.statuses[stamp]

    def move(self, seq: int) -> list:
        """The records of accepted goal ``seq``, one per stamp, in stamp order."""
        rows = self.moves.get(seq, {})
        return [rows[k] for k in sorted(rows)]



class Graph:
    """sim, parameter and servo in their own processes, and the test's Peer."""

    def __init__(self, name: str, log_dir: Path, mode: str, sim=None, servo=None,
                 parameter=None, joint_states=True):
        self.env = env_for_graph()
        self.log_dir = log_dir
        self.mode = mode
        self.procs = {}
        lock = mode == 'lockstep'
        self.sim_params = {'held_joints': '[1,4,6]',
                           **({'clock_mode': 'lockstep'} if lock else {}), **(sim or {})}
        self.servo_params = {**({'clock_mode': 'lockstep'} if lock else {}), **(servo or {})}
        self.parameter_params = {**({'clock_mode': 'lockstep'} if lock else {}),
                                 **(parameter or {})}
        self.peer = Peer(self.env, f'{name}_peer', joint_states=joint_states)

    def start(self, node: str, name: str = None, argv=None) -> Proc:
        """Start ``node`` (sim, parameter, servo) with the graph's parameters; ``argv``, if
        given, runs instead of the node's executable (with the same ROS arguments)."""
        name = name or node
        if node == 'sim':
            args = ['sim', '--ros-args'] + ros_args(self.sim_params)
        else:
            params = self.servo_params if node == 'servo' else self.parameter_params
            args = [node, '--ros-args', '--params-file', str(CONFIG / f'{node}.yaml')] \
                + ros_args(params)
        if argv is not None:
            proc = Process(name, list(argv) + args[1:], self.env, self.log_dir)
        else:
            proc = Proc(name, args, self.env, self.log_dir)
        self.procs[name] = proc
        return proc

    def logs(self) -> str:
        return '\n'.join(f'--- {n} ---\n{p.log()[-3000:]}' for n, p in self.procs.items())

    def preset_goal(self, goal: dict) -> dict:
        """Lockstep: with sim and servo up and the parameter node not yet, have the servo
        accept ``goal`` before its first tick (it knows q from tick 0, which it cannot answer
        yet); returns the accepted status."""
        peer = self.peer
        assert peer.spin_until(lambda: peer.goal_pub.get_subscription_count() > 0
                               and peer.node.count_publishers('/osc/goal_status') > 0, WAIT_S), \
            self.logs()
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:
            stamp = peer.send_goal(goal['xyz'], goal['pitch'])
            peer.spin_until(lambda s=stamp: s in peer.statuses, 5.0)
            status = peer.statuses.get(stamp)
            if status is not None and status['accepted']:
                return status
            assert status is None or 'no joint state' in status['reason'], status
            peer.spin_for(0.2)
        raise AssertionError(f'goal not accepted before the first tick\n{self.logs()}')

    def stop(self):
        codes = {n: p.stop(signal.SIGINT) for n, p in self.procs.items()}
        self.peer.close()
        return codes


def start_lockstep_move(name, log_dir, goal, sim=None, servo=None, parameter_argv=None) -> Graph:
    """A lockstep graph whose servo has ``goal`` from tick 0."""
    g = Graph(name, log_dir, 'lockstep', sim=sim, servo=servo)
    try:
        g.start('sim')
        g.start('servo')
        g.preset_goal(goal)
        g.start('parameter', argv=parameter_argv)
    except BaseException:
        g.stop()
        raise
    return g


def ticks_for_move(distance: float) -> int:
    return int(math.ceil((distance / V_MAX + SETTLE_S) * NS / TICK_NS))


def move_figures(records, x_goal=None) -> dict:
    """Straightness, cruise speed and final error of one move's records (planar x)."""
    x = np.array([r['x'] for r in records])
    xdot = np.array([r['xdot'] for r in records])
    nu = np.array([r['nu'][0] for r in records])
    x_goal = np.array(records[-1]['x_goal'] if x_goal is None else x_goal)
    start, end = x[0, :2], x_goal[:2]
    direction = (end - start) / np.linalg.norm(end - start)
    normal = np.array([-direction[1], direction[0]])
    deviation = np.abs((x[:, :2] - start) @ normal)
    speed = np.linalg.norm(xdot[:, :2], axis=1)
    cruise = speed[nu < 1.0]
    tilde = np.array(records[-1]['x_tilde'])
    return {'distance': float(np.linalg.norm(end - start)),
            'max_deviation_mm': float(deviation.max() * 1e3),
            'cruise_median': float(np.median(cruise)) if cruise.size else float('nan'),
            'cruise_ticks': int(cruise.size), 'peak_speed': float(speed.max()),
            'final_error_mm': float(np.linalg.norm(tilde[:2]) * 1e3),
            'final_theta_error': float(abs(tilde[2])),
            'duration_s': (records[-1]['stamp_ns'] - records[0]['stamp_ns']) / NS}


def assert_straight_at_v_max_arriving(fig: dict, distance: float = 0.30):
    assert fig['distance'] == pytest.approx(distance, abs=2e-3), fig
    assert fig['max_deviation_mm'] < 0.5, fig
    assert abs(fig['cruise_median'] - V_MAX) <= 0.03 * V_MAX, fig
    assert fig['final_error_mm'] < 0.1, fig
    assert fig['final_theta_error'] < 1e-3, fig


# -- lockstep: the paper move, determinism, bad goals, the move up --------------------------


@pytest.fixture(scope='class')
def paper_run(tmp_path_factory):
    """Lockstep graph with the paper goal from tick 0, run until 1 s after the move's end."""
    g = start_lockstep_move('paper', tmp_path_factory.mktemp('paper'), GOAL_DOWN)
    n = ticks_for_move(0.30)
    if not g.peer.spin_until(lambda: g.peer.last_stamp() >= n * TICK_NS, WAIT_S):
        logs = g.logs()
        g.stop()
        raise AssertionError(f'the paper move did not run its {n} ticks\n{logs}')
    g.compared_ticks = n
    yield g
    codes = g.stop()
    assert codes == {'sim': 0, 'servo': 0, 'parameter': 0}, g.logs()


BAD_GOALS = {
    'non-finite': ({'xyz': [float('nan'), PLANE_Y, 0.6], 'pitch': math.pi / 2}, {},
                   'finite'),
    'off the plane by 2 mm': ({'xyz': [0.67, PLANE_Y + 0.002, 0.6], 'pitch': math.pi / 2}, {},
                              'off the plane'),
    'orientation out of the plane': (
        {'xyz': [0.67, PLANE_Y, 0.6]},
        {'quaternion': goals.matrix_to_quaternion(
            np.array([[1.0, 0, 0], [0, math.cos(0.1), -math.sin(0.1)],
                      [0, math.sin(0.1), math.cos(0.1)]]) @ goals.quaternion_to_matrix(
                *goals.pitch_quaternion(math.pi / 2)))}, 'rotation about the base y'),
    'unreachable, 2 m away': ({'xyz': [2.67, PLANE_Y, 0.6], 'pitch': math.pi / 2}, {},
                              'reachable workspace'),
    'outside the joint limits': ({'xyz': None, 'pitch': math.pi / 2 - 1.6}, {},
                                 'would leave its limits'),
    'frame_id other than base_link': ({'xyz': None, 'pitch': math.pi / 2},
                                      {'frame_id': 'world'}, 'frame_id'),
}


class TestPaperMove:
    """The paper move and what follows it on one lockstep graph (torn down after the
    class, so that it does not load the machine under the tests after it)."""

    def test_lockstep_paper_move_is_straight_at_v_max_and_arrives(self, paper_run):
        """Lockstep, 0.30 m down: deviation < 0.5 mm, cruise within 3 % of V_max,
        error < 0.1 mm."""
        records = paper_run.peer.move(1)
        assert [r['stamp_ns'] for r in records[:3]] == [0, TICK_NS, 2 * TICK_NS]  # goal at tick 0
        assert all(int(r['status'][0]) == Status.TRACKING for r in records), paper_run.logs()
        np.testing.assert_allclose(records[0]['x'], X_START, rtol=0, atol=1e-9)
        fig = move_figures(records)
        print('paper move (down):', fig)
        assert_straight_at_v_max_arriving(fig)
        goal = GOAL_DOWN['xyz']
        np.testing.assert_allclose(records[-1]['x_goal'], [goal[0], goal[2], GOAL_DOWN['pitch']],
                                   rtol=0, atol=1e-9)

    def test_two_lockstep_runs_give_identical_state_streams(self, paper_run, tmp_path_factory):
        """Lockstep: a second run of the paper move gives the same /osc/state, bit for bit."""
        g = start_lockstep_move('paper_again', tmp_path_factory.mktemp('paper_again'), GOAL_DOWN)
        n = paper_run.compared_ticks
        try:
            assert g.peer.spin_until(lambda: g.peer.last_stamp() >= n * TICK_NS, WAIT_S), g.logs()
        finally:
            codes = g.stop()
        assert codes == {'sim': 0, 'servo': 0, 'parameter': 0}, g.logs()
        stamps = [k * TICK_NS for k in range(n + 1)]
        first, second = paper_run.peer.by_stamp, g.peer.by_stamp
        lost = {run: [s // TICK_NS for s in stamps if s not in seen]
                for run, seen in (('first', first), ('second', second))}
        assert lost == {'first': [], 'second': []}, f'ticks not received: {lost}'
        differing = [s // TICK_NS for s in stamps if first[s][1:] != second[s][1:]]
        assert differing == [], f'{len(differing)} ticks differ, first {differing[:5]}'
        for log in (paper_run.procs['sim'].log(), g.procs['sim'].log()):
            assert 'no answer to tick' not in log  # the sim never advanced without an answer

    def test_every_bad_goal_is_rejected_and_nothing_moves(self, paper_run):
        """Bad goals get accepted=false with a reason; joints and x_goal stay as they were."""
        peer = paper_run.peer
        before = peer.last
        q_before = peer.latest_q()[0]
        here = [before['x'][0], PLANE_Y, before['x'][1]]
        for what, (goal, extra, reason) in BAD_GOALS.items():
            goal = dict(goal, xyz=goal['xyz'] or here)
            status = peer.goal_status(goal, **extra)
            assert status['accepted'] is False, (what, status)
            assert reason in status['reason'], (what, status)
            assert status['goal'] is None and status['goal_seq'] == 1, (what, status)
        # 1 s of sim time after the last answer: a goal taken by mistake would show
        assert peer.spin_until(lambda: peer.last_stamp() > before['stamp_ns'] + 100 * TICK_NS,
                               120.0), paper_run.logs()
        later = [r for r in peer.records if r['stamp_ns'] > before['stamp_ns']]
        assert all(np.array_equal(r['x_goal'], before['x_goal']) for r in later)
        assert all(int(r['goal_seq'][0]) == 1 for r in later)
        q_after = peer.latest_q()[0]
        assert np.max(np.abs(q_after - q_before)) < 1e-6, q_after - q_before
        log = paper_run.procs['servo'].log()
        assert log.count('goal rejected') >= len(BAD_GOALS)

    def test_lockstep_move_straight_up_is_straight_at_v_max_and_arrives(self, paper_run):
        """Lockstep, 0.30 m straight up (back to the start pose): straight, at V_max, arriving."""
        peer = paper_run.peer
        status = peer.goal_status(GOAL_UP_FROM_BOTTOM)
        assert status['accepted'], status
        seq = status['goal_seq']
        n = ticks_for_move(0.30)
        assert peer.spin_until(lambda: len(peer.moves.get(seq, ())) > n, WAIT_S), paper_run.logs()
        records = peer.move(seq)
        assert all(int(r['status'][0]) == Status.TRACKING for r in records)
        fig = move_figures(records)
        print('move up:', fig)
        assert_straight_at_v_max_arriving(fig)


# -- lockstep: the parameter node killed mid-move and restarted ----------------------------


KILL_AT_NS = 400_000_000
"""[ns] sim time at which the parameter node kills itself: 0.14 m into the 0.30 m move of the
committed lockstep run (results/paper-lockstep)."""
DYING_PARAMETER = f'''
import os, signal, sys
from puma_osc.nodes.parameter import ParameterNode
from puma_osc.ros.node import run

class DyingParameterNode(ParameterNode):
    """The parameter node, SIGKILLed by itself when a joint state of sim time >= KILL_AT_NS
    arrives, before it answers it."""

    def _act(self, what, sample):
        if sample[0] >= {KILL_AT_NS}:
            os.kill(os.getpid(), signal.SIGKILL)
        super()._act(what, sample)

sys.exit(run(DyingParameterNode, sys.argv))
'''


def test_parameter_killed_mid_move_holds_and_restarted_resumes_to_the_goal(tmp_path):
    """Parameter SIGKILLed mid-move: hold, no torques, brakes keep q; restarted: resumes and
    arrives. The kill is an event of the loop, not of the test's clock: the node kills itself
    on the joint state of sim time KILL_AT_NS (lockstep waits for it), so a loaded machine
    cannot make it land after the move."""
    # The sim advances 0.2 s (wall) after an unanswered tick; the servo gives up waiting for a
    # tick's dynamics before that (0.1 s), so it still decides every tick.
    g = start_lockstep_move('kill', tmp_path, GOAL_DOWN, sim={'lockstep_timeout_s': 0.2},
                            servo={'lockstep_dynamics_wait_s': 0.1},
                            parameter_argv=[sys.executable, '-c', DYING_PARAMETER])
    peer = g.peer
    try:
        parameter = g.procs['parameter']
        assert peer.spin_until(lambda: not parameter.alive(), WAIT_S), g.logs()
        assert parameter.popen.returncode == -signal.SIGKILL, g.logs()
        killed_at = KILL_AT_NS
        assert peer.spin_until(lambda: peer.last_stamp() >= killed_at, WAIT_S), g.logs()
        at_kill = next(r for r in peer.records if r['stamp_ns'] >= killed_at)
        travelled = X_START[1] - at_kill['x'][1]
        holding = lambda: [r for r in peer.records  # noqa: E731
                           if int(r['status'][0]) == Status.HOLD_NO_DATA]
        assert peer.spin_until(lambda: holding(), WAIT_S), g.logs()
        first_hold = holding()[0]
        hold_stamp = first_hold['stamp_ns']
        assert 0.05 < travelled and X_START[1] - first_hold['x'][1] < 0.25  # mid-move
        sim = g.procs['sim']
        assert peer.spin_until(lambda: 'brakes on: no valid command' in sim.log(), WAIT_S), \
            g.logs()
        # the first joint state at rest after the hold, then three more: the sim advances on
        # its own after each lockstep timeout (0.2 s wall)
        def at_rest():
            return [k for k in sorted(peer.q) if k > hold_stamp
                    and np.abs(peer.q[k][1]).max() <= 1e-9]
        assert peer.spin_until(lambda: len(at_rest()) >= 1, WAIT_S), g.logs()
        braked_at = at_rest()[0]
        q_held = peer.q[braked_at][0]
        later = lambda: [k for k in peer.q if k > braked_at]  # noqa: E731
        assert peer.spin_until(lambda: len(later()) >= 3, WAIT_S), g.logs()
        later = later()
        for k in later:
            np.testing.assert_allclose(peer.q[k][0], q_held, rtol=0, atol=1e-9)
            np.testing.assert_allclose(peer.q[k][1], 0.0, rtol=0, atol=1e-9)
        after_hold = [r for r in peer.records if r['stamp_ns'] >= hold_stamp]
        assert all(int(r['status'][0]) == Status.HOLD_NO_DATA for r in after_hold)
        assert all(not np.any(r['tau']) for r in after_hold)
        assert not [s for s, _ in peer.torques if s >= hold_stamp]  # no new /joint_torques
        # dynamics_timeout_s 60 ms = 3 parameter periods: older dynamics hold, 60 ms still drives.
        ages = [(int(r['status'][0]), float(r['dynamics_age'][0])) for r in peer.records
                if r['stamp_ns'] >= killed_at]
        assert max(a for s, a in ages if s == Status.TRACKING) == pytest.approx(0.06), ages
        assert min(a for s, a in ages if s == Status.HOLD_NO_DATA) > 0.06, ages
        log = g.procs['servo'].log()
        assert 'holding (hold: no fresh data): dynamics are 70 ms old' in log, log
        print(f'killed at t = {killed_at / NS:.2f} s after {travelled * 1e3:.0f} mm; hold from '
              f't = {hold_stamp / NS:.2f} s; braked')
        # Restarted: fresh dynamics, the servo resumes and the arm arrives.
        g.start('parameter', 'parameter_restarted')
        resumed = lambda: [r for r in peer.records  # noqa: E731
                           if r['stamp_ns'] > hold_stamp
                           and int(r['status'][0]) == Status.TRACKING]
        assert peer.spin_until(lambda: resumed(), WAIT_S), g.logs()
        t_resume = resumed()[0]['stamp_ns']
        n = ticks_for_move(X_START[1] - resumed()[0]['x'][1])
        assert peer.spin_until(lambda: peer.last_stamp() >= t_resume + n * TICK_NS, WAIT_S), \
            g.logs()
        assert 'fresh data: resuming control' in g.procs['servo'].log()
        fig = move_figures([r for r in peer.move(1) if r['stamp_ns'] >= t_resume],
                           x_goal=first_hold['x_goal'])
        print('after the restart:', fig)
        assert fig['final_error_mm'] < 0.1, fig
        assert int(peer.last['status'][0]) == Status.TRACKING
    finally:
        codes = g.stop()
    assert codes['sim'] == 0 and codes['servo'] == 0 and codes['parameter_restarted'] == 0, \
        g.logs()


# -- realtime: the joint states stop -----------------------------------------------------


def test_servo_without_joint_states_sends_no_torques_and_says_why(tmp_path):
    """Realtime, sim killed: the servo stops publishing torques, logs why, and holds."""
    g = Graph('nostate', tmp_path, 'realtime', joint_states=False)
    peer = g.peer
    try:
        for node in ('sim', 'parameter', 'servo'):
            g.start(node)
        tracking = lambda: len(peer.torques) >= 50 and sum(  # noqa: E731
            int(r['status'][0]) == Status.TRACKING for r in peer.records) >= 50
        assert peer.spin_until(tracking, WAIT_S), g.logs()
        g.procs['sim'].popen.send_signal(signal.SIGKILL)
        g.procs['sim'].popen.wait()
        # events, not a window: the servo says it holds; then, once 20 of its records in a
        # row came with no torque, the torques answering the last joint state (their stamp)
        # number at most the ticks of state_timeout_s: it stopped (a tick delayed by the load
        # only makes fewer)
        servo = g.procs['servo']
        words = 'holding (hold: no fresh data): no joint state for more than 50 ms'
        assert peer.spin_until(lambda: words in servo.log(), WAIT_S), g.logs()

        def quiet() -> bool:
            n_torques, n_records = len(peer.torques), len(peer.records)
            assert peer.spin_until(lambda: len(peer.records) >= n_records + 20, WAIT_S)
            return len(peer.torques) == n_torques
        assert peer.spin_until(quiet, WAIT_S, check_period=0.0), g.logs()
        last = max(s for s, _ in peer.torques)
        after_last_state = sum(1 for s, _ in peer.torques if s == last)
        timeout_ticks = 50_000_000 // TICK_NS  # state_timeout_s of config/servo.yaml
        assert after_last_state <= timeout_ticks + 1, after_last_state
        n_records = len(peer.records)
        assert peer.spin_until(lambda: len(peer.records) >= n_records + 5, WAIT_S), g.logs()
        assert all(int(r['status'][0]) == Status.HOLD_NO_DATA
                   for r in peer.records[n_records:]), g.logs()
        assert servo.alive()
        assert int(peer.last['status'][0]) == Status.HOLD_NO_DATA
        assert not np.any(peer.last['tau'])
        # A new sim: fresh joint states, the servo resumes (the arm starts braked at q_0).
        n_torques = len(peer.torques)
        g.start('sim', 'sim_restarted')
        assert peer.spin_until(lambda: len(peer.torques) > n_torques + 50, WAIT_S), g.logs()
        assert 'fresh data: resuming control' in g.procs['servo'].log()
    finally:
        codes = g.stop()
    assert codes['servo'] == 0 and codes['parameter'] == 0, g.logs()


# -- the goal executable -----------------------------------------------------------------


@pytest.fixture(scope='module', autouse=True)
def goal_without_servo(tmp_path_factory):
    """`goal` started at the beginning of the module in an empty domain (it waits 10 s)."""
    env = env_for_graph()
    log = tmp_path_factory.mktemp('no_servo') / 'goal.log'
    with open(log, 'w') as out:
        popen = subprocess.Popen(
            [executable('goal'), '--xyz', '0.67', str(PLANE_Y), '0.6', '--timeout', '2'],
            env=env, stdout=out, stderr=subprocess.STDOUT)
    yield popen, log
    if popen.poll() is None:
        popen.kill()
        popen.wait()


@pytest.fixture(scope='module')
def realtime_graph(tmp_path_factory):
    g = Graph('realtime', tmp_path_factory.mktemp('realtime'), 'realtime', joint_states=False)
    for node in ('sim', 'parameter', 'servo'):
        g.start(node)
    if not g.peer.spin_until(lambda: len(g.peer.records) > 20, WAIT_S):
        logs = g.logs()
        g.stop()
        raise AssertionError(f'no /osc/state from the realtime graph\n{logs}')
    yield g
    codes = g.stop()
    assert codes == {'sim': 0, 'servo': 0, 'parameter': 0}, g.logs()


def run_goal(graph: Graph, *args, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Run `goal` in the graph's domain while the peer keeps spinning."""
    popen = subprocess.Popen([executable('goal'), *args], env=graph.env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert graph.peer.spin_until(lambda: popen.poll() is not None, timeout), graph.logs()
    return subprocess.CompletedProcess(popen.args, popen.returncode, popen.stdout.read())


def test_goal_tool_arrives_with_exit_0_and_prints_the_final_error(realtime_graph):
    """`goal --xyz .. --pitch ..` (realtime): exit 0 and 'arrived: position error .. mm'."""
    xyz = [str(v) for v in GOAL_DOWN['xyz']]
    done = run_goal(realtime_graph, '--xyz', *xyz, '--pitch', str(GOAL_DOWN['pitch']))
    assert done.returncode == 0, done.stdout + realtime_graph.logs()
    assert 'accepted' in done.stdout
    line = [s for s in done.stdout.splitlines() if s.startswith('arrived: position error')]
    assert line, done.stdout
    assert float(line[0].split()[3]) <= 1.0  # [mm], the default tolerance
    tilde = realtime_graph.peer.last['x_tilde']
    assert np.linalg.norm(tilde[:2]) < 1e-3


def test_goal_tool_rejected_goal_exits_4_with_the_reason(realtime_graph):
    """A goal 2 m away: exit 4 (rejected by the servo), the servo's reason printed, the arm
    keeps its goal."""
    before = realtime_graph.peer.last['x_goal'].copy()
    done = run_goal(realtime_graph, '--xyz', '2.67', str(PLANE_Y), '0.6', '--pitch', '1.5708')
    assert done.returncode == 4, done.stdout
    assert 'goal rejected:' in done.stdout and 'reachable workspace' in done.stdout, done.stdout
    peer = realtime_graph.peer
    n = len(peer.records)  # 20 servo ticks after the answer: a goal taken would show
    assert peer.spin_until(lambda: len(peer.records) >= n + 20, WAIT_S), realtime_graph.logs()
    np.testing.assert_array_equal(peer.last['x_goal'], before)
    bad = run_goal(realtime_graph, '--xyz', '0.6', 'nan', '0.5')
    assert bad.returncode == 2 and 'finite' in bad.stdout, bad.stdout


def test_goal_tool_starts_a_lockstep_loop_and_arrives(tmp_path):
    """Lockstep with lockstep_start_on_goal (as bringup runs it): the servo answers no tick
    before the first goal, so it publishes no /osc/state yet; `goal` with an orientation sends
    the goal anyway (it needs the state only to keep the current orientation), the loop starts
    and the tool sees the arrival; without an orientation it says to give one (exit 2)."""
    g = Graph('lockstep_goal', tmp_path, 'lockstep', joint_states=False,
              servo={'lockstep_start_on_goal': 'true'})
    try:
        for node in ('sim', 'parameter', 'servo'):
            g.start(node)
        assert g.peer.spin_until(lambda: g.peer.goal_pub.get_subscription_count() > 0, WAIT_S), \
            g.logs()
        xyz = [str(v) for v in GOAL_DOWN['xyz']]
        keep = run_goal(g, '--xyz', *xyz, '--timeout', '5')
        assert keep.returncode == 2, keep.stdout + g.logs()
        assert 'give --pitch or --rpy' in keep.stdout, keep.stdout
        assert not g.peer.records  # nothing moved
        done = run_goal(g, '--xyz', *xyz, '--pitch', str(GOAL_DOWN['pitch']))
        assert done.returncode == 0, done.stdout + g.logs()
        assert 'accepted' in done.stdout and 'arrived: position error' in done.stdout, done.stdout
        assert np.linalg.norm(g.peer.last['x_tilde'][:2]) < 1e-3
    finally:
        codes = g.stop()
    assert codes == {'sim': 0, 'servo': 0, 'parameter': 0}, g.logs()


def test_goal_tool_without_a_servo_exits_3(goal_without_servo):
    """No servo in the domain: `goal` says so and exits 3."""
    popen, log = goal_without_servo
    popen.wait(30.0)
    assert popen.returncode == 3, log.read_text()
    assert 'no servo found' in log.read_text()

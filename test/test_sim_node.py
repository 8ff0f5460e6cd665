"""The ``sim`` node in its own process over real DDS (loopback, a domain id per test).

The test side is an rclpy node in this process, in a Context on the subprocess's domain id.
"""

import math
from pathlib import Path
import signal

from builtin_interfaces.msg import Time
from graph import ContextNode, Proc, wait_for
import numpy as np
import pinocchio as pin
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
import yaml

from puma_osc.core import robot
from puma_osc.core.errors import ConfigError
from puma_osc.core.model import build_model
from puma_osc.core.params import defaults
from puma_osc.ros import qos
from puma_osc.ros.cdr import JointStateCodec
from puma_osc.ros.joints import joint_state_msg, read_joint_state
from sim_bridge.core.config import SIM_PARAMETERS
from sim_bridge.core.config import make_sim_config as make_config

pytestmark = pytest.mark.dds

Q0 = robot.Q_PAPER_START
NS = 1_000_000_000
PERIOD_NS = 10_000_000  # lockstep control period (default 10 ms)


class Peer(ContextNode):
    """This process's side of the graph: a node on the subprocess's ROS_DOMAIN_ID."""

    def __init__(self, env: dict, name: str = 'sim_test_peer'):
        super().__init__(env, name)

    def spin_until(self, predicate, timeout: float) -> bool:
        """Spin until ``predicate()`` holds or ``timeout`` [s] passes."""
        return wait_for(lambda: self.executor.spin_once(timeout_sec=0.01) or predicate(),
                        timeout, period=0.0)

    def spin_for(self, seconds: float):
        self.spin_until(lambda: False, seconds)


@pytest.fixture
def peer(ros_env):
    p = Peer(ros_env)
    yield p
    p.close()


@pytest.fixture
def start_sim(ros_env, tmp_path):
    """start_sim(name, **params) -> Proc; every sim still running is killed at the end."""
    procs = []

    def start(name='sim', **params):
        # command authority: the sim obeys the test's node (the default Peer) unless told
        params.setdefault('commander', '/sim_test_peer')
        args = ['sim', '--ros-args']
        for key, value in params.items():
            args += ['-p', f'{key}:={value}']
        proc = Proc(name, args, ros_env, tmp_path)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        proc.stop(signal.SIGKILL, timeout=5.0)


_MODEL = build_model()
_DATA = _MODEL.createData()


def gravity(q) -> np.ndarray:
    """Gravity torques of the nominal model [N m]."""
    return pin.computeGeneralizedGravity(_MODEL, _DATA, np.asarray(q, float)).copy()


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def command(stamp, effort, names=robot.JOINT_NAMES) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    msg.effort = [float(e) for e in effort]
    return msg


class Stream:
    """The /joint_states of a lockstep run, one sample per stamp (re-publications checked)."""

    def __init__(self, peer: Peer, respond=None):
        self.samples = {}
        self.mismatched_repeats = 0
        self.respond = respond
        self.pub = peer.node.create_publisher(JointState, '/joint_torques', qos.JOINT_TORQUES)
        peer.node.create_subscription(JointState, '/joint_states', self._on_state,
                                      qos.JOINT_STATES)

    def _on_state(self, msg):
        key = stamp_ns(msg)
        sample = (tuple(msg.position), tuple(msg.velocity), tuple(msg.effort))
        if key in self.samples and self.samples[key] != sample:
            self.mismatched_repeats += 1
        self.samples.setdefault(key, sample)
        if self.respond is not None:
            tau = self.respond(key // PERIOD_NS, msg)
            if tau is not None:
                self.pub.publish(joint_state_msg(msg.header.stamp, effort=tau))

    @property
    def latest(self) -> int:
        return max(self.samples) if self.samples else -1

    def q(self, key) -> np.ndarray:
        return np.array(self.samples[key][0])

    def qdot(self, key) -> np.ndarray:
        return np.array(self.samples[key][1])


def _defaults() -> dict:
    return defaults(SIM_PARAMETERS)


def test_config_yaml_lists_every_parameter_with_the_code_default():
    """config/sim.yaml has every parameter of the node, each with the code's default."""
    path = Path(__file__).resolve().parents[1] / 'config' / 'sim.yaml'
    params = yaml.safe_load(path.read_text())['sim']['ros__parameters']
    expected = _defaults()
    expected['held_joints'] = []  # declared without a default: unset or [] = none
    assert params == expected
    cfg = make_config(_defaults())
    assert cfg.clock_mode == 'realtime' and cfg.publish_every == 1 and cfg.steps_per_tick == 10
    np.testing.assert_allclose(cfg.plant.q_initial, Q0, rtol=0, atol=1e-12)
    assert cfg.plant.held_joints == ()
    assert make_config({**_defaults(), 'held_joints': [1, 4, 6]}).plant.held_joints == (0, 3, 5)
    assert make_config({**_defaults(), 'payload_mass': 2}).plant.payload_mass == 2.0


@pytest.mark.parametrize('name, value', [
    ('clock_mode', 'fast'), ('physics_rate_hz', 0.0), ('publish_rate_hz', 300.0),
    ('control_period_s', 0.0105), ('held_joints', [0]), ('held_joints', [2, 2]),
    ('initial_pose_deg', [0.0] * 5), ('initial_pose_deg', [0.0, 0, 0, 0, 0, 300.0]),
    ('friction', 1), ('payload_mass', -1.0), ('payload_com', [0.0, 0.0]),
    ('command_timeout_s', float('nan')), ('max_catch_up_s', 1e-4), ('gui', 'no'),
])
def test_invalid_parameters_are_rejected_with_a_message(name, value):
    """A parameter of the wrong type or out of range is a ConfigError naming it."""
    with pytest.raises(ConfigError, match=name.split('_')[0]):
        make_config({**_defaults(), name: value})


def test_node_starts_publishes_and_exits_0_on_sigint(start_sim, peer):
    """Realtime, own process: URDF and joint states over DDS, stale stamps rejected, exit 0."""
    sim = start_sim(report_period_s=1.0)
    states, descriptions = [], []
    peer.node.create_subscription(JointState, '/joint_states', states.append, qos.JOINT_STATES)
    peer.node.create_subscription(String, '/robot_description', descriptions.append,
                                  qos.ROBOT_DESCRIPTION)
    pub = peer.node.create_publisher(JointState, '/joint_torques', qos.JOINT_TORQUES)
    assert peer.spin_until(lambda: len(states) >= 200 and descriptions, 30.0), sim.log()
    assert '<robot name="puma560">' in descriptions[0].data
    last = states[-1]
    assert tuple(last.name) == robot.JOINT_NAMES
    q, qdot = read_joint_state(last)
    np.testing.assert_allclose(q, Q0, rtol=0, atol=1e-9)  # braked until the first command
    np.testing.assert_allclose(qdot, 0.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(last.effort, gravity(Q0), rtol=0, atol=1e-6)  # brake torque
    stamps = [stamp_ns(s) for s in states]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    # A valid command releases the brakes; one answering an older state is rejected.
    pub.publish(command(last.header.stamp, gravity(Q0)))
    assert peer.spin_until(lambda: 'brakes released' in sim.log(), 10.0), sim.log()
    pub.publish(command(states[-100].header.stamp, gravity(Q0)))
    assert peer.spin_until(lambda: 'rejected command (stamp_backwards)' in sim.log(), 10.0)
    # No more commands: the brakes go on, for the command in force growing older than
    # command_max_age_s (it answers a state already old on arrival) or, at the same 50 ms, for
    # the watchdog's silence, whichever a step sees first.
    assert peer.spin_until(lambda: 'brakes on: the command in force answers' in sim.log()
                           or 'brakes on: no valid command' in sim.log(), 10.0), sim.log()
    assert sim.alive()
    assert sim.stop(signal.SIGINT) == 0
    log = sim.log()
    assert 'realtime summary: RTF' in log and 'rejected 1 (stamp_backwards=1)' in log
    assert 'Traceback' not in log


def _lockstep_run(start_sim, env, name: str, ticks: int):
    """A lockstep run with a deterministic state-feedback responder; its first ``ticks``."""
    sim = start_sim(name, clock_mode='lockstep', held_joints='[1,4,6]', friction='true',
                    payload_mass=1.5, commander=f'/{name}_responder')
    peer = Peer(env, name=f'{name}_responder')

    def respond(k, msg):
        q, qdot = read_joint_state(msg)
        tau = gravity(q) - 20.0 * qdot + 15.0 * math.sin(0.07 * k)
        if k == 30:
            tau[1] = 1e4  # beyond the peak torque: clipped (and counted)
        return tau

    try:
        stream = Stream(peer, respond)
        assert peer.spin_until(lambda: stream.latest >= ticks * PERIOD_NS, 60.0), sim.log()
    finally:
        peer.close()
    assert sim.stop(signal.SIGINT) == 0
    assert stream.mismatched_repeats == 0  # a re-published tick is the same sample
    return [(k, stream.samples[k]) for k in sorted(stream.samples) if k < ticks * PERIOD_NS], \
        sim.log()


def test_two_lockstep_runs_give_bit_identical_streams(start_sim, ros_env):
    """Lockstep: the same inputs give the same joint-state stream, bit for bit."""
    ticks = 150
    first, log1 = _lockstep_run(start_sim, ros_env, 'sim_run1', ticks)
    second, log2 = _lockstep_run(start_sim, ros_env, 'sim_run2', ticks)
    assert [k for k, _ in first] == [k * PERIOD_NS for k in range(ticks)]  # t_k = k * 10 ms
    assert first == second
    q_first, q_last = np.array(first[0][1][0]), np.array(first[-1][1][0])
    assert np.max(np.abs(q_last - q_first)) > 0.01  # the arm really moved
    np.testing.assert_allclose(q_last[[0, 3, 5]], q_first[[0, 3, 5]], rtol=0, atol=1e-12)
    for log in (log1, log2):
        assert 'held joints [1, 4, 6]' in log and 'friction on' in log and 'payload 1.5 kg' in log
        assert 'clipped 1 (per joint [0, 1, 0, 0, 0, 0])' in log


def test_watchdog_engages_within_one_period_and_releases_cleanly(start_sim, peer):
    """Lockstep: brakes on within one control period of command_timeout_s, released w/o a jump."""
    sim = start_sim(clock_mode='lockstep', lockstep_timeout_s=0.25, lockstep_republish_s=0.05,
                    command_timeout_s=0.05)
    last_answered = 19  # answer ticks 0..19 with a push on joint 2, then fall silent
    mode = {'answer': 'push'}

    def respond(k, msg):
        q, _ = read_joint_state(msg)
        if mode['answer'] == 'push' and k <= last_answered:
            return gravity(q) + np.array([0.0, 30.0, 0.0, 0.0, 0.0, 0.0])
        if mode['answer'] == 'hold':
            return gravity(q)
        return None

    stream = Stream(peer, respond)
    t_valid = last_answered * PERIOD_NS
    assert peer.spin_until(lambda: stream.latest >= t_valid + 12 * PERIOD_NS, 30.0), sim.log()
    timeout_ns = 50_000_000
    after = [k for k in sorted(stream.samples) if k > t_valid]
    # While waiting for the timeout the held command still drives joint 2 (zero-order hold).
    moving = [k for k in after if np.max(np.abs(stream.qdot(k))) > 1e-6]
    stopped = [k for k in after if np.max(np.abs(stream.qdot(k))) < 1e-9]
    assert moving and stopped and max(moving) < min(stopped)
    assert stream.qdot(max(moving))[1] > stream.qdot(t_valid)[1] > 0.0
    engaged = min(stopped) - t_valid
    assert timeout_ns < engaged <= timeout_ns + PERIOD_NS
    log = sim.log()
    assert log.count('brakes on: no valid command for 0.050 s') == 1  # logged once
    # The brakes hold; then fresh gravity torques release them: no jump.
    held_at = stream.latest
    q_hold = stream.q(held_at)
    mode['answer'] = 'hold'
    assert peer.spin_until(lambda: stream.latest >= held_at + 30 * PERIOD_NS, 30.0), sim.log()
    later = [k for k in stream.samples if k > held_at]
    assert max(np.max(np.abs(stream.q(k) - q_hold)) for k in later) < 1e-9
    assert max(np.max(np.abs(stream.qdot(k))) for k in later) < 1e-9
    assert sim.log().count('brakes released') == 2  # the first command, and now
    # ~/reset: initial pose at rest, brakes on until the next valid command.
    client = peer.node.create_client(Trigger, '/sim/reset')
    assert peer.spin_until(client.service_is_ready, 10.0)
    before = stream.latest
    future = client.call_async(Trigger.Request())
    assert peer.spin_until(future.done, 10.0) and future.result().success
    assert peer.spin_until(lambda: any(np.allclose(stream.q(k), Q0, rtol=0, atol=1e-12)
                                       for k in stream.samples if k > before), 10.0)
    reset_at = min(k for k in stream.samples
                   if k > before and np.allclose(stream.q(k), Q0, rtol=0, atol=1e-12))
    np.testing.assert_allclose(stream.qdot(reset_at), 0.0, rtol=0, atol=1e-12)
    assert peer.spin_until(lambda: stream.latest >= reset_at + 5 * PERIOD_NS, 10.0)
    for k in (k for k in stream.samples if k > reset_at):  # held by brakes, then gravity
        np.testing.assert_allclose(stream.q(k), Q0, rtol=0, atol=1e-9)
    assert 'reset: initial pose' in sim.log()
    assert sim.stop(signal.SIGINT) == 0


def test_malformed_and_non_finite_commands_are_rejected_with_the_node_alive(start_sim, peer):
    """Lockstep: malformed, non-finite and future-stamped commands are rejected and counted;
    bytes that are no JointState too, and the fast path of the servo's own layout (ros/cdr)
    checks its efforts as the slow one does."""
    sim = start_sim(clock_mode='lockstep', lockstep_timeout_s=60.0, reject_log_period_s=60.0)
    stream = Stream(peer)
    assert peer.spin_until(lambda: stream.samples, 30.0), sim.log()
    assert peer.spin_until(lambda: '/sim_test_peer is the one publisher' in sim.log(), 10.0)
    t0 = Time(sec=0, nanosec=0)
    g = gravity(Q0)
    nan, inf = float('nan'), float('inf')
    bad = [
        command(t0, g, names=robot.JOINT_NAMES[:5] + ('joint_7',)),  # names
        command(t0, g, names=robot.JOINT_NAMES[:5] + ('joint_1',)),  # names (repeated)
        command(t0, [], names=[]),  # names (empty)
        command(t0, g[:5]),  # length
        command(t0, g, names=[]),  # length (efforts without names)
        command(t0, [nan, 0, 0, 0, 0, 0]),  # nonfinite
        command(t0, [0, 0, 0, 0, 0, -inf]),  # nonfinite
        command(Time(sec=0, nanosec=PERIOD_NS // 2), g),  # stamp_future
        b'\x00\x01\x00\x00\xff\xff\xff\xff',  # malformed: no JointState
        JointStateCodec(robot.JOINT_NAMES).effort_message(0, [0, nan, 0, 0, 0, 0]),  # nonfinite
    ]
    for msg in bad:
        stream.pub.publish(msg)
    assert peer.spin_until(lambda: 'stamp_future' in sim.log(), 10.0), sim.log()
    peer.spin_for(0.3)
    assert sorted(stream.samples) == [0]  # nothing advanced the tick
    assert sim.alive()
    # A valid answer advances; a late answer to the old tick is stale and ignored.
    stream.pub.publish(command(t0, g))
    assert peer.spin_until(lambda: stream.latest == PERIOD_NS, 10.0), sim.log()
    stream.pub.publish(command(t0, g))
    stream.pub.publish(command(Time(sec=0, nanosec=PERIOD_NS), g))
    assert peer.spin_until(lambda: stream.latest == 2 * PERIOD_NS, 10.0), sim.log()
    assert sim.alive()
    assert sim.stop(signal.SIGTERM) == 0
    log = sim.log()
    for reason in ('names', 'length', 'nonfinite', 'stamp_future', 'malformed'):
        assert f'rejected command ({reason})' in log
    assert ('stale 1, rejected 10 (malformed=1, length=2, names=3, nonfinite=3, '
            'stamp_future=1)') in log
    assert 'Traceback' not in log

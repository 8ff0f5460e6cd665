"""Command authority over DDS: a rogue participant cannot move the arm.

sim, parameter and servo run in real time in their own processes (the servo holds the start
pose, no goal); a rogue node in this process, in a Context of its own on the graph's domain,
publishes valid-looking messages (finite, the right names and sizes, fresh stamps) for at least
a second and until the guarded node has named it and the test has seen ROGUE_STATES joint states
meanwhile (events and counts: a loaded machine only makes it take longer). The sim obeys only
``/servo`` on /joint_torques, the servo only ``/parameter`` on /osc/dynamics; goals stay open
to any node (the test's peer sends one).
"""

import time

from builtin_interfaces.msg import Time
from graph import ContextNode
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_nodes_graph import GOAL_DOWN, Graph

from puma_osc.core.model import build_model
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.core.status import Status
from puma_osc.ros import qos
from puma_osc.ros.joints import joint_state_msg
from puma_osc.ros.osc_msgs import encode_dynamics

pytestmark = pytest.mark.dds

ROGUE_S = 1.0  # [s] wall, the least time the rogue publishes
ROGUE_STATES = 150  # joint states the peer receives while the rogue publishes, at least
ROGUE_TIMEOUT_S = 180.0  # [s] wall, a generous bound for those events on a loaded machine
WAIT_S = 180.0  # [s] wall, the failsafe of every other wait (start-up, matching, arrival)
STILL_RAD = 1e-3  # [rad] how far a joint may move while the rogue publishes
ROGUE_TORQUE = np.array([0.0, 150.0, 60.0, 0.0, 15.0, 0.0])  # [N m] valid, and far off gravity


class Rogue(ContextNode):
    """A node of the given name on the graph's domain, in a Context of its own."""


@pytest.fixture
def holding_graph(tmp_path):
    """A real-time graph whose servo tracks (holds the start pose); stopped at the end."""
    g = Graph('authority', tmp_path, 'realtime')
    try:
        for node in ('sim', 'parameter', 'servo'):
            g.start(node)
        peer = g.peer
        assert peer.spin_until(lambda: len(peer.records) > 50 and peer.last['status'][0] ==
                               Status.TRACKING and peer.latest_q() is not None, WAIT_S), g.logs()
        yield g
    finally:
        g.stop()


def _wait_matched(g: Graph, rogue: Rogue, pub, topic: str):
    """Until the rogue's publisher has matched every subscription of ``topic`` (the guarded
    node's among them), so that what it publishes is delivered."""
    def matched():
        rogue.executor.spin_once(timeout_sec=0.0)
        subs = rogue.node.get_subscriptions_info_by_topic(topic)
        return len(subs) >= 1 and pub.get_subscription_count() >= len(subs)
    assert g.peer.spin_until(matched, WAIT_S), g.logs()


def _states_since(g: Graph, since_ns: int) -> int:
    return sum(1 for s in g.peer.q if s >= since_ns)


def _publish_until(g: Graph, rogue: Rogue, publish, period: float, done) -> bool:
    """Spin the peer and the rogue, calling ``publish()`` every ``period`` [s], for at least
    ROGUE_S and until ``done()`` (checked every 50 ms); False if that takes ROGUE_TIMEOUT_S."""
    start = time.monotonic()
    next_pub = next_check = 0.0
    while True:
        now = time.monotonic()
        if now >= next_pub:
            publish()
            next_pub = now + period
        if now >= next_check:
            if now - start >= ROGUE_S and done():
                return True
            if now - start > ROGUE_TIMEOUT_S:
                return False
            next_check = now + 0.05
        rogue.executor.spin_once(timeout_sec=0.0)
        g.peer.executor.spin_once(timeout_sec=0.002)


def _joint_travel(g: Graph, since_ns: int) -> float:
    """Largest |q - q(first sample at or after since_ns)| over the later joint states [rad]."""
    stamps = sorted(s for s in g.peer.q if s >= since_ns)
    assert len(stamps) >= ROGUE_STATES, f'{len(stamps)} joint states received'
    q = np.array([g.peer.q[s][0] for s in stamps])
    return float(np.abs(q - q[0]).max())


def _braked_while_intruded(log: str, named: str) -> bool:
    """The brakes are on from the sim's naming of the intruder on: it put them on for the
    intruder, or its watchdog had put them on already (a loaded machine's late commands) and
    nothing released them since."""
    lines = log.splitlines()
    at = next(k for k, line in enumerate(lines) if named in line)
    events = [line for line in lines[:at] if 'brakes on' in line or 'brakes released' in line]
    for_it = any('brakes on: /joint_torques is not from /servo alone' in line for line in lines)
    already = bool(events) and 'brakes on' in events[-1]
    released = any('brakes released' in line for line in lines[at:])
    return (for_it or already) and not released


def _goal_arrives(g: Graph):
    """A goal from the test's peer is accepted and reached within 1 mm."""
    status = g.peer.goal_status(GOAL_DOWN, timeout=WAIT_S)
    assert status['accepted'], status
    seq = status['goal_seq']

    def arrived():
        moves = g.peer.move(seq)
        return bool(moves) and np.linalg.norm(moves[-1]['x_tilde'][:2]) < 1e-3
    assert g.peer.spin_until(arrived, WAIT_S), g.logs()


@pytest.mark.parametrize('rogue_name', ['rogue', 'servo'])
def test_a_rogue_commander_cannot_move_the_arm(holding_graph, rogue_name):
    """Valid torques from another node (named 'rogue', or 'servo' like the real one) for 1 s
    or more: the arm stays within 1e-3 rad, the sim names the intruder once and holds the
    brakes; when the rogue leaves, the servo commands again and a goal arrives."""
    g = holding_graph
    sim = g.procs['sim']
    rogue = Rogue(g.env, rogue_name)
    pub = rogue.node.create_publisher(JointState, '/joint_torques', qos.JOINT_TORQUES)
    try:
        _wait_matched(g, rogue, pub, '/joint_torques')
        start = max(g.peer.q)

        def publish():
            sec, nanosec = divmod(time.time_ns(), 10**9)
            pub.publish(joint_state_msg(Time(sec=sec, nanosec=nanosec), effort=ROGUE_TORQUE))
        expected = '2 publishers named /servo' if rogue_name == 'servo' else 'intruder /rogue'
        # a loaded machine runs the sim's callbacks late: publish until it has named the rogue
        # and the arm was watched for ROGUE_STATES joint states
        assert _publish_until(g, rogue, publish, 0.01, lambda: expected in sim.log() and
                              _states_since(g, start) >= ROGUE_STATES), sim.log()[-3000:]
        g.peer.spin_for(0.5)
        travel = _joint_travel(g, start)
        assert travel <= STILL_RAD, f'the arm moved {travel:.4f} rad\n{g.logs()}'
        log = sim.log()
        named = '/joint_torques: intruder /servo' if rogue_name == 'servo' else \
            '/joint_torques: intruder /rogue'
        assert log.count(named) == 1, log[-3000:]  # its name once (maybe 'unnamed' before)
        assert _braked_while_intruded(log, named), log[-3000:]
    finally:
        rogue.close()
    assert g.peer.spin_until(lambda: '/joint_torques: the intruder left' in sim.log(), WAIT_S), \
        sim.log()[-3000:]
    _goal_arrives(g)


def test_rogue_dynamics_do_not_count(holding_graph):
    """Valid-looking /osc/dynamics from another node for 1 s or more (fresh stamps, gravity three
    times too strong): the servo refuses them and holds (status HOLD_UNAUTHORISED, the brakes
    hold the arm within 1e-3 rad) and names the intruder; when it leaves, control resumes and a
    goal arrives."""
    g = holding_graph
    servo = g.procs['servo']
    osm = OperationalSpaceModel(build_model(), 'planar')
    rogue = Rogue(g.env, 'rogue')
    pub = rogue.node.create_publisher(Float64MultiArray, '/osc/dynamics', qos.DYNAMICS)
    try:
        _wait_matched(g, rogue, pub, '/osc/dynamics')
        start = max(g.peer.q)
        n_records = len(g.peer.records)

        def publish():
            stamp = max(g.peer.q)
            q = g.peer.q[stamp][0]
            d = osm.evaluate(q)
            pub.publish(encode_dynamics(stamp, q, d.x, d.Lambda, d.Pi, 3.0 * d.p,
                                        d.condition_number))

        def held():
            return ('/osc/dynamics: intruder /rogue' in servo.log() and
                    _states_since(g, start) >= ROGUE_STATES and
                    any(r['status'][0] == Status.HOLD_UNAUTHORISED
                        for r in g.peer.records[n_records:]))
        assert _publish_until(g, rogue, publish, 0.02, held), servo.log()[-3000:]
        g.peer.spin_for(0.5)
        travel = _joint_travel(g, start)
        assert travel <= STILL_RAD, f'the arm moved {travel:.4f} rad\n{g.logs()}'
        statuses = {int(r['status'][0]) for r in g.peer.records[n_records:]}
        assert Status.HOLD_UNAUTHORISED in statuses, (statuses, g.logs())
        log = servo.log()
        assert log.count('/osc/dynamics: intruder /rogue') == 1, log[-3000:]
    finally:
        rogue.close()
    assert g.peer.spin_until(lambda: '/osc/dynamics: the intruder left' in servo.log(), WAIT_S), \
        servo.log()[-3000:]
    assert g.peer.spin_until(lambda: g.peer.last['status'][0] == Status.TRACKING, WAIT_S)
    _goal_arrives(g)

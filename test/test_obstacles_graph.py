"""Obstacles over real DDS: sim, parameter and servo in their own processes, obstacles on
/osc/obstacles from the test's node (visualization_msgs/MarkerArray), the clearance from the
sim's /sim/clearance (PyBullet's closest points)."""

import math

from graph import wait_for
import numpy as np
import pytest
from rclpy.duration import Duration
from std_msgs.msg import Float64MultiArray
from test_nodes_graph import GOAL_DOWN, PLANE_Y, TICK_NS, Graph
from visualization_msgs.msg import MarkerArray

from puma_osc.core.obstacle_set import ADD, CUBE, SPHERE, MarkerData
from puma_osc.nodes.record import reader_qos
from puma_osc.ros import qos
from puma_osc.ros.markers import marker_array
from puma_osc.ros.osc_msgs import decode_clearance

pytestmark = pytest.mark.dds

RHO_0 = 0.05  # [m] config/servo.yaml
X_LINE = GOAL_DOWN['xyz'][0]
OFFSET_SPHERE = (X_LINE + 0.02, PLANE_Y, 0.7290197058)  # the paper line's middle, +2 cm


def _sphere(i, c, r=0.05, stamp_ns=0):
    return MarkerData('', i, SPHERE, ADD, 'base_link', stamp_ns, tuple(c), (0, 0, 0, 1),
                      (2 * r,) * 3)


class ObstaclePeer:
    """Adds to a Graph's peer: an /osc/obstacles publisher and a /sim/clearance reader."""

    def __init__(self, graph: Graph):
        self.g = graph
        node = graph.peer.node
        self.pub = node.create_publisher(MarkerArray, '/osc/obstacles', qos.OBSTACLES)
        self.clearance = []  # (stamp_ns, min distance, contact)
        node.create_subscription(Float64MultiArray, '/sim/clearance', self._on_clearance,
                                 reader_qos(qos.CLEARANCE, 20_000))

    def _on_clearance(self, msg):
        r = decode_clearance(msg)
        self.clearance.append((r['stamp_ns'], float(r['min_distance'][0]),
                               bool(r['contact'][0])))

    def publish(self, markers, subscribers=2):
        peer = self.g.peer
        assert peer.spin_until(lambda: self.pub.get_subscription_count() >= subscribers, 30.0),\
            self.g.logs()
        self.pub.publish(marker_array(markers))
        assert self.pub.wait_for_all_acked(Duration(seconds=10.0))


def _arrive(g, timeout=90.0):
    peer = g.peer

    def arrived():
        r = peer.last
        return r is not None and int(r['goal_seq'][0]) >= 1 and \
            float(np.linalg.norm(r['x_tilde'][:2])) < 1e-3 and \
            float(np.linalg.norm(r['xdot'][:2])) < 1e-3
    return peer.spin_until(arrived, timeout)


def test_lockstep_graph_avoids_an_obstacle_from_the_topic(tmp_path):
    """Lockstep: the sphere on the line (offset 2 cm) sent on /osc/obstacles before the goal;
    the arm goes around it without contact, at least 0.5 rho_0 from it (the sim's clearance),
    and arrives within 1 mm; /osc/state reports the obstacle in force and within rho_0."""
    g = Graph('obst', tmp_path, 'lockstep')
    op = ObstaclePeer(g)
    try:
        g.start('sim')
        g.start('servo')
        op.publish([_sphere(1, OFFSET_SPHERE)])
        g.preset_goal(GOAL_DOWN)
        g.start('parameter')
        assert _arrive(g), g.logs()
        g.peer.spin_for(0.5)
        records = g.peer.move(1)
        assert records[0]['stamp_ns'] == 0
        low = min(d for _, d, _ in op.clearance)
        assert op.clearance and not any(c for _, _, c in op.clearance), g.logs()
        assert low >= 0.5 * RHO_0, low
        assert max(float(r['obstacle_within'][0]) for r in records) == 1.0
        assert all(float(r['obstacle_count'][0]) == 1.0 for r in records)
        deviation = max(abs(float(r['x'][0]) - X_LINE) for r in records)
        assert deviation > 0.05  # it went around
        assert float(np.linalg.norm(records[-1]['x_tilde'][:2])) < 1e-3
    finally:
        codes = g.stop()
    assert codes == {'sim': 0, 'servo': 0, 'parameter': 0}, g.logs()


def test_bad_markers_over_dds_are_refused_and_nothing_moves(tmp_path):
    """Realtime, holding the start pose: bad marker messages (a NaN pose, a zero size,
    another frame, an ARROW, a non-unit quaternion; and a good marker beside a bad one) are
    refused by the servo and the sim with a log line each, the last valid set (one far
    obstacle) stays in force and the arm does not move."""
    g = Graph('badobst', tmp_path, 'realtime')
    op = ObstaclePeer(g)
    try:
        g.start('sim')
        g.start('parameter')
        g.start('servo')
        peer = g.peer
        assert peer.spin_until(lambda: peer.last is not None and peer.latest_q() is not None,
                               60.0), g.logs()
        far = _sphere(9, (0.0, 0.9, 0.3))
        op.publish([far])
        assert peer.spin_until(lambda: float(peer.last['obstacle_count'][0]) == 1.0, 10.0)
        peer.spin_for(1.0)  # the hold has settled
        q0 = peer.latest_q()[0]
        bad = [MarkerData('', 2, SPHERE, ADD, position=(math.nan, 0, 0), scale=(0.1,) * 3),
               MarkerData('', 3, CUBE, ADD, position=(0.5, 0, 0.5), scale=(0.1, 0.0, 0.1)),
               MarkerData('', 4, SPHERE, ADD, 'world', position=(0.5, 0, 0.5),
                          scale=(0.1,) * 3),
               MarkerData('', 5, 0, ADD, position=(0.5, 0, 0.5), scale=(0.1,) * 3),
               MarkerData('', 6, SPHERE, ADD, position=(0.5, 0, 0.5),
                          orientation=(0, 0, 0, 2.0), scale=(0.1,) * 3)]
        for m in bad:
            op.publish([_sphere(7, (0.0, -0.9, 0.3)), m])
        peer.spin_for(1.0)
        counts = [float(r['obstacle_count'][0]) for r in peer.records[-50:]]
        assert set(counts) == {1.0}
        q1 = peer.latest_q()[0]
        assert np.abs(q1 - q0).max() < 2e-3, (q0, q1)  # about 1 mm at the tool
        for node in ('servo', 'sim'):
            log = g.procs[node].log()
            assert log.count('rejected /osc/obstacles') >= len(bad), log[-2000:]
        servo_log = g.procs['servo'].log()
        for words in ('not finite', 'scale > 0', 'frame_id must be base_link',
                      'is not SPHERE', 'norm 1', 'the 1 obstacle(s) in force stay'):
            assert words in servo_log, words
        assert wait_for(lambda: len(op.clearance) > 10, 5.0, 0.1)  # the far one stays
    finally:
        codes = g.stop()
    assert codes == {'sim': 0, 'servo': 0, 'parameter': 0}, g.logs()


def test_an_obstacle_added_mid_move_is_avoided(tmp_path):
    """Lockstep: a sphere stamped 60 ms (sent while the graph waits at tick 0: the servo and
    the sim add it at the tick of its stamp, whatever the delivery time) appears on the line
    while the arm is already moving fast; the arm slows, goes around it without contact, at
    least 0.5 rho_0 from it, and arrives."""
    g = Graph('midobst', tmp_path, 'lockstep')
    op = ObstaclePeer(g)
    try:
        g.start('sim')
        g.start('servo')
        op.publish([_sphere(1, OFFSET_SPHERE, stamp_ns=6 * TICK_NS)])
        g.preset_goal(GOAL_DOWN)
        g.start('parameter')
        assert _arrive(g), g.logs()
        records = g.peer.move(1)
        count = [float(r['obstacle_count'][0]) for r in records]
        first = count.index(1.0)
        assert records[first]['stamp_ns'] == 6 * TICK_NS and set(count[:first]) == {0.0}
        assert float(np.linalg.norm(records[first]['xdot'][:2])) > 0.1  # moving when added
        assert op.clearance and not any(c for _, _, c in op.clearance)
        assert op.clearance[0][0] == 6 * TICK_NS  # the sim's body from that tick on
        assert min(d for _, d, _ in op.clearance) >= 0.5 * RHO_0
        assert max(abs(float(r['x'][0]) - X_LINE) for r in records) > 0.05
        assert float(np.linalg.norm(records[-1]['x_tilde'][:2])) < 1e-3
    finally:
        codes = g.stop()
    assert codes == {'sim': 0, 'servo': 0, 'parameter': 0}, g.logs()


@pytest.fixture(autouse=True)
def _loopback(ros_env):
    """Every graph of this module on loopback with a domain id of its own (conftest)."""
    yield

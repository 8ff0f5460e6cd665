"""The parameter node on the wire, in-process: raw joint states in, serialized dynamics out.

The node is built with rclpy initialised (lockstep clock mode) and its callback is handed the
serialized joint states directly; what it publishes is captured instead of sent.
"""

import math

from builtin_interfaces.msg import Time
import numpy as np
import pytest
import rclpy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from puma_osc.core import model as pm
from puma_osc.core import robot
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.nodes.parameter import ParameterNode
from puma_osc.ros.joints import joint_state_msg
from puma_osc.ros.osc_msgs import decode_dynamics

pytestmark = pytest.mark.dds

PERIOD_NS = 20_000_000  # 50 Hz, the node's default


def raw_state(stamp_ns, q, names=robot.JOINT_NAMES):
    """A serialized JointState as the sim sends it (or with the names in another order)."""
    q = np.asarray(q, float)
    order = [robot.JOINT_NAMES.index(n) for n in names]
    stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return serialize_message(joint_state_msg(stamp, q[order], np.zeros(6), np.zeros(6),
                                             names=names))


@pytest.fixture
def node():
    """A lockstep parameter node whose publications land in ``node.sent``."""
    rclpy.init(args=['--ros-args', '-p', 'clock_mode:=lockstep'])
    n = ParameterNode()
    n.sent = []
    n.pub.publish = n.sent.append
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown()


def test_a_due_state_is_published_as_the_evaluation_of_its_configuration(node):
    """A state on the 50 Hz grid gives one /osc/dynamics message: its stamp, q, and x,
    Lambda, Pi, p and cond of the model's evaluation, to the last bit; off the grid, nothing."""
    q = robot.Q_PAPER_START
    node._on_joint_state(raw_state(PERIOD_NS + 1, q))
    assert node.sent == []
    node._on_joint_state(raw_state(3 * PERIOD_NS, q))
    assert len(node.sent) == 1 and isinstance(node.sent[0], bytes)
    dyn = decode_dynamics(deserialize_message(node.sent[0], Float64MultiArray))
    ref = OperationalSpaceModel(pm.build_model(), 'planar').evaluate(q)
    assert dyn.stamp_ns == 3 * PERIOD_NS and dyn.cond == ref.condition_number
    np.testing.assert_array_equal(dyn.q, q)
    for name in ('x', 'Lambda', 'Pi', 'p'):
        np.testing.assert_array_equal(getattr(dyn, name), getattr(ref, name), err_msg=name)


def test_a_resent_stamp_is_answered_with_the_same_bytes(node):
    """The sim re-publishing a state it waits on gets the same message again (not a new
    evaluation); the next stamp on the grid is evaluated anew."""
    q = robot.Q_PAPER_START
    node._on_joint_state(raw_state(PERIOD_NS, q))
    node._on_joint_state(raw_state(PERIOD_NS, q))
    assert len(node.sent) == 2 and node.sent[1] == node.sent[0]
    assert node.evaluations == 1
    q2 = q.copy()
    q2[1] += 0.01
    node._on_joint_state(raw_state(2 * PERIOD_NS, q2))
    assert node.evaluations == 2 and node.sent[2] != node.sent[0]


def test_another_layout_is_read_through_rclpy_to_the_same_result(node):
    """Names in another order (not the sim's layout) take the checked path and give the same
    message as the sim's layout."""
    q = robot.Q_PAPER_START
    node._on_joint_state(raw_state(PERIOD_NS, q))
    node._on_joint_state(raw_state(2 * PERIOD_NS, q, names=tuple(reversed(robot.JOINT_NAMES))))
    first, second = (decode_dynamics(deserialize_message(b, Float64MultiArray))
                     for b in node.sent)
    assert second.stamp_ns == 2 * PERIOD_NS
    for name in ('q', 'x', 'Lambda', 'Pi', 'p'):
        np.testing.assert_array_equal(getattr(second, name), getattr(first, name))


def test_bad_and_singular_states_publish_nothing(node):
    """A state with a NaN angle is ignored; a singular configuration is not published, and its
    re-send publishes nothing either; the node goes on with the next good state."""
    q = robot.Q_PAPER_START.copy()
    bad = q.copy()
    bad[2] = math.nan
    node._on_joint_state(raw_state(PERIOD_NS, bad))
    stretched = np.array([0.0, 0.3, -math.atan2(robot.DH_D[3], robot.DH_A[2]), 0.0, 0.4, 0.0])
    node._on_joint_state(raw_state(2 * PERIOD_NS, stretched))
    node._on_joint_state(raw_state(2 * PERIOD_NS, stretched))
    assert node.sent == [] and node.evaluations == 0
    node._on_joint_state(raw_state(3 * PERIOD_NS, q))
    assert len(node.sent) == 1

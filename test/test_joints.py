"""JointState -> arrays by name (puma_osc.ros.joints), as joint_state_broadcaster sends them."""

from builtin_interfaces.msg import Time
import numpy as np
import pytest
from rclpy.serialization import serialize_message

from puma_osc.core.errors import InvalidInputError
from puma_osc.core.robot import JOINT_NAMES
from puma_osc.ros.cdr import JointStateCodec
from puma_osc.ros.joints import joint_state_msg, read_joint_state, read_sample

pytestmark = pytest.mark.pure


def test_other_joints_are_ignored_and_the_order_is_by_name():
    """A broadcaster's message with the PUMA's joints shuffled among a gripper's: q and qdot
    in the package's order, the extra joints ignored (the fast path declines the layout)."""
    order = [3, 'finger_a', 0, 5, 1, 'finger_b', 4, 2]
    names = [JOINT_NAMES[i] if isinstance(i, int) else i for i in order]
    pos = [float(i) if isinstance(i, int) else 99.0 for i in order]
    msg = joint_state_msg(Time(sec=2), pos, [p / 10 for p in pos], names=names)
    q, qdot = read_joint_state(msg)
    np.testing.assert_array_equal(q, np.arange(6.0))
    np.testing.assert_array_equal(qdot, np.arange(6.0) / 10)
    stamp, q2, _ = read_sample(JointStateCodec(JOINT_NAMES), serialize_message(msg))
    assert stamp == 2_000_000_000
    np.testing.assert_array_equal(q2, q)


@pytest.mark.parametrize('names,text', [
    (list(JOINT_NAMES[:5]) + ['finger'], "missing ['joint_6']"),
    (list(JOINT_NAMES) + ['joint_1'], 'expected distinct names'),
])
def test_a_missing_or_repeated_joint_is_refused_with_what_was_expected(names, text):
    """A PUMA joint missing, or a name given twice: InvalidInputError saying which."""
    n = len(names)
    msg = joint_state_msg(Time(), [0.0] * n, [0.0] * n, names=names)
    with pytest.raises(InvalidInputError, match=text.replace('[', r'\[').replace(']', r'\]')):
        read_joint_state(msg)

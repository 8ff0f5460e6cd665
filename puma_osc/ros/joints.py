"""sensor_msgs/msg/JointState <-> arrays, for /joint_states and /joint_torques.

Joints are matched by name, as a ros2_control ``joint_state_broadcaster`` publishes them: any
order, and joints the package does not know (another robot's, a gripper's) are ignored.
"""

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from puma_osc.core.checks import check_finite
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.robot import JOINT_NAMES
from puma_osc.core.stamps import stamp_to_ns


def joint_state_msg(stamp, position=None, velocity=None, effort=None,
                    names=JOINT_NAMES) -> JointState:
    """A JointState with the PUMA's joint names; arrays in [rad], [rad/s], [N m]."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = ''
    msg.name = list(names)
    msg.position = [] if position is None else [float(v) for v in position]
    msg.velocity = [] if velocity is None else [float(v) for v in velocity]
    msg.effort = [] if effort is None else [float(v) for v in effort]
    return msg


def _ordered(msg, field: str, names) -> np.ndarray:
    values = getattr(msg, field)
    if list(msg.name) == list(names) and len(values) == len(names):  # the usual order: fast
        return check_finite(f'JointState.{field}', np.array(values, dtype=float))
    if len(values) != len(msg.name):
        raise InvalidInputError(
            f'JointState.{field}: expected one value per name ({len(msg.name)}), '
            f'got {len(values)}')
    index = {n: i for i, n in enumerate(msg.name)}
    if len(index) != len(msg.name):
        raise InvalidInputError(f'JointState.name: expected distinct names, got '
                                f'{list(msg.name)}')
    missing = [n for n in names if n not in index]
    if missing:  # joints of other robots (joint_state_broadcaster) are ignored
        raise InvalidInputError(
            f'JointState.name: expected the joints {list(names)} (others are ignored), '
            f'missing {missing}')
    return check_finite(f'JointState.{field}',
                        np.array([values[index[n]] for n in names], dtype=float))


def read_joint_state(msg, names=JOINT_NAMES) -> tuple:
    """(q [rad], qdot [rad/s]) in the order of ``names``; raises InvalidInputError."""
    return _ordered(msg, 'position', names), _ordered(msg, 'velocity', names)


def read_effort(msg, names=JOINT_NAMES) -> np.ndarray:
    """Efforts [N m] in the order of ``names`` (the torque the sim applied, which the parameter
    level's estimator takes); raises InvalidInputError."""
    return _ordered(msg, 'effort', names)


def read_sample(codec, raw: bytes) -> tuple:
    """(stamp_ns, q, qdot) of a serialized JointState: the layout ``codec``
    (``puma_osc.ros.cdr.JointStateCodec``) knows is parsed directly, any other one deserialized
    and checked by ``read_joint_state``. Raises InvalidInputError when it is not a valid state."""
    sample = codec.parse(raw)
    if sample is not None:
        return sample
    msg = deserialize_message(raw, JointState)
    q, qdot = read_joint_state(msg)
    return stamp_to_ns(msg.header.stamp), q, qdot

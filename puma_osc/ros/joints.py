"""sensor_msgs/msg/JointState <-> arrays, for /joint_states and /joint_torques."""

import numpy as np
from sensor_msgs.msg import JointState

from puma_osc.core.errors import InvalidInputError
from puma_osc.core.robot import JOINT_NAMES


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
        arr = np.array(values, dtype=float)
        if not np.isfinite(arr).all():
            raise InvalidInputError(
                f'JointState.{field}: expected finite numbers, got {arr.tolist()}')
        return arr
    if len(values) != len(msg.name):
        raise InvalidInputError(
            f'JointState.{field}: expected one value per name ({len(msg.name)}), '
            f'got {len(values)}')
    index = {n: i for i, n in enumerate(msg.name)}
    if len(index) != len(msg.name) or set(index) != set(names):
        raise InvalidInputError(
            f'JointState.name: expected the joints {list(names)}, got {list(msg.name)}')
    arr = np.array([values[index[n]] for n in names], dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f'JointState.{field}: expected finite numbers, got {arr.tolist()}')
    return arr


def read_joint_state(msg, names=JOINT_NAMES) -> tuple:
    """(q [rad], qdot [rad/s]) in the order of ``names``; raises InvalidInputError."""
    return _ordered(msg, 'position', names), _ordered(msg, 'velocity', names)


def read_effort(msg, names=JOINT_NAMES) -> np.ndarray:
    """Efforts [N m] in the order of ``names``; raises InvalidInputError."""
    return _ordered(msg, 'effort', names)

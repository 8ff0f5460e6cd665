"""The servo's torque outputs and the ros2_control effort convention (no ROS).

``/joint_torques`` (sensor_msgs/JointState, stamped, names with the efforts) is what the sim
reads. A torque-controlled arm under ros2_control (gz_ros2_control in Gazebo, MuJoCo) is driven
through ``effort_controllers/JointGroupEffortController``: ``std_msgs/Float64MultiArray`` on
``/<controller>/commands``, ``data`` the efforts [N m] in the order of the controller's
``joints`` parameter, the layout ignored. That controller drops a command with a non-finite
value, fails and deactivates on a command of the wrong length, and holds the last command with
no time-out. The servo therefore never publishes such a command: ``check_command`` refuses it
before it is sent (the servo holds instead, see ``puma_osc.control.servo_loop``).

Symbols: Gamma (the paper's joint torques, eq. 7) is ``tau`` (6,) [N m] in the package's joint
order ``robot.JOINT_NAMES``; ``EffortOutputs.effort(tau)`` is Gamma in the controller's order.
"""

from dataclasses import dataclass
import re

import numpy as np

from puma_osc.core import robot
from puma_osc.core.errors import ConfigError, InvalidInputError

DEFAULT_JOINTS = ','.join(robot.JOINT_NAMES)
"""``effort_command_joints`` by default: the package's joints in their own order."""

RESERVED_TOPICS = ('/joint_torques', '/joint_states', '/osc/state', '/osc/dynamics',
                   '/osc/goal', '/osc/goal_status', '/osc/obstacles')
"""Topics of the package that carry another type: the effort command may not take them."""

_TOPIC = re.compile(r'^/?[A-Za-z_~{][A-Za-z0-9_{}~]*(/[A-Za-z_{][A-Za-z0-9_{}]*)*$')


def joint_order(joints: str) -> tuple:
    """The indices into ``robot.JOINT_NAMES`` of the comma-separated joint names ``joints``
    (the controller's ``joints`` order): ``effort[i] = tau[order[i]]``.

    Raises:
        ConfigError: not a permutation of the package's six joints.
    """
    names = [n.strip() for n in str(joints).split(',')]
    expected = list(robot.JOINT_NAMES)
    if sorted(names) != sorted(expected):
        raise ConfigError(f'effort_command_joints: expected the joints {expected} once each, '
                          f"in the order of the controller's joints parameter, comma "
                          f'separated; got {names}')
    return tuple(expected.index(n) for n in names)


def check_topic(topic: str) -> str:
    """``topic`` if it is '' (off) or a topic name the command may take; else ConfigError."""
    if topic == '':
        return topic
    if not _TOPIC.match(topic) or '//' in topic:
        raise ConfigError(f'effort_command_topic: expected a ROS topic name such as '
                          f"'/effort_controller/commands' (or '' for off), got {topic!r}")
    if ('/' + topic.lstrip('/')) in RESERVED_TOPICS:
        raise ConfigError(f'effort_command_topic: {topic!r} carries another message type in '
                          f"this package; expected the controller's command topic")
    return topic


def check_command(tau) -> np.ndarray:
    """``tau`` as (6,) float [N m] if it is a command a controller takes: six finite values.

    Raises:
        InvalidInputError: another length (the controller would fail and deactivate) or a
            non-finite value (it would drop it and keep the last command).
    """
    tau = np.asarray(tau, dtype=float)
    if tau.shape != (len(robot.JOINT_NAMES),):
        raise InvalidInputError(f'torque command: expected {len(robot.JOINT_NAMES)} values '
                                f'[N m], got shape {tau.shape}')
    if not np.isfinite(tau).all():
        raise InvalidInputError(f'torque command: expected finite values [N m], got '
                                f'{tau.tolist()}')
    return tau


@dataclass(frozen=True)
class EffortOutputs:
    """Where the servo's torques go.

    joint_torques: publish /joint_torques (JointState) [bool].
    topic: the Float64MultiArray command topic ('' = none).
    joints: the controller's joint names, in its order.
    order: indices into robot.JOINT_NAMES of ``joints`` (``joint_order``).
    """

    joint_torques: bool
    topic: str
    joints: tuple
    order: tuple

    @classmethod
    def from_values(cls, values: dict) -> 'EffortOutputs':
        """The outputs of the servo's checked parameter values (``publish_joint_torques``,
        ``effort_command_topic``, ``effort_command_joints``, ``clock_mode``).

        Raises:
            ConfigError: a bad topic or joint list, no output at all, or lockstep without
                /joint_torques (the lockstep sim advances on the stamped /joint_torques only).
        """
        topic = check_topic(values['effort_command_topic'])
        order = joint_order(values['effort_command_joints'])
        joint_torques = bool(values['publish_joint_torques'])
        if not joint_torques and not topic:
            raise ConfigError('publish_joint_torques false with no effort_command_topic: the '
                              'servo would publish no torque at all')
        if not joint_torques and values['clock_mode'] == 'lockstep':
            raise ConfigError('publish_joint_torques false in clock_mode lockstep: the '
                              'lockstep sim advances on the stamped /joint_torques only '
                              '(Float64MultiArray carries no stamp)')
        joints = tuple(robot.JOINT_NAMES[i] for i in order)
        return cls(joint_torques, topic, joints, order)

    def summary(self) -> str:
        """Where the torques go, for the start-up line."""
        parts = ['/joint_torques'] if self.joint_torques else []
        if self.topic:
            parts.append(f'{self.topic} (Float64MultiArray, {",".join(self.joints)})')
        return ', '.join(parts)

    def effort(self, tau: np.ndarray) -> 'np.ndarray | None':
        """The controller's ``data`` of a checked command tau (6,) [N m] (None: no topic)."""
        if not self.topic:
            return None
        return tau[list(self.order)]

"""Checking torque commands, and the bookkeeping of rejected ones (no ROS here).

A command is the ``name`` and ``effort`` lists of a ``/joint_torques`` JointState and its stamp
in integer nanoseconds, or the ``data`` of a Float64MultiArray in the order of the ``joints``
parameter (the ros2_control effort convention; no stamp). It is valid when it names the six
PUMA joints once each (any order), carries one finite effort per name, and its stamp does not
go backwards; the checks that depend on the clock mode (stale or future stamps in lockstep)
live in ``sim_bridge.core.lockstep`` and ``sim_bridge.core.realtime``.
"""

from dataclasses import dataclass, field

import numpy as np

from puma_osc.core.errors import InvalidInputError
from puma_osc.core.robot import JOINT_NAMES

# Why a command was rejected (the keys of the counters and of the throttled log).
REASONS = ('malformed', 'length', 'names', 'nonfinite', 'stamp_backwards', 'stamp_future',
           'too_old', 'error')


class CommandRejected(InvalidInputError):
    """A torque command is not valid; ``reason`` is one of ``REASONS``."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def torques_from_command(names, effort, joint_names=JOINT_NAMES) -> np.ndarray:
    """The efforts [N m] of a command in the order of ``joint_names``; raises CommandRejected."""
    names = list(names)
    effort = list(effort)
    if len(effort) != len(names):
        raise CommandRejected('length', f'expected one effort per name ({len(names)} names), '
                                        f'got {len(effort)} efforts')
    if len(names) != len(joint_names) or set(names) != set(joint_names):
        raise CommandRejected('names', f'expected the joints {list(joint_names)} once each '
                                       f'(any order), got {names}')
    index = {n: i for i, n in enumerate(names)}
    tau = np.array([effort[index[n]] for n in joint_names], dtype=float)
    if not np.all(np.isfinite(tau)):
        raise CommandRejected('nonfinite', f'expected finite efforts [N m], got {tau.tolist()}')
    return tau


def torques_from_array(data, joints=JOINT_NAMES) -> np.ndarray:
    """The efforts [N m] in the order of JOINT_NAMES of a Float64MultiArray command (the
    ros2_control effort convention: ``data`` in the order of ``joints``, no names, no stamp);
    raises CommandRejected: a wrong length is refused (JointGroupEffortController would fail
    and deactivate), a non-finite value dropped."""
    data = list(data)
    if len(data) != len(joints):
        raise CommandRejected('length', f'expected {len(joints)} efforts [N m] in the order of '
                                        f'joints {list(joints)}, got {len(data)}; refused')
    return torques_from_command(joints, data)


def check_stamp_order(stamp_ns: int, last_stamp_ns) -> None:
    """Raise CommandRejected when ``stamp_ns`` is older than the last accepted stamp."""
    if last_stamp_ns is not None and stamp_ns < last_stamp_ns:
        raise CommandRejected('stamp_backwards',
                              f'stamp {stamp_ns * 1e-9:.9f} s goes back from the last accepted '
                              f'{last_stamp_ns * 1e-9:.9f} s')


@dataclass
class RejectLog:
    """Counts rejected commands per reason and decides which rejections are logged.

    The first rejection of each reason is logged at once; later ones at most once every
    ``period`` seconds per reason, with the number suppressed in between.

    Attributes:
        period: minimum time between two log lines of the same reason [s].
        counts: rejections per reason since the start.
    """

    period: float = 1.0
    counts: dict = field(default_factory=lambda: {r: 0 for r in REASONS})
    _last: dict = field(default_factory=dict)
    _suppressed: dict = field(default_factory=dict)

    @property
    def total(self) -> int:
        """Rejected commands since the start [-]."""
        return sum(self.counts.values())

    def note(self, reason: str, message: str, now: float):
        """Count a rejection at time ``now`` [s]; return the line to log, or None."""
        self.counts[reason] = self.counts.get(reason, 0) + 1
        last = self._last.get(reason)
        if last is not None and now - last < self.period:
            self._suppressed[reason] = self._suppressed.get(reason, 0) + 1
            return None
        self._last[reason] = now
        suppressed = self._suppressed.pop(reason, 0)
        more = f' ({suppressed} more since the last report)' if suppressed else ''
        return (f'rejected command ({reason}): {message}{more}; '
                f'{self.counts[reason]} rejected for this reason so far')

    def summary(self) -> str:
        """'reason=n, ...' for the non-zero counters, or 'none'."""
        parts = [f'{r}={n}' for r, n in self.counts.items() if n]
        return ', '.join(parts) if parts else 'none'

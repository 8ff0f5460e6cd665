"""What a goal client sees of one move, from the servo's /osc/state records (no ROS).

``MoveWatch`` takes the records of one goal (its ``goal_seq``) as they come and says, at most
once, how the move ended:

- ``arrived``: the position error within ``tolerance_m`` and the orientation error within
  ``orientation_tolerance_rad`` *and* the tool settled there (speed at most
  ``settle_speed_mps``, orientation rate at most ``settle_rate_rads``): the first tick inside
  the tolerance can still move fast, so the error printed is the settled one;
- ``lost``: the servo held (status not tracking) for longer than ``hold_limit_s``, of its own
  time (the records' stamps: sim time in lockstep) or of the caller's clock (a servo whose
  joint states stopped repeats the last one's stamp), or no record came for
  ``silence_limit_s`` of the caller's clock (a servo that died publishes nothing);
- ``timeout`` is the caller's: it knows its deadline.

Between those it reports ``progress`` (distance, speed) or ``holding`` (the servo's reason)
for the caller to print. The records are dicts of arrays as ``puma_osc.ros.osc_msgs`` decodes
them: ``x``, ``x_tilde``, ``xdot`` (m,), ``status`` and ``goal_seq`` (1,), ``stamp_ns``.
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from puma_osc.core.status import Status

SETTLE_SPEED_MPS = 1e-3
"""[m/s] the tool's speed below which an arrival counts as settled."""
SETTLE_RATE_RADS = 1e-2
"""[rad/s] the orientation rate below which an arrival counts as settled."""
HOLD_LIMIT_S = 2.0
"""[s] of the servo's time a hold may last during a move before the client gives up."""
SILENCE_LIMIT_S = 5.0
"""[s] of the client's clock without any /osc/state before the servo counts as lost."""


@dataclass(frozen=True)
class MoveEvent:
    """``kind``: 'progress', 'holding', 'arrived' or 'lost'; the errors of the record that
    gave it (position [m], orientation [rad], speed [m/s]); ``reason`` for holding and lost."""

    kind: str
    position_error_m: float = math.nan
    orientation_error_rad: float = math.nan
    speed_mps: float = math.nan
    reason: str = ''


def record_errors(record) -> tuple:
    """(position error [m], orientation error [rad], speed [m/s], orientation rate [rad/s])
    of one /osc/state record (planar: x, z, pitch; spatial: xyz and three angles)."""
    m = record['x'].size
    pos, rot = (slice(0, 2), slice(2, 3)) if m == 3 else (slice(0, 3), slice(3, 6))
    tilde, xdot = record['x_tilde'], record['xdot']
    return (float(np.linalg.norm(tilde[pos])), float(np.linalg.norm(tilde[rot])),
            float(np.linalg.norm(xdot[pos])), float(np.linalg.norm(xdot[rot])))


def status_reason(status) -> str:
    """The servo's reason for a status value, without the 'hold: ' prefix."""
    try:
        label = Status(int(status)).label
    except ValueError:
        return f'status {status!r}'
    return label.removeprefix('hold: ')


class MoveWatch:
    """Watches the records of goal ``goal_seq`` until it arrives or the servo is lost."""

    def __init__(self, goal_seq: int, tolerance_m: float, now_s: float, *,
                 orientation_tolerance_rad: float, settle_speed_mps: float = SETTLE_SPEED_MPS,
                 settle_rate_rads: float = SETTLE_RATE_RADS, hold_limit_s: float = HOLD_LIMIT_S,
                 silence_limit_s: float = SILENCE_LIMIT_S):
        self.goal_seq = int(goal_seq)
        self.tolerance_m = float(tolerance_m)
        self.orientation_tolerance_rad = float(orientation_tolerance_rad)
        self.settle_speed_mps = float(settle_speed_mps)
        self.settle_rate_rads = float(settle_rate_rads)
        self.hold_limit_s = float(hold_limit_s)
        self.silence_limit_s = float(silence_limit_s)
        self.last_heard_s = float(now_s)
        self.hold_since_ns: Optional[int] = None
        self.hold_since_s: Optional[float] = None
        self.last: Optional[MoveEvent] = None

    def record(self, record, now_s: float) -> Optional[MoveEvent]:
        """One record (any goal's: the others only prove the servo alive); the event it makes
        for this goal, or None."""
        self.last_heard_s = float(now_s)
        if int(record['goal_seq'][0]) != self.goal_seq:
            return None
        status = int(record['status'][0])
        stamp = int(record['stamp_ns'])
        if status != Status.TRACKING:
            if self.hold_since_ns is None:
                self.hold_since_ns, self.hold_since_s = stamp, float(now_s)
            reason = status_reason(status)
            held_s = max((stamp - self.hold_since_ns) * 1e-9, float(now_s) - self.hold_since_s)
            if held_s > self.hold_limit_s:
                self.last = MoveEvent('lost', reason=f'the servo held for {held_s:.1f} s '
                                      f'({reason})')
            else:
                self.last = MoveEvent('holding', reason=reason)
            return self.last
        self.hold_since_ns = self.hold_since_s = None
        pos, rot, speed, rate = record_errors(record)
        inside = pos <= self.tolerance_m and rot <= self.orientation_tolerance_rad
        settled = speed <= self.settle_speed_mps and rate <= self.settle_rate_rads
        kind = 'arrived' if inside and settled else 'progress'
        self.last = MoveEvent(kind, pos, rot, speed)
        return self.last

    def silent(self, now_s: float) -> Optional[MoveEvent]:
        """'lost' when no record came for ``silence_limit_s`` [s] of the caller's clock."""
        quiet = float(now_s) - self.last_heard_s
        if quiet > self.silence_limit_s:
            return MoveEvent('lost', reason=f'no /osc/state from the servo for {quiet:.1f} s')
        return None

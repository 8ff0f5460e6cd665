"""What the servo is doing at a tick: the ``status`` field of ``/osc/state`` (one definition).

The values are part of the record's contract (docs/interfaces.md, Records): 0 means the law
ran and its torque was published; every other value is a hold (no torque published, so the
simulator's watchdog brakes the arm) or a wait.
"""

from enum import IntEnum


class Status(IntEnum):
    """The servo's state at a tick (``/osc/state`` ``status``)."""

    TRACKING = 0
    """The law ran; its torque was published."""
    HOLD_NO_DATA = 1
    """No fresh joint state or dynamics (older than their time-outs): no torque."""
    HOLD_SINGULAR = 2
    """cond(J) >= cond_hold, or the law gave a non-finite torque: no torque."""
    WAITING = 3
    """No dynamics received yet (lockstep: the tick is retried when they come)."""
    HOLD_UNAUTHORISED = 4
    """/osc/dynamics is not from the parameter node alone (command authority): every
    evaluation is refused, no torque."""
    HOLD_BAD_STATE = 5
    """The joint state is unusable for the coordinates (planar: the held joints 1 and 4 off
    0 rad): no torque, and goals are refused until a usable one comes."""

    HOLD_DELAY = 6
    """The loop's measured delay exceeds what the law tolerates even at its smallest
    bandwidth (``puma_osc.control.delay``): no torque."""
    HOLD_OVERSPEED = 7
    """The tool or a joint moves faster than its limit (``puma_osc.control.overspeed``): no
    torque until the arm has slowed down."""

    @property
    def label(self) -> str:
        """A short human-readable name, as the logs print it."""
        return _LABELS[self]


_LABELS = {
    Status.TRACKING: 'tracking',
    Status.HOLD_NO_DATA: 'hold: no fresh data',
    Status.HOLD_SINGULAR: 'hold: singular',
    Status.WAITING: 'waiting for dynamics',
    Status.HOLD_UNAUTHORISED: 'hold: dynamics from an unauthorised publisher',
    Status.HOLD_BAD_STATE: 'hold: joint states unusable',
    Status.HOLD_DELAY: 'hold: delay',
    Status.HOLD_OVERSPEED: 'hold: over-speed',
}

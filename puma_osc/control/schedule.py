"""When the servo ticks, and with which dynamics: the schedules as plain classes (no ROS).

The node hands every joint state and every evaluation of the parameter level to a schedule and
does what it answers (tick, re-send, wait, nothing); test_schedule.py drives them with scripted
message sequences (jitter, gaps, stamps going back, dynamics late, early, twice or never).

* ``DynamicsBuffer``: the last few evaluations of the parameter level, by stamp.
* ``RealtimeGrid`` (``realtime_trigger: joint_state``): tick on the first joint state at or
  after each period boundary of the stamps, within ``TRIGGER_SLACK_NS``; stay on that grid
  (next += period); resynchronise after a gap of a period or more, or when the stamps jump
  back by more than two periods (a restarted simulator).
* ``LockstepSchedule``: the sim publishes tick k (stamp t_k) and waits for the torque that
  answers it. The servo answers t_k with the dynamics of the latest parameter tick
  j <= t_k (``parameter_period`` grid), waiting for them up to a wall-clock limit (the node's
  timer calls ``on_wait_timeout``); a stamp it has answered is answered again with the same
  torque (the sim re-publishes while it waits: its state or our answer may have been lost);
  a stamp it held on is tried again; older stamps are stale. With ``start_on_goal`` no tick
  is answered before the first goal: the motion starts at t = 0 whatever the wall time.
"""

from dataclasses import dataclass

TRIGGER_SLACK_NS = 500_000
"""realtime_trigger joint_state: a joint state up to this much before a period boundary starts
the tick of that boundary (half a sample of the sim's 1 kHz stream) [ns]."""

KEEP_DYNAMICS = 8
"""Evaluations of the parameter level kept (lockstep needs the one of its tick's grid)."""


class DynamicsBuffer:
    """The last ``KEEP_DYNAMICS`` evaluations by stamp [ns], and the newest one."""

    def __init__(self, keep: int = KEEP_DYNAMICS):
        self.keep = keep
        self.by_stamp = {}
        self.latest = None

    def add(self, dyn):
        """Store an evaluation (any object with ``stamp_ns``)."""
        self.by_stamp[dyn.stamp_ns] = dyn
        if len(self.by_stamp) > self.keep:
            del self.by_stamp[min(self.by_stamp)]
        if self.latest is None or dyn.stamp_ns >= self.latest.stamp_ns:
            self.latest = dyn

    def exact(self, stamp_ns: int):
        """The evaluation of exactly this stamp, or None."""
        return self.by_stamp.get(stamp_ns)

    def at_or_before(self, stamp_ns: int):
        """The newest evaluation with a stamp <= ``stamp_ns``, or None."""
        older = [s for s in self.by_stamp if s <= stamp_ns]
        return self.by_stamp[max(older)] if older else None


class RealtimeGrid:
    """Which joint states start a tick (realtime_trigger joint_state); see the module doc."""

    def __init__(self, period_ns: int, slack_ns: int = TRIGGER_SLACK_NS):
        self.period_ns = int(period_ns)
        self.slack_ns = int(slack_ns)
        self.next_tick_ns = None

    def offer(self, stamp_ns: int) -> bool:
        """True if the joint state of ``stamp_ns`` starts a tick."""
        nxt = self.next_tick_ns
        if nxt is not None and stamp_ns < nxt - self.slack_ns:
            if stamp_ns < nxt - 2 * self.period_ns:  # the stamps jumped back (a sim restart)
                self.next_tick_ns = None
            else:
                return False
        if self.next_tick_ns is None or stamp_ns - self.next_tick_ns >= self.period_ns:
            self.next_tick_ns = stamp_ns + self.period_ns  # the first tick, or a gap: resync
        else:
            self.next_tick_ns += self.period_ns  # stay on the grid
        return True


@dataclass(frozen=True)
class Decision:
    """What the node must do now.

    kind:
        'none'        nothing;
        'before_goal' start_on_goal: keep the state (for goal checks), answer nothing yet
                      (``first`` is True the first time);
        'resend'      publish ``answer`` again (the sim asked again for an answered tick);
        'wait'        the tick's dynamics have not come: make sure the wait timer runs;
        'tick'        run the tick on ``state`` with ``dynamics`` (may be None or stale).
    """

    kind: str
    state: object = None
    dynamics: object = None
    answer: object = None
    first: bool = False
    late: bool = False  # 'tick' after the wait timed out


NOTHING = Decision('none')


class LockstepSchedule:
    """The lockstep servo's tick schedule (module docstring)."""

    def __init__(self, parameter_period_ns: int, start_on_goal: bool = False,
                 dynamics: DynamicsBuffer = None):
        self.parameter_period_ns = int(parameter_period_ns)
        self.start_on_goal = bool(start_on_goal)
        self.dynamics = dynamics if dynamics is not None else DynamicsBuffer()
        self.goal_seen = False
        self.first_state = None  # start_on_goal: (stamp, state) the sim waits on
        self.pending = None  # (stamp, state) waiting for its dynamics
        self.last_stamp = None  # the last tick answered or held
        self.last_answer = None  # what was published for it (None: held)

    def needed(self, stamp_ns: int) -> int:
        """Stamp of the latest parameter tick at or before ``stamp_ns`` [ns]."""
        return (stamp_ns // self.parameter_period_ns) * self.parameter_period_ns

    def on_state(self, stamp_ns: int, state) -> Decision:
        """A joint state of the lockstep sim."""
        if self.start_on_goal and not self.goal_seen:
            first = self.first_state is None
            self.first_state = (stamp_ns, state)  # the sim re-publishes it while it waits
            return Decision('before_goal', state=state, first=first)
        if self.last_stamp is not None and stamp_ns <= self.last_stamp:
            if stamp_ns < self.last_stamp:
                return NOTHING  # stale
            if self.last_answer is not None:
                return Decision('resend', answer=self.last_answer)  # the sim asked again
            # we held on this tick (holding does not advance the law): try it again
        elif self.pending is not None and self.pending[0] == stamp_ns:
            return NOTHING  # already waiting for this tick's dynamics
        self.pending = (stamp_ns, state)
        if self.dynamics.exact(self.needed(stamp_ns)) is not None:
            return self._take()
        return Decision('wait')

    def on_dynamics(self, dyn) -> Decision:
        """An evaluation of the parameter level (stored, then the pending tick if it waited
        for exactly this one)."""
        self.dynamics.add(dyn)
        if self.pending is not None and dyn.stamp_ns == self.needed(self.pending[0]):
            return self._take()
        return NOTHING

    def on_wait_timeout(self) -> Decision:
        """The wall-clock wait for a tick's dynamics ran out: go on with what there is."""
        if self.pending is None:
            return NOTHING
        d = self._take()
        return Decision('tick', d.state, d.dynamics, late=True)

    def on_goal_accepted(self) -> Decision:
        """A goal was accepted; the first one releases the state the sim waits on."""
        if self.goal_seen:
            return NOTHING
        self.goal_seen = True
        if self.first_state is None:
            return NOTHING
        stamp_ns, state = self.first_state
        self.first_state = None
        return self.on_state(stamp_ns, state)  # start at the tick the sim has waited on

    def answered(self, stamp_ns: int, answer):
        """The node ran the tick of ``stamp_ns`` and published ``answer`` (None: it held)."""
        self.last_stamp = stamp_ns
        self.last_answer = answer

    def _take(self) -> Decision:
        stamp_ns, state = self.pending
        self.pending = None
        dyn = self.dynamics.exact(self.needed(stamp_ns))
        if dyn is None:  # it did not come in time: the newest older one (maybe too old)
            dyn = self.dynamics.at_or_before(stamp_ns)
        return Decision('tick', state, dyn)

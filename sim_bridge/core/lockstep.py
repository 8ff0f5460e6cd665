"""The lockstep protocol of the sim: which tick it waits on, and what each event does to it.

Tick k has sim time t_k = k * period_ns. The sim publishes the state of tick k (and /clock =
t_k), then waits for the command stamped t_k (with an injected state delay, the stamp of the
older sample it published: ``expected_ns``): an older stamp is stale (an answer to a
re-published or earlier tick) and ignored, a newer one answers no published tick and is
rejected. The right answer is applied for one control period and tick k + 1 is published.
While waiting, the tick is re-published every ``republish_s`` wall seconds; once a controller
has answered once, a tick without an answer for ``timeout_s`` wall seconds advances with the
held command. Before the first answer it waits for ever (the arm is braked), so the stream
does not depend on how long the controllers take to start.

The wall times are given by the caller (``now`` [s], any monotonic clock); no clock is read
here, so a scripted sequence of events tests the protocol.
"""

from sim_bridge.core.commands import CommandRejected

NS = 1_000_000_000
ACCEPT, STALE = 'accept', 'stale'
ADVANCE, REPUBLISH = 'advance', 'republish'


class LockstepProtocol:
    """The tick the sim waits on and the lockstep counters (module docstring).

    Attributes:
        tick: the published tick k the sim waits on [-].
        started: a controller has answered once (the time-out applies from then on).
        timeouts: ticks advanced for want of an answer [-].
        republished: re-publications of a waiting tick [-].
        accepted: commands that answered their tick [-]; stale: answers to older ticks [-].
    """

    def __init__(self, period_ns: int, republish_s: float, timeout_s: float, now: float):
        self.period_ns = int(period_ns)
        self.republish_s = float(republish_s)
        self.timeout_s = float(timeout_s)
        self.tick = 0
        self.started = False
        self.timeouts = 0
        self.republished = 0
        self.accepted = 0
        self.stale = 0
        self.expected_ns = None  # the stamp published for the tick (None: t_k itself)
        self.waiting_since = self.last_publish = now

    @property
    def t_k_ns(self) -> int:
        """Sim time of the waiting tick, t_k = k * period [ns]."""
        return self.tick * self.period_ns

    def published(self, now: float):
        """The waiting tick was just published (first time): its wait starts now [s]."""
        self.waiting_since = self.last_publish = now

    def on_command(self, stamp_ns: int) -> str:
        """A valid command stamped ``stamp_ns``: ACCEPT (the caller applies it and advances)
        or STALE (ignored); a stamp of no published tick raises CommandRejected."""
        t_k = self.t_k_ns if self.expected_ns is None else self.expected_ns
        if stamp_ns < t_k:
            self.stale += 1
            return STALE
        if stamp_ns > t_k:
            raise CommandRejected('stamp_future', f'stamp {stamp_ns / NS:.9f} s answers no '
                                                  f'published tick (waiting for {t_k / NS:.9f} s)')
        self.accepted += 1
        self.started = True
        return ACCEPT

    def advance(self):
        """The held command was applied for one control period: wait on the next tick (the
        caller publishes it, then calls ``published``)."""
        self.tick += 1

    def on_timer(self, now: float) -> 'str | None':
        """The wall timer at ``now`` [s]: ADVANCE (counted in ``timeouts``; the caller
        advances), REPUBLISH (counted; the caller re-publishes the tick) or None."""
        if self.started and now - self.waiting_since >= self.timeout_s:
            self.timeouts += 1
            return ADVANCE
        if now - self.last_publish >= self.republish_s:
            self.republished += 1
            self.last_publish = now
            return REPUBLISH
        return None

    @property
    def timeout_worth_logging(self) -> bool:
        """The first time-out and every hundredth after it are logged."""
        return self.timeouts == 1 or self.timeouts % 100 == 0

"""Real time: the pacing of the physics by the wall clock, and the mailbox between threads.

``Pacer`` says when the next physics step is due: it sleeps to each deadline
next_t = t_0 + n dt, catches up (steps at once) when late, and when more than
``max_catch_up_s`` late drops the lag (an overrun: the deadline restarts from now). It keeps
the figures /sim/stats reports: overruns, dropped time, late steps, the largest lag. It also
says when step n was due (``step_time_ns`` = (n - 1) dt plus the lags dropped, in integer ns
from the first deadline): the time its sample is stamped with, however late the loop ran it
(REP 145: a sample is stamped with the time it was acquired). A dropped lag is a jump of the
stamps, not an offset they keep: samples are never older than their stamps say.

``DelayWindow`` collects the publication delays (publication time minus stamp) between two
/sim/stats records.

``Inbox`` carries what the executor thread hands the physics thread: the newest valid command,
a reset request and the command authority's verdict, each taken once per physics step. Stamps
of commands computed from a state before the last reset are stale; a stamp older than the last
accepted one is rejected.

The wall times are given by the caller (``now`` [s], time.perf_counter); nothing here reads a
clock or sleeps, so scripted sequences test both.
"""

from dataclasses import dataclass
import threading

from sim_bridge.core.commands import check_stamp_order


class Pacer:
    """Deadlines of the physics steps and the lateness figures (module docstring).

    Attributes:
        dt: physics step [s].
        max_catch_up_s: a larger lag is dropped instead of caught up [s].
        steps: physics steps taken [-].
        overruns: lags dropped [-]; dropped_s: their sum [s].
        late: steps taken more than one step late (caught up) [-].
        max_lag_s: the largest lag since the start [s]; window_lag_s: since ``take_window``.
    """

    def __init__(self, dt: float, max_catch_up_s: float):
        self.dt = float(dt)
        self.dt_ns = round(self.dt * 1e9)
        self.max_catch_up_s = float(max_catch_up_s)
        self.next_t = None
        self.steps = 0
        self.overruns = 0
        self.dropped_s = 0.0
        self.dropped_ns = 0  # the same in whole ns (the stamps follow it)
        self.late = 0
        self.max_lag_s = 0.0
        self.window_lag_s = 0.0

    def start(self, now: float):
        """The first step is due at ``now`` [s]."""
        self.next_t = now

    def due(self, now: float) -> float:
        """0.0 when a step is due at ``now`` [s] (counted, and the next deadline set); else
        how long to sleep until it is [s]."""
        if now < self.next_t:
            return self.next_t - now
        lag = now - self.next_t
        if lag > self.max_catch_up_s:
            self.overruns += 1
            self.dropped_s += lag
            self.dropped_ns += round(lag * 1e9)
            self.next_t = now
        elif lag > self.dt:
            self.late += 1
        self.max_lag_s = max(self.max_lag_s, lag)
        self.window_lag_s = max(self.window_lag_s, lag)
        self.next_t += self.dt
        self.steps += 1
        return 0.0

    @property
    def step_time_ns(self) -> int:
        """When the step just taken was due, from the first deadline [ns]: (steps - 1) dt plus
        the lags dropped (the stamp of its sample, on the caller's clock). The dropped time
        is time that passed without physics: the stamps jump over it, so that they never
        trail the clock they are read against (a lasting offset would read as a delay)."""
        return (self.steps - 1) * self.dt_ns + self.dropped_ns

    def take_window(self) -> float:
        """The largest lag since the last call [s] (then 0 again)."""
        lag, self.window_lag_s = self.window_lag_s, 0.0
        return lag


class DelayWindow:
    """Publication delays [ns] between two ``take`` calls (one thread adds, another takes;
    one lock). At most ``limit`` are kept per window (the newest dropped beyond)."""

    def __init__(self, limit: int = 100_000):
        self._lock = threading.Lock()
        self._delays = []
        self.limit = int(limit)

    def add(self, delay_ns: int):
        with self._lock:
            if len(self._delays) < self.limit:
                self._delays.append(delay_ns)

    def take(self) -> tuple:
        """(p50, max) of the delays since the last call [ms] ((0.0, 0.0) without any)."""
        with self._lock:
            d, self._delays = self._delays, []
        if not d:
            return 0.0, 0.0
        d.sort()
        n = len(d)
        p50 = d[n // 2] if n % 2 else 0.5 * (d[n // 2 - 1] + d[n // 2])
        return p50 * 1e-6, d[-1] * 1e-6


NO_PAYLOAD = 'release'
"""``Inbox.request_payload`` value that releases the payload attached during the run."""


@dataclass
class Taken:
    """What one physics step takes from the Inbox: ``command`` (tau, receipt time, stamp) or
    None,
    ``reset`` (a threading.Event to set once done) or None, ``intruder`` (brakes on),
    ``payload`` ((mass, com) to attach, NO_PAYLOAD to release, or None: no change)."""

    command: 'tuple | None'
    reset: 'threading.Event | None'
    intruder: bool
    payload: 'tuple | str | None' = None


class Inbox:
    """The executor thread's side (``offer``, ``request_reset``, ``intruded``) and the
    physics thread's (``take``, ``reset_done``) of the real-time hand-over, under one lock.

    Attributes:
        accepted: commands handed over [-]; stale: commands from before the last reset [-].
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._command = None
        self._reset = None
        self._intruder = False
        self._payload = None
        self._last_stamp_ns = None
        self._min_stamp_ns = 0
        self.accepted = 0
        self.stale = 0

    def offer(self, tau, stamp_ns: int, now: float) -> bool:
        """A valid command stamped ``stamp_ns`` received at ``now`` [s]: True if handed over
        (it replaces one not yet taken), False if stale; CommandRejected if its stamp goes
        back from the last accepted one."""
        with self._lock:
            if stamp_ns < self._min_stamp_ns:
                self.stale += 1  # computed from a state before the last reset
                return False
            check_stamp_order(stamp_ns, self._last_stamp_ns)
            self._last_stamp_ns = stamp_ns
            self.accepted += 1
            self._command = (tau, now, stamp_ns)
            return True

    def request_reset(self, done: threading.Event):
        """Ask the physics thread for a reset; it sets ``done`` once the plant is reset."""
        with self._lock:
            self._reset = done

    def intruded(self):
        """The command authority broke: drop the waiting command, brakes on at the next
        step."""
        with self._lock:
            self._command = None
            self._intruder = True

    def request_payload(self, payload):
        """Attach ``payload`` ((mass [kg], com [m])) or release (NO_PAYLOAD) at the next
        step; replaces a request not yet taken."""
        with self._lock:
            self._payload = payload

    def take(self) -> Taken:
        """Everything waiting, once (physics thread)."""
        with self._lock:
            taken = Taken(self._command, self._reset, self._intruder, self._payload)
            self._command, self._reset, self._intruder, self._payload = None, None, False, None
        return taken

    def reset_done(self, min_stamp_ns: int):
        """The plant was reset: commands stamped before ``min_stamp_ns`` are stale, and the
        one that came meanwhile is dropped."""
        with self._lock:
            self._command = None
            self._min_stamp_ns = int(min_stamp_ns)

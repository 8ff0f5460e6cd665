"""The sim's brakes: when they are on, what releases them, and the watchdog that trips them.

The brakes hold every joint at start, after a reset, while the command authority is broken,
and when no valid command came for ``timeout`` (the watchdog: a trip, counted); the next
valid command releases them. Times are in the caller's unit, the same for ``timeout`` and
every ``now``: wall seconds in realtime, sim-time nanoseconds (integers, so the trip falls on
the same physics step in every run) in lockstep. The plant's brakes follow what this says;
no clock is read here.
"""


class Watchdog:
    """The state of the brakes and the command watchdog (module docstring).

    Attributes:
        timeout: the longest time without a valid command before the brakes go on.
        brakes_on: every joint is braked.
        last_valid: time of the last valid command (None before the first).
        trips: watchdog trips since the start [-] (resets and the authority not counted).
    """

    def __init__(self, timeout):
        self.timeout = timeout
        self.brakes_on = True
        self.last_valid = None
        self.trips = 0

    def command(self, now) -> bool:
        """A valid command is applied at ``now``; True if it released the brakes."""
        self.last_valid = now
        released, self.brakes_on = self.brakes_on, False
        return released

    def check(self, now):
        """Before a physics step at ``now``: the age of the last valid command if it is
        ``timeout`` or older and the brakes were off (they are on now: a trip), else None."""
        if self.brakes_on or self.last_valid is None:
            return None
        age = now - self.last_valid
        if age < self.timeout:
            return None
        self.brakes_on = True
        self.trips += 1
        return age

    def engage(self) -> bool:
        """Brakes on for a reason other than the watchdog (reset, command authority); True if
        they were off."""
        was_off, self.brakes_on = not self.brakes_on, True
        return was_off


class Brakes:
    """The plant's brakes driven by a Watchdog: each method acts on the plant and returns the
    line to log (or None). ``clock`` names the watchdog's time ('sim' or 'wall') and
    ``seconds`` converts its unit to seconds."""

    def __init__(self, plant, timeout, clock: str, seconds: float, timeout_s: float,
                 max_age_ns: 'int | None' = None):
        self.plant = plant
        self.watchdog = Watchdog(timeout)
        self.clock = clock
        self.seconds = seconds
        self.timeout_s = timeout_s
        self.max_age_ns = max_age_ns  # the command-age bound (None: not checked)
        self.held_stamp_ns = None  # the stamp of the command in force
        self.age_trips = 0  # brakes put on because the command in force got too old [-]

    def apply(self, tau, now, stamp_ns: 'int | None' = None) -> 'str | None':
        """Hold a valid command received at ``now`` (answering the joint state of
        ``stamp_ns``); it releases the brakes if they are on."""
        self.held_stamp_ns = stamp_ns
        self.plant.set_command(tau)
        if self.watchdog.command(now):
            self.plant.release_brakes()
            return f'brakes released by a valid command (sim time {self.plant.time:.3f} s)'
        return None

    def check(self, now) -> 'str | None':
        """Before a physics step at ``now``: brakes on if the last valid command is too old."""
        age = self.watchdog.check(now)
        if age is None:
            return None
        self.plant.engage_brakes()
        return (f'brakes on: no valid command for {age * self.seconds:.3f} s (command_timeout_s '
                f'{self.timeout_s:g} s, {self.clock} time), sim time {self.plant.time:.3f} s; '
                'a fresh command releases them')

    def check_age(self, stamp_now_ns: int) -> 'str | None':
        """Before a physics step whose sample is stamped ``stamp_now_ns``: brakes on if the
        command in force answers a joint state older than ``max_age_ns``."""
        if self.max_age_ns is None or self.held_stamp_ns is None or self.watchdog.brakes_on:
            return None
        age = stamp_now_ns - self.held_stamp_ns
        if age <= self.max_age_ns:
            return None
        self.watchdog.engage()
        self.age_trips += 1
        self.plant.engage_brakes()
        return (f'brakes on: the command in force answers a joint state {age / 1e6:.1f} ms old '
                f'(command_max_age_s {self.max_age_ns / 1e9:g} s), sim time '
                f'{self.plant.time:.3f} s; a fresh command releases them')

    def intruder(self, commander: str) -> 'str | None':
        """The command authority broke: brakes on (said once, while they were off)."""
        if not self.watchdog.engage():
            return None
        self.plant.engage_brakes()
        return (f'brakes on: /joint_torques is not from {commander} alone (command '
                f'authority), sim time {self.plant.time:.3f} s; commands are refused until '
                'the intruder has left')

    def reset(self) -> str:
        """Initial pose, at rest, brakes on."""
        self.plant.reset()
        self.watchdog.engage()
        return ('reset: initial pose, at rest, brakes on until the next valid command (sim '
                f'time {self.plant.time:.3f} s)')

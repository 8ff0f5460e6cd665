"""State changes logged once per change, and throttled when they flap (no ROS).

A servo that holds and resumes on every other tick of a loaded machine, or a sim whose brakes
go on and off with it, would write a line per change (hundreds a minute). ``ChangeLog`` lets
a change into a state through at once unless that state was logged within the last
``period_s`` (so a new state is always said when it comes, and a flapping pair of states gives
a line each per period); the changes held back are counted, and the newest of them is
remembered, so that ``flush`` (called periodically) says where the state ended and how many
changes were not logged:

    holding (hold: no fresh data): dynamics are 70 ms old
    ... (a second later, from flush)
    now: resuming control (fresh data); 14 changes not logged in the last 1.0 s
"""

from dataclasses import dataclass, field
from typing import Optional

PERIOD_S = 1.0
"""[s] the shortest time between two lines of one key."""


@dataclass
class _Key:
    logged_s: dict = field(default_factory=dict)  # state -> when a change into it was logged
    suppressed: int = 0
    newest: Optional[tuple] = None  # (level, text) of the newest change not logged
    since_s: float = 0.0  # when the first change not logged came


class ChangeLog:
    """Throttles the lines of state changes per key (see the module docstring)."""

    def __init__(self, period_s: float = PERIOD_S):
        self.period_s = float(period_s)
        self._keys = {}

    def offer(self, key: str, state, level: str, text: str, now_s: float) -> Optional[tuple]:
        """A change of ``key`` into ``state``: (level, line) to log now, or None when it is
        counted instead (``state`` was logged less than ``period_s`` ago)."""
        k = self._keys.setdefault(key, _Key())
        last = k.logged_s.get(state)
        if last is not None and now_s - last < self.period_s:
            if not k.suppressed:
                k.since_s = now_s
            k.suppressed += 1
            k.newest = (level, text)
            return None
        k.logged_s[state] = now_s
        if k.suppressed:
            line = f'{text} ({self._count(k.suppressed)} before it not logged)'
            k.suppressed, k.newest = 0, None
            return level, line
        return level, text

    def flush(self, now_s: float) -> list:
        """(level, line) for each key with changes not logged for at least ``period_s``: its
        newest state and how many changes were not logged."""
        out = []
        for k in self._keys.values():
            if k.suppressed and now_s - k.since_s >= self.period_s:
                level, text = k.newest
                out.append((level, f'now: {text}; {self._count(k.suppressed)} not logged in '
                                   f'the last {now_s - k.since_s:.1f} s'))
                k.suppressed, k.newest = 0, None
        return out

    @staticmethod
    def _count(n: int) -> str:
        return f'{n} change' if n == 1 else f'{n} changes'

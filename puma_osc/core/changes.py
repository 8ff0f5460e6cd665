"""State changes logged once per change, and throttled when they flap (no ROS).

A servo that holds and resumes on every other tick of a loaded machine, or a sim whose brakes
go on and off with it, would write a line per change (hundreds a minute). ``ChangeLog`` lets
a change through when the last line of its key is at least ``period_s`` old; the changes in
between are counted, and the newest of them is remembered, so that ``flush`` (called
periodically) says where the state ended and how many changes were not logged:

    holding (hold: no fresh data): dynamics are 70 ms old
    ... (a second later, from flush)
    now: resuming control (fresh data); 14 changes not logged in the last 1.0 s
"""

from dataclasses import dataclass
from typing import Optional

PERIOD_S = 1.0
"""[s] the shortest time between two lines of one key."""


@dataclass
class _Key:
    last_s: float
    suppressed: int = 0
    newest: Optional[tuple] = None  # (level, text) of the newest change not logged


class ChangeLog:
    """Throttles the lines of state changes per key (see the module docstring)."""

    def __init__(self, period_s: float = PERIOD_S):
        self.period_s = float(period_s)
        self._keys = {}

    def offer(self, key: str, level: str, text: str, now_s: float) -> Optional[tuple]:
        """A change: (level, line) to log now, or None when it is counted instead."""
        k = self._keys.get(key)
        if k is None or now_s - k.last_s >= self.period_s:
            line = text if k is None or not k.suppressed else \
                f'{text} ({self._count(k.suppressed)} before it not logged)'
            self._keys[key] = _Key(now_s)
            return level, line
        k.suppressed += 1
        k.newest = (level, text)
        return None

    def flush(self, now_s: float) -> list:
        """(level, line) for each key whose changes were counted and whose period is over:
        its newest state and how many changes were not logged."""
        out = []
        for k in self._keys.values():
            if k.suppressed and now_s - k.last_s >= self.period_s:
                level, text = k.newest
                out.append((level, f'now: {text}; {self._count(k.suppressed)} not logged in '
                                   f'the last {now_s - k.last_s:.1f} s'))
                k.last_s, k.suppressed, k.newest = now_s, 0, None
        return out

    @staticmethod
    def _count(n: int) -> str:
        return f'{n} change' if n == 1 else f'{n} changes'

"""State changes logged once per change, throttled when they flap (puma_osc.core.changes)."""

import pytest

from puma_osc.core.changes import ChangeLog

pytestmark = pytest.mark.pure


def test_a_flapping_state_gives_a_line_per_state_and_period_and_its_final_state():
    """300 hold/resume changes in 10 s give at most a line per state and second (plus the
    flushes), and the last flush says the newest state with the count not logged."""
    log = ChangeLog(period_s=1.0)
    lines = []
    for i in range(300):
        now = i / 30.0
        state = 'hold' if i % 2 == 0 else 'tracking'
        text = 'holding (hold: no fresh data)' if state == 'hold' else 'resuming control'
        got = log.offer('state', state, 'warning', text, now)
        if got:
            lines.append((now, got[1]))
        lines += [(now, line) for _, line in log.flush(now)]
    assert 10 <= len(lines) <= 3 * 11
    holds = [t for t, line in lines if line.startswith('holding')]
    assert all(b - a >= 1.0 - 1e-9 for a, b in zip(holds, holds[1:], strict=False))
    assert sum('not logged' in line for _, line in lines) >= 9


def test_flush_says_where_a_burst_ended_once_its_period_is_over():
    """Changes held back are said by flush, with their count, once the first of them is a
    period old: the newest state, not the first."""
    log = ChangeLog(period_s=1.0)
    log.offer('s', 'hold', 'warning', 'holding', 0.0)
    log.offer('s', 'tracking', 'info', 'resuming', 0.1)
    assert log.offer('s', 'hold', 'warning', 'holding', 0.2) is None
    assert log.offer('s', 'tracking', 'info', 'resuming at last', 0.3) is None
    assert log.flush(1.0) == []
    assert log.flush(1.3) == [('info', 'now: resuming at last; 2 changes not logged in the '
                                       'last 1.1 s')]
    assert log.flush(5.0) == []


def test_a_new_state_is_logged_at_once_and_keys_are_independent():
    """A change into a state not logged within the period comes through at once, however
    recent the last line; another key is not throttled by the first."""
    log = ChangeLog(period_s=1.0)
    assert log.offer('servo', 'wait', 'warning', 'waiting', 0.0) == ('warning', 'waiting')
    assert log.offer('servo', 'hold', 'warning', 'holding', 0.1) == ('warning', 'holding')
    assert log.offer('brakes', 'on', 'info', 'brakes on', 0.1) == ('info', 'brakes on')
    assert log.offer('servo', 'tracking', 'info', 'resuming', 5.0) == ('info', 'resuming')
    assert log.flush(10.0) == []


def test_a_change_after_a_counted_burst_says_how_many_came_before():
    """The first line after counted changes says how many were not logged."""
    log = ChangeLog(period_s=1.0)
    log.offer('s', 'a', 'info', 'a', 0.0)
    log.offer('s', 'b', 'info', 'b', 0.1)
    assert log.offer('s', 'a', 'info', 'a', 0.2) is None
    assert log.offer('s', 'b', 'info', 'b', 0.4) is None
    assert log.offer('s', 'a', 'info', 'a again', 1.5) == \
        ('info', 'a again (2 changes before it not logged)')

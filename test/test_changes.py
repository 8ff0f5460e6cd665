"""State changes logged once per change, throttled when they flap (puma_osc.core.changes)."""

import pytest

from puma_osc.core.changes import ChangeLog

pytestmark = pytest.mark.pure


def test_a_flapping_state_gives_one_line_per_period_and_its_final_state():
    """300 hold/resume changes in 10 s give at most one line per second, and every period
    ends by saying the newest state with the count of changes not logged."""
    log = ChangeLog(period_s=1.0)
    lines = []
    for i in range(300):
        now = i / 30.0
        text = 'holding (hold: no fresh data)' if i % 2 == 0 else 'resuming control'
        got = log.offer('state', 'warning', text, now)
        if got:
            lines.append((now, got[1]))
        lines += [(now, line) for _, line in log.flush(now)]
    assert len(lines) <= 2 * 11
    times = [t for t, _ in lines]
    assert all(b - a >= 1.0 - 1e-9 for a, b in zip(times[::2], times[2::2], strict=False))
    assert sum('not logged' in line for _, line in lines) >= 9
    final = log.flush(100.0)
    assert final and final[0][1].startswith('now: resuming control')


def test_a_rare_change_is_logged_at_once_and_keys_are_independent():
    """Changes further apart than the period are each logged as they are; another key is not
    throttled by the first."""
    log = ChangeLog(period_s=1.0)
    assert log.offer('servo', 'warning', 'holding', 0.0) == ('warning', 'holding')
    assert log.offer('brakes', 'info', 'brakes on', 0.1) == ('info', 'brakes on')
    assert log.offer('servo', 'info', 'resuming', 5.0) == ('info', 'resuming')
    assert log.flush(10.0) == []


def test_a_change_after_a_counted_burst_says_how_many_came_before():
    """The first line after counted changes says how many were not logged."""
    log = ChangeLog(period_s=1.0)
    log.offer('s', 'info', 'a', 0.0)
    assert log.offer('s', 'info', 'b', 0.2) is None
    assert log.offer('s', 'info', 'c', 0.4) is None
    assert log.offer('s', 'info', 'd', 1.5) == ('info', 'd (2 changes before it not logged)')

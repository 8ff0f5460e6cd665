"""What a goal client sees of a move (puma_osc.core.arrival), on scripted /osc/state records."""

import numpy as np
import pytest

from puma_osc.core.arrival import MoveWatch, record_errors, status_reason
from puma_osc.core.status import Status

pytestmark = pytest.mark.pure
NS = 1_000_000_000


def rec(stamp_s, x_tilde, xdot, status=Status.TRACKING, seq=1):
    """A planar record: x_tilde and xdot (3,), status, goal_seq."""
    return {'x': np.zeros(3), 'x_tilde': np.asarray(x_tilde, float),
            'xdot': np.asarray(xdot, float), 'status': np.array([float(status)]),
            'goal_seq': np.array([float(seq)]), 'stamp_ns': int(round(stamp_s * NS))}


def watch(**kw):
    return MoveWatch(1, 1e-3, 0.0, orientation_tolerance_rad=0.01, **kw)


def test_inside_the_tolerance_but_moving_is_not_arrived():
    """The first tick inside the tolerance at 0.2 m/s is progress; the settled tick arrives
    and reports the settled error, not the first one."""
    w = watch()
    assert w.record(rec(1.00, [8.6e-4, 0, 0], [0.2, 0, 0]), 1.0).kind == 'progress'
    done = w.record(rec(1.30, [1e-12, 0, 0], [2e-4, 0, 0]), 1.3)
    assert done.kind == 'arrived'
    assert done.position_error_m == pytest.approx(1e-12)


def test_a_hold_is_reported_with_its_reason_and_lost_past_the_limit():
    """Hold records give 'holding' with the servo's reason (no NaN), and 'lost' once the hold
    lasted longer than the limit of the servo's own time; a tracking tick resets the count."""
    w = watch(hold_limit_s=0.5)
    e = w.record(rec(1.0, [np.nan] * 3, [np.nan] * 3, Status.HOLD_NO_DATA), 1.0)
    assert e.kind == 'holding' and e.reason == 'no fresh data'
    assert w.record(rec(1.4, [0.1, 0, 0], [0, 0, 0], Status.HOLD_NO_DATA), 1.4).kind == \
        'holding'
    assert w.record(rec(1.45, [0.1, 0, 0], [0.1, 0, 0]), 1.45).kind == 'progress'
    assert w.record(rec(1.5, [0.1, 0, 0], [0, 0, 0], Status.HOLD_SINGULAR), 1.5).kind == \
        'holding'
    lost = w.record(rec(2.01, [0.1, 0, 0], [0, 0, 0], Status.HOLD_SINGULAR), 2.01)
    assert lost.kind == 'lost' and 'singular' in lost.reason and '0.5 s' in lost.reason


def test_a_hold_on_a_repeated_stamp_is_timed_on_the_callers_clock():
    """A servo whose joint states stopped repeats the last stamp in its hold records: the
    hold is then timed on the caller's clock."""
    w = watch(hold_limit_s=1.0)
    for now in (1.0, 1.5, 2.0):
        assert w.record(rec(1.0, [0.1, 0, 0], [0, 0, 0], Status.HOLD_NO_DATA), now).kind == \
            'holding'
    assert w.record(rec(1.0, [0.1, 0, 0], [0, 0, 0], Status.HOLD_NO_DATA), 2.1).kind == 'lost'


def test_silence_counts_on_the_callers_clock_and_other_goals_keep_it_alive():
    """No record for longer than the silence limit: lost; a record of another goal (the
    servo is alive) resets the silence but makes no event."""
    w = watch(silence_limit_s=2.0)
    assert w.silent(1.9) is None
    assert w.record(rec(0.0, [0.1, 0, 0], [0, 0, 0], seq=7), 1.9) is None
    assert w.silent(3.8) is None
    lost = w.silent(4.0)
    assert lost.kind == 'lost' and 'no /osc/state' in lost.reason


def test_errors_of_planar_and_spatial_records():
    """Position, orientation, speed and rate split as the coordinates are laid out."""
    planar = rec(0, [3e-3, 4e-3, 0.02], [0.3, 0.4, 0.5])
    assert record_errors(planar) == pytest.approx((5e-3, 0.02, 0.5, 0.5))
    spatial = {'x': np.zeros(6), 'x_tilde': np.array([0, 3, 4, 0, 0, 1.0]),
               'xdot': np.array([1.0, 0, 0, 0, 2, 0])}
    assert record_errors(spatial) == pytest.approx((5.0, 1.0, 1.0, 2.0))


def test_status_reason_drops_the_hold_prefix_and_names_unknown_values():
    """Every status has a reason without 'hold: '; an unknown value is named as such."""
    for s in Status:
        assert not status_reason(s).startswith('hold: ')
    assert status_reason(Status.HOLD_UNAUTHORISED).startswith('dynamics from')
    assert status_reason(99) == 'status 99'

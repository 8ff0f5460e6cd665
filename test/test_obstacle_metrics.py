"""Metrics of a motion among obstacles (puma_osc.studies.obstacles.metrics), scripted."""

import numpy as np
import pytest

from puma_osc.analysis.metrics import ServoSeries
from puma_osc.studies.obstacles.metrics import OBSTACLE_METRIC_KEYS, obstacle_metrics

pytestmark = pytest.mark.pure

MS = 1_000_000


def _series(n=101, stall_from=None, hold_last=0):
    """Ticks every 10 ms; goal accepted at tick 1; the task point moves 0.3 m down in Z over
    50 ticks, then stays at the goal; the last ``hold_last`` ticks have no x (holds)."""
    stamps = np.arange(n, dtype=np.int64) * 10 * MS
    z = np.concatenate([np.full(1, 0.879), np.linspace(0.879, 0.579, 50),
                        np.full(n - 51, 0.579)])
    x = np.column_stack([np.full(n, 0.671), z, np.full(n, np.pi / 2)])
    x[n - hold_last:] = np.nan
    goal = np.tile([0.671, 0.579, np.pi / 2], (n, 1))
    tau = np.zeros((n, 6))
    tau[20, 1] = 93.2  # half of joint 2's peak torque
    stall = np.zeros((n, 1))
    if stall_from is not None:
        stall[stall_from:] = 1
    return ServoSeries(stamps, {
        'x': x, 'x_goal': goal, 'xdot': np.zeros((n, 3)), 'tau': tau,
        'goal_seq': np.r_[0, np.ones(n - 1)][:, None], 'saturated': np.zeros((n, 1)),
        'stall': stall, 'obstacle_rho': np.full((n, 16), np.nan),
        'status': np.zeros((n, 1))})


def test_metrics_of_a_clean_run():
    """Clearance from the sim's samples in the window, arrival time, path length, torques."""
    s = _series()
    c_stamps = np.arange(0, 1001, 10) * MS
    c = np.full(c_stamps.size, 0.06)
    c[30] = 0.031
    m = obstacle_metrics(s, c_stamps, c, rho_0=0.05, window_s=0.8, label='x')
    assert list(m) == list(OBSTACLE_METRIC_KEYS)
    assert m['min_clearance_m'] == pytest.approx(0.031)
    assert m['min_clearance_over_rho_0'] == pytest.approx(0.62)
    assert not m['contact'] and m['arrived'] and not m['stalled']
    assert m['duration_s'] == pytest.approx(0.49)  # tick 50, 0.49 s after the goal's first
    assert m['path_length_m'] == pytest.approx(0.3)
    assert m['peak_torque_fraction'] == pytest.approx(0.5)
    assert m['final_error_m'] == pytest.approx(0.0)


def test_contact_stall_and_holds_at_the_end():
    """A sample <= 0 is a contact; a stall field > 0 is a stall; the ticks without x at the
    end (the sim stopped) are left out of the final error and the arrival."""
    s = _series(stall_from=80, hold_last=5)
    c_stamps = np.arange(0, 1001, 10) * MS
    c = np.full(c_stamps.size, 0.04)
    c[40] = -0.002
    m = obstacle_metrics(s, c_stamps, c, [(900 * MS, 'stalled', 'here')], rho_0=0.05,
                         window_s=2.0)
    assert m['contact'] and m['min_clearance_m'] == pytest.approx(-0.002)
    assert m['stalled'] and m['stall_s'] == pytest.approx(0.21)  # ticks 80..100
    assert m['stall_events'] == [[pytest.approx(0.89), 'stalled', 'here']]
    assert m['arrived'] and m['final_error_m'] == pytest.approx(0.0)


def test_the_window_bounds_everything():
    """Samples after the window do not count: a late contact is outside it."""
    s = _series()
    c_stamps = np.arange(0, 1001, 10) * MS
    c = np.full(c_stamps.size, 0.04)
    c[-1] = -0.01
    m = obstacle_metrics(s, c_stamps, c, rho_0=0.05, window_s=0.5)
    assert not m['contact'] and m['min_clearance_m'] == pytest.approx(0.04)

"""What a link costs and what a cut does, on scripted records (no ROS); the fidelity targets."""

from types import SimpleNamespace

import numpy as np
import pytest

from puma_osc.analysis import fidelity
from puma_osc.analysis.analyze import sim_stats_from_messages
from puma_osc.core.status import Status
from puma_osc.ros.records import encode_record, ns_to_stamp_fields
from puma_osc.studies.two_hosts import link_metrics
from sim_bridge.core.report import SimFigures

pytestmark = pytest.mark.pure

MS = 1_000_000


def test_a_hold_on_stale_dynamics_and_its_end_are_timed_from_the_cut():
    """Tracking until 60 ms after the cut, holding (status 1) until 100 ms after the link came
    back: hold 60 ms after down, fresh dynamics 100 ms after up; a hold later than one second
    after up is not the cut's."""
    stamps = np.arange(0, 3000, 10) * MS
    down, up = 500 * MS, 1000 * MS
    status = np.where((stamps >= 560 * MS) & (stamps < 1100 * MS), Status.HOLD_NO_DATA,
                      Status.TRACKING)
    age = np.where(status == Status.TRACKING, 0.01, 0.3)
    h = link_metrics.hold_after_cut(stamps, status, age, down, up)
    assert h['held'] and h['hold_statuses'] == [Status.HOLD_NO_DATA]
    assert h['hold_after_down_ms'] == 60.0 and h['fresh_after_up_ms'] == 100.0
    assert h['hold_ms'] == 540.0 and h['age_at_resume_ms'] == 10.0
    assert h['last_age_before_hold_ms'] == 10.0 and h['age_at_hold_ms'] == 300.0
    late = np.where(stamps >= 2500 * MS, Status.HOLD_NO_DATA, Status.TRACKING)
    assert not link_metrics.hold_after_cut(stamps, late, age, down, up)['held']


def test_braking_finds_a_jump_but_not_a_gap_in_the_bag():
    """A step of 0.05 rad between two 1 ms samples is a jump; the same change across a 500 ms
    hole of the bag is not; a braked arm has zero speed."""
    st = np.arange(0, 1000) * MS
    q = np.zeros((1000, 6))
    q[:, 1] = np.minimum(st, 400 * MS) * 1e-9 * 0.5  # moves at 0.5 rad/s, stops at 400 ms
    qdot = np.zeros((1000, 6))
    qdot[st < 400 * MS, 1] = 0.5
    b = link_metrics.braking(st, q, qdot, 450 * MS, 900 * MS, 100 * MS)
    assert b['max_speed_braked_rad_s'] == 0.0
    assert b['max_step_rad'] <= 0.5e-3 + 1e-12 and b['max_step_moving_rad'] > 0
    jumped = q.copy()
    jumped[600:, 1] += 0.05
    assert link_metrics.braking(st, jumped, qdot, 450 * MS, 900 * MS, 100 * MS)[
        'max_step_rad'] >= 0.05 - 1e-12
    keep = np.r_[0:450, 950:1000]  # the bag misses 450..950 ms
    b = link_metrics.braking(st[keep], jumped[keep], qdot[keep], 450 * MS, 900 * MS, 100 * MS)
    assert b['max_step_rad'] < 0.01


def test_progress_dynamics_age_and_lockstep_ticks():
    """Progress between two times; the age over tracking ticks after a goal only; complete
    lockstep ticks start at 0 and miss none."""
    st = np.arange(0, 100) * 10 * MS
    x = np.c_[np.linspace(0, 0.3, 100), np.zeros(100)]
    assert abs(link_metrics.progress_m(st, x, 200 * MS, 500 * MS) - 0.3 * 30 / 99) < 1e-12
    age = link_metrics.dynamics_age([0, 0, 1, 0], [0.5, 0.01, 0.3, 0.02], [0, 1, 1, 1])
    assert age['n'] == 2 and abs(age['max'] - 20.0) < 1e-9
    assert link_metrics.lockstep_ticks_complete([0, 10 * MS, 10 * MS, 20 * MS])
    assert not link_metrics.lockstep_ticks_complete([0, 20 * MS])
    assert not link_metrics.lockstep_ticks_complete([10 * MS, 20 * MS])


def test_log_lines_are_read_between_two_times():
    """Lines of rclpy's format that contain a text, between two times."""
    text = ('[WARN] [1.000000000] [sim]: brakes on: no valid command\n'
            '[INFO] [2.500000000] [sim]: realtime: RTF 1.0, ..., brakes on\n'
            '[WARN] [3.000000000] [sim]: brakes on: no valid command\n')
    ev = link_metrics.log_events(text, 'brakes on:', 2 * 10**9, 4 * 10**9)
    assert ev == [(3 * 10**9, 'brakes on: no valid command')]


def _stats_messages(figures):
    """The /sim/stats messages the sim would publish with these figures, 100 ms apart."""
    return [SimpleNamespace(msg=encode_record({'stamp': ns_to_stamp_fields(k * 100 * MS),
                                               **f.record_fields()}))
            for k, f in enumerate(figures)]


def test_the_sims_run_figures_are_read_from_its_stats_records():
    """RTF = sim time / wall time of the last record (sent at shutdown), the counters of the
    last record, the largest lag of any record; None without records."""
    records = [SimFigures(sim_time_s=0.1, wall_s=0.1, max_lag_s=0.002),
               SimFigures(overruns=13, sim_time_s=2.0, wall_s=2.1, max_lag_s=0.039,
                          watchdog_trips=1),
               SimFigures(overruns=13, sim_time_s=3.399, wall_s=3.702, max_lag_s=0.004,
                          watchdog_trips=2)]
    stats = sim_stats_from_messages(_stats_messages(records))
    assert link_metrics.realtime_summary(stats) == {'rtf': 0.9182, 'overruns': 13,
                                                    'max_lag_ms': 39.0, 'watchdog_trips': 2}
    assert link_metrics.realtime_summary(sim_stats_from_messages([])) is None


def test_fidelity_targets_are_met_or_missed_by_their_figures():
    """The committed lockstep figures meet every target; a path 0.6 mm off, or a PD only 10
    times worse, misses one each; a missing metric is not met."""
    sliding = {'starts_outside_boundary_layer': True, 'boundary_layer_entry_s': 0.03,
               'path_deviation_max_m': 0.042e-3, 'cruise_speed_ratio': 1.0026,
               'final_error_m': 1e-15, 'settle_time_s': 0.83, 'saturation_fraction': 0.0}
    pd = {'path_deviation_max_m': 51.5e-3}
    assert fidelity.all_met(fidelity.check(sliding, pd))
    off = fidelity.check({**sliding, 'path_deviation_max_m': 0.6e-3}, pd)
    assert [t['target'] for t in off if not t['met']] == ['path deviation [m]']
    weak = fidelity.check(sliding, {'path_deviation_max_m': 0.42e-3 * 10})
    assert not fidelity.all_met(weak)
    assert not fidelity.all_met(fidelity.check({**sliding, 'settle_time_s': None}))

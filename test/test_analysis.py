"""puma_osc.analysis.metrics: each metric on hand-made arrays with a known answer."""

import subprocess
import sys

import numpy as np
import pytest

from puma_osc.analysis import metrics as A

pytestmark = pytest.mark.pure

DT = 0.01  # [s]


def test_straight_line_has_zero_deviation():
    """Points on the start-goal line (short of, at and beyond the goal) deviate by 0."""
    start, goal = np.array([0.6, 0.9]), np.array([0.6, 0.6])
    pts = np.column_stack([np.full(7, 0.6), np.linspace(0.95, 0.55, 7)])
    assert A.path_deviation_max(pts, start, goal) == pytest.approx(0.0, abs=1e-15)


def test_bowed_path_deviation_equals_the_bow():
    """A path bowed sideways by b (a sine arch on an oblique line) has a deviation of b."""
    start, goal = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.0, -0.4])
    d = (goal - start) / np.linalg.norm(goal - start)
    normal = np.array([0.0, 1.0, 0.0])
    u = np.linspace(0.0, 1.0, 101)
    pts = start + np.outer(u, goal - start) + np.outer(0.004 * np.sin(np.pi * u), normal)
    assert A.path_deviation_max(pts, start, goal) == pytest.approx(0.004, rel=1e-12)
    assert np.allclose(A.line_progress(pts, start, goal), u * 0.5)
    assert d @ normal == 0.0


def test_overshoot_is_the_distance_past_the_goal():
    """Progress 2 mm beyond the goal along the line is an overshoot of 2 mm; none gives 0."""
    start, goal = np.array([0.0, 0.9]), np.array([0.0, 0.6])
    pts = np.array([[0.0, 0.9], [0.0, 0.7], [0.0, 0.598], [0.0, 0.6]])
    assert A.overshoot(pts, start, goal) == pytest.approx(0.002)
    assert A.overshoot(pts[:2], start, goal) == 0.0


def test_cruise_speed_is_the_median_while_saturated():
    """The cruise speed is the median speed over the ticks with nu < 1, the rest ignored."""
    speed = np.array([0.1, 0.37, 0.38, 0.38, 0.39, 0.2, 0.05])
    nu = np.array([0.2, 0.3, 0.4, 0.5, 0.8, 1.0, 1.0])
    assert A.cruise_speed(speed, nu) == pytest.approx(0.38)  # all ticks would give 0.37
    assert A.cruise_speed(speed, np.ones_like(nu)) is None


def test_desired_speed_while_saturated_recovers_vmax():
    """|s - xdot| = |lambda nu x~| is V_max at every saturated tick, whatever xdot is."""
    lam, vmax = 35.0, 0.381
    x_tilde = np.column_stack([np.zeros(5), np.linspace(0.3, 0.02, 5)])
    nu = np.minimum(1.0, vmax / (lam * np.linalg.norm(x_tilde, axis=1)))
    xdot = np.column_stack([np.zeros(5), -np.linspace(0.0, 0.38, 5)])
    s = xdot + lam * nu[:, None] * x_tilde
    assert A.desired_speed_when_saturated(s, xdot, nu) == pytest.approx(vmax)


def test_boundary_layer_entry_time_and_containment():
    """Outside for 3 ticks, then inside: entry at 0.03 s; a later excursion is reported."""
    t = np.arange(10) * DT
    phi = np.full((10, 3), 0.1)
    s = np.zeros((10, 3))
    s[:3, 1] = [0.381, 0.25, 0.12]
    s[6, 1] = -0.13
    r = A.boundary_layer_report(t, s, phi)
    assert r.starts_outside
    assert r.entry_s == pytest.approx(0.03)
    assert r.stays_after_entry is False
    assert r.excursion_max[1] == pytest.approx(0.03)
    assert r.max_abs_s_after_entry[1] == pytest.approx(0.13)
    s[6, 1] = 0.0
    assert A.boundary_layer_report(t, s, phi).stays_after_entry is True


def test_boundary_layer_absent_or_never_reached():
    """phi = 0 everywhere gives no report; a state that never enters has entry None."""
    t = np.arange(5) * DT
    assert A.boundary_layer_report(t, np.ones((5, 3)), np.zeros((5, 3))) is None
    r = A.boundary_layer_report(t, np.ones((5, 3)), np.full((5, 3), 0.1))
    assert r.entry_s is None and r.starts_outside and r.stays_after_entry is None


def test_settle_time_is_the_start_of_the_final_stay_within_tolerance():
    """The error dips below 1 mm, leaves, then stays below from tick 6: settled at 0.06 s."""
    t = np.arange(10) * DT
    err = np.array([0.3, 0.1, 0.0009, 0.002, 0.01, 0.0011, 0.001, 0.0005, 0.0002, 0.0001])
    assert A.settle_time(t, err) == pytest.approx(0.06)
    assert A.settle_time(t, np.full(10, 0.0005)) == 0.0
    err[-1] = 0.002
    assert A.settle_time(t, err) is None
    err[-1] = 0.0001
    err[7] = np.nan  # a tick without a pose is not settled
    assert A.settle_time(t, err) == pytest.approx(0.08)


def test_torque_total_variation_rate():
    """Joint 2 alternating 10, 12 N m over 11 ticks (0.1 s) varies by 10 x 2 / 0.1 = 200."""
    t = np.arange(11) * DT
    tau = np.zeros((11, 6))
    tau[:, 1] = np.where(np.arange(11) % 2, 12.0, 10.0)
    tau[:, 2] = -30.0
    assert A.torque_total_variation_rate(t, tau) == pytest.approx(200.0)
    assert A.torque_total_variation_rate(t[:1], tau[:1]) is None
    assert A.peak_torque(tau).tolist() == [0.0, 12.0, 30.0, 0.0, 0.0, 0.0]


def test_saturation_fraction():
    """Two ticks of eight with a clipped joint: 0.25."""
    assert A.saturation_fraction([0, 1, 0, 0, 3, 0, 0, 0]) == 0.25


def test_rates_from_stamps():
    """101 stamps 10 ms apart span 1 s: 100 Hz; 26 at 40 ms: 25 Hz; one stamp: None."""
    assert A.rate_hz(1_000_000_000 + np.arange(101) * 10_000_000) == pytest.approx(100.0)
    assert A.rate_hz(np.arange(26) * 40_000_000) == pytest.approx(25.0)
    assert A.rate_hz([5]) is None


def test_latency_percentiles_and_clock_mismatch():
    """Log minus stamp in ms; a median beyond a minute means two clocks: (None, None)."""
    stamps = np.arange(100, dtype=np.int64) * 10_000_000
    lat = A.latency_ms(stamps + 2_000_000, stamps)
    assert A.latency_percentiles(lat) == pytest.approx((2.0, 2.0))
    wall = 1_700_000_000_000_000_000
    assert A.latency_percentiles(A.latency_ms(stamps + wall, stamps)) == (None, None)


def test_goal_segment_starts_at_the_first_tick_of_the_last_goal():
    """goal_seq 0 0 1 1 2 2 2: the segment starts at index 4; all zeros starts at 0."""
    assert A.goal_segment([0, 0, 1, 1, 2, 2, 2]) == 4
    assert A.goal_segment([0, 0, 0]) == 0


def _series(n=20, controller='sliding'):
    m = 3
    z = np.linspace(0.879, 0.579, n)
    f = {name: np.zeros((n, m)) for name in ('x', 'xdot', 'x_goal', 'x_tilde', 'nu', 'nu_dot',
                                             's', 'phi', 'k', 'k_d', 'u_hat', 'u_r', 'u_L',
                                             'u', 'F')}
    f['x'][:, 0], f['x'][:, 1] = 0.671, z
    f['x_goal'][:] = [0.671, 0.579, 0.0]
    f['x_tilde'] = f['x'] - f['x_goal']
    f['xdot'][:, 1] = -0.38
    f['nu'][:] = 1.0
    f['nu'][: n // 2] = 0.5
    if controller == 'sliding':
        f['phi'][:] = 0.1
        f['k'][:] = 1.0
        f['s'][:, 1] = 0.05
    if controller == 'pd':
        f['nu'][:] = 1.0
    f['tau'] = np.zeros((n, 6))
    for name in ('dynamics_age', 'status', 'goal_seq', 'cond', 'saturated'):
        f[name] = np.zeros((n, 1))
    f['goal_seq'][:] = 1.0
    return A.ServoSeries(np.arange(n, dtype=np.int64) * 10_000_000, f)


def test_run_metrics_has_every_documented_key_and_json_values():
    """run_metrics returns the METRIC_KEYS in order, with plain Python values only."""
    out = A.run_metrics(_series(), controller='sliding', mode='lockstep', vmax_mps=0.381)
    assert tuple(out) == A.METRIC_KEYS
    assert out['final_error_m'] == pytest.approx(0.0, abs=1e-12)
    assert out['cruise_speed_mps'] == pytest.approx(0.38)
    assert out['boundary_layer_entry_s'] == 0.0 and out['starts_outside_boundary_layer'] is False
    assert out['goal_start_in_bag'] is False  # goal_seq is 1 from the first tick

    def plain(v):
        return v is None or isinstance(v, (bool, int, float, str)) or \
            (isinstance(v, list) and all(plain(x) for x in v)) or \
            (isinstance(v, dict) and all(plain(x) for x in v.values()))
    assert all(plain(v) for v in out.values())


def test_pd_run_has_no_cruise_speed_nor_boundary_layer():
    """For 'pd' the cruise speed and the boundary-layer metrics are null."""
    out = A.run_metrics(_series(controller='pd'), controller='pd')
    assert out['cruise_speed_mps'] is None and out['vmax_mps'] is None
    assert out['boundary_layer_entry_s'] is None
    assert out['starts_outside_boundary_layer'] is None


def test_hold_ticks_are_counted_and_kept_out_of_the_law_metrics():
    """A hold tick (status 1, nu = phi = 0) counts in hold_ticks, not in the cruise speed."""
    s = _series()
    s.fields['status'][3] = 1.0
    s.fields['nu'][3] = 0.0
    s.fields['phi'][3] = 0.0
    s.fields['xdot'][3, 1] = 0.0
    out = A.run_metrics(s, controller='sliding')
    assert out['hold_ticks'] == 1
    assert out['cruise_speed_mps'] == pytest.approx(0.38)
    assert out['stays_in_boundary_layer_after_entry'] is True


def test_infer_controller_from_the_signals():
    """phi > 0 -> sliding; k only -> sliding_sgn; nu = 1 and s = 0 -> pd; s only ->
    velocity_pd."""
    s = _series()
    assert A.infer_controller(s) == 'sliding'
    s.fields['phi'][:] = 0.0
    assert A.infer_controller(s) == 'sliding_sgn'
    s.fields['k'][:] = 0.0
    assert A.infer_controller(s) == 'velocity_pd'
    assert A.infer_controller(_series(controller='pd')) == 'pd'


def test_analysis_imports_neither_ros_nor_matplotlib():
    """puma_osc.analysis.metrics is pure: importing it loads no rclpy, ROS message or
    matplotlib."""
    code = ('import sys, puma_osc.analysis.metrics\n'
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'std_msgs', "
            "'sensor_msgs', 'rosbags', 'matplotlib')]\n"
            'print(bad); sys.exit(1 if bad else 0)\n')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_layer_ratio_after_reaching_skips_the_entry_transient():
    """r = |s| / phi: 2.4 (outside), 0.92 (the entry tick), falling to 0.01, then a bump to
    0.3 at a switch: the margin is 0.3, not the 0.92 of the entry; never inside gives None."""
    phi = np.full((8, 1), 0.2)
    r = np.array([2.4, 0.92, 0.7, 0.3, 0.01, 0.1, 0.3, 0.05])
    assert A.layer_ratio_after_reaching(r[:, None] * phi, phi) == pytest.approx(0.3)
    assert A.layer_ratio_after_reaching(np.full((3, 1), 0.5), np.full((3, 1), 0.2)) is None
    # a steady offset after the transient counts; an axis without a layer (phi = 0) does not
    s = np.array([[0.5, 1.0], [0.2, 1.0], [0.19, 1.0], [0.19, 1.0]])
    phi2 = np.array([[0.2, 0.0]] * 4)
    assert A.layer_ratio_after_reaching(s, phi2) == pytest.approx(0.95)


def test_stall_metrics_count_what_the_sim_reported_inside_the_window():
    """/sim/stats every 100 ms with cumulative counters: the window [0.25 s, 0.55 s] counts the
    overrun reported at 0.4 s and the trip at 0.5 s, not the earlier ones, and its largest lag
    is the 120 ms of the record at 0.4 s; no records: every key None."""
    ms = 1_000_000
    stats = {'stamp_ns': np.arange(0, 8) * 100 * ms,
             'overruns': np.array([0, 1, 1, 1, 2, 2, 2, 2.0]),
             'dropped_s': np.array([0, 0.05, 0.05, 0.05, 0.17, 0.17, 0.17, 0.17]),
             'late_steps': np.array([0, 3, 3, 3, 9, 9, 9, 9.0]),
             'max_lag_s': np.array([0, 0.05, 0.001, 0.001, 0.12, 0.002, 0.001, 0.3]),
             'watchdog_trips': np.array([1, 1, 1, 1, 1, 2, 2, 2.0])}
    m = A.stall_metrics(stats, 250 * ms, 550 * ms)
    assert m == {'sim_overruns': 1, 'sim_dropped_s': pytest.approx(0.12),
                 'sim_max_lag_ms': pytest.approx(120.0), 'sim_late_steps': 6,
                 'watchdog_trips': 1, 'sim_command_age_max_ms': None,
                 'sim_commands_too_old': None, 'sim_age_trips': None}
    # a sim that bounds its commands' age: the oldest command applied inside the window, the
    # refusals and the age trips counted there
    stats.update(command_age_max_ms=np.array([0, 3, 4, 2, 51, 7, 2, 90.0]),
                 commands_too_old=np.array([0, 0, 0, 0, 4, 6, 6, 9.0]),
                 age_trips=np.array([0, 0, 0, 0, 1, 1, 1, 2.0]))
    m = A.stall_metrics(stats, 250 * ms, 550 * ms)
    assert (m['sim_command_age_max_ms'], m['sim_commands_too_old'], m['sim_age_trips']) == (
        pytest.approx(51.0), 6, 1)
    assert A.stall_metrics(None, 0, 1) == dict.fromkeys(A.STALL_KEYS)

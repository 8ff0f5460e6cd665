"""puma_osc.control.delay: the delay a law tolerates, checked against the law's own function
and against a simulation of the delayed loop; the guard's window, scales and hold; the
over-speed monitor (puma_osc.control.overspeed)."""

import math

import numpy as np
import pytest

from puma_osc.control import SlidingGains, sliding
from puma_osc.control import delay as D
from puma_osc.control.gains import PDGains, VelocityPDGains, axis_layout
from puma_osc.control.overspeed import OverspeedMonitor, SpeedLimits
from puma_osc.core.errors import ConfigError

pytestmark = pytest.mark.pure

LAYOUT = axis_layout(3, (0, 1), (2,))


def _delayed_loop_grows(kv: float, kp: float, tau: float, seconds: float = 3.0) -> bool:
    """xddot(t) = -kv xdot(t - tau) - kp x(t - tau) from x = 1 mm at rest, integrated with
    steps of tau / 200: True if the oscillation grows (the last second's peak above the
    first's)."""
    h = tau / 200.0
    lag = 200
    n = int(seconds / h)
    x = np.zeros(n + 1)
    v = np.zeros(n + 1)
    x[: lag + 1] = 1e-3
    for i in range(lag, n):
        a = -kv * v[i - lag] - kp * x[i - lag]
        v[i + 1] = v[i] + h * a
        x[i + 1] = x[i] + h * v[i + 1]
    per_s = int(1.0 / h)
    return np.abs(x[-per_s:]).max() > np.abs(x[lag:lag + per_s]).max()


@pytest.mark.parametrize('kv, kp', [(64.17, 1020.8), (35.0, 1225.0), (20.0, 100.0),
                                    (5.0, 400.0)])
def test_the_tolerated_delay_is_where_the_delayed_loop_turns_unstable(kv, kp):
    """Below the tolerated delay the delayed loop decays, above it it grows (an independent
    integration of the delay-differential equation)."""
    tau = D.tolerated_delay(kv, kp)
    assert not _delayed_loop_grows(kv, kp, 0.9 * tau)
    assert _delayed_loop_grows(kv, kp, 1.1 * tau)


def test_scaling_the_bandwidth_by_kappa_divides_the_tolerated_delay_by_kappa():
    kv, kp = 64.0, 1000.0
    for kappa in (1.0, 0.5, D.SCALE_STEP ** 3):
        assert D.tolerated_delay(kappa * kv, kappa ** 2 * kp) == pytest.approx(
            D.tolerated_delay(kv, kp) / kappa, rel=1e-12)


def test_the_sliding_linearisation_is_the_slope_of_the_law_inside_its_layer():
    """k_v and k_p of law_stiffness are -du/dxdot and -du/dx~ of sliding_step itself near
    the goal (nu = 1, inside the boundary layer), by central differences."""
    g = SlidingGains.from_table1(3, (0, 1), (2,))
    kv, kp = D.law_stiffness('sliding', g)

    def u(xt, xd):
        return sliding.sliding_step(g, sliding.SlidingState(), np.array([xt, 0.0, 0.0]),
                                    np.array([xd, 0.0, 0.0]), 0.01, LAYOUT).u[0]

    h = 1e-7
    assert -(u(0.0, h) - u(0.0, -h)) / (2 * h) == pytest.approx(kv, rel=1e-5)
    assert -(u(h, 0.0) - u(-h, 0.0)) / (2 * h) == pytest.approx(kp, rel=1e-5)


def test_law_stiffness_of_the_pd_laws_and_their_scaled_gains():
    pd = PDGains(kp=1225.0, kv=35.0)
    assert D.law_stiffness('pd', pd) == (35.0, 1225.0)
    vpd = VelocityPDGains(kv=35.0, lam=35.0, v_max=0.381, omega_max=1.0)
    assert D.law_stiffness('velocity_pd', vpd) == (35.0, 1225.0)
    for controller, g in (('pd', pd), ('velocity_pd', vpd),
                          ('sliding', SlidingGains.from_table1(3, (0, 1), (2,)))):
        kv, kp = D.law_stiffness(controller, g)
        kv2, kp2 = D.law_stiffness(controller, D.scaled_gains(controller, g, 0.5))
        assert (kv2, kp2) == pytest.approx((0.5 * kv, 0.25 * kp), rel=1e-12)
    g = SlidingGains.from_table1(3, (0, 1), (2,))
    half = D.scaled_gains('sliding', g, 0.5)
    assert np.allclose(half.k_L, 0.5 * g.k_L) and half.v_max == g.v_max


def test_the_scales_are_quarter_octaves_below_what_is_needed():
    assert D.quantised_scale(1.3) == 1.0 and D.quantised_scale(1.0) == 1.0
    assert D.quantised_scale(0.99) == D.SCALE_STEP
    assert D.quantised_scale(D.SCALE_STEP) == pytest.approx(D.SCALE_STEP)
    assert D.quantised_scale(0.5) == pytest.approx(0.5)
    for needed in np.linspace(0.05, 0.999, 50):
        k = D.quantised_scale(needed)
        assert k <= needed and k / D.SCALE_STEP > needed


def test_the_guard_scales_within_its_window_and_holds_beyond_its_smallest_scale():
    """Allowed = tolerated / margin: within it kappa 1; above it the scale that allows the
    measured delay; a delay leaves the window after window_s of stamps; beyond what the
    smallest scale allows, 0 (hold); stamps that jump back start afresh."""
    g = D.DelayGuard(D.DelayLimits(margin=2.0, min_scale=0.25, window_s=0.5), 0.020)
    assert g.allowed_s == pytest.approx(0.010)
    ms = 1_000_000
    assert g.scale(0, 5 * ms) == (1.0, 0.005)
    kappa, measured = g.scale(10 * ms, 20 * ms)
    assert measured == 0.020 and kappa == pytest.approx(0.5)
    assert g.scale(400 * ms, 1 * ms)[0] == pytest.approx(0.5)  # 20 ms still in the window
    assert g.scale(520 * ms, 1 * ms) == (1.0, 0.001)  # it left the window
    g.offer(530 * ms, 39 * ms)
    assert g.scale(531 * ms, 0)[0] == pytest.approx(0.25)
    assert g.scale(532 * ms, 41 * ms)[0] == 0.0
    assert g.scale(0, 1 * ms) == (1.0, 0.001)  # the stamps went back: a new plant
    # a servo at 100 Hz holds each torque 10 ms: 5 ms of its own added to every measured delay
    h = D.DelayGuard(D.DelayLimits(margin=2.0, min_scale=0.25, window_s=0.5), 0.020, 0.005)
    assert h.scale(0, 5 * ms) == (1.0, 0.005)  # 5 + 5 = the 10 ms allowed
    kappa, measured = h.scale(10 * ms, 10 * ms)  # 10 + 5 ms: 10 / 15 -> the step below it
    assert measured == 0.010 and kappa == 2.0 ** -0.75
    assert h.scale(20 * ms, 36 * ms)[0] == 0.0  # 41 ms: beyond the smallest scale
    with pytest.raises(ConfigError, match='hold_s'):
        D.DelayGuard(D.DelayLimits(), 0.020, -0.001)
    with pytest.raises(ConfigError, match='delay_margin'):
        D.DelayLimits(margin=0.5)
    with pytest.raises(ConfigError, match='delay_min_scale'):
        D.DelayLimits(min_scale=0.0)


def test_the_overspeed_monitor_trips_above_its_limits_and_releases_below_half():
    mon = OverspeedMonitor(SpeedLimits(v_max=0.4, factor=1.2, qdot_max=np.array([2.0, 3.0])))
    assert mon.check(0.47, [0.0, 0.0]) is None
    why = mon.check(0.49, [0.0, 0.0])
    assert why.startswith('over-speed: tool 0.490 m/s > 1.2 V_max') and mon.tripped
    assert mon.check(0.3, [0.0, 0.0]).startswith('over-speed')  # latched above half
    assert mon.check(0.2, [0.5, 0.5]) is None and not mon.tripped
    assert 'joint 2 at 3.10 rad/s > its limit 3.00' in mon.check(0.0, [0.0, -3.1])
    assert mon.check(0.0, [0.0, 1.4]) is None
    assert mon.check(math.nan, [0.0, 0.0]).startswith('over-speed')
    with pytest.raises(ConfigError, match='overspeed_factor'):
        SpeedLimits(v_max=0.4, factor=1.0, qdot_max=np.ones(2))

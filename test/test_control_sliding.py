"""The sliding law of section 3 (eqs. 15-35): hand-worked cases, properties, and the
production step against the per-equation oracle test/sliding_reference.py."""

import dataclasses
import math

import numpy as np
import pytest
import sliding_reference as ref

from puma_osc.control import filters
from puma_osc.control import sliding as sl
from puma_osc.control.gains import (
    ALPHA_1,
    INCH,
    TABLE1_ALPHA_1_IN,
    V_MAX,
    SlidingGains,
    axis_layout,
    length_scale,
)
from puma_osc.control.sliding import (
    SlidingOutput,
    SlidingState,
    desired_velocity,
    sliding_catch_up,
    sliding_step,
)
from puma_osc.core.errors import ConfigError, InvalidInputError

pytestmark = pytest.mark.pure

DT = 0.01  # servo period [s]
PLANAR = (3, np.array([0, 1]), np.array([2]))
SPATIAL = (6, np.array([0, 1, 2]), np.array([3, 4, 5]))


PAPER_SWITCH = dict(switch_band=0.0, filter_on='sigma')
"""The paper's saturation nu = min(1, V_max / (lambda |x~|)) with the switch filter on sigma
(the law before the C^1 profile): the tests of the saturation, the filter and the blocks use it
unless they say otherwise."""


def _gains(layout=PLANAR, **kw):
    m, pos, ori = layout
    return SlidingGains.from_table1(m, pos, ori, **{**PAPER_SWITCH, **kw})


def _step(gains, state, x_tilde, xdot, layout=PLANAR, dt=DT):
    _, pos, ori = layout
    return sliding_step(gains, state, np.asarray(x_tilde, float), np.asarray(xdot, float), dt,
                        pos, ori)


def _nu(gains, x_tilde, xdot, layout=SPATIAL):
    """(nu, analytic nudot) of sliding_step at (x~, xdot), per axis."""
    out = _step(gains, SlidingState.create(layout[0]), x_tilde, xdot, layout)
    return out.nu, out.nu_dot_raw


# -- gains ------------------------------------------------------------------------------------


def test_table1_in_si():
    """from_table1 converts Table 1 to SI and takes alpha_1 ten times smaller than printed."""
    g = _gains()
    assert g.v_max == pytest.approx(0.381)
    np.testing.assert_allclose(g.lam, 35.0)
    np.testing.assert_allclose(g.alpha_0[:2], 2.54)
    np.testing.assert_allclose(g.alpha_1[:2], 0.2 / 0.0254)
    assert g.alpha_1[0] == pytest.approx(TABLE1_ALPHA_1_IN / INCH / 10.0)
    np.testing.assert_allclose(g.k_L[:2], 7.62)
    np.testing.assert_allclose(g.alpha_L[:2], 0.07366)
    assert (g.beta_0, g.g_0, g.omega_c, g.zeta_c) == (1.2, 1.0, 20.0, 1.0)
    # Orientation axis: the position values scaled by omega_max / V_max.
    assert g.alpha_0[2] == pytest.approx(2.54 * g.omega_max / 0.381)
    assert g.k_L[2] == pytest.approx(7.62 * g.omega_max / 0.381)


def test_table1_overrides_and_omega_max_rescales_orientation():
    """Overrides replace fields; omega_max also rescales the derived orientation values."""
    g = _gains(omega_max=2.0, lam=20.0)
    assert g.omega_max == 2.0
    np.testing.assert_allclose(g.lam, 20.0)
    assert g.alpha_L[2] == pytest.approx(0.07366 * 2.0 / 0.381)


@pytest.mark.parametrize('bad', [
    dict(beta_0=0.9), dict(g_0=0.0), dict(lam=-1.0), dict(eta=0.0), dict(v_max=math.nan),
    dict(omega_max=0.0), dict(alpha_L=[0.1, 0.1]), dict(alpha_0=-1.0), dict(switching='tanh'),
    dict(filter_on='nu'), dict(zeta_c=0.0), dict(k_L=[[1.0]]), dict(not_a_gain=1.0),
])
def test_gains_validation_raises_config_error(bad):
    """Out-of-range, non-finite, mis-sized or unknown gains raise ConfigError."""
    with pytest.raises(ConfigError):
        _gains(**bad)


@pytest.mark.parametrize('axes', [([0, 1], [1]), ([0], [2]), ([0.0, 1.0], [2]), ([0, 1], [3])])
def test_axis_layout_must_partition(axes):
    """Position and orientation indices that are not a partition of 0..m-1 raise ConfigError."""
    with pytest.raises(ConfigError):
        axis_layout(3, *axes)


def test_gains_arrays_are_read_only():
    """The gains are frozen, their arrays too."""
    g = _gains()
    with pytest.raises(ValueError):
        g.lam[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.beta_0 = 2.0


# -- nu, desired velocity, surface -----------------------------------------------------------


@pytest.mark.parametrize('layout', [PLANAR, SPATIAL])
def test_desired_velocity_is_saturated_towards_the_goal(layout):
    """Far away the position block of -lambda nu x~ has magnitude V_max and points at the goal."""
    m, pos, ori = layout
    rng = np.random.default_rng(1)
    g = _gains(layout)
    for _ in range(20):
        x_tilde = rng.normal(size=m) * 0.5
        x_tilde[pos] *= 10.0 / np.linalg.norm(x_tilde[pos])  # far: lambda |x~_p| >> V_max
        v = desired_velocity(g, x_tilde, pos, ori)
        assert np.linalg.norm(v[pos]) == pytest.approx(g.v_max, rel=1e-12)
        direction = -x_tilde[pos] / np.linalg.norm(x_tilde[pos])
        np.testing.assert_allclose(v[pos] / g.v_max, direction, atol=1e-12)
        # The orientation block has a limit of its own.
        assert np.linalg.norm(v[ori]) <= g.omega_max * (1 + 1e-12)
        np.testing.assert_allclose(v[ori], -35.0 * x_tilde[ori] * min(
            1.0, g.omega_max / (35.0 * np.linalg.norm(x_tilde[ori]))), rtol=1e-12)


def test_desired_velocity_unsaturated_near_the_goal():
    """Within V_max / lambda of the goal nu = 1 and xdot_d = -lambda x~; x~ = 0 gives 0."""
    m, pos, ori = PLANAR
    g = _gains()
    x_tilde = np.array([0.003, -0.005, 0.01])
    np.testing.assert_allclose(desired_velocity(g, x_tilde, pos, ori), -35.0 * x_tilde)
    np.testing.assert_array_equal(desired_velocity(g, np.zeros(3), pos, ori), np.zeros(3))


@pytest.mark.parametrize('layout', [PLANAR, SPATIAL])
def test_surface_is_zero_on_the_desired_behaviour(layout):
    """s = 0 when xdot = -lambda nu x~, saturated or not (eq. 17)."""
    m, pos, ori = layout
    rng = np.random.default_rng(2)
    g = _gains(layout)
    for scale in (1.0, 0.002):
        x_tilde = rng.normal(size=m) * scale
        xdot = desired_velocity(g, x_tilde, pos, ori)
        out = _step(g, SlidingState.create(m), x_tilde, xdot, layout)
        np.testing.assert_allclose(out.s, 0.0, atol=1e-15)
        np.testing.assert_allclose(out.xdot_d, xdot, rtol=1e-15)


def test_nu_dot_is_the_time_derivative_of_nu():
    """nudot (analytic) matches a central difference of nu along x~(t) = x~0 + xdot t."""
    m = SPATIAL[0]
    g = _gains(SPATIAL)
    rng = np.random.default_rng(3)
    for _ in range(10):
        x0, xdot = rng.normal(size=m), rng.normal(size=m)
        nu, nu_dot = _nu(g, x0, xdot)
        h = 1e-6
        nu_p, _ = _nu(g, x0 + h * xdot, xdot)
        nu_m, _ = _nu(g, x0 - h * xdot, xdot)
        assert np.all(nu < 1.0)
        np.testing.assert_allclose(nu_dot, (nu_p - nu_m) / (2 * h), rtol=1e-6, atol=1e-9)


def test_velocity_products_norm_matches_eq6():
    """|v(xdot)| computed without forming v equals the norm of opspace.velocity_products."""
    from puma_osc.core.opspace import velocity_products

    rng = np.random.default_rng(4)
    for m in (3, 6):
        for _ in range(10):
            xdot = rng.normal(size=m)
            assert sl.velocity_products_norm(xdot.tolist()) == pytest.approx(
                np.linalg.norm(velocity_products(xdot)), rel=1e-13)


# -- the filter through the switch --------------------------------------------------------------


def _kinematic_approach(gains, n=150):
    """Drive x~ exactly on the desired behaviour (xdot = xdot_d) straight into the goal."""
    m, pos, ori = PLANAR
    state = SlidingState.create(m)
    x_tilde = np.array([0.0, -0.3, 0.0])
    outs = []
    for _ in range(n):
        xdot = desired_velocity(gains, x_tilde, pos, ori)
        outs.append(_step(gains, state, x_tilde, xdot))
        x_tilde = x_tilde + DT * xdot
    return outs


def test_filter_output_is_continuous_through_the_switch():
    """At lambda |x~| = V_max sigma = nudot / nu^2 steps from lambda to 0; the filtered sigma
    moves by < 15 % of that per tick (a filter with its -3 dB point at omega_c = 20 rad/s, i.e.
    a natural frequency of 31 rad/s, at 100 Hz), and uhat by < 5 % of its unfiltered step
    lambda V_max."""
    g = _gains()
    outs = _kinematic_approach(g)
    nu2 = np.array([o.nu[1] ** 2 for o in outs])
    sigma = np.array([o.nu_dot_raw[1] for o in outs]) / nu2
    sigma_f = np.array([o.nu_dot[1] for o in outs]) / nu2
    u_hat = np.array([o.u_hat[1] for o in outs])
    assert np.abs(np.diff(sigma)).max() == pytest.approx(35.0, rel=1e-9)
    assert np.abs(np.diff(sigma_f)).max() < 0.15 * 35.0
    assert np.abs(np.diff(u_hat)).max() < 0.05 * 35.0 * V_MAX
    # Without the filter, uhat steps by lambda V_max at the switch.
    u_hat_raw = np.array([o.u_hat[1] for o in _kinematic_approach(_gains(filter_on='none'))])
    assert np.abs(np.diff(u_hat_raw)).max() > 0.9 * 35.0 * V_MAX


def test_filter_does_not_lag_during_the_cruise():
    """At V_max on a straight line sigma = nudot / nu^2 is constant: filtered nudot = nudot."""
    g = _gains()
    outs = _kinematic_approach(g, n=60)  # the switch comes after ~76 ticks
    assert all(o.nu[1] < 1.0 for o in outs)
    for o in outs:
        assert o.nu_dot[1] == pytest.approx(o.nu_dot_raw[1], rel=1e-9)
        assert o.u_hat[1] == pytest.approx(0.0, abs=1e-9)  # constant velocity: no acceleration


def test_filter_on_nu_dot_lags_during_the_cruise():
    """Filtering nudot itself (filter_on='nu_dot') lags it during the cruise: uhat brakes."""
    outs = _kinematic_approach(_gains(filter_on='nu_dot'), n=60)
    o = outs[-1]
    assert o.nu_dot[1] < 0.9 * o.nu_dot_raw[1]
    assert o.u_hat[1] < -0.1  # x~_Z < 0: a negative uhat_Z opposes the motion towards +Z


# -- boundary layer (27)-(30) -----------------------------------------------------------------


def test_phi_starts_at_beta0_kd_over_lambda():
    """The first step sets phi = beta_0 k_d / lambda (eq. 30)."""
    g = _gains()
    out = _step(g, SlidingState.create(3), [0.05, -0.3, 0.1], [0.1, 0.0, -0.2])
    np.testing.assert_allclose(out.phi, g.beta_0 * out.k_d / g.lam, rtol=1e-15)


def _held_case(g, phi_factor):
    """A state whose phi is phi_factor times the equilibrium, inputs held constant."""
    x_tilde, xdot = np.array([0.01, -0.3, 0.2]), np.array([0.05, 0.2, -0.1])
    state = SlidingState.create(3)
    first = _step(g, state, x_tilde, xdot)
    phi_eq = g.beta_0 * first.k_d / g.lam
    state.phi = phi_factor * phi_eq
    return state, x_tilde, xdot, phi_eq, first.k_d


def test_phi_decays_from_above_at_lambda_over_beta0_squared():
    """Above beta_0 k_d / lambda, phi - phi* shrinks by exp(-lambda dt / beta_0^2) per step."""
    g = _gains()
    state, x_tilde, xdot, phi_eq, k_d = _held_case(g, 3.0)
    phi = [state.phi.copy()]
    for _ in range(40):
        out = _step(g, state, x_tilde, xdot)
        np.testing.assert_allclose(out.k_d, k_d, rtol=1e-14)  # k_d held
        phi.append(state.phi.copy())
    phi = np.array(phi)
    n = np.arange(41)[:, None]
    expected = phi_eq + 2.0 * phi_eq * np.exp(-35.0 * DT / 1.2**2 * n)
    np.testing.assert_allclose(phi, expected, rtol=1e-12)
    assert np.all(phi > phi_eq)  # never crosses the equilibrium


def test_phi_rises_from_below_at_lambda():
    """Below beta_0 k_d / lambda, phi* - phi shrinks by exp(-lambda dt) per step."""
    g = _gains()
    state, x_tilde, xdot, phi_eq, _ = _held_case(g, 0.2)
    phi = [state.phi.copy()]
    for _ in range(20):
        _step(g, state, x_tilde, xdot)
        phi.append(state.phi.copy())
    phi = np.array(phi)
    n = np.arange(21)[:, None]
    np.testing.assert_allclose(phi, phi_eq - 0.8 * phi_eq * np.exp(-35.0 * DT * n), rtol=1e-12)
    assert np.all(phi < phi_eq)


def test_boundary_layer_advance_matches_the_ode():
    """One exact step of eq. (28) agrees with a fine RK4 integration of either branch."""
    lam, b0, k_d, dt = 35.0, 1.2, np.array([3.0, 3.0]), DT
    phi0 = np.array([0.3, 0.02])  # above and below phi* = 0.1029
    below, above = sl.boundary_layer_decays(np.full(2, lam), b0, dt)
    exact = sl.boundary_layer_advance(phi0.tolist(), (b0 * k_d / lam).tolist(), below, above)

    def f(phi):
        return np.where(lam * phi >= b0 * k_d, -lam * phi / b0**2 + k_d / b0,
                        -lam * phi + b0 * k_d)

    phi, h = phi0.copy(), dt / 1000
    for _ in range(1000):
        a = f(phi)
        b = f(phi + h / 2 * a)
        c = f(phi + h / 2 * b)
        d = f(phi + h * c)
        phi = phi + h / 6 * (a + 2 * b + 2 * c + d)
    np.testing.assert_allclose(exact, phi, rtol=1e-9)


def test_k_bar_is_clipped_at_zero():
    """Far from the goal at rest with a thin layer, k - k_d + lambda phi / beta_0 < 0: kbar = 0."""
    g = _gains()
    state = SlidingState.create(3)
    _step(g, state, [0.0, -0.3, 0.0], [0.0, 0.0, 0.0])
    state.phi = np.full(3, 0.01)
    out = _step(g, state, [0.0, -0.3, 0.0], [0.0, 0.0, 0.0])
    raw = out.k - out.k_d + g.lam / g.beta_0 * out.phi
    assert raw[1] < 0.0
    assert out.k_bar[1] == 0.0 and out.u_r[1] == 0.0


def test_starts_outside_the_layer_with_table1_but_inside_with_printed_alpha_1():
    """At rest 0.3 m from the goal |s| = V_max > phi(0); with alpha_1 = 2.0 /in phi(0) > V_max."""
    x_tilde, xdot = [0.0, 0.3, 0.0], [0.0, 0.0, 0.0]
    out = _step(_gains(), SlidingState.create(3), x_tilde, xdot)
    assert abs(out.s[1]) == pytest.approx(V_MAX)
    assert out.phi[1] < 0.5 * V_MAX
    assert out.u_L[1] < 0.0  # x~_Z > 0: s_Z = +V_max, u_L pushes it down
    printed = _gains(alpha_1=np.full(3, 10.0 * ALPHA_1))
    out = _step(printed, SlidingState.create(3), x_tilde, xdot)
    assert out.phi[1] > V_MAX
    assert out.u_L[1] == 0.0


# -- u_r, u_L, u ------------------------------------------------------------------------------


def _u_L(gains, phi, s):
    """u_L_Z of sliding_step at the goal (x~ = 0, so s = xdot) with the layer phi_Z = phi."""
    state = SlidingState.create(3)
    _step(gains, state, np.zeros(3), np.zeros(3))
    state.phi = np.full(3, phi)
    return _step(gains, state, np.zeros(3), np.array([0.0, s, 0.0])).u_L[1]


def test_reaching_term_zero_inside_continuous_and_sloped_at_the_edge():
    """u_L = 0 for |s| <= phi, is continuous at |s| = phi with slope -k_L / alpha_L there,
    odd in s, and tends to -k_L sgn(s) far outside (eqs. 33-34)."""
    g = _gains()
    phi, k_L, a_L = 0.15, 7.62, 0.07366
    for s in np.linspace(-phi, phi, 21):
        assert _u_L(g, phi, s) == 0.0
    for edge in (phi, -phi):
        h = 1e-7
        outside = edge + math.copysign(h, edge)
        u_out = _u_L(g, phi, outside)
        assert abs(u_out) < 2 * k_L / a_L * h  # continuous: ~ slope * h
        assert u_out / (outside - edge) == pytest.approx(-k_L / a_L, rel=1e-5)
    assert _u_L(g, phi, 0.4) == pytest.approx(-(0.4 - phi) * k_L / (a_L + (0.4 - phi)))
    assert _u_L(g, phi, -0.4) == pytest.approx(-(-0.4 + phi) * k_L / (a_L - (-0.4 + phi)))
    assert _u_L(g, phi, 1e6) == pytest.approx(-k_L, rel=1e-6)
    assert _u_L(g, phi, -1e6) == pytest.approx(k_L, rel=1e-6)


# -- against the oracle (test/sliding_reference.py) ---------------------------------------------

FIELDS = SlidingOutput._fields
VARIANTS = [dict(switching=sw, filter_on=f, switch_band=b)
            for sw in ('boundary_layer', 'sgn') for f in ('none', 'sigma', 'nu_dot')
            for b in (0.0, 0.5)]


def _random_case(rng, layout):
    """Gains with per-axis lambda, and x~, xdot spread over the linear, blended and saturated
    parts of the speed profile."""
    m, pos, ori = layout
    lam = rng.uniform(10.0, 40.0, size=m)
    scale = 10.0 ** rng.uniform(-3.0, 0.0)
    return lam, rng.normal(size=m) * scale, rng.normal(size=m) * 0.3


def _assert_same(out, expected, context):
    for name in FIELDS:
        got, want = getattr(out, name), expected[name]
        atol = 1e-12 * max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=atol,
                                   err_msg=f'{name} ({context})')


def _random_state(rng, m, initialized=True):
    """A state that has stepped, with a random layer and filter (both states alike)."""
    state, mirror = SlidingState.create(m), ref.fresh_state(m)
    if initialized:
        phi = np.abs(rng.normal(size=m)) * 0.3
        z = rng.normal(size=(2, 2)) * np.array([[30.0], [300.0]])
        state.phi, state.nu_filter.z, state.initialized = phi.copy(), z.copy(), True
        mirror.update(phi=phi.copy(), z=z.copy(), initialized=True)
    return state, mirror


@pytest.mark.parametrize('variant', VARIANTS, ids=lambda v: '-'.join(map(str, v.values())))
@pytest.mark.parametrize('layout', [PLANAR, SPATIAL], ids=['planar', 'spatial'])
def test_step_equals_the_per_equation_oracle(layout, variant):
    """From random states (phi, filter) and random x~, xdot, lambda and speed scale (fixed
    seed), sliding_step gives every signal of eqs. 15-35 and the next phi and filter state of
    the oracle's per-equation numpy functions, to 1e-12."""
    m, pos, ori = layout
    lay = axis_layout(m, pos, ori)
    rng = np.random.default_rng(21)
    for trial in range(40):
        lam, x_tilde, xdot = _random_case(rng, layout)
        g = SlidingGains.from_table1(m, pos, ori, lam=lam, **variant)
        scale = 1.0 if trial % 2 else rng.uniform(0.2, 1.0)
        state, mirror = _random_state(rng, m, initialized=trial % 5 != 0)
        out = sliding_step(g, state, x_tilde, xdot, DT, lay, speed_scale=scale)
        expected = ref.step(g, mirror, x_tilde, xdot, DT, lay, scale)
        _assert_same(out, expected, f'trial {trial}')
        if g.switching == 'boundary_layer':
            np.testing.assert_allclose(state.phi, mirror['phi'], rtol=1e-12, atol=1e-15)
        if g.filter_on != 'none':
            np.testing.assert_allclose(state.nu_filter.z, mirror['z'], rtol=1e-12,
                                       atol=1e-12 * np.abs(mirror['z']).max())


@pytest.mark.parametrize('filter_on', ['sigma', 'nu_dot', 'none'])
@pytest.mark.parametrize('layout', [PLANAR, SPATIAL], ids=['planar', 'spatial'])
def test_a_run_with_catch_ups_equals_the_oracle(layout, filter_on):
    """Over 60 ticks with random inputs and now and then an irregular interval
    (sliding_catch_up), the state and every signal stay those of the oracle, to 1e-12."""
    m, pos, ori = layout
    lay = axis_layout(m, pos, ori)
    rng = np.random.default_rng(23)
    g = SlidingGains.from_table1(m, pos, ori, lam=np.linspace(8.0, 12.0, m),
                                 filter_on=filter_on, switch_band=0.0)
    state, mirror = SlidingState.create(m), ref.fresh_state(m)
    x_tilde = rng.normal(size=m) * 0.2
    for tick in range(60):
        xdot = rng.normal(size=m) * 0.3
        out = sliding_step(g, state, x_tilde, xdot, DT, lay)
        _assert_same(out, ref.step(g, mirror, x_tilde, xdot, DT, lay), f'tick {tick}')
        if tick % 7 == 3:
            delta = rng.uniform(-0.5, 3.0) * DT
            sliding_catch_up(g, state, delta)
            ref.catch_up(g, mirror, delta)
        np.testing.assert_allclose(state.phi, mirror['phi'], rtol=1e-12, atol=1e-15)
        x_tilde = x_tilde + DT * xdot


def test_inside_the_layer_u_r_interpolates_and_u_is_the_sum_over_g0():
    """Inside the layer u_r = -kbar s / phi and u_L = 0; u = (uhat + u_r + u_L) / g_0."""
    g = _gains(g_0=2.0)
    state = SlidingState.create(3)
    x_tilde = np.array([0.0, 0.002, 0.0])  # unsaturated: xdot_d = -lambda x~
    xdot = -35.0 * x_tilde + np.array([0.0, 0.01, 0.0])  # s_Z = 0.01 < phi
    out = _step(g, state, x_tilde, xdot)
    assert out.s[1] == pytest.approx(0.01)
    assert abs(out.s[1]) < out.phi[1]
    assert out.u_r[1] == pytest.approx(-out.k_bar[1] * out.s[1] / out.phi[1])
    assert out.u_L[1] == 0.0
    np.testing.assert_allclose(out.u, (out.u_hat + out.u_r + out.u_L) / 2.0)


def test_sgn_mode():
    """switching='sgn': u_r = -k sgn(s), phi reported 0, u_L uses phi = 0."""
    g = _gains(switching='sgn')
    out = _step(g, SlidingState.create(3), [0.0, -0.3, 0.0], [0.01, 0.1, -0.02])
    np.testing.assert_array_equal(out.phi, 0.0)
    np.testing.assert_allclose(out.u_r, -out.k * np.sign(out.s))
    d = np.abs(out.s)
    np.testing.assert_allclose(out.u_L, -np.sign(out.s) * g.k_L * d / (g.alpha_L + d))
    assert np.all(out.u_L != 0.0)


# -- inputs and state --------------------------------------------------------------------------


@pytest.mark.parametrize('x_tilde, xdot, dt', [
    ([math.nan, 0.0, 0.0], [0.0, 0.0, 0.0], DT),
    ([0.0, 0.0, 0.0], [0.0, math.inf, 0.0], DT),
    ([0.0, -math.inf, 0.0], [0.0, 0.0, 0.0], DT),
    ([0.0, 0.0], [0.0, 0.0], DT),
    ([0.0, 0.0, 0.0], [0.0, 0.0], DT),
    ([[0.0, 0.0, 0.0]], [0.0, 0.0, 0.0], DT),
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0),
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], math.nan),
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 'x'),
])
def test_bad_inputs_raise_and_leave_the_state_alone(x_tilde, xdot, dt):
    """Non-finite or mis-shaped x~ / xdot or a bad dt raise InvalidInputError; state unchanged."""
    g = _gains()
    state = SlidingState.create(3)
    _step(g, state, [0.1, 0.2, 0.0], [0.0, 0.0, 0.0])
    before = state.copy()
    with pytest.raises(InvalidInputError):
        sliding_step(g, state, x_tilde, xdot, dt, PLANAR[1], PLANAR[2])
    np.testing.assert_array_equal(state.phi, before.phi)
    np.testing.assert_array_equal(state.nu_filter.z, before.nu_filter.z)


def test_state_of_the_wrong_size_raises():
    """A planar state used with spatial inputs raises InvalidInputError."""
    with pytest.raises(InvalidInputError):
        _step(_gains(SPATIAL), SlidingState.create(3), np.zeros(6), np.zeros(6), SPATIAL)
    state = SlidingState()
    _step(_gains(), state, np.zeros(3), np.zeros(3))
    with pytest.raises(InvalidInputError):
        _step(_gains(SPATIAL), state, np.zeros(6), np.zeros(6), SPATIAL)


def test_default_state_and_layout_argument_give_the_same_tick():
    """SlidingState() sized by its first input, and an AxisLayout in place of the two index
    arrays, give the same output as SlidingState.create(m) with index arrays."""
    m, pos, ori = SPATIAL
    g = _gains(SPATIAL)
    x_tilde, xdot = np.linspace(-0.3, 0.2, m), np.linspace(0.1, -0.2, m)
    a = sliding_step(g, SlidingState(), x_tilde, xdot, DT, axis_layout(m, pos, ori))
    b = sliding_step(g, SlidingState.create(m), x_tilde, xdot, DT, pos, ori)
    for name in ('nu', 's', 'phi', 'u'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    with pytest.raises(InvalidInputError, match='layout'):
        sliding_step(_gains(), SlidingState(), x_tilde[:3], xdot[:3], DT, axis_layout(m, pos, ori))


def test_reset_restarts_and_copy_replays():
    """reset() brings back eq. (30); a copy replays the same tick to the same output."""
    g = _gains()
    state = SlidingState.create(3)
    x_tilde, xdot = [0.0, -0.3, 0.0], [0.0, 0.2, 0.0]
    first = _step(g, state, x_tilde, xdot)
    for _ in range(5):
        _step(g, state, x_tilde, [0.0, 0.3, 0.0])
    snapshot = state.copy()
    a = _step(g, state, x_tilde, xdot)
    b = _step(g, snapshot, x_tilde, xdot)
    np.testing.assert_array_equal(a.u, b.u)
    state.reset()
    again = _step(g, state, x_tilde, xdot)
    np.testing.assert_array_equal(again.phi, first.phi)
    np.testing.assert_array_equal(again.u, first.u)


# -- irregular intervals (lost time after a gap) ------------------------------------------------

@pytest.mark.parametrize('filter_on', ('sigma', 'nu_dot'))
@pytest.mark.parametrize('delta', (0.03, -0.002))
def test_a_catch_up_integrates_the_held_inputs_over_dt_plus_delta(filter_on, delta):
    """A step of dt followed by sliding_catch_up(delta) leaves phi and the filter where the
    exact solution with that step's inputs held over dt + delta puts them: phi (28) relaxes
    towards its equilibrium beta_0 k_d / lambda at the rate of its branch, and the filter state
    is Ad(dt + delta) z + bd(dt + delta) u (filters.design_lowpass, the matrix form)."""
    gains = SlidingGains.from_table1(3, [0, 1], [2], filter_on=filter_on)
    state = SlidingState.create(3)
    sliding_step(gains, state, [0.0, 0.30, 0.0], [0.0, 0.0, 0.0], DT, [0, 1], [2])
    sliding_step(gains, state, [0.005, 0.29, 0.001], [0.05, -0.2, 0.02], DT, [0, 1], [2])
    before = state.copy()
    sliding_step(gains, state, [0.01, 0.25, 0.002], [0.02, -0.30, 0.01], DT, [0, 1], [2])
    phi_eq, u = np.array(state.phi_eq), np.array(state.filter_input)
    sliding_catch_up(gains, state, delta)
    t = DT + delta
    lam, b0 = 35.0, gains.beta_0
    rate = np.where(before.phi >= phi_eq, lam / b0**2, lam)
    assert np.any(before.phi != phi_eq)
    np.testing.assert_allclose(state.phi, phi_eq + (before.phi - phi_eq) * np.exp(-rate * t),
                               rtol=1e-13)
    lp = filters.design_lowpass(filters.natural_frequency(gains.omega_c, gains.zeta_c),
                                gains.zeta_c, t)
    np.testing.assert_allclose(state.nu_filter.z, lp.Ad @ before.nu_filter.z + lp.bd * u,
                               rtol=1e-12, atol=1e-14)


def test_a_catch_up_of_zero_or_before_the_first_step_changes_nothing():
    """No step yet, or delta = 0: the state is left as it is (bit for bit)."""
    gains = SlidingGains.from_table1(3, [0, 1], [2])
    s = SlidingState.create(3)
    sliding_catch_up(gains, s, 0.02)
    assert not s.initialized and not s.phi.any()
    sliding_step(gains, s, [0.0, 0.30, 0.0], [0.0, 0.0, 0.0], 0.01, [0, 1], [2])
    phi, z = s.phi.copy(), s.nu_filter.z.copy()
    sliding_catch_up(gains, s, 0.0)
    np.testing.assert_array_equal(s.phi, phi)
    np.testing.assert_array_equal(s.nu_filter.z, z)


# -- the orientation block is the position block through L = V_max / omega_max ------------------

def _unit_mass_run(gains, x_tilde0, ticks=120):
    """The law on the decoupled unit mass of eq. (9) (xddot = u, held over each tick)."""
    m, pos, ori = SPATIAL
    state = SlidingState.create(m)
    x, v = np.array(x_tilde0, dtype=float), np.zeros(m)
    outs = []
    for _ in range(ticks):
        o = sliding_step(gains, state, x, v, DT, pos, ori)
        outs.append(o)
        x, v = x + v * DT + 0.5 * o.u * DT * DT, v + o.u * DT
    return outs


def test_an_orientation_move_is_the_position_move_it_stands_for():
    """The principle of the orientation gains: with every orientation gain the position one
    divided by L = V_max / omega_max [m/rad] and eq. (23)'s rates in length units, a turn of
    d / L rad behaves exactly as a move of d m: nu, s, phi, k and u of the turning axis are
    those of the moving axis over L, and the axes at rest mirror each other too."""
    g = SlidingGains.from_table1(6, [0, 1, 2], [3, 4, 5])
    L = length_scale(g.v_max, g.omega_max)
    assert L == pytest.approx(0.381)
    move = _unit_mass_run(g, [0.30, 0, 0, 0, 0, 0])
    turn = _unit_mass_run(g, [0, 0, 0, 0.30 / L, 0, 0])
    swap = [3, 4, 5, 0, 1, 2]  # position axis i <-> orientation axis i + 3
    per_length = np.array([1, 1, 1, L, L, L])
    for a, b in zip(move, turn, strict=True):
        np.testing.assert_allclose(a.nu, b.nu[swap], rtol=1e-12)
        for name in ('s', 'phi', 'k', 'k_d', 'u_hat', 'u_r', 'u_L', 'u'):
            np.testing.assert_allclose(getattr(a, name) * per_length,
                                       getattr(b, name)[swap] * per_length[swap],
                                       rtol=1e-10, atol=1e-12, err_msg=name)


def test_the_paper_move_with_a_pitch_change_still_starts_outside_the_layer():
    """0.30 m down with a 0.2 rad pitch change: the saturated turn (omega_max) counts as V_max
    in eq. (23), not 2.6 V_max, so phi_Z(0) stays below s_Z(0) = V_max: a reaching phase is
    left (with the rates in rad/s, phi_Z(0) was 0.46 m/s > 0.381)."""
    g = SlidingGains.from_table1(3, [0, 1], [2])
    out = sliding_step(g, SlidingState.create(3), [0.0, 0.30, 0.2], np.zeros(3), DT, [0, 1],
                       [2])
    assert abs(out.s[1]) == pytest.approx(V_MAX)
    assert out.phi[1] < 0.6 * abs(out.s[1])
    pure = sliding_step(g, SlidingState.create(3), [0.0, 0.30, 0.0], np.zeros(3), DT, [0, 1],
                        [2])
    assert out.phi[1] < 1.3 * pure.phi[1]  # the turn widens the layer by less than a third


# -- the C^1 speed profile at the switch ---------------------------------------------------------

@pytest.mark.parametrize('band', (0.2, 0.5, 0.9))
def test_the_speed_profile_is_c1_and_never_above_the_paper_saturation(band):
    """g(r) is min(r, 1) outside [1 - band, 1 + band], meets it there with the same value and
    slope, never exceeds min(r, 1) and rises monotonically (so nu = g / r <= 1)."""
    r = np.linspace(0.0, 3.0, 3001)
    g, gp = np.array([sl.smooth_saturation(x, band) for x in r]).T
    assert np.all(g <= np.minimum(r, 1.0) + 1e-15) and np.all(np.diff(g) >= -1e-15)
    for edge in (1.0 - band, 1.0 + band):
        for side in (-1e-9, 1e-9):
            a, b = sl.smooth_saturation(edge + side, band), sl.smooth_saturation(edge, band)
            assert a[0] == pytest.approx(b[0], abs=1e-8) and a[1] == pytest.approx(b[1],
                                                                                 abs=1e-8)
    np.testing.assert_allclose(g[r <= 1 - band], r[r <= 1 - band])
    np.testing.assert_allclose(g[r >= 1 + band], 1.0)
    # the slope is the derivative of the value
    np.testing.assert_allclose(gp[1:-1], (g[2:] - g[:-2]) / (r[2] - r[0]), atol=2e-3)


def test_nu_dot_is_the_derivative_of_nu_in_the_blend():
    """With switch_band > 0, nudot (analytic) is the derivative of nu everywhere, the blend
    included: central differences along x~(t) = x~0 + xdot t, points around the switch."""
    m, pos, ori = SPATIAL
    g = SlidingGains.from_table1(m, pos, ori, switch_band=0.5, filter_on='none')
    rng = np.random.default_rng(7)
    for _ in range(40):
        x0 = rng.normal(size=m)
        x0[pos] *= rng.uniform(0.4, 1.6) * g.v_max / 35.0 / np.linalg.norm(x0[pos])
        x0[ori] *= rng.uniform(0.4, 1.6) * g.omega_max / 35.0 / np.linalg.norm(x0[ori])
        xdot = rng.normal(size=m) * 0.1
        nu, nu_dot = _nu(g, x0, xdot)
        h = 1e-7
        nu_p, _ = _nu(g, x0 + h * xdot, xdot)
        nu_m, _ = _nu(g, x0 - h * xdot, xdot)
        np.testing.assert_allclose(nu_dot, (nu_p - nu_m) / (2 * h), rtol=1e-5, atol=1e-8)


def test_the_step_uses_the_profile_of_its_gains():
    """sliding_step's nu and nudot follow the C^1 profile of the gains' switch_band (the
    oracle's), in the linear part, the blend and the saturation."""
    m, pos, ori = PLANAR
    g = SlidingGains.from_table1(m, pos, ori, switch_band=0.5, filter_on='none')
    layout = axis_layout(m, pos, ori)
    nus = []
    for scale in (0.004, 0.011, 0.016, 0.3):  # linear, blend, blend, saturated on Z
        x_tilde, xdot = np.array([0.0, scale, 0.0]), np.array([0.0, -0.3, 0.0])
        out = _step(g, SlidingState.create(m), x_tilde, xdot)
        nu, nu_dot = ref.velocity_scaling(g, layout, x_tilde, xdot)
        np.testing.assert_allclose(out.nu, nu[layout.block_index], rtol=1e-14)
        np.testing.assert_allclose(out.nu_dot, nu_dot[layout.block_index], rtol=1e-12,
                                   atol=1e-15)
        nus.append(out.nu[1])
    assert nus[0] == 1.0 and 1.0 > nus[1] > nus[2] > nus[3]

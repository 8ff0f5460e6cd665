"""The second-order low-pass filter: exact ZOH discretisation, unit DC gain, continuity."""

import math

import numpy as np
import pytest

from puma_osc.control import filters
from puma_osc.control.filters import (
    LowPassState,
    design_lowpass,
    lowpass_step,
    transition_matrix,
)
from puma_osc.core.errors import ConfigError, InvalidInputError

pytestmark = pytest.mark.pure

W, DT = 20.0, 0.01  # Table 1 omega_c [rad/s], servo period [s]


def _expm_series(A: np.ndarray) -> np.ndarray:
    """e^A by scaling and squaring of a Taylor series (independent of the closed form)."""
    k = max(0, int(math.ceil(math.log2(max(np.abs(A).sum(axis=1).max(), 1e-12)))) + 4)
    B = A / 2.0**k
    term, out = np.eye(2), np.eye(2)
    for n in range(1, 30):
        term = term @ B / n
        out = out + term
    for _ in range(k):
        out = out @ out
    return out


def _step_response(zeta: float, t: np.ndarray) -> np.ndarray:
    """Continuous unit-step response y(t) of the filter from rest, textbook formulas."""
    s = zeta * W
    if zeta == 1.0:
        return 1.0 - np.exp(-W * t) * (1.0 + W * t)
    if zeta < 1.0:
        wd = W * math.sqrt(1.0 - zeta**2)
        return 1.0 - np.exp(-s * t) * (np.cos(wd * t) + s / wd * np.sin(wd * t))
    r1, r2 = -s + W * math.sqrt(zeta**2 - 1.0), -s - W * math.sqrt(zeta**2 - 1.0)
    return 1.0 + (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r1 - r2)


@pytest.mark.parametrize('zeta', [0.3, 0.7, 1.0, 1.5, 3.0])
def test_transition_matrix_matches_series_expm(zeta):
    """The closed-form e^{A dt} equals a Taylor-series matrix exponential of A dt."""
    A = np.array([[0.0, 1.0], [-W * W, -2.0 * zeta * W]])
    np.testing.assert_allclose(transition_matrix(W, zeta, DT), _expm_series(A * DT),
                               rtol=1e-12, atol=1e-12)


def test_critically_damped_closed_form_as_written():
    """zeta = 1: Ad = e^{-wt}[[1+wt, t], [-w^2 t, 1-wt]], bd = [1-e^{-wt}(1+wt), w^2 t e^{-wt}]."""
    d = design_lowpass(W, 1.0, DT)
    e, wt = math.exp(-W * DT), W * DT
    np.testing.assert_allclose(d.Ad, e * np.array([[1 + wt, DT], [-W * W * DT, 1 - wt]]),
                               rtol=1e-14)
    np.testing.assert_allclose(d.bd[:, 0], [1 - e * (1 + wt), W * W * DT * e], rtol=1e-14)


@pytest.mark.parametrize('zeta', [0.5, 1.0, 2.0])
def test_step_response_is_exact_at_the_samples(zeta):
    """Driven by a held unit step, the k-th output equals the continuous response at (k+1) dt."""
    d = design_lowpass(W, zeta, DT)
    state = LowPassState.at_rest(np.zeros(1))
    y = np.array([lowpass_step(d, state, np.ones(1))[0] for _ in range(50)])
    t = DT * np.arange(1, 51)
    np.testing.assert_allclose(y, _step_response(zeta, t), atol=1e-13)


def test_near_critical_damping_is_continuous_in_zeta():
    """zeta = 1 +- 1e-9 gives the same transition matrix as zeta = 1 (no cancellation)."""
    ref = transition_matrix(W, 1.0, DT)
    for zeta in (1.0 - 1e-9, 1.0 + 1e-9):
        np.testing.assert_allclose(transition_matrix(W, zeta, DT), ref, rtol=1e-7, atol=1e-9)


def test_unit_dc_gain_and_rest():
    """A constant input drives the output to that input; a filter at rest on it stays there."""
    d = design_lowpass(W, 1.0, DT)
    moving = LowPassState.at_rest(np.zeros(2))
    resting = LowPassState.at_rest(np.array([3.0, -2.0]))
    u = np.array([3.0, -2.0])
    for _ in range(300):
        y = lowpass_step(d, moving, u)
        y_rest = lowpass_step(d, resting, u)
        np.testing.assert_allclose(y_rest, u, rtol=1e-14)
    np.testing.assert_allclose(y, u, rtol=1e-9)
    np.testing.assert_allclose(moving.ydot, 0.0, atol=1e-8)


def test_output_is_continuous_for_a_step_input():
    """A unit step moves the output by at most w dt / e per step (first step: 1.8 %)."""
    d = design_lowpass(W, 1.0, DT)
    state = LowPassState.at_rest(np.zeros(1))
    y = [0.0] + [lowpass_step(d, state, np.ones(1))[0] for _ in range(100)]
    steps = np.diff(y)
    assert steps[0] == pytest.approx(1.0 - math.exp(-W * DT) * (1.0 + W * DT))
    assert steps[0] < 0.02
    assert np.all(steps >= 0.0)  # critically damped: no overshoot
    assert steps.max() <= W * DT / math.e + 1e-12
    assert y[-1] <= 1.0


def test_design_rejects_bad_parameters():
    """Non-positive or non-finite omega_c, zeta or dt raise ConfigError."""
    for args in ((0.0, 1.0, DT), (W, -1.0, DT), (W, 1.0, 0.0), (W, 1.0, math.nan),
                 (math.inf, 1.0, DT)):
        with pytest.raises(ConfigError):
            design_lowpass(*args)


def test_state_rejects_non_finite_rest_value():
    """LowPassState.at_rest refuses NaN."""
    with pytest.raises(InvalidInputError):
        LowPassState.at_rest(np.array([math.nan]))


def test_copy_is_independent():
    """Advancing a copy leaves the original state unchanged."""
    d = design_lowpass(W, 1.0, DT)
    state = LowPassState.at_rest(np.zeros(1))
    other = state.copy()
    lowpass_step(d, other, np.ones(1))
    assert state.y[0] == 0.0 and other.y[0] > 0.0


@pytest.mark.parametrize('zeta', (0.5, 0.7071, 1.0, 1.5))
def test_natural_frequency_puts_the_minus_3_db_point_at_the_cutoff(zeta):
    """|H(j omega_c)| = 1 / sqrt(2) for H = w^2 / (s^2 + 2 zeta w s + w^2), w from
    natural_frequency(omega_c, zeta); for zeta = 1, w = omega_c / sqrt(sqrt(2) - 1)."""
    w = filters.natural_frequency(20.0, zeta)
    s = 20.0j
    assert abs(w * w / (s * s + 2 * zeta * w * s + w * w)) == pytest.approx(2 ** -0.5,
                                                                            rel=1e-12)
    if zeta == 1.0:
        assert w == pytest.approx(20.0 / math.sqrt(math.sqrt(2) - 1), rel=1e-12)


def test_the_laws_filter_has_its_minus_3_db_point_at_table_1s_omega_c():
    """The paper calls omega_c the cutoff: the discrete filter the sliding law runs (exact
    zero-order hold at 100 Hz, output one hold ahead) passes 1 / sqrt(2) at omega_c = 20 rad/s
    (within the 1 % the hold's sinc costs there; it was 0.5 when omega_c was the natural
    frequency)."""
    from puma_osc.control import sliding
    from puma_osc.control.gains import SlidingGains
    g = SlidingGains.from_table1(3, [0, 1], [2])
    c = sliding._step_constants(g, DT)
    Ad = np.array(c.filter_entries).reshape(2, 2)
    bd = np.array([1.0 - Ad[0, 0], -Ad[1, 0]])
    z = np.exp(1j * g.omega_c * DT)
    gain = abs(z * np.linalg.solve(z * np.eye(2) - Ad, bd)[0])  # y_k = z_{k+1}[0]
    assert gain == pytest.approx(2 ** -0.5, rel=0.01)


@pytest.mark.parametrize('zeta', (0.5, 1.0, 2.0))
def test_the_update_is_the_matrix_form_and_runs_backwards(zeta):
    """lowpass_advance over t equals Ad z + bd u of the series matrix exponential, for random
    states and inputs; over -t it undoes that step; lowpass_step is the same update."""
    rng = np.random.default_rng(31)
    A = np.array([[0.0, 1.0], [-W * W, -2.0 * zeta * W]])
    for t in (DT, 0.037):
        Ad = _expm_series(A * t)
        bd = (np.eye(2) - Ad)[:, :1]
        z, u = rng.normal(size=(2, 4)) * [[1.0], [30.0]], rng.normal(size=4)
        y, ydot = filters.lowpass_advance(filters.transition_entries(W, zeta, t),
                                          z[0].tolist(), z[1].tolist(), u.tolist())
        np.testing.assert_allclose([y, ydot], Ad @ z + bd * u, rtol=1e-12, atol=1e-12)
        back = filters.lowpass_advance(filters.transition_entries(W, zeta, -t), y, ydot,
                                       u.tolist())
        np.testing.assert_allclose(back, z, rtol=1e-10, atol=1e-10)
        state = LowPassState(z.copy())
        lowpass_step(design_lowpass(W, zeta, t), state, u)
        np.testing.assert_array_equal(state.z, [y, ydot])

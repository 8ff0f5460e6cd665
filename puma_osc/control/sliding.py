"""Sliding control of the goal-positioned behaviour, section 3 of the paper (eqs. 15-35).

The law acts on the decoupled end-effector of eq. (9); the caller turns its u into
F = Lambda u + Pi v(xdot) + p (8) and Gamma = J^T F (7). The goal is fixed, so x~dot = xdot.

Paper symbol -> code name (per axis i unless said otherwise):
    x~ = x - x_d        x_tilde      position error [m | rad]                        (16)
    xdot                xdot         rate [m/s | rad/s]
    nu                  nu           velocity scaling, one value per block           (15)
    nudot               nu_dot       its derivative, nu^2 sigma_f (sigma filtered) [1/s]
    -lambda nu x~       xdot_d       desired velocity (the goal-positioned behaviour) (15), (31)
    s                   s            sliding surface s = xdot + lambda nu x~ [m/s]   (17)
    uhat                u_hat        control that keeps sdot = 0 on the model [m/s^2] (19)
    epsilon(xdot)       eps          bound on the dynamic uncertainty [m/s^2]        (23)
    k, k_d              k, k_d       switching gains, actual and desired [m/s^2]     (22), (31)
    phi                 phi          boundary-layer width [m/s]                      (28), (30)
    kbar                k_bar        gain inside the boundary layer [m/s^2]          (29)
    u_r                 u_r          robust term [m/s^2]                             (20), (27)
    u_L                 u_L          reaching term outside the layer [m/s^2]         (33), (34)
    u                   u            command of the unit mass [m/s^2]                (35)
(orientation axes: rad in place of m.)

Readings of the garbled transcription (docs/paper-notes.md):

* nu (15): one scalar for ALL position axes, nu_p = min(1, V_max / |lambda x~_p|) with |.| the
  Euclidean norm of the block (= lambda |x~_p| when lambda is the same on every axis), so the
  desired velocity keeps its direction towards the goal and the path stays straight; a
  separate scalar with omega_max for the orientation block. |x~| = 0 gives nu = 1.
* nudot is analytic: while saturated nudot = -nu (w . wdot) / |w|^2 with w = lambda x~, else
  0. It steps at the switch lambda |x~| = V_max (from lambda to 0 on a straight approach), which
  would make uhat step (13 m/s^2 at V_max = 0.381 m/s). The paper's second-order filter
  (omega_c, zeta_c) removes that step. Where it sits decides what it costs:
    - on nu itself: s would use a lagging nu; the reference simulation cruised ~20 % slow;
    - on nudot: nudot = V^2 / (lambda |x~|^2) grows like 1/|x~|^2 during the cruise, the
      filtered value lags it, uhat then brakes early and the arm cruises ~4 % below V_max in
      test_control_closed_loop.py (median 0.367 m/s for 0.381);
    - used here: nudot = nu^2 sigma with sigma = -(w . wdot) / (V_max |w|) [1/s], the
      approach speed in units of V_max / lambda. It is constant (= lambda) during the cruise
      at V_max and steps to 0 at the switch. The filter acts on sigma only; nu, nu^2 and s
      stay exact. The filter then has nothing to lag during the cruise (closed loop: median
      cruise 0.3812 m/s) and still smooths the switch (uhat_Z peaks at 5.5 m/s^2 instead of
      13.3 unfiltered). Its price: the deceleration starts ~1/omega_c late, and the 0.30 m
      move overshoots by 0.66 mm (none with the filter on nudot, which brakes early instead).
  SlidingOutput.nu_dot is nu^2 sigma_f (what uhat uses), nu_dot_raw is nu^2 sigma.
  ``SlidingGains.filter_on`` = 'nu_dot' or 'none' selects the other placements (for comparison).
* eps (23) = alpha_0 + alpha_1 |v(xdot_L)|, |v| the Euclidean norm of the velocity products of
  eq. (6), computed without forming v: |v|^2 = ((sum xdot_j^2)^2 + sum xdot_j^4) / 2. The rates
  are taken in length units, xdot_L = (xdot_position, L omega) with L = V_max / omega_max
  [m/rad]: one principle for the orientation block (``puma_osc.control.gains``), so that an
  orientation rate counts as much as the position speed it stands for (1 rad/s = V_max at
  omega_max = 1 rad/s), not 2.6 times more as its number in rad/s would.
* k_d (31)-(32): k with xdot replaced by the desired velocity -lambda nu x~ (uhat is the same).
* phi (28), integrated exactly over each step with k_d held (both branches relax towards the
  same equilibrium beta_0 k_d / lambda, at the rate lambda / beta_0^2 from above and lambda
  from below, so an exact exponential never crosses it); phi(0) = beta_0 k_d(0) / lambda (30).
* kbar (29) is clipped at 0: where the arm is much slower than desired, k - k_d < 0 can exceed
  (lambda / beta_0) phi, and a negative gain in -kbar sat(s / phi) would push s away from 0.
* u_L (34) is zero inside the layer, continuous at |s_i| = phi_i with slope k_L / alpha_L
  there, and tends to -k_L sgn(s_i) (33) far outside.
* switching='sgn': u_r = -k sgn(s) (20), phi is reported as 0 and u_L uses phi = 0.
"""

from dataclasses import dataclass, field
import math
from typing import NamedTuple

import numpy as np

from puma_osc.control.filters import (
    LowPassState,
    design_lowpass,
    natural_frequency,
    transition_entries,
)
from puma_osc.control.gains import AxisLayout, SlidingGains, axis_layout
from puma_osc.core.errors import ConfigError, InvalidInputError

# -- state and output ------------------------------------------------------------------------


@dataclass
class SlidingState:
    """Memory of the sliding law; the caller owns it (one per goal-positioned motion).

    Attributes:
        phi: boundary-layer widths (m,) at the coming tick [m/s | rad/s] (eq. 28).
        nu_filter: the second-order filter, one per block (position, orientation), on
            sigma = nudot / nu^2 (``gains.filter_on`` = 'sigma') or on nudot ('nu_dot'):
            z = (value, its rate), shape (2, 2) [1/s, 1/s^2].
        initialized: False until the first step, which applies eq. (30) and puts the filter at
            rest on its first input.
        phi_eq, filter_input: the inputs the last step held over its interval (the equilibrium
            beta_0 k_d / lambda of eq. 28 per axis, and the filter's input per block), so that
            ``sliding_catch_up`` can stretch or shrink that interval exactly.
    ``SlidingState()`` takes the size m of the first x_tilde; ``SlidingState.create(m)`` fixes it.
    nudot is analytic (from x~ and xdot), so no previous nu is kept.
    """

    phi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    nu_filter: LowPassState = field(default_factory=lambda: LowPassState.at_rest(np.zeros(2)))
    initialized: bool = False
    phi_eq: list = field(default_factory=list)
    filter_input: tuple = (0.0, 0.0)

    @classmethod
    def create(cls, m: int) -> 'SlidingState':
        """A fresh state for m operational coordinates."""
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1:
            raise ConfigError(f'm: expected a positive number of axes, got {m!r}')
        return cls(np.zeros(m), LowPassState.at_rest(np.zeros(2)), False)

    def reset(self):
        """Forget the memory: the next step starts again with eq. (30) (e.g. for a new goal)."""
        self.phi = np.zeros_like(self.phi)
        self.nu_filter = LowPassState.at_rest(np.zeros(2))
        self.initialized = False
        self.phi_eq = []
        self.filter_input = (0.0, 0.0)

    def copy(self) -> 'SlidingState':
        """An independent copy (to replay a tick without advancing this state)."""
        return SlidingState(self.phi.copy(), self.nu_filter.copy(), self.initialized,
                            list(self.phi_eq), self.filter_input)


class SlidingOutput(NamedTuple):
    """Every signal of one tick of the sliding law, (m,) each (units: see the module docstring).

    phi is the width used at this tick (0 in 'sgn' mode); nu_dot is the filtered derivative
    that uhat uses, nu_dot_raw the analytic one. (An immutable record; a NamedTuple because a
    frozen dataclass of 13 fields costs ~10 us to build, a noticeable part of a servo tick.)
    """

    nu: np.ndarray
    nu_dot: np.ndarray
    nu_dot_raw: np.ndarray
    xdot_d: np.ndarray
    s: np.ndarray
    phi: np.ndarray
    k: np.ndarray
    k_d: np.ndarray
    k_bar: np.ndarray
    u_hat: np.ndarray
    u_r: np.ndarray
    u_L: np.ndarray
    u: np.ndarray


# -- one function per equation block (no checks: sliding_step validates) ---------------------


def smooth_saturation(r: float, band: float) -> tuple:
    """(g, g') of the C^1 speed profile: the desired speed in units of the limit, g(r), for
    r = lambda |x~| / V [-]. g(r) = r up to 1 - band, 1 from 1 + band on, and in between the
    parabola r - (r - 1 + band)^2 / (4 band), whose value and slope meet both ends (band = 0:
    min(r, 1), the paper's saturation)."""
    if r <= 1.0 - band:
        return r, 1.0
    if r >= 1.0 + band:
        return 1.0, 0.0
    a = r - (1.0 - band)
    return r - a * a / (4.0 * band), 1.0 - a / (2.0 * band)


def _profile(n2: float, wdw: float, v_limit: float, band: float) -> tuple:
    """(nu, sigma) of a block from |w|^2 = n2, w . wdot = wdw, the limit V and the band."""
    if band == 0.0:  # the paper's nu = min(1, V / |w|)
        if n2 <= v_limit * v_limit:  # unsaturated, including |x~| = 0
            return 1.0, 0.0
        norm = math.sqrt(n2)
        return v_limit / norm, -wdw / (v_limit * norm)
    norm = math.sqrt(n2)
    r = norm / v_limit
    if r <= 1.0 - band:  # linear, including |x~| = 0
        return 1.0, 0.0
    rdot = wdw / (norm * v_limit)  # d/dt of lambda |x~| / V
    if r >= 1.0 + band:
        return 1.0 / r, -rdot  # nu = 1 / r: nudot = -rdot / r^2 = nu^2 (-rdot)
    g, gp = smooth_saturation(r, band)
    nu = g / r
    return nu, (gp * r - g) / (r * r) * rdot / (nu * nu)  # sigma = nudot / nu^2


def _block_scaling(w: np.ndarray, w_dot: np.ndarray, axes: np.ndarray, v_limit: float,
                   band: float = 0.0):
    """(nu, sigma) of one block (15): w = lambda x~ over the block, v_limit its speed limit,
    band the width of the C^1 blend (0: the paper's min)."""
    if axes.shape[0] == 0:
        return 1.0, 0.0
    wb = w[axes]
    return _profile(float(wb.dot(wb)), float(wb.dot(w_dot[axes])), v_limit, band)


def block_scaling(lam, v_max: float, omega_max: float, layout: AxisLayout,
                  x_tilde: np.ndarray, xdot: np.ndarray, band: float = 0.0):
    """nu (15) and sigma = nudot / nu^2 [1/s] (unfiltered), one value per block.

    With w = lambda x~ over the block and V = v_max (position block) or omega_max (orientation
    block): nu = min(1, V / |w|) (|w| = 0 gives 1). While saturated (|w| > V),
    nudot = -nu (w . wdot) / |w|^2 = nu^2 sigma with sigma = -(w . wdot) / (V |w|), and
    sigma = 0 otherwise. On a straight approach sigma = lambda (approach speed) / V: it is
    constant (lambda) during the cruise at V and steps to 0 at the switch lambda |x~| = V.
    An empty block has nu = 1, sigma = 0.

    With ``band`` > 0 the desired speed is the C^1 profile ``smooth_saturation``: nu =
    g(r) / r with r = |w| / V, and nudot = nu'(r) rdot is continuous; sigma = nudot / nu^2.

    Args:
        lam: lambda [1/s], scalar or (m,).
        v_max [m/s], omega_max [rad/s]: the speed limits of the two blocks.
        layout: AxisLayout of x.
        x_tilde, xdot: (m,) [m | rad], [m/s | rad/s].

    Returns:
        (nu, sigma), each an array (2,): (position block, orientation block).
    """
    w = lam * x_tilde
    w_dot = lam * xdot
    nu_p, sigma_p = _block_scaling(w, w_dot, layout.position_axes, v_max, band)
    nu_o, sigma_o = _block_scaling(w, w_dot, layout.orientation_axes, omega_max, band)
    return np.array((nu_p, nu_o)), np.array((sigma_p, sigma_o))


def velocity_scaling(lam, v_max: float, omega_max: float, layout: AxisLayout,
                     x_tilde: np.ndarray, xdot: np.ndarray, band: float = 0.0):
    """nu (15) and its analytic derivative nudot = nu^2 sigma [1/s] (unfiltered) per axis:
    ``block_scaling`` spread over the axes of each block. Returns (nu, nu_dot), (m,) each."""
    nu, sigma = block_scaling(lam, v_max, omega_max, layout, x_tilde, xdot, band)
    index = layout.block_index
    return nu[index], (nu * nu * sigma)[index]


def desired_velocity_of(lam, nu: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
    """xdot_d = -lambda nu x~ (15), the goal-positioned behaviour [m/s | rad/s]."""
    return -(lam * nu) * x_tilde


def sliding_surface(xdot: np.ndarray, xdot_d: np.ndarray) -> np.ndarray:
    """s = xdot + lambda nu x~ = xdot - xdot_d (17) [m/s | rad/s]."""
    return xdot - xdot_d


def equivalent_control(lam, nu: np.ndarray, nu_dot: np.ndarray, x_tilde: np.ndarray,
                       xdot: np.ndarray) -> np.ndarray:
    """uhat = -lambda (nu x~dot + nudot x~) (19), x~dot = xdot for a fixed goal [m/s^2]."""
    return -lam * (nu * xdot + nu_dot * x_tilde)


def velocity_products_norm(xdot: np.ndarray) -> float:
    """|v(xdot)|, the Euclidean norm of the velocity products of eq. (6).

    sum_{j <= k} (xdot_j xdot_k)^2 = ((sum_j xdot_j^2)^2 + sum_j xdot_j^4) / 2.
    """
    sq = xdot * xdot
    total = float(xdot.dot(xdot))
    return math.sqrt(0.5 * (total * total + float(sq.dot(sq))))


def length_scale(gains) -> float:
    """L = V_max / omega_max [m/rad]: the length one radian of the orientation block stands
    for (the principle of ``puma_osc.control.gains``)."""
    return float(gains.v_max) / float(gains.omega_max)


def length_scaled_rates(xdot: np.ndarray, layout: AxisLayout, scale: float) -> np.ndarray:
    """xdot_L = (xdot on the position axes, L xdot on the orientation axes) [m/s]: the rates in
    length units whose velocity products eq. (23) bounds."""
    return np.where(layout.orientation_mask, xdot * scale, xdot)


def uncertainty_bound(alpha_0, alpha_1, v_norm: float) -> np.ndarray:
    """eps = alpha_0 + alpha_1 |v(xdot)| (23), per axis [m/s^2 | rad/s^2]."""
    return alpha_0 + alpha_1 * v_norm


def switching_gain(beta_0: float, abs_u_hat: np.ndarray, eps: np.ndarray, eta) -> np.ndarray:
    """k = (beta_0 - 1) |uhat| + beta_0 (eps + eta) (22); with eps_d it is k_d (31)."""
    return (beta_0 - 1.0) * abs_u_hat + beta_0 * (eps + eta)


def boundary_layer_equilibrium(lam, beta_0: float, k_d: np.ndarray) -> np.ndarray:
    """phi* = beta_0 k_d / lambda, the equilibrium of both branches of eq. (28) and the
    initial width phi(0) of eq. (30) [m/s | rad/s]."""
    return beta_0 * k_d / lam


def boundary_layer_decays(lam, beta_0: float, dt: float):
    """(exp(-lambda dt), exp(-lambda dt / beta_0^2)): the factors by which phi - phi* shrinks
    over one step dt below and above the equilibrium (eq. 28)."""
    lam = np.asarray(lam, dtype=float)
    return np.exp(-lam * dt), np.exp(-lam * dt / (beta_0 * beta_0))


def boundary_layer_advance(phi: np.ndarray, phi_eq: np.ndarray, decay_below,
                           decay_above) -> np.ndarray:
    """phi after one step of eq. (28), integrated exactly with k_d held [m/s | rad/s].

    lambda phi >= beta_0 k_d: phidot = -lambda phi / beta_0^2 + k_d / beta_0
    lambda phi <  beta_0 k_d: phidot = -lambda phi + beta_0 k_d
    Both branches relax to phi* = beta_0 k_d / lambda, so phi(t + dt) = phi* + (phi - phi*) r
    with r = exp(-lambda dt / beta_0^2) from above and exp(-lambda dt) from below
    (``boundary_layer_decays``): phi never crosses phi* within a step.
    """
    decay = np.where(phi >= phi_eq, decay_above, decay_below)
    return phi_eq + (phi - phi_eq) * decay


def interpolation_gain(k: np.ndarray, k_d: np.ndarray, phi: np.ndarray, lam,
                       beta_0: float) -> np.ndarray:
    """kbar = k - k_d + (lambda / beta_0) phi (29), clipped at 0 [m/s^2 | rad/s^2]."""
    return np.maximum(k - k_d + (lam / beta_0) * phi, 0.0)


def robust_term(k_bar: np.ndarray, s: np.ndarray, abs_s: np.ndarray,
                phi: np.ndarray) -> np.ndarray:
    """u_r = -kbar sat(s / phi) (27), sat(s / phi) = s / max(|s|, phi) [m/s^2 | rad/s^2]."""
    return -k_bar * s / np.maximum(abs_s, phi)


def switching_term(k: np.ndarray, s: np.ndarray) -> np.ndarray:
    """u_r = -k sgn(s) (20) [m/s^2 | rad/s^2]."""
    return -k * np.sign(s)


def reaching_term(s: np.ndarray, abs_s: np.ndarray, phi, k_L, alpha_L) -> np.ndarray:
    """u_L (34): 0 for |s| <= phi, else -sgn(s) k_L d / (alpha_L + d), d = |s| - phi.

    For s >= phi this is -(s - phi) k_L / (alpha_L + (s - phi)), for s <= -phi it is
    -(s + phi) k_L / (alpha_L - (s + phi)), as printed [m/s^2 | rad/s^2].
    """
    d = np.maximum(abs_s - phi, 0.0)
    return np.sign(s) * (-k_L * d / (alpha_L + d))


def command(u_hat: np.ndarray, u_r: np.ndarray, u_L: np.ndarray, g_0: float) -> np.ndarray:
    """u = (uhat + u_r + u_L) / g_0 (35) [m/s^2 | rad/s^2]."""
    return (u_hat + u_r + u_L) / g_0


# -- checks ----------------------------------------------------------------------------------


_FLOAT = np.dtype(float)


def _vector(name: str, value, unit: str) -> np.ndarray:
    arr = value if type(value) is np.ndarray and value.dtype is _FLOAT else \
        np.asarray(value, dtype=float)
    if arr.ndim != 1:
        raise InvalidInputError(f'{name}: expected a 1-D vector [{unit}], got shape {arr.shape}')
    return arr


def check_error_and_rate(gains, x_tilde, xdot):
    """x_tilde, xdot as finite float vectors of one size m (the gains' m if they have one).

    Raises:
        InvalidInputError: not 1-D, sizes differ, not finite, or not the gains' size.
    """
    x_tilde = _vector('x_tilde', x_tilde, 'm | rad')
    xdot = _vector('xdot', xdot, 'm/s | rad/s')
    m = x_tilde.shape[0]
    if xdot.shape != (m,):
        raise InvalidInputError(
            f'xdot: expected {m} values like x_tilde [m/s | rad/s], got shape {xdot.shape}')
    # One cheap test for NaN and inf in both (it also rejects entries beyond ~1e150, whose
    # squares overflow: no operational coordinate or rate is anywhere near that).
    if not math.isfinite(float(x_tilde.dot(x_tilde)) + float(xdot.dot(xdot))):
        bad, vals = ('x_tilde', x_tilde) if not np.isfinite(x_tilde).all() else ('xdot', xdot)
        raise InvalidInputError(
            f'{bad}: expected finite numbers (of magnitude < 1e150), got {vals.tolist()}')
    if gains.m is not None and gains.m != m:
        raise InvalidInputError(f'x_tilde: the gains are for {gains.m} axes, got {m} values')
    return x_tilde, xdot


def check_inputs(gains, x_tilde, xdot, dt, position_axes, orientation_axes=None):
    """Checked (x_tilde, xdot, layout); ``position_axes`` may be an AxisLayout (then
    ``orientation_axes`` is None).

    Raises:
        InvalidInputError: see ``check_error_and_rate``; dt not a finite number > 0; a layout
            for another m. ConfigError: axis indices that do not partition 0..m-1.
    """
    x_tilde, xdot = check_error_and_rate(gains, x_tilde, xdot)
    try:
        dt_ok = 0.0 < dt < math.inf
    except TypeError:
        dt_ok = False
    if not dt_ok:
        raise InvalidInputError(f'dt: expected a finite step > 0 [s], got {dt!r}')
    m = x_tilde.shape[0]
    if orientation_axes is None and type(position_axes) is AxisLayout:
        layout = position_axes
        if layout.m != m:
            raise InvalidInputError(f'x_tilde: the layout is for {layout.m} axes, got {m}')
    else:
        layout = axis_layout(m, position_axes, orientation_axes)
    return x_tilde, xdot, layout


# -- the law ---------------------------------------------------------------------------------


def desired_velocity(gains, x_tilde, position_axes, orientation_axes=None) -> np.ndarray:
    """xdot_d = -lambda nu x~ (15), the velocity the sliding surface s = 0 asks for.

    Its position block has magnitude min(|lambda x~_p|, V_max) and points at the goal (for a
    lambda common to the position axes); the orientation block is limited to omega_max.
    Works with SlidingGains and VelocityPDGains; ``position_axes`` may be an AxisLayout.
    """
    x_tilde, xdot, layout = check_inputs(gains, x_tilde, np.zeros(np.shape(x_tilde)), 1.0,
                                         position_axes, orientation_axes)
    nu, _ = velocity_scaling(gains.lam, gains.v_max, gains.omega_max, layout, x_tilde, xdot,
                             getattr(gains, 'switch_band', 0.0))
    return desired_velocity_of(gains.lam, nu, x_tilde)


@dataclass(frozen=True, eq=False)
class _StepConstants:
    """What sliding_step derives from (gains, dt) alone, computed once per pair, as Python
    floats: for m = 3 or 6 a loop over the axes in floats is several times faster than numpy
    calls on vectors of that size (``python -m puma_osc.bench.control``)."""

    filter_on: str
    boundary_layer: bool
    a00: float  # the filter's Ad and bd (filters.py)
    a01: float
    a10: float
    a11: float
    b0: float
    b1: float
    v_max: float
    omega_max: float
    length_scale: float  # L = V_max / omega_max [m/rad]                (23) reading
    switch_band: float  # width of the C^1 speed profile around the switch (15)
    margin: float  # beta_0 - 1                                          (22)
    inv_g0: float  # 1 / g_0                                             (35)
    per_m: dict  # m -> per-axis float lists (``_axis_constants``)


@dataclass(frozen=True, eq=False)
class _AxisConstants:
    """Per-axis constants of one (gains, dt, m), as lists of m floats."""

    lam: list  # lambda                                                  (15)
    neg_lam: list  # -lambda                                             (19)
    gain_base: list  # beta_0 (alpha_0 + eta)                            (22)-(23)
    gain_slope: list  # beta_0 alpha_1                                   (22)-(23)
    b0_over_lam: list  # beta_0 / lambda                                 (28), (30)
    lam_over_b0: list  # lambda / beta_0                                 (29)
    decay_below: list  # exp(-lambda dt)                                 (28)
    decay_above: list  # exp(-lambda dt / beta_0^2)                      (28)
    neg_k_L: list  # -k_L                                                (34)
    alpha_L: list  # alpha_L                                             (34)


_CONSTANTS: dict = {}
_CONSTANTS_MAX = 32


def _step_constants(gains: SlidingGains, dt: float) -> _StepConstants:
    # SlidingGains is immutable and hashes by identity (eq=False).
    key = (gains, dt)
    c = _CONSTANTS.get(key)
    if c is None:
        if len(_CONSTANTS) >= _CONSTANTS_MAX:
            _CONSTANTS.clear()
        lp = design_lowpass(natural_frequency(gains.omega_c, gains.zeta_c), gains.zeta_c,
                            float(dt))  # omega_c is the -3 dB cutoff (filters.py)
        (a00, a01), (a10, a11) = lp.Ad.tolist()
        c = _CONSTANTS[key] = _StepConstants(
            filter_on=gains.filter_on, boundary_layer=gains.switching == 'boundary_layer',
            a00=a00, a01=a01, a10=a10, a11=a11, b0=float(lp.bd[0, 0]), b1=float(lp.bd[1, 0]),
            v_max=float(gains.v_max), omega_max=float(gains.omega_max),
            length_scale=length_scale(gains), switch_band=float(gains.switch_band),
            margin=float(gains.beta_0) - 1.0,
            inv_g0=1.0 / float(gains.g_0), per_m={})
    return c


def _axis_constants(c: _StepConstants, gains: SlidingGains, dt: float,
                    m: int) -> _AxisConstants:
    a = c.per_m.get(m)
    if a is None:
        b0 = float(gains.beta_0)

        def per_axis(value) -> np.ndarray:
            return np.broadcast_to(np.asarray(value, dtype=float), (m,))

        lam = per_axis(gains.lam)
        below, above = boundary_layer_decays(lam, b0, dt)
        a = c.per_m[m] = _AxisConstants(
            lam=lam.tolist(), neg_lam=(-lam).tolist(),
            gain_base=(b0 * (per_axis(gains.alpha_0) + per_axis(gains.eta))).tolist(),
            gain_slope=(b0 * per_axis(gains.alpha_1)).tolist(),
            b0_over_lam=(b0 / lam).tolist(), lam_over_b0=(lam / b0).tolist(),
            decay_below=per_axis(below).tolist(), decay_above=per_axis(above).tolist(),
            neg_k_L=(-per_axis(gains.k_L)).tolist(), alpha_L=per_axis(gains.alpha_L).tolist())
    return a


def _block_scaling_floats(lam: list, xt: list, xd: list, axes: tuple, v_limit: float,
                          band: float):
    """``_block_scaling`` in floats: (nu, sigma) of one block (15)."""
    if not axes:
        return 1.0, 0.0
    n2 = 0.0
    wdw = 0.0
    for i in axes:
        w = lam[i] * xt[i]
        n2 += w * w
        wdw += w * (lam[i] * xd[i])
    return _profile(n2, wdw, v_limit, band)


def _products_norm_floats(v: list) -> float:
    """``velocity_products_norm`` in floats."""
    total = 0.0
    fourth = 0.0
    for vi in v:
        sq = vi * vi
        total += sq
        fourth += sq * sq
    return math.sqrt(0.5 * (total * total + fourth))


def sliding_step(gains: SlidingGains, state: SlidingState, x_tilde, xdot, dt: float,
                 position_axes, orientation_axes=None, speed_scale: float = 1.0
                 ) -> SlidingOutput:
    """One servo tick of the sliding law (eqs. 15-35); advances ``state`` by dt.

    The arithmetic of the equation-block functions above, fused into one loop over the axes
    in Python floats (constants per (gains, dt) cached, shared subexpressions reused) to keep
    the tick short; test_control_sliding.py checks that it equals their composition.

    Args:
        gains: SlidingGains.
        state: SlidingState of this motion (phi, the switch filter); updated in place.
        x_tilde: x - x_goal (m,) [m | rad] (angles wrapped).
        xdot: (m,) [m/s | rad/s].
        dt: servo period [s]: the filter and phi are advanced over it, holding this tick's
            inputs (zero-order hold).
        position_axes, orientation_axes: indices of the two blocks of x, or an AxisLayout
            (``axis_layout(m, ...)``) as position_axes and orientation_axes omitted.
        speed_scale: factor in (0, 1] on V_max and omega_max (the servo slows down near a
            singularity); 1 leaves the gains as they are.

    Returns:
        SlidingOutput; its u is the command of eq. (35) for F = Lambda u + Pi v + p (8).

    Raises:
        InvalidInputError: non-finite or ill-shaped x_tilde / xdot, dt <= 0, a state of
            another size (the state is then left untouched). ConfigError: bad axis indices.
    """
    x_tilde, xdot, layout = check_inputs(gains, x_tilde, xdot, dt, position_axes,
                                         orientation_axes)
    if not 0.0 < speed_scale <= 1.0:
        raise InvalidInputError(f'speed_scale: expected a number in (0, 1], got {speed_scale!r}')
    m = x_tilde.shape[0]
    if state.phi.shape != (m,):
        if state.initialized or state.phi.shape[0] != 0:
            raise InvalidInputError(
                f'state: made for {state.phi.shape[0]} axes, x_tilde has {m}')
        state.phi = np.zeros(m)  # a fresh state takes the size of its inputs
    c = _step_constants(gains, dt)
    a = _axis_constants(c, gains, dt, m)
    first = not state.initialized
    xt = x_tilde.tolist()
    xd = xdot.tolist()
    lam = a.lam

    # nu (15) and its analytic derivative per block (position, orientation);
    # nudot = nu^2 sigma; by default the filter acts on sigma and nu^2 stays exact (module
    # docstring); gains.filter_on selects the alternatives.
    v_max, omega_max = c.v_max, c.omega_max
    if speed_scale != 1.0:
        v_max, omega_max = v_max * speed_scale, omega_max * speed_scale
    band = c.switch_band
    nu_p, sig_p = _block_scaling_floats(lam, xt, xd, layout.position_tuple, v_max, band)
    nu_o, sig_o = _block_scaling_floats(lam, xt, xd, layout.orientation_tuple, omega_max, band)
    nu2_p, nu2_o = nu_p * nu_p, nu_o * nu_o
    raw_p, raw_o = nu2_p * sig_p, nu2_o * sig_o
    filter_on = c.filter_on
    if filter_on == 'none':
        nd_p, nd_o = raw_p, raw_o
    else:
        u_p, u_o = (sig_p, sig_o) if filter_on == 'sigma' else (raw_p, raw_o)
        if first:
            y_p, y_o, yd_p, yd_o = u_p, u_o, 0.0, 0.0
        else:
            (y_p, y_o), (yd_p, yd_o) = state.nu_filter.z.tolist()
        # z <- Ad z + bd u (filters.lowpass_step), both blocks
        y_p, yd_p = (c.a00 * y_p + c.a01 * yd_p + c.b0 * u_p,
                     c.a10 * y_p + c.a11 * yd_p + c.b1 * u_p)
        y_o, yd_o = (c.a00 * y_o + c.a01 * yd_o + c.b0 * u_o,
                     c.a10 * y_o + c.a11 * yd_o + c.b1 * u_o)
        state.nu_filter = LowPassState(np.array(((y_p, y_o), (yd_p, yd_o))))
        state.filter_input = (u_p, u_o)
        nd_p, nd_o = (nu2_p * y_p, nu2_o * y_o) if filter_on == 'sigma' else (y_p, y_o)

    # |v(xdot)| and |v(xdot_d)| = |v(lam nu x~)| for k (22)-(23) and k_d (31)-(32).
    block = layout.block_tuple
    lnx = [lam[i] * (nu_o if block[i] else nu_p) * xt[i] for i in range(m)]
    # the rates in length units (eq. 23 reading): orientation rates times L = V_max / omega_max
    scale = c.length_scale
    v_norm = _products_norm_floats([xd[i] * scale if block[i] else xd[i] for i in range(m)])
    v_norm_d = _products_norm_floats([lnx[i] * scale if block[i] else lnx[i]
                                      for i in range(m)])
    dv = v_norm - v_norm_d
    phi_prev = None if first else state.phi.tolist()
    margin, inv_g0, boundary = c.margin, c.inv_g0, c.boundary_layer
    rows = [[0.0] * m for _ in range(13)]
    (r_nu, r_nd, r_ndr, r_xdd, r_s, r_phi, r_k, r_kd, r_kbar, r_uh, r_ur, r_uL, r_u) = rows
    phi_next = [0.0] * m
    phi_eqs = [0.0] * m
    for i in range(m):
        if block[i]:
            nu, nd, ndr = nu_o, nd_o, raw_o
        else:
            nu, nd, ndr = nu_p, nd_p, raw_p
        x_i, v_i, l_i = xt[i], xd[i], lnx[i]
        # desired velocity (15), surface (17), equivalent control (19)
        s = v_i + l_i
        abs_s = abs(s)
        u_hat = a.neg_lam[i] * (nu * v_i + nd * x_i)
        # k (22)-(23), k_d (31)-(32)
        k_common = margin * abs(u_hat) + a.gain_base[i]
        slope = a.gain_slope[i]
        k = k_common + slope * v_norm
        k_d = k_common + slope * v_norm_d
        if boundary:
            # phi(0) = phi* = beta_0 k_d / lambda (30); kbar (29), clipped at 0; u_r (27).
            phi_eq = a.b0_over_lam[i] * k_d
            phi_eqs[i] = phi_eq
            phi = phi_eq if first else phi_prev[i]
            k_bar = max(slope * dv + a.lam_over_b0[i] * phi, 0.0)
            wide = abs_s if abs_s > phi else phi
            sat = s / wide if wide > 0.0 else 0.0
            u_r = -(k_bar * sat)
            # u_L (34): sat = sgn(s) wherever d = |s| - phi > 0, and d = 0 inside the layer.
            d = abs_s - phi if abs_s > phi else 0.0
            u_L = sat * (a.neg_k_L[i] * d / (a.alpha_L[i] + d))
            # phi over the coming step (28).
            decay = a.decay_above[i] if phi >= phi_eq else a.decay_below[i]
            phi_next[i] = phi_eq + (phi - phi_eq) * decay
        else:
            # u_r = -k sgn(s) (20); u_L (34) with phi = 0; phi reported as 0.
            phi = 0.0
            k_bar = k
            sgn = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
            u_r = -(k * sgn)
            u_L = sgn * (a.neg_k_L[i] * abs_s / (a.alpha_L[i] + abs_s))
        r_nu[i], r_nd[i], r_ndr[i], r_xdd[i], r_s[i], r_phi[i] = nu, nd, ndr, -l_i, s, phi
        r_k[i], r_kd[i], r_kbar[i], r_uh[i], r_ur[i], r_uL[i] = k, k_d, k_bar, u_hat, u_r, u_L
        r_u[i] = (u_hat + u_r + u_L) * inv_g0  # u (35)
    if boundary:
        state.phi = np.array(phi_next)
        state.phi_eq = phi_eqs
    state.initialized = True
    out = np.array(rows)  # one conversion; the fields are its rows
    return SlidingOutput(*out)


def sliding_catch_up(gains: SlidingGains, state: SlidingState, delta: float):
    """Stretch (delta > 0) or shrink (delta < 0) the interval the last step integrated over by
    ``delta`` [s], holding that step's inputs: the boundary layer phi (28) and the filter move
    on exactly as if the step's dt had been dt + delta (the exponentials compose:
    e^{-r dt} e^{-r delta} = e^{-r (dt + delta)}; the filter's zero-order-hold transition
    likewise).

    The servo calls it when the stamps of two consecutive ticks are not one period apart: a tick
    that came late (missed ticks, a stall) then integrates the time that passed instead of
    losing it, an early one does not integrate time twice. |delta| should stay below a few
    periods (the servo bounds it). A state that has not stepped yet is left as it is.
    """
    if not state.initialized or delta == 0.0:
        return
    delta = float(delta)
    if gains.switching == 'boundary_layer' and state.phi_eq:
        b0 = float(gains.beta_0)
        lam = np.broadcast_to(np.asarray(gains.lam, dtype=float), state.phi.shape)
        phi = state.phi.tolist()
        for i, (p, p_eq) in enumerate(zip(phi, state.phi_eq, strict=True)):
            rate = lam[i] / (b0 * b0) if p >= p_eq else lam[i]  # the branch of eq. (28)
            phi[i] = p_eq + (p - p_eq) * math.exp(-rate * delta)
        state.phi = np.array(phi)
    if gains.filter_on != 'none':
        w = natural_frequency(float(gains.omega_c), float(gains.zeta_c))
        a00, a01, a10, a11 = transition_entries(w, float(gains.zeta_c), delta)
        (y_p, y_o), (yd_p, yd_o) = state.nu_filter.z.tolist()
        u_p, u_o = state.filter_input
        # z <- Ad(delta) z + (I - Ad(delta)) [1, 0]^T u: the equilibrium of input u is (u, 0)
        y_p, yd_p = (u_p + a00 * (y_p - u_p) + a01 * yd_p, a10 * (y_p - u_p) + a11 * yd_p)
        y_o, yd_o = (u_o + a00 * (y_o - u_o) + a01 * yd_o, a10 * (y_o - u_o) + a11 * yd_o)
        state.nu_filter = LowPassState(np.array(((y_p, y_o), (yd_p, yd_o))))

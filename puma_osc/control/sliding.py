"""Sliding control of the goal-positioned behaviour, section 3 of the paper (eqs. 15-35).

The law acts on the decoupled end-effector of eq. (9); the caller turns its u into
F = Lambda u + Pi v(xdot) + p (8) and Gamma = J^T F (7) (``puma_osc.control.rule``). The goal
is fixed, so x~dot = xdot.

Each equation is written once, in ``sliding_step`` and the few functions it calls (one loop
over the axes in Python floats, which for m = 3 or 6 is several times faster than numpy calls
on vectors of that size: ``python -m puma_osc.bench.control``). test/sliding_reference.py
writes eqs. (15)-(35) again, one numpy function per equation, as the oracle that
test_control_sliding.py checks ``sliding_step`` against.

Paper symbol -> code name (per axis i unless said otherwise):
    x~ = x - x_d        x_tilde      position error [m | rad]                        (16)
    xdot                xdot         rate [m/s | rad/s]
    nu                  nu           velocity scaling, one value per block           (15)
    nudot               nu_dot       its derivative, nu^2 sigma [1/s] (filtered: see below)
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
* The switch. With the paper's min (``switch_band`` = 0), nudot is analytic: while saturated
  nudot = -nu (w . wdot) / |w|^2 with w = lambda x~, else 0. It steps at the switch
  lambda |x~| = V_max (from lambda to 0 on a straight approach), which would make uhat step
  (13 m/s^2 at V_max = 0.381 m/s).
  - Default (``switch_band`` = 0.5, ``filter_on`` = 'none', config/servo.yaml): the desired
    speed follows the C^1 profile ``smooth_saturation`` around the switch instead of the min,
    so nudot is continuous and exact, and no filter runs (omega_c and zeta_c are then unused).
  - The paper's way (``switch_band`` = 0 with a filter): its second-order filter (omega_c,
    zeta_c; puma_osc.control.filters) removes the step. Where it sits decides what it costs:
    * on nu itself: s would use a lagging nu; the reference simulation cruised ~20 % slow
      (not offered);
    * on nudot (``filter_on`` = 'nu_dot'): nudot = V^2 / (lambda |x~|^2) grows like 1/|x~|^2
      during the cruise, the filtered value lags it, uhat then brakes early and the arm
      cruises ~4 % below V_max (test_control_closed_loop.py: median 0.367 m/s for 0.381);
    * on sigma (``filter_on`` = 'sigma'): nudot = nu^2 sigma with
      sigma = -(w . wdot) / (V_max |w|) [1/s], the approach speed in units of V_max / lambda.
      It is constant (= lambda) during the cruise at V_max and steps to 0 at the switch. The
      filter acts on sigma only; nu, nu^2 and s stay exact, so it has nothing to lag during
      the cruise (closed loop: median cruise 0.3812 m/s) and still smooths the switch (uhat_Z
      peaks at 5.5 m/s^2 instead of 13.3 unfiltered). Its price: the deceleration starts
      ~1/omega_c late, and the 0.30 m move overshoots by 0.66 mm.
  SlidingOutput.nu_dot is the nudot that uhat uses (filtered if a filter runs), nu_dot_raw
  the analytic one; they are equal with ``filter_on`` = 'none'.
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
    lowpass_advance,
    natural_frequency,
    transition_entries,
)
from puma_osc.control.gains import AxisLayout, SlidingGains, axis_layout, length_scale
from puma_osc.core.errors import ConfigError, InvalidInputError

# -- state and output ------------------------------------------------------------------------


@dataclass
class SlidingState:
    """Memory of the sliding law; the caller owns it (one per goal-positioned motion).

    Attributes:
        phi: boundary-layer widths (m,) at the coming tick [m/s | rad/s] (eq. 28).
        nu_filter: the second-order filter, one per block (position, orientation), on
            sigma = nudot / nu^2 (``gains.filter_on`` = 'sigma') or on nudot ('nu_dot'):
            z = (value, its rate), shape (2, 2) [1/s, 1/s^2]; unused with 'none' (the
            default).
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

    phi is the width used at this tick (0 in 'sgn' mode); nu_dot is the nudot that uhat uses
    (filtered if a filter runs), nu_dot_raw the analytic one. (An immutable record; a
    NamedTuple because a frozen dataclass of 13 fields costs ~10 us to build, a noticeable part
    of a servo tick. The fields are the columns of one (m, 13) array, so not contiguous.)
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


# -- eq. (15): the speed profile of a block ------------------------------------------------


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


def scaled_speed(r: float, band: float, scale: float) -> float:
    """The desired speed of a block in units of its limit V at the speed scale ``scale`` in
    (0, 1] (the law then runs with the limit scale V, ``sliding_step``'s speed_scale):
    scale g(r / scale) with r = lambda |x~| / V [-] (``smooth_saturation``). It does not
    decrease with the scale (g is concave with g(0) = 0, so g(u) - u g'(u) >= 0), and at
    scale 1 it is g(r); r = inf stands for a desired velocity proportional to the scale (PD of
    eq. 13)."""
    if math.isinf(r):
        return scale
    return scale * smooth_saturation(r / scale, band)[0]


def block_profile(n2: float, wdw: float, v_limit: float, band: float) -> tuple:
    """(nu, sigma) of a block (15) from |w|^2 = n2 and w . wdot = wdw (w = lambda x~ over the
    block), its speed limit V and the band of the C^1 profile (0: the paper's min).

    nu = g(r) / r with r = |w| / V (``smooth_saturation``; band 0: nu = min(1, V / |w|)), and
    sigma = nudot / nu^2 [1/s] (unfiltered): band 0 and saturated, sigma = -(w . wdot) /
    (V |w|); 0 where nu = 1 (|w| = 0 included)."""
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


def block_scaling(lam: list, xt: list, xd: list, axes: tuple, v_limit: float,
                  band: float) -> tuple:
    """(nu, sigma) of one block (15) in floats: lam, xt, xd the per-axis lambda [1/s], x~
    [m | rad] and xdot [m/s | rad/s] as lists, axes the block's indices. An empty block has
    nu = 1, sigma = 0."""
    if not axes:
        return 1.0, 0.0
    n2 = 0.0
    wdw = 0.0
    for i in axes:
        w = lam[i] * xt[i]
        n2 += w * w
        wdw += w * (lam[i] * xd[i])
    return block_profile(n2, wdw, v_limit, band)


def _desired_rates(lam: list, nu_p: float, nu_o: float, block: tuple, xt: list) -> list:
    """lambda nu x~ = -xdot_d (15) per axis [m/s | rad/s], floats."""
    return [lam[i] * (nu_o if block[i] else nu_p) * xt[i] for i in range(len(xt))]


# -- eqs. (23), (28): what the step and the catch-up share -----------------------------------


def velocity_products_norm(rates: list) -> float:
    """|v(xdot)|, the Euclidean norm of the velocity products of eq. (6), of a list of rates:
    sum_{j <= k} (xdot_j xdot_k)^2 = ((sum_j xdot_j^2)^2 + sum_j xdot_j^4) / 2."""
    total = 0.0
    fourth = 0.0
    for vi in rates:
        sq = vi * vi
        total += sq
        fourth += sq * sq
    return math.sqrt(0.5 * (total * total + fourth))


def boundary_layer_decays(lam: np.ndarray, beta_0: float, t: float) -> tuple:
    """(exp(-lambda t), exp(-lambda t / beta_0^2)) per axis, lists of floats: the factors by
    which phi - phi* shrinks over an interval t below and above the equilibrium (eq. 28)."""
    return np.exp(-lam * t).tolist(), np.exp(-lam * t / (beta_0 * beta_0)).tolist()


def boundary_layer_advance(phi: list, phi_eq: list, decay_below: list,
                           decay_above: list) -> list:
    """phi after an interval of eq. (28), integrated exactly with k_d held [m/s | rad/s].

    lambda phi >= beta_0 k_d: phidot = -lambda phi / beta_0^2 + k_d / beta_0
    lambda phi <  beta_0 k_d: phidot = -lambda phi + beta_0 k_d
    Both branches relax to phi* = beta_0 k_d / lambda (``phi_eq``), so phi(t + dt) = phi* +
    (phi - phi*) r with r the branch's factor of ``boundary_layer_decays``: phi never crosses
    phi* within an interval.
    """
    out = []
    for i in range(len(phi)):
        p, e = phi[i], phi_eq[i]
        out.append(e + (p - e) * (decay_above[i] if p >= e else decay_below[i]))
    return out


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
    """xdot_d = -lambda nu x~ (15), the velocity the sliding surface s = 0 asks for (the
    arithmetic of ``sliding_step``).

    Its position block has magnitude min(|lambda x~_p|, V_max) and points at the goal (for a
    lambda common to the position axes); the orientation block is limited to omega_max.
    Works with SlidingGains and VelocityPDGains; ``position_axes`` may be an AxisLayout.
    """
    x_tilde, _, layout = check_inputs(gains, x_tilde, np.zeros(np.shape(x_tilde)), 1.0,
                                      position_axes, orientation_axes)
    m = x_tilde.shape[0]
    lam = np.broadcast_to(np.asarray(gains.lam, dtype=float), (m,)).tolist()
    xt = x_tilde.tolist()
    xd = [0.0] * m
    band = float(getattr(gains, 'switch_band', 0.0))
    nu_p, _ = block_scaling(lam, xt, xd, layout.position_tuple, float(gains.v_max), band)
    nu_o, _ = block_scaling(lam, xt, xd, layout.orientation_tuple, float(gains.omega_max),
                            band)
    return -np.array(_desired_rates(lam, nu_p, nu_o, layout.block_tuple, xt))


@dataclass(frozen=True, eq=False)
class _StepConstants:
    """What sliding_step derives from (gains, dt) alone, computed once per pair, as Python
    floats."""

    filter_on: str
    boundary_layer: bool
    filter_entries: tuple  # e^{A dt} of the switch filter (filters.lowpass_advance)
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
        # omega_c is the -3 dB cutoff (filters.py)
        w = natural_frequency(float(gains.omega_c), float(gains.zeta_c))
        c = _CONSTANTS[key] = _StepConstants(
            filter_on=gains.filter_on, boundary_layer=gains.switching == 'boundary_layer',
            filter_entries=transition_entries(w, float(gains.zeta_c), float(dt)),
            v_max=float(gains.v_max), omega_max=float(gains.omega_max),
            length_scale=length_scale(gains.v_max, gains.omega_max),
            switch_band=float(gains.switch_band), margin=float(gains.beta_0) - 1.0,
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
            decay_below=below, decay_above=above,
            neg_k_L=(-per_axis(gains.k_L)).tolist(), alpha_L=per_axis(gains.alpha_L).tolist())
    return a


def _scaling(c: _StepConstants, state: SlidingState, first: bool, lam: list, xt: list,
             xd: list, layout: AxisLayout, speed_scale: float) -> tuple:
    """nu (15) per block, the nudot that uhat uses and the analytic one, (position,
    orientation) each: ((nu_p, nu_o), (nd_p, nd_o), (raw_p, raw_o)). nudot = nu^2 sigma; with
    a filter (``gains.filter_on``) it acts on sigma (nu^2 stays exact) or on nudot, and
    advances ``state.nu_filter`` (the module docstring)."""
    v_max, omega_max = c.v_max, c.omega_max
    if speed_scale != 1.0:
        v_max, omega_max = v_max * speed_scale, omega_max * speed_scale
    band = c.switch_band
    nu_p, sig_p = block_scaling(lam, xt, xd, layout.position_tuple, v_max, band)
    nu_o, sig_o = block_scaling(lam, xt, xd, layout.orientation_tuple, omega_max, band)
    nu2_p, nu2_o = nu_p * nu_p, nu_o * nu_o
    raw = (nu2_p * sig_p, nu2_o * sig_o)
    filter_on = c.filter_on
    if filter_on == 'none':
        return (nu_p, nu_o), raw, raw
    u = [sig_p, sig_o] if filter_on == 'sigma' else list(raw)
    # at rest on its first input (ydot = 0), then held over the coming step
    y, ydot = (u, [0.0, 0.0]) if first else state.nu_filter.z.tolist()
    y, ydot = lowpass_advance(c.filter_entries, y, ydot, u)
    state.nu_filter = LowPassState(np.array((y, ydot)))
    state.filter_input = tuple(u)
    used = (nu2_p * y[0], nu2_o * y[1]) if filter_on == 'sigma' else tuple(y)
    return (nu_p, nu_o), used, raw


def _axis_terms(c: _StepConstants, a: _AxisConstants, state: SlidingState, first: bool,
                block: tuple, xt: list, xd: list, lnx: list, scaling: tuple) -> list:
    """Eqs. (17)-(35) on each axis: per axis the 13 fields of SlidingOutput, a list of m
    tuples; advances ``state.phi`` over the coming step (28)."""
    m = len(xt)
    (nu_p, nu_o), (nd_p, nd_o), (raw_p, raw_o) = scaling
    # |v(xdot)| and |v(xdot_d)| = |v(lam nu x~)| for k (22)-(23) and k_d (31)-(32), the rates
    # in length units (eq. 23 reading): orientation rates times L = V_max / omega_max
    scale = c.length_scale
    v_norm = velocity_products_norm([xd[i] * scale if block[i] else xd[i] for i in range(m)])
    v_norm_d = velocity_products_norm([lnx[i] * scale if block[i] else lnx[i]
                                       for i in range(m)])
    dv = v_norm - v_norm_d
    phi_prev = None if first else state.phi.tolist()
    margin, inv_g0, boundary = c.margin, c.inv_g0, c.boundary_layer
    columns = []  # per axis, the fields of SlidingOutput
    phis = [0.0] * m
    phi_eqs = [0.0] * m
    for i in range(m):
        if block[i]:
            nu, nd, ndr = nu_o, nd_o, raw_o
        else:
            nu, nd, ndr = nu_p, nd_p, raw_p
        x_i, v_i, l_i = xt[i], xd[i], lnx[i]
        # surface (17), equivalent control (19)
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
        else:
            # u_r = -k sgn(s) (20); u_L (34) with phi = 0; phi reported as 0.
            phi = 0.0
            k_bar = k
            sgn = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
            u_r = -(k * sgn)
            u_L = sgn * (a.neg_k_L[i] * abs_s / (a.alpha_L[i] + abs_s))
        phis[i] = phi
        columns.append((nu, nd, ndr, -l_i, s, phi, k, k_d, k_bar, u_hat, u_r, u_L,
                        (u_hat + u_r + u_L) * inv_g0))  # u (35)
    if boundary:  # phi over the coming step (28)
        state.phi = np.array(boundary_layer_advance(phis, phi_eqs, a.decay_below,
                                                    a.decay_above))
        state.phi_eq = phi_eqs
    return columns


def sliding_step(gains: SlidingGains, state: SlidingState, x_tilde, xdot, dt: float,
                 position_axes, orientation_axes=None, speed_scale: float = 1.0
                 ) -> SlidingOutput:
    """One servo tick of the sliding law (eqs. 15-35); advances ``state`` by dt.

    One loop over the axes in Python floats (constants per (gains, dt) cached, shared
    subexpressions reused) to keep the tick short; test_control_sliding.py checks it against
    the per-equation oracle test/sliding_reference.py.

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
    scaling = _scaling(c, state, first, a.lam, xt, xd, layout, speed_scale)
    (nu_p, nu_o), _, _ = scaling
    lnx = _desired_rates(a.lam, nu_p, nu_o, layout.block_tuple, xt)  # -xdot_d (15)
    columns = _axis_terms(c, a, state, first, layout.block_tuple, xt, xd, lnx, scaling)
    state.initialized = True
    return SlidingOutput(*np.array(columns).T)  # one conversion; the fields are its rows


def sliding_catch_up(gains: SlidingGains, state: SlidingState, delta: float):
    """Stretch (delta > 0) or shrink (delta < 0) the interval the last step integrated over by
    ``delta`` [s], holding that step's inputs: the boundary layer phi (28) and the filter move
    on exactly as if the step's dt had been dt + delta (the exponentials compose:
    e^{-r dt} e^{-r delta} = e^{-r (dt + delta)}; the filter's zero-order-hold transition
    likewise). The same updates as ``sliding_step``'s (``boundary_layer_advance``,
    ``filters.lowpass_advance``) over delta.

    The servo calls it when the stamps of two consecutive ticks are not one period apart: a tick
    that came late (missed ticks, a stall) then integrates the time that passed instead of
    losing it, an early one does not integrate time twice. |delta| should stay below a few
    periods (the servo bounds it). A state that has not stepped yet is left as it is.
    """
    if not state.initialized or delta == 0.0:
        return
    delta = float(delta)
    if gains.switching == 'boundary_layer' and state.phi_eq:
        lam = np.broadcast_to(np.asarray(gains.lam, dtype=float), state.phi.shape)
        below, above = boundary_layer_decays(lam, float(gains.beta_0), delta)
        state.phi = np.array(boundary_layer_advance(state.phi.tolist(), state.phi_eq, below,
                                                    above))
    if gains.filter_on != 'none':
        w = natural_frequency(float(gains.omega_c), float(gains.zeta_c))
        y, ydot = state.nu_filter.z.tolist()
        y, ydot = lowpass_advance(transition_entries(w, float(gains.zeta_c), delta), y, ydot,
                                  list(state.filter_input))
        state.nu_filter = LowPassState(np.array((y, ydot)))

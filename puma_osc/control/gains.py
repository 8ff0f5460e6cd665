"""Gains and limits of the servo-level laws, and the split of x into position and orientation.

Paper symbol -> field (Table 1 value, its SI conversion; 1 in = 0.0254 m):
    lambda        lam        35.0 [1/s]             bandwidth, lambda = k_p / k_v      (15)-(17)
    V_max         v_max      15.0 in/s = 0.381 m/s  speed limit of the position block   (15)
    (none)        omega_max  1.0 rad/s (our choice) speed limit of the orientation block
    alpha_0       alpha_0    100 in/s^2 = 2.54 m/s^2                                    (23)
    alpha_1       alpha_1    2.0 /in, used 0.2 /in = 7.874 /m (see below)               (23)
    beta_0        beta_0     1.2 [-]                gain margin                         (25)
    g_0           g_0        1.0 [-]                control gain estimate               (25)
    eta_i         eta        not in Table 1: 0.1 m/s^2 (our choice)                     (21)
    omega_c       omega_c    20 rad/s               cutoff of the second-order filter
    (none)        zeta_c     1.0 (our choice)       damping ratio of that filter
    (none)        filter_on  'none' (our choice)    what the filter smooths (see sliding.py)
    (none)        switch_band 0.5 (our choice)      C^1 blend of the speed profile (sliding.py)
    k_L           k_L        300 in/s^2 = 7.62 m/s^2                                    (33)-(34)
    alpha_L       alpha_L    2.9 in/s = 0.07366 m/s                                     (34)

Units per axis: position axes in [m], [m/s], [m/s^2]; orientation axes in [rad], [rad/s],
[rad/s^2]. Per-axis fields take a scalar (the same value on every axis) or one value per axis.

alpha_1: under the reading of eq. (23) in docs/paper-notes.md (|v(xdot)| = norm of the velocity
products of eq. 6), Table 1's 2.0 /in makes the boundary layer at cruise (phi ~ 0.58 m/s) wider
than V_max, so the arm would start inside it, against the paper's report. ``from_table1`` takes
a value ten times smaller, 0.2 /in = 7.874 /m (phi at cruise ~ 0.15 m/s), which reproduces the
reported behaviour (starts outside, enters the layer within a few hundredths of a second).

Orientation axes (not in the paper's Table 1, which is for the position x2), one principle:
the orientation block is the position block measured through the length scale
L = V_max / omega_max [m/rad] (0.381 m/rad for omega_max = 1 rad/s): an angle theta stands for
the length L theta. So every orientation gain is the position one divided by L (alpha_0, eta,
k_L [rad/s^2], alpha_L [rad/s], alpha_1 [rad/m^2]; ``orientation_gain``, the one place this
is computed), and eq. (23)'s |v(xdot)| takes the rates in length units, (xdot_position,
L omega) (``length_scale``, puma_osc.control.sliding). Then a turn of d / L rad
runs exactly like a move of d m: the same nu, reaching time and layer width relative to its
speed limit (test_control_sliding.py checks it), and a turn at omega_max widens the position
block's layer as much as a second position axis at V_max would, not 2.6 times more as its
number in rad/s would. (Numerically an orientation gain is then 2.6 times the position one;
in length units they are equal.) omega_max = 1 rad/s is about a fifth of the wrist joints'
speed limits (QDOT_MAX ~ 5 rad/s), a modest tool rotation rate.

zeta_c = 1 (critical damping): the fastest second-order response that does not overshoot, so
the filtered nudot (and with it uhat) never swings past the value it converges to.
"""

from dataclasses import dataclass, field

import numpy as np

from puma_osc.core.checks import check_per_axis as _per_axis
from puma_osc.core.checks import check_scalar as _scalar
from puma_osc.core.errors import ConfigError

INCH = 0.0254  # [m]

# Table 1 of the paper, as printed (inch units), and the SI values used.
TABLE1_V_MAX_IN = 15.0  # [in/s]
TABLE1_LAMBDA = 35.0  # [1/s]
TABLE1_ALPHA_0_IN = 100.0  # [in/s^2]
TABLE1_ALPHA_1_IN = 2.0  # [1/in], as printed; not used (see the module docstring)
ALPHA_1_USED_IN = 0.2  # [1/in], ten times smaller than Table 1
TABLE1_BETA_0 = 1.2  # [-]
TABLE1_G_0 = 1.0  # [-]
TABLE1_OMEGA_C = 20.0  # [rad/s]
TABLE1_K_L_IN = 300.0  # [in/s^2]
TABLE1_ALPHA_L_IN = 2.9  # [in/s]

V_MAX = TABLE1_V_MAX_IN * INCH  # 0.381 [m/s]
ALPHA_0 = TABLE1_ALPHA_0_IN * INCH  # 2.54 [m/s^2]
ALPHA_1 = ALPHA_1_USED_IN / INCH  # 7.874 [1/m]
K_L = TABLE1_K_L_IN * INCH  # 7.62 [m/s^2]
ALPHA_L = TABLE1_ALPHA_L_IN * INCH  # 0.07366 [m/s]
ETA = 0.1  # [m/s^2], our choice: 4 % of alpha_0, so the layer width is set by the error bound
OMEGA_MAX = 1.0  # [rad/s], our choice
ZETA_C = 1.0  # [-], our choice: critically damped
SWITCH_BAND = 0.5  # [-], our choice: the C^1 speed profile's blend, lambda |x~| / V in [0.5, 1.5]
FILTER_ON_DEFAULT = 'none'  # the C^1 profile needs no filter (puma_osc.control.sliding)

SWITCHING = ('boundary_layer', 'sgn')
# What the second-order filter acts on: sigma = nudot / nu^2, nudot, or nothing (the default,
# FILTER_ON_DEFAULT: the C^1 speed profile's nudot has no step to smooth).
FILTER_ON = ('sigma', 'nu_dot', 'none')


# -- the orientation block through the length scale ------------------------------------------


def length_scale(v_max: float, omega_max: float) -> float:
    """L = V_max / omega_max [m/rad]: the length one radian of the orientation block stands
    for (the module docstring)."""
    return float(v_max) / float(omega_max)


def orientation_gain(position_value, v_max: float, omega_max: float):
    """The orientation gain of a position gain: the position value / L, L = V_max / omega_max
    (computed as the position value times omega_max / V_max; the unit's length becomes a
    radian: m/s^2 -> rad/s^2, m/s -> rad/s, 1/m -> rad/m^2). Scalar or array in, alike out."""
    return position_value * (float(omega_max) / float(v_max))


# -- axes ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class AxisLayout:
    """Which coordinates of x form the position block and which the orientation block.

    Attributes:
        m: number of operational coordinates.
        position_axes, orientation_axes: indices into x (together a partition of 0..m-1).
        position_mask, orientation_mask: the same as boolean vectors (m,).
        block_index: (m,) 0 on position axes, 1 on orientation axes: ``np.array([value_p,
            value_o])[block_index]`` spreads one value per block over the axes.
        position_tuple, orientation_tuple, block_tuple: the same indices as tuples of ints
            (for loops in Python floats).
    """

    m: int
    position_axes: np.ndarray
    orientation_axes: np.ndarray
    position_mask: np.ndarray
    orientation_mask: np.ndarray
    block_index: np.ndarray
    position_tuple: tuple
    orientation_tuple: tuple
    block_tuple: tuple


def _index_tuple(name: str, axes) -> tuple:
    try:
        arr = np.asarray(axes)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'{name}: expected a 1-D sequence of integer indices, got {axes!r}') \
            from exc
    if arr.ndim != 1 or (arr.size and arr.dtype.kind not in 'iu'):
        raise ConfigError(f'{name}: expected a 1-D sequence of integer indices, got {axes!r}')
    return tuple(int(i) for i in arr)


def _make_layout(m: int, position_axes: tuple, orientation_axes: tuple) -> AxisLayout:
    together = sorted(position_axes + orientation_axes)
    if together != list(range(m)):
        raise ConfigError(
            f'position_axes {list(position_axes)} and orientation_axes {list(orientation_axes)}: '
            f'expected together each index 0..{m - 1} exactly once')
    pos = np.zeros(m, dtype=bool)
    pos[list(position_axes)] = True
    ori = ~pos
    arrays = (np.array(position_axes, dtype=int), np.array(orientation_axes, dtype=int),
              pos, ori, ori.astype(int))
    for a in arrays:
        a.setflags(write=False)
    return AxisLayout(m, *arrays, tuple(position_axes), tuple(orientation_axes),
                      tuple(int(b) for b in arrays[4]))


_LAYOUTS: dict = {}
_LAYOUTS_MAX = 64


def _axes_key(axes):
    """A cache key that tells 0 from 0.0 or True (which compare equal)."""
    if type(axes) is np.ndarray:
        return (axes.dtype.char, axes.shape, axes.tobytes())
    key = tuple(axes)
    for i in key:
        if type(i) is not int:
            raise TypeError('not a plain int')  # no caching: the checks below decide
    return key


def axis_layout(m: int, position_axes, orientation_axes) -> AxisLayout:
    """The validated AxisLayout of m coordinates (cached: cheap to call every servo tick).

    Raises:
        ConfigError: the index arrays are not integers or do not partition 0..m-1.
    """
    try:
        key = (m, _axes_key(position_axes), _axes_key(orientation_axes))
        return _LAYOUTS[key]
    except KeyError:
        pass
    except TypeError:  # not iterable, or not hashable: the checks below say what is wrong
        key = None
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1:
        raise ConfigError(f'm: expected a positive number of axes, got {m!r}')
    layout = _make_layout(int(m), _index_tuple('position_axes', position_axes),
                          _index_tuple('orientation_axes', orientation_axes))
    if key is not None:
        if len(_LAYOUTS) >= _LAYOUTS_MAX:
            _LAYOUTS.clear()
        _LAYOUTS[key] = layout
    return layout


# -- validation helpers ---------------------------------------------------------------------


def _broadcast_fields(obj, specs) -> 'int | None':
    """Validate the per-axis fields of a frozen dataclass and broadcast them to a common m."""
    arrays = {name: _per_axis(name, getattr(obj, name), unit, low, incl)
              for name, unit, low, incl in specs}
    sizes = {name: a.shape[0] for name, a in arrays.items() if a.ndim == 1}
    m = None
    if sizes:
        if len(set(sizes.values())) > 1:
            raise ConfigError(f'per-axis gains: expected one common number of axes, got {sizes}')
        m = next(iter(sizes.values()))
    for name, a in arrays.items():
        if m is not None:
            a = np.broadcast_to(a, (m,)).copy()
        a.setflags(write=False)
        object.__setattr__(obj, name, a)
    return m


# -- gains ----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SlidingGains:
    """Gains of the sliding law of section 3 (eqs. 15-35); see the module docstring.

    Per-axis fields (a scalar or m values): lam [1/s], alpha_0 [m/s^2 | rad/s^2],
    alpha_1 [1/m | rad/m^2] (multiplies |v(xdot)|, the rates in length units), eta
    [m/s^2 | rad/s^2], k_L [m/s^2 | rad/s^2], alpha_L [m/s | rad/s].
    Scalars: v_max [m/s], omega_max [rad/s], beta_0 [-] >= 1, g_0 [-] > 0, omega_c [rad/s],
    zeta_c [-], switching: 'boundary_layer' (eq. 27) or 'sgn' (eq. 20), filter_on: 'none'
    (the default: the C^1 profile's nudot is exact), 'sigma' (filter sigma = nudot / nu^2) or
    'nu_dot' (filter nudot), switch_band [-] in [0, 1) (0: the paper's kink; see the
    docstring of puma_osc.control.sliding).
    After construction the per-axis fields are read-only float arrays, of shape (m,) when any of
    them was given per axis and of shape () otherwise; ``m`` is then that m, or None.
    """

    lam: object
    v_max: float
    omega_max: float
    alpha_0: object
    alpha_1: object
    beta_0: float
    g_0: float
    eta: object
    omega_c: float
    zeta_c: float
    k_L: object
    alpha_L: object
    switching: str = 'boundary_layer'
    filter_on: str = FILTER_ON_DEFAULT
    switch_band: float = SWITCH_BAND
    m: 'int | None' = field(init=False, default=None)

    _PER_AXIS = (
        ('lam', '1/s', 0.0, False),
        ('alpha_0', 'm/s^2 or rad/s^2', 0.0, True),
        ('alpha_1', '1/m', 0.0, True),
        ('eta', 'm/s^2 or rad/s^2', 0.0, False),
        ('k_L', 'm/s^2 or rad/s^2', 0.0, True),
        ('alpha_L', 'm/s or rad/s', 0.0, False),
    )

    def __post_init__(self):
        object.__setattr__(self, 'v_max', _scalar('v_max', self.v_max, 'm/s', 0.0))
        object.__setattr__(self, 'omega_max', _scalar('omega_max', self.omega_max, 'rad/s', 0.0))
        object.__setattr__(self, 'beta_0', _scalar('beta_0', self.beta_0, '-', 1.0, True))
        object.__setattr__(self, 'g_0', _scalar('g_0', self.g_0, '-', 0.0))
        object.__setattr__(self, 'omega_c', _scalar('omega_c', self.omega_c, 'rad/s', 0.0))
        object.__setattr__(self, 'zeta_c', _scalar('zeta_c', self.zeta_c, '-', 0.0))
        if self.switching not in SWITCHING:
            raise ConfigError(f'switching: expected one of {SWITCHING}, got {self.switching!r}')
        if self.filter_on not in FILTER_ON:
            raise ConfigError(f'filter_on: expected one of {FILTER_ON}, got {self.filter_on!r}')
        band = _scalar('switch_band', self.switch_band, '-', 0.0, True)
        if band >= 1.0:
            raise ConfigError(f'switch_band: expected a number in [0, 1), got {band!r}')
        object.__setattr__(self, 'switch_band', band)
        object.__setattr__(self, 'm', _broadcast_fields(self, self._PER_AXIS))

    @classmethod
    def from_table1(cls, m: int, position_axes, orientation_axes, **overrides) -> 'SlidingGains':
        """Table 1 in SI, alpha_1 = 0.2 /in, orientation axes by ``orientation_gain``.

        Args:
            m: number of operational coordinates (3 planar, 6 spatial).
            position_axes, orientation_axes: indices of the two blocks of x.
            overrides: any field of SlidingGains (v_max and omega_max also rescale the
                orientation values derived from them; the other overrides are taken as given,
                on every axis).
        """
        layout = axis_layout(m, position_axes, orientation_axes)
        unknown = set(overrides) - {f for f in cls.__dataclass_fields__ if f != 'm'}
        if unknown:
            raise ConfigError(f'from_table1: unknown gain(s) {sorted(unknown)}')
        v_max = _scalar('v_max', overrides.get('v_max', V_MAX), 'm/s', 0.0)
        omega_max = _scalar('omega_max', overrides.get('omega_max', OMEGA_MAX), 'rad/s', 0.0)

        def per_axis(position_value):
            return np.where(layout.position_mask, position_value,
                            orientation_gain(position_value, v_max, omega_max))

        values = dict(
            lam=np.full(m, TABLE1_LAMBDA),
            v_max=v_max,
            omega_max=omega_max,
            alpha_0=per_axis(ALPHA_0),
            alpha_1=per_axis(ALPHA_1),
            beta_0=TABLE1_BETA_0,
            g_0=TABLE1_G_0,
            eta=per_axis(ETA),
            omega_c=TABLE1_OMEGA_C,
            zeta_c=ZETA_C,
            k_L=per_axis(K_L),
            alpha_L=per_axis(ALPHA_L),
            switching='boundary_layer',
            filter_on=FILTER_ON_DEFAULT,
            switch_band=SWITCH_BAND,
        )
        values.update(overrides)
        return cls(**values)


@dataclass(frozen=True, eq=False)
class PDGains:
    """Gains of the PD law of eq. (13), per axis or scalar: kp [1/s^2] >= 0, kv [1/s] > 0."""

    kp: object
    kv: object
    m: 'int | None' = field(init=False, default=None)

    def __post_init__(self):
        specs = (('kp', '1/s^2', 0.0, True), ('kv', '1/s', 0.0, False))
        object.__setattr__(self, 'm', _broadcast_fields(self, specs))


@dataclass(frozen=True, eq=False)
class VelocityPDGains:
    """Gains of the velocity-limited PD law of eqs. (14)-(16).

    kv [1/s] > 0 and lam = k_p / k_v [1/s] > 0, per axis or scalar; v_max [m/s] > 0 (position
    block) and omega_max [rad/s] > 0 (orientation block).
    """

    kv: object
    lam: object
    v_max: float
    omega_max: float
    m: 'int | None' = field(init=False, default=None)

    def __post_init__(self):
        object.__setattr__(self, 'v_max', _scalar('v_max', self.v_max, 'm/s', 0.0))
        object.__setattr__(self, 'omega_max', _scalar('omega_max', self.omega_max, 'rad/s', 0.0))
        specs = (('kv', '1/s', 0.0, False), ('lam', '1/s', 0.0, False))
        object.__setattr__(self, 'm', _broadcast_fields(self, specs))

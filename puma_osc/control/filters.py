"""Second-order low-pass filter, discretised exactly for a zero-order-hold input.

The paper (section 3, after eq. 32) removes the discontinuities of the command at
lambda |x~| = V_max "by using a second order digital filter with an adequate cutoff frequency
omega_c"; the damping ratio is not given (``SlidingGains.zeta_c``). Continuous filter, unit DC
gain, natural frequency w [rad/s], damping ratio zeta [-]:

    yddot + 2 zeta w ydot + w^2 y = w^2 u,    z = (y, ydot),
    zdot = A z + b u,   A = [[0, 1], [-w^2, -2 zeta w]],   b = [0, w^2].

The paper's omega_c is a cutoff frequency, so the law takes it as the -3 dB frequency of the
filter, |H(j omega_c)| = 1 / sqrt(2), and the natural frequency follows from the damping
(``natural_frequency``): w = omega_c / r with
r^2 = (2 - 4 zeta^2 + sqrt((4 zeta^2 - 2)^2 + 4)) / 2, i.e.
w = omega_c / sqrt(sqrt(2) - 1) = 1.554 omega_c for zeta = 1 (31.1 rad/s for Table 1's
20 rad/s). The functions below take the natural frequency.

With u held constant over a step dt (zero-order hold), z(t + dt) = Ad z(t) + bd u exactly, with
Ad = e^{A dt} and, because the equilibrium for a constant u is z = (u, 0),
bd = (I - Ad) [1, 0]^T. e^{A dt} in closed form (s = zeta w):

    zeta = 1:  e^{-w t} [[1 + w t, t], [-w^2 t, 1 - w t]]
    zeta < 1:  e^{-s t} [[c + s S, S], [-w^2 S, c - s S]],  c = cos(wd t), S = sin(wd t) / wd,
               wd = w sqrt(1 - zeta^2)
    zeta > 1:  the same with cosh and sinh, wd = w sqrt(zeta^2 - 1).

The update, written once (``lowpass_advance``, in Python floats: the servo runs it every tick
for two filters, where numpy calls would cost more than the arithmetic): with u held,
z(t + dt) = (u, 0) + Ad (z - (u, 0)), the same as Ad z + bd u; it needs only the four entries
of e^{A dt}, so it also serves a negative dt (``transition_entries``). ``lowpass_step`` is that
update on a LowPassState, the sliding law (puma_osc.control.sliding) calls it directly.

Output convention: an update applies the input of this tick over the coming hold interval and
returns y at its end, y(t_k + dt) (a filter with a direct term, so it adds no extra period of
delay). The output of a step input is continuous: its first sample after the step is
1 - e^{-w dt}(1 + w dt) of the step (0.0175 at w = 20 rad/s, dt = 10 ms).
"""

from dataclasses import dataclass
from functools import lru_cache
import math

import numpy as np

from puma_osc.core.errors import ConfigError, InvalidInputError


@dataclass(frozen=True, eq=False)
class LowPassDesign:
    """The discretised filter: z_{k+1} = Ad z_k + bd u_k.

    Attributes:
        omega_c: natural (cutoff) frequency [rad/s].
        zeta: damping ratio [-].
        dt: sampling period [s].
        Ad: (2, 2) transition matrix e^{A dt}.
        bd: (2, 1) input column (I - Ad)[:, :1].
        entries: the entries (a00, a01, a10, a11) of Ad as Python floats
            (``lowpass_advance``).
    """

    omega_c: float
    zeta: float
    dt: float
    Ad: np.ndarray
    bd: np.ndarray
    entries: tuple


def transition_matrix(omega_c: float, zeta: float, t: float) -> np.ndarray:
    """e^{A t} of the filter in closed form (see the module docstring) [-, s; 1/s, -]."""
    a00, a01, a10, a11 = transition_entries(omega_c, zeta, t)
    return np.array([[a00, a01], [a10, a11]])


def transition_entries(omega_c: float, zeta: float, t: float) -> tuple:
    """The four entries (a00, a01, a10, a11) of e^{A t} as Python floats, for any t (also
    negative: e^{-A t} is the inverse). The servo uses them to integrate an irregular step."""
    w = omega_c
    s = zeta * w
    if zeta == 1.0:
        c, S = 1.0, t
    elif zeta < 1.0:
        wd = w * math.sqrt(1.0 - zeta * zeta)
        c, S = math.cos(wd * t), math.sin(wd * t) / wd
    else:
        wd = w * math.sqrt(zeta * zeta - 1.0)
        c, S = math.cosh(wd * t), math.sinh(wd * t) / wd
    e = math.exp(-s * t)
    return e * (c + s * S), e * S, e * (-w * w * S), e * (c - s * S)


def natural_frequency(cutoff: float, zeta: float) -> float:
    """The natural frequency w [rad/s] whose filter (module docstring) has its -3 dB point at
    ``cutoff`` [rad/s] with damping ``zeta``: |H(j cutoff)| = 1 / sqrt(2)."""
    if not (math.isfinite(cutoff) and cutoff > 0.0 and math.isfinite(zeta) and zeta > 0.0):
        raise ConfigError(f'expected a finite cutoff > 0 [rad/s] and damping > 0, got '
                          f'{cutoff!r}, {zeta!r}')
    b = 4.0 * zeta * zeta - 2.0
    r = math.sqrt((-b + math.sqrt(b * b + 4.0)) / 2.0)
    return cutoff / r


@lru_cache(maxsize=32)
def design_lowpass(omega_c: float, zeta: float, dt: float) -> LowPassDesign:
    """The exact zero-order-hold discretisation of the filter (cached per argument set).

    Args:
        omega_c: natural frequency [rad/s] > 0.
        zeta: damping ratio [-] > 0.
        dt: step [s] > 0.

    Raises:
        ConfigError: an argument is not finite and positive.
    """
    for name, v, unit in (('omega_c', omega_c, 'rad/s'), ('zeta', zeta, '-'), ('dt', dt, 's')):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            raise ConfigError(f'{name}: expected a finite number > 0 [{unit}], got {v!r}')
    Ad = transition_matrix(float(omega_c), float(zeta), float(dt))
    bd = np.array([[1.0 - Ad[0, 0]], [-Ad[1, 0]]])
    Ad.setflags(write=False)
    bd.setflags(write=False)
    return LowPassDesign(float(omega_c), float(zeta), float(dt), Ad, bd,
                         tuple(Ad.ravel().tolist()))


@dataclass
class LowPassState:
    """Memory of n parallel filters: z = (y, ydot), shape (2, n) [unit of u, unit of u / s]."""

    z: np.ndarray

    @classmethod
    def at_rest(cls, y0) -> 'LowPassState':
        """Filters at rest at output y0 (ydot = 0): a constant input y0 keeps them there."""
        y0 = np.atleast_1d(np.asarray(y0, dtype=float))
        if y0.ndim != 1 or not np.isfinite(y0).all():
            raise InvalidInputError(f'y0: expected a finite vector, got {y0!r}')
        return cls(np.vstack([y0, np.zeros_like(y0)]))

    @property
    def y(self) -> np.ndarray:
        """Filter outputs (n,)."""
        return self.z[0]

    @property
    def ydot(self) -> np.ndarray:
        """Their rates (n,) [1/s]."""
        return self.z[1]

    def copy(self) -> 'LowPassState':
        """An independent copy (for replaying a step)."""
        return LowPassState(self.z.copy())


def lowpass_advance(entries: tuple, y: list, ydot: list, u: list) -> tuple:
    """The filter's update (the one the package has): n filters with outputs y, rates ydot and
    inputs u (lists of n floats) held over the interval t of ``entries`` = (a00, a01, a10,
    a11) of e^{A t} (``transition_entries``, any t): z <- (u, 0) + e^{A t} (z - (u, 0)).

    Returns the new (y, ydot), lists of n floats. No checks (this runs every servo tick).
    """
    a00, a01, a10, a11 = entries
    y_next, ydot_next = [], []
    for y_i, yd_i, u_i in zip(y, ydot, u, strict=True):
        e = y_i - u_i
        y_next.append(u_i + a00 * e + a01 * yd_i)
        ydot_next.append(a10 * e + a11 * yd_i)
    return y_next, ydot_next


def lowpass_step(design: LowPassDesign, state: LowPassState, u: np.ndarray) -> np.ndarray:
    """Hold u over one step dt, advance ``state`` in place, return y(t + dt) (n,)
    (``lowpass_advance`` on the state's arrays).

    No checks: u must be finite, a scalar or (n,) like the state.
    """
    y, ydot = state.z.tolist()
    u = np.broadcast_to(np.asarray(u, dtype=float), (len(y),)).tolist()
    state.z = np.array(lowpass_advance(design.entries, y, ydot, u))
    return state.z[0]

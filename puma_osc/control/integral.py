"""An integral of the sliding variable s, with anti-windup: for forces outside the model.

Inside the boundary layer the sliding law of section 3 is a proportional servo on s,
u_r = -k s / phi (eq. 28's interpolation of eq. 22's -k sgn(s)): a constant force d that no
model term cancels (friction the model does not have, a payload not learnt) then leaves a
constant s = -phi d / k, i.e. a constant x~ = s / lambda at rest. Adding the integral of s
(Slotine & Li, Applied Nonlinear Control, sec. 7.1: an integral term for a constant
disturbance; there it enters the surface, here the law, which is the same PI action on s):

    u_I = -k_I z,   dz/dt = s   while |s_i| <= phi_i (inside the layer),        (anti-windup)
    z_i clamped to |k_I z_i| <= u_I,max,i

per axis. Outside the layer the robust term already saturates and z is held (integrating a
large s there would wind up an overshoot). With k_I <= (k / phi)^2 / 4 the loop
sdot = -(k / phi) s - k_I z + d stays overdamped; at rest it drives s, hence x~, to zero while
|d| <= u_I,max. Discretization: z += dt s at each tick (forward Euler of the servo's
zero-order hold).

Symbols -> code: k_I -> ``IntegralGains.gain`` [1/s^2], u_I,max -> ``IntegralGains.limit``
[m/s^2 | rad/s^2 per axis], z -> ``IntegralState.z`` [m | rad], u_I -> ``integral_step``'s
return value [m/s^2 | rad/s^2].
"""

from dataclasses import dataclass, field
import math

import numpy as np

from puma_osc.core.errors import InvalidInputError


@dataclass(frozen=True)
class IntegralGains:
    """k_I [1/s^2] (one for every axis) and the clamp u_I,max (m,) [m/s^2 | rad/s^2]."""

    gain: float
    limit: np.ndarray

    def __post_init__(self):
        if isinstance(self.gain, bool) or not (math.isfinite(self.gain) and self.gain > 0.0):
            raise InvalidInputError(f'integral gain: expected a finite number > 0 [1/s^2], '
                                    f'got {self.gain!r}')
        lim = np.asarray(self.limit, dtype=float)
        if lim.ndim != 1 or not np.isfinite(lim).all() or (lim < 0.0).any():
            raise InvalidInputError(f'integral limit: expected finite values >= 0 per axis, '
                                    f'got {self.limit!r}')
        object.__setattr__(self, 'limit', lim)


@dataclass
class IntegralState:
    """z (m,), the integral of s [m | rad]; empty until the first step (which sizes it)."""

    z: np.ndarray = field(default_factory=lambda: np.zeros(0))


def integral_step(gains: IntegralGains, state: IntegralState, s: np.ndarray, phi: np.ndarray,
                  dt: float) -> np.ndarray:
    """u_I = -k_I z after integrating s over dt where |s| <= phi (module docstring); z clamped
    so that |u_I| <= limit. Returns u_I (m,)."""
    s = np.asarray(s, dtype=float)
    if state.z.shape != s.shape:
        state.z = np.zeros_like(s)
    inside = np.abs(s) <= phi
    z = state.z
    z += np.where(inside, dt * s, 0.0)
    z_max = gains.limit / gains.gain
    np.clip(z, -z_max, z_max, out=z)
    return -gains.gain * z

"""The delay a law tolerates, and the servo's guard that keeps the loop within it (no ROS).

A servo acts on a joint state that is already old when its torque is applied: the sim's
publication, the transport, the servo's queue and compute, the transport back. A law of
bandwidth lambda keeps its phase margin only while that loop delay stays well below 1 / lambda.
The watchdogs (``state_timeout_s``, ``dynamics_timeout_s``, the sim's ``command_timeout_s``)
see silence, not age: a starved servo that answers every joint state 30 ms late passes all of
them. This module bounds the age itself (docs/servo-level.md, "Delay"):

* ``law_stiffness``: the law linearised on the unit mass of eq. (9) near its surface,
  xddot = -k_v xdot - k_p x~. Sliding (eqs. 17, 19, 27-29, nu = 1, inside the boundary layer,
  kbar = (lambda / beta_0) phi): u = -lambda xdot - (lambda / beta_0) s, s = xdot + lambda x~,
  so k_v = lambda (1 + 1 / beta_0), k_p = lambda^2 / beta_0. Velocity PD (14): k_v,
  k_p = k_v lambda. PD (13): k_v, k_p.
* ``tolerated_delay``: the delay margin of that loop, xddot(t) = -k_v xdot(t - tau) -
  k_p x~(t - tau): the open loop C(s) e^{-s tau} / s^2, C = k_p + k_v s, crosses |.| = 1 at
  omega_c^2 = (k_v^2 + sqrt(k_v^4 + 4 k_p^2)) / 2 with the phase margin
  PM = atan2(k_v omega_c, k_p); it goes unstable at tau = PM / omega_c. Scaling the bandwidth
  by kappa (k_v -> kappa k_v, k_p -> kappa^2 k_p) scales omega_c by kappa and keeps PM, so
  tau_tol(kappa) = tau_tol(1) / kappa.
* ``DelayGuard``: the servo's measured delays (the age of each joint state when its torque was
  published, and the age of the current one at its tick), their largest over a window of
  stamps, plus the servo's own sample-and-hold (a torque held for a period T acts on average
  T / 2 late: the zero-order hold's phase lag omega T / 2), and what they allow: the allowed
  delay is tau_tol / ``margin``; above it the law's bandwidth is scaled down to kappa =
  allowed / (measured + T / 2) (in quarter-octave steps, so that a handful of gain sets exist),
  and below ``min_scale`` the servo holds. The delay after publication (the transport back,
  a driver's queue) is not seen here; the margin covers it up to a point and the sim's
  command-age bound beyond.
* ``scaled_gains``: the gains with the bandwidth scaled by kappa: lambda and k_L (the reaching
  term's slope k_L / alpha_L is a velocity gain too) for the sliding laws, k_v and k_p kappa^2
  for PD, k_v and lambda for velocity PD. V_max is kept (the speed of the motion is the task's),
  and the boundary layer widens by itself (phi* = beta_0 k_d / lambda, eq. 28).

Symbols: tau, delays [s]; kappa, the bandwidth scale [-]; lambda [1/s]; k_v [1/s]; k_p [1/s^2].
"""

from collections import deque
from dataclasses import dataclass, replace
import math

import numpy as np

from puma_osc.control import gains as G
from puma_osc.core.errors import ConfigError

SCALE_STEP = 2.0 ** -0.25
"""The bandwidth scales offered: 1, 2^(-1/4), 2^(-1/2), ... (quarter octaves)."""


def law_stiffness(controller: str, gains) -> tuple:
    """(k_v [1/s], k_p [1/s^2]) of the law linearised near its surface (module docstring);
    per-axis gains give their largest (the stiffest axis is the first to lose its margin)."""
    if controller in ('sliding', 'sliding_sgn'):
        lam = float(np.max(gains.lam))
        return lam * (1.0 + 1.0 / float(gains.beta_0)), lam * lam / float(gains.beta_0)
    kv = float(np.max(gains.kv))
    if controller == 'pd':
        return kv, float(np.max(gains.kp))
    if controller == 'velocity_pd':
        return kv, kv * float(np.max(gains.lam))
    raise ConfigError(f'controller: unknown law {controller!r}')


def tolerated_delay(kv: float, kp: float) -> float:
    """The loop delay [s] at which xddot = -k_v xdot(t - tau) - k_p x~(t - tau) loses its
    stability (PM / omega_c, module docstring); inf for a loop with no gain."""
    if kv < 0.0 or kp < 0.0:
        raise ConfigError(f'expected k_v, k_p >= 0, got {kv!r}, {kp!r}')
    if kv == 0.0 and kp == 0.0:
        return math.inf
    wc = math.sqrt(0.5 * (kv * kv + math.sqrt(kv ** 4 + 4.0 * kp * kp)))
    return math.atan2(kv * wc, kp) / wc


def scaled_gains(controller: str, gains, kappa: float):
    """The gains with the law's bandwidth scaled by ``kappa`` in (0, 1] (module docstring)."""
    if controller in ('sliding', 'sliding_sgn'):
        return replace(gains, lam=gains.lam * kappa, k_L=gains.k_L * kappa)
    if controller == 'pd':
        return G.PDGains(kp=gains.kp * kappa * kappa, kv=gains.kv * kappa)
    return replace(gains, kv=gains.kv * kappa, lam=gains.lam * kappa)


@dataclass(frozen=True)
class DelayLimits:
    """What the guard allows (servo parameters ``delay_margin``, ``delay_min_scale``,
    ``delay_window_s``).

    margin: the allowed delay is the tolerated one divided by this [-] (>= 1).
    min_scale: the smallest bandwidth scale the servo runs at; a delay that would need less
        holds [-] (in (0, 1]).
    window_s: the measured delay is the largest of the ticks within this span of stamps [s].
    """

    margin: float = 2.0
    min_scale: float = 0.25
    window_s: float = 0.5

    def __post_init__(self):
        if not self.margin >= 1.0:
            raise ConfigError(f'delay_margin: expected a number >= 1, got {self.margin!r}')
        if not 0.0 < self.min_scale <= 1.0:
            raise ConfigError(f'delay_min_scale: expected a number in (0, 1], got '
                              f'{self.min_scale!r}')
        if not self.window_s > 0.0:
            raise ConfigError(f'delay_window_s: expected a span > 0 [s], got '
                              f'{self.window_s!r}')


def quantised_scale(needed: float) -> float:
    """The largest of 1, SCALE_STEP, SCALE_STEP^2, ... that is <= ``needed`` (> 0)."""
    if needed >= 1.0:
        return 1.0
    j = math.ceil(-4.0 * math.log2(needed) - 1e-12)
    return 2.0 ** (-j / 4.0)  # exact at whole octaves (0.5, 0.25, ...)


class DelayGuard:
    """The measured delays of the servo and the bandwidth scale they allow (module docstring).

    ``allowed_s``: the delay the nominal law is allowed (tolerated / margin) [s].
    ``hold_s``: the servo's own sample-and-hold delay, half its period [s], added to every
    measured delay.
    ``measured_s``: the largest delay in the window at the last ``scale`` call [s] (without
    ``hold_s``).
    """

    def __init__(self, limits: DelayLimits, tolerated_s: float, hold_s: float = 0.0):
        self._ages = deque()  # (stamp_ns, age_ns), ages decreasing: a sliding maximum
        self.measured_s = 0.0
        self.configure(limits, tolerated_s, hold_s)

    def configure(self, limits: DelayLimits, tolerated_s: float, hold_s: float = 0.0):
        """New limits, gains or period (a live change); the measured delays stay."""
        if not hold_s >= 0.0:
            raise ConfigError(f'hold_s: expected a delay >= 0 [s], got {hold_s!r}')
        self.limits = limits
        self.tolerated_s = float(tolerated_s)
        self.allowed_s = self.tolerated_s / limits.margin
        self.hold_s = float(hold_s)
        self._window_ns = int(round(limits.window_s * 1e9))

    def reset(self):
        """Forget the measured delays (a restarted plant: its stamps start again)."""
        self._ages.clear()
        self.measured_s = 0.0

    def offer(self, stamp_ns: int, age_ns: int):
        """A measured age [ns] of the joint state stamped ``stamp_ns``."""
        ages = self._ages
        if ages and stamp_ns < ages[-1][0] - self._window_ns:
            ages.clear()  # the stamps went back (a restarted plant)
        while ages and ages[-1][1] <= age_ns:
            ages.pop()
        ages.append((stamp_ns, age_ns))

    def scale(self, stamp_ns: int, age_ns: int) -> tuple:
        """(kappa, measured [s]) at the tick of the joint state stamped ``stamp_ns`` whose
        age is ``age_ns`` now: kappa 1 while the largest delay of the window plus ``hold_s``
        is within the allowed one, the quarter-octave scale that allows it above, 0.0 where
        that scale would be below ``min_scale`` (hold)."""
        self.offer(stamp_ns, age_ns)
        ages = self._ages
        while ages[0][0] < stamp_ns - self._window_ns:
            ages.popleft()
        measured = max(ages[0][1], 0) * 1e-9
        self.measured_s = measured
        loop = measured + self.hold_s
        if loop <= self.allowed_s:
            return 1.0, measured
        kappa = quantised_scale(self.allowed_s / loop)
        if kappa < self.limits.min_scale:
            return 0.0, measured
        return kappa, measured

"""The PD laws of section 2 that the sliding law is compared with (eqs. 13-16).

Paper symbol -> code name:
    k_p, k_v            kp, kv       position [1/s^2] and velocity [1/s] gains      (13)
    x~ = x - x_d        x_tilde      error to the goal [m | rad]                    (16)
    lambda = k_p / k_v  lam          [1/s]                                          (15)
    nu                  nu           velocity scaling, one value per block          (15)
    u                   u            command of the unit mass [m/s^2 | rad/s^2]     (13), (14)

Both return the u of the decoupled unit mass, to be used in F = Lambda u + Pi v(xdot) + p (8).
eq. (14)-(15) as read in docs/paper-notes.md: u = -k_v (xdot - nu xdot_d), xdot_d = -lambda x~,
nu = min(1, V_max / |lambda x~|), with nu shared by the position block (and a separate one with
omega_max for the orientation block), exactly as in the sliding law (its eq. 15,
``sliding.block_profile``), without the C^1 blend or any filter. The block's |lambda x~|^2 is
summed by numpy here and in Python floats by ``sliding_step``; the two sums can differ in the
last bit, and the velocity PD keeps numpy's so that its runs stay what they were.
"""

from dataclasses import dataclass

import numpy as np

from puma_osc.control.gains import PDGains, VelocityPDGains
from puma_osc.control.sliding import block_profile, check_error_and_rate, check_inputs


@dataclass(frozen=True, slots=True)
class PDOutput:
    """One tick of eq. (13): u (m,) [m/s^2 | rad/s^2]; nu = 1 (no velocity scaling)."""

    nu: np.ndarray
    u: np.ndarray


@dataclass(frozen=True, slots=True)
class VelocityPDOutput:
    """One tick of eqs. (14)-(16), (m,) each.

    nu: velocity scaling (15) [-]; s = xdot + lambda nu x~ = xdot - nu xdot_d [m/s | rad/s]
    (the surface of eq. 17, for analysis); u = -k_v s [m/s^2 | rad/s^2].
    """

    nu: np.ndarray
    s: np.ndarray
    u: np.ndarray


def pd_law(gains: PDGains, x_tilde, xdot, speed_scale: float = 1.0) -> PDOutput:
    """u = -k_v xdot - k_p x~ (13).

    ``speed_scale`` in (0, 1] scales k_p, i.e. the desired velocity -(k_p / k_v) x~ that the
    law servoes to (the singularity band of the servo: every law slows down there).

    Raises:
        InvalidInputError: x_tilde, xdot not finite 1-D vectors of the same (gains') size.
    """
    x_tilde, xdot = check_error_and_rate(gains, x_tilde, xdot)
    kp = gains.kp if speed_scale == 1.0 else gains.kp * speed_scale
    return PDOutput(np.ones_like(x_tilde), -gains.kv * xdot - kp * x_tilde)


def velocity_pd_law(gains: VelocityPDGains, x_tilde, xdot, position_axes,
                    orientation_axes=None, speed_scale: float = 1.0) -> VelocityPDOutput:
    """u = -k_v (xdot - nu xdot_d), xdot_d = -lambda x~ (14)-(16).

    ``speed_scale`` in (0, 1] scales V_max and omega_max (the servo's singularity band).

    position_axes, orientation_axes: indices of the two blocks of x, or an AxisLayout as
    position_axes and orientation_axes omitted.

    Raises:
        InvalidInputError: x_tilde, xdot not finite 1-D vectors of the same (gains') size.
        ConfigError: bad axis indices.
    """
    x_tilde, xdot, layout = check_inputs(gains, x_tilde, xdot, 1.0, position_axes,
                                          orientation_axes)
    v_max, omega_max = gains.v_max, gains.omega_max
    if speed_scale != 1.0:
        v_max, omega_max = v_max * speed_scale, omega_max * speed_scale
    # nu (15) per block (puma_osc.control.sliding.block_profile; no C^1 blend, no filter)
    lam_x = gains.lam * x_tilde
    nu = np.ones(x_tilde.shape[0])
    for axes, limit in ((layout.position_axes, v_max), (layout.orientation_axes, omega_max)):
        if axes.shape[0]:
            w = lam_x[axes]
            nu[axes] = block_profile(float(w.dot(w)), 0.0, limit, 0.0)[0]
    s = xdot + (gains.lam * nu) * x_tilde  # xdot - nu xdot_d, xdot_d = -lambda x~
    return VelocityPDOutput(nu, s, -gains.kv * s)

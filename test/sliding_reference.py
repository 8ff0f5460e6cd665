"""An independent implementation of the sliding law (eqs. 15-35), one numpy function per
equation, as the paper writes them: the oracle for ``puma_osc.control.sliding.sliding_step``.

It shares no arithmetic with the package's law (which fuses the equations into one loop over
the axes in Python floats): the speed profile, nudot (computed directly, not as nu^2 sigma),
the velocity products (formed, not summed in closed form), the filter (a matrix exponential by
series, applied as Ad z + bd u) and phi are written again here. From the package it takes the
gains, the axis layout and ``filters.natural_frequency`` (checked on its own in
test_control_filters.py). The readings of the garbled equations are those of the package's
docstring (puma_osc.control.sliding, docs/paper-notes.md).

State: a dict with phi (m,), z (2, 2) (the filter's (value, rate) per block), u_filter (2,)
(its last input) and initialized; ``fresh_state(m)`` makes one.
"""

import numpy as np

from puma_osc.control.filters import natural_frequency

# -- eq. (15): nu and its derivative per block ----------------------------------------------


def speed_profile(r: float, band: float) -> tuple:
    """(g(r), g'(r)): the desired speed in units of the limit; min(r, 1) for band 0, else the
    parabola r - (r - 1 + band)^2 / (4 band) between 1 - band and 1 + band."""
    if band == 0.0 or r <= 1.0 - band or r >= 1.0 + band:
        return (r, 1.0) if r < 1.0 else (1.0, 0.0)
    a = r - 1.0 + band
    return r - a * a / (4.0 * band), 1.0 - a / (2.0 * band)


def block_scaling(w: np.ndarray, w_dot: np.ndarray, v_limit: float, band: float) -> tuple:
    """(nu, nudot) of a block (15) from w = lambda x~ and wdot = lambda xdot over it: nu =
    g(r) / r, r = |w| / V (1 where r = 0 or the profile is linear), nudot = d nu / dt."""
    norm = float(np.linalg.norm(w))
    r = norm / v_limit
    g, gp = speed_profile(r, band)
    if norm == 0.0 or g == r:
        return 1.0, 0.0
    r_dot = float(np.dot(w, w_dot)) / (norm * v_limit)
    return g / r, (gp * r - g) / (r * r) * r_dot


def velocity_scaling(gains, layout, x_tilde, xdot, speed_scale: float = 1.0) -> tuple:
    """(nu, nudot) per block, arrays (2,) (position, orientation); an empty block: (1, 0)."""
    w, w_dot = gains.lam * x_tilde, gains.lam * xdot
    nu, nu_dot = np.ones(2), np.zeros(2)
    limits = (gains.v_max * speed_scale, gains.omega_max * speed_scale)
    for b, (axes, limit) in enumerate(zip((layout.position_axes, layout.orientation_axes),
                                          limits, strict=True)):
        if axes.shape[0]:
            nu[b], nu_dot[b] = block_scaling(w[axes], w_dot[axes], limit, gains.switch_band)
    return nu, nu_dot


def desired_velocity(lam, nu: np.ndarray, x_tilde: np.ndarray) -> np.ndarray:
    """xdot_d = -lambda nu x~ (15) [m/s | rad/s]."""
    return -lam * nu * x_tilde


# -- eqs. (17)-(35) ----------------------------------------------------------------------------


def sliding_surface(xdot: np.ndarray, xdot_d: np.ndarray) -> np.ndarray:
    """s = xdot + lambda nu x~ = xdot - xdot_d (17)."""
    return xdot - xdot_d


def equivalent_control(lam, nu, nu_dot, x_tilde, xdot) -> np.ndarray:
    """uhat = -lambda (nu x~dot + nudot x~) (19), x~dot = xdot (fixed goal)."""
    return -lam * (nu * xdot + nu_dot * x_tilde)


def velocity_products(xdot: np.ndarray) -> np.ndarray:
    """v(xdot) of eq. (6): the products xdot_j xdot_k, j <= k."""
    m = xdot.shape[0]
    return np.array([xdot[j] * xdot[k] for j in range(m) for k in range(j, m)])


def length_units(xdot: np.ndarray, layout, v_max: float, omega_max: float) -> np.ndarray:
    """xdot_L: the orientation rates times L = V_max / omega_max (the eq. 23 reading)."""
    return np.where(layout.orientation_mask, xdot * (v_max / omega_max), xdot)


def uncertainty_bound(alpha_0, alpha_1, xdot_L: np.ndarray) -> np.ndarray:
    """eps = alpha_0 + alpha_1 |v(xdot_L)| (23)."""
    return alpha_0 + alpha_1 * np.linalg.norm(velocity_products(xdot_L))


def switching_gain(beta_0, u_hat, eps, eta) -> np.ndarray:
    """k = (beta_0 - 1) |uhat| + beta_0 (eps + eta) (22); with eps(xdot_d), k_d (31)."""
    return (beta_0 - 1.0) * np.abs(u_hat) + beta_0 * (eps + eta)


def layer_equilibrium(lam, beta_0, k_d) -> np.ndarray:
    """phi* = beta_0 k_d / lambda: phi(0) (30) and the rest point of eq. (28)."""
    return beta_0 * k_d / lam


def layer_after(phi, phi_star, lam, beta_0, t: float) -> np.ndarray:
    """phi(t) of eq. (28) with k_d held: the exact solution of the branch phi starts on,
    phidot = -lambda phi / beta_0^2 + k_d / beta_0 (above phi*) or -lambda phi + beta_0 k_d
    (below), both linear with rest point phi*."""
    rate = np.where(phi >= phi_star, lam / beta_0**2, lam)
    return phi_star + (phi - phi_star) * np.exp(-rate * t)


def interpolation_gain(k, k_d, phi, lam, beta_0) -> np.ndarray:
    """kbar = k - k_d + (lambda / beta_0) phi (29), clipped at 0."""
    return np.maximum(k - k_d + lam / beta_0 * phi, 0.0)


def robust_term(k_bar, s, phi) -> np.ndarray:
    """u_r = -kbar sat(s / phi) (27)."""
    return -k_bar * np.clip(s / phi, -1.0, 1.0)


def switching_term(k, s) -> np.ndarray:
    """u_r = -k sgn(s) (20)."""
    return -k * np.sign(s)


def reaching_term(s, phi, k_L, alpha_L) -> np.ndarray:
    """u_L (34): -(s - phi) k_L / (alpha_L + s - phi) for s >= phi, -(s + phi) k_L /
    (alpha_L - s - phi) for s <= -phi, 0 in between."""
    above = -(s - phi) * k_L / (alpha_L + (s - phi))
    below = -(s + phi) * k_L / (alpha_L - (s + phi))
    return np.where(s >= phi, above, np.where(s <= -phi, below, 0.0))


def command(u_hat, u_r, u_L, g_0) -> np.ndarray:
    """u = (uhat + u_r + u_L) / g_0 (35)."""
    return (u_hat + u_r + u_L) / g_0


# -- the switch filter -------------------------------------------------------------------------


def filter_matrices(gains, t: float) -> tuple:
    """(Ad, bd) of the filter held over t: Ad = e^{A t} by scaling and squaring of its series,
    bd = (I - Ad) [1, 0]^T (the rest point of input u is (u, 0))."""
    w = natural_frequency(gains.omega_c, gains.zeta_c)
    A = np.array([[0.0, 1.0], [-w * w, -2.0 * gains.zeta_c * w]]) * t
    squarings = max(0, int(np.ceil(np.log2(max(np.abs(A).sum(axis=1).max(), 1e-300)))) + 1)
    B = A / 2.0**squarings  # norm <= 1/2: the series below is exact to rounding
    Ad, term = np.eye(2), np.eye(2)
    for n in range(1, 30):
        term = term @ B / n
        Ad = Ad + term
    for _ in range(squarings):
        Ad = Ad @ Ad
    return Ad, (np.eye(2) - Ad)[:, :1]


# -- one tick ----------------------------------------------------------------------------------


def fresh_state(m: int) -> dict:
    return dict(phi=np.zeros(m), z=np.zeros((2, 2)), u_filter=np.zeros(2), initialized=False)


def _filtered(gains, state, nu, nu_dot, dt):
    """The nudot that uhat uses per block, advancing state['z'] (filter_on)."""
    if gains.filter_on == 'none':
        return nu_dot
    u = nu_dot / (nu * nu) if gains.filter_on == 'sigma' else nu_dot
    if not state['initialized']:
        state['z'] = np.vstack([u, np.zeros(2)])
    Ad, bd = filter_matrices(gains, dt)
    state['z'] = Ad @ state['z'] + bd * u
    state['u_filter'] = u
    y = state['z'][0]
    return nu * nu * y if gains.filter_on == 'sigma' else y


def step(gains, state: dict, x_tilde, xdot, dt: float, layout, speed_scale: float = 1.0):
    """One tick of eqs. (15)-(35): the dict of SlidingOutput's fields; advances ``state``."""
    lam, b0 = gains.lam, gains.beta_0
    nu_b, nu_dot_b = velocity_scaling(gains, layout, x_tilde, xdot, speed_scale)
    used_b = _filtered(gains, state, nu_b, nu_dot_b, dt)
    index = layout.block_index
    nu, nu_dot, used = nu_b[index], nu_dot_b[index], used_b[index]
    xdot_d = desired_velocity(lam, nu, x_tilde)
    s = sliding_surface(xdot, xdot_d)
    u_hat = equivalent_control(lam, nu, used, x_tilde, xdot)
    eps = uncertainty_bound(gains.alpha_0, gains.alpha_1,
                            length_units(xdot, layout, gains.v_max, gains.omega_max))
    eps_d = uncertainty_bound(gains.alpha_0, gains.alpha_1,
                              length_units(xdot_d, layout, gains.v_max, gains.omega_max))
    k = switching_gain(b0, u_hat, eps, gains.eta)
    k_d = switching_gain(b0, u_hat, eps_d, gains.eta)
    m = x_tilde.shape[0]
    if gains.switching == 'boundary_layer':
        phi_star = layer_equilibrium(lam, b0, k_d)
        phi = phi_star if not state['initialized'] else state['phi']
        k_bar = interpolation_gain(k, k_d, phi, lam, b0)
        u_r = robust_term(k_bar, s, phi)
        u_L = reaching_term(s, phi, gains.k_L, gains.alpha_L)
        state['phi'] = layer_after(phi, phi_star, lam, b0, dt)
        state['phi_star'] = phi_star
    else:
        phi, k_bar = np.zeros(m), k
        u_r = switching_term(k, s)
        u_L = reaching_term(s, 0.0, gains.k_L, gains.alpha_L)
    state['initialized'] = True
    u = command(u_hat, u_r, u_L, gains.g_0)
    return dict(nu=nu, nu_dot=used, nu_dot_raw=nu_dot, xdot_d=xdot_d, s=s, phi=phi, k=k,
                k_d=k_d, k_bar=np.broadcast_to(k_bar, (m,)), u_hat=u_hat, u_r=u_r, u_L=u_L,
                u=u)


def catch_up(gains, state: dict, delta: float):
    """The last tick's interval stretched by delta: phi (28) and the filter advanced over
    delta more with that tick's inputs held."""
    if gains.switching == 'boundary_layer':
        state['phi'] = layer_after(state['phi'], state['phi_star'], gains.lam, gains.beta_0,
                                   delta)
    if gains.filter_on != 'none':
        Ad, bd = filter_matrices(gains, delta)
        state['z'] = Ad @ state['z'] + bd * state['u_filter']

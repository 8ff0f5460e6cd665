"""Metrics of the robustness study, beyond ``puma_osc.analysis.metrics.run_metrics`` (pure).

``robustness_metrics`` reads one run's /osc/state series (the goal segment, t = 0 at its first
tick) and returns what the study's table, targets and findings need. Every threshold is a named
constant here; the report (``puma_osc.studies.robustness.report``) prints nothing else.
"""

import numpy as np

from puma_osc.analysis import metrics as analysis
from puma_osc.core import robot
from puma_osc.core.status import Status

CONTROLLERS = ('sliding', 'velocity_pd', 'pd', 'sliding_sgn')
"""The laws every scenario runs."""
DEFAULTS_VARIANT = 'sliding_defaults'
"""The extra run of every scenario: sliding with the servo's default gains (config/servo.yaml:
Table 1 with alpha_1 = 0.2 /in, not Table 1's printed 2.0 /in), i.e. without the bounds tool:
inside the bounds where they exceed the model error, outside them where they do not."""
ADAPTED_VARIANTS = ('sliding_adapted', 'sliding_adapted_integral', 'velocity_pd_adapted')
"""The runs with the parameter level adapting (parameter ``adaptation: true``, the scenario's
estimate its prior): sliding with the gains of the adapted model's bounds
(``bounds.Adaptation``), the same with the integral of s (``ADAPTED_INTEGRAL``), and velocity
PD (an honest comparison: adaptation helps PD too)."""
ADAPTED_SCENARIOS = ('nominal', 'payload_2kg', 'no_rotor_inertia', 'friction', 'all_errors')
"""The scenarios that also run ``ADAPTED_VARIANTS``."""
ADAPTED_INTEGRAL = {'integral_gain': 200.0, 'integral_limit': 2.0}
"""The integral of s of sliding_adapted_integral (puma_osc.control.integral): k_I [1/s^2]
below (lambda / beta_0)^2 / 4 ~ 270 /s^2 of the adapted gains (beta_0 < 1.1: an overdamped
PI loop on s), clamp [m/s^2] above the adapted bounds' residual friction (<= 1.2 m/s^2)."""
PAPER_ADAPTED_VARIANT = 'sliding_defaults_adapted'
"""The paper experiment with adaptation on (nominal scenario, the servo's default gains),
compared with the committed paper run (results/paper-lockstep/signals-sliding.csv)."""
SURFACE_PANELS = ('nominal', 'payload_0.5kg', 'payload_2kg', 'mass_low', 'friction', 'rate_10hz')
"""Scenarios whose s_Z and phi_Z are drawn (sliding_surface_layer.png)."""

TV_WINDOW_S = 2.0
"""[s] the torque total variation is taken over t in [0, TV_WINDOW_S] (the same window for every
run: the bags' lengths differ)."""
STALL_SPEED_MPS = 1e-3
"""[m/s] below this the task point counts as standing still (stall detection)."""
STALL_DISTANCE_M = 10e-3
"""[m] standing still farther than this from the goal is a stall (ten times the 1 mm
tolerance: the static offsets of a few mm that a constant model error leaves are not)."""
VACUOUS_BOUND_M = 0.30
"""[m] a boundary-layer bound phi/lambda beyond the length of the move guarantees nothing."""

# The targets of the study.
TARGET_MASS_DEVIATION_M = 3e-3
TARGET_MASS_FINAL_M = 2e-3
TARGET_PAYLOAD_DEVIATION_M = 10e-3
TARGET_FRICTION_ARRIVAL_S = 2.0
TARGET_TV_RATIO = 10.0
TARGET_PD_RATIO = 10.0

# The adaptation's targets (lockstep, final error at the end of the 3 s window, 2.5 s after
# arrival): scenario -> (path deviation [m], cruise within [-], peak speed [V_max], final
# error [m], final orientation error [rad] or None, saturated ticks [-]).
ADAPTED_TARGETS = {
    'payload_2kg': (1e-3, 0.02, 1.05, 0.1e-3, None, 0.0),
    'all_errors': (2e-3, 0.03, 1.25, 0.1e-3, np.radians(0.05), 0.01),
    'no_rotor_inertia': (1e-3, 0.03, 1.25, 0.1e-3, np.radians(0.05), 0.0),
    'friction': (2e-3, 0.03, None, 0.05e-3, None, 0.0),
}
PAPER_X_TOLERANCE_M = 0.1e-3
"""[m] the paper experiment with adaptation on: x(t) within this of the committed run ..."""
PAPER_TAU_TOLERANCE_NM = 1.0
"""[N m] ... and tau(t) within this."""


def window_tv(t, tau, t0: float = 0.0, t1: float = TV_WINDOW_S) -> float:
    """Total variation rate of the torques over t in [t0, t1] [N m/s]."""
    sel = (t >= t0) & (t <= t1)
    return analysis.torque_total_variation_rate(t[sel], tau[sel])


_START = []


def nominal_start() -> np.ndarray:
    """x = (X [m], Z [m], theta [rad]) of the experiment's start pose (Q_PAPER_START),
    computed once."""
    if not _START:
        from puma_osc.core.model import build_model
        from puma_osc.core.opspace import OperationalSpaceModel
        _START.append(OperationalSpaceModel(build_model(), 'planar').forward(
            robot.Q_PAPER_START))
    return _START[0]


def longest_stall(t, speed, error) -> float:
    """After the motion began, the longest time [s] the task point stood still (speed <
    STALL_SPEED_MPS) farther than STALL_DISTANCE_M from the goal (0: no stall)."""
    moving = np.flatnonzero(speed >= STALL_SPEED_MPS)
    still = (speed < STALL_SPEED_MPS) & (error > STALL_DISTANCE_M)
    if moving.size:
        still[:moving[0]] = False
    longest, run = 0.0, None
    for i, flag in enumerate(still):
        if flag and run is None:
            run = t[i]
        if run is not None and (not flag or i == len(still) - 1):
            longest = max(longest, float(t[i] - run))
            run = None
    return longest


def robustness_metrics(series: analysis.ServoSeries, lam: float, start=None) -> dict:
    """The study's metrics of one run (goal segment, t = 0 at its first tick):

    * torque_tv_window_nm_per_s: ``window_tv`` over t in [0, TV_WINDOW_S] (every joint);
    * final_x_tilde: x - x_goal at the last tick (X [m], Z [m], theta [rad]);
    * start_offset_m: |x - start| [m] over the position axes at the goal's first tick, start
      = ``start`` (default: ``nominal_start``): how far the arm drifted while the servo held
      the start pose before the goal; start_theta_offset_rad: the same for the orientation;
    * nu_at_start: the position block's nu at the goal's first tick (how little of the error
      across the line the desired velocity corrects while saturated);
    * layer_bound_m: |(phi_X, phi_Z)| / lambda at the last tracking tick: the position error
      the boundary layer guarantees at rest (s = lambda x~ there), None without a layer;
      within_layer_bound: |x~_i| <= phi_i / lambda on both position axes at the last tick;
    * gain_in_layer_at_end: kbar = k - k_d + (lambda / beta_0) phi (eq. 29) is not recorded,
      so its parts at the last tracking tick on Z: k_minus_kd_z [m/s^2], phi_z [m/s];
    * peak_torque_fraction: the largest |tau_j| / TAU_MAX_j [-];
    * stall_s: ``longest_stall`` [s].
    """
    k0 = analysis.goal_segment(series.column('goal_seq'))
    t = analysis.relative_time(series.stamp_ns[k0:], series.stamp_ns[k0])
    f = {n: v[k0:] for n, v in series.fields.items()}
    pos = analysis.position_axes(series.m)
    err = np.linalg.norm(f['x'][:, pos] - f['x_goal'][:, pos], axis=1)
    speed = np.linalg.norm(f['xdot'][:, pos], axis=1)
    tracking = f['status'][:, 0] == Status.TRACKING
    start = nominal_start() if start is None else np.asarray(start, dtype=float)
    z = analysis.vertical_axis(series.m)
    out = {'torque_tv_window_nm_per_s': window_tv(t, f['tau']),
           'final_x_tilde': f['x_tilde'][-1].tolist(),
           'start_offset_m': float(np.linalg.norm(f['x'][0, pos] - start[pos])),
           'start_theta_offset_rad': float(np.max(np.abs(
               f['x'][0, len(pos):] - start[len(pos):]))),
           'nu_at_start': float(f['nu'][0, pos[0]]),
           'peak_torque_fraction': float(np.max(np.abs(f['tau']) / robot.TAU_MAX))}
    phi = f['phi'][tracking]
    if phi.size and np.any(phi > 0):
        last = phi[-1, pos]
        out['layer_bound_m'] = float(np.linalg.norm(last) / lam)
        out['within_layer_bound'] = bool(np.all(np.abs(f['x_tilde'][-1, pos]) <= last / lam))
        out['k_minus_kd_z'] = float(f['k'][tracking][-1, z] - f['k_d'][tracking][-1, z])
        out['phi_z'] = float(phi[-1, z])
    else:
        out['layer_bound_m'] = None
        out['within_layer_bound'] = None
        out['k_minus_kd_z'] = None
        out['phi_z'] = None
    out['stall_s'] = longest_stall(t, speed, err)
    return analysis.json_ready(out)

"""Metrics of a motion among obstacles, on arrays (numpy only).

Inputs: the servo's /osc/state records (``analysis.ServoSeries``, with the obstacle fields of
``puma_osc.ros.osc_msgs.OBSTACLE_STATE_FIELDS``), the sim's /sim/clearance samples (stamps and
the least distance between the arm and any obstacle: PyBullet's closest points, the ground
truth) and the stall events the servo reported on /osc/goal_status. Times from the stamps
[s], 0 at the goal's first tick (``analysis.goal_segment``), up to ``window_s`` after it.

Every metric (``OBSTACLE_METRIC_KEYS``), null where not measurable:

* min_clearance_m: the least ground-truth clearance of the window [m] (negative: penetration);
  min_clearance_over_rho_0: its ratio to the servo's rho_0; contact: some sample <= 0.
* arrived: the position error stays within ``tolerance_m`` from some tick to the window's end;
  final_error_m: |x - x_goal| over the position axes at the window's last tick with a known x
  [m] (ticks without a joint state, holds at the end of a real-time run, are left out);
  duration_s: the time from the goal's first tick to that arrival [s] (null: not arrived).
* path_length_m: the task point's path over the window, sum of |x_k+1 - x_k| (position) [m].
* peak_torque_nm: per joint, max |tau| (6) [N m]; peak_torque_fraction: max over joints of
  peak / TAU_MAX; saturation_fraction: share of the ticks with a clipped joint.
* stalled: a stall was reported (/osc/state ``stall`` > 0 or an event on /osc/goal_status);
  stall_s: ticks stalled times the period [s]; stall_events: [[t, name, detail], ...].
* min_servo_rho_m: the least rho the servo computed (its capsules, not the ground truth).
"""

from typing import Optional

import numpy as np

from puma_osc.analysis import metrics as analysis
from puma_osc.core.robot import TAU_MAX

OBSTACLE_METRIC_KEYS = (
    'label', 'experiment', 'controller', 'mode', 'coords', 'rho_0_m', 'window_s',
    'min_clearance_m', 'min_clearance_over_rho_0', 'contact', 'arrived', 'final_error_m',
    'duration_s', 'path_length_m', 'peak_torque_nm', 'peak_torque_fraction',
    'saturation_fraction', 'stalled', 'stall_s', 'stall_events', 'min_servo_rho_m',
)


def obstacle_metrics(series: analysis.ServoSeries, clearance_stamps_ns, clearance_m,
                     stall_events=(), *, rho_0: float, window_s: float,
                     tolerance_m: float = analysis.SETTLE_TOLERANCE_M,
                     label: str = '', experiment: str = '', controller: Optional[str] = None,
                     mode: Optional[str] = None) -> dict:
    """The metrics of one run (module docstring). ``stall_events``: [(stamp_ns, name,
    detail)] from /osc/goal_status; ``clearance_m`` (K,) min distances of /sim/clearance."""
    k0 = analysis.goal_segment(series.column('goal_seq'))
    t_all = analysis.relative_time(series.stamp_ns, series.stamp_ns[k0])
    sel = (np.arange(len(series)) >= k0) & (t_all <= window_s + 1e-9)
    t = t_all[sel]
    f = {name: value[sel] for name, value in series.fields.items()}
    pos = analysis.position_axes(series.m)
    err = np.linalg.norm(f['x'][:, pos] - f['x_goal'][:, pos], axis=1)
    known = np.isfinite(err)  # a hold without a joint state (e.g. the sim stopped) has no x
    settle = analysis.settle_time(t[known], err[known], tolerance_m) if known.any() else None
    x = f['x'][:, pos]
    steps = np.linalg.norm(np.diff(x, axis=0), axis=1)
    path = float(np.nansum(steps)) if steps.size else 0.0
    c_t = analysis.relative_time(np.asarray(clearance_stamps_ns, dtype=np.int64),
                                 series.stamp_ns[k0]) if len(clearance_stamps_ns) else \
        np.zeros(0)
    c_m = np.asarray(clearance_m, dtype=float)
    in_window = c_t <= window_s + 1e-9
    clearance = float(np.min(c_m[in_window])) if in_window.any() else None
    peak = analysis.peak_torque(f['tau'])
    stall = f['stall'][:, 0] if 'stall' in f else np.zeros(len(t))
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    t0_ns = int(series.stamp_ns[k0])
    events = [[(int(s) - t0_ns) * 1e-9, name, detail] for s, name, detail in stall_events]
    rho = f['obstacle_rho'] if 'obstacle_rho' in f else np.full((len(t), 1), np.nan)
    finite = rho[np.isfinite(rho)]
    out = {
        'label': label, 'experiment': experiment, 'controller': controller, 'mode': mode,
        'coords': analysis.coords_name(series.m), 'rho_0_m': rho_0, 'window_s': window_s,
        'min_clearance_m': clearance,
        'min_clearance_over_rho_0': None if clearance is None else clearance / rho_0,
        'contact': bool(clearance is not None and clearance <= 0.0),
        'arrived': settle is not None,
        'final_error_m': float(err[known][-1]) if known.any() else None,
        'duration_s': settle,
        'path_length_m': path,
        'peak_torque_nm': peak.tolist(),
        'peak_torque_fraction': float(np.max(peak / TAU_MAX)),
        'saturation_fraction': analysis.saturation_fraction(f['saturated'][:, 0]),
        'stalled': bool(np.any(stall > 0) or any(e[1] in ('stalled', 'escaping')
                                                   for e in events)),
        'stall_s': float(np.count_nonzero(stall > 0) * period),
        'stall_events': events,
        'min_servo_rho_m': float(finite.min()) if finite.size else None,
    }
    return analysis.json_ready({k: out[k] for k in OBSTACLE_METRIC_KEYS})

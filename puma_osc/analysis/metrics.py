"""Metrics of a goal-positioned motion, on arrays (numpy only: no rclpy, no matplotlib).

The servo's /osc/state records of one run, one row per servo tick, are the input
(``ServoSeries``: field name -> array (N, size), layout in docs/interfaces.md, Records). The
run's metrics (``run_metrics``) are computed on the motion after the LAST goal acceptance: the
ticks from the first one whose ``goal_seq`` equals its final value to the end of the bag
(``goal_segment``);
``goal_metrics`` gives the same motion metrics for every accepted goal on its own segment.
Times are from the message stamps [s], 0 at that first tick ("the goal's first tick").

Paper symbol -> code name (section 3 of the paper, fields of /osc/state):
    x, xdot             x, xdot      task coordinates and their rates [m | rad], [m/s | rad/s]
    x_d                 x_goal       the goal [m | rad]
    x~ = x - x_d        x_tilde      error to the goal (16)
    nu                  nu           velocity scaling (15); nu < 1: the velocity is saturated
    s                   s            sliding surface (17) [m/s | rad/s]
    phi                 phi          boundary-layer width (28)-(30) [m/s | rad/s]
    Gamma               tau          joint torques as published, after clipping [N m]

Every metric function states its definition; ``run_metrics`` assembles them into the
JSON-ready record that ``analyze`` writes into metrics.json (keys in ``METRIC_KEYS``).
"""

from dataclasses import dataclass
import math
from typing import Dict, Mapping, Optional, Sequence

import numpy as np

from puma_osc.core.errors import InvalidInputError
from puma_osc.core.status import Status

# -- named thresholds ---------------------------------------------------------------------

SETTLE_TOLERANCE_M = 1e-3
"""[m] position error within which the arm counts as settled (the tables' "settled to 1 mm")."""

LATENCY_CLOCK_MISMATCH_S = 60.0
"""[s] a median log-time-minus-stamp beyond this means the two come from different clocks
(e.g. a recorder on the system clock in a lockstep run, whose stamps are sim time from 0)."""


CONTROLLERS_WITH_BOUNDARY_LAYER = ('sliding',)
"""Controllers whose ``phi`` is a boundary layer (sliding_sgn has phi = 0, PD has none)."""

CONTROLLERS_WITHOUT_NU = ('pd',)
"""Controllers that do not scale the velocity (nu = 1 always): no cruise speed."""


class AnalysisError(InvalidInputError):
    """The records cannot be analysed (empty, inconsistent sizes, unknown number of axes)."""


# -- axes -------------------------------------------------------------------------------

def position_axes(m: int) -> np.ndarray:
    """Indices of the position coordinates in x: planar (m = 3: X, Z, theta) -> (0, 1),
    spatial (m = 6: X, Y, Z, a, b, c) -> (0, 1, 2)."""
    if m == 3:
        return np.arange(2)
    if m == 6:
        return np.arange(3)
    raise AnalysisError(f'expected m = 3 (planar) or 6 (spatial) operational axes, got {m}')


def orientation_axes(m: int) -> np.ndarray:
    """Indices of the orientation coordinates in x: planar (2,), spatial (3, 4, 5)."""
    return np.arange(len(position_axes(m)), m)


def horizontal_axis(m: int) -> int:
    """Index of the horizontal plan-view coordinate X (0 in both layouts)."""
    position_axes(m)
    return 0


def vertical_axis(m: int) -> int:
    """Index of the vertical coordinate Z (the paper's x2): 1 planar, 2 spatial."""
    return 1 if len(position_axes(m)) == 2 else 2


def coords_name(m: int) -> str:
    """'planar' for m = 3, 'spatial' for m = 6."""
    return 'planar' if len(position_axes(m)) == 2 else 'spatial'


# -- the records as arrays ----------------------------------------------------------------

@dataclass(frozen=True)
class ServoSeries:
    """The /osc/state records of one run, one row per servo tick, in bag order.

    stamp_ns: (N,) int64, the stamp of the joint state each tick used [ns].
    fields: name -> (N, size) float array, for every field of the record
        (``x``, ``xdot``, ..., ``tau`` (N, 6), ``status`` (N, 1), ``goal_seq`` (N, 1), ...).
    """

    stamp_ns: np.ndarray
    fields: Mapping[str, np.ndarray]

    def __post_init__(self):
        n = len(self.stamp_ns)
        if n == 0:
            raise AnalysisError('no servo ticks (/osc/state is empty)')
        for name, value in self.fields.items():
            if value.ndim != 2 or value.shape[0] != n:
                raise AnalysisError(f'field {name!r}: expected shape ({n}, size), '
                                    f'got {value.shape}')

    @property
    def m(self) -> int:
        """Number of operational axes (the size of ``x``)."""
        return int(self.fields['x'].shape[1])

    def __len__(self) -> int:
        return len(self.stamp_ns)

    def column(self, name: str) -> np.ndarray:
        """A one-value field (``status``, ``goal_seq``, ``saturated``, ...) as (N,)."""
        return self.fields[name][:, 0]


def series_from_records(records: Sequence[Mapping[str, np.ndarray]]) -> ServoSeries:
    """Stack decoded records (``{name: 1-D array}`` with ``stamp_ns``) into a ServoSeries.

    Raises AnalysisError when there is no record or a field changes size between records.
    """
    if not records:
        raise AnalysisError('no servo ticks (/osc/state is empty)')
    names = [k for k in records[0] if k not in ('stamp', 'stamp_ns')]
    fields = {}
    for name in names:
        try:
            fields[name] = np.vstack([np.atleast_1d(np.asarray(r[name], dtype=float))
                                      for r in records])
        except (KeyError, ValueError) as err:
            raise AnalysisError(f'field {name!r} is missing or changes size between '
                                f'records: {err}') from err
    stamp_ns = np.array([int(r['stamp_ns']) for r in records], dtype=np.int64)
    return ServoSeries(stamp_ns, fields)


def window(series: ServoSeries, seconds: float) -> ServoSeries:
    """The ticks up to ``seconds`` of stamp time after the goal's first tick (and all before).

    A fixed window makes the analysis of a lockstep run independent of how long the recording
    went on after arrival (that depends on the wall clock).
    """
    k0 = goal_segment(series.fields['goal_seq'][:, 0])
    return up_to(series, int(series.stamp_ns[k0]) + int(round(seconds * 1e9)))


def up_to(series: ServoSeries, stamp_ns: int) -> ServoSeries:
    """The ticks stamped at or before ``stamp_ns`` (e.g. a run record's recorded_until_ns)."""
    keep = series.stamp_ns <= int(stamp_ns)
    return ServoSeries(series.stamp_ns[keep], {k: v[keep] for k, v in series.fields.items()})


def move_ticks(series: ServoSeries, until_ns: 'int | None' = None) -> np.ndarray:
    """The ticks of the move (a boolean mask): from the goal's first tick to its last tracking
    tick, stamped at or before ``until_ns`` (a real-time servo holds before the first dynamics
    and once the sim has stopped at the end: those are not the move's). All of the segment when
    it never tracked."""
    status = series.column('status')
    k0 = goal_segment(series.column('goal_seq'))
    tracking = np.flatnonzero(status == Status.TRACKING)
    last = int(tracking[-1]) if tracking.size else status.size - 1
    idx = np.arange(status.size)
    in_move = (idx >= k0) & (idx <= last)
    if until_ns is not None:
        in_move &= series.stamp_ns <= int(until_ns)
    return in_move


def holds_in_move(series: ServoSeries, until_ns: 'int | None' = None) -> int:
    """The servo's hold ticks during the move (``move_ticks``)."""
    status = series.column('status')
    return int(np.count_nonzero(status[move_ticks(series, until_ns)] != Status.TRACKING))


def goal_segment(goal_seq) -> int:
    """Index of the goal's first tick: the first tick of the last run of ticks whose goal_seq
    equals its final value.

    goal_seq counts the goals the servo accepted so far; it starts again at 0 when the servo
    is restarted, so a bag across a restart can hold a value twice, and the analysed motion
    is the last run's: this tick and every later one. With no goal accepted (all 0) it is the
    first tick.
    """
    goal_seq = np.asarray(goal_seq)
    if goal_seq.size == 0:
        raise AnalysisError('goal_seq is empty')
    other = np.flatnonzero(goal_seq != goal_seq[-1])
    return 0 if other.size == 0 else int(other[-1]) + 1


def relative_time(stamp_ns, origin_ns: int) -> np.ndarray:
    """(stamp - origin) [s], exact in integer ns before the conversion."""
    return (np.asarray(stamp_ns, dtype=np.int64) - np.int64(origin_ns)) * 1e-9


# -- path -------------------------------------------------------------------------------

def line_deviation(points, start, goal) -> np.ndarray:
    """Distance [m] of each point (N, k) from the straight line through start and goal.

    The distance is perpendicular to the infinite line (motion along the line, short of the
    goal or beyond it, is no deviation: see ``overshoot``). When start == goal it is the
    distance from that point. Non-finite points give NaN.
    """
    p = np.atleast_2d(np.asarray(points, dtype=float))
    a = np.asarray(start, dtype=float)
    d = np.asarray(goal, dtype=float) - a
    length = float(np.linalg.norm(d))
    rel = p - a
    if length == 0.0:
        return np.linalg.norm(rel, axis=1)
    along = rel @ (d / length)
    perp = rel - np.outer(along, d / length)
    return np.linalg.norm(perp, axis=1)


def path_deviation_max(points, start, goal) -> Optional[float]:
    """Largest distance [m] of the task point from the straight start-goal line
    (``line_deviation``), over the finite points; None when there is none."""
    dev = line_deviation(points, start, goal)
    dev = dev[np.isfinite(dev)]
    return float(dev.max()) if dev.size else None


def line_progress(points, start, goal) -> np.ndarray:
    """Signed distance [m] of each point's projection along the line from start toward goal
    (0 at start, |goal - start| at the goal). NaN when start == goal."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    a = np.asarray(start, dtype=float)
    d = np.asarray(goal, dtype=float) - a
    length = float(np.linalg.norm(d))
    if length == 0.0:
        return np.full(len(p), np.nan)
    return (p - a) @ (d / length)


def overshoot(points, start, goal) -> Optional[float]:
    """How far [m] the task point went beyond the goal along the start-goal line:
    max(0, max progress - |goal - start|); None when start == goal or no point is finite."""
    prog = line_progress(points, start, goal)
    prog = prog[np.isfinite(prog)]
    if prog.size == 0:
        return None
    length = float(np.linalg.norm(np.asarray(goal, float) - np.asarray(start, float)))
    return max(0.0, float(prog.max()) - length)


# -- speed ------------------------------------------------------------------------------

def cruise_speed(speed, nu_position) -> Optional[float]:
    """Median speed [m/s] over the ticks whose position nu < 1 (the velocity command is
    saturated at V_max, eq. 15); None when there is no such tick (PD: nu = 1 always).

    speed: (N,) |xdot| over the position axes; nu_position: (N,) nu of the position block.
    """
    speed = np.asarray(speed, dtype=float)
    nu = np.asarray(nu_position, dtype=float)
    sel = (nu < 1.0) & np.isfinite(speed)
    return float(np.median(speed[sel])) if sel.any() else None


def desired_speed_when_saturated(s_position, xdot_position, nu_position) -> Optional[float]:
    """Median of |s - xdot| over the position axes while nu < 1: the desired speed
    |lambda nu x~| of eq. (17), which equals V_max (times the servo's near-singularity speed
    scale) while saturated. An estimate of V_max from the data for sliding and velocity_pd;
    None when no tick is saturated or s is not recorded (all zero)."""
    s = np.atleast_2d(np.asarray(s_position, dtype=float))
    xd = np.atleast_2d(np.asarray(xdot_position, dtype=float))
    nu = np.asarray(nu_position, dtype=float)
    sel = (nu < 1.0) & np.isfinite(s).all(axis=1) & np.isfinite(xd).all(axis=1)
    if not sel.any() or not np.any(s[sel]):
        return None
    return float(np.median(np.linalg.norm(s[sel] - xd[sel], axis=1)))


# -- boundary layer ---------------------------------------------------------------------

@dataclass(frozen=True)
class BoundaryLayerReport:
    """Where the state is with respect to the boundary layer |s_i| <= phi_i.

    entry_s: time [s] from the first tick until the first tick where every |s_i| <= phi_i
        (0 when the first tick is already inside; None when it never gets inside).
    starts_outside: some |s_i| > phi_i at the first tick.
    stays_after_entry: every |s_i| <= phi_i at every tick from the entry on (None if no entry).
    excursion_max: per axis, max over the ticks from the entry on of |s_i| - phi_i
        [m/s | rad/s]; <= 0 means the axis stayed inside (None if no entry).
    max_abs_s_after_entry: per axis, max |s_i| from the entry on (None if no entry).
    s_over_phi_after_reaching: the largest max_i |s_i| / phi_i once the reaching transient is
        over, i.e. from the first tick after the entry at which max_i |s_i| / phi_i stops
        falling (``layer_ratio_after_reaching``); the margin the layer keeps (1: at its edge;
        None if no entry). The entry tick itself is just inside by construction, and is not
        a margin.
    """

    entry_s: Optional[float]
    starts_outside: bool
    stays_after_entry: Optional[bool]
    excursion_max: Optional[np.ndarray]
    max_abs_s_after_entry: Optional[np.ndarray]
    s_over_phi_after_reaching: Optional[float] = None


def boundary_layer_report(t, s, phi) -> Optional[BoundaryLayerReport]:
    """Boundary-layer entry and containment (``BoundaryLayerReport``) of the ticks (t, s, phi).

    t: (N,) [s] from the goal's first tick; s, phi: (N, m). Only ticks where the law ran
    should be passed (holds record phi = 0). Returns None when phi is zero at every tick
    (no boundary layer: PD, velocity PD, sliding_sgn).
    """
    t = np.asarray(t, dtype=float)
    s = np.atleast_2d(np.asarray(s, dtype=float))
    phi = np.atleast_2d(np.asarray(phi, dtype=float))
    if t.size == 0 or not np.any(phi):
        return None
    outside = np.abs(s) - phi  # > 0: outside on that axis
    inside = np.all(outside <= 0.0, axis=1)
    starts_outside = not bool(inside[0])
    if not inside.any():
        return BoundaryLayerReport(None, starts_outside, None, None, None)
    k = int(np.flatnonzero(inside)[0])
    after = outside[k:]
    excursion = after.max(axis=0)
    return BoundaryLayerReport(float(t[k] - t[0]), starts_outside, bool(np.all(after <= 0.0)),
                               excursion, np.abs(s[k:]).max(axis=0),
                               layer_ratio_after_reaching(s, phi))


def layer_ratio_after_reaching(s, phi) -> Optional[float]:
    """max_k r_k over the ticks from the end of the reaching transient, r_k = max_i |s_i| /
    phi_i (axes with phi_i = 0 left out): from the first tick inside the layer (r <= 1), the
    ratio falls while the reaching transient decays; its first tick with r_{k+1} >= r_k ends it.
    What comes after (a switch, a disturbance, a steady offset) is the layer's margin: <= 1
    inside, 1 at the edge. None when the ticks never get inside."""
    s = np.atleast_2d(np.asarray(s, dtype=float))
    phi = np.atleast_2d(np.asarray(phi, dtype=float))
    with np.errstate(divide='ignore', invalid='ignore'):
        r = np.where(phi > 0.0, np.abs(s) / phi, 0.0).max(axis=1)
    inside = np.flatnonzero(r <= 1.0)
    if inside.size == 0:
        return None
    k = int(inside[0])
    while k + 1 < len(r) and r[k + 1] < r[k]:
        k += 1
    return float(r[k:].max())


# -- error ------------------------------------------------------------------------------

def settle_time(t, error, tolerance: float = SETTLE_TOLERANCE_M) -> Optional[float]:
    """Time [s] from t[0] after which the error stays <= tolerance to the last tick.

    It is t[j] - t[0] for the first tick j of the final run of ticks with error <= tolerance
    (a non-finite error counts as outside). None when the last tick is outside (never settled).
    """
    t = np.asarray(t, dtype=float)
    err = np.asarray(error, dtype=float)
    if t.size == 0:
        return None
    outside = ~(err <= tolerance)
    if outside[-1]:
        return None
    bad = np.flatnonzero(outside)
    j = 0 if bad.size == 0 else int(bad[-1]) + 1
    return float(t[j] - t[0])


# -- torques ----------------------------------------------------------------------------

def peak_torque(tau) -> np.ndarray:
    """Per joint, max |tau_j| over the ticks [N m] (tau (N, 6) as published, after clipping)."""
    tau = np.atleast_2d(np.asarray(tau, dtype=float))
    return np.nanmax(np.abs(tau), axis=0)


def saturation_fraction(saturated) -> float:
    """Fraction of ticks with at least one clipped joint (``saturated`` > 0) [-]."""
    sat = np.asarray(saturated, dtype=float)
    return float(np.mean(sat > 0)) if sat.size else 0.0


def torque_total_variation_rate(t, tau) -> Optional[float]:
    """Total variation of the torques per second [N m/s]:
    sum over consecutive ticks k and joints j of |tau_j(k+1) - tau_j(k)|, divided by the
    duration t[-1] - t[0]. A smooth command scores low, chattering high. None with fewer than
    two ticks or zero duration."""
    t = np.asarray(t, dtype=float)
    tau = np.atleast_2d(np.asarray(tau, dtype=float))
    if t.size < 2 or not t[-1] > t[0]:
        return None
    return float(np.nansum(np.abs(np.diff(tau, axis=0))) / (t[-1] - t[0]))


# -- timing -----------------------------------------------------------------------------

def rate_hz(stamps_ns) -> Optional[float]:
    """Message rate [Hz] from stamps: (number of distinct stamps - 1) / (last stamp - first
    stamp), i.e. intervals per second; a message re-sent with the same stamp (lockstep
    recovery of a lost message) counts once. None with fewer than two stamps or a zero span."""
    st = np.unique(np.asarray(stamps_ns, dtype=np.int64))
    if st.size < 2 or st[-1] == st[0]:
        return None
    return float((st.size - 1) / ((st[-1] - st[0]) * 1e-9))


CRUISE_SPEED_FRACTION = 0.5
"""[-] a tick belongs to the cruise when its speed is at least this fraction of the 95th
percentile of the speed over the saturated (nu < 1) tracking ticks (``stamp_consistency``)."""


def stamp_consistency(series: ServoSeries) -> Optional[float]:
    """Whether the stamps follow the physics: the median over the cruise of
    |d(nu)/dt over the stamps - nu_dot| / |nu_dot| [-] (position block; nu (15), nu_dot the
    servo's analytic derivative of it, from the same sample).

    The ticks used: the tracking ticks of the goal's segment, one per distinct stamp (a tick
    that re-used a stamp left out). d(nu)/dt at a tick is the central difference over its two
    neighbours among them; the cruise is the ticks where it and both neighbours have nu < 1
    and the speed |xdot| is at least CRUISE_SPEED_FRACTION of the 95th percentile of the
    speed of those ticks (moving at the saturated speed: not at rest behind the brakes). A
    sample stamped when it was published instead of when it was measured makes this large
    under load. None when fewer than three cruise ticks remain."""
    k0 = goal_segment(series.column('goal_seq'))
    idx = np.arange(k0, len(series))
    idx = idx[series.column('status')[idx] == Status.TRACKING]
    if idx.size < 3:
        return None
    first = np.ones(idx.size, bool)
    first[1:] = np.diff(series.stamp_ns[idx]) > 0
    idx = idx[first]
    pos = position_axes(series.m)
    t = series.stamp_ns[idx] * 1e-9
    nu = series.fields['nu'][idx, pos[0]]
    nu_dot = series.fields['nu_dot'][idx, pos[0]]
    speed = np.linalg.norm(series.fields['xdot'][idx][:, pos], axis=1)
    if idx.size < 3 or not (nu < 1.0).any():
        return None
    rate = (nu[2:] - nu[:-2]) / (t[2:] - t[:-2])
    mid = slice(1, -1)
    fast = CRUISE_SPEED_FRACTION * np.percentile(speed[nu < 1.0], 95)
    sel = ((nu[mid] < 1.0) & (nu[:-2] < 1.0) & (nu[2:] < 1.0) & (speed[mid] >= fast)
           & (speed[mid] > 0.0) & (nu_dot[mid] != 0.0) & np.isfinite(rate)
           & np.isfinite(nu_dot[mid]))
    if np.count_nonzero(sel) < 3:
        return None
    return float(np.median(np.abs(rate[sel] - nu_dot[mid][sel]) / np.abs(nu_dot[mid][sel])))


def latency_ms(log_time_ns, stamp_ns) -> np.ndarray:
    """Per message: log time minus header stamp [ms] (joint state -> torque, for
    /joint_torques, whose stamp is the stamp of the joint state it answers)."""
    return (np.asarray(log_time_ns, dtype=np.int64) - np.asarray(stamp_ns, dtype=np.int64)) * 1e-6


def latency_percentiles(latencies_ms) -> tuple:
    """(p50, p99) [ms] of the latencies; (None, None) when there is none or when the median
    exceeds LATENCY_CLOCK_MISMATCH_S (log time and stamp are on different clocks)."""
    lat = np.asarray(latencies_ms, dtype=float)
    lat = lat[np.isfinite(lat)]
    if lat.size == 0:
        return None, None
    p50, p99 = np.percentile(lat, [50, 99])
    if abs(p50) > LATENCY_CLOCK_MISMATCH_S * 1e3:
        return None, None
    return float(p50), float(p99)


# -- the controller from the data -------------------------------------------------------

def infer_controller(series: ServoSeries) -> Optional[str]:
    """The law that wrote the records, from what it recorded on tracking ticks:
    phi > 0 somewhere -> 'sliding'; k != 0 but phi = 0 -> 'sliding_sgn'; s = 0 and nu = 1
    everywhere -> 'pd'; otherwise (s recorded, no gain k) -> 'velocity_pd'. None when no
    tick was tracking."""
    tracking = series.column('status') == Status.TRACKING
    if not tracking.any():
        return None
    f = {k: series.fields[k][tracking] for k in ('phi', 'k', 's', 'nu')}
    if np.any(f['phi'] > 0):
        return 'sliding'
    if np.any(f['k'] != 0):
        return 'sliding_sgn'
    if not np.any(f['s']) and np.all(f['nu'] == 1.0):
        return 'pd'
    return 'velocity_pd'


# -- one run ----------------------------------------------------------------------------

METRIC_KEYS = (
    'label', 'bag', 'controller', 'mode', 'coords', 'metadata_from', 'goal_seq',
    'goal_start_in_bag', 'ticks',
    'hold_ticks', 'duration_s', 'start_m', 'goal_m', 'distance_m',
    'path_deviation_max_m', 'overshoot_m', 'cruise_speed_mps', 'vmax_mps',
    'cruise_speed_ratio', 'peak_speed_mps',
    'boundary_layer_entry_s', 'starts_outside_boundary_layer',
    'stays_in_boundary_layer_after_entry', 'boundary_layer_excursion_max',
    'max_abs_s_after_entry', 's_over_phi_after_reaching',
    'final_error_m', 'final_orientation_error_rad', 'settle_time_s', 'settle_tolerance_m',
    'peak_torque_nm', 'saturation_fraction', 'torque_total_variation_nm_per_s',
    'servo_rate_hz', 'parameter_rate_hz', 'latency_p50_ms', 'latency_p99_ms', 'latency_clock',
    'sim_overruns', 'sim_dropped_s', 'sim_max_lag_ms', 'sim_late_steps', 'watchdog_trips',
    'max_dynamics_age_s',
    'delay_p50_ms', 'delay_p99_ms', 'delay_max_ms', 'delay_scaled_ticks', 'delay_scale_min',
    'delay_hold_ticks', 'overspeed_hold_ticks',
    'sim_command_age_max_ms', 'sim_commands_too_old', 'sim_age_trips',
)
"""The keys of one run's record in metrics.json, in this order (``run_metrics``)."""

DELAY_KEYS = ('delay_p50_ms', 'delay_p99_ms', 'delay_max_ms', 'delay_scaled_ticks',
              'delay_scale_min', 'delay_hold_ticks', 'overspeed_hold_ticks')


def delay_metrics(series: ServoSeries, k0: int) -> dict:
    """The loop delay the servo measured over the ticks from k0 (``/osc/state`` ``delay``,
    ``delay_scale``; ``puma_osc.control.delay``): the joint state's age when each torque was
    published, its median, 99th percentile and largest [ms]; the ticks the law ran at a lowered
    bandwidth (0 < kappa < 1) and the smallest kappa of a tracking tick; the ticks held for the
    delay and for over-speed. None for every key on records without the delay fields."""
    if 'delay' not in series.fields:
        return dict.fromkeys(DELAY_KEYS)
    age = series.column('delay')[k0:] * 1e3
    age = age[np.isfinite(age)]
    kappa = series.column('delay_scale')[k0:]
    status = series.column('status')[k0:]
    tracking = kappa[status == float(Status.TRACKING)]
    return {'delay_p50_ms': float(np.median(age)) if age.size else None,
            'delay_p99_ms': float(np.percentile(age, 99)) if age.size else None,
            'delay_max_ms': float(age.max()) if age.size else None,
            'delay_scaled_ticks': int(np.count_nonzero((tracking > 0.0) & (tracking < 1.0))),
            'delay_scale_min': float(tracking.min()) if tracking.size else None,
            'delay_hold_ticks': int(np.count_nonzero(status == float(Status.HOLD_DELAY))),
            'overspeed_hold_ticks': int(np.count_nonzero(
                status == float(Status.HOLD_OVERSPEED)))}


def run_metrics(series: ServoSeries, *, controller: Optional[str] = None,
                mode: Optional[str] = None, vmax_mps: Optional[float] = None,
                dynamics_stamps_ns=(), latencies_ms=(), latency_clock: str = 'unknown',
                label: str = '', bag: str = '', metadata_from: Optional[dict] = None,
                settle_tolerance_m: float = SETTLE_TOLERANCE_M,
                goal_answer_in_bag: bool = False, sim_stats=None) -> Dict[str, object]:
    """Every metric of one run as a JSON-ready dict (keys ``METRIC_KEYS``; None = null).

    Over the goal segment (``goal_segment``; t = 0 at its first tick), with the position axes
    of x (``position_axes``); start = x at the first tick of the segment where x is finite,
    goal = x_goal at its last tick:

    * goal_seq: accepted goals; goal_start_in_bag: the bag holds the goal's acceptance: a tick
      before the goal (with a smaller goal_seq), or the servo's answer to it
      (``goal_answer_in_bag``, from /osc/goal_status). False: the recording began during the
      motion or after it; start, path and times then count from the first recorded tick.
      ticks: ticks in the segment; hold_ticks: those with status != 0 (the law did not run);
      duration_s: last minus first stamp.
    * start_m, goal_m: the position coordinates [m]; distance_m = |goal - start|.
    * path_deviation_max_m (``path_deviation_max``), overshoot_m (``overshoot``).
    * cruise_speed_mps (``cruise_speed`` on tracking ticks; None for 'pd'); vmax_mps as given
      (else estimated by ``desired_speed_when_saturated``); cruise_speed_ratio = cruise/vmax;
      peak_speed_mps = max |xdot| over the position axes.
    * boundary_layer_* (``boundary_layer_report`` on tracking ticks; None for controllers
      other than 'sliding' or when phi = 0): entry time, starts outside, stays inside after
      the entry, per-axis largest excursion |s_i| - phi_i and largest |s_i| after the entry.
    * final_error_m: |x - x_goal| over the position axes at the last tick with a finite x;
      final_orientation_error_rad: max |x_tilde| over the orientation axes there.
    * settle_time_s (``settle_time`` of that error, tolerance settle_tolerance_m).
    * peak_torque_nm (``peak_torque``, list of 6), saturation_fraction,
      torque_total_variation_nm_per_s (``torque_total_variation_rate``).
    * servo_rate_hz: ``rate_hz`` of every /osc/state stamp of the bag; parameter_rate_hz: of
      the /osc/dynamics stamps; latency_p50_ms / p99 (``latency_percentiles``) of the given
      /joint_torques latencies, with latency_clock saying which clock the log times are on.
    * max_dynamics_age_s: largest finite dynamics_age over the tracking ticks of the segment.
    * sim_overruns, sim_dropped_s, sim_max_lag_ms, sim_late_steps, watchdog_trips: what the sim
      reported on /sim/stats during the segment (``stall_metrics``; ``sim_stats`` = its records
      as ``{name: array}`` with 'stamp_ns'): a reader sees when a stall of the machine hit the
      run. None without /sim/stats.
    """
    k0 = goal_segment(series.column('goal_seq'))
    seg = segment_metrics(series, k0, len(series), controller=controller, vmax_mps=vmax_mps,
                          settle_tolerance_m=settle_tolerance_m)
    p50, p99 = latency_percentiles(latencies_ms)
    out = {
        'label': label,
        'bag': bag,
        'controller': controller,
        'mode': mode,
        'coords': coords_name(series.m),
        'metadata_from': dict(metadata_from or {}),
        'goal_seq': seg['goal_seq'],
        'goal_start_in_bag': bool(k0 > 0 or goal_answer_in_bag),
        **{k: seg[k] for k in METRIC_KEYS if k in seg and k != 'goal_seq'},
        'servo_rate_hz': rate_hz(series.stamp_ns),
        'parameter_rate_hz': rate_hz(dynamics_stamps_ns),
        'latency_p50_ms': p50,
        'latency_p99_ms': p99,
        'latency_clock': latency_clock,
        **stall_metrics(sim_stats, int(series.stamp_ns[k0]), int(series.stamp_ns[-1])),
        **delay_metrics(series, k0),
    }
    return json_ready({k: out[k] for k in METRIC_KEYS})


STALL_KEYS = ('sim_overruns', 'sim_dropped_s', 'sim_max_lag_ms', 'sim_late_steps',
              'watchdog_trips', 'sim_command_age_max_ms', 'sim_commands_too_old',
              'sim_age_trips')


def stall_metrics(stats, t0_ns: int, t1_ns: int) -> dict:
    """What the sim's /sim/stats records say of the time from t0 to t1 [ns]: the overruns
    (physics steps it fell more than max_catch_up_s behind and dropped the lag), the time it
    dropped [s], its largest lag [ms], its late steps and the watchdog's trips.

    ``stats``: {'stamp_ns': (N,), 'overruns', 'dropped_s', 'late_steps', 'max_lag_s',
    'watchdog_trips': (N,)}, the counters cumulative and max_lag_s the largest lag since the
    previous record. The counts are the last record at or after t1 (else the last one) minus
    the last record before t0 (else 0); the largest lag is over the records from the first one
    after t0 to that last one. None for every key when there are no records."""
    if stats is None or len(stats.get('stamp_ns', ())) == 0:
        return dict.fromkeys(STALL_KEYS)
    stamps = np.asarray(stats['stamp_ns'], dtype=np.int64)
    after = np.flatnonzero(stamps >= t1_ns)
    last = int(after[0]) if after.size else len(stamps) - 1
    before = np.flatnonzero(stamps < t0_ns)
    first = int(before[-1]) if before.size else None

    def grew(name):
        v = np.asarray(stats[name], dtype=float)
        return float(v[last] - (v[first] if first is not None else 0.0))

    lags = np.asarray(stats['max_lag_s'], dtype=float)[(first + 1 if first is not None else 0):
                                                         last + 1]
    out = {'sim_overruns': int(round(grew('overruns'))), 'sim_dropped_s': grew('dropped_s'),
           'sim_max_lag_ms': float(lags.max() * 1e3) if lags.size else 0.0,
           'sim_late_steps': int(round(grew('late_steps'))),
           'watchdog_trips': int(round(grew('watchdog_trips'))),
           'sim_command_age_max_ms': None, 'sim_commands_too_old': None, 'sim_age_trips': None}
    if 'command_age_max_ms' in stats:  # a sim that bounds the age of its commands
        ages = np.asarray(stats['command_age_max_ms'], dtype=float)[
            (first + 1 if first is not None else 0):last + 1]
        out.update(sim_command_age_max_ms=float(ages.max()) if ages.size else 0.0,
                   sim_commands_too_old=int(round(grew('commands_too_old'))),
                   sim_age_trips=int(round(grew('age_trips'))))
    return out


GOAL_METRIC_KEYS = (
    'goal_seq', 't0_s', 'ticks', 'hold_ticks', 'duration_s', 'start_m', 'goal_m', 'distance_m',
    'path_deviation_max_m', 'overshoot_m', 'cruise_speed_mps', 'vmax_mps', 'cruise_speed_ratio',
    'peak_speed_mps', 'boundary_layer_entry_s', 'starts_outside_boundary_layer',
    'stays_in_boundary_layer_after_entry', 'final_error_m', 'final_orientation_error_rad',
    'settle_time_s', 'peak_torque_nm', 'saturation_fraction',
)
"""The keys of one goal's metrics (``goal_metrics``), in this order."""


def segment_metrics(series: ServoSeries, k0: int, k1: int, *,
                    controller: Optional[str] = None, vmax_mps: Optional[float] = None,
                    settle_tolerance_m: float = SETTLE_TOLERANCE_M) -> Dict[str, object]:
    """The motion metrics of the ticks k0 .. k1 - 1 (one goal's segment), t = 0 at tick k0.

    Definitions as in ``run_metrics`` (start = first finite x of the segment, goal = x_goal at
    its last tick), plus t0_s: the segment's first stamp minus the series' first [s]. Not
    JSON-ready (numpy values); ``goal_metrics`` and ``run_metrics`` make it so.
    """
    m = series.m
    pos = position_axes(m)
    rot = orientation_axes(m)
    stamps = series.stamp_ns[k0:k1]
    if stamps.size == 0:
        raise AnalysisError(f'empty segment of ticks {k0}..{k1}')
    t = relative_time(stamps, stamps[0])
    f = {name: value[k0:k1] for name, value in series.fields.items()}
    status = f['status'][:, 0]
    tracking = status == Status.TRACKING

    x_pos = f['x'][:, pos]
    finite = np.isfinite(x_pos).all(axis=1)
    start = x_pos[np.flatnonzero(finite)[0]] if finite.any() else np.full(len(pos), np.nan)
    goal = f['x_goal'][-1, pos]
    distance = float(np.linalg.norm(goal - start))

    speed = np.linalg.norm(f['xdot'][:, pos], axis=1)
    nu_pos = f['nu'][:, pos[0]]
    if controller in CONTROLLERS_WITHOUT_NU:
        cruise = None
    else:
        cruise = cruise_speed(speed[tracking], nu_pos[tracking])
    if vmax_mps is None and controller not in CONTROLLERS_WITHOUT_NU:
        vmax_mps = desired_speed_when_saturated(f['s'][tracking][:, pos],
                                                f['xdot'][tracking][:, pos], nu_pos[tracking])
    ratio = cruise / vmax_mps if (cruise is not None and vmax_mps) else None

    report = None
    if controller is None or controller in CONTROLLERS_WITH_BOUNDARY_LAYER:
        report = boundary_layer_report(t[tracking], f['s'][tracking], f['phi'][tracking])

    err = np.linalg.norm(f['x'][:, pos] - f['x_goal'][:, pos], axis=1)
    last = np.flatnonzero(np.isfinite(err))
    final_error = float(err[last[-1]]) if last.size else None
    final_rot = (float(np.max(np.abs(f['x_tilde'][last[-1], rot])))
                 if last.size and rot.size else None)
    ages = f['dynamics_age'][tracking, 0]
    ages = ages[np.isfinite(ages)]
    return {
        'goal_seq': int(round(f['goal_seq'][-1, 0])),
        't0_s': float(relative_time(stamps[:1], series.stamp_ns[0])[0]),
        'ticks': int(len(t)),
        'hold_ticks': int(np.count_nonzero(~tracking)),
        'duration_s': float(t[-1]),
        'start_m': start.tolist(),
        'goal_m': goal.tolist(),
        'distance_m': distance,
        'path_deviation_max_m': path_deviation_max(x_pos, start, goal),
        'overshoot_m': overshoot(x_pos, start, goal),
        'cruise_speed_mps': cruise,
        'vmax_mps': vmax_mps,
        'cruise_speed_ratio': ratio,
        'peak_speed_mps': _max_or_none(speed),
        'boundary_layer_entry_s': report.entry_s if report else None,
        'starts_outside_boundary_layer': report.starts_outside if report else None,
        'stays_in_boundary_layer_after_entry': report.stays_after_entry if report else None,
        'boundary_layer_excursion_max': _list_or_none(report.excursion_max if report else None),
        'max_abs_s_after_entry': _list_or_none(report.max_abs_s_after_entry if report else None),
        's_over_phi_after_reaching': report.s_over_phi_after_reaching if report else None,
        'final_error_m': final_error,
        'final_orientation_error_rad': final_rot,
        'settle_time_s': settle_time(t, err, settle_tolerance_m),
        'settle_tolerance_m': settle_tolerance_m,
        'peak_torque_nm': peak_torque(f['tau']).tolist(),
        'saturation_fraction': saturation_fraction(f['saturated'][:, 0]),
        'torque_total_variation_nm_per_s': torque_total_variation_rate(t, f['tau']),
        'max_dynamics_age_s': float(ages.max()) if ages.size else None,
    }


def goal_segments(goal_seq) -> list:
    """``[(goal_seq, first tick, end tick (exclusive)), ...]`` of every run of ticks of one
    accepted goal (goal_seq > 0), in order. A value comes back after a servo restart (its count
    starts again): each run is a goal of its own."""
    goal_seq = np.asarray(goal_seq)
    if goal_seq.size == 0:
        return []
    starts = np.concatenate([[0], np.flatnonzero(np.diff(goal_seq) != 0) + 1])
    ends = np.concatenate([starts[1:], [goal_seq.size]])
    return [(int(round(float(goal_seq[k0]))), int(k0), int(k1))
            for k0, k1 in zip(starts, ends, strict=True) if goal_seq[k0] > 0]


def goal_metrics(series: ServoSeries, *, controller: Optional[str] = None,
                 vmax_mps: Optional[float] = None,
                 settle_tolerance_m: float = SETTLE_TOLERANCE_M) -> list:
    """The metrics (``GOAL_METRIC_KEYS``) of every accepted goal of the series, each on its
    own segment (``goal_segments``: from its first tick to the tick before the next goal)."""
    out = []
    for _, k0, k1 in goal_segments(series.column('goal_seq')):
        seg = segment_metrics(series, k0, k1, controller=controller, vmax_mps=vmax_mps,
                              settle_tolerance_m=settle_tolerance_m)
        out.append(json_ready({k: seg[k] for k in GOAL_METRIC_KEYS}))
    return out


def _max_or_none(values) -> Optional[float]:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.max()) if v.size else None


def _list_or_none(values) -> Optional[list]:
    return None if values is None else [float(v) for v in values]


def json_ready(value):
    """The value with numpy scalars turned into Python ones and NaN/inf into None."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return [json_ready(v) for v in value.tolist()]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value

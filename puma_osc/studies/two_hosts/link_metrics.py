"""What a link costs and what a cut link does, from a run's bag and logs (no ROS here).

The sim's figures come from its /sim/stats records (``realtime_summary``); the logs give only
the times of events (``log_events``).

Inputs are plain arrays taken from the bag: the servo's /osc/state records (stamp [ns], status,
dynamics_age [s], goal_seq), the sim's /joint_states (stamp [ns], q [rad], qdot [rad/s]), and
the times a link went down and up (time.time_ns() of the process that cut it, the clock the
real-time stamps are on: every host is a namespace of one machine).
"""

import re

import numpy as np

from puma_osc.core.status import Status
from sim_bridge.core.report import run_figures

NS = 1_000_000_000


def percentiles_ms(values_s) -> 'dict | None':
    """{'n', 'p50', 'p99', 'max'} [ms] of finite values given in seconds; None if none."""
    v = np.asarray(values_s, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    p50, p99 = np.percentile(v, [50, 99])
    return {'n': int(v.size), 'p50': float(p50 * 1e3), 'p99': float(p99 * 1e3),
            'max': float(v.max() * 1e3)}


def dynamics_age(status, age_s, goal_seq) -> 'dict | None':
    """The dynamics age at the servo [ms] over its tracking ticks once a goal was accepted."""
    status, age_s, goal_seq = (np.asarray(a) for a in (status, age_s, goal_seq))
    use = (status == Status.TRACKING) & (goal_seq >= 1)
    return percentiles_ms(age_s[use])


def lockstep_ticks_complete(stamps_ns, period_ns: int = 10_000_000) -> bool:
    """True when the distinct joint-state stamps are 0, one period, two, ... with none
    missing (what a complete lockstep bag holds)."""
    st = np.unique(np.asarray(stamps_ns, dtype=np.int64))
    return bool(st.size > 0 and st[0] == 0 and
                np.array_equal(st, np.arange(st.size, dtype=np.int64) * period_ns))


def hold_after_cut(stamps_ns, status, age_s, down_ns: int, up_ns: int,
                   until_ns: 'int | None' = None) -> dict:
    """The servo's answer to a cut link, from its /osc/state records (stamp order):

    * held: it stopped tracking after the link went down (and before ``until_ns``, default
      one second after the link came up: a later hold is not the cut's);
    * hold_after_down_ms: from the cut to the first hold record;
    * hold_statuses: the statuses while it held (1 = no fresh data);
    * last_age_before_hold_ms: the dynamics age of the last tracking tick before the hold,
      and age_at_hold_ms that of the first hold record (a hold for want of fresh data lies
      between them: at most dynamics_timeout_s before, above it at the hold);
    * fresh_after_up_ms: from the link's return to the first tracking tick after the hold
      (fresh dynamics at the servo), and that tick's dynamics age;
    * hold_ms: how long it held.
    """
    st = np.asarray(stamps_ns, dtype=np.int64)
    status = np.asarray(status, dtype=int)
    age = np.asarray(age_s, dtype=float)
    until = up_ns + NS if until_ns is None else until_ns
    after = np.flatnonzero((st >= down_ns) & (st <= until) & (status != Status.TRACKING))
    out = {'held': bool(after.size), 'hold_after_down_ms': None, 'hold_statuses': [],
           'last_age_before_hold_ms': None, 'age_at_hold_ms': None, 'fresh_after_up_ms': None,
           'age_at_resume_ms': None, 'hold_ms': None}
    if not after.size:
        return out
    k0 = int(after[0])
    out['hold_after_down_ms'] = float((st[k0] - down_ns) / 1e6)
    out['age_at_hold_ms'] = float(age[k0] * 1e3)
    before = np.flatnonzero(status[:k0] == Status.TRACKING)
    if before.size:
        out['last_age_before_hold_ms'] = float(age[before[-1]] * 1e3)
    resume = np.flatnonzero((np.arange(st.size) > k0) & (status == Status.TRACKING))
    k1 = int(resume[0]) if resume.size else st.size
    out['hold_statuses'] = sorted({int(s) for s in status[k0:k1]})
    if resume.size:
        out['fresh_after_up_ms'] = float((st[k1] - up_ns) / 1e6)
        out['age_at_resume_ms'] = float(age[k1] * 1e3)
        out['hold_ms'] = float((st[k1] - st[k0]) / 1e6)
    return out


def braking(stamps_ns, q, qdot, start_ns: int, end_ns: int, before_ns: int,
            max_interval_ns: int = 2_000_000) -> dict:
    """The arm around a hold, from /joint_states:

    * max_speed_braked_rad_s: the largest joint speed between start and end (brakes on: ~0);
    * max_step_rad: the largest change of a joint between two consecutive samples in
      [start - before, end + before], and max_step_moving_rad the largest in the move before
      that window (a jump would be a step well above what the motion itself makes); only
      samples at most ``max_interval_ns`` apart are compared (a gap in the bag is no step).
    """
    st = np.asarray(stamps_ns, dtype=np.int64)
    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    braked = (st >= start_ns) & (st <= end_ns)
    window = (st >= start_ns - before_ns) & (st <= end_ns + before_ns)
    steps = np.abs(np.diff(q, axis=0)).max(axis=1) if len(q) > 1 else np.zeros(0)
    close = np.diff(st) <= max_interval_ns
    in_window = window[1:] & window[:-1] & close
    moving = (st[1:] < start_ns - before_ns) & (st[1:] >= start_ns - 4 * before_ns) & close
    return {
        'max_speed_braked_rad_s': float(np.abs(qdot[braked]).max()) if braked.any() else None,
        'max_step_rad': float(steps[in_window].max()) if in_window.any() else None,
        'max_step_moving_rad': float(steps[moving].max()) if moving.any() else None,
    }


def progress_m(stamps_ns, x, start_ns: int, end_ns: int) -> 'float | None':
    """How far the task point went [m] from the last record at or before ``start_ns`` to the
    first at or after ``end_ns`` (position axes: the first two of planar x)."""
    st = np.asarray(stamps_ns, dtype=np.int64)
    x = np.asarray(x, dtype=float)
    before = np.flatnonzero(st <= start_ns)
    after = np.flatnonzero(st >= end_ns)
    if not before.size or not after.size:
        return None
    return float(np.linalg.norm(x[after[0]] - x[before[-1]]))


_LOG_TIME = re.compile(r'^\[(?:INFO|WARN|ERROR)\] \[(\d+)\.(\d{9})\] \[(\w+)\]: (.*)$')


def log_events(text: str, contains: str, start_ns: int, end_ns: int) -> list:
    """``(time [ns], message)`` of the log lines (rclpy's format, system clock) that contain
    ``contains`` and were logged between start and end."""
    out = []
    for line in text.splitlines():
        m = _LOG_TIME.match(line.strip())
        if m and contains in m.group(4):
            t = int(m.group(1)) * NS + int(m.group(2))
            if start_ns <= t <= end_ns:
                out.append((t, m.group(4)))
    return out


def realtime_summary(sim_stats) -> 'dict | None':
    """RTF, overruns, max lag [ms] and watchdog trips of a run, from the sim's /sim/stats
    records in its bag (``{field: (N,) array}`` as ``analyze.sim_stats_from_messages`` gives
    them; the last record is sent at shutdown); None without records."""
    figures = run_figures(sim_stats)
    if figures is None:
        return None
    return {'rtf': round(figures['rtf'], 4), 'overruns': figures['overruns'],
            'max_lag_ms': round(figures['max_lag_ms'], 1),
            'watchdog_trips': figures['watchdog_trips']}

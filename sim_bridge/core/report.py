"""What the sim says of itself: the figures of /sim/stats, and the log lines made from them.

``SimFigures`` is one snapshot of the sim's counters. ``record_fields`` is the body of a
/sim/stats record (after its ``stamp``; every field one float, the counters cumulative since
the start gate opened, ``max_lag_s`` the largest lag since the previous record). The bag keeps
them, so every figure of a run is read from there (``puma_osc.analysis.analyze`` LoadedBag
``sim_stats``; ``run_figures`` below for the figures of a whole run); the log lines for humans
are formatted from the same snapshot and are parsed by nothing.

Fields of a /sim/stats record:

* ``overruns`` [-], ``dropped_s`` [s], ``late_steps`` [-]: real time, lags dropped, their
  sum, steps caught up (``sim_bridge.core.realtime.Pacer``); 0 in lockstep.
* ``max_lag_s`` [s]: the physics loop's largest lag since the previous record; 0 in lockstep.
* ``watchdog_trips`` [-], ``brakes_on`` [0/1]: ``sim_bridge.core.watchdog``.
* ``sim_time_s`` [s]: physics time since the start (lockstep: t_k of the waiting tick);
  ``wall_s`` [s]: wall time since the start gate opened; their ratio is the real-time factor.
* ``joint_states`` [-]: /joint_states published.
* ``commands_accepted``, ``commands_stale``, ``commands_rejected``, ``commands_refused``
  (command authority), ``commands_clipped`` (to TAU_MAX) [-].
* ``lockstep_timeouts``, ``lockstep_republished`` [-]: ``sim_bridge.core.lockstep``.
* ``publish_delay_p50_ms``, ``publish_delay_max_ms`` [ms]: real time, the publication delay
  of the /joint_states since the previous record (the ROS clock when published minus the
  stamp, the time of the physics step sampled): what the loop's lateness and the publication
  cost add; 0 in lockstep (the stamps are sim time there).
* ``command_age_p50_ms``, ``command_age_max_ms`` [ms]: the age of the commands applied since
  the previous record, from the stamp of the joint state each answers to the physics step
  that first applies it: the whole loop's delay (lockstep: the injected delays).
* ``commands_too_old`` [-]: commands refused on arrival for an age above
  ``command_max_age_s``; ``age_trips`` [-]: brakes put on because the command in force grew
  older than that (``sim_bridge.core.watchdog.Brakes.check_age``).
"""

from dataclasses import asdict, dataclass, fields

import numpy as np


@dataclass(frozen=True)
class SimFigures:
    """One snapshot of the sim's counters (module docstring for the units)."""

    overruns: int = 0
    dropped_s: float = 0.0
    late_steps: int = 0
    max_lag_s: float = 0.0
    watchdog_trips: int = 0
    brakes_on: bool = True
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    joint_states: int = 0
    commands_accepted: int = 0
    commands_stale: int = 0
    commands_rejected: int = 0
    commands_refused: int = 0
    commands_clipped: int = 0
    lockstep_timeouts: int = 0
    lockstep_republished: int = 0
    publish_delay_p50_ms: float = 0.0
    publish_delay_max_ms: float = 0.0
    command_age_p50_ms: float = 0.0
    command_age_max_ms: float = 0.0
    commands_too_old: int = 0
    age_trips: int = 0

    def record_fields(self) -> dict:
        """``{field: [value]}`` of a /sim/stats record (after its stamp), as floats."""
        return {name: [float(value)] for name, value in asdict(self).items()}


STATS_FIELDS = tuple(f.name for f in fields(SimFigures))
"""The fields of a /sim/stats record after ``stamp``, in order."""


def rtf(sim_s: float, wall_s: float) -> float:
    """Real-time factor sim time / wall time [-] (0 before any wall time)."""
    return sim_s / wall_s if wall_s > 0.0 else 0.0


def counters_text(f: SimFigures, rejects: str, clipped_per_joint) -> str:
    """The counters part of the sim's log lines (``rejects``: 'reason=n, ...' or 'none')."""
    return (f'commands accepted {f.commands_accepted}, refused {f.commands_refused} (command '
            f'authority), stale {f.commands_stale}, rejected {f.commands_rejected} ({rejects}), '
            f'clipped {f.commands_clipped} (per joint {list(clipped_per_joint)}), watchdog '
            f'trips {f.watchdog_trips}, brakes {"on" if f.brakes_on else "off"}')


def status_line(lockstep: bool, f: SimFigures, before: SimFigures, counters: str,
                period_ns: int) -> str:
    """The periodic log line: rates over the window from ``before`` to ``f``."""
    wall = f.wall_s - before.wall_s
    sim = f.sim_time_s - before.sim_time_s
    if lockstep:
        ticks = round((f.sim_time_s - before.sim_time_s) * 1e9 / period_ns)
        return (f'lockstep: tick {round(f.sim_time_s * 1e9 / period_ns)} (sim '
                f'{f.sim_time_s:.3f} s), {ticks / wall if wall > 0 else 0.0:.0f} ticks/s, '
                f'timeouts {f.lockstep_timeouts}, republished {f.lockstep_republished}, '
                f'{counters}')
    return (f'realtime: RTF {rtf(sim, wall):.4f} (sim {sim:.3f} s / wall {wall:.3f} s), '
            f'overruns {f.overruns} (dropped {f.dropped_s:.3f} s), late steps {f.late_steps}, '
            f'max lag {f.max_lag_s * 1e3:.1f} ms, joint states {f.joint_states}, {counters}')


def summary_line(lockstep: bool, f: SimFigures, counters: str, period_ns: int) -> str:
    """The log line at shutdown, over the whole run (``f.max_lag_s``: the run's largest)."""
    if lockstep:
        ticks = round(f.sim_time_s * 1e9 / period_ns)
        return (f'lockstep summary: {ticks} ticks (sim {f.sim_time_s:.3f} s) in '
                f'{f.wall_s:.1f} s wall ({ticks / max(f.wall_s, 1e-9):.0f} ticks/s), timeouts '
                f'{f.lockstep_timeouts}, republished {f.lockstep_republished}, {counters}')
    return (f'realtime summary: RTF {rtf(f.sim_time_s, f.wall_s):.4f} (sim '
            f'{f.sim_time_s:.3f} s / wall {f.wall_s:.3f} s), overruns {f.overruns} (dropped '
            f'{f.dropped_s:.3f} s), late steps {f.late_steps}, max lag '
            f'{f.max_lag_s * 1e3:.1f} ms, joint states {f.joint_states}, {counters}')


def run_figures(stats) -> 'dict | None':
    """The figures of a whole run from its /sim/stats records (``{field: (N,) array}``, as
    ``puma_osc.analysis.analyze.sim_stats_from_messages`` gives them; the sim's last record
    is sent at shutdown): the real-time factor, the counters of the last record and the
    largest lag over all records [ms]. None without records, or records of a sim older than
    the ``sim_time_s`` / ``wall_s`` fields."""
    if stats is None or len(stats.get('stamp_ns', ())) == 0 or 'wall_s' not in stats:
        return None
    last = {name: float(np.asarray(v)[-1]) for name, v in stats.items() if name != 'stamp_ns'}
    out = {'rtf': rtf(last['sim_time_s'], last['wall_s']),
           'max_lag_ms': float(np.max(stats['max_lag_s']) * 1e3)}
    delays = ('publish_delay_p50_ms', 'publish_delay_max_ms', 'command_age_p50_ms',
              'command_age_max_ms')
    for name in STATS_FIELDS:
        if name not in ('max_lag_s', 'brakes_on', 'dropped_s', 'sim_time_s', 'wall_s',
                        *delays) and name in last:
            out[name] = int(round(last[name]))
    if delays[1] in stats:  # records of a sim that stamps samples at their physics step
        out['publish_delay_max_ms'] = float(np.max(stats[delays[1]]))
        out['publish_delay_p50_ms_median'] = float(np.median(stats[delays[0]]))
    if delays[3] in stats:  # records of a sim that measures the age of its commands
        out['command_age_max_ms'] = float(np.max(stats[delays[3]]))
        out['command_age_p50_ms_median'] = float(np.median(stats[delays[2]]))
    out.update(dropped_s=last['dropped_s'], sim_time_s=last['sim_time_s'],
               wall_s=last['wall_s'], brakes_on=bool(last['brakes_on']))
    return out

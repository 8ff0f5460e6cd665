"""``analyze``: metrics, CSV exports and the paper's figures from the bags of one or more runs.

    analyze BAG [BAG ...] [--out DIR] [--csv FILE] [--label NAME ...] [--controller C ...]
            [--mode M ...] [--vmax V ...] [--t-max S] [--no-figures] [--check]

BAG is a rosbag2 directory (as ``record`` or ``ros2 bag record`` write it, in either storage:
MCAP or sqlite3, the default of ``ros2 bag record``) or a bare .mcap/.db3 file. Only
``/osc/state`` is required; ``/osc/dynamics`` gives the parameter rate, ``/joint_torques`` the
latency, ``/clock`` says the run was in lockstep, ``/osc/goal`` and ``/osc/goal_status`` the
goals. Put the options after the bags (or end a list option with ``--``). Exit codes: 0 ok,
1 a bag cannot be analysed, 2 bad command line, 3 (with --check) a sliding run missed a
fidelity target.

Verdicts: after the table, each sliding run's fidelity targets of the paper experiment
(``puma_osc.analysis.fidelity``: PASS, MISS or MISSING per target, with a PD run of eq. (13)
among the bags for the coordination targets), and a warning for a real-time run that the
machine disturbed (sim overruns, dropped time, watchdog trips in /sim/stats).

What is analysed: the run's metrics are those of the motion after the LAST goal the servo
accepted, i.e. the ticks from the first /osc/state record whose ``goal_seq`` equals its final
value to the end of the bag. Time t = 0 at that tick ("the goal's first tick"), from the message
stamps (the stamp of the joint state each tick used). Definitions of every metric:
``puma_osc.analysis.metrics``.

Goals, from the bag: every goal on ``/osc/goal`` (one entry per stamp: a goal re-sent with the
same stamp counts once) and every answer on ``/osc/goal_status``, matched by stamp. Each run's
``goals`` in metrics.json lists them in order: ``stamp_ns``, ``recorded`` (the goal message is
in the bag), ``answered``, ``accepted``, ``reason``, ``position`` / ``orientation`` (as sent,
xyzw), ``x_goal`` (the servo's), and for an accepted goal its own metrics
(``analysis.GOAL_METRIC_KEYS``, on its segment: from its first tick to the tick before the next
goal's). A bag without the goal topics lists the goals its ``goal_seq`` shows, with their
metrics and ``stamp_ns`` null.

Run metadata (controller, mode, V_max, label), first found wins:
1. the options ``--label``, ``--controller``, ``--mode``, ``--vmax``: one value per bag, or one
   value for every bag (not for ``--label``);
2. the run file of the bag, written by ``bringup``: ``BAG/run.json`` inside the bag directory,
   else ``BAG.run.json`` beside it (``bags/sliding.run.json`` for ``bags/sliding/``,
   ``x.run.json`` for ``x.mcap``), a JSON object ``{"controller": "sliding", "mode":
   "realtime", "vmax_mps": 0.381, "label": "sliding"}`` (every key optional; other keys,
   e.g. bringup's ``bag`` and ``arrived``, are ignored);
3. the data: the controller from the signals it recorded (``analysis.infer_controller``), the
   mode from the bag (``/clock`` recorded -> lockstep, else realtime), V_max from the desired
   speed while saturated (``analysis.desired_speed_when_saturated``; none for PD).
The label defaults to the controller (made unique with the bag name when two runs share it).
Each run's ``metadata_from`` in metrics.json says where each value came from.

Outputs, into ``--out DIR`` (default: the current directory; created if missing):

* ``metrics.json``: ``{"runs": [{...}, ...]}``, one object per bag in command-line order,
  with the keys of ``analysis.METRIC_KEYS`` (SI units in the names; null = not applicable
  or not measurable). The same table is printed, one column per run.
* the figures (``plots.FIGURES``) unless ``--no-figures``: trajectory, path_deviation,
  velocity_horizontal, velocity_vertical, nu, sliding_surface, u_hat, u_r, u_L, u_total, x2,
  torques (``.png``). Time plots start 0.05 s before the goal and end 0.5 s after the last
  run settled (or at the end of a run that never settled); ``--t-max S`` ends them at t = S.

``--csv FILE``: the servo signals, one row per /osc/state message of the bag (every tick,
also before the goal and holds), comma separated, one header line. Columns: ``t`` [s] (the
stamp minus the stamp of the goal's first tick: negative before the goal), then for each
operational axis i = 0..m-1 (m = 3 planar X, Z, theta; 6 spatial X, Y, Z, a, b, c):
``x_i, xdot_i, x_tilde_i, nu_i, nu_dot_i, nu_dot_used_i, s_i, phi_i, k_i, k_d_i, u_hat_i, u_r_i,
u_L_i, u_i, F_i`` (axis by axis: x_0, xdot_0, ..., F_0, x_1, ...; nu_dot is the derivative of nu,
nu_dot_used the nudot uhat used, filtered unless filter_on is none), then ``tau_0`` .. ``tau_5``
[N m] and ``dynamics_age`` [s]. Values are written exactly (shortest round-trip decimal),
NaN as ``nan``. With several bags, one file per bag: ``FILE`` with ``-<label>`` before its
suffix (``servo.csv`` -> ``servo-sliding.csv``, ``servo-pd.csv``).

Latency (``latency_p50_ms``, ``latency_p99_ms``): for each /joint_torques message, its bag log
time (when the recorder received it) minus its header stamp (the stamp of the joint state it
answers). In realtime both are on the ROS wall clock, so this is the joint state -> torque
delay seen by the recorder (it includes DDS delivery to the recorder). In lockstep a recorder
on sim time logs the sim clock, which stands still while the servo computes: the latency is
not a measurement of compute time, so it is reported as null for lockstep runs; with the
recorder on the system clock and sim-time stamps
the difference is meaningless and is reported as null (``latency_clock``: 'mismatched').
Otherwise ``latency_clock`` is 'system' or 'sim' as the recorder noted in the bag's metadata,
else 'unknown'.

Delay (``delay_p50_ms``, ``delay_p99_ms``, ``delay_max_ms``): the servo's own measurement,
from /osc/state's ``delay``: the joint state's age when the tick's torque was published, the
servo's queue and compute included (its clock, /clock in lockstep). ``delay_scaled_ticks``:
tracking ticks over the delay budget, run at a lowered bandwidth (``delay_scale_min`` the
lowest); ``delay_hold_ticks``, ``overspeed_hold_ticks``: ticks held for the delay and for
over-speed. ``sim_command_age_max_ms``, ``sim_commands_too_old``, ``sim_age_trips``: the sim's
side of the loop from /sim/stats (the oldest command applied, commands refused as too old,
brakes put on for an aged command). Definitions: ``puma_osc.analysis.metrics.delay_metrics``
and ``stall_metrics``; docs/servo-level.md, "Delay".
"""

import argparse
import csv
from dataclasses import dataclass
import json
from pathlib import Path
import re
import sys
from typing import List, Optional

import numpy as np
import yaml

from puma_osc.analysis import fidelity
from puma_osc.analysis import metrics as analysis
from puma_osc.core.errors import PumaOscError
from puma_osc.core.stamps import stamp_fields_to_ns
from puma_osc.ros import bag as rbag
from puma_osc.ros.osc_msgs import STATE_AXIS_FIELDS, decode_state
from puma_osc.ros.records import decode_record

EXIT_ERROR = 1
EXIT_MISSED = 3  # with --check: a sliding run missed a fidelity target
STATE_TOPIC = '/osc/state'
DYNAMICS_TOPIC = '/osc/dynamics'
TORQUE_TOPIC = '/joint_torques'
SIM_STATS_TOPIC = '/sim/stats'
CLOCK_TOPIC = '/clock'
GOAL_TOPIC = '/osc/goal'
GOAL_STATUS_TOPIC = '/osc/goal_status'
RUN_FILE = 'run.json'
CSV_AXIS_FIELDS = tuple(f for f in STATE_AXIS_FIELDS if f != 'x_goal')
N_JOINTS = 6


class AnalyzeError(PumaOscError):
    """A bag cannot be analysed, or the options do not fit the bags."""


# -- reading a bag ----------------------------------------------------------------------

def sim_stats_from_messages(messages):
    """/sim/stats records as {field: array} with 'stamp_ns', or None when there are none."""
    if not messages:
        return None
    rows = [decode_record(m.msg) for m in messages]
    out = {name: np.array([float(r[name][0]) for r in rows]) for name in rows[0] if
           name != 'stamp'}
    out['stamp_ns'] = np.array([stamp_fields_to_ns(r['stamp']) for r in rows], dtype=np.int64)
    return out


class LoadedBag:
    """What analyze reads from one bag: the servo series and the timing data."""

    def __init__(self, path: Path):
        self.path = path
        counts = rbag.topic_counts(path)
        if counts.get(STATE_TOPIC, 0) == 0:
            have = ', '.join(f'{t} ({n})' for t, n in counts.items()) or 'no messages at all'
            raise AnalyzeError(f'{path}: no {STATE_TOPIC} messages to analyse (the bag has '
                               f"{have}); record the servo's {STATE_TOPIC}")
        wanted = [t for t in (STATE_TOPIC, DYNAMICS_TOPIC, TORQUE_TOPIC, GOAL_TOPIC,
                              GOAL_STATUS_TOPIC, SIM_STATS_TOPIC) if counts.get(t)]
        topics = rbag.read_topics(path, wanted)
        records = []
        for message in topics[STATE_TOPIC]:
            try:
                records.append(decode_state(message.msg))
            except PumaOscError as err:
                raise AnalyzeError(f'{path}: a {STATE_TOPIC} message at log time '
                                   f'{message.log_time_ns} ns is not a servo record: {err}'
                                   ) from err
        self.series = analysis.series_from_records(records)
        self.dynamics_stamps_ns = np.array(
            [s for s in (m.stamp_ns for m in topics.get(DYNAMICS_TOPIC, [])) if s is not None],
            dtype=np.int64)
        torques = [m for m in topics.get(TORQUE_TOPIC, []) if m.stamp_ns is not None]
        self.latencies_ms = analysis.latency_ms([m.log_time_ns for m in torques],
                                                [m.stamp_ns for m in torques])
        self.has_goal_topic = GOAL_TOPIC in counts
        self.goals = goals_from_messages(topics.get(GOAL_TOPIC, []),
                                         topics.get(GOAL_STATUS_TOPIC, []))
        self.sim_stats = sim_stats_from_messages(topics.get(SIM_STATS_TOPIC, []))
        self.has_clock = counts.get(CLOCK_TOPIC, 0) > 0
        self.log_clock = _log_clock(path)
        self.run_file = _read_run_file(path)


def goals_from_messages(goal_messages, status_messages) -> List[dict]:
    """The goals of a bag (module doc), in order of their first appearance, from its /osc/goal
    BagMessages (PoseStamped) and its /osc/goal_status BagMessages (the servo's JSON answers).
    """
    goals = {}

    def entry(stamp_ns):
        return goals.setdefault(stamp_ns, {
            'stamp_ns': stamp_ns, 'recorded': False, 'answered': False, 'accepted': None,
            'reason': None, 'goal_seq': None, 'position': None, 'orientation': None,
            'x_goal': None})

    for m in goal_messages:
        g = entry(m.stamp_ns)
        if not g['recorded']:
            p, o = m.msg.pose.position, m.msg.pose.orientation
            g.update(recorded=True, position=[p.x, p.y, p.z], orientation=[o.x, o.y, o.z, o.w])
    for m in status_messages:
        try:
            answer = json.loads(m.msg.data)
            stamp_ns = int(answer['stamp_ns'])
        except (ValueError, KeyError, TypeError, AttributeError):
            continue  # not an answer of the servo
        g = entry(stamp_ns)
        g.update(answered=True, accepted=bool(answer.get('accepted')),
                 reason=answer.get('reason') or None, goal_seq=answer.get('goal_seq'),
                 x_goal=answer.get('goal'))
    return sorted(goals.values(), key=lambda g: g['stamp_ns'])


def goals_with_metrics(goals: List[dict], per_goal: List[dict]) -> List[dict]:
    """The bag's goals (identified by their stamps) with each accepted goal's metrics: the
    segments are taken in order, each by the first accepted goal of its goal_seq not yet
    matched (a restarted servo counts from 1 again, so a goal_seq can name two goals); a
    segment that no recorded answer names is listed with stamp_ns null."""
    left = list(per_goal)
    out = []
    for g in goals:
        metrics = None
        if g['accepted']:
            k = next((i for i, m in enumerate(left) if m['goal_seq'] == g['goal_seq']), None)
            metrics = None if k is None else left.pop(k)
        out.append({**g, 'metrics': metrics})
    for metrics in left:
        out.append({'stamp_ns': None, 'recorded': False, 'answered': False, 'accepted': True,
                    'reason': None, 'goal_seq': metrics['goal_seq'], 'position': None,
                    'orientation': None, 'x_goal': metrics['goal_m'], 'metrics': metrics})
    return out


def _log_clock(path: Path) -> str:
    """'sim' or 'system' as ``record`` notes in metadata.yaml (custom_data.log_time)."""
    meta = path / 'metadata.yaml' if path.is_dir() else None
    if meta is None or not meta.is_file():
        return 'unknown'
    try:
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        text = str((info.get('custom_data') or {}).get('log_time', ''))
    except (yaml.YAMLError, KeyError, TypeError, AttributeError):
        return 'unknown'
    if 'use_sim_time' in text or '/clock' in text:
        return 'sim'
    if 'system' in text:
        return 'system'
    return 'unknown'


def run_file_paths(path: Path) -> List[Path]:
    """Where a bag's run file is looked for, in this order: ``BAG/run.json`` in a bag
    directory, then ``BAG.run.json`` beside it (``bags/sliding.run.json`` for
    ``bags/sliding/``; ``x.run.json`` for a storage file ``x.mcap``)."""
    beside = path.parent / f'{path.stem if path.is_file() else path.name}.run.json'
    return ([path / RUN_FILE] if path.is_dir() else []) + [beside]


def _read_run_file(path: Path) -> dict:
    f = next((c for c in run_file_paths(path) if c.is_file()), None)
    if f is None:
        return {}
    try:
        data = json.loads(f.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise AnalyzeError(f'{f}: not a JSON object: {err}') from err
    if not isinstance(data, dict):
        raise AnalyzeError(f'{f}: expected a JSON object like {{"controller": "sliding", '
                           f'"mode": "realtime", "vmax_mps": 0.381}}, got {type(data).__name__}')
    return data


# -- metadata ---------------------------------------------------------------------------

def _per_bag(name: str, values: Optional[list], n: int, allow_one: bool = True) -> list:
    if values is None:
        return [None] * n
    if len(values) == n:
        return list(values)
    if allow_one and len(values) == 1:
        return list(values) * n
    raise AnalyzeError(f'--{name}: expected {"1 or " if allow_one else ""}{n} values (one per '
                       f'bag), got {len(values)}')


@dataclass
class RunMeta:
    """Who ran, how: controller, clock mode, V_max [m/s], the label given (or None), and where
    each came from (``source``: key -> 'option' | 'run.json' | 'data' | None)."""

    controller: Optional[str]
    mode: Optional[str]
    vmax_mps: Optional[float]
    label: Optional[str]
    source: dict


def resolve_metadata(loaded: LoadedBag, controller, mode, vmax, label) -> RunMeta:
    """The RunMeta of one bag: the option if given, else run.json, else the data (module doc).

    V_max is not estimated here: ``analysis.run_metrics`` does it when it is None.
    """
    run = loaded.run_file
    source = {}

    def pick(key, option, infer):
        if option is not None:
            source[key] = 'option'
            return option
        if run.get(key) is not None:
            source[key] = RUN_FILE
            return run[key]
        value = infer()
        source[key] = 'data' if value is not None else None
        return value

    controller = pick('controller', controller, lambda: analysis.infer_controller(loaded.series))
    mode = pick('mode', mode, lambda: 'lockstep' if loaded.has_clock else 'realtime')
    vmax = pick('vmax_mps', vmax, lambda: None)
    if vmax is not None:
        try:
            vmax = float(vmax)
        except (TypeError, ValueError):
            raise AnalyzeError(f'{loaded.path}: vmax_mps must be a number [m/s], got '
                               f'{vmax!r}') from None
    return RunMeta(controller, mode, vmax, label if label is not None else run.get('label'),
                   source)


def run_labels(metas: List[RunMeta], paths: List[Path]) -> List[str]:
    """One distinct label per run: the given one, else the controller, else the bag name;
    two runs labelled by the same controller get their bag names appended."""
    names = [m.label or m.controller or p.name for m, p in zip(metas, paths, strict=True)]
    names = [f'{name}-{p.name}' if m.label is None and names.count(name) > 1 else name
             for name, m, p in zip(names, metas, paths, strict=True)]
    return unique_labels(names)


def unique_labels(labels: List[str]) -> List[str]:
    """Make repeated labels unique by appending -2, -3, ... to the later ones."""
    seen, out = {}, []
    for label in labels:
        n = seen.get(label, 0) + 1
        seen[label] = n
        out.append(label if n == 1 else f'{label}-{n}')
    return out


# -- outputs ----------------------------------------------------------------------------

def csv_columns(m: int) -> List[str]:
    """The header of the CSV export for m operational axes (see the module doc)."""
    cols = ['t']
    for i in range(m):  # axis by axis: x_0, xdot_0, ..., F_0, x_1, ...
        cols += [f'{name}_{i}' for name in CSV_AXIS_FIELDS]
    cols += [f'tau_{j}' for j in range(N_JOINTS)] + ['dynamics_age']
    return cols


def write_csv(path: Path, series: analysis.ServoSeries) -> int:
    """Write the CSV export of one run; returns the number of rows."""
    m = series.m
    k0 = analysis.goal_segment(series.column('goal_seq'))
    t = analysis.relative_time(series.stamp_ns, series.stamp_ns[k0])
    blocks = [t[:, None]] + [series.fields[name][:, i:i + 1] for i in range(m)
                             for name in CSV_AXIS_FIELDS] + \
        [series.fields['tau'], series.fields['dynamics_age']]
    table = np.hstack(blocks)
    if table.shape[1] != len(csv_columns(m)):
        raise AnalyzeError(f'/osc/state field sizes do not fit m = {m}: {table.shape[1]} '
                           f'columns for the {len(csv_columns(m))} of the CSV')
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as f:
        w = csv.writer(f, lineterminator='\n')
        w.writerow(csv_columns(m))
        for row in table:
            w.writerow([repr(float(v)) for v in row])
    return len(table)


def csv_path_for(base: Path, label: str, several: bool) -> Path:
    """``base`` for one bag; ``base`` with ``-<label>`` before its suffix for several."""
    if not several:
        return base
    safe = re.sub(r'[^A-Za-z0-9_.-]+', '_', label)
    suffix = base.suffix or '.csv'
    return base.with_name(f'{base.stem}-{safe}{suffix}')


def _fmt(value) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        if value == 0.0:
            return '0'
        return f'{value:.4g}' if 1e-3 <= abs(value) < 1e5 else f'{value:.3e}'
    if isinstance(value, list):
        return '[' + ' '.join(_fmt(v) for v in value) + ']'
    if isinstance(value, dict):
        return ','.join(f'{k}:{v}' for k, v in value.items() if v)
    return str(value)


def metrics_table(runs: List[dict]) -> str:
    """The metrics as a text table: one row per metric, one column per run."""
    keys = [k for k in analysis.METRIC_KEYS if k not in ('label', 'bag', 'metadata_from')]
    head = ['metric'] + [r['label'] for r in runs]
    rows = [[k] + [_fmt(r.get(k)) for r in runs] for k in keys]
    widths = [max(len(row[i]) for row in [head] + rows) for i in range(len(head))]
    line = '  '.join(h.ljust(w) for h, w in zip(head, widths, strict=True))
    out = [line, '-' * len(line)]
    out += ['  '.join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in rows]
    return '\n'.join(out)


FIGURE_TAIL_S = 0.5
"""[s] how long after the last run settled the time plots go on (by default)."""


def default_t_max(runs: List[dict]) -> float:
    """End of the figures' time axis [s]: FIGURE_TAIL_S after the latest settling time of the
    runs (a run that never settled counts with its whole duration), at most the longest run."""
    ends = [r['settle_time_s'] if r['settle_time_s'] is not None else r['duration_s']
            for r in runs]
    return min(max(r['duration_s'] for r in runs), max(ends) + FIGURE_TAIL_S)


def curves_for(series: analysis.ServoSeries, metrics: dict):
    """The plots.RunCurves of one run."""
    from puma_osc.analysis import plots
    k0 = analysis.goal_segment(series.column('goal_seq'))
    t = analysis.relative_time(series.stamp_ns, series.stamp_ns[k0])
    return plots.RunCurves(label=metrics['label'], controller=metrics['controller'], t=t,
                           fields=series.fields, start=np.array(metrics['start_m'], float),
                           goal=np.array(metrics['goal_m'], float), vmax=metrics['vmax_mps'],
                           boundary_layer_entry_s=metrics['boundary_layer_entry_s'])


# -- main -------------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='analyze', description=__doc__.split('\n')[0].split(': ', 1)[1].capitalize(),
        epilog='Formats of metrics.json, the CSV and run.json: python -m pydoc '
               'puma_osc.analysis.analyze', formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 directory or .mcap/.db3 file')
    p.add_argument('--out', default='.', metavar='DIR',
                   help='where metrics.json and the figures go (default: current directory)')
    p.add_argument('--csv', metavar='FILE', help='export the servo signals (one row per tick); '
                   'with several bags FILE-<label>.csv each')
    p.add_argument('--label', nargs='+', metavar='NAME', help='one name per bag')
    p.add_argument('--controller', nargs='+', metavar='C',
                   help='controller of each bag (sliding, sliding_sgn, pd, velocity_pd)')
    p.add_argument('--mode', nargs='+', metavar='M', help='clock mode of each bag '
                   '(realtime, lockstep)')
    p.add_argument('--vmax', nargs='+', type=float, metavar='V', help='V_max of each bag [m/s]')
    p.add_argument('--window', type=float, metavar='S',
                   help='analyse only the ticks up to S seconds (stamp time) after the goal: '
                        'metrics, CSV and figures (bringup sets it from the experiment)')
    p.add_argument('--t-max', type=float, metavar='S', help='end of the time axis of the '
                   'figures [s after the goal]')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    p.add_argument('--check', action='store_true',
                   help=f'exit {EXIT_MISSED} when a sliding run misses a fidelity target '
                        '(without it the verdicts are printed and the exit code is 0)')
    return p


def analyze(opts) -> int:
    paths = [Path(b) for b in opts.bags]
    n = len(paths)
    labels = _per_bag('label', opts.label, n, allow_one=(n == 1))
    controllers = _per_bag('controller', opts.controller, n)
    modes = _per_bag('mode', opts.mode, n)
    vmaxes = _per_bag('vmax', opts.vmax, n)

    loaded = [LoadedBag(path) for path in paths]
    if opts.window is not None:
        if not opts.window > 0:
            print('analyze: error: --window must be > 0 [s]', file=sys.stderr)
            return 2
        for bag in loaded:
            bag.series = analysis.window(bag.series, opts.window)
            end = int(bag.series.stamp_ns[-1])
            bag.dynamics_stamps_ns = bag.dynamics_stamps_ns[bag.dynamics_stamps_ns <= end]
    metas = [resolve_metadata(*args) for args in
             zip(loaded, controllers, modes, vmaxes, labels, strict=True)]
    runs = []
    for bag, meta, name in zip(loaded, metas, run_labels(metas, paths), strict=True):
        final_seq = int(round(float(bag.series.column('goal_seq')[-1])))
        answered = any(g['accepted'] and g['goal_seq'] == final_seq for g in bag.goals)
        metrics = analysis.run_metrics(
            bag.series, controller=meta.controller, mode=meta.mode, vmax_mps=meta.vmax_mps,
            dynamics_stamps_ns=bag.dynamics_stamps_ns, latencies_ms=bag.latencies_ms,
            latency_clock=bag.log_clock, label=name, bag=str(bag.path),
            metadata_from=meta.source, goal_answer_in_bag=answered, sim_stats=bag.sim_stats)
        if meta.source.get('vmax_mps') is None and metrics['vmax_mps'] is not None:
            metrics['metadata_from']['vmax_mps'] = 'data'
        if bag.latencies_ms.size and metrics['latency_p50_ms'] is None:
            metrics['latency_clock'] = 'mismatched'
        if metrics['mode'] == 'lockstep' or metrics['latency_clock'] == 'sim':
            # the sim clock stands still while the graph computes: no latency to measure
            metrics['latency_p50_ms'] = metrics['latency_p99_ms'] = None
        per_goal = analysis.goal_metrics(bag.series, controller=metrics['controller'],
                                         vmax_mps=metrics['vmax_mps'])
        metrics['goals'] = goals_with_metrics(bag.goals, per_goal)
        runs.append(metrics)
        if metrics['goal_seq'] == 0:
            print(f'analyze: {bag.path}: no goal was accepted; the whole bag is analysed as a '
                  'hold', file=sys.stderr)
        elif not metrics['goal_start_in_bag']:
            print(f'analyze: warning: {bag.path}: neither a tick before goal '
                  f'{metrics["goal_seq"]} nor its acceptance on {GOAL_STATUS_TOPIC} is in the '
                  'bag (the recording began after the goal was accepted), so start, path and '
                  'times count from the first recorded tick', file=sys.stderr)
        missing = [g['stamp_ns'] for g in bag.goals if g['answered'] and not g['recorded']]
        if missing and bag.has_goal_topic:
            print(f'analyze: warning: {bag.path}: the servo answered goals that are not in the '
                  f'bag on {GOAL_TOPIC} (stamps {missing} ns)', file=sys.stderr)

    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    print(metrics_table(runs))
    verdicts, met = fidelity.run_report(runs)
    for line in verdicts:
        print(line)
    metrics_file = out / 'metrics.json'
    metrics_file.write_text(json.dumps({'runs': runs}, indent=2) + '\n')
    print(f'analyze: wrote {metrics_file}')

    if opts.csv:
        for bag, metrics in zip(loaded, runs, strict=True):
            path = csv_path_for(Path(opts.csv), metrics['label'], n > 1)
            rows = write_csv(path, bag.series)
            print(f'analyze: wrote {path} ({rows} ticks)')

    if not opts.no_figures:
        from puma_osc.analysis import plots
        from puma_osc.core import robot
        if len({b.series.m for b in loaded}) > 1:
            raise AnalyzeError('planar and spatial runs cannot share the figures: analyse them '
                               'separately or use --no-figures')
        curves = [curves_for(b.series, r) for b, r in zip(loaded, runs, strict=True)]
        t_max = opts.t_max if opts.t_max is not None else default_t_max(runs)
        written, skipped = plots.draw_figures(curves, out, t_max=t_max, tau_max=robot.TAU_MAX)
        print(f'analyze: wrote {len(written)} figures into {out}: '
              f'{" ".join(p.name for p in written)}')
        for name, why in skipped.items():
            print(f'analyze: skipped {name}: {why}')
    return EXIT_MISSED if opts.check and not met else 0


def main(argv=None) -> int:
    """Run analyze on ``argv`` (default: sys.argv[1:]); returns the exit code (0 ok, 1 a bag
    cannot be analysed). A bad command line exits 2 through argparse."""
    opts = _parser().parse_args(argv)
    try:
        return analyze(opts)
    except (PumaOscError, OSError) as err:
        print(f'analyze: error: {err}', file=sys.stderr)
        return EXIT_ERROR


if __name__ == '__main__':
    sys.exit(main())

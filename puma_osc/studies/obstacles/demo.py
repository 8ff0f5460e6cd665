"""``make demo-obstacle``: the obstacle experiments over ROS 2, their metrics and figures.

    python -m puma_osc.studies.obstacles.demo [--out results/obstacle] [--analyse-only]
                                           [--no-study] [--only EXPERIMENT ...]

Runs (``RUNS``), each through ``bringup`` (its own graph of processes, complete bags):

* obstacle_offset: the paper's move with a 5 cm sphere on the line, offset 2 cm;
* obstacle_forearm: the same sphere near the forearm's root (the elbow), not the tool's path;
* obstacle_spatial: all six joints free, the sphere exactly on the line;
* obstacle_crossing: the sphere crossing the path at 0.1 m/s, moved over /osc/obstacles at 50 Hz;

each with the sliding law and velocity PD in lockstep, and the sliding law in real time.
Then, from the bags (``puma_osc.studies.obstacles.metrics``: the clearance is the sim's
/sim/clearance, PyBullet's closest points), OUT/metrics.json (``{"runs": [...]}``, the keys of
``OBSTACLE_METRIC_KEYS``), OUT/table.md (the README's table), one figure per experiment
(``obstacle_plots.experiment_figure``: OUT/<experiment>.png) and, unless --no-study, the
study of which placements stall (``obstacle_study``: OUT/stall_map.json and .png). The bags and
logs stay under OUT/runs/ (not committed). Real-time numbers vary with the machine's load.
"""

import argparse
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pinocchio as pin
import yaml

from puma_osc.analysis import metrics as analysis
from puma_osc.control import obstacles as avoidance
from puma_osc.control.servo_config import SERVO_PARAMETERS
from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.core.obstacle_set import ObstacleSet
from puma_osc.core.params import defaults
from puma_osc.ros.paths import config_path, executable
from puma_osc.studies.obstacles.metrics import obstacle_metrics

EXPERIMENTS = ('obstacle_offset', 'obstacle_forearm', 'obstacle_spatial', 'obstacle_crossing')
RUNS = tuple((e, mode, ctrl) for e in EXPERIMENTS
             for mode, ctrl in (('lockstep', ('sliding', 'velocity_pd')),
                                ('realtime', ('sliding',))))
TITLES = {
    'obstacle_offset': 'The paper move, a 5 cm sphere on the line offset 2 cm (planar)',
    'obstacle_forearm': "The paper move, a 5 cm sphere near the forearm's root, not the tool "
                        '(planar)',
    'obstacle_spatial': 'The paper move, all joints free, a 5 cm sphere exactly on the line '
                        '(spatial)',
    'obstacle_crossing': 'The paper move, a 5 cm sphere crossing the path at 0.1 m/s '
                         '(planar, moved at 50 Hz)',
}
TOPICS = ('/osc/state', '/sim/clearance', '/osc/goal_status', '/osc/obstacles',
          '/joint_states', '/sim/stats')


def run_dir(out: Path, experiment: str, mode: str) -> Path:
    return out / 'runs' / f'{experiment}-{mode}'


def run_experiments(out: Path, runs, say=print) -> list:
    """bringup for each (experiment, mode, controllers); returns the failures."""
    failed = []
    for experiment, mode, controllers in runs:
        say(f'obstacle_demo: {experiment}, {mode}, {" ".join(controllers)}')
        argv = [*executable('bringup'), '--experiment', experiment, '--mode', mode,
                '--controllers', *controllers, '--out', str(run_dir(out, experiment, mode)),
                '--no-analyze']
        code = subprocess.call(argv)
        if code not in (0, 1):  # 1: a run did not arrive (a stall): analysed all the same
            failed.append(f'{experiment} {mode}: bringup exited {code}')
    return failed


# -- reading one run -------------------------------------------------------------------------


def _load(bag_path: str) -> dict:
    from puma_osc.analysis.analyze import sim_stats_from_messages
    from puma_osc.ros import bag as rbag
    from puma_osc.ros.markers import markers_from_msg
    from puma_osc.ros.osc_msgs import decode_clearance, decode_state
    counts = rbag.topic_counts(bag_path)
    topics = rbag.read_topics(bag_path, [t for t in TOPICS if counts.get(t)])
    series = analysis.series_from_records([decode_state(m.msg) for m in topics['/osc/state']])
    clearance = [decode_clearance(m.msg) for m in topics.get('/sim/clearance', [])]
    events = []
    for m in topics.get('/osc/goal_status', []):
        answer = json.loads(m.msg.data)
        if answer.get('event'):
            events.append((int(m.log_time_ns), answer['event'], answer.get('detail', '')))
    obstacle_msgs = [markers_from_msg(m.msg) for m in topics.get('/osc/obstacles', [])]
    states = [(int(m.stamp_ns), np.array(m.msg.position, dtype=float))
              for m in topics.get('/joint_states', [])]
    return {'series': series, 'clearance': clearance, 'events': events,
            'obstacles': obstacle_msgs, 'states': states,
            'sim_stats': sim_stats_from_messages(topics.get('/sim/stats', []))}


def _stall_events(loaded: dict) -> list:
    """Stall events as (stamp [ns], name, detail): the servo's record is the clock; an event's
    log time is the recorder's (sim time in lockstep, the ROS clock in real time)."""
    return loaded['events']


def _capsules_at(q) -> list:
    model = build_model()
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    out = []
    for c in avoidance.CAPSULES.values():
        M = data.oMi[c.joint]
        out.append((M.act(np.array(c.a)), M.act(np.array(c.b)), c.radius))
    for a, b, r in (robot.BASE_SHAPE,):
        out.append((np.array(a, float), np.array(b, float), r))
    return out


def analyse_run(record: dict, experiment: str, exp: dict, servo_values: dict):
    """(metrics, ObstacleRun, drawn obstacles) of one bringup run record."""
    from puma_osc.studies.obstacles.plots import DrawnObstacle, ObstacleRun
    loaded = _load(record['bag'])
    series = loaded['series']
    until = record.get('recorded_until_ns')
    if until is not None:  # what every run of the same inputs records (lockstep: deterministic)
        series = analysis.up_to(series, until)
    rho_0 = float(servo_values['obstacle_rho_0'])
    window = float(exp.get('analysis_window_s', 6.0))
    c_stamps = [int(c['stamp_ns']) for c in loaded['clearance']]
    c_min = [float(c['min_distance'][0]) for c in loaded['clearance']]
    label = f'{record["controller"]} {record["mode"]}'
    metrics = obstacle_metrics(series, c_stamps, c_min, _stall_events(loaded), rho_0=rho_0,
                               window_s=window, tolerance_m=float(exp.get('tolerance_m', 1e-3)),
                               label=label, experiment=experiment,
                               controller=record['controller'], mode=record['mode'])
    # what the machine did during the window (real time): the sim's /sim/stats and the holds
    k0 = analysis.goal_segment(series.column('goal_seq'))
    t0 = int(series.stamp_ns[k0])
    t1 = t0 + int(round(window * 1e9))
    metrics.update(analysis.stall_metrics(loaded['sim_stats'], t0, t1))
    metrics['hold_ticks'] = analysis.holds_in_move(series, t1)
    metrics['bag'] = record['bag']
    metrics['run_status'] = record['status']
    metrics['messages_complete'] = record['messages_complete']
    t = analysis.relative_time(series.stamp_ns, series.stamp_ns[k0])
    keep = (t >= -0.05) & (t <= window)
    m = series.m
    x = series.fields['x']
    plane_y = exp['goals'][0]['xyz'][1]
    pos3 = np.column_stack([x[:, 0], np.full(len(x), plane_y), x[:, 1]]) if m == 3 else \
        x[:, :3]
    pos = analysis.position_axes(m)
    speed = np.linalg.norm(series.fields['xdot'][:, pos], axis=1)
    frac = np.max(np.abs(series.fields['tau']) / robot.TAU_MAX, axis=1)
    tc = analysis.relative_time(np.array(c_stamps, dtype=np.int64), series.stamp_ns[k0]) \
        if c_stamps else np.zeros(0)
    dc = np.array(c_min)
    ck = (tc >= -0.05) & (tc <= window)
    capsules, t_min = [], None
    if ck.any():
        i = int(np.argmin(np.where(ck, dc, np.inf)))
        t_min = float(tc[i])
        stamp = c_stamps[i]
        q = min(loaded['states'], key=lambda s: abs(s[0] - stamp))[1]
        capsules = _capsules_at(q)
    stall_t = None
    if 'stall' in series.fields:
        stalled = np.flatnonzero((series.fields['stall'][:, 0] > 0) & keep)
        stall_t = float(t[stalled[0]]) if stalled.size else None
    run = ObstacleRun(label, record['controller'], record['mode'], t[keep], pos3[keep],
                      speed[keep], frac[keep], tc[ck], dc[ck], capsules, t_min, stall_t)
    drawn = []
    msgs = loaded['obstacles']
    if msgs:
        world = ObstacleSet()
        world.receive(msgs[0], 0)
        for o in world.ordered():
            if o.kind != 'sphere':
                continue
            path = np.array([d.position for msg in msgs for d in msg
                             if d.key == o.key]) if len(msgs) > 1 else None
            drawn.append(DrawnObstacle(o.center, o.size[0], path))
    return metrics, run, drawn


# -- the report -------------------------------------------------------------------------------


def _fmt(v, digits=3):
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    return f'{v:.{digits}g}' if isinstance(v, float) else str(v)


def _machine(r: dict) -> str:
    """The sim's overruns, largest lag and watchdog trips and the servo's holds in the window
    (lockstep: sim time, no lag to report)."""
    if r.get('mode') == 'lockstep':
        return '-'
    if r.get('sim_overruns') is None:
        return f'no /sim/stats / - / - / {r.get("hold_ticks", "-")}'
    return (f'{r["sim_overruns"]} / {r["sim_max_lag_ms"]:.1f} / {r["watchdog_trips"]} / '
            f'{r["hold_ticks"]}')


def table(rows: list) -> str:
    """The metrics as a Markdown table (one row per run)."""
    head = ('experiment', 'run', 'min clearance [mm]', 'clearance / rho_0', 'contact',
            'arrived', 'final error [mm]', 'duration [s]', 'path [m]', 'peak torque [% of max]',
            'saturation', 'stalled', 'machine: overruns / largest lag [ms] / watchdog / holds')
    out = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in rows:
        cells = (r['experiment'].replace('obstacle_', ''), r['label'],
                 _fmt(None if r['min_clearance_m'] is None else r['min_clearance_m'] * 1e3),
                 _fmt(r['min_clearance_over_rho_0'], 2), _fmt(r['contact']),
                 _fmt(r['arrived']),
                 _fmt(None if r['final_error_m'] is None else r['final_error_m'] * 1e3),
                 _fmt(r['duration_s']), _fmt(r['path_length_m']),
                 _fmt(100 * r['peak_torque_fraction'], 3),
                 _fmt(r['saturation_fraction'], 2), _fmt(r['stalled']), _machine(r))
        out.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(out) + '\n'


def analyse(out: Path, runs, say=print) -> list:
    from puma_osc.studies.obstacles.plots import experiment_figure
    values = defaults(SERVO_PARAMETERS)
    rows = []
    by_experiment = {}
    for experiment, mode, _ in runs:
        summary_path = run_dir(out, experiment, mode) / 'runs.json'
        if not summary_path.exists():
            say(f'obstacle_demo: {summary_path} missing: run the experiments first')
            continue
        exp = yaml.safe_load(config_path('experiments', f'{experiment}.yaml').read_text())
        servo_values = {**values, **(exp.get('servo') or {})}
        for record in json.loads(summary_path.read_text())['runs']:
            if not (Path(record['bag']) / 'metadata.yaml').exists():
                say(f'obstacle_demo: {record["bag"]}: no bag ({record["error"]})')
                continue
            metrics, run, drawn = analyse_run(record, experiment, exp, servo_values)
            rows.append(metrics)
            e = by_experiment.setdefault(experiment, {'exp': exp, 'runs': [], 'drawn': drawn,
                                                      'rho_0': metrics['rho_0_m']})
            e['runs'].append(run)
    order = {e: i for i, e in enumerate(EXPERIMENTS)}
    rank = {('sliding', 'lockstep'): 0, ('velocity_pd', 'lockstep'): 1,
            ('sliding', 'realtime'): 2}
    rows.sort(key=lambda r: (order.get(r['experiment'], 99),
                             rank.get((r['controller'], r['mode']), 9)))
    (out / 'metrics.json').write_text(json.dumps({'runs': rows}, indent=1) + '\n')
    (out / 'table.md').write_text(table(rows))
    say(table(rows))
    osm_x0 = None
    for experiment, e in by_experiment.items():
        exp = e['exp']
        goal = exp['goals'][0]['xyz']
        if osm_x0 is None:
            from puma_osc.core.opspace import OperationalSpaceModel
            osm_x0 = OperationalSpaceModel(build_model(), 'planar').forward(
                np.radians(exp['sim']['initial_pose_deg']))
        e['runs'].sort(key=lambda r: rank.get((r.controller, r.mode), 9))
        t_max = max(float(r.t[-1]) for r in e['runs'])
        path = experiment_figure(out / f'{experiment}.png', TITLES.get(experiment, experiment),
                                 e['runs'], e['drawn'], e['rho_0'], goal[1],
                                 (osm_x0[0], osm_x0[1]), (goal[0], goal[2]), t_max,
                                 float(values['v_max']))
        say(f'obstacle_demo: wrote {path}')
    return rows


def study(out: Path, quick: bool, say=print, run: bool = True):
    from puma_osc.studies.obstacles import stall as obstacle_study
    from puma_osc.studies.obstacles.plots import stall_map_figure
    result = obstacle_study.run_study(out, quick, say) if run else \
        json.loads((out / 'stall_map.json').read_text())
    middle = result['line_middle_m']
    x0 = (middle[0], middle[2] + obstacle_study.PAPER_MOVE / 2)
    goal = (middle[0], middle[2] - obstacle_study.PAPER_MOVE / 2)
    rho_0 = float(defaults(SERVO_PARAMETERS)['obstacle_rho_0'])
    path = stall_map_figure(out / 'stall_map.png', result['placements'],
                            result['sphere_radius_m'], (middle[0], middle[2]), x0, goal, rho_0)
    say(f'obstacle_demo: wrote {path}')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='obstacle_demo', description=__doc__.split('\n')[0])
    ap.add_argument('--out', default='results/obstacle')
    ap.add_argument('--analyse-only', action='store_true', help='use the runs already in OUT')
    ap.add_argument('--no-study', action='store_true', help='skip the stall study')
    ap.add_argument('--quick-study', action='store_true', help='four placements only')
    ap.add_argument('--only', nargs='+', choices=EXPERIMENTS, help='these experiments only')
    ns = ap.parse_args(argv)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [r for r in RUNS if not ns.only or r[0] in ns.only]
    failed = [] if ns.analyse_only else run_experiments(out, runs)
    analyse(out, runs)
    if not ns.no_study:
        study(out, ns.quick_study)
    for f in failed:
        print(f'obstacle_demo: FAILED: {f}', file=sys.stderr)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())

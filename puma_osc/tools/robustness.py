"""``python -m puma_osc.tools.robustness``: the robustness study of issue 6, end to end.

    python -m puma_osc.tools.robustness [--out results/robustness] [--scenarios NAME ...]
        [--controllers C ...] [--domain-id N] [--reuse] [--no-table1] [--safety F]

For every scenario of config/scenarios (``SCENARIOS``: the exact model, unknown payloads of
0.5 to 2.5 kg, link masses 20 % low and high, rotor inertia missing, unmodelled friction, the
dynamics at 10, 25, 50 (= the exact-model run) and 100 Hz, and all errors at once):

1. computes the bounds of eqs. (24)-(26) and the sliding gains they ask for
   (``puma_osc.tools.bounds.evaluate``) and writes the scenario, with those gains as the
   ``servo_by_controller`` overrides of sliding and sliding_sgn, to OUT/bags/NAME/scenario.yaml
   (the scenario file's own generated block must hold the same gains: a stale one is reported);
2. runs ``bringup --experiment paper --mode lockstep --controllers sliding velocity_pd pd
   sliding_sgn`` on it (one bringup per scenario, every controller in it), bags in
   OUT/bags/NAME/bags/;
3. runs sliding once more with the servo's own Table 1 gains (``TABLE1_VARIANT``, label
   sliding_table1; skipped with --no-table1): the same law inside the bounds where Table 1's
   values exceed the model error, outside them where they do not;
4. analyses each bag (``puma_osc.core.analysis.run_metrics``) and adds the robustness metrics of
   ``robustness_metrics``.

Then it writes OUT/robustness.md (the table: a row per scenario and controller, and the issue's
targets checked one by one), OUT/robustness.json (every metric, the bounds and gains of each
scenario) and the figures (``puma_osc.robustness_plots``). ``--reuse`` skips the runs whose bags
exist already (to redraw). DDS stays on loopback; --domain-id (default: random in 1..100) is
passed to every bringup. Lockstep: each run is a deterministic function of the tick at which
the goal arrives (which the wall clock decides: its phase against the parameter period can
change PD's numbers by a few %); the wall time is not deterministic. A controller whose bringup
run FAILED (a node that did not come up, a lost message) or left no bag is run once more.
"""

import argparse
import datetime
import json
import os
from pathlib import Path
import random
import subprocess
import sys
import time

import numpy as np
import yaml

from puma_osc.core import analysis
from puma_osc.core import bounds as B
from puma_osc.core.status import Status
from puma_osc.paths import executable
from puma_osc.tools import bounds as bounds_tool

SCENARIOS = ('nominal', 'payload_0.5kg', 'payload_1kg', 'payload_2kg', 'payload_2.5kg',
             'mass_low', 'mass_high', 'no_rotor_inertia', 'friction', 'rate_10hz',
             'rate_25hz', 'rate_100hz', 'all_errors')
CONTROLLERS = ('sliding', 'velocity_pd', 'pd', 'sliding_sgn')
TABLE1_VARIANT = 'sliding_table1'
"""The extra run of every scenario: sliding with the servo's Table 1 gains (config/servo.yaml),
i.e. without the bounds tool - inside the bounds where they exceed the model error, outside them
where they do not."""
EXPERIMENT = 'paper'
LAMBDA = 35.0  # [1/s] the servo's lambda (config/servo.yaml); read from the params when there
TV_WINDOW_S = 2.0
"""[s] the torque total variation is taken over t in [0, TV_WINDOW_S] (the same window for every
run: the bags' lengths differ)."""
SURFACE_PANELS = ('nominal', 'payload_0.5kg', 'payload_2kg', 'mass_low', 'friction', 'rate_10hz')
"""Scenarios whose s_Z and phi_Z are drawn (sliding_surface_layer.png)."""
STALL_SPEED_MPS = 1e-3
"""[m/s] below this the task point counts as standing still (stall detection)."""
STALL_DISTANCE_M = 10e-3
"""[m] standing still farther than this from the goal is a stall (ten times the 1 mm
tolerance: the static offsets of a few mm that a constant model error leaves are not)."""

VACUOUS_BOUND_M = 0.30
"""[m] a boundary-layer bound phi/lambda beyond the length of the move guarantees nothing."""

# The issue's targets (item 5).
TARGET_MASS_DEVIATION_M = 3e-3
TARGET_MASS_FINAL_M = 2e-3
TARGET_PAYLOAD_DEVIATION_M = 10e-3
TARGET_FRICTION_ARRIVAL_S = 2.0
TARGET_TV_RATIO = 10.0
TARGET_PD_RATIO = 10.0


# -- metrics --------------------------------------------------------------------------------

def _window_tv(t, tau, t0=0.0, t1=TV_WINDOW_S):
    sel = (t >= t0) & (t <= t1)
    return analysis.torque_total_variation_rate(t[sel], tau[sel])


_START = []


def robustness_start() -> np.ndarray:
    """``nominal_start``, computed once."""
    if not _START:
        _START.append(nominal_start())
    return _START[0]


def nominal_start() -> np.ndarray:
    """x = (X [m], Z [m], theta [rad]) of the experiment's start pose (Q_PAPER_START)."""
    from puma_osc.core import robot
    from puma_osc.core.model import build_model
    from puma_osc.core.opspace import OperationalSpaceModel
    return OperationalSpaceModel(build_model(), 'planar').forward(robot.Q_PAPER_START)


def robustness_metrics(series: analysis.ServoSeries, lam: float, start=None) -> dict:
    """The study's metrics of one run, beyond ``analysis.run_metrics`` (goal segment, t = 0 at
    its first tick):

    * torque_tv_window_nm_per_s: ``analysis.torque_total_variation_rate`` over t in
      [0, TV_WINDOW_S] (every joint);
    * final_x_tilde: x - x_goal at the last tick (X [m], Z [m], theta [rad]);
    * start_offset_m: |x - start| [m] over the position axes at the goal's first tick, start
      = ``start`` (default: ``nominal_start``): how far the arm drifted while the servo held
      the start pose before the goal; start_theta_offset_rad: the same for the orientation;
    * layer_bound_m: |(phi_X, phi_Z)| / lambda at the last tracking tick: the position error
      the boundary layer guarantees at rest (s = lambda x~ there), None without a layer;
      within_layer_bound: |x~_i| <= phi_i / lambda on both position axes at the last tick;
    * stall_s: after the motion began, the longest time the task point stood still (speed <
      STALL_SPEED_MPS) farther than STALL_DISTANCE_M from the goal [s] (0: no stall).
    """
    k0 = analysis.goal_segment(series.column('goal_seq'))
    t = analysis.relative_time(series.stamp_ns[k0:], series.stamp_ns[k0])
    f = {n: v[k0:] for n, v in series.fields.items()}
    pos = analysis.position_axes(series.m)
    err = np.linalg.norm(f['x'][:, pos] - f['x_goal'][:, pos], axis=1)
    speed = np.linalg.norm(f['xdot'][:, pos], axis=1)
    tracking = f['status'][:, 0] == Status.TRACKING
    start = nominal_start() if start is None else np.asarray(start, dtype=float)
    out = {'torque_tv_window_nm_per_s': _window_tv(t, f['tau']),
           'final_x_tilde': f['x_tilde'][-1].tolist(),
           'start_offset_m': float(np.linalg.norm(f['x'][0, pos] - start[pos])),
           'start_theta_offset_rad': float(np.max(np.abs(
               f['x'][0, len(pos):] - start[len(pos):])))}
    phi = f['phi'][tracking]
    if phi.size and np.any(phi > 0):
        last = phi[-1, pos]
        out['layer_bound_m'] = float(np.linalg.norm(last) / lam)
        out['within_layer_bound'] = bool(np.all(np.abs(f['x_tilde'][-1, pos]) <= last / lam))
    else:
        out['layer_bound_m'] = None
        out['within_layer_bound'] = None
    # stalls: standing still away from the goal after the motion began (t = 0 is at rest)
    moving = np.flatnonzero(speed >= STALL_SPEED_MPS)
    still = (speed < STALL_SPEED_MPS) & (err > STALL_DISTANCE_M)
    if moving.size:
        still[:moving[0]] = False
    longest, run = 0.0, None
    for i, flag in enumerate(still):
        if flag and run is None:
            run = t[i]
        if run is not None and (not flag or i == len(still) - 1):
            longest = max(longest, float(t[i] - run))
            run = None
    out['stall_s'] = longest
    return analysis.json_ready(out)


def analyse_bag(bag: Path, controller: str, vmax: float):
    """(metrics, series) of one bag: ``analysis.run_metrics`` as ``analyze`` computes it."""
    from puma_osc.tools.analyze import LoadedBag
    loaded = LoadedBag(bag)
    metrics = analysis.run_metrics(
        loaded.series, controller=controller, mode='lockstep', vmax_mps=vmax,
        dynamics_stamps_ns=loaded.dynamics_stamps_ns, latencies_ms=loaded.latencies_ms,
        latency_clock=loaded.log_clock, label=controller, bag=str(bag))
    return metrics, loaded.series


# -- running --------------------------------------------------------------------------------

def scenario_document(name: str, gains: dict) -> dict:
    """The scenario file's document with ``gains`` as servo_by_controller of both sliding laws."""
    _, doc = bounds_tool.load_scenario(name)
    doc = dict(doc)
    doc['servo_by_controller'] = {c: dict(gains) for c in bounds_tool.SLIDING_CONTROLLERS}
    return doc


def _bringup(scenario_file: Path, out: Path, controllers, domain_id: int, log: Path,
             say=print) -> tuple:
    """Run bringup (a subprocess, its output in ``log``); echo its one-line outcomes.
    Returns (exit code, the controller whose run bringup reported FAILED, or None)."""
    argv = [*executable('bringup'), '--experiment', EXPERIMENT,
            '--scenario', str(scenario_file), '--mode', 'lockstep', '--controllers',
            *controllers, '--out', str(out), '--domain-id', str(domain_id), '--no-analyze']
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    env.pop('ROS_STATIC_PEERS', None)
    current, failed = None, None
    with open(log, 'w') as f:
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)
        for line in proc.stdout:
            f.write(line)
            s = line.strip()
            if s.endswith('record started (lockstep)'):
                current = s.split(':', 1)[0]
            if 'bringup: FAILED' in s:
                failed = current
            if ('goal 1/1:' in s and 'arrive' in s) or 'FAILED' in s or 'error:' in s:
                say(f'      {s}')
        return proc.wait(), failed


def run_scenario(name: str, out: Path, controllers, domain_id: int, reuse: bool,
                 safety: float, workspace: B.Workspace, table1: bool = True, say=print) -> tuple:
    """Bounds, gains, bringup and metrics of one scenario (module docstring)."""
    info = bounds_tool.evaluate(name, workspace, safety)
    _, doc = bounds_tool.load_scenario(name)
    stale = bounds_tool.stale_gains(doc, info['gains'])
    if stale:
        say(f'    warning: the generated gains in {info["file"]} are stale ({stale[0]}, ...): '
            f'run `bounds --write {name}`; this run uses the computed ones')
    sdir = out / 'bags' / name
    sdir.mkdir(parents=True, exist_ok=True)
    scen_file = sdir / 'scenario.yaml'
    with open(scen_file, 'w') as f:
        f.write(f'# written by puma_osc.tools.robustness for scenario {name}: the scenario file '
                'with the gains of the bounds tool\n')
        yaml.safe_dump(scenario_document(name, info['gains']), f, sort_keys=False)
    servo = bounds_tool.node_params('servo', [doc.get('servo')])
    lam = float(servo.get('lam', LAMBDA))
    vmax = float(servo.get('v_max', 0.381))
    bag_of = {c: sdir / 'bags' / c for c in controllers}
    todo = [c for c in controllers if not (reuse and (bag_of[c] / 'metadata.yaml').exists())]
    t0 = time.monotonic()
    code = None
    if todo:
        code, failed = _bringup(scen_file, sdir, todo, domain_id, sdir / 'bringup.log', say)
        again = [c for c in todo if c == failed or not (bag_of[c] / 'metadata.yaml').exists()]
        if again:
            say(f'    bringup failed for {again} (exit code {code}): retrying once')
            code, _ = _bringup(scen_file, sdir, again, domain_id, sdir / 'bringup-retry.log',
                               say)
    ran = bool(todo)
    labels = {c: c for c in controllers}
    if table1:
        # sliding once more, with the servo's own (Table 1) gains: no servo_by_controller
        tdir = sdir / 'table1'
        tdir.mkdir(parents=True, exist_ok=True)
        t1_file = tdir / 'scenario.yaml'
        with open(t1_file, 'w') as f:
            f.write(f'# written by puma_osc.tools.robustness for scenario {name}: the scenario '
                    "with the servo's Table 1 gains\n")
            yaml.safe_dump({k: v for k, v in doc.items() if k != 'servo_by_controller'}, f,
                           sort_keys=False)
        bag_of[TABLE1_VARIANT] = tdir / 'bags' / 'sliding'
        labels[TABLE1_VARIANT] = 'sliding'
        if not (reuse and (bag_of[TABLE1_VARIANT] / 'metadata.yaml').exists()):
            say('    sliding with the Table 1 gains:')
            for attempt in ('bringup.log', 'bringup-retry.log'):
                _, failed = _bringup(t1_file, tdir, ['sliding'], domain_id, tdir / attempt, say)
                if failed is None and (bag_of[TABLE1_VARIANT] / 'metadata.yaml').exists():
                    break
            ran = True
    timing = sdir / 'timing.json'
    if ran:
        timing.write_text(json.dumps({'runs_wall_s': time.monotonic() - t0}) + '\n')
    runs_wall = json.loads(timing.read_text())['runs_wall_s'] if timing.exists() else None
    runs, series = {}, {}
    for c, law in labels.items():
        if not (bag_of[c] / 'metadata.yaml').exists():
            runs[c] = {'controller': law, 'error': f'no bag (bringup exit code {code}; see '
                       f'{bag_of[c].parent.parent / "bringup.log"})'}
            continue
        m, s = analyse_bag(bag_of[c], law, vmax)
        m['label'] = c
        runs[c], series[c] = m, s
        run_file = bag_of[c].parent / f'{law}.run.json'
        if run_file.exists():
            m['arrived_1mm'] = json.loads(run_file.read_text()).get('arrived')
    start = robustness_start()
    for c, s in series.items():
        runs[c].update(robustness_metrics(s, lam, start))
    info.update({'name': name, 'lambda': lam, 'runs': runs,
                 'gains_file_current': not stale, 'runs_wall_s': runs_wall,
                 'bringup_exit_code': code})
    return info, series


# -- the report -----------------------------------------------------------------------------

def _mm(v, digits=3):
    return '-' if v is None else f'{1e3 * v:.{digits}g}'


def _num(v, fmt='.3g'):
    return '-' if v is None else format(v, fmt)


def _yes(v):
    return '-' if v is None else ('yes' if v else '**no**')


TABLE_HEAD = ('| scenario | controller | hold drift [mm] | path dev. [mm] | overshoot [mm] | '
              'cruise [m/s] | final err. [mm] | final theta err. [deg] | layer bound '
              'phi/lambda [mm] | settle 1 mm [s] | BL entry [s] | stays in BL | peak tau2 [N m] '
              '| sat. [%] | torque TV [N m/s] |')


def table_rows(results) -> list:
    """The Markdown rows of the table (one per scenario and controller)."""
    rows = [TABLE_HEAD, '|' + '|'.join(['---'] * (TABLE_HEAD.count('|') - 1)) + '|']
    for r in results:
        for c, m in r['runs'].items():
            if 'error' in m:
                rows.append(f'| {r["name"]} | {c} | ' + ' | '.join(['n/a'] * 13) + ' |')
                continue
            rot = m['final_orientation_error_rad']
            rows.append(
                f'| {r["name"]} | {c} | {_mm(m["start_offset_m"])} | '
                f'{_mm(m["path_deviation_max_m"])} | '
                f'{_mm(m["overshoot_m"])} | {_num(m["cruise_speed_mps"], ".3f")} | '
                f'{_mm(m["final_error_m"])} | '
                f'{"-" if rot is None else format(np.degrees(rot), ".2g")} | '
                f'{_mm(m["layer_bound_m"])} | '
                f'{_num(m["settle_time_s"], ".2f")} | {_num(m["boundary_layer_entry_s"], ".2f")} '
                f'| {_yes(m["stays_in_boundary_layer_after_entry"])} | '
                f'{_num(m["peak_torque_nm"][1], ".0f")} | '
                f'{_num(100 * m["saturation_fraction"], ".0f")} | '
                f'{_num(m["torque_tv_window_nm_per_s"], ".3g")} |')
    return rows


def _get(results, name, controller, key):
    for r in results:
        if r['name'] == name:
            return (r['runs'].get(controller) or {}).get(key)
    return None


def check_targets(results) -> list:
    """The issue's targets (item 5), one dict each: target, scenario, value, met (bool/None)."""
    out = []

    def add(target, scenario, value, met):
        out.append({'target': target, 'scenario': scenario, 'value': value,
                    'met': None if met is None else bool(met)})

    for r in results:
        s = r['runs'].get('sliding') or {}
        if 'error' in s or not s:
            continue
        stays = s.get('stays_in_boundary_layer_after_entry')
        within = s.get('within_layer_bound')
        bound = s.get('layer_bound_m') or 0.0
        vacuous = bound > VACUOUS_BOUND_M
        add('sliding: s stays in the boundary layer after entry, final error <= phi/lambda',
            r['name'], f'stays {_yes(stays)}, final {_mm(s["final_error_m"])} mm <= '
            f'{_mm(s["layer_bound_m"])} mm: {_yes(within)}'
            + (' (vacuous: the bound exceeds the 0.30 m move)' if vacuous else ''),
            None if vacuous else bool(stays) and bool(within))
    for name in ('mass_low', 'mass_high'):
        dev, fin = _get(results, name, 'sliding', 'path_deviation_max_m'), \
            _get(results, name, 'sliding', 'final_error_m')
        if dev is not None:
            add('masses 20 % off: path deviation <= 3 mm, final error <= 2 mm', name,
                f'{_mm(dev)} mm, {_mm(fin)} mm',
                dev <= TARGET_MASS_DEVIATION_M and fin <= TARGET_MASS_FINAL_M)
    dev = _get(results, 'payload_2kg', 'sliding', 'path_deviation_max_m')
    if dev is not None:
        reached = _get(results, 'payload_2kg', 'sliding', 'within_layer_bound')
        add('2 kg payload: path deviation <= 10 mm and the goal reached (within phi/lambda)',
            'payload_2kg', f'{_mm(dev)} mm, reached {_yes(reached)} (final '
            f'{_mm(_get(results, "payload_2kg", "sliding", "final_error_m"))} mm)',
            dev <= TARGET_PAYLOAD_DEVIATION_M and bool(reached))
    if _get(results, 'friction', 'sliding', 'controller'):
        st = _get(results, 'friction', 'sliding', 'settle_time_s')
        stall = _get(results, 'friction', 'sliding', 'stall_s')
        add('friction: no stall, the goal reached (1 mm) within 2 s', 'friction',
            f'within 1 mm from {_num(st, ".2f")} s on, longest stall {_num(stall, ".2f")} s',
            st is not None and st <= TARGET_FRICTION_ARRIVAL_S and stall == 0.0)
    for r in results:
        a = (r['runs'].get('sliding') or {}).get('torque_tv_window_nm_per_s')
        b = (r['runs'].get('sliding_sgn') or {}).get('torque_tv_window_nm_per_s')
        if a and b:
            add('boundary layer cuts the torque TV of sgn(s) >= 10x', r['name'],
                f'{b / a:.3g}x ({b:.4g} / {a:.4g} N m/s)', b / a >= TARGET_TV_RATIO)
    for r in results:
        a = (r['runs'].get('sliding') or {}).get('path_deviation_max_m')
        b = (r['runs'].get('pd') or {}).get('path_deviation_max_m')
        if a is not None and b is not None:
            add('PD (13) >= 10x worse in path deviation than sliding', r['name'],
                f'{b / max(a, 1e-12):.3g}x ({_mm(b)} / {_mm(a)} mm)',
                b >= TARGET_PD_RATIO * a)
    return out


def velocity_pd_comparison(results) -> list:
    """Per scenario: sliding against velocity_pd (same lambda = k_v): deviation, final error."""
    rows = ['| scenario | path dev. sliding / velocity PD [mm] | final err. sliding / velocity PD '
            '[mm] | better path |', '|---|---|---|---|']
    for r in results:
        s, v = r['runs'].get('sliding') or {}, r['runs'].get('velocity_pd') or {}
        if 'path_deviation_max_m' not in s or 'path_deviation_max_m' not in v:
            continue
        a, b = s['path_deviation_max_m'], v['path_deviation_max_m']
        better = 'sliding' if a < 0.9 * b else ('velocity PD' if b < 0.9 * a else 'equal (10 %)')
        rows.append(f'| {r["name"]} | {_mm(a)} / {_mm(b)} | {_mm(s["final_error_m"])} / '
                    f'{_mm(v["final_error_m"])} | {better} |')
    return rows


def bounds_rows(results) -> list:
    rows = ['| scenario | sigma_min | sigma_max | beta_0 | g_0 | alpha_0 X, Z, theta '
            '(model) | alpha_1 X, Z, theta | friction d X, Z, theta | alpha_0 set (pos., or.) '
            '| alpha_1 set (pos., or.) |', '|' + '---|' * 10]
    for r in results:
        b, g = r['bounds'], r['gains']
        rows.append(
            f'| {r["name"]} | {b["sigma_min"]:.3g} | {b["sigma_max"]:.3g} | {b["beta_0"]:.3g} | '
            f'{b["g_0"]:.3g} | ' + ', '.join(f'{v:.3g}' for v in b['alpha_0_axis']) + ' | '
            + ', '.join(f'{v:.3g}' for v in b['alpha_1_axis']) + ' | '
            + ', '.join(f'{v:.3g}' for v in b['friction_axis']) + ' | '
            f'{g["alpha_0_position"]:.3g}, {g["alpha_0_orientation"]:.3g} | '
            f'{g["alpha_1_position"]:.3g}, {g["alpha_1_orientation"]:.3g} |')
    rows.append('| Table 1 (SI) | | | 1.2 | 1.0 | 2.54 m/s^2 (100 in/s^2) | 7.874 /m used '
                '(2.0 /in printed) | - | 2.54, 6.67 | 7.87, 20.7 |')
    return rows


FIGURE_CAPTIONS = {
    'payload_sweep': 'Path deviation and final error against the unknown payload. Sliding with '
    "the bounds' gains and velocity PD lie on top of each other; sgn(s) tracks tighter but "
    'saturates; with Table 1 gains the arm stalls from 2 kg on; PD is poor throughout.',
    'rate_sweep': 'Path deviation and final error against the rate of the parameter level.',
    'speed': 'Speed of the task point, every law overlaid: exact model and 2 kg payload. The '
    "sgn(s) law's speed chatters (after arrival it is a 50 Hz limit cycle of about +-0.08 m/s "
    'and under a millimetre); with the payload the boundary-layer law and velocity PD cruise '
    'above V_max (the weight pulls the arm down the line), Table 1 gains stall.',
    'torques_sgn_vs_layer': 'Joint torques of sgn(s) against the boundary layer, exact model '
    '(right: a zoom on the cruise).',
    'sliding_surface_layer': "s_Z and the boundary layer +-phi_Z: the bounds' gains (shaded) and "
    "Table 1's (dashed). At the nu switch (t ~ 0.8 s) the nudot filter's lag pushes s towards "
    "-phi; Table 1's layer is reached there (payload_0.5kg, mass_low, rate_10hz), the bounds' is "
    'not.',
    'path_deviation_overview': 'Path deviation of every law in every scenario.',
    'final_error_overview': 'Final error of every law in every scenario.',
}


def _v(results, name, controller, key, scale=1e3, fmt='.3g'):
    v = _get(results, name, controller, key)
    return '?' if v is None else format(scale * v, fmt)


def findings(results) -> list:
    """The study's conclusions as Markdown bullets, with the numbers of this run."""
    g = {r['name']: r for r in results}

    def b(name, key, i=None):
        v = ((g.get(name) or {}).get('bounds') or {}).get(key)
        if v is None:
            return '?'
        return f'{(v[i] if i is not None else v):.3g}'

    def fe(name, c):
        return _v(results, name, c, 'final_error_m')

    def dev(name, c):
        return _v(results, name, c, 'path_deviation_max_m')

    def sat(name, c):
        return _v(results, name, c, 'saturation_fraction', 100, '.0f')

    def deg(name, c):
        return _v(results, name, c, 'final_orientation_error_rad', 180 / np.pi, '.2g')

    def hold(c, name='payload_2kg'):
        drift = _get(results, name, c, 'start_offset_m')
        if not drift or drift < 1e-3:
            return ''
        return (f', and it has drifted {1e3 * drift:.3g} mm and the wrist '
                f'{np.degrees(_get(results, name, c, "start_theta_offset_rad")):.2g} deg while '
                'the servo held the start pose before the goal')

    t1 = TABLE1_VARIANT
    pd_devs = [1e3 * r['runs']['pd']['path_deviation_max_m'] for r in results
               if (r['runs'].get('pd') or {}).get('path_deviation_max_m') is not None]
    pd_lo, pd_hi = (f'{min(pd_devs):.0f}', f'{max(pd_devs):.0f}') if pd_devs else ('?', '?')
    g0 = ((g.get('no_rotor_inertia') or {}).get('gains') or {}).get('g_0')
    amplify = f'{1 / g0:.0f}' if g0 else '?'

    left = [r['name'] for r in results
            if (r['runs'].get(TABLE1_VARIANT) or {}).get('stays_in_boundary_layer_after_entry')
            is False]
    stays = [r['name'] for r in results
             if (r['runs'].get('sliding') or {}).get('stays_in_boundary_layer_after_entry')]
    eq = sum(1 for r in results if 'sliding' in r['runs'] and 'velocity_pd' in r['runs']
             and 'path_deviation_max_m' in r['runs']['sliding']
             and 'path_deviation_max_m' in r['runs']['velocity_pd']
             and abs(r['runs']['sliding']['path_deviation_max_m']
                     - r['runs']['velocity_pd']['path_deviation_max_m'])
             <= 0.1 * r['runs']['velocity_pd']['path_deviation_max_m'])
    f2 = _get(results, 'payload_2kg', 'sliding', 'final_error_m')
    v2 = _get(results, 'payload_2kg', 'velocity_pd', 'final_error_m')
    ratio = f'{f2 / v2:.2f}' if f2 and v2 else '?'
    b0g0 = '?'
    if 'payload_2kg' in g and g['payload_2kg'].get('bounds'):
        bb = g['payload_2kg']['bounds']
        b0g0 = f'{bb["beta_0"] * bb["g_0"]:.2f}'
    return [
        f'* **Inside its bounds the boundary layer holds.** With the gains of the bounds tool, '
        f's stayed in the layer after entry in {len(stays)} of {len(results)} scenarios and '
        'every final error was within phi/lambda. With Table 1 gains it left the layer in '
        f'{", ".join(left) or "none"}: at the nu switch the nudot filter deliberately lags the '
        'exact uhat (by up to lambda V_max = 13 m/s^2), and that adds to the model error.',
        f'* **What the bounds say.** On the exact model (50 Hz: the estimate is up to 10 ms old) '
        f'the model part of alpha_0 is {b("nominal", "alpha_0_axis", 1)} m/s^2 on Z, but the '
        "filter's share is 4.5 m/s^2 (5.4 with the safety factor 1.2; alpha_1 from the bounds, "
        f'{b("nominal", "alpha_1_axis", 1)} /m): Table 1\'s alpha_0 = 100 in/s^2 = 2.54 m/s^2 '
        'looks like that allowance (with its alpha_1 = 0.2 /in, 2.2 m/s^2 suffice on the unit '
        f'mass) rather than a model bound. A 2 kg payload needs alpha_0 = '
        f'{b("payload_2kg", "alpha_0_axis", 1)} m/s^2 on Z and '
        f'{b("payload_2kg", "alpha_0_axis", 2)} rad/s^2 on theta, beta_0 = '
        f'{b("payload_2kg", "beta_0")}, g_0 = '
        f'{b("payload_2kg", "g_0")}; eq. (24) as printed (products of norms) gives '
        f'{b("payload_2kg", "alpha_0_eq24")}, far too conservative. Friction is a disturbance '
        f'of up to {b("friction", "friction_axis", 1)} m/s^2 on Z at V_max.',
        '* **Where sliding stops being robust, and why.**',
        '  1. *Outside its bounds the gain inside the layer collapses.* With Table 1 gains and '
        f'an unknown 2 kg payload the arm stalls {fe("payload_2kg", t1)} mm short '
        f'({fe("payload_2.5kg", t1)} mm at 2.5 kg){hold(t1)}; at 1 kg it ends '
        f'{fe("payload_1kg", t1)} mm and {deg("payload_1kg", t1)} deg off. The payload\'s eps '
        'on the '
        "wrist axis (10.9 rad/s^2) exceeds Table 1's "
        'alpha_0 there (6.67 rad/s^2): the wrist gives way, its desired rate saturates at '
        'omega_max = 1 rad/s, |v(xdot_d)| grows to about 1.1 and k - k_d = beta_0 alpha_1 '
        '(|v(xdot)| - |v(xdot_d)|) to -10 m/s^2, so kbar = k - k_d + (lambda/beta_0) phi is '
        'about 3 m/s^2 in a layer 0.46 m/s wide: too little to carry the payload, and the '
        "error that caused it grows. The bounds' alpha_1 (0.15 /m, from Pi~) avoids it.",
        '  2. *Errors that are not a bounded scalar gain.* Without rotor inertia the estimate '
        "has ~1/300 of joint 5's inertia (0.0006 of 0.171 kg m^2): sigma_min(G) = "
        f'{b("no_rotor_inertia", "sigma_min")} (G\'s theta-theta entry is even negative), so '
        f'eq. (25) asks beta_0 = {b("no_rotor_inertia", "beta_0")}, g_0 = '
        f'{b("no_rotor_inertia", "g_0")}. 1/g_0 amplifies every term of u '
        f'{amplify} times: torques saturate on '
        f'{sat("no_rotor_inertia", "sliding")} % of '
        "the ticks, the torque variation is as high as sgn(s)'s and the arm ends "
        f'{fe("no_rotor_inertia", "sliding")} mm and {deg("no_rotor_inertia", "sliding")} deg '
        f'off, where velocity PD ends {fe("no_rotor_inertia", "velocity_pd")} mm and '
        f'{deg("no_rotor_inertia", "velocity_pd")} deg off and sliding with Table 1 gains '
        f'{fe("no_rotor_inertia", t1)} mm and {deg("no_rotor_inertia", t1)} deg (the wrist axis '
        'is all but uncontrolled by every law on this estimate). all_errors inherits this. '
        'One g_0 for all axes (eq. 25) cannot represent an '
        'anisotropic G; the remedy is to model the rotor inertia, not a wider margin.',
        '  3. *The precision is set by lambda, not by the bounds.* Inside the layer the law is a '
        "linear velocity servo of gain lambda/beta_0 (kbar/phi at the layer's equilibrium), "
        'so a constant eps leaves x~ = beta_0 g_0 G^-1 eps / lambda^2 at rest: '
        f'{fe("payload_2kg", "sliding")} mm at 2 kg, '
        f"{ratio} times velocity PD's G^-1 eps / lambda^2 (beta_0 g_0 = {b0g0}). Across the "
        'line the error is corrected at the rate lambda nu only (nu = 0.036 at the start of '
        "the 0.30 m move), and Lambda's X-Z coupling turns the payload's weight into an X "
        'acceleration: the path bends by '
        f'{dev("payload_2kg", "sliding")} mm at 2 kg (target '
        '10 mm: not met). The sgn(s) law keeps '
        f'{dev("payload_2kg", "sliding_sgn")} mm, saturating '
        f'{sat("payload_2kg", "sliding_sgn")} % of '
        'the ticks.',
        '  4. *Torque limits.* From 2 kg on joint 2 reaches its 186 N m peak at the nu switch; '
        f'sgn(s) saturates on {sat("mass_low", "sliding_sgn")}-{sat("friction", "sliding_sgn")} '
        f'% of the ticks under the mild errors, {sat("payload_2kg", "sliding_sgn")} % at 2 kg '
        f'and {sat("no_rotor_inertia", "sliding_sgn")} % without rotor inertia.',
        '* **Friction** (a disturbance of eq. 9, bounded separately): no stall, the sliding run '
        f'is within 1 mm from {_v(results, "friction", "sliding", "settle_time_s", 1, ".2f")} '
        f's on, but cruises at {_v(results, "friction", "sliding", "cruise_speed_mps", 1)} m/s '
        f'and bends the path by {dev("friction", "sliding")} mm, like velocity PD: the friction '
        'bound widened the layer (alpha_0 = '
        f'{(g.get("friction") or {}).get("gains", {}).get("alpha_0_position", 0):.3g} m/s^2), '
        'inside which the gain is lambda/beta_0 whatever alpha_0. sgn(s) keeps V_max.',
        f'* **Sliding against velocity PD at equal bandwidth.** Within 10 % of each other in '
        f'path deviation in {eq} of {len(results)} scenarios: inside the layer both are velocity '
        'servos of bandwidth ~lambda on the same decoupled model. Velocity PD is better where '
        "beta_0 > 1 weakens the layer's gain (final errors with a payload; rate_10hz's path: "
        f'{dev("rate_10hz", "velocity_pd")} against '
        f'{dev("rate_10hz", "sliding")} mm) and far better '
        "without rotor inertia (item 2). Sliding overshoots less (uhat's -lambda nudot x~ "
        f'feeds the deceleration forward: {_v(results, "nominal", "sliding", "overshoot_m")} '
        f'against {_v(results, "nominal", "velocity_pd", "overshoot_m")} mm) and, with all '
        f'errors at once, ends closer ({fe("all_errors", "sliding")} mm) than velocity PD, which '
        f'hardly moves (cruise 0, {fe("all_errors", "velocity_pd")} mm short) - only through '
        'its 1/g_0 amplification, with saturated, chattering torques.',
        f'* **PD of eq. (13)** is {pd_lo}-{pd_hi} mm off the line in every scenario (torque '
        "saturation from the first tick): at least 10 times sliding's deviation except where "
        "sliding's own grows (payloads of 2 kg and more, friction, all errors at once).",
        '* **Reproducibility.** Every run is in lockstep and starts at t = 0 on its goal (the '
        'servo answers no tick before it, `lockstep_start_on_goal`), and the analysis covers a '
        'fixed window after the goal, so the matrix is a deterministic function of its inputs: '
        'the same numbers on every run (test_bringup checks it for the paper experiment). '
        "Before that change PD's path deviation moved by up to 7 % at 50 Hz between runs, with "
        "the phase of the goal's tick against the parameter period.",
    ]


def write_markdown(path: Path, results, targets, wall_s: float, figures):
    runs_wall = sum(r.get('runs_wall_s') or 0.0 for r in results)
    lines = ['# Robustness of the sliding controller: the matrix of issue 6', '',
             'Written by `make robustness` (`python -m puma_osc.tools.robustness`) on '
             f'{datetime.date.today().isoformat()}: the paper experiment (0.30 m straight down at '
             'V_max = 0.381 m/s, planar, joints 2, 3, 5), lockstep, every scenario of '
             'config/scenarios with every controller; sliding and sliding_sgn with the gains the '
             'bounds tool (`bounds SCENARIO`) derives for the scenario, and sliding once more '
             'with the Table 1 gains of config/servo.yaml (sliding_table1). Wall time: '
             f'{runs_wall / 60:.1f} min of lockstep runs (bringup, summed over the scenarios), '
             f'{wall_s / 60:.1f} min for this invocation (with --reuse it only redraws).', '',
             'Columns: path dev. = largest distance of the task point from the straight '
             'start-goal line; overshoot along the line; cruise = median speed while the '
             'velocity is saturated (nu < 1; none for PD); final err. = position error at the '
             'end of the bag (1.5 s after arrival, or at the 8 s goal timeout); layer bound = '
             '|phi_pos| / lambda at the end, the precision the boundary layer guarantees; settle '
             '1 mm = time after which the error stays below 1 mm (- = never); BL entry, stays in '
             'BL = boundary layer |s_i| <= phi_i (sliding only); peak tau2 = joint 2; sat. = '
             f'ticks with a clipped torque; torque TV = total variation of the six torques per '
             f'second over t in [0, {TV_WINDOW_S:g}] s.', '']
    lines += table_rows(results)
    lines += ['', '## Findings', ''] + findings(results)
    lines += ['', '## Targets (issue 6, item 5)', '', '| target | scenario | measured | met |',
              '|---|---|---|---|']
    for t in targets:
        lines.append(f'| {t["target"]} | {t["scenario"]} | {t["value"]} | {_yes(t["met"])} |')
    lines += ['', '## Sliding against velocity PD (eq. 14) at equal bandwidth (k_v = lambda = 35)',
              ''] + velocity_pd_comparison(results)
    lines += ['', '## Bounds of eqs. (24)-(26) and the gains set', '',
              'sigma of G = Lambda^-1 Lambda-hat with theta counted at V_max/omega_max = 0.381 '
              'm/rad; alpha per axis = max over the grid of |(Lambda^-1 p~)_i| [m/s^2, rad/s^2] '
              'and ||(Lambda^-1 Pi~)_i|| [1/m, rad/m^2]; friction d = worst-case |(Lambda^-1 '
              'J^-T tau_f)_i| at V_max (a disturbance, not part of eps). alpha_0 set = model + '
              "friction + the nudot filter's share (puma_osc.core.bounds).", ''] \
        + bounds_rows(results)
    lines += ['', '## Figures', '']
    for p in figures:
        lines += [f'![{p.stem}]({p.name})', '', FIGURE_CAPTIONS.get(p.stem, ''), '']
    path.write_text('\n'.join(lines) + '\n')


# -- figures --------------------------------------------------------------------------------

def draw(out: Path, results, kept) -> list:
    """The figures of the study (module docstring); kept: scenario -> controller -> series."""
    from puma_osc import robustness_plots as P
    figs = []
    ctrls = [c for c in (*CONTROLLERS, TABLE1_VARIANT) if any(c in r['runs'] for r in results)]
    by_name = {r['name']: r for r in results}
    payload = [(n, by_name[n]['model_error']['plant_payload_kg']) for n in
               ('nominal', 'payload_0.5kg', 'payload_1kg', 'payload_2kg', 'payload_2.5kg')
               if n in by_name]
    if len(payload) > 1:
        pts = {}
        for c in ctrls:
            pts[c] = [(kg, by_name[n]['runs'][c]['path_deviation_max_m'],
                       by_name[n]['runs'][c]['final_error_m']) for n, kg in payload
                      if 'path_deviation_max_m' in (by_name[n]['runs'].get(c) or {})]
        bounds = [(kg, 1e3 * by_name[n]['runs']['sliding']['layer_bound_m'])
                  for n, kg in payload
                  if (by_name[n]['runs'].get('sliding') or {}).get('layer_bound_m')]
        figs.append(P.payload_sweep(pts, out / 'payload_sweep.png',
                                    targets={'deviation_mm': (2.0, 10.0)}, bounds_mm=bounds))
    rates = [(n, by_name[n]['model_error']['parameter_rate_hz']) for n in
             ('rate_10hz', 'rate_25hz', 'nominal', 'rate_100hz') if n in by_name]
    if len(rates) > 1:
        pts = {c: [(hz, by_name[n]['runs'][c]['path_deviation_max_m'],
                    by_name[n]['runs'][c]['final_error_m']) for n, hz in rates
                   if 'path_deviation_max_m' in (by_name[n]['runs'].get(c) or {})]
               for c in ctrls}
        figs.append(P.rate_sweep(pts, out / 'rate_sweep.png'))
    panels = {}
    for n, title in (('nominal', 'exact model (dynamics at 50 Hz)'),
                     ('payload_2kg', 'unknown payload of 2 kg')):
        if n in kept:
            panels[title] = {}
            for c, s in kept[n].items():
                k0 = analysis.goal_segment(s.column('goal_seq'))
                t = analysis.relative_time(s.stamp_ns, s.stamp_ns[k0])
                panels[title][c] = (t, np.linalg.norm(s.fields['xdot'][:, :2], axis=1))
    if panels:
        figs.append(P.speed_overlay(panels, out / 'speed.png', vmax=0.381))
    if 'nominal' in kept and {'sliding', 'sliding_sgn'} <= set(kept['nominal']):
        runs = {}
        for c in ('sliding', 'sliding_sgn'):
            s = kept['nominal'][c]
            k0 = analysis.goal_segment(s.column('goal_seq'))
            runs[c] = (analysis.relative_time(s.stamp_ns, s.stamp_ns[k0]), s.fields['tau'])
        r = by_name['nominal']['runs']
        ratio = r['sliding_sgn']['torque_tv_window_nm_per_s'] / \
            r['sliding']['torque_tv_window_nm_per_s']
        figs.append(P.torque_traces(
            runs, out / 'torques_sgn_vs_layer.png', zoom=(0.3, 0.5),
            title=f'exact model: joint torques, sgn(s) against the boundary layer (torque TV '
                  f'{ratio:.0f}x)'))
    panels = {}
    for n in SURFACE_PANELS:
        if n in kept and 'sliding' in kept[n]:
            panels[n] = {}
            for c in ('sliding', TABLE1_VARIANT):
                if c not in kept[n]:
                    continue
                s = kept[n][c]
                k0 = analysis.goal_segment(s.column('goal_seq'))
                t = analysis.relative_time(s.stamp_ns[k0:], s.stamp_ns[k0])
                tr = s.fields['status'][k0:, 0] == Status.TRACKING
                panels[n][c] = (t[tr], s.fields['s'][k0:, 1][tr], s.fields['phi'][k0:, 1][tr])
    if panels:
        figs.append(P.sliding_surface_panels(panels, out / 'sliding_surface_layer.png'))
    names = [r['name'] for r in results]
    values = {c: {r['name']: (r['runs'].get(c) or {}).get('path_deviation_max_m')
                  for r in results} for c in ctrls}
    figs.append(P.overview(values, names, out / 'path_deviation_overview.png',
                           'largest distance from the line [mm]',
                           'Path deviation in every scenario (log scale; <= 1 um drawn at 1 um)'))
    values = {c: {r['name']: (r['runs'].get(c) or {}).get('final_error_m') for r in results}
              for c in ctrls}
    figs.append(P.overview(values, names, out / 'final_error_overview.png',
                           'final position error [mm]',
                           'Final error in every scenario (log scale; dotted: 1 mm; <= 1 um drawn '
                           'at 1 um)', hline=1.0))
    return figs


# -- main -----------------------------------------------------------------------------------

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='robustness', description=__doc__.split('\n')[0])
    ap.add_argument('--out', default='results/robustness', help='output directory')
    ap.add_argument('--scenarios', nargs='+', default=list(SCENARIOS), metavar='NAME')
    ap.add_argument('--controllers', nargs='+', default=list(CONTROLLERS), metavar='C')
    ap.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: random in 1..100)')
    ap.add_argument('--reuse', action='store_true', help='reuse existing bags (redraw only)')
    ap.add_argument('--no-table1', action='store_true',
                    help='skip the extra sliding run with the Table 1 gains')
    ap.add_argument('--safety', type=float, default=1.2,
                    help="factor on the nudot filter's share of alpha_0 (bounds --safety)")
    ns = ap.parse_args(argv)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    domain = ns.domain_id if ns.domain_id is not None else \
        random.SystemRandom().randrange(1, 101)
    workspace = B.Workspace()
    print(f'robustness: {len(ns.scenarios)} scenarios x {len(ns.controllers)} controllers, '
          f'lockstep, ROS_DOMAIN_ID={domain}, output {out}')
    t_start = time.monotonic()
    results, kept = [], {}
    keep_series = {'nominal', 'payload_2kg', *SURFACE_PANELS}
    for i, name in enumerate(ns.scenarios):
        t = time.monotonic()
        elapsed = t - t_start
        eta = '' if i == 0 else f', ~{elapsed / i * (len(ns.scenarios) - i) / 60:.1f} min left'
        print(f'[{i + 1}/{len(ns.scenarios)}] {name} (elapsed {elapsed / 60:.1f} min{eta})',
              flush=True)
        try:
            info, series = run_scenario(name, out, ns.controllers, domain, ns.reuse, ns.safety,
                                        workspace, table1=not ns.no_table1)
        except Exception as e:  # noqa: BLE001 - one scenario's failure is reported, not fatal
            print(f'    FAILED: {type(e).__name__}: {e}', flush=True)
            results.append({'name': name, 'error': f'{type(e).__name__}: {e}', 'runs': {},
                            'bounds': None, 'gains': None})
            continue
        results.append(info)
        if name in keep_series:
            kept[name] = series
        s = info['runs'].get('sliding') or {}
        print(f'    done in {time.monotonic() - t:.0f} s; sliding: path '
              f'{_mm(s.get("path_deviation_max_m"))} mm, final {_mm(s.get("final_error_m"))} '
              f'mm; pd: path {_mm((info["runs"].get("pd") or {}).get("path_deviation_max_m"))} '
              'mm', flush=True)
    ok = [r for r in results if 'error' not in r]
    wall = time.monotonic() - t_start
    targets = check_targets(ok)
    figs = draw(out, ok, kept)
    doc = {'generated_by': 'python -m puma_osc.tools.robustness', 'experiment': EXPERIMENT,
           'mode': 'lockstep', 'wall_time_s': wall, 'controllers': ns.controllers,
           'tv_window_s': TV_WINDOW_S, 'targets': targets,
           'scenarios': [{k: v for k, v in r.items()} for r in results]}
    (out / 'robustness.json').write_text(json.dumps(analysis.json_ready(doc), indent=1) + '\n')
    write_markdown(out / 'robustness.md', ok, targets, wall, figs)
    failed = [r['name'] for r in results if 'error' in r]
    print(f'robustness: wrote {out / "robustness.md"}, {out / "robustness.json"} and '
          f'{len(figs)} figures in {wall / 60:.1f} min'
          + (f'; FAILED scenarios: {failed}' if failed else ''))
    met = sum(1 for t in targets if t['met'])
    print(f'robustness: {met} of {len(targets)} target checks met')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())

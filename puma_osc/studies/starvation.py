"""``python -m puma_osc.studies.starvation``: the servo on a starved machine, and under a delay
injected in lockstep.

    python -m puma_osc.studies.starvation [--out results/starvation] [--runs 5]
                                          [--no-realtime] [--no-lockstep] [--reuse]

Real time: the spatial and the paper move (config/experiments/spatial.yaml, paper.yaml), the
sliding law with the servo at each rate of ``RATES`` and the parameter level at
``PARAMETER_RATE_HZ``, with 0, 1 and 2 busy loops (``yes > /dev/null``, one core each) beside the
graph, ``RUNS`` runs of each cell. A busy loop takes a core from a graph that needs 1.3 of a
2-core machine at 1 kHz: its nodes are preempted for whole scheduler slices, so the joint state
the servo acts on and the torque the sim applies grow old (the loop's delay).

Lockstep: the same moves at 100 Hz and 1 kHz with the sim's injected delays
(``inject_state_delay_s``, ``inject_command_delay_s``: the joint state published that long after
its sample, the command applied that long after its tick), deterministically and without load;
and the same delays with the servo's delay guard and over-speed monitor off (``delay_guard:
false``, ``overspeed_monitor: false``): the law as it was before it measured its delay.

For each run, over the goal's analysis window (``analysis_window_s``), from the bag as
``analyze`` computes it (``puma_osc.analysis.metrics``): the largest path deviation, the peak
tool speed over V_max, the share of ticks with a torque at its limit, the hold ticks during the
move by reason (``Status`` labels), the loop delay the servo measured (p50, p99, max: the joint
state's age when its torque was published), the ticks the guard ran at a lowered bandwidth, and
whether the goal arrived. Each run is judged on ``TARGETS``: the tool never faster than 1.1
V_max, never more than 5 mm off its line, no torque saturation, and the goal arrived (final error
<= 0.1 mm) or the servo slowed or held and said why.

Writes OUT/starvation.md (the tables), OUT/starvation.json and OUT/starvation.png. Real-time
figures depend on the machine and on its stalls: the tables say how many runs a sim overrun
(a stall of the machine) hit.
"""

import argparse
from contextlib import contextmanager
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import yaml

from puma_osc.analysis import metrics as analysis
from puma_osc.analysis.plots import save
from puma_osc.control import gains as G
from puma_osc.core.status import Status
from puma_osc.experiment.runs import analyse_bag, domain_id, experiment_window_s, run_bringup

MOVES = ('spatial', 'paper')
"""The experiments (config/experiments/<name>.yaml)."""
RATES = (100.0, 250.0, 500.0, 1000.0)
"""[Hz] the servo rates of the real-time runs."""
LOADS = (0, 1, 2)
"""Busy loops beside the graph."""
RUNS = 5
"""Runs of each real-time cell."""
PARAMETER_RATE_HZ = 100.0
"""[Hz] the parameter level in every run."""
CONTROLLER = 'sliding'
LOCKSTEP_RATES = (100.0, 1000.0)
"""[Hz] the servo rates of the injected-delay runs."""
LOCKSTEP_DELAYS = {100.0: ((0.0, 0.0), (0.010, 0.0), (0.020, 0.0), (0.010, 0.005),
                           (0.010, 0.010)),
                   1000.0: ((0.0, 0.0), (0.005, 0.0), (0.010, 0.0), (0.020, 0.0),
                            (0.005, 0.005), (0.010, 0.010))}
"""(joint-state delay, command delay) [s] injected in lockstep at each servo rate (a joint-state
delay is whole control periods: sim parameter ``inject_state_delay_s``)."""
GUARD_OFF = {'delay_guard': False, 'overspeed_monitor': False}
"""The servo without the delay guard and the over-speed monitor."""
GUARD_OFF_DELAYS = ((0.010, 0.0), (0.020, 0.0))
"""The injected delays also run with ``GUARD_OFF``, to show what the guard prevents."""

TARGETS = {'peak_over_vmax': 1.1, 'path_deviation_mm': 5.0, 'saturation_fraction': 0.0,
           'final_error_mm': 0.1}
"""Each run: peak tool speed / V_max <=, path deviation <=, saturated share of ticks <=, and
(arrived with final error <=) or slowed / held with a reason."""
LOCKSTEP_1KHZ_10MS_PATH_MM = 1.0
"""[mm] lockstep, 1 kHz, 10 ms injected joint-state delay: path deviation <= this, arrived."""

GUARD_REASONS = (Status.HOLD_DELAY, Status.HOLD_OVERSPEED)


def scenario(rate: float, state_delay: float = 0.0, command_delay: float = 0.0,
             servo: 'dict | None' = None) -> dict:
    """A bringup scenario (config/scenarios' format) for one cell."""
    doc = {'description': f'servo at {rate:g} Hz, parameter level at {PARAMETER_RATE_HZ:g} Hz'
                          + (f', joint states delayed {state_delay * 1e3:g} ms'
                             if state_delay else '')
                          + (f', commands delayed {command_delay * 1e3:g} ms'
                             if command_delay else ''),
           'servo': {'rate_hz': float(rate), **(servo or {})},
           'parameter': {'rate_hz': PARAMETER_RATE_HZ}}
    sim = {}
    if state_delay:
        sim['inject_state_delay_s'] = float(state_delay)
    if command_delay:
        sim['inject_command_delay_s'] = float(command_delay)
    if sim:
        doc['sim'] = sim
    return doc


@contextmanager
def busy_loops(n: int):
    """``n`` processes of ``yes > /dev/null`` for the block's duration."""
    procs = [subprocess.Popen(['yes'], stdout=subprocess.DEVNULL) for _ in range(n)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()


def holds_by_reason(series) -> dict:
    """The servo's non-tracking ticks during the move (``analysis.metrics.move_ticks``), by
    the status's label."""
    span = series.column('status')[analysis.move_ticks(series)]
    return {Status(int(v)).label: int(np.count_nonzero(span == v))
            for v in np.unique(span) if int(v) != Status.TRACKING}


def judge(row: dict) -> dict:
    """The run's verdict on ``TARGETS``: each check and whether all hold."""
    t = TARGETS
    slowed = bool(row['delay_scaled_ticks']) or any(
        row['holds'].get(s.label, 0) for s in GUARD_REASONS)
    arrived = bool(row['arrived']) and row['final_error_mm'] is not None and \
        row['final_error_mm'] <= t['final_error_mm']
    checks = {'speed': row['peak_over_vmax'] is not None
              and row['peak_over_vmax'] <= t['peak_over_vmax'],
              'path': row['path_deviation_mm'] is not None
              and row['path_deviation_mm'] <= t['path_deviation_mm'],
              'saturation': row['saturation_fraction'] is not None
              and row['saturation_fraction'] <= t['saturation_fraction'],
              'arrived_or_said_why': arrived or slowed}
    return {'checks': checks, 'met': all(checks.values()), 'arrived_within': arrived,
            'slowed_or_held': slowed}


def run_cell(move: str, mode: str, rate: float, out: Path, name: str, domain: int,
             reuse: bool, loads: int = 0, state_delay: float = 0.0,
             command_delay: float = 0.0, servo: 'dict | None' = None) -> dict:
    """One bringup of one cell (its bag under OUT/bags/NAME) and its row."""
    cdir = out / 'bags' / name
    bag = cdir / 'bags' / CONTROLLER
    if not (reuse and (bag / 'metadata.yaml').exists() and (cdir / 'runs.json').exists()):
        cdir.mkdir(parents=True, exist_ok=True)
        scen = cdir / 'scenario.yaml'
        scen.write_text(f'# starvation study: {name}\n' + yaml.safe_dump(
            scenario(rate, state_delay, command_delay, servo), sort_keys=False))
        with busy_loops(loads):
            run_bringup(scen, cdir, [CONTROLLER], domain, cdir / 'bringup.log', mode=mode,
                        experiment=move, say=lambda *_: None)
    records = {}
    if (cdir / 'runs.json').exists():
        records = {r['controller']: r
                   for r in json.loads((cdir / 'runs.json').read_text()).get('runs', [])}
    record = records.get(CONTROLLER) or {}
    row = {'name': name, 'move': move, 'mode': mode, 'servo_rate_hz': rate, 'loads': loads,
           'state_delay_ms': state_delay * 1e3, 'command_delay_ms': command_delay * 1e3,
           'guard': not servo, 'status': record.get('status', 'no run record'),
           'arrived': bool(record.get('arrived'))}
    if not (bag / 'metadata.yaml').exists():
        row.update(dict.fromkeys(('path_deviation_mm', 'peak_over_vmax', 'saturation_fraction',
                                  'final_error_mm', 'achieved_rate_hz', *analysis.DELAY_KEYS,
                                  'sim_overruns', 'sim_commands_too_old', 'sim_age_trips')),
                   holds={})
        row.update(judge(row))
        return row
    m, series = analyse_bag(bag, CONTROLLER, G.V_MAX, mode=mode,
                            window_s=experiment_window_s(move))
    row.update({
        'path_deviation_mm': _mm(m['path_deviation_max_m']),
        'peak_over_vmax': None if m['peak_speed_mps'] is None
        else m['peak_speed_mps'] / G.V_MAX,
        'saturation_fraction': m['saturation_fraction'],
        'final_error_mm': _mm(m['final_error_m']),
        'achieved_rate_hz': m['servo_rate_hz'],
        **{k: m[k] for k in analysis.DELAY_KEYS},
        'sim_overruns': m['sim_overruns'], 'sim_commands_too_old': m['sim_commands_too_old'],
        'sim_age_trips': m['sim_age_trips'],
        'holds': holds_by_reason(series)})
    row.update(judge(row))
    return row


def _mm(v):
    return None if v is None else 1e3 * float(v)


def _fmt(v, fmt):
    return '-' if v is None else format(v, fmt)


def _holds(h: dict) -> str:
    return ', '.join(f'{k} {v}' for k, v in sorted(h.items())) or '-'


def realtime_summary(rows) -> list:
    """One row per (move, rate, loads): worst and median over the cell's runs."""
    out = ['| move | servo [Hz] | busy loops | runs met | path dev. max / median [mm] | '
           'peak speed / V_max (max) | saturated ticks (max) | arrived | slowed or held | '
           'holds in the move (all runs) | delay p50 / p99 (median) [ms] | delay max [ms] | '
           'sim overruns |', '|' + '---|' * 13]
    for move in MOVES:
        for rate in RATES:
            for loads in LOADS:
                cell = [r for r in rows if r['move'] == move and r['servo_rate_hz'] == rate
                        and r['loads'] == loads]
                if not cell:
                    continue
                out.append(_summary_row(move, rate, loads, cell))
    return out


def _summary_row(move, rate, loads, cell) -> str:
    def vals(key):
        return [r[key] for r in cell if r.get(key) is not None]

    def agg(key, f):
        v = vals(key)
        return f(v) if v else None

    holds: dict = {}
    for r in cell:
        for k, v in r['holds'].items():
            holds[k] = holds.get(k, 0) + v
    return (f'| {move} | {rate:g} | {loads} | {sum(r["met"] for r in cell)} of {len(cell)} | '
            f'{_fmt(agg("path_deviation_mm", max), ".3g")} / '
            f'{_fmt(agg("path_deviation_mm", np.median), ".3g")} | '
            f'{_fmt(agg("peak_over_vmax", max), ".3f")} | '
            f'{_fmt(agg("saturation_fraction", max), ".3g")} | '
            f'{sum(r["arrived_within"] for r in cell)} | '
            f'{sum(r["slowed_or_held"] for r in cell)} | {_holds(holds)} | '
            f'{_fmt(agg("delay_p50_ms", np.median), ".3g")} / '
            f'{_fmt(agg("delay_p99_ms", np.median), ".3g")} | '
            f'{_fmt(agg("delay_max_ms", max), ".3g")} | '
            f'{sum(r["sim_overruns"] or 0 for r in cell)} |')


def lockstep_table(rows) -> list:
    out = ['| move | servo [Hz] | state delay [ms] | command delay [ms] | guard | met | '
           'path dev. [mm] | peak speed / V_max | saturated ticks | final err. [mm] | arrived | '
           'delay p99 [ms] | lowered-bandwidth ticks (smallest scale) | holds in the move |',
           '|' + '---|' * 14]
    for r in rows:
        out.append(
            f'| {r["move"]} | {r["servo_rate_hz"]:g} | {r["state_delay_ms"]:g} | '
            f'{r["command_delay_ms"]:g} | {"on" if r["guard"] else "off"} | '
            f'{"yes" if r["met"] else "**no**"} | {_fmt(r["path_deviation_mm"], ".3g")} | '
            f'{_fmt(r["peak_over_vmax"], ".3f")} | {_fmt(r["saturation_fraction"], ".3g")} | '
            f'{_fmt(r["final_error_mm"], ".2g")} | {"yes" if r["arrived"] else "no"} | '
            f'{_fmt(r["delay_p99_ms"], ".3g")} | {_fmt(r["delay_scaled_ticks"], "d")} '
            f'({_fmt(r["delay_scale_min"], ".3g")}) | {_holds(r["holds"])} |')
    return out


def failures(rows) -> list:
    """Every run that misses a target, with the checks it misses."""
    return [f'- {r["name"]}: misses ' + ', '.join(k for k, ok in r['checks'].items() if not ok)
            + f' (path {_fmt(r["path_deviation_mm"], ".3g")} mm, peak '
            f'{_fmt(r["peak_over_vmax"], ".3f")} V_max, saturated '
            f'{_fmt(r["saturation_fraction"], ".3g")}, final {_fmt(r["final_error_mm"], ".2g")} '
            f'mm, holds {_holds(r["holds"])}, status {r["status"]})'
            for r in rows if not r['met'] and r['guard']]


def figure(real, lock, path: Path) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 3, figsize=(16, 8.5))
    markers = {0: 'o', 1: 's', 2: '^'}
    for row, move in zip(axes, MOVES, strict=True):
        for ax, (key, label, floor) in zip(row[:2], (
                ('path_deviation_mm', 'path deviation [mm]', 1e-3),
                ('peak_over_vmax', 'peak tool speed / V_max', None)), strict=True):
            for loads in LOADS:
                pts = [(r['servo_rate_hz'] * (1 + 0.06 * (loads - 1)), r[key]) for r in real
                       if r['move'] == move and r['loads'] == loads and r[key] is not None]
                if pts:
                    x, y = np.array(pts).T
                    if floor is not None:
                        y = np.maximum(y, floor)
                    ax.plot(x, y, markers[loads], alpha=0.7, label=f'{loads} busy loops')
            limit = (TARGETS['path_deviation_mm'] if key == 'path_deviation_mm'
                     else TARGETS['peak_over_vmax'])
            ax.axhline(limit, color='k', ls='--', lw=0.8, label='target')
            ax.set_xscale('log')
            if floor is not None:
                ax.set_yscale('log')
            ax.set_xlabel('servo rate [Hz]')
            ax.set_title(f'{move}, real time: {label}', fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        ax = row[2]
        for rate in LOCKSTEP_RATES:
            for guard, style in ((True, '-o'), (False, ':x')):
                pts = sorted((r['state_delay_ms'] + r['command_delay_ms'],
                              max(r['path_deviation_mm'], 1e-3)) for r in lock
                             if r['move'] == move and r['servo_rate_hz'] == rate
                             and r['guard'] == guard and r['path_deviation_mm'] is not None
                             and (r['command_delay_ms'] == 0.0 or not guard))
                if pts:
                    x, y = np.array(pts).T
                    ax.plot(x, y, style, label=f'{rate:g} Hz, guard {"on" if guard else "off"}')
        ax.axhline(TARGETS['path_deviation_mm'], color='k', ls='--', lw=0.8)
        ax.set_yscale('log')
        ax.set_xlabel('injected joint-state delay [ms]')
        ax.set_title(f'{move}, lockstep: path deviation [mm]', fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle('The sliding law on a starved machine (busy loops beside the graph) and under '
                 'a delay injected in lockstep')
    fig.tight_layout()
    return save(fig, path, dpi=100)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='starvation', description=__doc__.split('\n')[0])
    ap.add_argument('--out', default='results/starvation')
    ap.add_argument('--runs', type=int, default=RUNS, help='runs of each real-time cell')
    ap.add_argument('--moves', nargs='+', default=list(MOVES), choices=MOVES)
    ap.add_argument('--rates', nargs='+', type=float, default=list(RATES))
    ap.add_argument('--no-realtime', action='store_true', help='the lockstep sweep only')
    ap.add_argument('--no-lockstep', action='store_true', help='the real-time runs only')
    ap.add_argument('--reuse', action='store_true', help='reuse existing bags (redraw only)')
    ap.add_argument('--domain-id', type=int)
    ns = ap.parse_args(argv)
    if ns.runs < 1:
        ap.error(f'--runs: expected at least 1, got {ns.runs}')
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    domain = domain_id(ns.domain_id)
    lock, real = [], []
    if not ns.no_lockstep:
        for move in ns.moves:
            for rate in LOCKSTEP_RATES:
                cases = [(d, None) for d in LOCKSTEP_DELAYS[rate]] + [(d, GUARD_OFF)
                                                                for d in GUARD_OFF_DELAYS]
                for (sd, cd), servo in cases:
                    name = (f'lockstep-{move}-{rate:g}hz-state{sd * 1e3:g}ms-'
                            f'command{cd * 1e3:g}ms' + ('-guard-off' if servo else ''))
                    r = run_cell(move, 'lockstep', rate, out, name, domain, ns.reuse,
                                 state_delay=sd, command_delay=cd, servo=servo)
                    print(f'starvation: {name}: path {_fmt(r["path_deviation_mm"], ".3g")} mm, '
                          f'peak {_fmt(r["peak_over_vmax"], ".3f")} V_max, met {r["met"]}',
                          flush=True)
                    lock.append(r)
    if not ns.no_realtime:
        for move in ns.moves:
            for rate in ns.rates:
                for loads in LOADS:
                    for k in range(ns.runs):
                        name = f'realtime-{move}-{rate:g}hz-{loads}loads-run{k + 1}'
                        r = run_cell(move, 'realtime', rate, out, name, domain, ns.reuse,
                                     loads=loads)
                        print(f'starvation: {name}: path '
                              f'{_fmt(r["path_deviation_mm"], ".3g")} mm, peak '
                              f'{_fmt(r["peak_over_vmax"], ".3f")} V_max, delay p99 '
                              f'{_fmt(r["delay_p99_ms"], ".3g")} ms, holds '
                              f'{_holds(r["holds"])}, met {r["met"]}', flush=True)
                        real.append(r)
    fig = figure(real, lock, out / 'starvation.png')
    guarded = [r for r in real + lock if r['guard']]
    met = sum(r['met'] for r in guarded)
    key = [r for r in lock if r['servo_rate_hz'] == 1000.0 and r['state_delay_ms'] == 10.0
           and r['command_delay_ms'] == 0.0 and r['guard']]
    key_met = all(r['arrived'] and r['path_deviation_mm'] is not None
                  and r['path_deviation_mm'] <= LOCKSTEP_1KHZ_10MS_PATH_MM for r in key)
    lines = ['# The servo under delay: a starved machine and injected delays', '',
             'Written by `make demo-starvation` (`python -m puma_osc.studies.starvation`); '
             'definitions in puma_osc/studies/starvation.py, the guard in '
             'puma_osc/control/delay.py and docs/servo-level.md.', '',
             f'Targets for every run with the guard on: peak tool speed <= '
             f'{TARGETS["peak_over_vmax"]:g} V_max, path deviation <= '
             f'{TARGETS["path_deviation_mm"]:g} mm, no torque saturation, and the goal arrived '
             f'(final error <= {TARGETS["final_error_mm"]:g} mm) or the servo slowed or held and '
             f'said why. Met: {met} of {len(guarded)} runs. Lockstep at 1 kHz with 10 ms of '
             f'injected joint-state delay: path <= {LOCKSTEP_1KHZ_10MS_PATH_MM:g} mm and arrived: '
             f'{"met" if key_met else "NOT met"}.', '']
    if lock:
        lines += ['## Lockstep, injected delay', '',
                  'Deterministic, without load. "guard off": the servo with `delay_guard: false`'
                  ' and `overspeed_monitor: false`.', ''] + lockstep_table(lock) + ['']
    if real:
        lines += ['## Real time, busy loops beside the graph', '',
                  f'{ns.runs} runs a cell, the parameter level at {PARAMETER_RATE_HZ:g} Hz. '
                  "Delay: the joint state's age when its torque was published, as the servo "
                  'measured it. Sim overruns: the physics fell behind the wall clock (the '
                  'machine stalled or was starved).', ''] + realtime_summary(real) + ['']
    missed = failures(real + lock)
    lines += ['## Runs that miss a target', ''] + (missed or ['None.']) + ['']
    lines += [f'![starvation]({fig.name})', '']
    (out / 'starvation.md').write_text('\n'.join(lines))
    (out / 'starvation.json').write_text(json.dumps(analysis.json_ready(
        {'generated_by': 'python -m puma_osc.studies.starvation', 'targets': TARGETS,
         'lockstep_1khz_10ms_path_mm': LOCKSTEP_1KHZ_10MS_PATH_MM, 'runs_per_cell': ns.runs,
         'met': met, 'of': len(guarded), 'lockstep_1khz_10ms_met': key_met,
         'lockstep': lock, 'realtime': real}), indent=1) + '\n')
    print(f'starvation: {met} of {len(guarded)} guarded runs meet the targets; wrote '
          f'{out / "starvation.md"}, starvation.json and {fig.name}')
    return 0 if met == len(guarded) and key_met else 1


if __name__ == '__main__':
    sys.exit(main())

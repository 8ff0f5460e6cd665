"""``python -m puma_osc.studies.rates``: the paper move at servo rates from 50 Hz to 1 kHz.

    python -m puma_osc.studies.rates [--out results/rates] [--no-realtime] [--reuse]

The paper ran its servo at 100 Hz and the parameter level at 50 Hz. This runs the paper
experiment in lockstep with the servo at each rate of ``RATES`` (the lockstep control period
follows the servo's rate; the parameter level keeps 50 Hz, ``PARAMETER_RATE_HZ``), with
sliding and velocity PD, then in real time at ``REALTIME_RATES`` (the parameter level at
100 Hz there), and writes OUT/rates.md (the tables), OUT/rates.json and OUT/rates.png (path
deviation, final error, overshoot, torque variation and the layer's margin against the rate).

Real-time columns, from the bag: the servo's achieved rate (its /osc/state ticks over the
stamps' span), the tick jitter (|interval - period| of consecutive /joint_torques as the recorder
received them: an upper bound, the recorder's own delays included), the joint state -> torque
latency (receive time at the recorder minus the stamp it answers: also an upper bound; the
stamps are the physics steps' times, so time the sim dropped at an overrun counts in it), the
ticks the servo held during the move, the sim's overruns in the run (its /sim/stats), and the
stamp consistency (``analysis.metrics.stamp_consistency``: d(nu)/dt over the stamps against
the servo's nu_dot in the cruise). Targets at 1 kHz: achieved rate >= 99.5 %, latency p50
<= 1 ms, no hold during the move.
"""

import argparse
import json
from pathlib import Path
import sys

import numpy as np
import yaml

from puma_osc.analysis import metrics as analysis
from puma_osc.analysis.plots import save
from puma_osc.experiment.runs import (
    analyse_bag,
    domain_id,
    experiment_window_s,
    run_bringup,
)
from puma_osc.ros import bag as rbag

RATES = (50.0, 100.0, 250.0, 500.0, 1000.0)
"""[Hz] the servo rates run in lockstep."""
REALTIME_RATES = (500.0, 1000.0)
"""[Hz] the servo rates run in real time."""
CONTROLLERS = ('sliding', 'velocity_pd')
PARAMETER_RATE_HZ = 50.0
"""[Hz] the parameter level in the lockstep runs (the paper's)."""
REALTIME_PARAMETER_RATE_HZ = 100.0
"""[Hz] the parameter level in the real-time runs at 500 Hz and 1 kHz."""
TARGET_RATE_FRACTION = 0.995
TARGET_LATENCY_P50_MS = 1.0


def _scenario(rate: float, param_rate: float) -> dict:
    return {'description': f'servo at {rate:g} Hz, parameter level at {param_rate:g} Hz',
            'servo': {'rate_hz': float(rate)}, 'parameter': {'rate_hz': float(param_rate)}}


def realtime_figures(bag: Path, period_s: float) -> dict:
    """Jitter of the torque stream as the recorder received it."""
    msgs = rbag.read_topics(bag, ['/joint_torques'])['/joint_torques']
    t = np.array([m.log_time_ns for m in msgs], dtype=np.int64) * 1e-9
    jitter_ms = np.abs(np.diff(t) - period_s) * 1e3 if len(t) > 1 else np.zeros(0)
    return {'jitter_p50_ms': float(np.median(jitter_ms)) if jitter_ms.size else None,
            'jitter_p99_ms': float(np.percentile(jitter_ms, 99)) if jitter_ms.size else None}


def run_case(rate: float, mode: str, out: Path, domain_id: int, reuse: bool,
             param_rate: float = None) -> list:
    if param_rate is None:
        param_rate = PARAMETER_RATE_HZ if mode == 'lockstep' else REALTIME_PARAMETER_RATE_HZ
    cdir = out / 'bags' / f'{mode}-{rate:g}hz-parameter-{param_rate:g}hz'
    controllers = CONTROLLERS if mode == 'lockstep' else ('sliding',)
    if not (reuse and all((cdir / 'bags' / c / 'metadata.yaml').exists()
                          for c in controllers)):
        cdir.mkdir(parents=True, exist_ok=True)
        scen = cdir / 'scenario.yaml'
        scen.write_text(f'# rate_study: {mode} at {rate:g} Hz\n'
                        + yaml.safe_dump(_scenario(rate, param_rate), sort_keys=False))
        for attempt in ('bringup.log', 'bringup-retry.log'):
            _, failed = run_bringup(scen, cdir, list(controllers), domain_id, cdir / attempt,
                                    mode=mode)
            if not failed:
                break
    rows = []
    for c in controllers:
        bag = cdir / 'bags' / c
        m, series = analyse_bag(bag, c, 0.381, mode=mode,
                                window_s=experiment_window_s())
        m['servo_rate_set_hz'], m['parameter_rate_set_hz'] = rate, param_rate
        m['s_over_phi_after_reaching'] = m.get('s_over_phi_after_reaching')
        if mode == 'realtime':
            m.update(realtime_figures(bag, 1.0 / rate))
            m['holds_in_move'] = analysis.holds_in_move(series)
            m['stamp_consistency'] = analysis.stamp_consistency(series)
        rows.append(m)
    return rows


def _fmt(v, fmt):
    return '-' if v is None else format(v, fmt)


def lockstep_table(rows) -> list:
    out = ['| servo [Hz] | parameter [Hz] | controller | path dev. [mm] | final err. [mm] | '
           'overshoot [mm] | torque TV [N m/s] | s/phi after reaching | settle [s] | peak tau2 '
           '[N m] |', '|' + '---|' * 10]
    for r in rows:
        out.append(
            f'| {r["servo_rate_set_hz"]:g} | {r["parameter_rate_set_hz"]:g} | {r["controller"]} | '
            f'{_fmt(1e3 * r["path_deviation_max_m"], ".3g")} | '
            f'{_fmt(1e3 * r["final_error_m"], ".2g")} | {_fmt(1e3 * r["overshoot_m"], ".3g")} | '
            f'{_fmt(r["torque_total_variation_nm_per_s"], ".3g")} | '
            f'{_fmt(r["s_over_phi_after_reaching"], ".3f")} | {_fmt(r["settle_time_s"], ".2f")}'
            f' | {_fmt(r["peak_torque_nm"][1], ".0f")} |')
    return out


def realtime_table(rows) -> list:
    out = ['| servo [Hz] | achieved [Hz] | of the set rate | parameter [Hz] | jitter p50 / p99 '
           '[ms] | latency p50 / p99 [ms] | holds in the move | sim overruns / largest lag [ms] | '
           'path dev. [mm] | s/phi after reaching | stamp consistency |', '|' + '---|' * 11]
    for r in rows:
        achieved = r['servo_rate_hz']
        frac = None if achieved is None else achieved / r['servo_rate_set_hz']
        out.append(
            f'| {r["servo_rate_set_hz"]:g} | {_fmt(achieved, ".1f")} | {_fmt(frac, ".2%")} | '
            f'{_fmt(r["parameter_rate_hz"], ".1f")} | {_fmt(r["jitter_p50_ms"], ".3f")} / '
            f'{_fmt(r["jitter_p99_ms"], ".3f")} | {_fmt(r["latency_p50_ms"], ".3f")} / '
            f'{_fmt(r["latency_p99_ms"], ".3f")} | {r["holds_in_move"]} | '
            f'{_fmt(r["sim_overruns"], "d")} / {_fmt(r["sim_max_lag_ms"], ".1f")} | '
            f'{_fmt(1e3 * r["path_deviation_max_m"], ".3g")} | '
            f'{_fmt(r["s_over_phi_after_reaching"], ".3f")} | '
            f'{_fmt(r.get("stamp_consistency"), ".2%")} |')
    return out


FLOOR_MM = 1e-6
"""[mm] final errors below this (machine precision: ~1e-9 mm here) are drawn at it."""


def figure(rows, path: Path) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    panels = (('path_deviation_max_m', 'path deviation [mm]', 1e3),
              ('final_error_m', f'final error [mm] (<= {FLOOR_MM:g} drawn at it)', 1e3),
              ('overshoot_m', 'overshoot along the line [mm]', 1e3),
              ('torque_total_variation_nm_per_s', 'torque variation [N m/s]', 1.0),
              ('s_over_phi_after_reaching', 'max |s|/phi after reaching [-]', 1.0),
              ('settle_time_s', 'settled to 1 mm after [s]', 1.0))
    fig, axes = plt.subplots(2, 3, figsize=(14, 7))
    for ax, (key, label, scale) in zip(axes.flat, panels, strict=True):
        for c in CONTROLLERS:
            base = [r for r in rows if r['controller'] == c and r.get(key) is not None
                    and r['parameter_rate_set_hz'] == PARAMETER_RATE_HZ]
            fast = [r for r in rows if r['controller'] == c and r.get(key) is not None
                    and r['parameter_rate_set_hz'] != PARAMETER_RATE_HZ]
            for group, style, tag in ((base, 'o-', ''), (fast, 's', ' (parameter 100 Hz)')):
                if not group:
                    continue
                x = [r['servo_rate_set_hz'] for r in group]
                y = np.array([r[key] for r in group]) * scale
                if key == 'final_error_m':
                    y = np.maximum(y, FLOOR_MM)
                ax.plot(x, y, style, label=c + tag)
        ax.set_xscale('log')
        if key == 'final_error_m':
            ax.set_yscale('log')
        ax.set_xlabel('servo rate [Hz]')
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle('The paper move in lockstep at servo rates from 50 Hz to 1 kHz (parameter '
                 f'level at {PARAMETER_RATE_HZ:g} Hz unless marked)')
    return save(fig, path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='rate_study', description=__doc__.split('\n')[0])
    ap.add_argument('--out', default='results/rates')
    ap.add_argument('--no-realtime', action='store_true', help='lockstep only')
    ap.add_argument('--reuse', action='store_true', help='reuse existing bags')
    ap.add_argument('--domain-id', type=int)
    ns = ap.parse_args(argv)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    domain = domain_id(ns.domain_id)
    lock, real = [], []
    for rate in RATES:
        print(f'rate_study: lockstep, servo at {rate:g} Hz', flush=True)
        lock += run_case(rate, 'lockstep', out, domain, ns.reuse)
    print(f'rate_study: lockstep, servo at {RATES[-1]:g} Hz, parameter level at '
          f'{REALTIME_PARAMETER_RATE_HZ:g} Hz', flush=True)
    lock += run_case(RATES[-1], 'lockstep', out, domain, ns.reuse, REALTIME_PARAMETER_RATE_HZ)
    if not ns.no_realtime:
        for rate in REALTIME_RATES:
            print(f'rate_study: real time, servo at {rate:g} Hz', flush=True)
            real += run_case(rate, 'realtime', out, domain, ns.reuse)
    fig = figure(lock, out / 'rates.png')
    lines = ['# Servo rates from 50 Hz to 1 kHz', '',
             'Written by `make demo-rates` (`python -m puma_osc.studies.rates`): the paper '
             'experiment, one bringup per rate. Definitions: puma_osc/studies/rates.py and '
             'puma_osc/analysis/metrics.py.', '', '## Lockstep', ''] + lockstep_table(lock)
    if real:
        lines += ['', '## Real time', '',
                  f'Targets at 1 kHz: achieved rate >= {TARGET_RATE_FRACTION:.1%}, latency p50 '
                  f'<= {TARGET_LATENCY_P50_MS:g} ms, no hold during the move. Jitter and latency '
                  'are measured at the recorder (upper bounds). Stamp consistency: median '
                  '|d(nu)/dt over the stamps - nu_dot| / |nu_dot| in the cruise.', '']
        lines += realtime_table(real)
    lines += ['', f'![rates]({fig.name})', '']
    (out / 'rates.md').write_text('\n'.join(lines))
    (out / 'rates.json').write_text(json.dumps(analysis.json_ready(
        {'lockstep': lock, 'realtime': real}), indent=1) + '\n')
    print(f'rate_study: wrote {out / "rates.md"}, rates.json and {fig.name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

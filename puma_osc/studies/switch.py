"""``python -m puma_osc.studies.switch``: the velocity-saturation switch, variant by variant.

    python -m puma_osc.studies.switch [--out results/switch] [--realtime] [--reuse]

The paper's velocity scaling nu = min(1, V_max / (lambda |x~|)) (eq. 15) has a kink where
lambda |x~| = V_max: nudot steps there (from lambda to 0 on a straight approach), and so does
uhat (eq. 19) by lambda V_max. The paper smooths it with a second-order filter; where the filter
sits decides what it costs. Our default removes the step at its source: a C^1 speed profile
(``switch_band``) whose nudot is continuous and exact, with no filter. This tool runs the paper
experiment (lockstep, sliding) for each variant of ``VARIANTS`` (a servo override each), and,
with --realtime, the paper's filtered switch and the default in real time, and writes
OUT/switch.md (the comparison table), OUT/switch.json and OUT/switch.png (s_Z / phi_Z and
uhat_Z around the switch).

Columns (every value measured on the run; definitions in ``puma_osc.analysis.metrics`` and here):
s/phi after reaching (``s_over_phi_after_reaching``: the layer's margin once the reaching
transient is over), cruise / V_max, overshoot, peak |uhat| on the position axes, the largest step
of u between two ticks on the position axes, the torque total variation per second and the
settling time.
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

VARIANTS = {
    'paper_filter_sigma': {'switch_band': 0.0, 'filter_on': 'sigma'},
    'paper_filter_nu_dot': {'switch_band': 0.0, 'filter_on': 'nu_dot'},
    'paper_no_filter': {'switch_band': 0.0, 'filter_on': 'none'},
    'c1_profile': {'switch_band': 0.5, 'filter_on': 'none'},
    'c1_profile_filter_sigma': {'switch_band': 0.5, 'filter_on': 'sigma'},
}
"""Servo overrides of each variant; ``c1_profile`` is the servo's default (config/servo.yaml)."""
REALTIME = ('paper_filter_sigma', 'c1_profile')
MARGIN_TARGET = 0.8
"""The margin the default must keep: max |s_i| / phi_i after the entry <= 0.8."""
WINDOW_S = (0.6, 1.1)
"""[s] the time window the figure shows (the switch of the paper move is near 0.8 s)."""


def switch_metrics(series: analysis.ServoSeries) -> dict:
    """Peak |uhat| and the largest step of u between consecutive tracking ticks on the
    position axes [m/s^2], over the goal segment."""
    k0 = analysis.goal_segment(series.column('goal_seq'))
    pos = analysis.position_axes(series.m)
    tracking = series.column('status')[k0:] == 0
    u_hat = series.fields['u_hat'][k0:][tracking][:, pos]
    u = series.fields['u'][k0:][tracking][:, pos]
    return {'peak_u_hat_mps2': float(np.abs(u_hat).max()),
            'max_u_step_mps2': float(np.abs(np.diff(u, axis=0)).max())}


def run_variant(name: str, mode: str, out: Path, domain_id: int, reuse: bool) -> tuple:
    """One bringup of the paper experiment with the variant's servo overrides."""
    vdir = out / 'bags' / f'{name}-{mode}'
    bag = vdir / 'bags' / 'sliding'
    if not (reuse and (bag / 'metadata.yaml').exists()):
        vdir.mkdir(parents=True, exist_ok=True)
        scen = vdir / 'scenario.yaml'
        scen.write_text(f'# switch_study variant {name}\n'
                        + yaml.safe_dump({'description': f'switch variant {name}',
                                          'servo': VARIANTS[name]}, sort_keys=False))
        for attempt in ('bringup.log', 'bringup-retry.log'):
            _, failed = run_bringup(scen, vdir, ['sliding'], domain_id, vdir / attempt,
                                    mode=mode)
            if not failed:
                break
    metrics, series = analyse_bag(bag, 'sliding', 0.381, mode=mode,
                                   window_s=experiment_window_s())
    metrics.update(switch_metrics(series))
    metrics['variant'], metrics['overrides'] = name, VARIANTS[name]
    return metrics, series


def _fmt(v, fmt):
    return '-' if v is None else format(v, fmt)


def table(rows) -> list:
    head = ('| variant | mode | s/phi after reaching | cruise / V_max | overshoot [mm] | peak '
            '|uhat| [m/s^2] | largest step of u [m/s^2] | torque TV [N m/s] | settle [s] |')
    out = [head, '|' + '---|' * 9]
    for r in rows:
        out.append(
            f'| {r["variant"]} | {r["mode"]} | {_fmt(r["s_over_phi_after_reaching"], ".3f")} | '
            f'{_fmt(r["cruise_speed_ratio"], ".4f")} | {_fmt(1e3 * r["overshoot_m"], ".3f")} | '
            f'{_fmt(r["peak_u_hat_mps2"], ".3g")} | {_fmt(r["max_u_step_mps2"], ".3g")} | '
            f'{_fmt(r["torque_total_variation_nm_per_s"], ".3g")} | '
            f'{_fmt(r["settle_time_s"], ".2f")} |')
    return out


def figure(curves: dict, path: Path) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    z = 1
    for name, s in curves.items():
        k0 = analysis.goal_segment(s.column('goal_seq'))
        t = analysis.relative_time(s.stamp_ns[k0:], s.stamp_ns[k0])
        sel = (t >= WINDOW_S[0]) & (t <= WINDOW_S[1])
        phi = s.fields['phi'][k0:, z]
        with np.errstate(divide='ignore', invalid='ignore'):
            ratio = np.where(phi > 0, s.fields['s'][k0:, z] / phi, np.nan)
        a.plot(t[sel], ratio[sel], label=name)
        b.plot(t[sel], s.fields['u_hat'][k0:, z][sel], label=name)
    for y in (MARGIN_TARGET, -MARGIN_TARGET):
        a.axhline(y, color='0.5', ls=':', lw=1)
    a.axhline(1.0, color='k', lw=0.8)
    a.axhline(-1.0, color='k', lw=0.8)
    a.set_ylabel('s_Z / phi_Z [-]')
    a.set_title('the velocity-saturation switch: s inside the layer (dotted: the 0.8 margin)')
    a.legend(fontsize=8)
    b.set_ylabel('uhat_Z [m/s^2]')
    b.set_xlabel('t since the goal [s]')
    b.grid(alpha=0.3)
    a.grid(alpha=0.3)
    return save(fig, path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='switch_study', description=__doc__.split('\n')[0])
    ap.add_argument('--out', default='results/switch')
    ap.add_argument('--realtime', action='store_true',
                    help=f'also run {", ".join(REALTIME)} in real time')
    ap.add_argument('--reuse', action='store_true', help='reuse existing bags')
    ap.add_argument('--domain-id', type=int)
    ns = ap.parse_args(argv)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    domain = domain_id(ns.domain_id)
    runs = [(v, 'lockstep') for v in VARIANTS]
    if ns.realtime:
        runs += [(v, 'realtime') for v in REALTIME]
    rows, curves = [], {}
    for name, mode in runs:
        print(f'switch_study: {name} ({mode})', flush=True)
        m, s = run_variant(name, mode, out, domain, ns.reuse)
        rows.append(m)
        if mode == 'lockstep':
            curves[name] = s
        print(f'    s/phi after reaching {_fmt(m["s_over_phi_after_reaching"], ".3f")}, cruise '
              f'{_fmt(m["cruise_speed_ratio"], ".4f")}, overshoot '
              f'{_fmt(1e3 * m["overshoot_m"], ".3f")} mm', flush=True)
    fig = figure(curves, out / 'switch.png')
    lines = ['# The velocity-saturation switch', '',
             'Written by `make demo-switch` (`python -m puma_osc.studies.switch`): the paper '
             'experiment with sliding, one run per variant (servo overrides in switch.json). '
             f'Target: s/phi after reaching <= {MARGIN_TARGET:g}. Columns: puma_osc/studies/'
             'switch.py.', ''] + table(rows) + ['', f'![switch]({fig.name})', '']
    (out / 'switch.md').write_text('\n'.join(lines))
    (out / 'switch.json').write_text(json.dumps(analysis.json_ready({'runs': rows}), indent=1)
                                     + '\n')
    print(f'switch_study: wrote {out / "switch.md"}, switch.json and {fig.name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""``python -m puma_osc.studies.payload BAG [BAG ...]``: what a payload run shows, from its bags.

    python -m puma_osc.studies.payload run [--out results/payload] [--reuse] [--domain-id N]

``run``: the pick-up experiment (config/experiments/payload.yaml: the paper move down, 2 kg
attached at the bottom by the goal's ``before``, up, down again), sliding control, one bringup
per variant of ``VARIANTS`` (adaptation off and on in lockstep, on with the sim's measurement
noise in lockstep, on in real time); each bag analysed by ``pickup_metrics`` (the estimate
against the plant's payload over time, each move's distance from its line, speed against V_max,
torques), one figure per variant (``payload-<label>.png``), OUT/payload.json and OUT/payload.md
(the targets, ``TARGETS``, met or MISSED beside each figure). The learning time is counted from
the start of the move after the attachment (the motion the estimate has to follow), and also
given from the attachment (the stamp bringup saw when the sim had applied it).

For each bag (one run of the parameter level with ``adaptation: true``): the payload mass the
estimator published on /osc/estimate over time against the plant's (``--mass``, the sim's
``payload_mass``), the time until it stays within ``MASS_TOLERANCE`` of it, and from /osc/state
the path's distance from the straight start-goal line, the speed against V_max and the joint
torques; one figure per bag (``payload-<label>.png``) and ``payload.json``. Made for the
pick-up experiment (a payload attached during the run: the time is then counted from the
attachment, ``--attach-s``); testable on lockstep runs whose payload is there from the start
(the sim's ``payload_mass``).
"""

import argparse
import json
from pathlib import Path
import sys

import numpy as np

from puma_osc.analysis import metrics as analysis
from puma_osc.control import gains as G
from puma_osc.experiment.runs import domain_id, run_bringup
from puma_osc.ros.bag import read_topics
from puma_osc.ros.osc_msgs import decode_estimate

MASS_TOLERANCE = 0.05
"""[-] the mass estimate counts as learnt once it stays within this fraction of the truth."""
EXPERIMENT = 'payload'
"""config/experiments/payload.yaml, the pick-up experiment."""
NOISE = {'velocity_noise_std': 5e-3, 'effort_noise_std': 1.0, 'noise_seed': 1}
"""The sim's measurement noise of the noisy variant: joint velocities [rad/s], efforts [N m]."""
VARIANTS = (
    # label, mode, scenario (per-node overrides)
    ('lockstep-adaptation-off', 'lockstep', {'parameter': {'adaptation': False}}),
    ('lockstep-adaptation-on', 'lockstep', {'parameter': {'adaptation': True}}),
    ('lockstep-adaptation-on-noise', 'lockstep', {'parameter': {'adaptation': True},
                                                  'sim': dict(NOISE)}),
    ('realtime-adaptation-on', 'realtime', {'parameter': {'adaptation': True}}),
)
TARGETS = {
    'learn_s': 0.2,  # [s] of the move after the pick-up until the mass stays within 5 %
    'next_path_m': 1e-3,  # [m] the move after the pick-up: distance from its line
    'noise_path_m': 1.5e-3,  # [m] with noise: every move after the pick-up
    'noise_final_m': 0.2e-3,  # [m] with noise: the last move's final error
}
"""The pick-up's targets (adaptive variants; the noise ones for the noisy variant)."""
FIGURE_DPI = 110
"""[dots/in] of the pick-up's figures."""



def _path_and_speed(ax, traces, vmax: float, deviation_label: str):
    """The two panels every payload figure has: the distance from the line [mm] and the
    speed against V_max."""
    ax[0, 1].plot(traces['t'], 1e3 * traces['deviation'])
    ax[0, 1].set_ylabel(deviation_label)
    ax[1, 0].plot(traces['t'], traces['speed'] / vmax)
    ax[1, 0].axhline(1.0, color='k', ls=':')
    ax[1, 0].set_ylabel('speed / V_max')

def time_to_learn(t: np.ndarray, mass: np.ndarray, truth: float, after_s: float = 0.0,
                  tolerance: float = MASS_TOLERANCE):
    """Seconds from ``after_s`` until ``mass`` stays within ``tolerance`` of ``truth`` to the
    end (None if it is not within at the end)."""
    sel = t >= after_s
    t, mass = t[sel], mass[sel]
    if not t.size:
        return None
    inside = np.abs(mass - truth) <= tolerance * max(truth, 1e-9)
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return float((t[outside[-1] + 1] if outside.size else t[0]) - after_s)


def line_deviation(x: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Distance of each point of x (n, 2) from the line start-goal [m]."""
    d = (goal - start) / np.linalg.norm(goal - start)
    rel = x - start
    return np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)


def payload_metrics(estimates: list, series, truth_mass: float, vmax: float,
                    attach_s: float = 0.0) -> tuple:
    """(metrics, traces) of one run: ``estimates`` the decoded /osc/estimate records,
    ``series`` its /osc/state ServoSeries."""
    t_e = np.array([e['stamp'] for e in estimates], dtype=float) * 1e-9
    mass = np.array([e['theta'][0] for e in estimates])
    std = np.array([e['std'][0] for e in estimates])
    k0 = analysis.goal_segment(series.column('goal_seq'))
    t = analysis.relative_time(series.stamp_ns[k0:], series.stamp_ns[k0])
    pos = analysis.position_axes(series.m)
    x = series.fields['x'][k0:][:, pos]
    dev = line_deviation(x, x[0], series.fields['x_goal'][k0][pos])
    speed = np.linalg.norm(series.fields['xdot'][k0:][:, pos], axis=1)
    tau = series.fields['tau'][k0:]
    metrics = {'truth_mass_kg': truth_mass,
               'final_mass_kg': float(mass[-1]) if mass.size else None,
               'final_mass_std_kg': float(std[-1]) if std.size else None,
               'time_to_learn_s': time_to_learn(t_e, mass, truth_mass, attach_s),
               'path_deviation_max_m': float(dev.max()),
               'peak_speed_over_vmax': float(speed.max() / vmax),
               'peak_torque_nm': np.abs(tau).max(axis=0).tolist(),
               'updates': int(estimates[-1]['updates'][0]) if estimates else 0}
    traces = {'t_estimate': t_e, 'mass': mass, 'mass_std': std, 't': t, 'deviation': dev,
              'speed': speed, 'tau': tau}
    return metrics, traces


def figure(traces: dict, metrics: dict, path: Path, vmax: float, title: str) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from puma_osc.analysis import plots
    fig, ax = plt.subplots(2, 2, figsize=(10.0, 6.4), dpi=FIGURE_DPI)
    a = ax[0, 0]
    a.plot(traces['t_estimate'], traces['mass'], label='estimate')
    a.fill_between(traces['t_estimate'], traces['mass'] - 2 * traces['mass_std'],
                   traces['mass'] + 2 * traces['mass_std'], alpha=0.2)
    a.axhline(metrics['truth_mass_kg'], color='k', ls=':', label='plant')
    a.set_ylabel('payload mass [kg]')
    a.set_ylim(-0.25 * metrics['truth_mass_kg'], 1.5 * metrics['truth_mass_kg'])
    a.legend(fontsize=8)
    _path_and_speed(ax, traces, vmax, 'distance from the line [mm]')
    ax[1, 1].plot(traces['t'], traces['tau'])
    ax[1, 1].set_ylabel('joint torques [N m]')
    for a in ax.ravel():
        a.set_xlabel('time from the goal [s]')
        a.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=11)
    return plots.save(fig, path, FIGURE_DPI)


def pickup_metrics(estimates: list, series, truth_mass: float, vmax: float, attach_ns: int,
                   until_ns: 'int | None' = None) -> tuple:
    """(metrics, traces) of one pick-up run: ``estimates`` the decoded /osc/estimate records,
    ``series`` its /osc/state ServoSeries, ``attach_ns`` the stamp the payload was on by,
    ``until_ns`` the run record's recorded_until_ns. Per move (``analysis.goal_segments``):
    the largest distance from its start-goal line, the peak speed; the learning time from the
    start of the first move that starts after ``attach_ns``."""
    if until_ns is not None:
        series = analysis.up_to(series, until_ns)
        estimates = [e for e in estimates if int(e['stamp']) <= until_ns]
    segments = analysis.goal_segments(series.column('goal_seq'))
    if not segments:
        raise analysis.AnalysisError('no goal in the run')
    t0 = int(series.stamp_ns[segments[0][1]])
    pos = analysis.position_axes(series.m)
    x = series.fields['x'][:, pos]
    speed = np.linalg.norm(series.fields['xdot'][:, pos], axis=1)
    moves, deviation = [], np.full(series.stamp_ns.size, np.nan)
    for seq, k0, k1 in segments:
        dev = line_deviation(x[k0:k1], x[k0], series.fields['x_goal'][k0][pos])
        deviation[k0:k1] = dev
        moves.append({'goal_seq': seq, 'start_s': float((int(series.stamp_ns[k0]) - t0) * 1e-9),
                      'after_pickup': int(series.stamp_ns[k0]) >= attach_ns,
                      'path_deviation_max_m': float(dev.max()),
                      'peak_speed_over_vmax': float(speed[k0:k1].max() / vmax),
                      'final_error_m': float(np.linalg.norm(
                          series.fields['x_tilde'][k1 - 1][pos]))})
    after = [m for m in moves if m['after_pickup']]
    t_e = analysis.relative_time([int(e['stamp']) for e in estimates], t0)
    mass = np.array([e['theta'][0] for e in estimates])
    attach_s = (attach_ns - t0) * 1e-9
    move_s = after[0]['start_s'] if after else None
    metrics = {
        'truth_mass_kg': truth_mass, 'attach_s': attach_s, 'moves': moves,
        'final_mass_kg': float(mass[-1]) if mass.size else None,
        'learn_from_move_s': None if move_s is None else time_to_learn(t_e, mass, truth_mass,
                                                                       move_s),
        'learn_from_attach_s': time_to_learn(t_e, mass, truth_mass, attach_s),
        'next_path_deviation_m': after[0]['path_deviation_max_m'] if after else None,
        'after_path_deviation_m': max((m['path_deviation_max_m'] for m in after), default=None),
        'final_error_m': moves[-1]['final_error_m'],
        'peak_speed_over_vmax': float(max(m['peak_speed_over_vmax'] for m in moves)),
        'peak_torque_nm': np.abs(series.fields['tau']).max(axis=0).tolist(),
        'updates': int(estimates[-1]['updates'][0]) if estimates else 0}
    traces = {'t_estimate': t_e, 'mass': mass,
              'mass_std': np.array([e['std'][0] for e in estimates]),
              't': analysis.relative_time(series.stamp_ns, t0), 'deviation': deviation,
              'speed': speed, 'tau': series.fields['tau'], 'moves': moves}
    return metrics, traces


def pickup_figure(traces: dict, metrics: dict, path: Path, vmax: float, title: str) -> Path:
    """Four panels over the time from the first goal: the mass estimate (+-2 std) against the
    plant's payload, each move's distance from its line, speed / V_max, joint torques."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from puma_osc.analysis import plots
    fig, ax = plt.subplots(2, 2, figsize=(11.0, 6.8), dpi=FIGURE_DPI, sharex=True)
    t_e, mass, std = traces['t_estimate'], traces['mass'], traces['mass_std']
    a = ax[0, 0]
    a.plot(t_e, mass, label='estimate')
    a.fill_between(t_e, mass - 2 * std, mass + 2 * std, alpha=0.2, label='+-2 std')
    t_end = float(traces['t'][-1])
    a.step([min(0.0, metrics['attach_s']), metrics['attach_s'], t_end],
           [0.0, metrics['truth_mass_kg'], metrics['truth_mass_kg']], where='post', color='k',
           ls=':', label='plant')
    a.set_ylabel('payload mass [kg]')
    a.set_ylim(-0.25 * metrics['truth_mass_kg'], 1.5 * metrics['truth_mass_kg'])
    a.legend(fontsize=8)
    _path_and_speed(ax, traces, vmax, "distance from the move's line [mm]")
    ax[1, 1].plot(traces['t'], traces['tau'][:, [1, 2, 4]], lw=0.9)
    ax[1, 1].legend(['tau_2', 'tau_3', 'tau_5'], fontsize=8)
    ax[1, 1].set_ylabel('joint torques [N m]')
    for a in ax.ravel():
        for m in traces['moves']:
            a.axvline(m['start_s'], color='0.6', lw=0.6)
        a.axvline(metrics['attach_s'], color='r', lw=0.8, ls='--')
        a.grid(True, alpha=0.3)
    for a in ax[1]:
        a.set_xlabel('time from the first goal [s] (grey: a move starts; red: 2 kg attached)')
    fig.suptitle(title, fontsize=11)
    return plots.save(fig, path, FIGURE_DPI)


def checks(label: str, m: dict) -> list:
    """``[(what, value, target, met)]`` of one variant (none for adaptation off: the
    baseline)."""
    if 'adaptation-off' in label:
        return []
    learn, nxt = m['learn_from_move_s'], m['next_path_deviation_m']
    out = [(f'mass within {100 * MASS_TOLERANCE:g} % after [s of the next move]', learn,
            TARGETS['learn_s'], learn is not None and learn <= TARGETS['learn_s']),
           ('next move: path deviation [mm]', _mm(nxt), 1e3 * TARGETS['next_path_m'],
            nxt is not None and nxt <= TARGETS['next_path_m'])]
    if 'noise' in label:
        after, final = m['after_path_deviation_m'], m['final_error_m']
        out += [('moves after the pick-up: path deviation [mm]', _mm(after),
                 1e3 * TARGETS['noise_path_m'],
                 after is not None and after <= TARGETS['noise_path_m']),
                ('final error [mm]', _mm(final), 1e3 * TARGETS['noise_final_m'],
                 final <= TARGETS['noise_final_m'])]
    return out


def _mm(v):
    return None if v is None else 1e3 * v


def _fmt(v, fmt='.3g'):
    return 'never' if v is None else format(v, fmt)


def report(results: dict) -> list:
    """payload.md's lines: per variant its figures, then its targets with met or MISSED."""
    lines = ['# The pick-up experiment', '',
             'Written by `make demo-payload` (`python -m puma_osc.studies.payload run`): '
             'config/experiments/payload.yaml, sliding control, one bringup per variant. '
             'Definitions: puma_osc/studies/payload.py.', '',
             '| variant | final mass [kg] | within 5 % after: the next move / the attach [s] '
             '| path dev. per move [mm] | final err. [mm] | peak speed / V_max |',
             '|---|---|---|---|---|---|']
    for label, m in results.items():
        devs = ' / '.join(_fmt(1e3 * mv['path_deviation_max_m']) for mv in m['moves'])
        lines.append(f'| {label} | {_fmt(m["final_mass_kg"], ".4g")} | '
                     f'{_fmt(m["learn_from_move_s"], ".3f")} / '
                     f'{_fmt(m["learn_from_attach_s"], ".3f")} | {devs} | '
                     f'{_fmt(1e3 * m["final_error_m"], ".3g")} | '
                     f'{m["peak_speed_over_vmax"]:.3f} |')
    for label, m in results.items():
        lines += ['', f'## {label}', '', f'![{label}](payload-{label}.png)', '']
        rows = checks(label, m)
        if not rows:
            lines.append('No target: the baseline (the estimate stays the nominal robot).')
            continue
        lines += ['| target | measured | limit | |', '|---|---|---|---|']
        lines += [f'| {what} | {_fmt(v)} | <= {lim:g} | {"met" if ok else "MISSED"} |'
                  for what, v, lim, ok in rows]
    return lines + ['']


def pickup_mass(experiment: str = EXPERIMENT) -> float:
    """[kg] the payload the experiment's goals attach (their ``before``'s
    ``sim: payload_attached_mass``; the last one given)."""
    import yaml

    from puma_osc.ros.paths import config_path
    doc = yaml.safe_load(config_path('experiments', f'{experiment}.yaml').read_text())
    masses = [float(g['before']['sim']['payload_attached_mass']) for g in doc['goals']
              if 'payload_attached_mass' in ((g.get('before') or {}).get('sim') or {})]
    if not masses:
        raise analysis.AnalysisError(f'{experiment}: no goal attaches a payload')
    return masses[-1]


def analyse_variant(cdir: Path, vmax: float = G.V_MAX) -> tuple:
    """(metrics, traces) of the variant run in ``cdir`` (its bag and run record)."""
    from puma_osc.analysis.analyze import LoadedBag
    bag = cdir / 'bags' / 'sliding'
    record = json.loads((cdir / 'bags' / 'sliding.run.json').read_text())
    applied = record.get('before_applied_ns') or []
    if not applied:
        raise analysis.AnalysisError(f'{cdir}: the run record has no before_applied_ns')
    estimates = [decode_estimate(m.msg) for m in
                 read_topics(bag, ['/osc/estimate'])['/osc/estimate']]
    return pickup_metrics(estimates, LoadedBag(bag).series, pickup_mass(), vmax,
                          int(applied[0]), record.get('recorded_until_ns'))


def run_main(argv=None) -> int:
    """``run``: every variant, its analysis, the report (module docstring)."""
    import yaml
    ap = argparse.ArgumentParser(prog='payload run', description='the pick-up experiment')
    ap.add_argument('--out', type=Path, default=Path('results/payload'))
    ap.add_argument('--reuse', action='store_true', help='reuse existing bags')
    ap.add_argument('--domain-id', type=int)
    ns = ap.parse_args(argv)
    ns.out.mkdir(parents=True, exist_ok=True)
    domain, results, failed = domain_id(ns.domain_id), {}, []
    for label, mode, scenario in VARIANTS:
        cdir = ns.out / 'bags' / label
        if not (ns.reuse and (cdir / 'bags' / 'sliding' / 'metadata.yaml').exists()):
            cdir.mkdir(parents=True, exist_ok=True)
            scen = cdir / 'scenario.yaml'
            scen.write_text(f'# payload run: {label}\n' + yaml.safe_dump(scenario))
            print(f'payload: {label} ({mode})', flush=True)
            _, bad = run_bringup(scen, cdir, ['sliding'], domain, cdir / 'bringup.log',
                                 mode=mode, experiment=EXPERIMENT)
            if bad:
                failed.append(label)
                continue
        metrics, traces = analyse_variant(cdir)
        pickup_figure(traces, metrics, ns.out / f'payload-{label}.png', G.V_MAX,
                      f'Pick-up of {metrics["truth_mass_kg"]:g} kg, sliding: {label}')
        results[label] = {'mode': mode, **metrics}
        print(f'  {label}: mass {_fmt(metrics["final_mass_kg"], ".4g")} kg, within 5 % '
              f'{_fmt(metrics["learn_from_move_s"], ".3f")} s into the next move; path '
              + ' / '.join(_fmt(1e3 * m['path_deviation_max_m']) for m in metrics['moves'])
              + ' mm', flush=True)
    (ns.out / 'payload.json').write_text(json.dumps(analysis.json_ready(
        {'targets': TARGETS, 'noise': NOISE, 'failed': failed,
         'checks': {k: checks(k, v) for k, v in results.items()}, 'variants': results}),
        indent=1) + '\n')
    (ns.out / 'payload.md').write_text('\n'.join(report(results)))
    print(f'payload: wrote {ns.out / "payload.md"}, payload.json and the figures'
          + (f'; FAILED: {failed}' if failed else ''))
    return 1 if failed else 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ['run']:
        return run_main(argv[1:])
    ap = argparse.ArgumentParser(prog='payload', description=__doc__.split('\n')[0])
    ap.add_argument('bags', nargs='+', type=Path)
    ap.add_argument('--mass', type=float, required=True, help="the plant's payload [kg]")
    ap.add_argument('--attach-s', type=float, default=0.0,
                    help='when the payload was attached [s from the goal]')
    ap.add_argument('--vmax', type=float, default=G.V_MAX, help='V_max [m/s]')
    ap.add_argument('--out', type=Path, default=Path('.'))
    ns = ap.parse_args(argv)
    from puma_osc.analysis.analyze import LoadedBag
    out = {}
    for bag in ns.bags:
        label = bag.name
        estimates = [decode_estimate(m.msg) for m in
                     read_topics(bag, ['/osc/estimate'])['/osc/estimate']]
        metrics, traces = payload_metrics(estimates, LoadedBag(bag).series, ns.mass,
                                          ns.vmax, ns.attach_s)
        figure(traces, metrics, ns.out / f'payload-{label}.png', ns.vmax,
               f'{label}: payload {ns.mass:g} kg')
        out[label] = metrics
        learnt = metrics['time_to_learn_s']
        print(f'{label}: mass {metrics["final_mass_kg"]:.4g} kg (plant {ns.mass:g}), within '
              f'{100 * MASS_TOLERANCE:g} % after '
              + ('never' if learnt is None else f'{learnt:.3f} s')
              + f'; path {1e3 * metrics["path_deviation_max_m"]:.3g} mm, peak speed '
              f'{metrics["peak_speed_over_vmax"]:.3f} V_max')
    (ns.out / 'payload.json').write_text(json.dumps(analysis.json_ready(out), indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""``python -m puma_osc.studies.payload BAG [BAG ...]``: what a payload run shows, from its bags.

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
from puma_osc.ros.bag import read_topics
from puma_osc.ros.osc_msgs import decode_estimate

MASS_TOLERANCE = 0.05
"""[-] the mass estimate counts as learnt once it stays within this fraction of the truth."""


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
    fig, ax = plt.subplots(2, 2, figsize=(10.0, 6.4), dpi=110)
    a = ax[0, 0]
    a.plot(traces['t_estimate'], traces['mass'], label='estimate')
    a.fill_between(traces['t_estimate'], traces['mass'] - 2 * traces['mass_std'],
                   traces['mass'] + 2 * traces['mass_std'], alpha=0.2)
    a.axhline(metrics['truth_mass_kg'], color='k', ls=':', label='plant')
    a.set_ylabel('payload mass [kg]')
    a.legend(fontsize=8)
    ax[0, 1].plot(traces['t'], 1e3 * traces['deviation'])
    ax[0, 1].set_ylabel('distance from the line [mm]')
    ax[1, 0].plot(traces['t'], traces['speed'] / vmax)
    ax[1, 0].axhline(1.0, color='k', ls=':')
    ax[1, 0].set_ylabel('speed / V_max')
    ax[1, 1].plot(traces['t'], traces['tau'])
    ax[1, 1].set_ylabel('joint torques [N m]')
    for a in ax.ravel():
        a.set_xlabel('time from the goal [s]')
        a.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv=None) -> int:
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

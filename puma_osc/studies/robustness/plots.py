"""Figures of the robustness study (matplotlib, Agg backend): ``python -m
puma_osc.studies.robustness.run`` draws them from the runs' metrics and servo records.

Every function takes plain data (dicts of arrays, numbers) and writes one PNG (DPI below); times
in s from the goal's first tick, SI units with mm for small lengths. Colours are fixed per
controller (``COLORS``) across figures.
"""

from pathlib import Path
from typing import Mapping, Optional, Sequence

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402

from puma_osc.analysis.plots import DPI, save  # noqa: E402

COLORS = {'sliding': '#1f77b4', 'velocity_pd': '#2ca02c', 'pd': '#d62728',
          'sliding_sgn': '#ff7f0e', 'sliding_defaults': '#9467bd'}
LABELS = {'sliding': 'sliding, gains from the bounds', 'velocity_pd': 'velocity PD (14)',
          'pd': 'PD (13)', 'sliding_sgn': 'sliding with sgn(s) (20)',
          'sliding_defaults': 'sliding, servo defaults'}
STYLES = {'sliding': '-', 'velocity_pd': '--', 'pd': '-', 'sliding_sgn': '-',
          'sliding_defaults': '-.'}
FLOOR_MM = 1e-3
"""[mm] floor of the logarithmic length axes (a value of 0 is drawn there)."""


def _label(c: str) -> str:
    return LABELS.get(c, c)




def payload_sweep(points: Mapping[str, Sequence[tuple]], path: Path,
                  targets: Optional[dict] = None, bounds_mm: Optional[Sequence[tuple]] = None
                  ) -> Path:
    """Path deviation and final error [mm] against the unknown payload [kg], one line per
    controller. points: controller -> [(payload_kg, deviation_m, final_error_m), ...];
    targets: {'deviation_mm': (payload, value)} marks a target; bounds_mm: [(payload,
    phi/lambda [mm])] of the sliding runs, drawn as the layer's guaranteed precision."""
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.4), dpi=DPI)
    for ax, idx, title in ((axes[0], 1, 'largest distance from the straight line'),
                           (axes[1], 2, 'final position error (end of the run)')):
        for c, pts in points.items():
            pts = sorted(pts)
            x = [p[0] for p in pts]
            y = [max(FLOOR_MM, 1e3 * p[idx]) if p[idx] is not None else np.nan for p in pts]
            ax.plot(x, y, STYLES.get(c, '-'), marker='o', color=COLORS.get(c), label=_label(c),
                    lw=1.6, ms=4)
        ax.set_yscale('log')
        ax.set_xlabel('unknown payload at the tool [kg]')
        ax.set_ylabel('[mm] (<= 0.001 mm drawn at 0.001)')
        ax.set_title(title, fontsize=11)
        ax.grid(True, which='both', alpha=0.3)
    if bounds_mm:
        b = sorted(bounds_mm)
        axes[1].plot([p[0] for p in b], [p[1] for p in b], ':', color=COLORS['sliding'],
                     label='sliding: layer bound phi/lambda')
    for key, ax in (('deviation_mm', axes[0]), ('final_mm', axes[1])):
        if targets and key in targets:
            px, val = targets[key]
            ax.plot([px], [val], marker='v', color='k', ms=8, ls='none',
                    label=f'target at {px:g} kg: <= {val:g} mm')
    axes[0].legend(fontsize=8, loc='lower right')
    axes[1].legend(fontsize=8, loc='lower right')
    fig.suptitle('Unknown payload: straight-line motion of 0.30 m at V_max, lockstep', fontsize=11)
    return save(fig, path)


def speed_overlay(panels: Mapping[str, Mapping[str, tuple]], path: Path, vmax: float,
                  t_max: float = 2.0, y_max: float = 0.8) -> Path:
    """|xdot| of the position axes [m/s] against time, every controller overlaid, one panel per
    scenario. panels: scenario title -> {controller: (t, speed)}. Curves that leave the axis
    (PD) are marked with their peak."""
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(5.6 * n, 4.2), dpi=DPI, squeeze=False)
    for ax, (title, runs) in zip(axes[0], panels.items(), strict=True):
        for c, (t, v) in runs.items():
            sel = (t >= -0.05) & (t <= t_max)
            peak = float(np.nanmax(v[sel])) if sel.any() else 0.0
            label = _label(c) + (f' (peak {peak:.2f} m/s, off scale)' if peak > y_max else '')
            ax.plot(t[sel], v[sel], STYLES.get(c, '-'), color=COLORS.get(c), label=label,
                    lw=1.4 if c != 'pd' else 0.9)
        ax.axhline(vmax, color='k', lw=0.8, ls=':')
        ax.text(t_max, vmax, ' V_max', va='bottom', ha='right', fontsize=8)
        ax.set_ylim(0.0, y_max)
        ax.set_xlim(-0.05, t_max)
        ax.set_xlabel('t [s] from the goal')
        ax.set_ylabel('speed of the task point [m/s]')
        ax.set_title(title, fontsize=11)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc='upper right')
    return save(fig, path)


def torque_traces(runs: Mapping[str, tuple], path: Path, joints=(1, 2, 4),
                  t_max: float = 1.5, title: str = '', zoom: Optional[tuple] = None) -> Path:
    """Joint torques [N m] against time of the boundary-layer and the sgn(s) sliding laws.
    runs: controller -> (t, tau (N, 6)); joints: 0-based indices shown (one panel each);
    zoom: (t0, t1) adds a column of panels magnifying that window."""
    cols = 2 if zoom else 1
    fig, axes = plt.subplots(len(joints), cols, figsize=(6.5 * cols, 2.4 * len(joints) + 0.6),
                             dpi=DPI, squeeze=False, sharex='col')
    for col in range(cols):
        lo, hi = (-0.05, t_max) if col == 0 else zoom
        for r, j in enumerate(joints):
            ax = axes[r][col]
            for c in ('sliding_sgn', 'sliding'):
                if c not in runs:
                    continue
                t, tau = runs[c]
                sel = (t >= lo) & (t <= hi)
                ax.step(t[sel], tau[sel, j], where='post', color=COLORS.get(c), lw=1.0,
                        label=_label(c))
            ax.set_xlim(lo, hi)
            ax.set_ylabel(f'joint {j + 1} [N m]')
            ax.grid(True, alpha=0.3)
            if r == 0:
                ax.set_title(title if col == 0 else f'zoom {lo:g} .. {hi:g} s', fontsize=10)
                ax.legend(fontsize=8, loc='upper right')
        axes[-1][col].set_xlabel('t [s] from the goal')
    return save(fig, path)


def overview(values: Mapping[str, Mapping[str, Optional[float]]], scenarios: Sequence[str],
             path: Path, ylabel: str, title: str, scale: float = 1e3,
             hline: Optional[float] = None) -> Path:
    """A grouped bar chart: one group per scenario, one bar per controller, logarithmic.
    values: controller -> scenario -> value (in SI; multiplied by ``scale`` when drawn; values
    below FLOOR_MM are drawn at it)."""
    ctrls = list(values)
    fig, ax = plt.subplots(figsize=(12.0, 4.6), dpi=DPI)
    width = 0.8 / max(1, len(ctrls))
    x = np.arange(len(scenarios))
    for i, c in enumerate(ctrls):
        y = [values[c].get(s) for s in scenarios]
        y = [max(FLOOR_MM, scale * v) if v is not None else np.nan for v in y]
        ax.bar(x + (i - (len(ctrls) - 1) / 2) * width, y, width, color=COLORS.get(c),
               label=_label(c))
    if hline is not None:
        ax.axhline(hline, color='k', lw=0.8, ls=':')
    ax.set_yscale('log')
    ax.set_xticks(x)
    ax.set_xticklabels(scenarios, rotation=30, ha='right', fontsize=9)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=11)
    ax.grid(True, axis='y', which='both', alpha=0.3)
    ax.legend(fontsize=8, ncol=len(ctrls), loc='upper left')
    return save(fig, path)


def sliding_surface_panels(panels: Mapping[str, Mapping[str, tuple]], path: Path,
                           axis_name: str = 'Z', t_max: float = 2.0) -> Path:
    """s_i against +-phi_i of the boundary-layer sliding runs, one panel per scenario: the run
    with the bounds' gains (layer shaded) and, when given, the one with Table 1's gains (its
    layer dashed). panels: title -> {controller: (t, s_i, phi_i)}."""
    n = len(panels)
    cols = 2 if n > 1 else 1
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(6.0 * cols, 2.9 * rows + 0.5), dpi=DPI,
                             squeeze=False)
    for ax, (title, runs) in zip(axes.flat, panels.items(), strict=False):
        top = 0.0
        for c, (t, s, phi) in runs.items():
            sel = (t >= -0.05) & (t <= t_max)
            color = COLORS.get(c)
            if c == 'sliding':
                ax.fill_between(t[sel], -phi[sel], phi[sel], color=color, alpha=0.15,
                                step='post', label=f'+-phi, {_label(c)}')
            else:
                ax.step(t[sel], phi[sel], where='post', color=color, lw=0.9, ls='--',
                        label=f'+-phi, {_label(c)}')
                ax.step(t[sel], -phi[sel], where='post', color=color, lw=0.9, ls='--')
            ax.step(t[sel], s[sel], where='post', color=color, lw=1.3,
                    label=f's_{axis_name}, {_label(c)}')
            if sel.any():
                top = max(top, float(np.max(phi[sel])), float(np.max(np.abs(s[sel]))))
        ax.set_ylim(-1.15 * top, 1.15 * top)
        ax.set_title(title, fontsize=10)
        ax.set_xlim(-0.05, t_max)
        ax.set_xlabel('t [s] from the goal')
        ax.set_ylabel(f's_{axis_name}, phi_{axis_name} [m/s]')
        ax.grid(True, alpha=0.3)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='lower center', ncol=4, fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    return save(fig, path, rect=(0, 0.05, 1, 1))


def rate_sweep(points: Mapping[str, Sequence[tuple]], path: Path) -> Path:
    """Path deviation and final error [mm] against the parameter rate [Hz].
    points: controller -> [(rate_hz, deviation_m, final_error_m), ...]."""
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.2), dpi=DPI)
    for ax, idx, title in ((axes[0], 1, 'largest distance from the straight line'),
                           (axes[1], 2, 'final position error')):
        for c, pts in points.items():
            pts = sorted(pts)
            ax.plot([p[0] for p in pts],
                    [max(FLOOR_MM, 1e3 * p[idx]) if p[idx] is not None else np.nan
                     for p in pts], STYLES.get(c, '-'), marker='o', color=COLORS.get(c),
                    label=_label(c), lw=1.6, ms=4)
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xticks([10, 25, 50, 100])
        ax.set_xticklabels(['10', '25', '50', '100'])
        ax.set_xlabel('parameter level rate [Hz] (servo at 100 Hz)')
        ax.set_ylabel('[mm] (<= 0.001 mm drawn at 0.001)')
        ax.set_title(title, fontsize=11)
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8)
    return save(fig, path)


ADAPTED_COLORS = {'sliding': '#1f77b4', 'velocity_pd': '#2ca02c',
                  'sliding_adapted': '#9467bd', 'sliding_adapted_integral': '#8c564b',
                  'velocity_pd_adapted': '#17becf'}
ADAPTED_LABELS = {'sliding': 'sliding, fixed model (bounds gains)',
                  'velocity_pd': 'velocity PD, fixed model',
                  'sliding_adapted': 'sliding, adapted model (adapted bounds)',
                  'sliding_adapted_integral': 'sliding, adapted + integral of s',
                  'velocity_pd_adapted': 'velocity PD, adapted model'}


def adaptation_panels(panels: Mapping[str, Mapping[str, tuple]], path: Path, vmax: float,
                      t_max: float = 1.5) -> Path:
    """Per scenario (a row): distance from the straight line [mm] and speed / V_max against
    time, fixed against adapted model. panels: scenario -> run -> (t, deviation_m, speed)."""
    n = len(panels)
    fig, axes = plt.subplots(n, 2, figsize=(11.0, 2.6 * n), dpi=DPI, squeeze=False)
    for row, (name, runs) in zip(axes, panels.items(), strict=True):
        for c, (t, dev, speed) in runs.items():
            sel = t <= t_max
            kw = {'color': ADAPTED_COLORS.get(c), 'label': ADAPTED_LABELS.get(c, c), 'lw': 1.4,
                  'ls': '--' if c.startswith('velocity') else '-'}
            row[0].plot(t[sel], 1e3 * dev[sel], **kw)
            row[1].plot(t[sel], speed[sel] / vmax, **kw)
        row[0].set_ylabel(f'{name}\ndistance from line [mm]', fontsize=9)
        row[1].set_ylabel('speed / V_max', fontsize=9)
        row[1].axhline(1.0, color='k', lw=0.6, ls=':')
        for ax in row:
            ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=7, loc='upper right')
    for ax in axes[-1]:
        ax.set_xlabel('time from the goal [s]')
    fig.suptitle('The parameter level adapting: fixed against adapted model (lockstep)',
                 fontsize=11)
    return save(fig, path)


def estimate_traces(traces: Mapping[str, tuple], path: Path, t_max: float = 1.5) -> Path:
    """The estimate over time, one panel per scenario: traces: scenario -> (t, values (n, k),
    std (n, k), labels (k,), truths (k,) or None)."""
    n = len(traces)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.4), dpi=DPI, squeeze=False)
    for ax, (name, (t, v, sd, labels, truths)) in zip(axes[0], traces.items(), strict=True):
        sel = t <= t_max
        for j, lab in enumerate(labels):
            line, = ax.plot(t[sel], v[sel, j], lw=1.4, label=lab)
            ax.fill_between(t[sel], v[sel, j] - 2 * sd[sel, j], v[sel, j] + 2 * sd[sel, j],
                            color=line.get_color(), alpha=0.15)
            if truths is not None:
                ax.axhline(truths[j], color=line.get_color(), lw=0.8, ls=':')
        ax.set_title(name, fontsize=10)
        ax.set_xlabel('time from the goal [s]')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle('Estimate on /osc/estimate (+-2 std shaded, dotted: the plant)', fontsize=11)
    return save(fig, path)

"""The paper's figures from the servo records of one or more runs (matplotlib, Agg backend).

``draw_figures(runs, out_dir)`` writes one PNG per figure (``FIGURES``), each 7 x 4.5 in at
120 dpi, times in s from the goal's first tick (t = 0), SI units. Figures of the sliding-mode
signals (s with +-phi, uhat, u_r, u_L, the total u) show the sliding runs only; the others
show every run. The vertical axis is the paper's x2: Z, index 1 of the planar x = (X, Z, theta),
index 2 of the spatial x = (X, Y, Z, a, b, c).
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Mapping, Optional, Sequence

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402

from puma_osc.analysis import metrics as analysis

FIGSIZE = (7.0, 4.5)  # [in]
DPI = 120
PRE_GOAL_S = 0.05
"""[s] how much of the time before the goal's first tick the time plots show."""
DEVIATION_FLOOR_MM = 1e-3
"""[mm] floor of the logarithmic path-deviation plot (a point on the line is drawn there)."""
LIMIT_SHOWN_FRACTION = 0.5
"""Torque limits are drawn on a joint's panel when some run reaches this fraction of them."""


@dataclass(frozen=True)
class RunCurves:
    """What the figures need of one run.

    label: legend name; controller: 'sliding', 'pd', ... or None when unknown.
    t: (N,) [s], 0 at the goal's first tick; fields: name -> (N, size) (the /osc/state
    fields); start, goal: position coordinates of the motion [m]; vmax: V_max [m/s] or None;
    boundary_layer_entry_s: from the metrics, or None.
    """

    label: str
    controller: Optional[str]
    t: np.ndarray
    fields: Mapping[str, np.ndarray]
    start: np.ndarray
    goal: np.ndarray
    vmax: Optional[float] = None
    boundary_layer_entry_s: Optional[float] = None

    @property
    def m(self) -> int:
        return int(self.fields['x'].shape[1])

    @property
    def is_sliding(self) -> bool:
        """A sliding run (with or without a boundary layer): its s, phi, uhat, ... mean
        something. With the controller unknown, a run whose k is non-zero."""
        if self.controller is not None:
            return self.controller.startswith('sliding')
        return bool(np.any(self.fields['k']))

    @property
    def uses_nu(self) -> bool:
        """The velocity is scaled by nu (every law but PD)."""
        if self.controller is not None:
            return self.controller != 'pd'
        return not np.all(self.fields['nu'] == 1.0)

    def axis(self, name: str, index: int) -> np.ndarray:
        return self.fields[name][:, index]


# -- helpers ----------------------------------------------------------------------------

def _new(title: str, xlabel: str, ylabel: str):
    fig, ax = plt.subplots(figsize=FIGSIZE, dpi=DPI)
    ax.set_title(title, fontsize=11)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def save(fig, path: Path, dpi: int = DPI, rect=None) -> Path:
    """Lay the figure out (``tight_layout`` inside ``rect``, the whole figure by default),
    write it to ``path`` (its folder made), close it; the path. Every figure is written here."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path



def _colors(runs: Sequence[RunCurves]) -> Dict[str, str]:
    cycle = plt.rcParams['axes.prop_cycle'].by_key()['color']
    return {r.label: cycle[i % len(cycle)] for i, r in enumerate(runs)}


def _time_window(runs: Sequence[RunCurves], t_max: Optional[float]):
    end = max(float(r.t[-1]) for r in runs)
    if t_max is not None:
        end = min(end, t_max)
    return -PRE_GOAL_S, max(end, 0.0) + 1e-9


def _shown(run: RunCurves, window):
    """Mask of the ticks inside the time window."""
    return (run.t >= window[0]) & (run.t <= window[1])


def _vertical_name(m: int) -> str:
    return 'Z = x$_2$' if m == 3 else 'Z'


def _time_plot(runs, colors, window, path, title, ylabel, value: Callable, *,
               extra: Optional[Callable] = None) -> Path:
    fig, ax = _new(title, 'time since the goal t [s]', ylabel)
    for r in runs:
        sel = _shown(r, window)
        ax.plot(r.t[sel], value(r)[sel], color=colors[r.label], lw=1.6, label=r.label)
    ax.axvline(0.0, color='0.5', lw=0.8, ls=':')
    if extra is not None:
        extra(ax)
    ax.set_xlim(*window)
    ax.legend(loc='best', fontsize=9)
    return save(fig, path)


# -- the figures ------------------------------------------------------------------------

def _plane(ax, runs, colors, window, i: int, j: int, legend: bool = True):
    """Draw the task-point paths in the plane of position coordinates (i, j) (indices into
    the position part of x), with the straight start-goal line, start and goal."""
    for r in runs:
        sel = _shown(r, window)
        ax.plot(r.axis('x', i)[sel], r.axis('x', j)[sel], color=colors[r.label], lw=1.8,
                label=r.label, zorder=2)
    drawn = set()
    for r in runs:
        key = tuple(np.round(np.concatenate([r.start, r.goal]), 6))
        if key in drawn:
            continue
        first = not drawn and legend
        drawn.add(key)
        ax.plot((r.start[i], r.goal[i]), (r.start[j], r.goal[j]), color='0.35', ls='--',
                lw=1.0, zorder=3, label='straight line' if first else None)
        ax.plot(r.start[i], r.start[j], 'o', color='0.2', ms=7, mfc='white', zorder=4,
                label='start' if first else None)
        ax.plot(r.goal[i], r.goal[j], '*', color='0.1', ms=12, zorder=4,
                label='goal' if first else None)
    ax.set_aspect('equal', adjustable='datalim')


def trajectory(runs, colors, window, path: Path) -> Path:
    """Side view (the vertical X-Z plane): X horizontal, Z vertical, every run, equal aspect;
    start, goal, the straight line."""
    m = runs[0].m
    fig, ax = _new('Side view (X-Z plane) of the task-point trajectory', 'horizontal X [m]',
                   f'vertical {_vertical_name(m)} [m]')
    _plane(ax, runs, colors, window, analysis.horizontal_axis(m), analysis.vertical_axis(m))
    ax.legend(loc='best', fontsize=9)
    return save(fig, path)


PLANES = (('Side view (X-Z)', 0, 2), ('Top view (X-Y)', 0, 1), ('Front view (Y-Z)', 1, 2))
"""The three views of a spatial path: (title, horizontal index, vertical index) in x."""
_AXIS_NAMES = ('X', 'Y', 'Z')


def trajectory_planes(runs, colors, window, path: Path) -> Path:
    """A spatial path in three planes (side X-Z, top X-Y, front Y-Z), equal aspect in each,
    with the straight line, start and goal."""
    fig, axes = plt.subplots(1, 3, figsize=(12.0, 4.6), dpi=DPI)
    fig.suptitle('Task-point trajectory in three planes', fontsize=11)
    for k, (ax, (title, i, j)) in enumerate(zip(axes, PLANES, strict=True)):
        _plane(ax, runs, colors, window, i, j, legend=k == 0)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(f'{_AXIS_NAMES[i]} [m]')
        ax.set_ylabel(f'{_AXIS_NAMES[j]} [m]')
        ax.grid(True, alpha=0.3)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc='lower center', fontsize=9, ncol=len(names), frameon=False)
    return save(fig, path, rect=(0, 0.08, 1, 0.95))


_ORIENTATION_NAMES = {3: (r'$\theta$ (pitch about base y)',),
                      6: ('a (about base y)', 'b (about x after a)', 'c (about the tool z)')}


def orientation_error(runs, colors, window, path: Path) -> Path:
    """The orientation error x~ of each orientation coordinate [deg] vs time, every run
    (planar: theta; spatial: a, b, c of R = Ry(a) Rx(b) Rz(c))."""
    m = runs[0].m
    rot = analysis.orientation_axes(m)
    names = _ORIENTATION_NAMES[m]
    fig, ax = _new('Orientation error of the tool', 'time since the goal t [s]',
                   r'$\tilde x$ [deg]')
    styles = ('-', '--', ':')
    for r in runs:
        sel = _shown(r, window)
        for k, i in enumerate(rot):
            ax.plot(r.t[sel], np.degrees(r.axis('x_tilde', i)[sel]), color=colors[r.label],
                    lw=1.6, ls=styles[k % len(styles)], label=f'{r.label}: {names[k]}')
    ax.axvline(0.0, color='0.5', lw=0.8, ls=':')
    ax.axhline(0.0, color='0.5', lw=0.8)
    ax.set_xlim(*window)
    ax.legend(loc='best', fontsize=9)
    return save(fig, path)


def speed(runs, colors, window, path: Path) -> Path:
    """The task-point speed |xdot| over the position coordinates vs time, with V_max."""
    pos = analysis.position_axes(runs[0].m)

    def vmax_lines(ax):
        for level in sorted({round(float(r.vmax), 9) for r in runs if r.vmax is not None}):
            ax.axhline(level, color='0.4', ls='--', lw=0.9)
            ax.annotate(f'V$_{{max}}$ = {level:.3g} m/s', xy=(1.0, level),
                        xycoords=('axes fraction', 'data'), xytext=(-4, 4),
                        textcoords='offset points', ha='right', fontsize=9, color='0.3')
    return _time_plot(runs, colors, window, path, 'Task-point speed along the path',
                      r'$|\dot x|$ (position) [m/s]',
                      lambda r: np.linalg.norm(r.fields['xdot'][:, pos], axis=1),
                      extra=vmax_lines)


def path_deviation(runs, colors, window, path: Path) -> Path:
    """Distance from the straight start-goal line vs time, logarithmic (PD and sliding differ
    by orders of magnitude)."""
    fig, ax = _new('Distance of the task point from the straight line',
                   'time since the goal t [s]', 'deviation [mm] (log scale)')
    pos = analysis.position_axes(runs[0].m)
    for r in runs:
        sel = _shown(r, window) & (r.t >= 0.0)
        dev = analysis.line_deviation(r.fields['x'][:, pos], r.start, r.goal) * 1e3
        ax.semilogy(r.t[sel], np.maximum(dev[sel], DEVIATION_FLOOR_MM), color=colors[r.label],
                    lw=1.6, label=f'{r.label} (max {np.nanmax(dev[sel]):.3g} mm)')
    ax.set_xlim(0.0, window[1])
    ax.legend(loc='best', fontsize=9)
    return save(fig, path)


def _vmax_lines(runs, axis_of: Callable):
    """Dotted +-V_max lines (the sign of the motion along that axis) when V_max is known."""
    def extra(ax):
        done = set()
        for r in runs:
            if r.vmax is None:
                continue
            direction = np.sign(axis_of(r))
            level = round(float(direction * r.vmax), 9)
            if direction == 0 or level in done:
                continue
            done.add(level)
            ax.axhline(level, color='0.4', ls='--', lw=0.9)
            lo, hi = ax.get_ylim()  # room for the label beyond the line
            ax.set_ylim(min(lo, 1.12 * level), max(hi, 1.12 * level))
            ax.annotate(f'{"-" if level < 0 else ""}V$_{{max}}$ = {abs(level):.3g} m/s',
                        xy=(1.0, level), xycoords=('axes fraction', 'data'),
                        xytext=(-4, 4 if level > 0 else -12), textcoords='offset points',
                        ha='right', fontsize=9, color='0.3')
    return extra


def velocity_component(runs, colors, window, path: Path, vertical: bool) -> Path:
    m = runs[0].m
    idx = analysis.vertical_axis(m) if vertical else analysis.horizontal_axis(m)
    pv = (1 if m == 3 else 2) if vertical else 0
    name = ('vertical component dZ/dt' + (' (Z = x$_2$)' if m == 3 else '')) if vertical \
        else 'horizontal component dX/dt'
    sym = 'Z' if vertical else 'X'
    return _time_plot(runs, colors, window, path, f'Task-point velocity, {name}',
                      f'd{sym}/dt [m/s]', lambda r: r.axis('xdot', idx),
                      extra=_vmax_lines(runs, lambda r: r.goal[pv] - r.start[pv])
                      if vertical else None)


def nu(runs, colors, window, path: Path) -> Path:
    pos0 = analysis.position_axes(runs[0].m)[0]
    return _time_plot(runs, colors, window, path,
                      r'Velocity scaling $\nu$ of the position block (eq. 15)',
                      r'$\nu$ [-]', lambda r: r.axis('nu', pos0))


def sliding_surface(runs, colors, window, path: Path) -> Path:
    v = analysis.vertical_axis(runs[0].m)
    fig, ax = _new(r'Sliding surface $s$ and boundary layer $\pm\phi$, vertical axis Z',
                   'time since the goal t [s]', r'$s_Z$, $\pm\phi_Z$ [m/s]')
    for r in runs:
        sel = _shown(r, window)
        c = colors[r.label]
        t, s, phi = r.t[sel], r.axis('s', v)[sel], r.axis('phi', v)[sel]
        ax.fill_between(t, -phi, phi, color=c, alpha=0.15, lw=0)
        ax.plot(t, phi, color=c, lw=0.9, ls='--')
        ax.plot(t, -phi, color=c, lw=0.9, ls='--',
                label=rf'$\pm\phi$ ({r.label})')
        ax.plot(t, s, color=c, lw=1.8, label=f'$s$ ({r.label})')
        if r.boundary_layer_entry_s is not None:
            te = r.boundary_layer_entry_s
            ax.axvline(te, color=c, lw=0.8, ls=':')
            ax.annotate(f'inside at {te * 1e3:.0f} ms', xy=(te, 0.0), xytext=(6, -14),
                        textcoords='offset points', fontsize=9, color=c)
    ax.axvline(0.0, color='0.5', lw=0.8, ls=':')
    ax.set_xlim(*window)
    ax.legend(loc='best', fontsize=9)
    return save(fig, path)


def command_component(runs, colors, window, path: Path, name: str, title: str,
                      symbol: str) -> Path:
    v = analysis.vertical_axis(runs[0].m)
    return _time_plot(runs, colors, window, path, f'{title}, vertical axis Z',
                      f'{symbol} [m/s$^2$]', lambda r: r.axis(name, v))


def x2(runs, colors, window, path: Path) -> Path:
    m = runs[0].m
    v = analysis.vertical_axis(m)
    pv = 1 if m == 3 else 2

    def goals(ax):
        for level in sorted({round(float(r.goal[pv]), 9) for r in runs}):
            ax.axhline(level, color='0.3', ls='--', lw=0.9)
            ax.annotate(f'goal {level:.4g} m', xy=(1.0, level),
                        xycoords=('axes fraction', 'data'), xytext=(-4, 4),
                        textcoords='offset points', ha='right', fontsize=9, color='0.3')
    return _time_plot(runs, colors, window, path,
                      f'Vertical coordinate {_vertical_name(m)} of the task point',
                      f'{_vertical_name(m)} [m]', lambda r: r.axis('x', v), extra=goals)


def torques(runs, colors, window, path: Path, tau_max=None) -> Path:
    """One panel per joint that any run drives (|tau| > 0 somewhere), all runs on each."""
    tau_all = np.vstack([r.fields['tau'] for r in runs])
    joints = [j for j in range(tau_all.shape[1]) if np.any(np.abs(tau_all[:, j]) > 0)]
    if not joints:
        joints = list(range(tau_all.shape[1]))
    n = len(joints)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(FIGSIZE[0], max(FIGSIZE[1], 1.9 * n)),
                             dpi=DPI, squeeze=False)
    axes = axes[:, 0]
    fig.suptitle('Joint torques (as published, after clipping)', fontsize=11, x=0.02,
                 ha='left')
    for ax, j in zip(axes, joints, strict=True):
        peak = 0.0
        for r in runs:
            sel = _shown(r, window)
            tau = r.fields['tau'][sel, j]
            peak = max(peak, float(np.nanmax(np.abs(tau))) if tau.size else 0.0)
            ax.plot(r.t[sel], tau, color=colors[r.label], lw=1.4, label=r.label)
        if tau_max is not None and peak >= LIMIT_SHOWN_FRACTION * tau_max[j]:
            for sign in (1, -1):
                ax.axhline(sign * tau_max[j], color='tab:red', ls=':', lw=1.0,
                           label='limit' if sign > 0 else None)
        ax.axvline(0.0, color='0.5', lw=0.8, ls=':')
        ax.set_ylabel(f'$\\tau_{j + 1}$ [N m]')
        ax.grid(True, alpha=0.3)
    handles, names = axes[0].get_legend_handles_labels()
    for ax in axes[1:]:  # a limit drawn only on a later panel
        for hnd, name in zip(*ax.get_legend_handles_labels(), strict=True):
            if name not in names:
                handles.append(hnd)
                names.append(name)
    axes[-1].set_xlabel('time since the goal t [s]')
    axes[-1].set_xlim(*window)
    fig.legend(handles, names, loc='upper right', fontsize=9, ncol=len(names), frameon=False)
    return save(fig, path, rect=(0, 0, 1, 0.97))


# -- all of them ------------------------------------------------------------------------

FIGURES = ('trajectory.png', 'path_deviation.png', 'velocity_horizontal.png',
           'velocity_vertical.png', 'nu.png', 'sliding_surface.png', 'u_hat.png', 'u_r.png',
           'u_L.png', 'u_total.png', 'x2.png', 'torques.png', 'speed.png',
           'orientation_error.png', 'trajectory_planes.png')
"""Every figure ``draw_figures`` can write (nu needs a run that scales its velocity; the
sliding-mode figures need a sliding run; trajectory_planes needs spatial runs)."""


def draw_figures(runs: Sequence[RunCurves], out_dir, t_max: Optional[float] = None,
                 tau_max=None) -> tuple:
    """Write the figures of ``runs`` into ``out_dir``.

    t_max: end of the time axis [s] (default: the longest run). tau_max: (6,) torque limits
    [N m] drawn where torques come near them. Returns (written paths, skipped: {file: why}).
    """
    if not runs:
        raise analysis.AnalysisError('no run to draw')
    if len({r.m for r in runs}) != 1:
        raise analysis.AnalysisError('runs with planar and spatial coordinates cannot share '
                                     'the figures: analyse them separately')
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    colors = _colors(runs)
    window = _time_window(runs, t_max)
    sliding = [r for r in runs if r.is_sliding]
    scaled = [r for r in runs if r.uses_nu]
    written: List[Path] = []
    skipped: Dict[str, str] = {}

    def call(name, subset, fn, *args, why='', **kwargs):
        if not subset:
            skipped[name] = why
            return
        written.append(fn(subset, colors, window, out / name, *args, **kwargs))

    call('trajectory.png', runs, trajectory)
    call('path_deviation.png', runs, path_deviation)
    call('velocity_horizontal.png', runs, velocity_component, vertical=False)
    call('velocity_vertical.png', runs, velocity_component, vertical=True)
    call('nu.png', scaled, nu, why='no run scales its velocity (PD only)')
    why = 'no sliding run'
    call('sliding_surface.png', sliding, sliding_surface, why=why)
    call('u_hat.png', sliding, command_component, 'u_hat',
         r'Model-based term $\hat u$ (eq. 19)', r'$\hat u_Z$', why=why)
    call('u_r.png', sliding, command_component, 'u_r',
         r'Robust term $u_r$ (eqs. 27-30)', r'$u_{r,Z}$',
         why=why)
    call('u_L.png', sliding, command_component, 'u_L',
         r'Reaching term $u_L$ outside the boundary layer (eq. 34)', r'$u_{L,Z}$', why=why)
    call('u_total.png', sliding, command_component, 'u',
         r'Total command $u = (\hat u + u_r + u_L)/g_0$ (eq. 35)', r'$u_Z$', why=why)
    call('x2.png', runs, x2)
    call('torques.png', runs, torques, tau_max=tau_max)
    call('speed.png', runs, speed)
    call('orientation_error.png', runs, orientation_error)
    call('trajectory_planes.png', runs if runs[0].m == 6 else [], trajectory_planes,
         why='planar runs (trajectory.png is their X-Z side view)')
    return written, skipped

"""Figures of the obstacle runs (matplotlib, Agg backend): ``experiment_figure`` draws one
experiment's runs in four panels (side view with the obstacles to scale and rho_0 shaded and
the arm where it came nearest; clearance; speed; torques), ``stall_map_figure`` the study of
which placements stall. Times in s from the goal's first tick, SI units."""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import List, Optional, Sequence

import matplotlib

matplotlib.use('Agg')
from matplotlib.patches import Circle, Polygon, Wedge  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402

from puma_osc.analysis.plots import save  # noqa: E402

DPI = 120
VIEW_MARGIN = 0.12  # [m] around the paths and the obstacles' influence in the side view
OBSTACLE_COLOR = '#c0392b'
ARM_COLOR = '0.55'
RUN_STYLES = {('sliding', 'lockstep'): ('tab:blue', '-'),
              ('velocity_pd', 'lockstep'): ('tab:orange', '-'),
              ('sliding', 'realtime'): ('tab:green', '--')}


@dataclass
class ObstacleRun:
    """What the figures need of one run: label, controller, mode; t (n,) [s] of the servo
    ticks, x (n, 3) the task point [m] (base frame), speed (n,) [m/s], tau_fraction (n,) the
    largest |tau_j| / TAU_MAX_j [-]; clearance t_c (k,) [s] and d (k,) [m] (the sim's);
    capsules: [(A (3,), B (3,), radius)] of the arm at the least clearance; t_min [s]."""

    label: str
    controller: str
    mode: str
    t: np.ndarray
    x: np.ndarray
    speed: np.ndarray
    tau_fraction: np.ndarray
    t_c: np.ndarray
    d: np.ndarray
    capsules: list = field(default_factory=list)
    t_min: Optional[float] = None
    stall_t: Optional[float] = None

    @property
    def style(self):
        return RUN_STYLES.get((self.controller, self.mode), ('tab:purple', '-'))


@dataclass
class DrawnObstacle:
    """A sphere to draw: centre (3,) [m], radius [m], moving: its centre's path (k, 3) or
    None."""

    center: np.ndarray
    radius: float
    path: Optional[np.ndarray] = None


def _capsule_outline(a2, b2, r, n=16):
    """Polygon (in the view's 2-D coordinates) of a capsule's projection: segment a2-b2 with
    radius r."""
    d = b2 - a2
    length = float(np.hypot(*d))
    ang = math.atan2(d[1], d[0]) if length > 1e-12 else 0.0
    left = np.linspace(ang + np.pi / 2, ang + 3 * np.pi / 2, n)
    right = np.linspace(ang - np.pi / 2, ang + np.pi / 2, n)
    pts = [a2 + r * np.array([math.cos(t), math.sin(t)]) for t in left]
    pts += [b2 + r * np.array([math.cos(t), math.sin(t)]) for t in right]
    return np.array(pts)


def _side_view(ax, runs: Sequence[ObstacleRun], obstacles: Sequence[DrawnObstacle],
               rho_0: float, plane_y: float, start, goal):
    for o in obstacles:
        dy = (o.center[1] - plane_y) if o.path is None else 0.0
        cx, cz = o.center[0], o.center[2]
        if o.path is not None:
            ax.add_patch(Circle((cx, cz), o.radius + rho_0, color=OBSTACLE_COLOR, alpha=0.10,
                                lw=0, zorder=1))
            ax.add_patch(Circle((cx, cz), o.radius, fill=False, ec=OBSTACLE_COLOR, ls='--',
                                lw=1.3, zorder=2,
                                label='sphere crossing the plane (largest section)'))
            continue
        if abs(dy) > o.radius / 2:  # mostly beside the plane: its projection, to scale
            ax.add_patch(Circle((cx, cz), o.radius + rho_0, color=OBSTACLE_COLOR, alpha=0.10,
                                lw=0, zorder=1, label=rf'$\rho < \rho_0$ = {rho_0 * 1e3:.0f} mm '
                                '(projected)'))
            ax.add_patch(Circle((cx, cz), o.radius, fc=OBSTACLE_COLOR, alpha=0.45, ec='none',
                                zorder=2, label=f'sphere r = {o.radius * 1e3:.0f} mm at y = '
                                f'{o.center[1]:.3f} m (projected)'))
            continue
        outer = math.sqrt(max((o.radius + rho_0) ** 2 - dy ** 2, 0.0))
        inner = math.sqrt(max(o.radius ** 2 - dy ** 2, 0.0))
        if outer > 0:
            ax.add_patch(Wedge((cx, cz), outer, 0, 360, width=outer - inner,
                               color=OBSTACLE_COLOR, alpha=0.13, lw=0, zorder=1,
                               label=rf'$\rho < \rho_0$ = {rho_0 * 1e3:.0f} mm'))
        if inner > 0:
            ax.add_patch(Circle((cx, cz), inner, color=OBSTACLE_COLOR, alpha=0.75, lw=0,
                                zorder=2, label=f'sphere r = {o.radius * 1e3:.0f} mm'
                                + (f' (section at {dy * 1e3:+.0f} mm)' if abs(dy) > 1e-6
                                   else '')))
        else:
            ax.add_patch(Circle((cx, cz), o.radius, fill=False, ec=OBSTACLE_COLOR, ls=':',
                                lw=1.2, zorder=2,
                                label=f'sphere r = {o.radius * 1e3:.0f} mm, {dy * 1e3:+.0f} '
                                'mm off the plane'))
    first = True
    for r in runs:
        if r.capsules and r.controller == 'sliding' and r.mode == 'lockstep':
            for a, b, rad in r.capsules:
                poly = _capsule_outline(np.array([a[0], a[2]]), np.array([b[0], b[2]]), rad)
                ax.add_patch(Polygon(poly, closed=True, fc=ARM_COLOR, ec='0.3', alpha=0.35,
                                     lw=0.6, zorder=3,
                                     label=f'arm at the least clearance ({r.label}, '
                                     f't = {r.t_min:.2f} s)' if first else None))
                first = False
    for r in runs:
        color, ls = r.style
        ax.plot(r.x[:, 0], r.x[:, 2], color=color, ls=ls, lw=1.6, label=r.label, zorder=4)
    ax.plot((start[0], goal[0]), (start[1], goal[1]), color='0.3', ls=':', lw=1.0, zorder=4,
            label='straight line')
    ax.plot(*start, 'o', color='0.2', mfc='white', ms=6, zorder=5)
    ax.plot(*goal, '*', color='0.1', ms=11, zorder=5)
    # the view: the paths and the obstacles' influence, with room for the arm near them
    xs = np.concatenate([r.x[:, 0] for r in runs] + [[start[0], goal[0]]] +
                        [[o.center[0] - o.radius - rho_0, o.center[0] + o.radius + rho_0]
                         for o in obstacles])
    zs = np.concatenate([r.x[:, 2] for r in runs] + [[start[1], goal[1]]] +
                        [[o.center[2] - o.radius - rho_0, o.center[2] + o.radius + rho_0]
                         for o in obstacles])
    ax.set_xlim(np.nanmin(xs) - VIEW_MARGIN, np.nanmax(xs) + VIEW_MARGIN)
    ax.set_ylim(np.nanmin(zs) - VIEW_MARGIN, np.nanmax(zs) + VIEW_MARGIN)
    ax.set_aspect('equal', adjustable='box')
    ax.set_xlabel('X [m]')
    ax.set_ylabel('Z [m]')
    ax.set_title(f'Side view (X-Z), to scale; the paths at y = {plane_y:.3f} m',
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='lower left', fontsize=7, framealpha=0.85)


def _time_panel(ax, runs, value, ylabel, title, t_max):
    for r in runs:
        color, ls = r.style
        t, v = value(r)
        ax.plot(t, v, color=color, ls=ls, lw=1.4, label=r.label)
        if r.stall_t is not None:
            ax.axvline(r.stall_t, color=color, ls=':', lw=1.0)
    ax.set_xlim(-0.05, t_max)
    ax.set_xlabel('time since the goal t [s]')
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)


def experiment_figure(path: Path, title: str, runs: List[ObstacleRun],
                      obstacles: List[DrawnObstacle], rho_0: float, plane_y: float, start,
                      goal, t_max: float, v_max: float) -> Path:
    """One experiment's four panels (module docstring) into ``path`` (PNG)."""
    fig = plt.figure(figsize=(12.5, 8.6), dpi=DPI)
    grid = fig.add_gridspec(3, 2, width_ratios=(1.15, 1.0))
    ax_side = fig.add_subplot(grid[:, 0])
    ax_c = fig.add_subplot(grid[0, 1])
    ax_v = fig.add_subplot(grid[1, 1], sharex=ax_c)
    ax_t = fig.add_subplot(grid[2, 1], sharex=ax_c)
    fig.suptitle(title, fontsize=11)
    _side_view(ax_side, runs, obstacles, rho_0, plane_y, start, goal)
    _time_panel(ax_c, runs, lambda r: (r.t_c, r.d * 1e3), 'clearance [mm]',
                "Clearance arm-obstacles (the sim's PyBullet closest points)", t_max)
    for level, text in ((rho_0, r'$\rho_0$'), (0.5 * rho_0, r'0.5 $\rho_0$ (target)')):
        ax_c.axhline(level * 1e3, color='0.35', ls='--', lw=0.9)
        ax_c.annotate(text, xy=(1.0, level * 1e3), xycoords=('axes fraction', 'data'),
                      xytext=(-4, 3), textcoords='offset points', ha='right', fontsize=8,
                      color='0.3')
    ax_c.axhline(0.0, color='tab:red', lw=0.9)
    low = min([float(np.min(r.d)) for r in runs if r.d.size] + [0.0]) * 1e3
    high = max([float(np.max(r.d)) for r in runs if r.d.size] + [2 * rho_0]) * 1e3
    ax_c.set_ylim(low - 5, min(high, 4 * rho_0 * 1e3) + 5)
    ax_c.legend(loc='upper right', fontsize=7)
    _time_panel(ax_v, runs, lambda r: (r.t, r.speed), 'speed [m/s]',
                'Task-point speed (dotted: stall reported)', t_max)
    ax_v.axhline(v_max, color='0.35', ls='--', lw=0.9)
    ax_v.annotate(r'V$_{max}$', xy=(1.0, v_max), xycoords=('axes fraction', 'data'),
                  xytext=(-4, 3), textcoords='offset points', ha='right', fontsize=8)
    _time_panel(ax_t, runs, lambda r: (r.t, 100 * r.tau_fraction),
                r'max$_j$ |$\tau_j$| / $\tau_{max,j}$ [%]', 'Torques (largest share of a '
                "joint's peak torque)", t_max)
    ax_t.axhline(100.0, color='tab:red', ls=':', lw=1.0)
    ax_t.set_ylim(0, 110)
    return save(fig, path, DPI, rect=(0, 0, 1, 0.96))


CLOSER_THAN_START_M = 1e-3
"""[m] a run 'came nearer' than it started when its least clearance is this much below the
start's."""

OUTCOME_STYLES = {
    'arrived': ('o', 'tab:green', 'arrived (within 1 mm)'),
    'close': ('o', 'gold', 'arrived, but it came nearer than 0.5 rho_0 (and than at the start)'),
    'stalled': ('s', 'tab:orange', 'stall reported, held'),
    'stalled, arrived': ('P', 'tab:blue', 'stall reported, then arrived'),
    'not arrived': ('D', 'tab:purple', 'not arrived, no stall'),
    'contact': ('X', 'tab:red', 'contact'),
    'refused': ('x', '0.45', 'goal refused (arm within rho_0 at the goal), or the arm starts '
                'in the sphere'),
}


def stall_map_figure(path: Path, rows: Sequence[dict], sphere_radius: float,
                     middle_xz, start_xz, goal_xz, rho_0: float) -> Path:
    """The study's placements in the X-Z plane, one marker per placement and stall response
    (left: hold, right: escape), coloured by outcome."""
    fig, axes = plt.subplots(1, 2, figsize=(12.0, 6.6), dpi=DPI, sharey=True)
    for ax, response in zip(axes, ('hold', 'escape'), strict=True):
        seen = set()
        for row in rows:
            if row.get('goal_refused'):
                outcome = 'refused'
            elif row['stall_response'] != response:
                continue
            elif row['contact']:
                outcome = 'contact'
            elif row['arrived'] and row['stalled']:
                outcome = 'stalled, arrived'
            elif row['arrived'] and row['min_clearance_m'] < min(
                    0.5 * rho_0, row['start_clearance_m'] - CLOSER_THAN_START_M):
                outcome = 'close'
            elif row['arrived']:
                outcome = 'arrived'
            elif row['stalled']:
                outcome = 'stalled'
            else:
                outcome = 'not arrived'
            marker, color, text = OUTCOME_STYLES[outcome]
            x, z = middle_xz[0] + row['dx_m'], middle_xz[1] + row['dz_m']
            ax.plot(x, z, marker, color=color, ms=8, mew=2,
                    label=text if outcome not in seen else None)
            seen.add(outcome)
        ax.add_patch(Circle(middle_xz, sphere_radius, fill=False, ec=OBSTACLE_COLOR, ls='--',
                            lw=1.0, label=f'sphere r = {sphere_radius * 1e3:.0f} mm at the '
                            'middle'))
        ax.plot((start_xz[0], goal_xz[0]), (start_xz[1], goal_xz[1]), color='0.3', ls=':',
                lw=1.0, label='straight line')
        ax.plot(*start_xz, 'o', color='0.2', mfc='white', ms=6)
        ax.plot(*goal_xz, '*', color='0.1', ms=11)
        ax.set_aspect('equal', adjustable='datalim')
        ax.set_title(f'stall_response: {response}', fontsize=10)
        ax.set_xlabel('X of the sphere centre [m]')
        ax.grid(True, alpha=0.3)
        ax.annotate('above the elbow (y = -0.10 m)', xy=(0.36, 1.055), ha='center',
                    va='top', fontsize=8, color='0.3')
        ax.annotate('on the line\n(y = -0.150 m)', xy=(middle_xz[0] + 0.09, middle_xz[1]),
                    ha='left', va='center', fontsize=8, color='0.3')
        ax.legend(loc='lower left', fontsize=7, framealpha=0.9)
    axes[0].set_ylabel('Z of the sphere centre [m]')
    fig.suptitle('Which placements of a 5 cm sphere stall the paper move (planar, sliding law, '
                 'closed loop without ROS; markers at the sphere centre)', fontsize=11)
    return save(fig, path, DPI, rect=(0, 0, 1, 0.95))

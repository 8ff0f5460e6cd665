"""Obstacle avoidance without ROS: the production servo rule on the PyBullet plant with
obstacles, and the study of which placements stall.

    python -m puma_osc.studies.obstacles.stall [--out results/obstacle] [--quick]

``simulate`` is one closed loop in this process, timed as the lockstep graph is: the PyBullet
plant (``sim_bridge.core.plant``, 1 kHz, obstacles as static bodies of
``sim_bridge.core.obstacles``), the parameter level's evaluation (``osm.evaluate``) every 20 ms,
``ServoRule.update`` every 10 ms with the dynamics of the latest evaluation, the torque held
between ticks. Its clearance is the plant's (PyBullet's closest points), not the controller's.

The study (``main``): the paper's move (0.30 m straight down from the start pose, planar,
joints 2, 3, 5) with one sphere of radius 5 cm centred on the plane of motion, on a grid of
placements around the middle of the line (X offsets -6..+8 cm, Z offsets -4..+4 cm, steps of
2 cm), and on a grid above the elbow's path at y = -0.10 m (between the upper arm's plane and
the forearm's: the forearm experiment's region), each with the stall response 'hold' and with
'escape', sliding law; a placement whose goal the servo refuses (the arm within rho_0 of the
sphere at the goal) is not run. For each it records whether a stall was
reported, whether the goal was reached within 1 mm, the least clearance and contact. It writes
``stall_map.json`` and ``stall_map.png`` into --out.
"""

import argparse
from dataclasses import dataclass, replace
import json
from pathlib import Path
import sys
import time

import numpy as np

from puma_osc.control import obstacles as avoidance
from puma_osc.control.rule import RuleConfig, ServoRule
from puma_osc.control.servo_config import SERVO_PARAMETERS, make_servo_config, rule_config
from puma_osc.core import robot
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.model import build_model
from puma_osc.core.obstacle_set import ADD, SPHERE, MarkerData, ObstacleSet
from puma_osc.core.opspace import Dynamics, OperationalSpaceModel
from puma_osc.core.params import defaults
from puma_osc.core.status import Status

PHYSICS_DT = 1e-3  # [s]
SERVO_EVERY = 10  # physics steps per servo tick (100 Hz)
DYNAMICS_EVERY = 20  # physics steps per evaluation of the parameter level (50 Hz)
PAPER_MOVE = 0.30  # [m] straight down
ARRIVAL_TOLERANCE = 1e-3  # [m]


@dataclass
class LoopRun:
    """Servo-tick samples of one closed loop: t (n,) [s]; x, xdot (n, m); tau (n, 6) [N m];
    saturated (n,); scale (n,); stall (n,); min_rho (n,) [m] (the controller's, inf when no
    pair is near); clearance (n,) [m] and contact (n,) (the plant's); x_goal (m,); events:
    [(t, name, detail)]."""

    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    tau: np.ndarray
    saturated: np.ndarray
    scale: np.ndarray
    stall: np.ndarray
    min_rho: np.ndarray
    clearance: np.ndarray
    contact: np.ndarray
    x_goal: np.ndarray
    events: list

    @property
    def error(self) -> np.ndarray:
        pos = 2 if self.x.shape[1] == 3 else 3
        return np.linalg.norm(self.x[:, :pos] - self.x_goal[:pos], axis=1)

    @property
    def arrived(self) -> bool:
        return bool(self.error[-1] <= ARRIVAL_TOLERANCE)

    @property
    def arrival_s(self) -> 'float | None':
        """[s] the first tick from which the error stays within 1 mm (None: never)."""
        out = np.flatnonzero(self.error > ARRIVAL_TOLERANCE)
        if out.size and out[-1] == len(self.t) - 1:
            return None
        return float(self.t[out[-1] + 1]) if out.size else 0.0

    @property
    def stalled(self) -> bool:
        return bool(np.any(self.stall > 0))


LAW_AND_FIELD = {'overspeed_monitor': False}
"""The study maps what the law and the field do: the over-speed monitor (a safety net that holds
an arm gone fast, docs/servo-level.md) is off, since a sphere close to the start pose makes the
field push the tool past its limit in the first ticks, and the run would end in a hold."""


def servo_values(**overrides) -> dict:
    """The servo's parameter values (the table's defaults, ``LAW_AND_FIELD``) with
    ``overrides``."""
    v = defaults(SERVO_PARAMETERS)
    v.update(LAW_AND_FIELD)
    v.update(overrides)
    return v


def sphere(marker_id: int, center, radius: float) -> MarkerData:
    """An ADD marker of a sphere [m] in base_link."""
    return MarkerData('', marker_id, SPHERE, ADD, 'base_link', 0, tuple(float(c) for c in center),
                      (0.0, 0.0, 0.0, 1.0), (2.0 * radius,) * 3)


def simulate(markers=(), *, coords: str = 'planar', duration: float = 4.0,
             goal_offset=(0.0, -PAPER_MOVE, 0.0), servo=None, moving=None) -> LoopRun:
    """One closed loop of the paper's start pose towards x_start + goal_offset (planar: dX, dZ,
    dtheta; spatial: dX, dY, dZ, da, db, dc) with the obstacles ``markers`` (MarkerData, ADD),
    for ``duration`` s. ``servo``: servo parameter overrides (``servo_values``). ``moving``:
    a function t [s] -> list of MarkerData, the obstacles at t (applied every 20 ms)."""
    from sim_bridge.core.obstacles import ObstacleBodies
    from sim_bridge.core.plant import Plant, PlantOptions

    cfg = make_servo_config(servo_values(coords=coords, **(servo or {})))
    osm = OperationalSpaceModel(build_model(), coords)
    rule_cfg = rule_config(cfg)
    rule = ServoRule(osm, rule_cfg)
    held = tuple(robot.PLANAR_HELD) if coords == 'planar' else ()
    plant = Plant(PlantOptions(held_joints=held))
    try:
        bodies = ObstacleBodies(plant.physics_client, plant.robot_body)
        world = ObstacleSet()
        world.receive(list(markers), 0)
        plant.release_brakes()
        q = plant.state().q
        x_goal = osm.forward(q) + np.asarray(goal_offset, dtype=float)
        rule.set_obstacles(world.ordered())
        bodies.sync(world.ordered())
        log = {k: [] for k in ('t', 'x', 'xdot', 'tau', 'saturated', 'scale', 'stall',
                               'min_rho', 'clearance', 'contact')}
        events = []
        dyn = None
        tau = np.zeros(6)
        for i in range(int(round(duration / PHYSICS_DT)) + 1):
            stamp = i * 1_000_000
            if moving is not None and i % 20 == 0:
                world = ObstacleSet()
                world.receive(list(moving(i * PHYSICS_DT)), stamp)
                rule.set_obstacles(world.ordered())
                bodies.sync(world.ordered())
            if i % SERVO_EVERY == 0:
                s = plant.state()
                if i % DYNAMICS_EVERY == 0:
                    d = osm.evaluate(s.q)
                    dyn = Dynamics(stamp, s.q.copy(), d.x, d.Lambda, d.Pi, d.p,
                                   d.condition_number)
                out = rule.update(s.q, s.qdot, stamp, dyn, x_goal)
                if out.status != Status.TRACKING:
                    raise RuntimeError(f't = {i * PHYSICS_DT:.3f} s: {out.reason}')
                tau = out.tau
                plant.set_command(tau)
                ob = out.obstacle
                c = bodies.clearance()
                log['t'].append(i * PHYSICS_DT)
                log['x'].append(out.x)
                log['xdot'].append(out.xdot)
                log['tau'].append(tau)
                log['saturated'].append(out.saturated)
                log['scale'].append(1.0 if ob is None else ob.scale)
                log['stall'].append(0 if ob is None else ob.stall)
                log['min_rho'].append(np.inf if ob is None else ob.min_rho)
                log['clearance'].append(c.min_distance)
                log['contact'].append(c.contact)
                if ob is not None and ob.event is not None:
                    events.append((i * PHYSICS_DT, *ob.event))
            plant.step()
    finally:
        plant.close()
    arrays = {k: np.array(v) for k, v in log.items()}
    return LoopRun(x_goal=x_goal, events=events, **arrays)


def goal_refusal(markers, *, coords: str = 'planar', goal_offset=(0.0, -PAPER_MOVE, 0.0),
                 servo=None) -> 'str | None':
    """Why the servo would refuse the goal of ``simulate`` with these obstacles
    (``obstacles.check_goal``), or that the arm starts inside one; None when neither."""
    cfg = make_servo_config(servo_values(coords=coords, **(servo or {})))
    osm = OperationalSpaceModel(build_model(), coords)
    world = ObstacleSet()
    world.receive(list(markers), 0)
    q = robot.Q_PAPER_START.copy()
    x_goal = osm.forward(q) + np.asarray(goal_offset, dtype=float)
    field = avoidance.ObstacleField(osm, cfg.avoidance)
    rho, name, label = field.clearance_at(q, avoidance.ObstacleArrays(world.ordered()))
    if rho <= 0.0:
        return f'the {name} starts in obstacle {label} ({-rho * 1e3:.1f} mm deep)'
    try:
        avoidance.check_goal(field, world.ordered(), x_goal, q, cfg.goal_path_samples)
    except InvalidInputError as e:
        return str(e)
    return None


# -- the study -------------------------------------------------------------------------------

SPHERE_RADIUS = 0.05  # [m]
STUDY_DURATION_S = 8.0  # [s] simulated per placement


ELBOW_Y = -0.10  # [m] the elbow region's spheres: between the upper arm's and forearm's planes


def study_placements(quick: bool):
    """Centres of the sphere: (dX, dZ) offsets [m] from the middle of the line, on the plane of
    motion (a grid across and along the line), and absolute (X, Z) [m] at y = ELBOW_Y above
    the elbow's path (the forearm experiment's region): [(kind, a, b)]."""
    if quick:
        return [('line', dx, 0.0) for dx in (-0.04, 0.0, 0.02, 0.04)]
    line = [('line', round(float(dx), 3), round(float(dz), 3))
            for dz in np.arange(-0.04, 0.041, 0.02) for dx in np.arange(-0.06, 0.081, 0.02)]
    elbow = [('elbow', round(float(x), 3), round(float(z), 3))
             for z in (1.08, 1.10, 1.12, 1.14) for x in (0.30, 0.34, 0.38, 0.42)]
    return line + elbow


def run_study(out: Path, quick: bool = False, say=print) -> dict:
    osm = OperationalSpaceModel(build_model(), 'planar')
    x0 = osm.forward(robot.Q_PAPER_START)
    plane_y = float(osm.tool_position(robot.Q_PAPER_START)[1])
    middle = np.array([x0[0], plane_y, x0[1] - PAPER_MOVE / 2])
    rows = []
    for kind, a, b in study_placements(quick):
        if kind == 'line':
            dx, dz = a, b
            centre = middle + np.array([dx, 0.0, dz])
        else:
            centre = np.array([a, ELBOW_Y, b])
            dx, dz = a - middle[0], b - middle[2]
        reason = goal_refusal([sphere(1, centre, SPHERE_RADIUS)])
        if reason is not None:
            rows.append({'dx_m': float(dx), 'dz_m': float(dz), 'y_m': float(centre[1]),
                         'stall_response': None, 'goal_refused': reason})
            say(f'  {kind} ({centre[0]:.3f}, {centre[1]:.3f}, {centre[2]:.3f}): goal refused: '
                f'{reason}')
            continue
        for response in ('hold', 'escape'):
            t = time.perf_counter()
            run = simulate([sphere(1, centre, SPHERE_RADIUS)], duration=STUDY_DURATION_S,
                           servo={'stall_response': response})
            row = {'dx_m': float(dx), 'dz_m': float(dz), 'y_m': float(centre[1]),
                   'stall_response': response,
                   'stalled': run.stalled, 'arrived': run.arrived,
                   'arrival_s': run.arrival_s,
                   'final_error_m': float(run.error[-1]),
                   'start_clearance_m': float(run.clearance[0]),
                   'min_clearance_m': float(np.min(run.clearance)),
                   'contact': bool(np.any(run.contact)),
                   'events': [[float(e[0]), e[1], e[2]] for e in run.events]}
            rows.append(row)
            say(f'  {kind} ({centre[0]:.3f}, {centre[1]:.3f}, {centre[2]:.3f}), {response:6}: '
                f'{"STALL" if row["stalled"] else "no stall"}, '
                f'{"arrived" if row["arrived"] else "not arrived"} '
                f'({row["final_error_m"] * 1e3:.2f} mm), clearance '
                f'{row["min_clearance_m"] * 1e3:.1f} mm{" CONTACT" if row["contact"] else ""} '
                f'[{time.perf_counter() - t:.1f} s]')
    result = {'move': 'paper move, 0.30 m down, planar, sliding law',
              'sphere_radius_m': SPHERE_RADIUS, 'line_middle_m': middle.tolist(),
              'placements': rows}
    out.mkdir(parents=True, exist_ok=True)
    (out / 'stall_map.json').write_text(json.dumps(result, indent=1) + '\n')
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='obstacle_study', description=__doc__.split('\n')[0])
    ap.add_argument('--out', default='results/obstacle')
    ap.add_argument('--quick', action='store_true', help='four placements only')
    ns = ap.parse_args(argv)
    run_study(Path(ns.out), ns.quick)
    return 0


if __name__ == '__main__':
    sys.exit(main())


__all__ = ['LoopRun', 'simulate', 'sphere', 'servo_values', 'replace', 'RuleConfig',
           'avoidance']

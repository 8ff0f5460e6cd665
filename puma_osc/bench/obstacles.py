"""Benchmark of the obstacle term in the servo tick (``ObstacleField.evaluate``), in process.

    python -m puma_osc.bench.obstacles [--repeat 3000] [--loop-s 4]

At the paper's start pose, planar, the default five points (tool, wrist, forearm, elbow, upper
arm), ten obstacles placed in four ways: all far from the arm (coal's closest pair is beyond
rho_0: nothing more is read), three spheres placed near the arm (two end up within rho_0),
three near among spheres, boxes and cylinders, and ten spheres near the tool (eight within
rho_0); the count within rho_0 is printed. Three parts, each beside the tick without
obstacles of the same run:

1. The obstacle term: one evaluation (coal's distances, the forces, torques, the approach
   limit, the stall monitor) [us], median, p90, p99 over --repeat calls. Targets on the
   median: <= 50 us with every obstacle far, <= 100 us with eight within rho_0. For the
   eight-within case, where the time goes (``_parts``): computeDistances, reading the pairs
   from coal, the Jacobians, the accelerations, the forces, the approach limit, the report.
2. The whole ServoRule.update, interleaved: each pass times one tick without obstacles, then
   one with the case's (the same state each tick), so that a load on the machine weighs on
   both alike; the ratio judged is the median of the passes' ratios. Target: <= 1.5 with ten
   obstacles, eight within rho_0.
3. The closed loop at 1 kHz in lockstep (``crossing_loop``): the servo rule at 1 kHz on the
   PyBullet plant (1 ms steps), the parameter level's dynamics at its rate, the paper move
   with the crossing sphere of config/experiments/obstacle_crossing.yaml moved at its rate
   (each message applied at its stamp, as the servo node does); the time of each tick (the
   obstacle set's update and ServoRule.update: what the servo node runs per tick). Target:
   p99 < 1 ms. The same loop without the obstacle beside it.

Every time is wall time (``--clock wall``) or the thread's CPU time (``--clock cpu``: the
time the code ran, without the turns a loaded machine gives other processes; a real-time
deadline is wall time, the code's own cost is CPU time). No asserts: the figures depend on the
machine, and a shared machine's load moves the tails.
"""

import argparse
import os
import time

import numpy as np
import pinocchio as pin
import yaml

from puma_osc.control import obstacles as av
from puma_osc.control.gains import SlidingGains, axis_layout
from puma_osc.control.rule import Dynamics, ServoRule, Status
from puma_osc.control.servo_config import SERVO_PARAMETERS, make_servo_config, rule_config
from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.core.obstacle_set import (
    ADD,
    CUBE,
    CYLINDER,
    SPHERE,
    MarkerData,
    ObstacleMover,
    ObstacleSet,
    markers_from_config,
)
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.core.params import defaults
from puma_osc.ros.paths import config_path

FAR_TARGET_US = 50.0  # the obstacle term, every obstacle far
NEAR_TARGET_US = 100.0  # the obstacle term, eight within rho_0
TICK_RATIO_TARGET = 1.5  # the whole tick with eight within, over the tick without obstacles
LOOP_P99_TARGET_US = 1000.0  # the 1 kHz lockstep tick with the crossing obstacle
LOOP_RATE_HZ = 1000.0
PLANE_Y = -0.15005
FAR_CASE = '10 spheres, all far from the arm'
CLOCKS = {'wall': time.perf_counter_ns, 'cpu': time.thread_time_ns}
_clock = CLOCKS['wall']  # main() sets it from --clock
NEAR_CASE = '10 spheres, all placed near the tool'


def _marker(i, kind, c, size=0.05):
    if kind == 'sphere':
        return MarkerData('', i, SPHERE, ADD, position=c, scale=(2 * size,) * 3)
    if kind == 'box':
        return MarkerData('', i, CUBE, ADD, position=c, orientation=(0.1, 0.2, 0.0, 0.9747),
                          scale=(0.08, 0.06, 0.1))
    return MarkerData('', i, CYLINDER, ADD, position=c, orientation=(0.3, 0.0, 0.0, 0.9539),
                      scale=(0.06, 0.06, 0.12))


FAR = [(0.9 + 0.1 * i, 0.6, 0.2) for i in range(10)]
NEAR = [(0.691, PLANE_Y, 0.80), (0.40, PLANE_Y, 1.08), (0.36, -0.10, 1.17)]
NEAR_ALL = [(0.60 + 0.012 * i, PLANE_Y + 0.01 * (i % 3), 0.80 - 0.004 * i)
            for i in range(10)]

CASES = {
    FAR_CASE: [('sphere', c) for c in FAR],
    '10 spheres, 3 placed near the arm': [('sphere', c) for c in NEAR + FAR[3:]],
    '10 mixed (4 spheres, 3 boxes, 3 cylinders), 3 near': (
        [('box', NEAR[0]), ('cylinder', NEAR[1]), ('sphere', NEAR[2])]
        + [(('sphere', 'box', 'cylinder')[i % 3], c) for i, c in enumerate(FAR[3:])]),
    NEAR_CASE: [('sphere', c) for c in NEAR_ALL],
}
TARGETS_US = {FAR_CASE: FAR_TARGET_US, NEAR_CASE: NEAR_TARGET_US}


def _arrays(case):
    s = ObstacleSet()
    s.receive([_marker(i, kind, c, 0.03 if c in NEAR_ALL else 0.05)
               for i, (kind, c) in enumerate(case)], 0)
    return av.ObstacleArrays(s.ordered())


def _percentiles(us) -> tuple:
    return tuple(float(v) for v in np.percentile(np.asarray(us, dtype=float), [50, 90, 99]))


def _stats(us) -> str:
    p50, p90, p99 = _percentiles(us)
    return f'median {p50:7.1f}   p90 {p90:7.1f}   p99 {p99:7.1f} us'


def _verdict(ok: bool) -> str:
    return 'met' if ok else 'MISSED'


def _parts(osm, field, q, qdot, J, desired, arrays, repeat: int) -> dict:
    """Median time [us] of each step of one evaluation (``ObstacleField.evaluate``'s order),
    timed one after the other on the same tick."""
    clock = _clock
    names = ('computeDistances (coal, 50 pairs)', 'read the pairs within rho_0 from coal',
             'point Jacobians', 'accelerations', 'forces (Lambda_p a n)',
             'approach limit', 'report and stall')
    times = {n: [] for n in names}
    state = av.AvoidanceState()
    active = field.active
    for i in range(repeat):
        osm.kinematics(q, qdot)
        t = [clock()]
        field._distances(arrays)
        t.append(clock())
        s, k, rho, P, N, _ = field.pairs(arrays)  # computes the distances again: subtracted
        t.append(clock())
        Jp = field.jacobians(s, P)
        t.append(clock())
        W = (N[:, None, :] @ Jp)[:, 0]
        accel = field._accel(rho, W @ qdot.take(active))
        t.append(clock())
        F = field.forces(q, Jp, N, accel)
        t.append(clock())
        field._approach_scale(J, W, rho, desired)
        t.append(clock())
        field._report(arrays, s, k, rho, np.sqrt((F * F).sum(axis=1)))
        field._stall(state, i, np.zeros(osm.m), np.zeros(osm.m), True, True, np.zeros(osm.m))
        t.append(clock())
        d = np.diff(t) * 1e-3
        d[1] -= d[0]
        for n, v in zip(names, d, strict=True):
            times[n].append(v)
    return {n: float(np.median(v)) for n, v in times.items()}


def obstacle_term(repeat: int):
    """Part 1 (module docstring)."""
    osm = OperationalSpaceModel(build_model(), 'planar')
    field = av.ObstacleField(osm, av.AvoidanceGains())
    q = robot.Q_PAPER_START.copy()
    qdot = np.zeros(6)
    kin = osm.kinematics(q, qdot)
    d = osm.evaluate(q)
    x_tilde = np.array([0.0, 0.3, 0.0])
    gains = SlidingGains.from_table1(3, osm.position_axes, osm.orientation_axes)
    desired = av.desired_velocity_blocks('sliding', gains, axis_layout(3, (0, 1), (2,)),
                                         x_tilde)
    print(f'1. obstacle term (ObstacleField.evaluate), {len(field.gains.points)} points '
          f'({", ".join(field.gains.points)}), {repeat} calls each:')
    for name, case in CASES.items():
        arrays = _arrays(case)
        osm.kinematics(q, qdot)
        within = field.evaluate(q, kin.J, x_tilde, kin.xdot, d.Lambda, desired, arrays,
                                av.AvoidanceState(), 0).within
        times = []
        for i in range(repeat):
            osm.kinematics(q, qdot)  # as in the tick: the placements of this q
            t0 = _clock()
            field.evaluate(q, kin.J, x_tilde, kin.xdot, d.Lambda, desired, arrays,
                           av.AvoidanceState(), i)
            times.append((_clock() - t0) * 1e-3)
        target = TARGETS_US.get(name)
        verdict = '' if target is None else (
            f'   (target median <= {target:g} us: {_verdict(np.median(times) <= target)})')
        print(f'  {name:52} ({within:2d} obstacles within) {_stats(times)}{verdict}')
    arrays = _arrays(CASES[NEAR_CASE])
    parts = _parts(osm, field, q, qdot, kin.J, desired, arrays, repeat)
    pairs = field.pairs(arrays)[2].size
    print(f'  where the time goes with {NEAR_CASE!r} ({pairs} pairs within rho_0), '
          'medians [us]:')
    for n, v in parts.items():
        print(f'    {n:44} {v:6.1f}')
    print(f'    {"sum":44} {sum(parts.values()):6.1f}')


def whole_tick(repeat: int):
    """Part 2 (module docstring)."""
    osm = OperationalSpaceModel(build_model(), 'planar')
    config = rule_config(make_servo_config(defaults(SERVO_PARAMETERS)))
    bare, rule = ServoRule(osm, config), ServoRule(osm, config)
    q = robot.Q_PAPER_START.copy()
    qdot = np.zeros(6)
    kin = osm.kinematics(q, qdot)
    d = osm.evaluate(q)
    dyns = [Dynamics(i * 10_000_000, q, d.x, d.Lambda, d.Pi, d.p, d.condition_number)
            for i in range(repeat)]
    goal = kin.x - np.array([0.0, 0.3, 0.0])
    clock = _clock
    print('2. whole ServoRule.update (sliding law, the same state each tick), each pass one '
          'tick without obstacles then one with them:')
    for name, case in CASES.items():
        rule.set_obstacles(_arrays(case).obstacles)
        bare.set_obstacles([])
        rule.reset()
        bare.reset()
        t = np.empty((repeat, 2))
        for i in range(repeat):
            stamp = i * 10_000_000
            t0 = clock()
            bare.update(q, qdot, stamp, dyns[i], goal)
            t1 = clock()
            rule.update(q, qdot, stamp, dyns[i], goal)
            t[i] = (t1 - t0, clock() - t1)
        t *= 1e-3
        ratio = float(np.median(t[:, 1] / t[:, 0]))
        verdict = (f'; target <= {TICK_RATIO_TARGET:g}: {_verdict(ratio <= TICK_RATIO_TARGET)}'
                   if name == NEAR_CASE else '')
        print(f'  {name:52}\n    without {_stats(t[:, 0])}\n    with    {_stats(t[:, 1])}\n'
              f"    with / without {ratio:.2f} (median of the passes' ratios){verdict}")


def crossing_loop(duration_s: float, with_obstacle: bool = True) -> dict:
    """Part 3 (module docstring): the ticks' times [us] (array), whether the move arrived
    (within 1 mm), the least rho the servo computed [m] and the ticks."""
    from sim_bridge.core.plant import Plant, PlantOptions

    exp = yaml.safe_load(config_path('experiments', 'obstacle_crossing.yaml').read_text())
    values = defaults(SERVO_PARAMETERS)
    values.update(rate_hz=LOOP_RATE_HZ)
    cfg = make_servo_config(values)
    osm = OperationalSpaceModel(build_model(), 'planar')
    rule = ServoRule(osm, rule_config(cfg))
    period_ns = int(round(1e9 / LOOP_RATE_HZ))
    dynamics_every = int(round(LOOP_RATE_HZ / cfg.parameter_rate_hz))
    mover = ObstacleMover(markers_from_config(exp['obstacles']) if with_obstacle else [],
                          int(round(1e9 / float(exp['obstacle_rate_hz']))), lead_ns=0)
    mover.start(0)
    world = ObstacleSet()
    world.receive(mover.message(0) if with_obstacle else [], 0)
    rule.set_obstacles(world.ordered())
    plant = Plant(PlantOptions(held_joints=tuple(robot.PLANAR_HELD), dt=period_ns * 1e-9))
    clock = _clock
    times, min_rho = [], np.inf
    try:
        plant.release_brakes()
        x_goal = osm.forward(plant.state().q) + np.array([0.0, -0.3, 0.0])
        dyn = None
        ticks = int(round(duration_s * LOOP_RATE_HZ))
        for i in range(ticks):
            stamp = i * period_ns
            s = plant.state()
            if i % dynamics_every == 0:
                d = osm.evaluate(s.q)
                dyn = Dynamics(stamp, s.q.copy(), d.x, d.Lambda, d.Pi, d.p, d.condition_number)
            for markers in mover.due(stamp):
                world.receive(markers, stamp)
            t0 = clock()
            if world.due(stamp):
                world.advance(stamp)
                rule.set_obstacles(world.ordered())
            out = rule.update(s.q, s.qdot, stamp, dyn, x_goal)
            times.append((clock() - t0) * 1e-3)
            if out.status != Status.TRACKING:
                raise RuntimeError(f't = {stamp * 1e-9:.3f} s: {out.reason}')
            if out.obstacle is not None:
                min_rho = min(min_rho, out.obstacle.min_rho)
            plant.set_command(out.tau)
            plant.step()
        error = float(np.linalg.norm(osm.task_error(osm.forward(plant.state().q), x_goal)[:2]))
    finally:
        plant.close()
    return {'times': np.array(times), 'arrived': error < 1e-3, 'error': error,
            'min_rho': min_rho, 'ticks': ticks}


def lockstep_loop(duration_s: float):
    """Part 3, printed."""
    print(f'3. closed loop in lockstep at {LOOP_RATE_HZ:g} Hz, {duration_s:g} s of the paper '
          'move on the PyBullet plant, the time of each servo tick:')
    bare = crossing_loop(duration_s, with_obstacle=False)
    run = crossing_loop(duration_s)
    p99 = _percentiles(run['times'])[2]
    for label, r in (('without obstacles', bare), ('crossing sphere', run)):
        rho = '' if not np.isfinite(r['min_rho']) else f', least rho {r["min_rho"] * 1e3:.1f} mm'
        print(f'  {label:18} {r["ticks"]} ticks: {_stats(r["times"])}, max '
              f'{r["times"].max():7.1f} us (final error {r["error"] * 1e3:.2f} mm{rho})')
    print(f'  crossing sphere: p99 {p99:.1f} us < {LOOP_P99_TARGET_US:g} us: '
          f'{_verdict(p99 < LOOP_P99_TARGET_US)}')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench.obstacles', description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=3000)
    ap.add_argument('--loop-s', type=float, default=4.0,
                    help='seconds of the 1 kHz closed loop (0: skip it)')
    ap.add_argument('--clock', choices=sorted(CLOCKS), default='wall',
                    help="wall: time.perf_counter; cpu: this thread's CPU time, which the "
                         "other processes of a loaded machine do not inflate")
    ns = ap.parse_args(argv)
    global _clock
    _clock = CLOCKS[ns.clock]
    print(f'pinocchio {pin.__version__}; clock: {ns.clock}; load average '
          f'{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs')
    obstacle_term(ns.repeat)
    whole_tick(ns.repeat)
    if ns.loop_s > 0:
        lockstep_loop(ns.loop_s)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

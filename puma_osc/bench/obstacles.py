"""Benchmark of the obstacle term in the servo tick (``ObstacleField.evaluate``), in process.

    python -m puma_osc.bench.obstacles [--repeat 3000]

At the paper's start pose, planar, the default five points (tool, wrist, forearm, elbow, upper
arm), ten obstacles placed in four ways: all far from the arm (every pair culled by its
bounding sphere: the tick of a servo that has obstacles but none near), three spheres placed
near the arm (two end up within rho_0), three near among spheres, boxes and cylinders, and
ten spheres near the tool (eight within rho_0); the count within rho_0 is printed. Each
figure is the time of one evaluation (geometry, forces, torques, the approach limit, the
stall monitor) [us]: median, p90, p99 over --repeat calls, with the target (issue 11: <= 50 us
for 10 obstacles and 5 points, taken on the median; the machine's load moves the tail). Then
the whole ServoRule.update without obstacles and in the same cases, for scale. No asserts: the
figures depend on the machine.
"""

import argparse
import time

import numpy as np

from puma_osc.control import obstacles as av
from puma_osc.control.gains import SlidingGains, axis_layout
from puma_osc.control.rule import Dynamics, ServoRule
from puma_osc.control.servo_config import SERVO_PARAMETERS, make_servo_config, rule_config
from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.core.obstacle_set import ADD, CUBE, CYLINDER, SPHERE, MarkerData, ObstacleSet
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.core.params import defaults

TARGET_US = 50.0
PLANE_Y = -0.15005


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
    '10 spheres, all far from the arm': [('sphere', c) for c in FAR],
    '10 spheres, 3 placed near the arm': [('sphere', c) for c in NEAR + FAR[3:]],
    '10 mixed (4 spheres, 3 boxes, 3 cylinders), 3 near': (
        [('box', NEAR[0]), ('cylinder', NEAR[1]), ('sphere', NEAR[2])]
        + [(('sphere', 'box', 'cylinder')[i % 3], c) for i, c in enumerate(FAR[3:])]),
    '10 spheres, all placed near the tool': [('sphere', c) for c in NEAR_ALL],
}


def _arrays(case):
    s = ObstacleSet()
    s.receive([_marker(i, kind, c, 0.03 if c in NEAR_ALL else 0.05)
               for i, (kind, c) in enumerate(case)], 0)
    return av.ObstacleArrays(s.ordered())


def _stats(us) -> str:
    us = np.asarray(us, dtype=float)
    p50, p90, p99 = np.percentile(us, [50, 90, 99])
    return f'median {p50:7.1f}   p90 {p90:7.1f}   p99 {p99:7.1f} us'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench.obstacles', description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=3000)
    ns = ap.parse_args(argv)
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
    print(f'obstacle term (ObstacleField.evaluate), {len(field.gains.points)} points '
          f'({", ".join(field.gains.points)}), {ns.repeat} calls each:')
    medians = {}
    for name, case in CASES.items():
        arrays = _arrays(case)
        osm.kinematics(q, qdot)
        within = field.evaluate(q, kin.J, x_tilde, kin.xdot, d.Lambda, desired, arrays,
                                av.AvoidanceState(), 0).within
        times = []
        for i in range(ns.repeat):
            osm.kinematics(q, qdot)  # as in the tick: the placements of this q
            t0 = time.perf_counter_ns()
            field.evaluate(q, kin.J, x_tilde, kin.xdot, d.Lambda, desired, arrays,
                           av.AvoidanceState(), i)
            times.append((time.perf_counter_ns() - t0) * 1e-3)
        medians[name] = float(np.median(times))
        met = 'met' if medians[name] <= TARGET_US else 'MISSED'
        print(f'  {name:52} ({within:2d} obstacles within) {_stats(times)}   '
              f'(target median <= {TARGET_US:g} us: {met})')
    rule = ServoRule(osm, rule_config(make_servo_config(defaults(SERVO_PARAMETERS))))
    dyns = [Dynamics(i * 10_000_000, q, d.x, d.Lambda, d.Pi, d.p, d.condition_number)
            for i in range(ns.repeat)]
    goal = kin.x - x_tilde
    print('whole ServoRule.update (sliding law, the same state each tick), for scale:')
    for name, case in [('no obstacle', None)] + list(CASES.items()):
        rule.set_obstacles([] if case is None else _arrays(case).obstacles)
        rule.reset()
        times = []
        for i in range(ns.repeat):
            t0 = time.perf_counter_ns()
            rule.update(q, qdot, i * 10_000_000, dyns[i], goal)
            times.append((time.perf_counter_ns() - t0) * 1e-3)
        print(f'  {name:52} {_stats(times)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

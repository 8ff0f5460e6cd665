"""Benchmark of the parameter level: one full evaluation of x, J, Lambda, Pi, p.

    python -m puma_osc.bench.model [--n 3000]

Prints, for planar and spatial coordinates, the median and p99 time per evaluation beside the
"Pinocchio floor": the bare Pinocchio calls that the evaluation needs (frame Jacobian, CRBA,
gravity, and per moving joint one Coriolis matrix and one Jacobian time variation), and their
ratio. Targets (issue 2): planar median <= 60 us, spatial median <= 150 us, both <= 3x floor.
"""

import argparse
import time

import numpy as np
import pinocchio as pin

from puma_osc.core import model as pm
from puma_osc.core import robot
from puma_osc.core.opspace import OperationalSpaceModel


def _times(fn, n: int) -> np.ndarray:
    for _ in range(min(200, n)):
        fn()
    out = np.empty(n)
    clock = time.perf_counter
    for i in range(n):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out * 1e6


def _floor_fn(osm: OperationalSpaceModel, q: np.ndarray):
    model, data, fid = osm.model, osm.data, osm.frame_id
    units = [np.eye(6)[k] for k in osm.active]
    lwa = pin.LOCAL_WORLD_ALIGNED

    def floor():
        pin.computeFrameJacobian(model, data, q, fid, lwa)
        pin.crba(model, data, q)
        pin.computeGeneralizedGravity(model, data, q)
        for e in units:
            pin.computeCoriolisMatrix(model, data, q, e)
            pin.computeJointJacobiansTimeVariation(model, data, q, e)
            pin.getFrameJacobianTimeVariation(model, data, fid, lwa)
    return floor


def main(args=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--n', type=int, default=3000, help='evaluations per measurement')
    ns = ap.parse_args(args)
    model = pm.build_model()
    targets = {'planar': 60.0, 'spatial': 150.0}
    print(f'{"coords":8} {"eval med":>9} {"eval p99":>9} {"floor med":>10} {"ratio":>6}  target')
    for coords in ('planar', 'spatial'):
        osm = OperationalSpaceModel(model, coords)
        q = robot.Q_PAPER_START.copy()
        if coords == 'spatial':
            q[3], q[5] = 0.3, 0.2
        ev = _times(lambda osm=osm, q=q: osm.evaluate(q), ns.n)
        fl = _times(_floor_fn(osm, q), ns.n)
        med, p99, fmed = np.median(ev), np.percentile(ev, 99), np.median(fl)
        print(f'{coords:8} {med:8.1f}us {p99:8.1f}us {fmed:9.1f}us {med / fmed:6.2f}  '
              f'median <= {targets[coords]:.0f} us and ratio <= 3: '
              f'{"met" if med <= targets[coords] and med / fmed <= 3 else "MISSED"}')
    kin = OperationalSpaceModel(model, 'planar')
    q, qd = robot.Q_PAPER_START, np.zeros(6)
    kt = _times(lambda: kin.kinematics(q, qd), ns.n)
    print(f'servo kinematics (x, xdot, J, cond), planar: median {np.median(kt):.1f} us, '
          f'p99 {np.percentile(kt, 99):.1f} us')


if __name__ == '__main__':
    main()

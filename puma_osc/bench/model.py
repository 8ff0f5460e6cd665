"""Benchmark of the parameter level: one full evaluation of x, J, Lambda, Pi, p.

    python -m puma_osc.bench.model [--n 5000]

For planar and spatial coordinates it times ``OperationalSpaceModel.evaluate`` beside its
"Pinocchio floor", the bare Pinocchio calls from Python and nothing else: the calls the
evaluation makes: the frame Jacobian, CRBA, gravity, and per moving joint one Coriolis matrix
and one frame Jacobian time variation read from it (computeCoriolisMatrix leaves the joint
Jacobians' time variation in data).

What the rest is: ``python_part`` times the evaluation with Pinocchio's functions answered
from a cache (each call returns a copy of the result it gave at q, as Pinocchio returns a fresh
array), less the time of the cache's calls alone: the Python between the calls (the checks, the
numpy algebra of eqs. 1-5, the result). floor + that part is printed against the evaluation,
and the part in units of one 3x3 matrix product (``a @ b``, timed in the same run): numpy's
cost per operation on such small arrays is its call overhead, so that count is how many array
operations the algebra makes, each at its floor.

The ratio target (<= 3) is judged against the evaluation's floor, from interleaved
measurements: each pass times one evaluation, then one floor, so that a load on the machine
weighs on both alike, and the judged ratio is the median of the
passes' ratios (eval / floor of the same pass). The ratio of the interleaved medians and of
the medians of each function run alone (back to back, caches warm for it) are printed too,
with every median and p99. The absolute targets: planar median <= 60 us, spatial median
<= 150 us.
"""

import argparse
import os
import time
import types

import numpy as np
import pinocchio as pin

from puma_osc.core import model as pm
from puma_osc.core import opspace, robot
from puma_osc.core.opspace import OperationalSpaceModel

MEDIAN_TARGET_US = {'planar': 60.0, 'spatial': 150.0}  # [us] the evaluation's median
RATIO_TARGET = 3.0  # evaluation <= 3x its Pinocchio floor


def _times(fn, n: int) -> np.ndarray:
    """n timings of fn() [us], after a warm-up."""
    for _ in range(min(200, n)):
        fn()
    out = np.empty(n)
    clock = time.perf_counter
    for i in range(n):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out * 1e6


def _interleaved(fns, n: int) -> np.ndarray:
    """(n, len(fns)) timings [us]: each pass runs every function once, in order."""
    for _ in range(min(200, n)):
        for fn in fns:
            fn()
    out = np.empty((n, len(fns)))
    clock = time.perf_counter
    for i in range(n):
        row = out[i]
        for j, fn in enumerate(fns):
            t0 = clock()
            fn()
            row[j] = clock() - t0
    return out * 1e6


def floor_calls(osm: OperationalSpaceModel, q: np.ndarray):
    """The bare Pinocchio calls of one evaluation at q."""
    model, data, fid = osm.model, osm.data, osm.frame_id
    units = [np.eye(6)[k] for k in osm.active]
    lwa = pin.LOCAL_WORLD_ALIGNED

    def floor():
        pin.computeFrameJacobian(model, data, q, fid, lwa)
        pin.crba(model, data, q)
        pin.computeGeneralizedGravity(model, data, q)
        for e in units:
            pin.computeCoriolisMatrix(model, data, q, e)
            pin.getFrameJacobianTimeVariation(model, data, fid, lwa)
    return floor


def python_part(osm: OperationalSpaceModel, q: np.ndarray):
    """(evaluation with Pinocchio's answers cached, the cache's calls alone): two functions
    whose time difference is the Python of one evaluation between its Pinocchio calls (the
    first returns the evaluation)."""
    model, data, fid = osm.model, osm.data, osm.frame_id
    lwa = pin.LOCAL_WORLD_ALIGNED
    J6 = pin.computeFrameJacobian(model, data, q, fid, lwa)
    M = pin.crba(model, data, q)
    g = pin.computeGeneralizedGravity(model, data, q)
    C, dJ = {}, []
    for e in osm._units:
        C[id(e)] = pin.computeCoriolisMatrix(model, data, q, e)
        dJ.append(pin.getFrameJacobianTimeVariation(model, data, fid, lwa))
    pin.computeFrameJacobian(model, data, q, fid, lwa)  # data as the evaluation leaves it
    turn = [0]

    def jacobian_dot(*_):
        k = turn[0]
        turn[0] = (k + 1) % len(dJ)
        return dJ[k].copy()

    cache = types.SimpleNamespace(
        computeFrameJacobian=lambda *_: J6.copy(), crba=lambda *_: M.copy(),
        computeGeneralizedGravity=lambda *_: g.copy(),
        computeCoriolisMatrix=lambda _m, _d, _q, e: C[id(e)].copy(),
        getFrameJacobianTimeVariation=jacobian_dot)
    real = opspace.pin

    def cached():
        opspace.pin = cache
        try:
            return osm.evaluate(q)
        finally:
            opspace.pin = real

    def calls_alone():
        opspace.pin = cache
        try:
            cache.computeFrameJacobian(model, data, q, fid, lwa)
            cache.crba(model, data, q)
            cache.computeGeneralizedGravity(model, data, q)
            for e in osm._units:
                cache.computeCoriolisMatrix(model, data, q, e)
                cache.getFrameJacobianTimeVariation(model, data, fid, lwa)
        finally:
            opspace.pin = real
    return cached, calls_alone


def bench_configuration(coords: str) -> np.ndarray:
    """The configuration timed: the paper's start pose (spatial: wrist joints 4, 6 turned)."""
    q = robot.Q_PAPER_START.copy()
    if coords == 'spatial':
        q[3], q[5] = 0.3, 0.2
    return q


def _verdict(ok: bool) -> str:
    return 'met' if ok else 'MISSED'


def main(args=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--n', type=int, default=5000, help='passes per measurement')
    ns = ap.parse_args(args)
    model = pm.build_model()
    print(f'parameter evaluation [us], {ns.n} passes; floor: the Pinocchio calls the evaluation '
          'makes')
    print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs')
    print(f'{"coords":8} {"timing":12} {"":6} {"eval":>7} {"floor":>7}')
    for coords in ('planar', 'spatial'):
        osm = OperationalSpaceModel(model, coords)
        q = bench_configuration(coords)
        fns = (lambda osm=osm, q=q: osm.evaluate(q), floor_calls(osm, q))
        together = _interleaved(fns, ns.n)
        alone = np.column_stack([_times(fn, ns.n) for fn in fns])
        for i, (kind, t) in enumerate((('interleaved', together), ('alone', alone))):
            for stat, v in (('median', np.median(t, axis=0)),
                            ('p99', np.percentile(t, 99, axis=0))):
                label = kind if stat == 'median' else ''
                print(f'{coords if i == 0 and stat == "median" else "":8} {label:12} {stat:6} '
                      f'{v[0]:7.1f} {v[1]:7.1f}')
        per_pass = np.median(together[:, 0] / together[:, 1])
        med = np.median(together, axis=0)
        alone_med = np.median(alone, axis=0)
        target = MEDIAN_TARGET_US[coords]
        print(f'{"":8} eval/floor {per_pass:.2f} (median of the interleaved passes\' ratios) '
              f'<= {RATIO_TARGET:g}: {_verdict(per_pass <= RATIO_TARGET)}; '
              f'{med[0] / med[1]:.2f} of the interleaved medians, '
              f'{alone_med[0] / alone_med[1]:.2f} alone')
        print(f'{"":8} eval median {med[0]:.1f} us <= {target:.0f} us: '
              f'{_verdict(med[0] <= target)}')
        cached, calls_alone = python_part(osm, q)
        a, b = np.random.default_rng(0).random((2, 3, 3))
        py = _interleaved((cached, calls_alone, lambda a=a, b=b: a @ b), ns.n)
        part = float(np.median(py[:, 0] - py[:, 1]))
        product = float(np.median(py[:, 2]))
        print(f'{"":8} the rest: Python between the Pinocchio calls {part:.1f} us (evaluate() '
              f'with their answers cached, less the cache); floor + it {med[1] + part:.1f} us '
              f'against eval {med[0]:.1f} us; it is {part / product:.0f} times one 3x3 product '
              f"({product:.2f} us, numpy's per-call floor)")
    kin = OperationalSpaceModel(model, 'planar')
    q, qd = robot.Q_PAPER_START, np.zeros(6)
    kt = _times(lambda: kin.kinematics(q, qd), ns.n)
    print(f'servo kinematics (x, xdot, J, cond), planar: median {np.median(kt):.1f} us, '
          f'p99 {np.percentile(kt, 99):.1f} us')


if __name__ == '__main__':
    main()

"""Benchmark of the servo-level laws: compute time of one tick.

    python -m puma_osc.bench.control [--n 20000]

Prints the median and p99 time per call of ``sliding_step`` (planar m = 3 and spatial m = 6,
boundary layer and sgn), ``pd_law`` and ``velocity_pd_law``, on inputs that change every call
(a straight approach to the goal, through the saturation switch). The servo target is
p99 <= 100 us for the law (``P99_TARGET_US``; met/MISSED beside each row). No asserts: the
figures depend on the machine and its load.
"""

import argparse
from functools import partial
import time

import numpy as np

from puma_osc.control import (
    PDGains,
    SlidingGains,
    SlidingState,
    VelocityPDGains,
    axis_layout,
    pd_law,
    sliding_step,
    velocity_pd_law,
)

DT = 0.01  # servo period [s]
P99_TARGET_US = 100.0  # [us] the law's share of a servo tick, 99th percentile
LAYOUTS = {
    'planar': (3, np.array([0, 1]), np.array([2])),
    'spatial': (6, np.array([0, 1, 2]), np.array([3, 4, 5])),
}


def _inputs(m: int, n: int):
    """n (x_tilde, xdot) pairs along an approach from 0.3 m, varied so nothing is cached."""
    rng = np.random.default_rng(0)
    direction = rng.normal(size=m)
    direction /= np.linalg.norm(direction)
    r = np.linspace(0.3, 0.0, n)
    x_tilde = r[:, None] * direction + 1e-4 * rng.normal(size=(n, m))
    xdot = -0.381 * direction + 1e-2 * rng.normal(size=(n, m))
    return list(x_tilde), list(xdot)


def _sliding(gains, state, pos, ori, x_tilde, xdot):
    sliding_step(gains, state, x_tilde, xdot, DT, pos, ori)


def _velocity_pd(gains, pos, ori, x_tilde, xdot):
    velocity_pd_law(gains, x_tilde, xdot, pos, ori)


def _times(fn, args, warmup: int = 500) -> np.ndarray:
    n = len(args)
    for i in range(min(warmup, n)):
        fn(*args[i])
    out = np.empty(n)
    clock = time.perf_counter
    for i, a in enumerate(args):
        t0 = clock()
        fn(*a)
        out[i] = clock() - t0
    return out * 1e6


def main(args=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--n', type=int, default=20000, help='calls per measurement')
    ns = ap.parse_args(args)
    print(f'{"law":40} {"median [us]":>12} {"p99 [us]":>10}  p99 <= {P99_TARGET_US:g} us')

    def report(label, t):
        p99 = np.percentile(t, 99)
        verdict = 'met' if p99 <= P99_TARGET_US else 'MISSED'
        print(f'{label:40} {np.median(t):12.1f} {p99:10.1f}  {verdict}')

    for name, (m, pos, ori) in LAYOUTS.items():
        x_tilde, xdot = _inputs(m, ns.n)
        samples = list(zip(x_tilde, xdot, strict=True))
        for switching in ('boundary_layer', 'sgn'):
            gains = SlidingGains.from_table1(m, pos, ori, switching=switching)
            state = SlidingState.create(m)
            report(f'sliding_step {name} m={m} {switching}',
                   _times(partial(_sliding, gains, state, pos, ori), samples))
        # The servo node passes the AxisLayout itself (no index look-up per tick).
        gains = SlidingGains.from_table1(m, pos, ori)
        layout = axis_layout(m, pos, ori)
        report(f'sliding_step {name} m={m} layout arg',
               _times(partial(_sliding, gains, SlidingState.create(m), layout, None), samples))
        report(f'pd_law {name}', _times(partial(pd_law, PDGains(kp=35.0**2, kv=35.0)), samples))
        vpd = VelocityPDGains(kv=35.0, lam=35.0, v_max=0.381, omega_max=1.0)
        report(f'velocity_pd_law {name}', _times(partial(_velocity_pd, vpd, pos, ori), samples))


if __name__ == '__main__':
    main()

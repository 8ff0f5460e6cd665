"""``model``: print the operational-space model of the PUMA 560 at a joint configuration.

    model --q Q1 .. Q6 [--qdot QD1 .. QD6] [--coords planar|spatial] [--json]

Angles in rad, rates in rad/s. Exit codes: 0 ok, 2 bad input (usage, counts, non-finite
numbers, joint limits), 3 singular configuration (the model is not defined there).

Errors go to stderr as ``model: error: ...``; with --json they are one JSON object on stdout
instead: ``{"error": {"kind": "bad_input" | "singular", "message": "...", "exit_code": 2 | 3,
"condition_number": <cond(J)> (singular only; null when infinite)}}``.
"""

import argparse
import json
import math
import sys

import numpy as np

from puma_osc.core import model as pm
from puma_osc.core import robot
from puma_osc.core.errors import InvalidInputError, SingularConfigurationError
from puma_osc.core.opspace import COORDS, OperationalSpaceModel

EXIT_BAD_INPUT = 2
EXIT_SINGULAR = 3


EPILOG = ('Exit codes: 0 ok, 2 bad input (usage, counts, non-finite numbers, joint limits), '
          '3 singular configuration. With --json an error is a JSON object on stdout: '
          '{"error": {"kind", "message", "exit_code", "condition_number"}}.')


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are JSON on stdout when --json is on the command line."""

    json_errors = False

    def error(self, message):
        if self.json_errors:
            _print_error('bad_input', f'{self.prog}: {message}', EXIT_BAD_INPUT)
            raise SystemExit(EXIT_BAD_INPUT)
        super().error(message)


def _print_error(kind: str, message: str, code: int, cond=None):
    error = {'kind': kind, 'message': message, 'exit_code': code}
    if kind == 'singular':
        error['condition_number'] = cond if cond is not None and math.isfinite(cond) else None
    print(json.dumps({'error': error}))


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog='model', description=__doc__.split('\n')[0], epilog=EPILOG)
    p.add_argument('--q', nargs='+', required=True, metavar='Q',
                   help='the 6 joint angles [rad]')
    p.add_argument('--qdot', nargs='+', metavar='QD', help='the 6 joint rates [rad/s]')
    p.add_argument('--coords', choices=COORDS, default='planar',
                   help='operational coordinates (default: planar, the paper experiment)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    return p


def _vector(name: str, words, unit: str) -> np.ndarray:
    if len(words) != 6:
        raise InvalidInputError(f'--{name}: expected 6 numbers [{unit}], got {len(words)}')
    try:
        v = np.array([float(w) for w in words])
    except ValueError:
        raise InvalidInputError(f'--{name}: expected 6 numbers [{unit}], got {words}') from None
    if not np.all(np.isfinite(v)):
        raise InvalidInputError(f'--{name}: expected finite numbers, got {words}')
    return v


def _check_limits(q: np.ndarray):
    bad = [(i + 1, q[i]) for i in range(6) if not robot.Q_MIN[i] <= q[i] <= robot.Q_MAX[i]]
    if bad:
        text = ', '.join(f'q{j} = {v:.4g} rad not in [{robot.Q_MIN[j - 1]:.4g}, '
                         f'{robot.Q_MAX[j - 1]:.4g}]' for j, v in bad)
        raise InvalidInputError(f'--q: outside the joint limits: {text}')


def evaluate(q, qdot=None, coords='planar') -> dict:
    """The model as a JSON-ready dict (keys q, coords, x, J, Lambda, Pi, p, mu, cond)."""
    osm = OperationalSpaceModel(pm.build_model(), coords)
    dyn = osm.evaluate(q, qdot)
    return {
        'q': q.tolist(), 'coords': coords, 'x': dyn.x.tolist(), 'J': dyn.J.tolist(),
        'Lambda': dyn.Lambda.tolist(), 'Pi': dyn.Pi.tolist(), 'p': dyn.p.tolist(),
        'mu': None if dyn.mu is None else dyn.mu.tolist(),
        'condition_number': dyn.condition_number,
    }


def _print_text(out: dict):
    np.set_printoptions(precision=6, suppress=True, linewidth=120)
    axes = 'X [m], Z [m], theta [rad]' if out['coords'] == 'planar' else \
        'X, Y, Z [m], a, b, c [rad] (R = Ry(a) Rx(b) Rz(c))'
    print(f'coords: {out["coords"]}  ({axes})')
    print(f'cond(J) = {out["condition_number"]:.4g}')
    for key in ('q', 'x', 'J', 'Lambda', 'Pi', 'p', 'mu'):
        if out[key] is None:
            continue
        print(f'{key} =\n{np.array(out[key])}')


def main(args=None) -> int:
    parser = _parser()
    parser.json_errors = '--json' in (sys.argv[1:] if args is None else args)
    ns = parser.parse_args(args)
    try:
        q = _vector('q', ns.q, 'rad')
        _check_limits(q)
        qdot = None if ns.qdot is None else _vector('qdot', ns.qdot, 'rad/s')
        out = evaluate(q, qdot, ns.coords)
    except InvalidInputError as e:
        if ns.json:
            _print_error('bad_input', str(e), EXIT_BAD_INPUT)
        else:
            print(f'model: error: {e}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except SingularConfigurationError as e:
        # the message says what is singular (it starts with 'singular configuration' itself
        # for cond(J), with 'spatial coordinates' for the Euler representation)
        if ns.json:
            _print_error('singular', str(e), EXIT_SINGULAR, e.condition_number)
        else:
            print(f'model: error: {e}', file=sys.stderr)
        return EXIT_SINGULAR
    if ns.json:
        print(json.dumps(out))
    else:
        _print_text(out)
    return 0


if __name__ == '__main__':
    sys.exit(main())

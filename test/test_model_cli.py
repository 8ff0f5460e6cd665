"""The ``model`` executable answers as documented, in its own process."""

import json
import subprocess

import dh_reference as dh
from graph import executable
import numpy as np
import pytest

from puma_osc.core import robot

pytestmark = pytest.mark.pure


def run(*args):
    return subprocess.run([executable('model'), *args], capture_output=True, text=True,
                          timeout=60)


def test_json_output_has_the_documented_keys_and_values():
    """--json prints one object with q, coords, x, J, Lambda, Pi, p, mu; Lambda matches DH."""
    q = robot.Q_PAPER_START
    r = run('--q', *map(str, q), '--json')
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert {'q', 'coords', 'x', 'J', 'Lambda', 'Pi', 'p', 'mu'} <= set(out)
    assert out['coords'] == 'planar' and out['mu'] is None
    L, p = dh.planar_lambda_p(q)
    np.testing.assert_allclose(out['Lambda'], L, rtol=1e-6)
    np.testing.assert_allclose(out['p'], p, rtol=1e-6)
    assert np.array(out['Pi']).shape == (3, 6)


def test_qdot_gives_mu_and_spatial_gives_6_axes():
    """With --qdot and --coords spatial, mu has 6 entries and Pi is 6 x 21."""
    q = np.radians([0, 60, -170, 20, 30, 10])
    r = run('--q', *map(str, q), '--qdot', *['0.1'] * 6, '--coords', 'spatial', '--json')
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert len(out['mu']) == 6 and np.array(out['Pi']).shape == (6, 21)


def test_text_output_is_readable():
    """Without --json it prints labelled matrices."""
    r = run('--q', *map(str, robot.Q_PAPER_START))
    assert r.returncode == 0 and 'Lambda =' in r.stdout and 'cond(J)' in r.stdout


def test_bad_inputs_get_a_clear_message_and_nonzero_exit():
    """Wrong counts, non-finite numbers, limits and singular poses exit non-zero with a reason."""
    cases = [
        (['--q', '0', '1'], 'expected 6 numbers'),
        (['--q', '0', 'nan', '0', '0', '0', '0'], 'finite'),
        (['--q', '0', '1', '2', 'x', '0', '0'], 'expected 6 numbers'),
        (['--q', '0', '4.5', '0', '0', '0', '0'], 'joint limits'),
        (['--q', *map(str, robot.QR), '--coords', 'spatial'], 'singular'),
    ]
    for args, text in cases:
        r = run(*args)
        assert r.returncode != 0, args
        assert text in r.stderr, (args, r.stderr)


def test_errors_are_json_on_stdout_with_json():
    """--json: a bad input (exit 2) and a singular pose (exit 3) are one JSON object on stdout
    with the kind, the message and the exit code; nothing else is printed there."""
    r = run('--q', '0', 'nan', '0', '0', '0', '0', '--json')
    assert r.returncode == 2
    err = json.loads(r.stdout)['error']
    assert err['kind'] == 'bad_input' and err['exit_code'] == 2 and 'finite' in err['message']
    r = run('--q', '0', '1', '--json')  # argparse accepts it; the count is ours to check
    assert r.returncode == 2 and json.loads(r.stdout)['error']['kind'] == 'bad_input'
    r = run('--q', *map(str, robot.QR), '--coords', 'spatial', '--json')
    assert r.returncode == 3
    err = json.loads(r.stdout)['error']
    assert err['kind'] == 'singular' and err['exit_code'] == 3
    r = run('--json', '--coords', 'nowhere', '--q', '0')
    assert r.returncode == 2 and 'invalid choice' in json.loads(r.stdout)['error']['message']


def test_singular_message_says_it_once_and_help_lists_the_exit_codes():
    """The singular error is not prefixed twice; --help names every exit code."""
    r = run('--q', *map(str, robot.QR), '--coords', 'spatial')
    assert r.returncode == 3
    assert r.stderr.count('singular configuration') <= 1, r.stderr
    assert r.stderr.startswith('model: error: '), r.stderr
    h = run('--help')
    assert h.returncode == 0
    for text in ('Exit codes', '0 ok', '2 bad input', '3 singular'):
        assert text in h.stdout, text

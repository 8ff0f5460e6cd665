"""puma_osc.analysis.metrics.stamp_consistency: stamps that follow the physics, or not."""

import numpy as np
import pytest

from puma_osc.analysis import metrics as A
from puma_osc.core.status import Status

pytestmark = pytest.mark.pure

N = 200
DT_NS = 1_000_000  # [ns] one physics step


def _cruise(stamp_ns):
    """A cruise sampled at the physics steps t_k = k dt: nu(t) = 0.5 exp(-t), nu_dot = -nu;
    the records carry ``stamp_ns`` (the stamps under test)."""
    t = np.arange(N) * DT_NS * 1e-9
    nu = 0.5 * np.exp(-t)
    f = {name: np.zeros((N, 3)) for name in ('x', 'xdot', 'x_goal', 'x_tilde', 's', 'phi')}
    f['xdot'][:, 1] = -0.38  # at the saturated speed
    f['nu'] = np.repeat(nu[:, None], 3, axis=1)
    f['nu_dot'] = -f['nu']
    f['status'] = np.full((N, 1), float(Status.TRACKING))
    f['goal_seq'] = np.ones((N, 1))
    return A.ServoSeries(np.asarray(stamp_ns, dtype=np.int64), f)


def test_stamps_at_the_physics_steps_are_consistent():
    """Stamped at the steps they sample: d(nu)/dt over the stamps matches nu_dot (< 0.1 %)."""
    stamps = 1_000_000_000 + np.arange(N) * DT_NS
    assert A.stamp_consistency(_cruise(stamps)) < 1e-3


def test_stamps_at_publication_under_load_are_not():
    """Stamped when published, late by a random 0..2 ms each: far from nu_dot (> 20 %)."""
    late = np.random.default_rng(3).uniform(0.0, 2.0e6, N).astype(np.int64)
    stamps = 1_000_000_000 + np.arange(N) * DT_NS + late
    assert A.stamp_consistency(_cruise(np.maximum.accumulate(stamps))) > 0.2


def test_repeated_stamps_holds_and_rest_are_left_out():
    """A tick that re-used a stamp, hold ticks (nu = 0 in their records) and ticks at rest
    (nu < 1 behind the brakes, nu_dot ~ 0) are not the cruise; without nu < 1 no figure."""
    stamps = 1_000_000_000 + np.arange(N) * DT_NS
    s = _cruise(stamps)
    twice = A.ServoSeries(np.repeat(stamps, 2)[:N], {k: np.repeat(v, 2, axis=0)[:N]
                                                    for k, v in s.fields.items()})
    assert A.stamp_consistency(twice) < 1e-3
    status, nu = s.fields['status'].copy(), s.fields['nu'].copy()
    xdot = s.fields['xdot'].copy()
    status[::7], nu[::7] = float(Status.HOLD_NO_DATA), 0.0
    xdot[:120, 1] = -1e-4  # creeping first (most of the ticks): nu nearly constant
    nu[:120] = nu[120] + 1e-7 * np.arange(120)[:, None]
    mixed = A.ServoSeries(stamps, {**s.fields, 'status': status, 'nu': nu, 'xdot': xdot})
    assert A.stamp_consistency(mixed) < 1e-3
    still = A.ServoSeries(stamps, {**s.fields, 'nu': np.ones((N, 3))})
    assert A.stamp_consistency(still) is None

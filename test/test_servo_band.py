"""Near a singularity (cond_slow < cond(J) < cond_hold) every law slows down and none dies."""

import numpy as np
import pytest

from puma_osc.control import gains as G
from puma_osc.nodes.servo import CONTROLLERS, ServoLaw

LAYOUT = G.axis_layout(3, (0, 1), (2,))
X_TILDE = np.array([0.0, 0.30, 0.0])  # 0.30 m from the goal [m]
XDOT = np.zeros(3)


def _gains(controller):
    if controller.startswith('sliding'):
        return G.SlidingGains.from_table1(3, (0, 1), (2,))
    if controller == 'pd':
        return G.PDGains(kp=np.full(3, 1225.0), kv=np.full(3, 35.0))
    return G.VelocityPDGains(kv=np.full(3, 35.0), lam=np.full(3, 35.0), v_max=0.381,
                             omega_max=1.0)


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_every_law_steps_in_the_singularity_band(controller):
    """A speed scale below 1 (the band between cond_slow and cond_hold) raises for no law."""
    law = ServoLaw(controller, _gains(controller), LAYOUT, 0.01)
    out = law.step(X_TILDE, XDOT, 0.5)
    assert np.isfinite(out['u']).all()


def test_pd_slows_down_in_the_band():
    """PD of eq. (13) has no speed limit: in the band its position gain k_p, i.e. the desired
    velocity -(k_p / k_v) x~ it servoes to, is scaled like the other laws' speed limits."""
    law = ServoLaw('pd', _gains('pd'), LAYOUT, 0.01)
    full = law.step(X_TILDE, XDOT, 1.0)['u']
    half = law.step(X_TILDE, XDOT, 0.5)['u']
    np.testing.assert_allclose(half, 0.5 * full, rtol=1e-15)

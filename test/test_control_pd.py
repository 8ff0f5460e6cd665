"""The PD laws of eq. (13) and eqs. (14)-(16)."""

import math

import numpy as np
import pytest

from puma_osc.control.gains import PDGains, SlidingGains, VelocityPDGains
from puma_osc.control.pd import pd_law, velocity_pd_law
from puma_osc.control.sliding import SlidingState, desired_velocity, sliding_step
from puma_osc.core.errors import ConfigError, InvalidInputError

pytestmark = pytest.mark.pure

POS, ORI = np.array([0, 1]), np.array([2])


def _vpd(**kw):
    return VelocityPDGains(**{**dict(kv=35.0, lam=35.0, v_max=0.381, omega_max=1.0), **kw})


def test_pd_law_by_hand():
    """u = -k_v xdot - k_p x~ (13), per axis, with nu = 1."""
    out = pd_law(PDGains(kp=[100.0, 400.0, 9.0], kv=[20.0, 40.0, 6.0]),
                 [0.1, -0.2, 0.5], [1.0, 0.0, -2.0])
    np.testing.assert_allclose(out.u, [-20.0 - 10.0, 0.0 + 80.0, 12.0 - 4.5])
    np.testing.assert_array_equal(out.nu, 1.0)


def test_velocity_pd_law_by_hand():
    """Near the goal (nu = 1): u = -k_v (xdot + lambda x~) (14)-(16)."""
    g = _vpd(kv=10.0, lam=5.0)
    x_tilde, xdot = np.array([0.01, -0.02, 0.03]), np.array([0.1, 0.0, -0.1])
    out = velocity_pd_law(g, x_tilde, xdot, POS, ORI)
    np.testing.assert_array_equal(out.nu, 1.0)
    np.testing.assert_allclose(out.u, -10.0 * (xdot + 5.0 * x_tilde))


def test_velocity_pd_saturated_speed_is_v_max_towards_the_goal():
    """Far away the velocity that makes u = 0 has speed V_max along -x~ (the straight line)."""
    g = _vpd()
    x_tilde = np.array([0.3, -0.4, 0.0])
    out = velocity_pd_law(g, x_tilde, np.zeros(3), POS, ORI)
    # u = k_v nu xdot_d at rest: its position block points at the goal with magnitude k_v V_max.
    np.testing.assert_allclose(out.u[:2], 35.0 * 0.381 * np.array([-0.6, 0.8]), rtol=1e-12)
    target = -out.s  # at rest s = lambda nu x~, so u vanishes at xdot = -lambda nu x~
    zero = velocity_pd_law(g, x_tilde, target, POS, ORI)
    np.testing.assert_allclose(zero.u, 0.0, atol=1e-15)
    assert np.linalg.norm(target[:2]) == pytest.approx(0.381)


def test_velocity_pd_nu_and_surface_match_the_sliding_law():
    """nu and s of eqs. (14)-(16) are those of the sliding law (eqs. 15, 17) for equal gains."""
    rng = np.random.default_rng(7)
    sg = SlidingGains.from_table1(3, POS, ORI)
    g = _vpd(lam=35.0, omega_max=sg.omega_max)
    for _ in range(10):
        x_tilde, xdot = rng.normal(size=3) * 0.2, rng.normal(size=3) * 0.2
        a = velocity_pd_law(g, x_tilde, xdot, POS, ORI)
        b = sliding_step(sg, SlidingState.create(3), x_tilde, xdot, 0.01, POS, ORI)
        np.testing.assert_allclose(a.nu, b.nu, rtol=1e-15)
        np.testing.assert_allclose(a.s, b.s, rtol=1e-15)
        np.testing.assert_allclose(xdot - a.s, desired_velocity(g, x_tilde, POS, ORI))


@pytest.mark.parametrize('args', [
    ([math.nan, 0.0, 0.0], [0.0, 0.0, 0.0]),
    ([0.0, 0.0, 0.0], [0.0, math.inf, 0.0]),
    ([0.0, 0.0], [0.0, 0.0, 0.0]),
])
def test_bad_inputs_raise(args):
    """Non-finite or mis-sized inputs raise InvalidInputError in both laws."""
    with pytest.raises(InvalidInputError):
        pd_law(PDGains(kp=1.0, kv=1.0), *args)
    with pytest.raises(InvalidInputError):
        velocity_pd_law(_vpd(), *args, POS, ORI)


def test_gains_size_must_match_inputs():
    """Gains given for 6 axes refuse 3-axis inputs."""
    with pytest.raises(InvalidInputError):
        pd_law(PDGains(kp=np.ones(6), kv=np.ones(6)), np.zeros(3), np.zeros(3))


@pytest.mark.parametrize('make', [
    lambda: PDGains(kp=-1.0, kv=1.0),
    lambda: PDGains(kp=1.0, kv=0.0),
    lambda: PDGains(kp=[1.0, 2.0], kv=[1.0, 2.0, 3.0]),
    lambda: _vpd(kv=-1.0),
    lambda: _vpd(lam=0.0),
    lambda: _vpd(v_max=0.0),
    lambda: _vpd(omega_max=math.inf),
])
def test_gains_validation_raises_config_error(make):
    """Negative, zero, non-finite or mis-sized PD gains raise ConfigError."""
    with pytest.raises(ConfigError):
        make()

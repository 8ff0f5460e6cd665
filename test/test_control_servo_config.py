"""The servo's gains from its parameters: the orientation gains through L = V_max / omega_max."""

import numpy as np
import pytest

from puma_osc.control import gains as G
from puma_osc.control.servo_config import DERIVED, SERVO_PARAMETERS, make_servo_config
from puma_osc.core.errors import ConfigError
from puma_osc.core.params import defaults

pytestmark = pytest.mark.pure

NAMES = ('alpha_0', 'alpha_1', 'eta', 'k_L', 'alpha_L')


def _gains(**values):
    return make_servo_config({**defaults(SERVO_PARAMETERS), **values}).gains


def test_the_default_gains_are_table_1s():
    """With every default the servo's sliding gains are SlidingGains.from_table1's, bit for bit
    on every axis (the orientation ones the Table 1 values times omega_max / V_max)."""
    got = _gains()
    want = G.SlidingGains.from_table1(3, [0, 1], [2])
    for name in ('lam',) + NAMES:
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert got.alpha_0[2] == G.ALPHA_0 * (G.OMEGA_MAX / G.V_MAX)


def test_minus_one_derives_the_orientation_gain_from_the_position_gain_and_L():
    """An orientation gain set to -1 is its position gain / L with the configuration's own
    v_max and omega_max (here L = 0.5 / 2 = 0.25 m/rad, so x 4)."""
    values = {f'{n}_orientation': DERIVED for n in NAMES}
    values.update(v_max=0.5, omega_max=2.0, alpha_0_position=3.0, eta_position=0.2)
    g = _gains(**values)
    assert g.alpha_0[2] == pytest.approx(12.0, rel=1e-15)
    assert g.eta[2] == pytest.approx(0.8, rel=1e-15)
    for n in NAMES:
        position = getattr(g, n)[0]
        assert getattr(g, n)[2] == pytest.approx(position * 4.0, rel=1e-15), n


def test_a_value_set_is_taken_as_given():
    """An orientation gain >= 0 is used as it is, whatever v_max and omega_max are."""
    g = _gains(alpha_0_orientation=1.5, k_L_orientation=0.0, v_max=0.2, omega_max=3.0)
    assert g.alpha_0[2] == 1.5 and g.k_L[2] == 0.0
    assert g.alpha_0[0] == G.ALPHA_0


def test_a_negative_gain_other_than_minus_one_is_refused():
    """-0.5 is neither 'derived' nor a gain: ConfigError naming the gain."""
    with pytest.raises(ConfigError, match='alpha_0'):
        _gains(alpha_0_orientation=-0.5)
    with pytest.raises(ConfigError, match='eta_orientation'):
        _gains(eta_orientation=-2.0)


def test_from_table1_derives_with_its_own_v_max():
    """from_table1 derives the orientation gains with the v_max and omega_max it is given."""
    g = G.SlidingGains.from_table1(3, [0, 1], [2], v_max=0.5, omega_max=2.0)
    assert g.k_L[2] == pytest.approx(G.K_L * 4.0, rel=1e-15)
    assert G.length_scale(g.v_max, g.omega_max) == 0.25

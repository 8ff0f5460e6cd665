"""puma_osc.core.checks: each check returns the canonical value or names what was wrong and what
is expected."""

import math

import numpy as np
import pytest

from puma_osc.core.checks import (
    all_finite,
    check_finite,
    check_number,
    check_per_axis,
    check_scalar,
    check_vector,
    range_text,
)
from puma_osc.core.errors import ConfigError, InvalidInputError

pytestmark = pytest.mark.pure


def test_a_vector_of_the_right_size_comes_back_as_floats():
    """A list of 6 numbers becomes a float array; a float64 array is returned as it is."""
    q = check_vector('q', [0, 1, 2, 3, 4, 5], 6, 'rad')
    assert q.dtype == np.float64 and q.tolist() == [0, 1, 2, 3, 4, 5]
    arr = np.zeros(6)
    assert check_vector('q', arr, 6) is arr


def test_a_vector_of_the_wrong_shape_or_not_finite_names_the_input_and_the_expectation():
    """Wrong shape: the expected size and unit, and the shape got; NaN: the values got."""
    with pytest.raises(InvalidInputError, match=r'^q: expected 6 values \[rad\], got shape '
                       r'\(5,\)$'):
        check_vector('q', np.zeros(5), 6, 'rad')
    with pytest.raises(InvalidInputError, match=r'^tau: expected finite numbers, got \[0.0, '
                       r'nan\]$'):
        check_vector('tau', [0.0, math.nan], 2)
    with pytest.raises(ConfigError):
        check_vector('payload_com', [0.0, 0.0], 3, 'm', error=ConfigError)
    with pytest.raises(InvalidInputError, match='x: expected finite'):
        check_finite('x', np.array([[1.0, math.inf]]))
    assert all_finite((1, 2.5, -3)) and not all_finite((1, math.nan))


def test_a_scalar_gain_must_be_finite_and_above_its_bound():
    """> low by default, >= low when inclusive; the relation and unit are in the message."""
    assert check_scalar('v_max', '0.5', 'm/s', 0.0) == 0.5
    assert check_scalar('beta_0', 1, '-', 1.0, True) == 1.0
    with pytest.raises(ConfigError, match=r'v_max: expected a finite number > 0 \[m/s\], got 0'):
        check_scalar('v_max', 0, 'm/s', 0.0)
    with pytest.raises(ConfigError, match=r'beta_0: expected a finite number >= 1 \[-\]'):
        check_scalar('beta_0', 0.5, '-', 1.0, True)
    with pytest.raises(ConfigError, match=r"g_0: expected a number \[-\], got 'x'"):
        check_scalar('g_0', 'x', '-', 0.0)


def test_a_per_axis_gain_is_a_scalar_or_one_finite_value_per_axis():
    """Shape () or (m,), each entry within the bound; a matrix or an empty list is refused."""
    assert check_per_axis('lam', 5.0, '1/s', 0.0, False).shape == ()
    assert check_per_axis('lam', [1, 2, 3], '1/s', 0.0, False).tolist() == [1, 2, 3]
    with pytest.raises(ConfigError, match='lam: expected finite numbers > 0'):
        check_per_axis('lam', [1.0, -1.0], '1/s', 0.0, False)
    with pytest.raises(ConfigError, match=r'one number per axis \[1/s\], got shape \(2, 2\)'):
        check_per_axis('lam', np.ones((2, 2)), '1/s', 0.0, False)
    with pytest.raises(ConfigError, match='got shape'):
        check_per_axis('eta', [], 'm/s^2', 0.0, True)


def test_a_parameter_number_has_its_type_and_bounds_in_the_message():
    """Bool is not a number; an int parameter refuses 1.5; bounds are inclusive and quoted."""
    assert range_text(0, 1) == ' in [0, 1]' and range_text(lo=2) == ' >= 2'
    assert range_text(hi=3) == ' <= 3' and range_text() == ''
    assert check_number('rate_hz', 100, lo=1.0) == 100.0
    assert check_number('samples', 7, integer=True, lo=1) == 7
    with pytest.raises(ConfigError, match=r'^flag: expected a number, got True$'):
        check_number('flag', True)
    with pytest.raises(ConfigError, match=r'^samples: expected an integer >= 1, got 1.5$'):
        check_number('samples', 1.5, integer=True, lo=1)
    with pytest.raises(ConfigError, match=r'^rate_hz: expected a finite number in \[1, 1000\]'):
        check_number('rate_hz', math.inf, lo=1, hi=1000)
    with pytest.raises(ConfigError, match=r'^rate_hz: expected in \[1, 1000\], got 0$'):
        check_number('rate_hz', 0, lo=1, hi=1000)

"""The pick-up study's measures (puma_osc.studies.payload) on scripted series."""

import numpy as np
import pytest

from puma_osc.studies.payload import MASS_TOLERANCE, line_deviation, time_to_learn

pytestmark = pytest.mark.pure


def test_time_to_learn_is_when_the_estimate_stays_inside():
    """A mass estimate that enters the band, leaves it and enters for good is learnt at its
    last entry, counted from the attachment; one outside at the end is never learnt."""
    t = np.arange(10) * 0.1
    m = np.array([0.0, 1.0, 1.95, 2.3, 1.99, 2.0, 2.0, 2.01, 2.0, 2.0])
    assert time_to_learn(t, m, 2.0) == pytest.approx(0.4)
    assert time_to_learn(t, m, 2.0, after_s=0.2) == pytest.approx(0.2)
    m[-1] = 2.0 * (1 + 2 * MASS_TOLERANCE)
    assert time_to_learn(t, m, 2.0) is None


def test_line_deviation_is_the_distance_across_the_line():
    """Points on the start-goal line are 0 away; a point beside it its perpendicular distance."""
    start, goal = np.array([0.0, 1.0]), np.array([0.0, 0.0])
    x = np.array([[0.0, 1.0], [0.0, 0.5], [0.003, 0.4], [-0.002, 0.0]])
    np.testing.assert_allclose(line_deviation(x, start, goal), [0.0, 0.0, 0.003, 0.002])

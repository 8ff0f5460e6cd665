"""Goals: pose -> x, inverse kinematics and straight-path feasibility (pure, no ROS)."""

import math

import numpy as np
from opspace_reference import x_to_pose
import pytest

from puma_osc.core import goals, robot
from puma_osc.core import model as pm
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.opspace import OperationalSpaceModel, euler_yxz_to_matrix

pytestmark = pytest.mark.pure

PLANE_Y = -0.15005
START = robot.Q_PAPER_START


@pytest.fixture(scope='module')
def planar():
    return OperationalSpaceModel(pm.build_model(), 'planar')


@pytest.fixture(scope='module')
def spatial():
    return OperationalSpaceModel(pm.build_model(), 'spatial')


def test_quaternion_round_trip():
    """matrix_to_quaternion inverts quaternion_to_matrix for random rotations."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        R = goals.quaternion_to_matrix(*q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(goals.quaternion_to_matrix(*goals.matrix_to_quaternion(R)),
                                   R, atol=1e-12)


def test_planar_pose_gives_x(planar):
    """An in-plane pose with a pitch-only orientation maps to (X, Z, theta)."""
    x = goals.pose_to_x(planar, [0.6, PLANE_Y, 0.7], goals.pitch_quaternion(1.2), PLANE_Y)
    np.testing.assert_allclose(x, [0.6, 0.7, 1.2], atol=1e-12)


@pytest.mark.parametrize('position, quat, text', [
    ([0.6, PLANE_Y + 0.002, 0.7], goals.pitch_quaternion(1.0), 'off the plane'),
    ([0.6, PLANE_Y, 0.7], (0.0, 0.0, math.sin(0.05), math.cos(0.05)), 'rotation about the base y'),
    ([0.6, PLANE_Y, float('nan')], goals.pitch_quaternion(1.0), 'finite'),
    ([0.6, PLANE_Y, 0.7], (0.0, 0.0, 0.0, 2.0), 'norm 1'),
])
def test_bad_planar_poses_are_rejected(planar, position, quat, text):
    """Off-plane, out-of-plane rotations, non-finite values and bad quaternions are refused."""
    with pytest.raises(InvalidInputError, match=text):
        goals.pose_to_x(planar, position, quat, PLANE_Y)


def test_spatial_pose_round_trips_through_x(spatial):
    """x_to_pose and pose_to_x are inverse in spatial coordinates."""
    x = np.array([0.5, -0.1, 0.8, 0.4, -0.3, 0.2])
    pos, quat = x_to_pose(spatial, x, PLANE_Y)
    np.testing.assert_allclose(goals.pose_to_x(spatial, pos, quat, PLANE_Y), x, atol=1e-12)
    np.testing.assert_allclose(goals.quaternion_to_matrix(*quat), euler_yxz_to_matrix(x[3:]),
                               atol=1e-12)


def test_paper_move_is_feasible_and_ik_lands_on_the_goal(planar):
    """The paper's 0.30 m vertical move passes the path check; IK reaches the goal exactly."""
    x0 = planar.forward(START)
    x_goal = x0 + np.array([0.0, -0.30, 0.0])
    q = goals.check_straight_path(planar, START, x_goal, cond_limit=60.0)
    np.testing.assert_allclose(planar.forward(q), x_goal, atol=1e-9)


@pytest.mark.parametrize('dx, text', [
    ([1.5, 0.0, 0.0], 'workspace|singular'),
    ([0.0, 0.0, 4.0], 'limits|singular|workspace'),
])
def test_unreachable_goals_are_rejected(planar, dx, text):
    """Goals out of reach, or needing joints outside their limits, are refused with a reason."""
    x_goal = planar.forward(START) + np.array(dx)
    with pytest.raises(InvalidInputError, match=text):
        goals.check_straight_path(planar, START, x_goal, cond_limit=60.0)

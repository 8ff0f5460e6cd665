"""The operational-space model of eqs. (1)-(7): identities, finite differences, DH tables."""

import math

import dh_reference as dh
import numpy as np
from opspace_reference import mu_direct
import pinocchio as pin
import pytest

from puma_osc.core import model as pm
from puma_osc.core import robot
from puma_osc.core.errors import InvalidInputError, SingularConfigurationError
from puma_osc.core.opspace import (
    OperationalSpaceModel,
    pair_indices,
    velocity_products,
    wrap_angle,
)

pytestmark = pytest.mark.pure

RNG = np.random.default_rng(7)


def regular_q(coords, n=8):
    """Random configurations well away from singularities (cond(J) < 50)."""
    osm = OperationalSpaceModel(pm.build_model(), coords)
    out = []
    while len(out) < n:
        q = RNG.uniform(robot.Q_MIN * 0.8, robot.Q_MAX * 0.8)
        if coords == 'planar':
            q[0] = q[3] = 0.0
        try:
            if osm.kinematics(q, np.zeros(6)).condition_number < 50:
                out.append(q)
        except SingularConfigurationError:
            pass
    return out


@pytest.fixture(params=['planar', 'spatial'])
def osm(request):
    return OperationalSpaceModel(pm.build_model(), request.param)


def test_velocity_products_follow_eq6():
    """v(xdot) lists xdot_j xdot_k for j <= k, row by row, as eq. (6)."""
    xd = np.array([2.0, 3.0, 5.0])
    np.testing.assert_array_equal(velocity_products(xd), [4, 6, 10, 9, 15, 25])
    assert pair_indices(3) == [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]


def test_lambda_is_symmetric_positive_definite(osm):
    """Lambda is symmetric and positive definite at regular configurations."""
    for q in regular_q(osm.coords):
        L = osm.evaluate(q).Lambda
        np.testing.assert_allclose(L, L.T, atol=1e-12)
        assert np.linalg.eigvalsh(L).min() > 0.0


def test_mu_equals_pi_times_v(osm):
    """mu from the joint-space dynamics equals Pi v(xdot) for random xdot (eq. 4)."""
    for q in regular_q(osm.coords, 5):
        J = osm.evaluate(q).J
        for _ in range(3):
            qdot = np.zeros(6)
            qdot[osm.active] = np.linalg.solve(J, RNG.standard_normal(osm.m))
            dyn = osm.evaluate(q, qdot)
            mu = mu_direct(osm, q, qdot)
            np.testing.assert_allclose(dyn.mu, mu, rtol=1e-9, atol=1e-9 * np.abs(mu).max())


def lambda_along_x(osm, q, k, h):
    """Lambda at q moved by +-h along x_k (qdot = J^-1 e_k), central difference."""
    J = osm.evaluate(q).J
    dq = np.zeros(6)
    dq[osm.active] = np.linalg.solve(J, np.eye(osm.m)[k])
    # second-order accurate: a path in q whose x moves along e_k to first order; the
    # curvature of that path is O(h^2) and cancels in the central difference.
    return (osm.evaluate(q + h * dq).Lambda - osm.evaluate(q - h * dq).Lambda) / (2 * h)


def test_pi_equals_christoffel_symbols_by_finite_differences(osm):
    """Pi equals eq. (3)'s Christoffel symbols of Lambda, differentiated numerically along x."""
    m = osm.m
    for q in regular_q(osm.coords, 3):
        dL = np.array([lambda_along_x(osm, q, k, 1e-6) for k in range(m)])  # dL[k] = dLambda/dx_k
        pi = np.empty((m, m, m))
        for i in range(m):
            for j in range(m):
                for k in range(m):
                    pi[i, j, k] = 0.5 * (dL[k][i, j] + dL[j][i, k] - dL[i][j, k])
        expected = np.array([[pi[i, j, k] * (1.0 if j == k else 2.0)
                              for (j, k) in pair_indices(m)] for i in range(m)])
        Pi = osm.evaluate(q).Pi
        np.testing.assert_allclose(Pi, expected, atol=2e-6 * np.abs(Pi).max())


def test_equation_1_holds_against_joint_space_dynamics(osm):
    """Random torque -> forward dynamics -> Lambda xddot + mu + p = F with Gamma = J^T F."""
    model, data = osm.model, osm.model.createData()
    a = osm.active
    for q in regular_q(osm.coords, 5):
        qdot = np.zeros(6)
        qdot[a] = RNG.standard_normal(len(a))
        tau = np.zeros(6)
        tau[a] = RNG.standard_normal(len(a)) * 20
        # reduced dynamics of the moving joints (held joints are rigid)
        M = pm.mass_matrix(model, data, q)[np.ix_(a, a)]
        h = pin.rnea(model, data, q, qdot, np.zeros(6))[a]
        qdd = np.zeros(6)
        qdd[a] = np.linalg.solve(M, tau[a] - h)
        dyn = osm.evaluate(q, qdot)
        xdd = dyn.J @ qdd[a] + dyn.Jdot_qdot
        F = np.linalg.solve(dyn.J.T, tau[a])
        np.testing.assert_allclose(dyn.Lambda @ xdd + dyn.mu + dyn.p, F, rtol=1e-9,
                                   atol=1e-9 * np.abs(F).max())
        np.testing.assert_allclose(osm.joint_torques(dyn.J, F), tau, atol=1e-9)


def test_jacobian_is_the_derivative_of_x(osm):
    """J is the Jacobian of x(q) (finite differences), so x is a set of coordinates."""
    for q in regular_q(osm.coords, 4):
        J = osm.evaluate(q).J
        h = 1e-7
        for col, j in enumerate(osm.active):
            e = np.zeros(6)
            e[j] = h
            fd = osm.task_error(osm.forward(q + e), osm.forward(q - e)) / (2 * h)
            np.testing.assert_allclose(J[:, col], fd, atol=1e-6)


def test_jdot_qdot_is_the_second_derivative_of_x(osm):
    """Jdot qdot equals d2x/dt2 along q(t) = q + qdot t (finite differences)."""
    for q in regular_q(osm.coords, 4):
        qdot = np.zeros(6)
        qdot[osm.active] = RNG.standard_normal(osm.m)
        h = 1e-4
        xp, x0, xm = (osm.forward(q + qdot * h), osm.forward(q), osm.forward(q - qdot * h))
        fd = (osm.task_error(xp, x0) - osm.task_error(x0, xm)) / h**2
        np.testing.assert_allclose(osm.evaluate(q, qdot).Jdot_qdot, fd, atol=2e-5)


def test_planar_lambda_and_p_match_the_dh_tables():
    """Planar Lambda and p agree with the DH-table model to better than 1e-6 relative."""
    osm = OperationalSpaceModel(pm.build_model(), 'planar')
    for q in regular_q('planar') + [robot.Q_PAPER_START, robot.QN]:
        dyn = osm.evaluate(q)
        L, p = dh.planar_lambda_p(q)
        assert np.abs(dyn.Lambda - L).max() <= 1e-6 * np.abs(L).max()
        assert np.abs(dyn.p - p).max() <= 1e-6 * np.abs(p).max()


def test_planar_coordinates_at_the_paper_start_pose():
    """At the paper's start pose the task point is at (0.671, 0.879) m, tool horizontal."""
    osm = OperationalSpaceModel(pm.build_model(), 'planar')
    x = osm.forward(robot.Q_PAPER_START)
    np.testing.assert_allclose(x, [0.67097, 0.87902, math.pi / 2], atol=1e-5)
    # theta = -(q2 + q3 + q5)
    assert x[2] == pytest.approx(-(robot.Q_PAPER_START[[1, 2, 4]].sum()))


def test_spatial_angles_equal_planar_theta_in_the_plane():
    """With q1 = q4 = 0 the spatial Euler angle a is the planar theta and b = c = 0."""
    planar = OperationalSpaceModel(pm.build_model(), 'planar')
    spatial = OperationalSpaceModel(pm.build_model(), 'spatial')
    for q in regular_q('planar', 4):
        xp, xs = planar.forward(q), spatial.forward(q)
        np.testing.assert_allclose(xs[[0, 2, 3]], xp, atol=1e-12)
        np.testing.assert_allclose(xs[4], 0.0, atol=1e-12)
        assert abs(wrap_angle(xs[5] - q[5])) < 1e-12


@pytest.mark.parametrize('q, coords', [
    (robot.QR, 'spatial'),  # wrist singular (q5 = 0)
    (np.radians([0, 90, -90 + 0.0, 0, 30, 0]) * 0 + robot.QS, 'spatial'),
    # elbow stretched: the forearm (a3, d4) aligned with the upper arm
    (np.array([0.0, 0.3, -math.atan2(robot.DH_D[3], robot.DH_A[2]), 0.0, 0.4, 0.0]), 'planar'),
])
def test_singular_configurations_raise_with_condition_number(q, coords):
    """At singular configurations the model raises, carrying cond(J); no inf or NaN escapes."""
    osm = OperationalSpaceModel(pm.build_model(), coords)
    with pytest.raises(SingularConfigurationError) as info:
        osm.evaluate(q)
    assert info.value.condition_number > osm.cond_max


def test_condition_number_and_inverse_match_numpy(osm):
    """cond(J) (2-norm) and J^-1 equal numpy's SVD-based cond and inverse (the planar path is
    closed form in floats), on the model and on random matrices of cond up to 1e4; an exactly
    singular 3x3 raises with cond = inf."""
    for q in regular_q(osm.coords, 6):
        J = osm.kinematics(q, np.zeros(6)).J
        inv, cond = osm._inverse_and_condition(J)
        assert cond == pytest.approx(np.linalg.cond(J), rel=1e-12)
        np.testing.assert_allclose(inv, np.linalg.inv(J), rtol=1e-11, atol=1e-12)
        assert osm.evaluate(q).condition_number == pytest.approx(cond, rel=1e-12)
    rng = np.random.default_rng(2)
    m = osm.m
    for scale in (1e-3, 1.0, 1e3):
        for target in (1.0, 30.0, 1e3, 9e3):
            U, _ = np.linalg.qr(rng.normal(size=(m, m)))
            V, _ = np.linalg.qr(rng.normal(size=(m, m)))
            J = scale * U @ np.diag(np.geomspace(target, 1.0, m)) @ V.T
            inv, cond = osm._inverse_and_condition(J)
            assert cond == pytest.approx(target, rel=1e-9)
            np.testing.assert_allclose(inv @ J, np.eye(m), atol=1e-11 * target)
    if m == 3:
        with pytest.raises(SingularConfigurationError) as info:
            osm._inverse_and_condition(np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0, 1, 0]]))
        assert info.value.condition_number == math.inf
        with pytest.raises(SingularConfigurationError, match='not finite'):
            osm._inverse_and_condition(np.array([[1.0, 0, 0], [0, np.nan, 0], [0, 0, 1]]))


def test_spatial_euler_singularity_is_reported():
    """Where the tool z axis points along base y, the Euler representation is singular."""
    osm = OperationalSpaceModel(pm.build_model(), 'spatial')
    # joints 4 and 5 at 90 deg turn the tool z axis out of the plane, along base y
    q = np.radians([0.0, 60.0, -170.0, 90.0, 90.0, 0.0])
    with pytest.raises(SingularConfigurationError):
        osm.evaluate(q)


def test_planar_requires_held_joints_at_zero():
    """Planar coordinates reject q1 or q4 away from 0 with a message saying so."""
    osm = OperationalSpaceModel(pm.build_model(), 'planar')
    q = robot.Q_PAPER_START.copy()
    q[0] = 0.1
    with pytest.raises(InvalidInputError, match='held joints 1 and 4'):
        osm.evaluate(q)


@pytest.mark.parametrize('q', [np.zeros(5), np.full(6, np.nan), np.array([0, 1, 2, 3, np.inf, 0])])
def test_bad_inputs_are_rejected(q):
    """Wrong sizes and non-finite angles raise InvalidInputError."""
    osm = OperationalSpaceModel(pm.build_model(), 'spatial')
    with pytest.raises(InvalidInputError):
        osm.evaluate(q)


def test_rotor_inertia_enters_lambda():
    """Without Jm G^2, Lambda at the start pose is a different (much lighter) matrix."""
    q = robot.Q_PAPER_START
    with_rotor = OperationalSpaceModel(pm.build_model(), 'planar').evaluate(q).Lambda
    without = OperationalSpaceModel(pm.build_model(pm.ModelOptions(rotor_inertia=False)),
                                    'planar').evaluate(q).Lambda
    assert np.linalg.norm(with_rotor - without) > 0.3 * np.linalg.norm(without)


def test_results_do_not_share_the_evaluation_buffers(osm):
    """A second evaluation leaves the arrays of the first untouched (the buffers are reused,
    the results are not)."""
    q1, q2 = regular_q(osm.coords, 2)
    first = osm.evaluate(q1, np.full(6, 0.3))
    kept = {name: np.array(getattr(first, name)) for name in
            ('x', 'J', 'Jdot_qdot', 'Lambda', 'Pi', 'p', 'mu')}
    osm.evaluate(q2, np.full(6, -0.2))
    for name, value in kept.items():
        np.testing.assert_array_equal(getattr(first, name), value, err_msg=name)


def test_the_coriolis_pass_leaves_the_jacobian_time_variation():
    """The frame's dJ read after computeCoriolisMatrix equals, bit for bit, the one after
    computeJointJacobiansTimeVariation (which evaluate therefore does not call)."""
    model = pm.build_model()
    d_coriolis, d_jacobian = model.createData(), model.createData()
    fid = model.getFrameId(robot.TOOL_FRAME)
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.uniform(robot.Q_MIN, robot.Q_MAX)
        v = rng.standard_normal(6)
        pin.computeCoriolisMatrix(model, d_coriolis, q, v)
        pin.computeJointJacobiansTimeVariation(model, d_jacobian, q, v)
        lwa = pin.LOCAL_WORLD_ALIGNED
        assert (pin.getFrameJacobianTimeVariation(model, d_coriolis, fid, lwa).tobytes()
                == pin.getFrameJacobianTimeVariation(model, d_jacobian, fid, lwa).tobytes())


def test_joint_check_fast_path_agrees_with_the_checked_path(osm):
    """q as a list, as ints, or of finite values whose sum overflows is accepted like a plain
    float vector; NaN anywhere is refused."""
    q = robot.Q_PAPER_START
    expected = osm.evaluate(q).Lambda
    np.testing.assert_array_equal(osm.evaluate(list(q)).Lambda, expected)
    np.testing.assert_array_equal(osm._check_q(np.array([0, 1, 2, 0, 1, 2])), [0, 1, 2, 0, 1, 2])
    huge = np.array([0.0, 1e308, 1e308, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(osm._check_q(huge), huge)
    for k in range(6):
        bad = q.copy()
        bad[k] = np.nan
        with pytest.raises(InvalidInputError):
            osm._check_q(bad)

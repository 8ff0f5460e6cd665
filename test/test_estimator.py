"""The parameter estimator (puma_osc.core.estimator): regressors against Pinocchio, identification
along exciting trajectories, rest, bounds and declared payloads."""

import numpy as np
import pinocchio as pin
import pytest

from puma_osc.bench import estimator as bench_estimator
from puma_osc.core import estimator as est_mod
from puma_osc.core import robot
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.estimator import (
    COULOMB,
    PAYLOAD,
    ROTOR,
    SCALE,
    VISCOUS,
    DynamicsEstimator,
    EstimatorConfig,
    inertial_parameters,
    model_from_parameters,
)
from puma_osc.core.model import ModelOptions, build_model, mass_matrix

pytestmark = pytest.mark.pure

DT_NS = 1_000_000  # 1 kHz, as the sim publishes
EPS = EstimatorConfig().coulomb_velocity_scale
# Sum of sines: five frequencies [Hz] per joint, amplitudes falling as 1 / k.
# a sum of sines about the paper's start pose at 1 kHz: the benchmark's trajectory, one copy
exciting_trajectory = bench_estimator.trajectory


def true_torques(theta, q, qdot, qddot):
    """tau = rnea(model of theta) + friction: what the robot of ``theta`` needs [N m]."""
    model = model_from_parameters(theta)
    data = model.createData()
    return np.array([pin.rnea(model, data, q[k], qdot[k], qddot[k])
                     + est_mod.friction_torque(theta, qdot[k], EPS) for k in range(len(q))])


def feed(estimator, q, qdot, tau, start_ns=0, noise=None, seed=0):
    """Feed the samples at 1 kHz (noise: stds of q, qdot, tau, white, seeded)."""
    rng = np.random.default_rng(seed)
    for k in range(len(q)):
        qk, qdk, tk = q[k], qdot[k], tau[k]
        if noise is not None:
            qk = qk + rng.normal(0, noise[0], 6)
            qdk = qdk + rng.normal(0, noise[1], 6)
            tk = tk + rng.normal(0, noise[2], 6)
        estimator.update(qk, qdk, tk, start_ns + k * DT_NS)


def perturbed_truth(estimator):
    """A robot that differs from the nominal one in every group of parameters."""
    theta = estimator.theta0.copy()
    theta[PAYLOAD] = inertial_parameters(2.0, [0.03, -0.02, 0.08], np.diag([0.01, 0.012, 0.006]))
    theta[SCALE] = [1.1, 1.15, 0.9, 1.1, 1.0, 1.0]
    theta[ROTOR] *= [1.0, 0.9, 1.1, 1.15, 0.9, 1.1]
    theta[VISCOUS] = robot.JOINT_VISCOUS
    theta[COULOMB] = robot.JOINT_COULOMB_POS
    return theta


def random_physical_theta(rng, estimator):
    theta = estimator.theta0.copy()
    R = pin.SE3.Random().rotation
    theta[PAYLOAD] = inertial_parameters(rng.uniform(0.5, 3.0), rng.uniform(-0.1, 0.1, 3),
                                         R @ np.diag(rng.uniform(0.005, 0.02, 3)) @ R.T)
    theta[SCALE] = rng.uniform(0.7, 1.3, 6)
    theta[ROTOR] *= rng.uniform(0.8, 1.2, 6)
    theta[VISCOUS] = rng.uniform(0, 2, 6) * robot.JOINT_VISCOUS
    theta[COULOMB] = rng.uniform(0, 2, 6) * robot.JOINT_COULOMB_POS
    return theta


@pytest.fixture
def estimator():
    return DynamicsEstimator()


# -- the regressors ------------------------------------------------------------------------

def test_body_regressor_is_pinocchios():
    """body_regressor(v) is Pinocchio's bodyRegressor(0, v): I v = B(v) pi."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        v = rng.normal(size=6)
        np.testing.assert_allclose(est_mod.body_regressor(v),
                                   pin.bodyRegressor(pin.Motion.Zero(), pin.Motion(v)),
                                   rtol=0, atol=1e-15)


def test_payload_transform_moves_parameters_as_se3_act():
    """T pi of a body in a child frame equals Pinocchio's placement.act of its inertia."""
    pin.seed(3)
    for _ in range(5):
        placement, inertia = pin.SE3.Random(), pin.Inertia.Random()
        np.testing.assert_allclose(
            est_mod.payload_transform(placement) @ inertia.toDynamicParameters(),
            placement.act(inertia).toDynamicParameters(), rtol=0, atol=1e-12)


def test_regressors_match_crba_coriolis_and_rnea(estimator):
    """On random states and parameters: Phi_p theta = (M + A) qdot (crba), Phi_b theta =
    g - C^T qdot + friction (computeCoriolisMatrix), Y theta = rnea + friction, to 1e-9."""
    rng = np.random.default_rng(11)
    pin.seed(11)
    for _ in range(6):
        theta = random_physical_theta(rng, estimator)
        model = model_from_parameters(theta)
        data = model.createData()
        q = rng.uniform(robot.Q_MIN, robot.Q_MAX)
        qdot = rng.uniform(-robot.QDOT_MAX, robot.QDOT_MAX)
        qddot = rng.uniform(-5, 5, 6)
        Phi_p, Phi_b = estimator.momentum_regressors(q, qdot)
        friction = est_mod.friction_torque(theta, qdot, EPS)
        np.testing.assert_allclose(Phi_p @ theta, mass_matrix(model, data, q) @ qdot,
                                   rtol=0, atol=1e-9)
        C = pin.computeCoriolisMatrix(model, data, q, qdot)
        g = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(Phi_b @ theta, g - C.T @ qdot + friction, rtol=0, atol=1e-9)
        np.testing.assert_allclose(estimator.torque_regressor(q, qdot, qddot) @ theta,
                                   pin.rnea(model, data, q, qdot, qddot) + friction,
                                   rtol=0, atol=1e-9)


def test_momentum_form_is_the_torque_regressor(estimator):
    """d/dt (Phi_p theta) + Phi_b theta = Y theta: the momentum form is the equation of motion
    (central differences of Phi_p along a trajectory, h = 1e-5 s)."""
    rng = np.random.default_rng(5)
    theta = random_physical_theta(rng, estimator)
    t, q, qdot, qddot = exciting_trajectory(0.5, seed=2)
    h = 1e-5
    for k in (100, 250, 400):
        qp, qm = q[k] + h * qdot[k] + 0.5 * h * h * qddot[k], q[k] - h * qdot[k] + 0.5 * h * h \
            * qddot[k]
        dp = (estimator.momentum_regressors(qp, qdot[k] + h * qddot[k])[0]
              - estimator.momentum_regressors(qm, qdot[k] - h * qddot[k])[0]) @ theta / (2 * h)
        beta = estimator.momentum_regressors(q[k], qdot[k])[1] @ theta
        np.testing.assert_allclose(dp + beta,
                                   estimator.torque_regressor(q[k], qdot[k], qddot[k]) @ theta,
                                   rtol=0, atol=1e-5)


def test_prior_model_is_the_nominal_model():
    """The model of the prior's theta is build_model(prior): inertias and armature."""
    prior = ModelOptions(mass_scale=1.2, payload_mass=1.5, payload_com=(0.01, 0.0, 0.04))
    estimator = DynamicsEstimator(EstimatorConfig(prior=prior))
    ours, ref = estimator.estimated_model(), build_model(prior)
    for j in range(1, 7):
        np.testing.assert_allclose(ours.inertias[j].toDynamicParameters(),
                                   ref.inertias[j].toDynamicParameters(), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ours.armature, ref.armature)


# -- identification --------------------------------------------------------------------------

def test_recovers_known_parameters_from_exact_data(estimator):
    """From rnea data along 3 s of sum of sines: payload mass within 5 %, its centre of mass
    within 5 mm, the big links' scales within 5 %, rotor inertia of joints 2-6 within 3 %,
    friction of joints 1-3 within 2 %, joint 1's rotor + link inertia within 2 %, and torques
    of another trajectory within 0.1 N m."""
    theta = perturbed_truth(estimator)
    t, q, qdot, qddot = exciting_trajectory(3.0)
    feed(estimator, q, qdot, true_torques(theta, q, qdot, qddot))
    e = estimator.estimate()
    assert not e.frozen.any()
    assert e.payload_mass == pytest.approx(2.0, rel=0.05)
    np.testing.assert_allclose(e.payload_com, [0.03, -0.02, 0.08], atol=5e-3)
    np.testing.assert_allclose(e.link_scale[1:3], theta[SCALE][1:3], rtol=0.05)
    np.testing.assert_allclose(e.rotor_inertia[1:], theta[ROTOR][1:], rtol=0.03)
    np.testing.assert_allclose(e.viscous[:3], theta[VISCOUS][:3], rtol=0.02)
    np.testing.assert_allclose(e.coulomb[:3], theta[COULOMB][:3], rtol=0.02)
    link1 = estimator._pi_nominal[0]  # link 1 turns about joint 1 only: s_1 and A_1 add up
    axis_inertia = link1[9]  # Izz about joint 1's origin, joint 1's axis is z
    assert e.link_scale[0] * axis_inertia + e.rotor_inertia[0] == pytest.approx(
        theta[SCALE][0] * axis_inertia + theta[ROTOR][0], rel=0.02)
    t, q, qdot, qddot = exciting_trajectory(1.0, seed=5)
    tau_true = true_torques(theta, q[::10], qdot[::10], qddot[::10])
    tau_est = true_torques(e.theta, q[::10], qdot[::10], qddot[::10])
    assert np.abs(tau_est - tau_true).max() < 0.1


def test_recovers_known_parameters_from_noisy_data(estimator):
    """With noise (q 1e-4 rad, qdot 1e-3 rad/s, tau 0.5 N m, white, seeded): payload mass
    within 10 %, centre of mass within 1 cm, rotor inertia of joints 2-3 within 3 %, and
    torques of another trajectory within 2 % of their rms (the documented tolerance)."""
    theta = perturbed_truth(estimator)
    t, q, qdot, qddot = exciting_trajectory(3.0)
    feed(estimator, q, qdot, true_torques(theta, q, qdot, qddot), noise=(1e-4, 1e-3, 0.5),
         seed=4)
    e = estimator.estimate()
    assert e.payload_mass == pytest.approx(2.0, rel=0.10)
    np.testing.assert_allclose(e.payload_com, [0.03, -0.02, 0.08], atol=0.01)
    np.testing.assert_allclose(e.rotor_inertia[1:3], theta[ROTOR][1:3], rtol=0.03)
    t, q, qdot, qddot = exciting_trajectory(1.0, seed=5)
    tau_true = true_torques(theta, q[::10], qdot[::10], qddot[::10])
    tau_est = true_torques(e.theta, q[::10], qdot[::10], qddot[::10])
    rms = np.sqrt((tau_true ** 2).mean(0))
    assert np.all(np.sqrt(((tau_est - tau_true) ** 2).mean(0)) < 0.02 * rms)


def test_two_kg_payload_within_5_percent_in_0_2_s(estimator):
    """From the nominal model, a 2 kg payload is within 5 % of its mass after 0.2 s of motion
    at 1 kHz (the target), and stays within it up to 0.5 s."""
    theta = estimator.theta0.copy()
    theta[PAYLOAD] = inertial_parameters(2.0, [0.0, 0.02, 0.05])
    t, q, qdot, qddot = exciting_trajectory(0.5, seed=7)
    tau = true_torques(theta, q, qdot, qddot)
    masses = []
    for k in range(len(t)):
        estimator.update(q[k], qdot[k], tau[k], k * DT_NS)
        masses.append(estimator.estimate().payload_mass)
    masses = np.array(masses)
    assert abs(masses[0]) < 1e-12  # starts from the nominal model: no payload
    assert np.all(np.abs(masses[200:] - 2.0) <= 0.05 * 2.0)


def test_regressor_with_the_returned_parameters_is_rnea(estimator):
    """The returned estimate's model (armature) and friction reproduce Y theta to 1e-9."""
    theta = perturbed_truth(estimator)
    t, q, qdot, qddot = exciting_trajectory(0.3)
    feed(estimator, q, qdot, true_torques(theta, q, qdot, qddot))
    e = estimator.estimate()
    model = estimator.estimated_model()
    data = model.createData()
    np.testing.assert_array_equal(model.armature, e.rotor_inertia)
    for k in (50, 150, 250):
        tau = pin.rnea(model, data, q[k], qdot[k], qddot[k]) + estimator.friction(qdot[k])
        np.testing.assert_allclose(estimator.torque_regressor(q[k], qdot[k], qddot[k]) @ e.theta,
                                   tau, rtol=0, atol=1e-9)


# -- rest, bounds, input -----------------------------------------------------------------------

def test_no_drift_at_rest(estimator):
    """q constant, qdot 0, tau = g(q) for 10 s: the estimate stays the prior to 1e-12, the
    parameters that only motion excites are frozen, and no variance grows."""
    q = robot.Q_PAPER_START
    model = build_model()
    g = pin.computeGeneralizedGravity(model, model.createData(), q).copy()
    zeros = np.zeros(6)
    for k in range(10_000):
        estimator.update(q, zeros, g, k * DT_NS)
    e = estimator.estimate()
    np.testing.assert_allclose(e.theta, estimator.theta0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(estimator.state.theta, estimator.theta0, rtol=0, atol=1e-12)
    assert e.updates > 0
    assert e.frozen[4:10].all() and e.frozen[ROTOR].all() and e.frozen[VISCOUS].all() \
        and e.frozen[COULOMB].all()
    assert not e.frozen[0]  # gravity tells the payload's mass even at rest
    assert np.all(np.diag(estimator.state.P) <= np.diag(estimator.P0) * (1 + 1e-12))


def test_estimate_stays_inside_its_bounds_under_adversarial_data(estimator):
    """Random poses, speeds and torques far beyond the robot's: every estimate stays inside
    the bounds (payload physically consistent), P stays symmetric positive semidefinite."""
    rng = np.random.default_rng(99)
    c = estimator.config
    q = robot.Q_PAPER_START.copy()
    for k in range(400):
        q = np.clip(q + rng.normal(0, 0.05, 6), robot.Q_MIN, robot.Q_MAX)
        qdot = rng.normal(0, 3, 6) * robot.QDOT_MAX
        tau = rng.choice([-1, 1], 6) * rng.uniform(0, 1000, 6) * (1 + (k % 50 == 0) * 100)
        estimator.update(q, qdot, tau, k * DT_NS)
        e = estimator.estimate()
        assert np.all(e.theta[10:] >= estimator.lower[10:])
        assert np.all(e.theta[10:] <= estimator.upper[10:])
        m, h = e.theta[0], e.theta[1:4]
        assert 0.0 <= m <= c.payload_mass_max
        assert np.linalg.norm(h) <= c.com_radius_max * m + 1e-9
        I_o = est_mod._sym_from_parameters(e.theta[4:10])
        pseudo = np.block([[0.5 * np.trace(I_o) * np.eye(3) - I_o, h[:, None]],
                           [h[None, :], np.array([[m]])]])
        assert np.linalg.eigvalsh(pseudo)[0] >= -1e-9 * max(1.0, np.abs(pseudo).max())
    P = estimator.state.P
    np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max())
    assert np.linalg.eigvalsh(P)[0] >= -1e-9 * np.abs(P).max()
    assert np.all(np.isfinite(estimator.state.theta))


def test_declare_payload_sets_it_with_a_small_covariance(estimator):
    """declare_payload(2 kg, com, inertia) sets the payload's parameters, uncorrelated, with std
    declared_std_fraction of the prior's; reset_payload brings the prior back."""
    inertia = np.diag([0.01, 0.02, 0.015])
    estimator.declare_payload(2.0, [0.0, 0.01, 0.05], inertia)
    e = estimator.estimate()
    assert e.payload_mass == 2.0
    np.testing.assert_allclose(e.payload_com, [0.0, 0.01, 0.05], atol=1e-15)
    np.testing.assert_allclose(e.payload_inertia, inertia, atol=1e-15)
    np.testing.assert_allclose(e.std[PAYLOAD], 0.01 * estimator.std0[PAYLOAD])
    np.testing.assert_array_equal(estimator.state.P[PAYLOAD, 10:], 0.0)
    estimator.reset_payload()
    e = estimator.estimate()
    np.testing.assert_array_equal(e.theta, estimator.theta0)
    np.testing.assert_allclose(e.std, estimator.std0)


@pytest.mark.parametrize('args', [
    (-1.0, [0, 0, 0.05], None),
    (float('nan'), [0, 0, 0.05], None),
    (2.0, [0, 0, 1.5], None),
    (2.0, [0, float('nan'), 0], None),
    (2.0, [0, 0], None),
    (2.0, [0, 0, 0.05], np.diag([-0.01, 0.01, 0.01])),
    (2.0, [0, 0, 0.05], np.diag([0.01, 0.01, 0.05])),  # triangle inequality broken
    (2.0, [0, 0, 0.05], [[0.01, 0.002, 0], [0, 0.01, 0], [0, 0, 0.01]]),  # not symmetric
    (2.0, [0, 0, 0.05], np.full((3, 3), np.nan)),
    (True, [0, 0, 0.05], None),
])
def test_declare_payload_refuses_bad_input_and_changes_nothing(estimator, args):
    """Negative or non-finite mass, a centre of mass beyond 1 m or not 3 finite numbers, an
    inertia that no body has: InvalidInputError saying what was expected; the state stays."""
    t, q, qdot, qddot = exciting_trajectory(0.05)
    feed(estimator, q, qdot, true_torques(perturbed_truth(estimator), q, qdot, qddot))
    theta, P = estimator.state.theta.copy(), estimator.state.P.copy()
    with pytest.raises(InvalidInputError, match='declare_payload: .*expected'):
        estimator.declare_payload(*args)
    np.testing.assert_array_equal(estimator.state.theta, theta)
    np.testing.assert_array_equal(estimator.state.P, P)


def test_update_skips_repeated_stamps_and_restarts_filters_after_a_gap(estimator):
    """A stamp not newer than the last is ignored; after a gap beyond max_gap_s the filters
    restart (no update on that sample); bad input raises InvalidInputError."""
    t, q, qdot, qddot = exciting_trajectory(0.02)
    tau = true_torques(perturbed_truth(estimator), q, qdot, qddot)
    assert estimator.update(q[0], qdot[0], tau[0], 0) is False  # the filters start
    assert estimator.update(q[1], qdot[1], tau[1], DT_NS) is True
    theta = estimator.state.theta.copy()
    assert estimator.update(q[2], qdot[2], tau[2], DT_NS) is False
    np.testing.assert_array_equal(estimator.state.theta, theta)
    assert estimator.update(q[2], qdot[2], tau[2], DT_NS + 10**9) is False
    assert estimator.update(q[3], qdot[3], tau[3], 2 * DT_NS + 10**9) is True
    with pytest.raises(InvalidInputError):
        estimator.update(q[4], [np.nan] * 6, tau[4], 3 * DT_NS + 10**9)
    with pytest.raises(InvalidInputError):
        estimator.update(q[4], qdot[4], tau[4], 0.5)


def test_reset_returns_to_the_prior(estimator):
    """reset(): the prior estimate and covariance, no update counted."""
    t, q, qdot, qddot = exciting_trajectory(0.1)
    feed(estimator, q, qdot, true_torques(perturbed_truth(estimator), q, qdot, qddot))
    assert estimator.estimate().updates == 100
    estimator.reset()
    e = estimator.estimate()
    np.testing.assert_array_equal(e.theta, estimator.theta0)
    np.testing.assert_allclose(e.std, estimator.std0)
    assert e.updates == 0


@pytest.mark.parametrize('options', [
    dict(filter_rate=0.0), dict(torque_std=-1.0), dict(scale_min=1.5),
    dict(tracking_fraction=2.0), dict(excitation_floor=float('nan')),
    dict(prior=ModelOptions(payload_mass=30.0)), dict(max_gap_s=float('inf')),
])
def test_invalid_configs_are_rejected(options):
    """Out-of-range tuning raises ConfigError when the config is built."""
    with pytest.raises(ConfigError):
        EstimatorConfig(**options)

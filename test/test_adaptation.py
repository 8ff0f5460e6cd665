"""The adapting parameter level without ROS: the model written in place, friction in p, the
declared payload, the zero-order-hold torque, the adapted bounds and the integral of s."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from puma_osc.control import bounds as B
from puma_osc.control import integral as I
from puma_osc.core import estimator as E
from puma_osc.core import model as pm
from puma_osc.core import robot
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.core.parameter_level import (
    PARAMETER_NODE_PARAMETERS,
    ModelLevel,
    declared_payload,
    make_parameter_config,
)
from puma_osc.core.params import defaults

pytestmark = pytest.mark.pure


def config(**over):
    return make_parameter_config({**defaults(PARAMETER_NODE_PARAMETERS), **over})


def perturbed_theta(seed=3):
    rng = np.random.default_rng(seed)
    theta = E.DynamicsEstimator().theta0.copy()
    theta[E.PAYLOAD] = E.inertial_parameters(1.5, [0.02, -0.01, 0.06], np.diag([0.01, 0.02,
                                                                                 0.015]))
    theta[E.SCALE] = rng.uniform(0.8, 1.2, 6)
    theta[E.ROTOR] *= rng.uniform(0.7, 1.3, 6)
    theta[E.VISCOUS] = robot.JOINT_VISCOUS
    theta[E.COULOMB] = robot.JOINT_COULOMB_POS
    return theta


def test_model_writer_writes_what_model_from_parameters_builds():
    """Parameters written in place into a model with other options give the model that
    model_from_parameters builds: the same M(q) and g(q) (to rounding) and armature."""
    theta = perturbed_theta()
    ref = E.model_from_parameters(theta)
    model = pm.build_model(pm.ModelOptions(mass_scale=0.7, payload_mass=3.0))
    E.ModelWriter().write(theta, model)
    np.testing.assert_array_equal(model.armature, ref.armature)
    q = robot.Q_PAPER_START + 0.1
    d, dr = model.createData(), ref.createData()
    np.testing.assert_allclose(pin.crba(model, d, q), pin.crba(ref, dr, q), atol=1e-12)
    np.testing.assert_allclose(pin.computeGeneralizedGravity(model, d, q),
                               pin.computeGeneralizedGravity(ref, dr, q), atol=1e-12)


def test_a_gram_payload_on_a_long_lever_is_written():
    """A consistent payload of a few grams whose centre of mass is far off (what an estimate
    of no payload hovers at) makes a model: its rounding is not refused by Pinocchio."""
    est = E.DynamicsEstimator()
    theta = est.theta0.copy()
    # the projected estimate of the nominal lockstep run at 0.04 s (Pinocchio refused it)
    theta[E.PAYLOAD] = [0.00046702105513258055, 0.0, -3.473597929567888e-06,
                        -4.450303747657608e-05, 4.26658756670439e-06, 0.0,
                        4.240751723879545e-06, 0.0, -3.3100361780098356e-07,
                        2.583584282484495e-08]
    model = pm.build_model()
    E.ModelWriter().write(theta, model)
    assert np.isfinite(pin.crba(model, model.createData(), robot.Q_PAPER_START)).all()


def test_adaptation_off_evaluates_the_fixed_model_bit_for_bit():
    """With adaptation off nothing is learnt (feed is a no-op) and the evaluation is that of
    the estimate_* model built at start, to the last bit."""
    cfg = config(estimate_mass_scale=0.8, estimate_rotor_inertia=False)
    level = ModelLevel(cfg)
    assert not level.feed(10, robot.Q_PAPER_START, np.ones(6), np.ones(6) * 50)
    q = robot.Q_PAPER_START
    ref = OperationalSpaceModel(pm.build_model(cfg.estimate), 'planar').evaluate(q)
    got = level.evaluate(q, np.ones(6))
    for name in ('Lambda', 'Pi', 'p', 'x'):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)


def test_the_estimated_friction_enters_p_through_the_jacobian():
    """With adaptation on, p-hat = J^-T (g-hat + tau_f-hat(qdot)) on the moving joints."""
    level = ModelLevel(config(adaptation=True))
    theta = level.estimator.theta0.copy()
    theta[E.VISCOUS] = robot.JOINT_VISCOUS
    theta[E.COULOMB] = robot.JOINT_COULOMB_POS
    level.estimator.state.theta[:] = theta
    level._dirty = True
    q, qdot = robot.Q_PAPER_START, np.array([0.0, -0.3, 0.5, 0.0, -0.2, 0.0])
    with_f = level.evaluate(q, qdot)
    without = level.evaluate(q)
    tau_f = E.friction_torque(theta, qdot, level.estimator.config.coulomb_velocity_scale)
    a = level.osm.active
    np.testing.assert_allclose(with_f.J.T @ (with_f.p - without.p), tau_f[a], atol=1e-9)


def zoh_run(truth, duration_s=0.4, dt=0.01, substeps=20):
    """(stamps, q, qdot, effort) of the truth under a zero-order-hold torque (a PD towards a
    sum of sines, held over each dt), integrated with semi-implicit Euler in substeps; the
    effort at t_k is the torque held over (t_k-1, t_k], as the sim reports it."""
    model = E.model_from_parameters(truth)
    data = model.createData()
    q = robot.Q_PAPER_START.copy()
    qdot = np.zeros(6)
    out = [(0, q.copy(), qdot.copy(), pin.rnea(model, data, q, qdot, np.zeros(6)))]
    h = dt / substeps
    for k in range(1, int(round(duration_s / dt)) + 1):
        t = k * dt
        target = robot.Q_PAPER_START + 0.3 * np.sin(2 * np.pi * np.array(
            [0.0, 1.1, 1.7, 0.0, 2.3, 0.0]) * t)
        tau = pin.rnea(model, data, q, qdot, np.zeros(6)) + 400.0 * (target - q) - 40.0 * qdot
        for _ in range(substeps):
            M = pin.crba(model, data, q)
            M = np.triu(M) + np.triu(M, 1).T
            qdd = np.linalg.solve(M, tau - pin.nonLinearEffects(model, data, q, qdot))
            qdot = qdot + h * qdd
            q = q + h * qdot
        out.append((int(round(t * 1e9)), q.copy(), qdot.copy(), tau.copy()))
    return out


def test_a_step_torque_hold_learns_a_payload_from_a_zero_order_hold_plant():
    """A 2 kg payload under a zero-order-hold torque sampled at 100 Hz: with torque_hold
    'step' the mass is within 2 % after 0.2 s; the first-order hold of a smooth torque is
    off by more."""
    est = E.DynamicsEstimator()
    truth = est.theta0.copy()
    truth[E.PAYLOAD] = E.inertial_parameters(2.0, [0.0, 0.0, 0.0])
    run = zoh_run(truth)
    err = {}
    for hold in ('step', 'linear'):
        e = E.DynamicsEstimator(E.EstimatorConfig(torque_hold=hold))
        for t, q, qd, tau in run[:21]:
            e.update(q, qd, tau, t)
        err[hold] = abs(e.estimate().payload_mass - 2.0) / 2.0
    assert err['step'] <= 0.02
    assert err['linear'] > 2 * err['step']


def test_a_declared_payload_is_the_model_and_reset_returns_to_the_prior():
    """A declared payload (adaptation off) makes the evaluated model that of the estimate
    with the payload; reset gives the prior's model back."""
    level = ModelLevel(config())
    q = robot.Q_PAPER_START
    level.declare_payload(2.0, [0.0, 0.0, 0.0])
    ref = OperationalSpaceModel(pm.build_model(pm.ModelOptions(payload_mass=2.0)),
                                'planar').evaluate(q)
    np.testing.assert_allclose(level.evaluate(q).p, ref.p, rtol=1e-9)
    level.reset()
    nominal = OperationalSpaceModel(pm.build_model(), 'planar').evaluate(q)
    np.testing.assert_allclose(level.evaluate(q).p, nominal.p, rtol=1e-12)


@pytest.mark.parametrize('values', [
    {'payload_mass': -1.0}, {'payload_mass': float('nan')},
    {'payload_mass': 1.0, 'payload_com': [10.0, 0.0, 0.0]},
    {'payload_mass': 1.0, 'payload_com': [0.8, 0.8, 0.0]},
    {'payload_mass': 1.0, 'payload_inertia': [-1.0, 0.0, 0.0, 1.0, 0.0, 1.0]},
])
def test_a_bad_declared_payload_is_refused(values):
    """Negative or NaN mass, a centre of mass 10 m (or 1.13 m) away, a negative inertia:
    ConfigError at start with the reason."""
    full = {'payload_mass': 0.0, 'payload_com': [0.0] * 3, 'payload_inertia': [0.0] * 6,
            **values}
    with pytest.raises(ConfigError):
        config(**full)
    if all(np.isfinite(np.concatenate([[full['payload_mass']], full['payload_com']]))) and \
            full['payload_mass'] >= 0:
        with pytest.raises(ConfigError):
            declared_payload(full)


def test_a_refused_declaration_changes_nothing():
    """declare_payload refusing (InvalidInputError) leaves the level as it was."""
    level = ModelLevel(config(adaptation=True))
    before = level.estimator.state.theta.copy()
    with pytest.raises(InvalidInputError):
        level.declare_payload(1.0, [10.0, 0.0, 0.0])
    assert not level.declared
    np.testing.assert_array_equal(level.estimator.state.theta, before)


# -- the adapted bounds ----------------------------------------------------------------------

SMALL = B.Workspace(nx=2, nz=2)


def test_adapted_bounds_without_convergence_are_the_fixed_bounds():
    """Adaptation with r = 1 and no std is the prior itself: the same bounds as the fixed
    model (friction included)."""
    err = B.ModelError(truth=pm.ModelOptions(payload_mass=2.0), friction=True)
    fixed = B.compute_bounds(err, SMALL)
    same = B.compute_bounds(replace(err, adapted=B.Adaptation(convergence=1.0, sigmas=0.0)),
                            SMALL)
    np.testing.assert_allclose(same.alpha_0_axis, fixed.alpha_0_axis, rtol=1e-9)
    np.testing.assert_allclose(same.friction_axis, fixed.friction_axis, rtol=1e-9)
    assert same.beta_0 == pytest.approx(fixed.beta_0, rel=1e-9)


def test_a_converged_model_leaves_only_the_asymmetric_coulomb_friction():
    """r = 0, no std: the model error vanishes (G = I, eps0 = 0) and the friction left is
    the half-difference the symmetric estimate cannot take."""
    err = B.ModelError(truth=pm.ModelOptions(payload_mass=2.0), friction=True,
                       adapted=B.Adaptation(convergence=0.0, sigmas=0.0))
    b = B.compute_bounds(err, SMALL)
    assert b.beta_0 == pytest.approx(1.0, abs=1e-9)
    assert np.max(b.alpha_0_axis) < 1e-9
    fixed = B.compute_bounds(replace(err, adapted=None), SMALL)
    assert 0.0 < b.friction_axis[1] < 0.5 * fixed.friction_axis[1]


def test_adapted_gains_are_smaller_than_the_unknown_models():
    """The adapted model of the no-rotor-inertia estimate asks a beta_0 near 1 and a far
    smaller alpha_1 than the unknown model (alpha_0 grows: gravity does not see the rotor
    inertia, but the adapted model's std does)."""
    err = B.ModelError(estimate=pm.ModelOptions(rotor_inertia=False))
    fixed = B.compute_bounds(err, SMALL)
    adapted = B.compute_bounds(replace(err, adapted=B.Adaptation()), SMALL)
    assert fixed.beta_0 > 5.0 and adapted.beta_0 < 1.2
    assert adapted.alpha_1_axis[1] < 0.2 * fixed.alpha_1_axis[1]


# -- the integral of s -----------------------------------------------------------------------

def test_the_integral_runs_inside_the_layer_only_and_is_clamped():
    """z grows by dt s on the axes inside |s| <= phi and is held outside; |u_I| <= limit."""
    g = I.IntegralGains(gain=100.0, limit=np.array([1.0, 1.0]))
    st = I.IntegralState()
    u = I.integral_step(g, st, np.array([0.1, 0.5]), np.array([0.2, 0.2]), 0.01)
    np.testing.assert_allclose(st.z, [0.001, 0.0])
    np.testing.assert_allclose(u, [-0.1, 0.0])
    for _ in range(1000):
        u = I.integral_step(g, st, np.array([0.1, 0.1]), np.array([0.2, 0.2]), 0.01)
    np.testing.assert_allclose(u, [-1.0, -1.0])


def test_the_integral_removes_a_constant_disturbance():
    """sdot = -a s + u_I + d (the layer's proportional servo with a constant d): without the
    integral s settles at d / a; with it s -> 0."""
    a, d, dt = 33.0, 1.5, 0.01
    g = I.IntegralGains(gain=200.0, limit=np.array([2.0]))
    for gains in (None, g):
        st, s = I.IntegralState(), np.zeros(1)
        for _ in range(300):
            u = np.zeros(1) if gains is None else I.integral_step(gains, st, s, np.ones(1),
                                                                   dt)
            s = s + dt * (-a * s + u + d)
        if gains is None:
            assert s[0] == pytest.approx(d / a, rel=1e-3)
        else:
            assert abs(s[0]) < 1e-3 * d / a


def test_bad_integral_gains_are_refused():
    """A gain <= 0 or a negative clamp is an InvalidInputError."""
    with pytest.raises(InvalidInputError):
        I.IntegralGains(gain=0.0, limit=np.ones(3))
    with pytest.raises(InvalidInputError):
        I.IntegralGains(gain=1.0, limit=-np.ones(3))

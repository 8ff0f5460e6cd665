"""The simulated plant alone (sim_bridge.core.plant, sim_bridge.core.commands): no ROS, no DDS."""

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from puma_osc.core import robot
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.model import ModelOptions, build_model, mass_matrix
from sim_bridge.core.commands import (
    CommandRejected,
    RejectLog,
    check_stamp_order,
    torques_from_command,
)
from sim_bridge.core.plant import Plant, PlantOptions

pytestmark = pytest.mark.closed_loop

Q0 = robot.Q_PAPER_START
DT = 1e-3


@pytest.fixture
def free_plant():
    plant = Plant(PlantOptions())
    plant.release_brakes()
    yield plant
    plant.close()


def integrate(model, q, qdot, tau_of, steps, dt=DT):
    """Semi-implicit Euler with Pinocchio's ABA, as PyBullet integrates: v += dt a; q += dt v."""
    data = model.createData()
    q, qdot = np.array(q, float), np.array(qdot, float)
    for _ in range(steps):
        qdd = pin.aba(model, data, q, qdot, tau_of(q, qdot))
        qdot = qdot + dt * qdd
        q = q + dt * qdot
    return q, qdot


def gravity(q, options=None):
    """g(q) [N m] of the model described by ``options`` (default: the nominal robot)."""
    model = build_model(options or ModelOptions())
    return pin.computeGeneralizedGravity(model, model.createData(), q).copy()


def test_plant_module_imports_no_rclpy():
    """The plant and the command checks are pure: importing them loads no rclpy."""
    code = ('import sys, sim_bridge.core.plant, sim_bridge.core.commands; '
            'sys.exit(1 if any(m.startswith("rclpy") for m in sys.modules) else 0)')
    assert subprocess.run([sys.executable, '-c', code], capture_output=True).returncode == 0


def test_zero_torque_fall_matches_pinocchio_with_rotor_inertia(free_plant):
    """A zero-torque fall over 0.3 s matches Pinocchio's forward dynamics with armature."""
    steps = 300
    q_ref, qdot_ref = integrate(build_model(), Q0, np.zeros(6), lambda q, v: np.zeros(6), steps)
    state = free_plant.step(steps)
    assert np.max(np.abs(q_ref - Q0)) > 0.1  # the arm really fell
    np.testing.assert_allclose(state.q, q_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.qdot, qdot_ref, rtol=0, atol=1e-8)
    # ... and the rotor inertia matters: without it the fall is a different motion.
    q_bare, _ = integrate(build_model(ModelOptions(rotor_inertia=False)), Q0, np.zeros(6),
                          lambda q, v: np.zeros(6), steps)
    assert np.max(np.abs(q_bare - state.q)) > 0.05
    assert state.step == steps and free_plant.time == pytest.approx(0.3)


def test_plant_without_rotor_inertia_matches_bare_model():
    """With rotor_inertia off the plant is PyBullet's bare multibody (Pinocchio, no armature)."""
    plant = Plant(PlantOptions(rotor_inertia=False))
    plant.release_brakes()
    q_ref, _ = integrate(build_model(ModelOptions(rotor_inertia=False)), Q0, np.zeros(6),
                         lambda q, v: np.zeros(6), 200)
    np.testing.assert_allclose(plant.step(200).q, q_ref, rtol=0, atol=1e-9)
    plant.close()


def test_gravity_torques_hold_the_arm_still(free_plant):
    """The nominal model's gravity torques g(q0) hold the arm still for 1 s."""
    free_plant.set_command(gravity(Q0))
    state = free_plant.step(1000)
    np.testing.assert_allclose(state.q, Q0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.qdot, 0.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.effort, gravity(Q0), rtol=0, atol=1e-12)


def test_torques_are_clipped_at_the_limits_and_counted(free_plant):
    """Commands beyond TAU_MAX are applied as +-TAU_MAX, and each clipped joint is counted."""
    sign = np.array([1, -1, 1, -1, 1, -1], float)
    applied = free_plant.set_command(3.0 * sign * robot.TAU_MAX)
    np.testing.assert_array_equal(applied, sign * robot.TAU_MAX)
    state = free_plant.step()
    np.testing.assert_array_equal(state.effort, sign * robot.TAU_MAX)
    np.testing.assert_array_equal(free_plant.clip_count, np.ones(6))
    assert free_plant.commands_clipped == 1
    # The motion is the one of the clipped torque.
    q_ref, _ = integrate(build_model(), Q0, np.zeros(6), lambda q, v: sign * robot.TAU_MAX, 1)
    np.testing.assert_allclose(state.q, q_ref, rtol=0, atol=1e-12)
    # Within the limits: applied as is, not counted; the count is per joint.
    tau = 0.5 * robot.TAU_MAX
    tau[2] = -1.01 * robot.TAU_MAX[2]
    free_plant.set_command(tau)
    np.testing.assert_array_equal(free_plant.clip_count, [1, 1, 2, 1, 1, 1])
    assert free_plant.commands_clipped == 2 and free_plant.commands == 2


def test_brakes_hold_joints_rigidly_while_the_others_move():
    """Joints 1, 4, 6 braked: they stay put, 2, 3, 5 move as the reduced (locked) model says."""
    plant = Plant(PlantOptions(held_joints=robot.PLANAR_HELD))
    plant.release_brakes()
    held, active = list(robot.PLANAR_HELD), list(robot.PLANAR_ACTIVE)
    assert list(np.flatnonzero(plant.braked)) == held
    steps = 300
    state = plant.step(steps)
    np.testing.assert_allclose(state.q[held], Q0[held], rtol=0, atol=1e-12)
    np.testing.assert_allclose(state.qdot[held], 0.0, rtol=0, atol=1e-12)
    # Reference: Pinocchio's model with joints 1, 4, 6 locked at q0 (armature kept).
    reduced = pin.buildReducedModel(build_model(), [j + 1 for j in held], Q0)
    q_ref, qdot_ref = integrate(reduced, Q0[active], np.zeros(3), lambda q, v: np.zeros(3),
                                steps)
    assert np.max(np.abs(q_ref - Q0[active])) > 0.1
    np.testing.assert_allclose(state.q[active], q_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.qdot[active], qdot_ref, rtol=0, atol=1e-8)
    # The published effort on a braked joint is the brake torque: the held rows of
    # (M + A) qdd + h at the state the step started from, with qdd_held = 0.
    model = build_model()
    data = model.createData()
    qdd = np.zeros(6)
    qdd[active] = pin.aba(reduced, reduced.createData(), state.q[active], state.qdot[active],
                          np.zeros(3))
    tau = (mass_matrix(model, data, state.q) @ qdd
           + pin.nonLinearEffects(model, data, state.q, state.qdot))
    effort = plant.step().effort
    np.testing.assert_allclose(effort[held], tau[held], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(effort[active], 0.0)
    plant.close()


def test_all_brakes_hold_gravity_and_report_it():
    """Braked everywhere (start, reset, watchdog), the arm is still and the effort is g(q)."""
    plant = Plant(PlantOptions())
    assert plant.all_braked
    plant.set_command(np.full(6, 10.0))  # the motors are off while braked
    state = plant.step(200)
    np.testing.assert_allclose(state.q, Q0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state.effort, gravity(Q0), rtol=0, atol=1e-9)
    plant.close()


def test_brakes_engage_rigidly_from_motion_and_release_without_a_jump(free_plant):
    """Engaged while moving, the brakes stop the arm in one step; released, it moves smoothly."""
    free_plant.step(100)  # falling
    moving = free_plant.state()
    assert np.max(np.abs(moving.qdot)) > 0.1
    free_plant.engage_brakes()
    stopped = free_plant.step()
    np.testing.assert_allclose(stopped.qdot, 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(stopped.q, moving.q, rtol=0, atol=1e-12)  # q' = q + dt * 0
    held = free_plant.step(500)
    np.testing.assert_allclose(held.q, moving.q, rtol=0, atol=1e-12)
    # Release with the gravity torques of the held pose: no jump, the arm stays.
    free_plant.set_command(gravity(held.q))
    free_plant.release_brakes()
    after = free_plant.step(200)
    np.testing.assert_allclose(after.q, held.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(after.qdot, 0.0, rtol=0, atol=1e-9)


def test_brake_drift_decays_with_the_brake_time_constant():
    """A braked joint pushed off its hold position returns with e' = (1 - dt / T_b) e."""
    plant = Plant(PlantOptions(brake_time_constant_s=0.02))
    plant.reset(Q0)
    plant._q_hold[1] += 1e-3  # as if the joint had drifted by -1 mrad
    e0 = plant.state().q[1] - plant._q_hold[1]
    state = plant.step(20)
    e = state.q[1] - plant._q_hold[1]
    assert e == pytest.approx(e0 * (1 - DT / 0.02) ** 20, rel=1e-6)
    plant.close()


def test_friction_opposes_motion_with_the_published_asymmetric_values():
    """[C94] friction: -(B v + Tc+) for v > 0, -(B v + Tc-) for v < 0, 0 at rest, smooth."""
    plant = Plant(PlantOptions(friction=True, friction_velocity_scale=0.01))
    v = np.full(6, 1.0)
    np.testing.assert_allclose(plant.friction_torque(v),
                               -(robot.JOINT_VISCOUS + robot.JOINT_COULOMB_POS), rtol=1e-9)
    np.testing.assert_allclose(plant.friction_torque(-v),
                               robot.JOINT_VISCOUS - robot.JOINT_COULOMB_NEG, rtol=1e-9)
    np.testing.assert_array_equal(plant.friction_torque(np.zeros(6)), 0.0)
    small = plant.friction_torque(np.full(6, 0.01))  # tanh(1): smoothed, not a step
    np.testing.assert_allclose(small, -(robot.JOINT_VISCOUS * 0.01
                                        + robot.JOINT_COULOMB_POS * np.tanh(1.0)), rtol=1e-9)
    plant.close()


def test_friction_slows_the_fall_and_resists_small_torques():
    """With friction the free fall is slower, and a torque below Coulomb barely moves a joint."""
    plain, rough = Plant(PlantOptions()), Plant(PlantOptions(friction=True))
    for p in (plain, rough):
        p.release_brakes()
    fall_plain = plain.step(300).q - Q0
    fall_rough = rough.step(300).q - Q0
    for j in (1, 2):  # joints 2 and 3 fall; friction slows them, same direction
        assert np.sign(fall_rough[j]) == np.sign(fall_plain[j])
        assert abs(fall_rough[j]) < 0.8 * abs(fall_plain[j])
    # Gravity compensation + 5 N m on joint 2 (its Coulomb level is 13.6 N m).
    for p in (plain, rough):
        p.reset()
        p.release_brakes()
        tau = gravity(Q0)
        tau[1] += 5.0
        p.set_command(tau)
    v_plain = plain.step(500).qdot[1]
    v_rough = rough.step(500).qdot[1]
    assert v_plain > 0.5  # free: accelerates
    assert 0.0 < v_rough < 0.01  # with friction: creeps below the smoothing scale
    plain.close()
    rough.close()


def test_unknown_payload_makes_the_arm_sag_and_its_own_gravity_holds_it():
    """A 2 kg tool payload: nominal g(q) lets the arm sag; g(q) with the payload holds it."""
    payload = ModelOptions(payload_mass=2.0, payload_com=(0.0, 0.0, 0.05))
    plant = Plant(PlantOptions(payload_mass=2.0, payload_com=(0.0, 0.0, 0.05)))
    plant.release_brakes()
    plant.set_command(gravity(Q0))
    sag = plant.step(200).q - Q0
    # Expected direction and size: Pinocchio with the payload under the nominal torques.
    q_ref, _ = integrate(build_model(payload), Q0, np.zeros(6),
                         lambda q, v: gravity(Q0), 200)
    assert np.max(np.abs(sag)) > 1e-3
    np.testing.assert_allclose(sag, q_ref - Q0, rtol=0, atol=1e-9)
    # The payload's weight pulls the tool down: joint 2 (shoulder) turns towards -z.
    model = build_model(payload)
    data = model.createData()
    extra = gravity(Q0, payload) - gravity(Q0)
    direction = np.linalg.solve(mass_matrix(model, data, Q0), -extra)
    assert np.sign(sag[1]) == np.sign(direction[1]) != 0
    plant.reset()
    plant.release_brakes()
    plant.set_command(gravity(Q0, payload))
    np.testing.assert_allclose(plant.step(500).q, Q0, rtol=0, atol=1e-9)
    plant.close()


def payload_inertia(mass, com, inertia):
    """The payload as Pinocchio's inertia, for the reference models."""
    return pin.Inertia(mass, np.asarray(com, float), np.asarray(inertia, float))


def model_with_payload(mass, com, inertia):
    """The nominal model with a payload at the tool frame (the reference, built here)."""
    model = build_model()
    frame = model.frames[model.getFrameId(robot.TOOL_FRAME)]
    model.inertias[frame.parentJoint] += frame.placement.act(payload_inertia(mass, com, inertia))
    return model


def weight_torque(q, mass, com):
    """J_c(q)^T m g: the joint torques that hold a point mass at ``com`` (tool frame) [N m],
    from the tool frame's Jacobian (no rnea)."""
    model = build_model()
    data = model.createData()
    fid = model.getFrameId(robot.TOOL_FRAME)
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    r = data.oMf[fid].rotation @ np.asarray(com, float)
    skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    J_com = J[:3] - skew @ J[3:]  # v_c = v_tool + w x r
    return J_com.T @ np.array([0.0, 0.0, mass * 9.81])


def test_payload_attached_during_a_run_changes_gravity_by_rneas_amount():
    """Attached while braked, a payload changes the holding torque by what rnea predicts for it
    (and by J_c^T m g); its gravity then holds the free arm still; released, nominal again."""
    mass, com, inertia = 2.0, (0.01, -0.02, 0.05), np.diag([0.01, 0.02, 0.015])
    plant = Plant(PlantOptions())
    np.testing.assert_allclose(plant.step(10).effort, gravity(Q0), rtol=0, atol=1e-9)
    plant.attach_payload(mass, com, inertia)
    assert plant.payload[0] == mass
    expected = gravity(Q0, ModelOptions(payload_mass=mass, payload_com=com))
    effort = plant.step(10).effort
    np.testing.assert_allclose(effort, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(effort - gravity(Q0), weight_torque(Q0, mass, com), rtol=0,
                               atol=1e-9)
    assert np.abs(effort - gravity(Q0)).max() > 1.0  # the payload really weighs
    plant.set_command(expected)
    plant.release_brakes()
    held = plant.step(500)
    np.testing.assert_allclose(held.q, Q0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(held.qdot, 0.0, rtol=0, atol=1e-9)
    plant.release_payload()
    assert plant.payload is None
    plant.set_command(gravity(Q0))
    np.testing.assert_allclose(plant.step(500).q, Q0, rtol=0, atol=1e-9)
    plant.engage_brakes()
    np.testing.assert_allclose(plant.step(10).effort, gravity(Q0), rtol=0, atol=1e-9)
    plant.close()


def test_attached_payload_moves_as_a_loaded_one_and_as_pinocchio():
    """A point mass attached at run time falls as the same payload loaded into PyBullet from the
    URDF; with an inertia, as Pinocchio's forward dynamics of the model with that payload."""
    com = (0.0, 0.03, 0.05)
    loaded = Plant(PlantOptions(payload_mass=2.0, payload_com=com))
    attached = Plant(PlantOptions())
    attached.attach_payload(2.0, com)
    for p in (loaded, attached):
        p.release_brakes()
        p.set_command(gravity(Q0))
    a, b = loaded.step(300), attached.step(300)
    assert np.max(np.abs(a.q - Q0)) > 1e-3  # the payload makes the arm sag
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.qdot, a.qdot, rtol=0, atol=1e-8)
    inertia = np.diag([0.02, 0.05, 0.03])
    attached.reset()
    attached.release_brakes()
    attached.attach_payload(3.0, com, inertia)
    state = attached.step(300)
    q_ref, qdot_ref = integrate(model_with_payload(3.0, com, inertia), Q0, np.zeros(6),
                                lambda q, v: np.zeros(6), 300)
    np.testing.assert_allclose(state.q, q_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.qdot, qdot_ref, rtol=0, atol=1e-8)
    for p in (loaded, attached):
        p.close()


@pytest.mark.parametrize('args', [(0.0,), (-1.0,), (float('nan'),), (1.0, (0, 0)),
                                  (1.0, (0, 0, 0), np.diag([-1.0, 1.0, 1.0])),
                                  (1.0, (0, 0, 0), [[0, 1, 0], [0, 0, 0], [0, 0, 0]])])
def test_attach_payload_refuses_bad_input(free_plant, args):
    """A mass not > 0, a centre of mass not 3 numbers, an inertia not symmetric PSD: refused."""
    with pytest.raises(InvalidInputError, match='attach_payload'):
        free_plant.attach_payload(*args)
    assert free_plant.payload is None


def test_measurement_noise_is_absent_by_default_and_reproducible_with_a_seed():
    """No noise by default (published = true state); with stds, a seed gives the same noise
    every time, another seed other noise, the stds are the ones asked for, and the dynamics
    are those of the noise-free plant, bit for bit."""
    quiet = Plant(PlantOptions())
    quiet.release_brakes()
    quiet.step(5)
    measured, true = quiet.state(), quiet.true_state()
    for name in ('q', 'qdot', 'effort'):
        assert getattr(measured, name).tobytes() == getattr(true, name).tobytes()
    stds = dict(position_noise_std=1e-4, velocity_noise_std=1e-3, effort_noise_std=0.5)
    runs = {}
    for seed in (1, 1, 2):
        plant = Plant(PlantOptions(noise_seed=seed, **stds))
        plant.release_brakes()
        out = []
        for _ in range(1000):
            plant.set_command(gravity(Q0))
            s, t = plant.step(), plant.true_state()
            out.append(np.concatenate([s.q - t.q, s.qdot - t.qdot, s.effort - t.effort]))
        runs.setdefault(seed, []).append((np.array(out), t))
        plant.close()
    quiet.reset()
    quiet.release_brakes()
    for _ in range(1000):
        quiet.set_command(gravity(Q0))
        reference = quiet.step()
    (n1, t1), (n1b, t1b) = runs[1]
    n2, _ = runs[2][0]
    np.testing.assert_array_equal(n1, n1b)
    assert not np.array_equal(n1, n2)
    for block, std in zip(range(3), stds.values(), strict=True):
        measured = n1[:, 6 * block:6 * block + 6].std()
        assert measured == pytest.approx(std, rel=0.05)
    for t in (t1, t1b):
        assert t.q.tobytes() == reference.q.tobytes()
        assert t.qdot.tobytes() == reference.qdot.tobytes()
    np.testing.assert_array_equal(reference.q, quiet.true_state().q)
    quiet.close()


@pytest.mark.parametrize('options', [dict(position_noise_std=-1.0),
                                     dict(effort_noise_std=float('nan')), dict(noise_seed=-1),
                                     dict(noise_seed=1.5)])
def test_invalid_noise_options_are_rejected(options):
    """Negative or non-finite noise stds and bad seeds raise ConfigError."""
    with pytest.raises(ConfigError):
        PlantOptions(**options)


def test_same_inputs_give_bit_identical_states():
    """Two plants fed the same commands produce bit-identical states."""
    runs = []
    for _ in range(2):
        plant = Plant(PlantOptions(held_joints=(0, 3, 5), friction=True, payload_mass=1.0))
        plant.release_brakes()
        out = []
        for k in range(50):
            plant.set_command(gravity(plant.state().q) + np.sin(0.3 * k))
            s = plant.step(10)
            out.append(np.concatenate([s.q, s.qdot, s.effort]).tobytes())
        runs.append(out)
        plant.close()
    assert runs[0] == runs[1]


def test_reset_returns_to_the_initial_pose_at_rest_with_brakes_on(free_plant):
    """reset(): initial pose, zero velocity, zero command, every joint braked, time kept."""
    free_plant.set_command(np.ones(6))
    free_plant.step(100)
    free_plant.reset()
    s = free_plant.state()
    np.testing.assert_array_equal(s.q, Q0)
    np.testing.assert_array_equal(s.qdot, 0.0)
    np.testing.assert_array_equal(free_plant.command, 0.0)
    assert free_plant.all_braked and s.step == 100


@pytest.mark.parametrize('options', [
    dict(held_joints=(6,)), dict(held_joints=(1, 1)), dict(dt=0.0), dict(payload_mass=-1.0),
    dict(q_initial=(0.0, 0.0, 0.0, 0.0, 0.0, 10.0)), dict(friction_velocity_scale=0.0),
    dict(brake_time_constant_s=1e-4), dict(q_initial=(0.0,) * 5),
])
def test_invalid_plant_options_are_rejected(options):
    """Out-of-range options raise ConfigError with a message, before PyBullet starts."""
    with pytest.raises(ConfigError):
        PlantOptions(**options)


def test_commands_are_reordered_by_name():
    """A command may list the six joints in any order; efforts come back in joint order."""
    names = list(reversed(robot.JOINT_NAMES))
    tau = torques_from_command(names, [6.0, 5.0, 4.0, 3.0, 2.0, 1.0])
    np.testing.assert_array_equal(tau, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])


@pytest.mark.parametrize('names, effort, reason', [
    (robot.JOINT_NAMES, [0.0] * 5, 'length'),
    (robot.JOINT_NAMES[:5], [0.0] * 5, 'names'),
    (robot.JOINT_NAMES[:5] + ('joint_1',), [0.0] * 6, 'names'),
    (robot.JOINT_NAMES[:5] + ('joint_7',), [0.0] * 6, 'names'),
    ((), (), 'names'),
    (robot.JOINT_NAMES, [0.0, float('nan'), 0, 0, 0, 0], 'nonfinite'),
    (robot.JOINT_NAMES, [0.0, 0, 0, 0, 0, float('-inf')], 'nonfinite'),
])
def test_malformed_commands_are_rejected_with_a_reason(names, effort, reason):
    """Wrong length, wrong or repeated names and non-finite efforts are rejected."""
    with pytest.raises(CommandRejected) as err:
        torques_from_command(names, effort)
    assert err.value.reason == reason


def test_stamps_going_backwards_are_rejected():
    """A stamp older than the last accepted one is rejected; equal or newer is fine."""
    check_stamp_order(5, None)
    check_stamp_order(5, 5)
    check_stamp_order(6, 5)
    with pytest.raises(CommandRejected) as err:
        check_stamp_order(4, 5)
    assert err.value.reason == 'stamp_backwards'


def test_reject_log_counts_everything_and_throttles_per_reason():
    """Every rejection is counted; each reason logs at once, then at most once per period."""
    log = RejectLog(period=1.0)
    assert log.note('names', 'a', 0.0) is not None
    assert log.note('names', 'b', 0.5) is None
    assert log.note('nonfinite', 'c', 0.6) is not None  # another reason is not throttled
    line = log.note('names', 'd', 1.2)
    assert line is not None and '1 more' in line
    assert log.total == 4 and log.counts['names'] == 3
    assert log.summary() == 'names=3, nonfinite=1'

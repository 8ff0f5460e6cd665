"""The simulated PUMA 560: PyBullet integrates, Pinocchio supplies what PyBullet lacks.

No ROS here (``sim_bridge.sim_node`` is the thin node around it). This is the truth that the
controllers never see: rotor inertia, joint friction and an unknown payload live only here.

Equation of motion of the true robot, joint side [N m]:

    (M(q) + A) qdd + h(q, qdot) = tau_total,   tau_total = tau_motor + tau_friction + tau_brake

* ``A`` = diag(Jm G^2) = ``robot.ROTOR_INERTIA`` (``model.armature``): PyBullet has no rotor
  inertia, so each step the plant computes the acceleration ``qdd`` of the true robot with
  Pinocchio (model with armature, same payload) and gives PyBullet ``tau_pb = tau_total - A qdd``.
  PyBullet's own dynamics ``M qdd + h = tau_pb`` then produce exactly that ``qdd``.
* friction ([C94], joint side), option: ``tau_friction = -(B qdot + c(qdot))`` with
  ``B = JOINT_VISCOUS`` and the asymmetric Coulomb term ``c(v) = Tc+ tanh(v / v_s)`` for v >= 0,
  ``-Tc- tanh(v / v_s)`` for v < 0 (``Tc+ = JOINT_COULOMB_POS > 0``, ``Tc- = JOINT_COULOMB_NEG
  < 0``); ``v_s`` = ``friction_velocity_scale`` [rad/s] smooths the sign function near zero
  velocity (0.01 rad/s: below a hundredth of every speed limit). Near zero velocity this is
  a stiff damper Tc / v_s integrated explicitly, stable while dt Tc (M + A)^-1_jj / v_s < 2:
  with the rotor inertia on, at dt = 1 ms and v_s = 0.01 rad/s it is at most 1.23 (joint 1,
  over 20000 random poses) and 0.83 at the paper's start pose. Without the rotor inertia, or
  with a larger dt or a smaller v_s, check this bound.
* brakes: a held joint set ``H`` is held rigidly: ``qdd_H`` is imposed so that the velocity of
  every held joint is zero after the step and its position drift ``e = q_H - q_hold`` decays
  with the time constant ``brake_time_constant_s`` (semi-implicit Euler: qdot' = -e / T_b,
  e' = (1 - dt / T_b) e). The free joints then follow the constrained dynamics
  ``(M + A)_FF qdd_F = tau_F - h_F - (M + A)_FH qdd_H``, and the brake torque is what the held
  rows of the equation of motion need: both come from one KKT solve
  (``pinocchio.forwardDynamics`` with the selection S_H of the held joints as the constraint
  Jacobian; its multipliers are the brake torques). The motor torque on a braked joint is
  zero (the brake holds it alone); the published effort on it is the brake torque. PyBullet
  gets ``tau_total - A qdd`` as above, so it produces the constrained ``qdd`` too.
* hard stops: the URDF limits are PyBullet joint-limit constraints. While a joint rests on a
  stop, PyBullet's constraint impulse is not seen by the correction: the rotor inertia of
  that joint and its coupling to the others are then approximate (exact everywhere else).

* a payload attached during a run (``attach_payload``: mass, centre of mass in the tool frame,
  optional inertia; ``release_payload``): PyBullet cannot move a link's centre of mass after
  loading (``changeDynamics`` sets mass and principal inertia only) and reloading the arm
  would change the body id the obstacles hold, so the payload lives in the Pinocchio model
  (link 6, at the tool frame) and PyBullet gets the torque its own model needs for the true
  ``qdd``: ``tau_pb = rnea_pb(q, qdot, qdd)`` (the arm as loaded, no armature), exact in the
  same way as the rotor inertia. The payload given in the options is loaded into PyBullet.
* measurement noise, option: the published q, qdot and effort carry white Gaussian noise of
  std ``position_noise_std``, ``velocity_noise_std``, ``effort_noise_std``, drawn once per
  physics step (and at reset) from a generator seeded with ``noise_seed``; the dynamics use
  the true state. All stds zero (default): no generator, the plant is what it was.

Integration: PyBullet's semi-implicit Euler at ``dt`` (qdot += dt qdd, then q += dt qdot).
Commands are held between calls (zero-order hold, as a DAC) and clipped to ``robot.TAU_MAX``.

Symbols -> code: M + A -> ``model`` (armature = A), A -> ``armature``, H -> ``_held_idx``,
S_H -> ``_S_held``, q_hold -> ``_q_hold``, T_b -> ``brake_time_constant_s``, v_s ->
``friction_velocity_scale``.
"""

from dataclasses import dataclass, field
import os
import tempfile
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pybullet

from puma_osc.core import robot
from puma_osc.core.checks import check_vector
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.model import ModelOptions, build_model

NJ = len(robot.JOINT_NAMES)


@dataclass(frozen=True)
class PlantOptions:
    """What the simulated robot is (validated when built).

    Attributes:
        dt: physics step [s].
        rotor_inertia: add A = Jm G^2 to the joint inertia [bool].
        friction: [C94] viscous and Coulomb joint friction [bool].
        friction_velocity_scale: v_s of the smoothed Coulomb term [rad/s].
        payload_mass: point mass at the tool, unknown to the controllers [kg].
        payload_com: the payload's centre of mass in the tool frame [m].
        held_joints: joints held by the brakes at all times, 0-based indices.
        q_initial: initial pose [rad] (reset pose).
        brake_time_constant_s: T_b, decay time of the position drift of a held joint [s].
        gravity: magnitude of gravity along -z of the base [m/s^2].
        gui: open the PyBullet GUI instead of the headless DIRECT server [bool].
        position_noise_std: std of the noise on the published q [rad] (0: none).
        velocity_noise_std: std of the noise on the published qdot [rad/s] (0: none).
        effort_noise_std: std of the noise on the published effort [N m] (0: none).
        noise_seed: seed of the noise generator [-].
    """

    dt: float = 1e-3
    rotor_inertia: bool = True
    friction: bool = False
    friction_velocity_scale: float = 0.01
    payload_mass: float = 0.0
    payload_com: tuple = (0.0, 0.0, 0.0)
    held_joints: tuple = ()
    q_initial: tuple = tuple(robot.Q_PAPER_START)
    brake_time_constant_s: float = 0.02
    gravity: float = 9.81
    gui: bool = False
    position_noise_std: float = 0.0
    velocity_noise_std: float = 0.0
    effort_noise_std: float = 0.0
    noise_seed: int = 0

    def __post_init__(self):
        if not (np.isfinite(self.dt) and 0.0 < self.dt <= 0.01):
            raise ConfigError(f'dt: expected a physics step in (0, 0.01] [s], got {self.dt}')
        if not (np.isfinite(self.friction_velocity_scale) and self.friction_velocity_scale > 0):
            raise ConfigError('friction_velocity_scale: expected a finite number > 0 [rad/s], '
                              f'got {self.friction_velocity_scale}')
        held = tuple(self.held_joints)
        if any(not isinstance(j, (int, np.integer)) or not 0 <= j < NJ for j in held) \
                or len(set(held)) != len(held):
            raise ConfigError(
                f'held_joints: expected distinct 0-based joint indices in 0..{NJ - 1}, got {held}')
        try:
            q = check_vector('q_initial', self.q_initial, NJ, 'rad')
        except InvalidInputError as err:
            raise ConfigError(str(err)) from err
        if np.any(q < robot.Q_MIN) or np.any(q > robot.Q_MAX):
            raise ConfigError(f'q_initial: expected a pose inside the joint limits '
                              f'[{robot.Q_MIN.tolist()}, {robot.Q_MAX.tolist()}] [rad], '
                              f'got {q.tolist()}')
        if not (np.isfinite(self.brake_time_constant_s) and self.brake_time_constant_s >= self.dt):
            raise ConfigError(f'brake_time_constant_s: expected a time >= dt = {self.dt} [s], '
                              f'got {self.brake_time_constant_s}')
        for name in ('position_noise_std', 'velocity_noise_std', 'effort_noise_std'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    np.isfinite(v) and v >= 0.0):
                raise ConfigError(f'{name}: expected a finite std >= 0, got {v!r}')
        seed = self.noise_seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f'noise_seed: expected an integer >= 0, got {self.noise_seed!r}')
        # payload_mass, payload_com and gravity are validated by ModelOptions.
        self.model_options()

    @property
    def noisy(self) -> bool:
        """True when any measurement noise std is above zero."""
        return (self.position_noise_std > 0.0 or self.velocity_noise_std > 0.0
                or self.effort_noise_std > 0.0)

    def model_options(self) -> ModelOptions:
        """The Pinocchio model of this plant: the true robot (armature, payload)."""
        return ModelOptions(rotor_inertia=self.rotor_inertia, payload_mass=self.payload_mass,
                            payload_com=tuple(self.payload_com), gravity=self.gravity)


@dataclass(frozen=True)
class PlantState:
    """One sample of the plant.

    Attributes:
        step: number of physics steps since the start (sim time = step * dt).
        q: joint positions [rad].
        qdot: joint velocities [rad/s].
        effort: torque applied at each joint during the last step [N m]: the clipped motor
            command on a free joint, the brake torque on a braked one.
        braked: which joints the brakes hold [bool].
    """

    step: int
    q: np.ndarray
    qdot: np.ndarray
    effort: np.ndarray
    braked: np.ndarray = field(default_factory=lambda: np.zeros(NJ, bool))


def _urdf_with_payload(mass: float, com) -> str:
    """Path of a temporary copy of the URDF whose tool link carries the payload point mass."""
    tree = ET.parse(robot.urdf_path())
    for link in tree.getroot().iter('link'):
        if link.get('name') == robot.TOOL_FRAME:
            inertial = link.find('inertial')
            inertial.find('origin').set('xyz', ' '.join(repr(float(c)) for c in com))
            inertial.find('mass').set('value', repr(float(mass)))
            break
    else:  # pragma: no cover - the URDF generator always writes the tool link
        raise ConfigError(f'URDF has no link {robot.TOOL_FRAME!r} to carry the payload')
    fd, path = tempfile.mkstemp(prefix='puma560_payload_', suffix='.urdf')
    os.close(fd)
    tree.write(path)
    return path


class Plant:
    """PyBullet PUMA 560 under torque control with rotor inertia, friction, payload, brakes.

    Starts (and ``reset`` returns) with the brakes on every joint; ``release_brakes`` frees
    all but ``options.held_joints``.
    """

    def __init__(self, options: PlantOptions = PlantOptions()):
        self._client = None
        self.options = options
        self.dt = float(options.dt)
        self.model = build_model(options.model_options())
        self.data = self.model.createData()
        self.armature = np.array(self.model.armature, dtype=float)
        self._viscous = robot.JOINT_VISCOUS.copy()
        # c(v) = Tc+ s for s >= 0, -Tc- s for s < 0 (s = tanh(v / v_s)) = k1 s + k2 |s|
        self._coulomb_k1 = (robot.JOINT_COULOMB_POS - robot.JOINT_COULOMB_NEG) / 2.0
        self._coulomb_k2 = (robot.JOINT_COULOMB_POS + robot.JOINT_COULOMB_NEG) / 2.0
        self._permanent = np.zeros(NJ, bool)
        self._permanent[list(options.held_joints)] = True
        self._payload = None  # the payload attached during the run (pin.Inertia, tool frame)
        self._pb_model = None  # the arm as PyBullet has it (no armature), while one is attached
        self._rng = np.random.default_rng(options.noise_seed) if options.noisy else None
        self._noise_std = np.array([options.position_noise_std, options.velocity_noise_std,
                                    options.effort_noise_std])[:, None]
        self._noise = None

        if options.gui and not os.environ.get('DISPLAY'):
            # PyBullet's GUI would end the whole process when it finds no X server.
            raise ConfigError('gui: the PyBullet GUI needs a display (DISPLAY is not set)')
        self._client = pybullet.connect(pybullet.GUI if options.gui else pybullet.DIRECT)
        if self._client < 0:
            raise ConfigError('PyBullet: could not connect (gui=True needs a display)')
        self._body = None
        try:
            self._load()
        except Exception:
            pybullet.disconnect(physicsClientId=self._client)
            raise

        # Clipping statistics: commands in which joint j was clipped, commands clipped at all.
        self.clip_count = np.zeros(NJ, dtype=np.int64)
        self.commands_clipped = 0
        self.commands = 0
        self.reset()

    # -- set-up -----------------------------------------------------------------------------

    def _load(self):
        c = self._client
        o = self.options
        path = robot.urdf_path()
        tmp = _urdf_with_payload(o.payload_mass, o.payload_com) if o.payload_mass > 0 else None
        try:
            self._body = pybullet.loadURDF(tmp or path, useFixedBase=True,
                                           flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
                                           physicsClientId=c)
        finally:
            if tmp:
                os.unlink(tmp)
        pybullet.setGravity(0.0, 0.0, -o.gravity, physicsClientId=c)
        pybullet.setTimeStep(self.dt, physicsClientId=c)
        index = {}
        for j in range(pybullet.getNumJoints(self._body, physicsClientId=c)):
            info = pybullet.getJointInfo(self._body, j, physicsClientId=c)
            index[info[1].decode()] = j
            # PyBullet's default link damping (0.04) would be a friction we did not ask for.
            pybullet.changeDynamics(self._body, j, linearDamping=0.0, angularDamping=0.0,
                                    jointDamping=0.0, physicsClientId=c)
        pybullet.changeDynamics(self._body, -1, linearDamping=0.0, angularDamping=0.0,
                                physicsClientId=c)
        self._joints = [index[n] for n in robot.JOINT_NAMES]
        # The default velocity motors hold every joint: switch them off.
        pybullet.setJointMotorControlArray(self._body, self._joints, pybullet.VELOCITY_CONTROL,
                                           forces=[0.0] * NJ, physicsClientId=c)

    def close(self):
        """Disconnect from PyBullet (idempotent)."""
        if self._client is not None and self._client >= 0:
            try:
                pybullet.disconnect(physicsClientId=self._client)
            except pybullet.error:
                pass
            self._client = None

    def __del__(self):
        if getattr(self, '_client', None) is not None:
            self.close()

    # -- state ------------------------------------------------------------------------------

    @property
    def physics_client(self) -> int:
        """The PyBullet client id (``sim_bridge.core.obstacles`` adds bodies to this world)."""
        return self._client

    @property
    def robot_body(self) -> int:
        """The arm's PyBullet body id."""
        return self._body

    @property
    def step_count(self) -> int:
        """Physics steps since the start [-]."""
        return self._step

    @property
    def time(self) -> float:
        """Sim time [s] (step_count * dt)."""
        return self._step * self.dt

    @property
    def braked(self) -> np.ndarray:
        """Which joints the brakes hold now [bool] (a copy)."""
        return self._held.copy()

    @property
    def all_braked(self) -> bool:
        """True when the brakes hold every joint (after reset, or the watchdog)."""
        return bool(self._held.all())

    @property
    def command(self) -> np.ndarray:
        """The held motor command after clipping [N m] (a copy)."""
        return self._tau.copy()

    def state(self) -> PlantState:
        """The current sample as measured (copies; with the step's noise when noise is on)."""
        if self._noise is None:
            return PlantState(self._step, self._q.copy(), self._qdot.copy(),
                              self._effort.copy(), self._held.copy())
        n = self._noise
        return PlantState(self._step, self._q + n[0], self._qdot + n[1], self._effort + n[2],
                          self._held.copy())

    def true_state(self) -> PlantState:
        """The current sample without measurement noise (copies)."""
        return PlantState(self._step, self._q.copy(), self._qdot.copy(), self._effort.copy(),
                          self._held.copy())

    def _draw_noise(self):
        if self._rng is not None:
            self._noise = self._rng.standard_normal((3, NJ)) * self._noise_std

    def _read(self):
        states = pybullet.getJointStates(self._body, self._joints, physicsClientId=self._client)
        self._q = np.array([s[0] for s in states])
        self._qdot = np.array([s[1] for s in states])

    def reset(self, q=None):
        """Put the arm at ``q`` [rad] (default ``q_initial``) at rest, brakes on every joint.

        The motor command becomes zero; the step counter (sim time) is kept.
        """
        q = np.array(self.options.q_initial if q is None else q, dtype=float)
        q = check_vector('q', q, NJ, 'rad')
        for j, qj in zip(self._joints, q, strict=True):
            pybullet.resetJointState(self._body, j, float(qj), 0.0, physicsClientId=self._client)
        if not hasattr(self, '_step'):
            self._step = 0
        self._read()
        self._tau = np.zeros(NJ)
        self._q_hold = self._q.copy()
        self._set_held(np.ones(NJ, bool))
        self._effort = self._solve(self._q, self._qdot)[1]
        self._draw_noise()

    # -- payload ----------------------------------------------------------------------------

    @property
    def payload(self) -> 'tuple | None':
        """The payload attached during the run: (mass [kg], centre of mass in the tool frame
        [m], inertia about it [kg m^2]), or None."""
        if self._payload is None:
            return None
        p = self._payload
        return float(p.mass), np.array(p.lever), np.array(p.inertia)

    def attach_payload(self, mass: float, com=(0.0, 0.0, 0.0), inertia=None):
        """From the next step on, the tool carries ``mass`` [kg] with its centre of mass at
        ``com`` in the tool frame [m] and rotational inertia ``inertia`` about it, tool axes
        [kg m^2] (3x3 symmetric positive semidefinite, default 0: a point mass). Replaces a
        payload attached before; the state (q, qdot) is kept. Raises InvalidInputError."""
        if isinstance(mass, bool) or not isinstance(mass, (int, float, np.floating)) or not (
                np.isfinite(mass) and mass > 0.0):
            raise InvalidInputError(f'attach_payload: mass expected a finite number > 0 [kg], '
                                    f'got {mass!r}')
        com = check_vector('attach_payload: com', com, 3, 'm')
        I_c = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, dtype=float)
        if I_c.shape != (3, 3) or not np.isfinite(I_c).all() or not np.allclose(
                I_c, I_c.T, rtol=0.0, atol=1e-12) or np.linalg.eigvalsh(I_c)[0] < -1e-12:
            raise InvalidInputError('attach_payload: inertia expected a finite symmetric positive '
                                    f'semidefinite 3x3 matrix [kg m^2], got {I_c.tolist()}')
        self._payload = pin.Inertia(float(mass), com, 0.5 * (I_c + I_c.T))
        self._rebuild_model()

    def release_payload(self):
        """From the next step on, the tool carries no payload of the run (the options' stays)."""
        self._payload = None
        self._rebuild_model()

    def _rebuild_model(self):
        o = self.options
        model = build_model(o.model_options())
        if self._payload is None:
            self._pb_model = None
        else:
            frame = model.frames[model.getFrameId(robot.TOOL_FRAME)]
            model.inertias[frame.parentJoint] += frame.placement.act(self._payload)
            self._pb_model = build_model(ModelOptions(
                rotor_inertia=False, payload_mass=o.payload_mass,
                payload_com=tuple(o.payload_com), gravity=o.gravity))
            self._pb_data = self._pb_model.createData()
        self.model = model
        self.data = model.createData()

    # -- commands and brakes ----------------------------------------------------------------

    def set_command(self, tau) -> np.ndarray:
        """Hold the motor torques ``tau`` [N m] from now on, clipped to +-TAU_MAX.

        Returns the clipped torques; counts the clipping. Raises InvalidInputError.
        """
        tau = check_vector('tau', tau, NJ, 'N m')
        clipped = np.clip(tau, -robot.TAU_MAX, robot.TAU_MAX)
        over = clipped != tau
        self.commands += 1
        if over.any():
            self.clip_count += over
            self.commands_clipped += 1
        self._tau = clipped
        return clipped.copy()

    def engage_brakes(self, joints=None):
        """Brake ``joints`` (0-based; default all) where they are now."""
        mask = np.ones(NJ, bool) if joints is None else np.isin(np.arange(NJ), list(joints))
        new = mask & ~self._held
        self._q_hold[new] = self._q[new]
        self._set_held(self._held | mask)

    def release_brakes(self):
        """Release the brakes, except on the permanently held joints."""
        self._set_held(self._permanent.copy())

    def _set_held(self, mask):
        self._held = mask
        self._held_idx = np.flatnonzero(mask)
        self._free_mask = (~mask).astype(float)
        self._S_held = np.eye(NJ)[self._held_idx]  # selection of the held joints

    # -- dynamics ---------------------------------------------------------------------------

    def friction_torque(self, qdot) -> np.ndarray:
        """[C94] joint friction at velocity ``qdot`` [rad/s] -> [N m] (zero when off)."""
        if not self.options.friction:
            return np.zeros(NJ)
        s = np.tanh(np.asarray(qdot, dtype=float) / self.options.friction_velocity_scale)
        # Tc+ s for s >= 0 and -Tc- s for s < 0, without a branch: k1 s + k2 |s|.
        return -(self._viscous * qdot + self._coulomb_k1 * s + self._coulomb_k2 * np.abs(s))

    def _solve(self, q, qdot):
        """(qdd [rad/s^2], applied effort [N m], tau_total [N m]) for the held command."""
        model, data = self.model, self.data
        fric = self.friction_torque(qdot)
        if not self._held_idx.size:
            tau_total = self._tau + fric
            qdd = pin.aba(model, data, q, qdot, tau_total)
            return qdd, self._tau.copy(), tau_total
        held = self._held_idx
        # Rigid hold: zero velocity after this step, drift decaying with T_b (whole vectors and
        # an index array: numpy's per-call overhead is most of the cost at this size).
        qdd_hold = (-qdot - (q - self._q_hold) / self.options.brake_time_constant_s) / self.dt
        # Constrained dynamics (KKT, Pinocchio): (M + A) qdd + h = tau_in + S_H^T tau_brake,
        # S_H qdd = qdd_hold[H]; the motor is off on a braked joint.
        tau_in = self._tau * self._free_mask + fric
        qdd = pin.forwardDynamics(model, data, q, qdot, tau_in, self._S_held, -qdd_hold[held],
                                  0.0)
        brake = np.zeros(NJ)
        brake[held] = data.lambda_c
        applied = self._tau * self._free_mask + brake
        tau_total = tau_in + brake
        return np.array(qdd), applied, tau_total

    def step(self, n: int = 1) -> PlantState:
        """Advance ``n`` physics steps with the held command; return the new state."""
        c = self._client
        for _ in range(int(n)):
            qdd, applied, tau_total = self._solve(self._q, self._qdot)
            if self._pb_model is None:
                tau_pb = tau_total - self.armature * qdd
            else:  # the payload of the run is not in PyBullet: its own model's torque for qdd
                tau_pb = pin.rnea(self._pb_model, self._pb_data, self._q, self._qdot, qdd)
            pybullet.setJointMotorControlArray(self._body, self._joints, pybullet.TORQUE_CONTROL,
                                               forces=tau_pb.tolist(), physicsClientId=c)
            pybullet.stepSimulation(physicsClientId=c)
            self._step += 1
            self._effort = applied
            self._read()
            self._draw_noise()
        return self.state()

"""Online identification of the PUMA 560's dynamics: the parameter level learns the model.

The joint torque is linear in a parameter vector theta (``N_PARAMETERS`` = 34 entries):

    tau = (M(q) + A) qdd + C(q, qdot) qdot + g(q) + Fv qdot + Fc tanh(qdot / eps)
        = Y(q, qdot, qdd) theta                                          (``torque_regressor``)

theta, in this order (``PARAMETER_NAMES``; slices ``PAYLOAD``, ``SCALE``, ``ROTOR``,
``VISCOUS``, ``COULOMB``):

  * payload: the 10 standard inertial parameters of a body rigidly attached to the tool frame,
    in the tool frame, Pinocchio's order (``Inertia.toDynamicParameters``): m [kg], m c [kg m],
    I_O = (Ixx, Ixy, Iyy, Ixz, Iyz, Izz) about the tool frame origin [kg m^2]. They enter
    link 6 through the fixed placement of the tool frame, ``payload_transform``.
  * link scales s_1..s_6 [-]: link i's 10 parameters are s_i times the URDF's (pi_i = s_i
    pi_i^nom: mass, first moment and inertia scale together, the centre of mass stays).
  * rotor inertia A_i = Jm G^2 per joint [kg m^2] (``model.armature``; Pinocchio's torque
    regressor does not include it, so it has its own columns: tau_i += A_i qdd_i).
  * viscous friction Fv_i [N m s/rad] and Coulomb friction Fc_i [N m] per joint; the sign of
    the Coulomb term is smoothed as tanh(qdot / eps), eps = ``coulomb_velocity_scale``
    [rad/s] (the plant's own smoothing; symmetric: an asymmetric plant friction leaves its
    mean (Tc+ + Tc-) / 2 as an unmodelled torque).

No acceleration is needed: the momentum form.
    p = (M(q) + A) qdot = Phi_p(q, qdot) theta                 (generalized momentum)
    dp/dt = M qdd + Mdot qdot,  Mdot = C + C^T   =>   tau = dp/dt + beta,
    beta = g(q) - C^T(q, qdot) qdot + Fv qdot + Fc tanh(qdot / eps) = Phi_b(q, qdot) theta.
Body by body, in the world frame (spatial vectors at the world origin: J_i the world Jacobian
of body i, Jdot_i its time derivative, I_i^0 its world spatial inertia, a_0 = -gravity):
    p = sum_i J_i^T I_i^0 J_i qdot,    g = sum_i J_i^T I_i^0 a_0,
    C^T qdot = sum_i Jdot_i^T I_i^0 J_i qdot,
the last because tau - g = sum_i J_i^T d/dt(I_i^0 v_i) (Newton-Euler in the world frame, v_i =
J_i qdot) while dp/dt = sum_i Jdot_i^T I_i^0 v_i + J_i^T d/dt(I_i^0 v_i). I_i^0 v is linear in
body i's parameters (``body_regressor``), so every column of Phi_p and Phi_b is exact: no
finite difference anywhere (test_estimator.py checks them against crba, computeCoriolisMatrix
and rnea to 1e-9).

Filtered regressor (Slotine & Li 1989): both sides through F(s) = lambda / (s + lambda),
    F[tau] = lambda (p - F[p]) + F[beta]      (F[dp/dt] = lambda s / (s + lambda) p),
so y = W theta with y = F[tau] and W = lambda (Phi_p - F[Phi_p]) + F[Phi_b]. The filters start
at F[Phi_p] = Phi_p, F[Phi_b] = 0, F[tau] = 0: the error e = y - W theta then obeys
de/dt = -lambda e with e(0) = 0, so the relation holds from the first sample. Discretization:
first-order hold (exact for inputs linear between samples; a = exp(-lambda dt)),
    z_k = a z_{k-1} + b1 u_{k-1} + b0 u_k,  b0 = 1 - (1 - a) / (lambda dt),  b1 = 1 - a - b0.
A stamp repeated (lockstep re-publishes) is skipped; a gap longer than ``max_gap_s`` restarts
the filters (not the estimate).

Recursive least squares (a Kalman filter on constant parameters), per joint state, with
R = sigma^2 I (sigma = ``torque_std``, the measured torque's noise: filtered, it is correlated
over 1 / lambda, and R = sigma^2 weighs it about right):
    S = R + W P W^T,  K = P W^T S^-1,  theta += K (y - W theta),  P -= K W P,
  * excitation and freezing: per parameter, an information rate r_j (exponential average over
    ``excitation_time_constant_s`` of sum_rows W_rj^2 / sigma^2 / dt [1/(unit^2 s)]); theta_j
    is frozen while r_j P0_jj < ``excitation_floor`` [1/s] (the motion of one second would
    not inform it by its prior's information). Frozen parameters are held: the update runs on
    the others only (K of the frozen rows is zero; Joseph form, so P stays positive definite).
  * forgetting without wind-up (Stenlund & Gustafsson 2002): after each update
    P += Pd W^T (R + W Pd W^T)^-1 W Pd, with Pd = (``tracking_fraction``)^2 P0. P tends to Pd
    along the excited directions (the estimator keeps tracking) and does not grow along the
    others (at rest nothing winds up).
  * projection of what the estimator reports (``estimate``, ``estimated_model``): link
    scales in [``scale_min``, ``scale_max``]; rotor
    inertia, viscous and Coulomb friction in [0, factor x published] (``rotor_inertia_max``,
    ``viscous_max``, ``coulomb_max``); the payload physically consistent: its pseudo-inertia
    [[Sigma, m c], [m c^T, m]] (Sigma = tr(I_O) / 2 1 - I_O) projected onto the positive
    semidefinite cone (Wensing et al. 2017: mass >= 0 and the triangle inequalities), mass at
    most ``payload_mass_max``, centre of mass at most ``com_radius_max`` from the tool frame.
    The recursion keeps its own unconstrained least-squares estimate (``state.theta``): fed
    back, a projection in the Euclidean metric (mixed units, a correlated P) pulls the
    recursion off the least-squares solution and can make it diverge (with exact data the
    payload mass swung between 0 and 20 kg); the estimate is the projection of the
    recursion's.
  * a load change: ``reset`` (everything back to the prior), ``reset_payload`` (the payload
    back to its prior, the rest kept), ``declare_payload`` (a known payload with a small
    covariance).

Parameters that no motion separates: link 1 only turns about joint 1's axis, so s_1 and A_1
act alike; link 6's parameters are a direction of the payload's, and link 5's mass sits on
joint 6's axis as a payload's could. The prior's variances split what the data cannot.

Symbols -> code: theta -> ``theta``, P -> ``P``, P0 -> ``P0``, Pd -> ``Pd``, lambda ->
``filter_rate``, sigma -> ``torque_std``, eps -> ``coulomb_velocity_scale``, Phi_p, Phi_b ->
``momentum_regressors``, W -> ``W``, y -> ``y``.
"""

from dataclasses import dataclass, field
import math
from typing import NamedTuple

import eigenpy
import numpy as np
import pinocchio as pin

from puma_osc.core import robot
from puma_osc.core.checks import check_vector
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.model import ModelOptions, build_model

NJ = 6
PAYLOAD = slice(0, 10)
SCALE = slice(10, 16)
ROTOR = slice(16, 22)
VISCOUS = slice(22, 28)
COULOMB = slice(28, 34)
N_PARAMETERS = 34
_INERTIAL = ('m', 'mcx', 'mcy', 'mcz', 'Ixx', 'Ixy', 'Iyy', 'Ixz', 'Iyz', 'Izz')
PARAMETER_NAMES = (tuple(f'payload_{n}' for n in _INERTIAL)
                   + tuple(f'scale_{i}' for i in range(1, 7))
                   + tuple(f'rotor_inertia_{i}' for i in range(1, 7))
                   + tuple(f'viscous_{i}' for i in range(1, 7))
                   + tuple(f'coulomb_{i}' for i in range(1, 7)))
_COULOMB_PUBLISHED = np.maximum(robot.JOINT_COULOMB_POS, -robot.JOINT_COULOMB_NEG)  # [N m]
_SUPPORT = np.triu(np.ones((NJ, NJ)))  # [k, b] = 1 where joint k moves body b (k <= b)
_DIAG = np.arange(NJ)
TORQUE_HOLDS = ('linear', 'step')
SYMMETRIZE_EVERY = 100
"""P is made exactly symmetric again every this many updates (rounding makes it drift)."""


# -- inertial parameters --------------------------------------------------------------------

def _skew(x) -> np.ndarray:
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def _sym_from_parameters(i6) -> np.ndarray:
    """The symmetric 3x3 of (Ixx, Ixy, Iyy, Ixz, Iyz, Izz)."""
    xx, xy, yy, xz, yz, zz = i6
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _parameters_from_sym(S) -> np.ndarray:
    return np.array([S[0, 0], S[0, 1], S[1, 1], S[0, 2], S[1, 2], S[2, 2]])


def inertial_parameters(mass: float, com, inertia_com=None) -> np.ndarray:
    """The 10 standard parameters (Pinocchio's order) of a body of ``mass`` [kg] with centre of
    mass ``com`` [m] and rotational inertia ``inertia_com`` about it [kg m^2] (default 0)."""
    c = np.asarray(com, dtype=float)
    I_c = np.zeros((3, 3)) if inertia_com is None else np.asarray(inertia_com, dtype=float)
    I_o = I_c + mass * (float(c @ c) * np.eye(3) - np.outer(c, c))
    return np.concatenate([[mass], mass * c, _parameters_from_sym(I_o)])


def _psd(S: np.ndarray) -> np.ndarray:
    """S (symmetric 3x3) with its eigenvalues clipped at 0: a consistent inertia's rounding
    (Pinocchio refuses a rotational inertia with a negative eigenvalue, however small)."""
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    if w[0] >= 0.0:
        return S
    return (V * np.maximum(w, 0.0)) @ V.T


def inertia_from_parameters(pi) -> pin.Inertia:
    """The Pinocchio inertia of 10 standard parameters (a massless one: no lever). The
    rotational inertia about the centre of mass is clipped to positive semidefinite (``_psd``):
    of a physically consistent pi (``project_payload``) that removes only rounding, e.g. of a
    payload of a few grams whose centre of mass is a lever of a metre."""
    m, h = float(pi[0]), np.asarray(pi[1:4], dtype=float)
    I_o = _sym_from_parameters(pi[4:10])
    if m <= 1e-12:
        return pin.Inertia(0.0, np.zeros(3), _psd(I_o))
    c = h / m
    return pin.Inertia(m, c, _psd(I_o - m * (float(c @ c) * np.eye(3) - np.outer(c, c))))


def payload_transform(placement: pin.SE3) -> np.ndarray:
    """T (10x10): the parameters of a body in the parent frame, T pi, from those in a child
    frame at ``placement`` (R, p) of the parent: m' = m, h' = R h + m p,
    I_O' = R I_O R^T + S(R h)^T S(p) + S(p)^T S(R h) + m S(p)^T S(p) (linear in pi)."""
    R, p = placement.rotation, placement.translation
    Sp = _skew(p)
    T = np.zeros((10, 10))
    for k in range(10):
        e = np.zeros(10)
        e[k] = 1.0
        m, h = e[0], e[1:4]
        Rh = R @ h
        SRh = _skew(Rh)
        I_o = (R @ _sym_from_parameters(e[4:10]) @ R.T + SRh.T @ Sp + Sp.T @ SRh
               + m * Sp.T @ Sp)
        T[:, k] = np.concatenate([[m], Rh + m * p, _parameters_from_sym(I_o)])
    return T


def body_regressor(v) -> np.ndarray:
    """B (6x10) with I v = B(v) pi for a spatial motion v = (linear, angular) [Pinocchio's
    bodyRegressor(0, v)]: I v = (m v_lin + w x h, I_O w + h x v_lin)."""
    x, y, z, wx, wy, wz = v.tolist()
    return np.array([
        [x, 0.0, -wz, wy, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [y, wz, 0.0, -wx, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [z, -wy, wx, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, z, -y, wx, wy, 0.0, wz, 0.0, 0.0],
        [0.0, -z, 0.0, x, 0.0, wx, wy, 0.0, wz, 0.0],
        [0.0, y, -x, 0.0, 0.0, 0.0, 0.0, wx, wy, wz],
    ])


def project_payload(pi, mass_max: float, com_radius_max: float) -> np.ndarray:
    """The nearest physically consistent payload (module docstring), a new array."""
    pi = np.array(pi, dtype=float)
    I_o = _sym_from_parameters(pi[4:10])
    Sigma = 0.5 * np.trace(I_o) * np.eye(3) - I_o
    Jp = np.empty((4, 4))
    Jp[:3, :3] = Sigma
    Jp[:3, 3] = Jp[3, :3] = pi[1:4]
    Jp[3, 3] = pi[0]
    w, V = np.linalg.eigh(Jp)
    if w[0] < 0.0:
        Jp = (V * np.maximum(w, 0.0)) @ V.T
        Sigma = 0.5 * (Jp[:3, :3] + Jp[:3, :3].T)
        pi[0], pi[1:4] = Jp[3, 3], 0.5 * (Jp[:3, 3] + Jp[3, :3])
        pi[4:10] = _parameters_from_sym(np.trace(Sigma) * np.eye(3) - Sigma)
    m = pi[0]
    if m > mass_max:
        pi *= mass_max / m
        pi[0] = m = mass_max
    h = pi[1:4]
    if m <= 1e-12:
        if np.any(h != 0.0):
            pi[1:4] = 0.0  # no mass, no first moment (the PSD cone allows only tiny ones)
        return pi
    c = h / m
    r = math.sqrt(float(c @ c))
    if r > com_radius_max:
        I_o = _sym_from_parameters(pi[4:10])
        I_c = I_o - m * (r * r * np.eye(3) - np.outer(c, c))
        c2 = c * (com_radius_max / r)
        I_o2 = I_c + m * (float(c2 @ c2) * np.eye(3) - np.outer(c2, c2))
        pi[1:4] = m * c2
        pi[4:10] = _parameters_from_sym(I_o2)
    return pi


# -- configuration ----------------------------------------------------------------------------

@dataclass(frozen=True)
class EstimatorConfig:
    """The estimator's tuning and bounds (validated when built).

    Attributes:
        prior: the model the estimate starts from (mass_scale -> every link scale, payload
            point mass, rotor inertia on or off, gravity).
        filter_rate: lambda of the filter lambda / (s + lambda) [1/s].
        torque_std: sigma, noise of the measured torque [N m] (R = sigma^2 I).
        coulomb_velocity_scale: eps of tanh(qdot / eps) [rad/s].
        scale_std: prior std of each link scale [-].
        rotor_inertia_std: prior std of A_i as a fraction of Jm G^2 [-].
        payload_mass_std: prior std of the payload mass [kg].
        payload_moment_std: prior std of each first moment m c [kg m].
        payload_inertia_std: prior std of each I_O entry [kg m^2].
        viscous_std, coulomb_std: prior std of Fv_i, Fc_i as fractions of [C94]'s joint values.
        scale_min, scale_max: bounds of the link scales [-].
        payload_mass_max: largest payload mass [kg].
        com_radius_max: largest distance of the payload's centre of mass from the tool [m].
        rotor_inertia_max, viscous_max, coulomb_max: upper bounds as factors of Jm G^2 and of
            [C94]'s joint friction [-] (lower bounds 0).
        tracking_fraction: sqrt(Pd / P0), the std kept along excited directions [-].
        excitation_floor: information rate below which a parameter is frozen [1/s].
        excitation_time_constant_s: averaging time of the information rate [s].
        declared_std_fraction: std of a declared payload as a fraction of its prior std [-].
        max_gap_s: longest interval between joint states the filters bridge [s].
        torque_hold: how the torque runs between two samples: 'linear' (first-order hold,
            as the momentum and beta regressors do: a torque sampled from a smooth signal),
            'step' (the sample at t_k is the torque held over (t_k-1, t_k]: a zero-order-hold
            command, what the sim's JointState effort reports; the torque filter is then
            exact: z_k = a z_k-1 + (1 - a) tau_k).
    """

    prior: ModelOptions = ModelOptions()
    filter_rate: float = 50.0
    torque_std: float = 0.5
    coulomb_velocity_scale: float = 0.01
    scale_std: float = 0.1
    rotor_inertia_std: float = 0.2
    payload_mass_std: float = 5.0
    payload_moment_std: float = 1.0
    payload_inertia_std: float = 0.1
    viscous_std: float = 1.0
    coulomb_std: float = 1.0
    scale_min: float = 0.5
    scale_max: float = 2.0
    payload_mass_max: float = 20.0
    com_radius_max: float = 1.0
    rotor_inertia_max: float = 3.0
    viscous_max: float = 5.0
    coulomb_max: float = 5.0
    tracking_fraction: float = 0.01
    excitation_floor: float = 1.0
    excitation_time_constant_s: float = 0.05
    declared_std_fraction: float = 0.01
    max_gap_s: float = 0.05
    torque_hold: str = 'linear'

    def __post_init__(self):
        if self.torque_hold not in TORQUE_HOLDS:
            raise ConfigError(f'torque_hold: expected one of {TORQUE_HOLDS}, got '
                              f'{self.torque_hold!r}')
        if not isinstance(self.prior, ModelOptions):
            raise ConfigError(f'prior: expected a ModelOptions, got {self.prior!r}')
        positive = ('filter_rate', 'torque_std', 'coulomb_velocity_scale', 'scale_std',
                    'rotor_inertia_std', 'payload_mass_std', 'payload_moment_std',
                    'payload_inertia_std', 'viscous_std', 'coulomb_std', 'scale_max',
                    'payload_mass_max', 'com_radius_max', 'rotor_inertia_max', 'viscous_max',
                    'coulomb_max', 'tracking_fraction', 'excitation_time_constant_s',
                    'declared_std_fraction', 'max_gap_s')
        for name in positive:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v > 0.0):
                raise ConfigError(f'{name}: expected a finite number > 0, got {v!r}')
        if not (math.isfinite(self.excitation_floor) and self.excitation_floor >= 0.0):
            raise ConfigError(f'excitation_floor: expected a finite number >= 0 [1/s], got '
                              f'{self.excitation_floor!r}')
        if not 0.0 < self.scale_min <= self.prior.mass_scale <= self.scale_max:
            raise ConfigError(f'scale bounds: expected 0 < scale_min <= prior.mass_scale <= '
                              f'scale_max, got {self.scale_min}, {self.prior.mass_scale}, '
                              f'{self.scale_max}')
        if self.tracking_fraction > 1.0:
            raise ConfigError(f'tracking_fraction: expected a number in (0, 1], got '
                              f'{self.tracking_fraction}')
        if self.prior.payload_mass > self.payload_mass_max:
            raise ConfigError(f'prior.payload_mass: expected at most payload_mass_max = '
                              f'{self.payload_mass_max} [kg], got {self.prior.payload_mass}')
        if np.linalg.norm(self.prior.payload_com) > self.com_radius_max:
            raise ConfigError(f'prior.payload_com: expected within com_radius_max = '
                              f'{self.com_radius_max} m of the tool, got '
                              f'{list(self.prior.payload_com)}')


# -- state and estimate -----------------------------------------------------------------------

@dataclass
class EstimatorState:
    """Everything that changes from one joint state to the next (the caller may copy it).

    theta (34,), P (34, 34): estimate and covariance; excitation (34,): information rates
    [1/(unit^2 s)]; frozen (34,) [bool]; t_ns: stamp of the last joint state [ns] (None: none
    yet); z_tau (6,), Z_p, Z_b (6, 34): the filters' states; u_tau, U_p, U_b: their last
    inputs; updates: number of updates made.
    """

    theta: np.ndarray
    P: np.ndarray
    excitation: np.ndarray = field(default_factory=lambda: np.zeros(N_PARAMETERS))
    frozen: np.ndarray = field(default_factory=lambda: np.ones(N_PARAMETERS, bool))
    t_ns: 'int | None' = None
    z_tau: 'np.ndarray | None' = None
    Z_p: 'np.ndarray | None' = None
    Z_b: 'np.ndarray | None' = None
    u_tau: 'np.ndarray | None' = None
    U_p: 'np.ndarray | None' = None
    U_b: 'np.ndarray | None' = None
    updates: int = 0


class Estimate(NamedTuple):
    """One reading of the estimator: theta (34,) in the order of ``PARAMETER_NAMES``, std
    (34,) its per-parameter standard deviation (sqrt of P's diagonal), frozen (34,) [bool],
    updates: number of updates so far."""

    theta: np.ndarray
    std: np.ndarray
    frozen: np.ndarray
    updates: int

    @property
    def payload_mass(self) -> float:
        """[kg]"""
        return float(self.theta[0])

    @property
    def payload_com(self) -> np.ndarray:
        """Centre of mass in the tool frame [m] (zeros without mass)."""
        m = self.theta[0]
        return self.theta[1:4] / m if m > 1e-12 else np.zeros(3)

    @property
    def payload_inertia(self) -> np.ndarray:
        """Rotational inertia about the centre of mass, tool axes [kg m^2]."""
        return np.array(inertia_from_parameters(self.theta[PAYLOAD]).inertia)

    @property
    def link_scale(self) -> np.ndarray:
        return self.theta[SCALE].copy()

    @property
    def rotor_inertia(self) -> np.ndarray:
        """A [kg m^2]"""
        return self.theta[ROTOR].copy()

    @property
    def viscous(self) -> np.ndarray:
        """Fv [N m s/rad]"""
        return self.theta[VISCOUS].copy()

    @property
    def coulomb(self) -> np.ndarray:
        """Fc [N m]"""
        return self.theta[COULOMB].copy()


def model_from_parameters(theta, gravity: float = 9.81) -> pin.Model:
    """A Pinocchio model of the PUMA 560 with the parameters ``theta`` (link inertias scaled,
    armature = A, payload added to link 6 at the tool frame). Friction is not part of a
    Pinocchio model: ``friction_torque`` gives it. With the prior's theta this is
    ``build_model(prior)``."""
    theta = check_vector('theta', theta, N_PARAMETERS)
    model = build_model(ModelOptions(rotor_inertia=False, gravity=gravity))
    for j in range(1, model.njoints):
        s = float(theta[SCALE][j - 1])
        if s != 1.0:
            inertia = model.inertias[j]
            model.inertias[j] = pin.Inertia(s * inertia.mass, inertia.lever.copy(),
                                            s * inertia.inertia.copy())
    if np.any(theta[PAYLOAD] != 0.0):
        frame = model.frames[model.getFrameId(robot.TOOL_FRAME)]
        model.inertias[frame.parentJoint] += frame.placement.act(
            inertia_from_parameters(theta[PAYLOAD]))
    model.armature = np.array(theta[ROTOR], dtype=float)
    return model


def friction_torque(theta, qdot, eps: float) -> np.ndarray:
    """Fv qdot + Fc tanh(qdot / eps) [N m]: the torque friction takes (the motor supplies it)."""
    qdot = np.asarray(qdot, dtype=float)
    return theta[VISCOUS] * qdot + theta[COULOMB] * np.tanh(qdot / eps)


# -- the estimator ----------------------------------------------------------------------------

class DynamicsEstimator:
    """Recursive least squares on the filtered momentum form (module docstring).

    ``update(q, qdot, tau, t_ns)`` per joint state; ``estimate()`` reads it; ``estimated_model()``
    builds the Pinocchio model of the estimate. The memory is ``self.state``.
    """

    def __init__(self, config: EstimatorConfig = EstimatorConfig()):
        self.config = config
        c = config
        # The regressor's model: URDF links (scale 1), no payload, no armature.
        self.model = build_model(ModelOptions(rotor_inertia=False, gravity=c.prior.gravity))
        self.data = self.model.createData()
        self._I_local = np.array([self.model.inertias[i].matrix() for i in range(1, 7)])
        self._pi_nominal = np.array([self.model.inertias[i].toDynamicParameters()
                                     for i in range(1, 7)])
        frame = self.model.frames[self.model.getFrameId(robot.TOOL_FRAME)]
        if frame.parentJoint != NJ:  # pragma: no cover - the URDF puts the tool on joint 6
            raise ConfigError('the tool frame must be carried by joint 6')
        self._X_tool = frame.placement.toDualActionMatrix()
        self._T_payload = payload_transform(frame.placement)
        self._a0 = -np.array(self.model.gravity.vector)
        self._lam = float(c.filter_rate)
        self._eps = float(c.coulomb_velocity_scale)
        self._R = np.eye(NJ) * c.torque_std ** 2
        self._r_inv = np.full(NJ, 1.0 / c.torque_std ** 2)
        self._max_gap_ns = int(round(c.max_gap_s * 1e9))
        self._dt_cached = None
        self._torque_step = c.torque_hold == 'step'
        self._ldlt = eigenpy.LDLT(NJ)

        p = c.prior
        theta0 = np.zeros(N_PARAMETERS)
        if p.payload_mass > 0.0:
            theta0[PAYLOAD] = inertial_parameters(p.payload_mass, p.payload_com)
        theta0[SCALE] = p.mass_scale
        theta0[ROTOR] = robot.ROTOR_INERTIA if p.rotor_inertia else 0.0
        std0 = np.concatenate([
            [c.payload_mass_std], np.full(3, c.payload_moment_std),
            np.full(6, c.payload_inertia_std), np.full(NJ, c.scale_std),
            c.rotor_inertia_std * robot.ROTOR_INERTIA, c.viscous_std * robot.JOINT_VISCOUS,
            c.coulomb_std * _COULOMB_PUBLISHED])
        self.theta0 = theta0
        self.std0 = std0
        self.P0 = np.diag(std0 ** 2)
        self._p0_diag = std0 ** 2
        self._pd_diag = (c.tracking_fraction * std0) ** 2
        lo = np.full(N_PARAMETERS, -np.inf)
        hi = np.full(N_PARAMETERS, np.inf)
        lo[SCALE], hi[SCALE] = c.scale_min, c.scale_max
        lo[ROTOR], hi[ROTOR] = 0.0, c.rotor_inertia_max * robot.ROTOR_INERTIA
        lo[VISCOUS], hi[VISCOUS] = 0.0, c.viscous_max * robot.JOINT_VISCOUS
        lo[COULOMB], hi[COULOMB] = 0.0, c.coulomb_max * _COULOMB_PUBLISHED
        self.lower, self.upper = lo, hi
        self._lo_rest, self._hi_rest = lo[10:], hi[10:]
        self.reset()

    # -- memory -------------------------------------------------------------------------

    def reset(self):
        """Forget everything learnt: the prior estimate and covariance, the filters restart."""
        self.state = EstimatorState(theta=self.theta0.copy(), P=self.P0.copy())

    def restart_filters(self):
        """The next joint state starts the filters afresh (the estimate is kept)."""
        self.state.t_ns = None

    def reset_payload(self):
        """The load changed: the payload back to its prior value and covariance (no
        correlation with the rest), everything else kept."""
        self._set_payload(self.theta0[PAYLOAD], self.std0[PAYLOAD])

    def declare_payload(self, mass: float, com, inertia=None):
        """A known payload: ``mass`` [kg], ``com`` in the tool frame [m], ``inertia`` about the
        centre of mass, tool axes [kg m^2] (3x3 symmetric positive semidefinite; default 0).
        Sets the payload's parameters with std ``declared_std_fraction`` of the prior's.
        Raises InvalidInputError (and changes nothing) for bad input."""
        c = self.config
        if isinstance(mass, bool) or not isinstance(mass, (int, float, np.floating)) or not (
                math.isfinite(mass) and 0.0 <= mass <= c.payload_mass_max):
            raise InvalidInputError(f'declare_payload: mass expected a finite number in '
                                    f'[0, {c.payload_mass_max:g}] [kg], got {mass!r}')
        com = check_vector('declare_payload: com', com, 3, 'm')
        limit = min(1.0, c.com_radius_max)
        if float(np.linalg.norm(com)) > limit:
            raise InvalidInputError(f'declare_payload: com expected within {limit:g} m of the '
                                    f'tool frame, got {com.tolist()} '
                                    f'({float(np.linalg.norm(com)):.4g} m)')
        if inertia is None:
            I_c = np.zeros((3, 3))
        else:
            I_c = np.asarray(inertia, dtype=float)
            if I_c.shape != (3, 3) or not np.isfinite(I_c).all():
                raise InvalidInputError(f'declare_payload: inertia expected a finite 3x3 matrix '
                                        f'[kg m^2], got {np.asarray(inertia).tolist()}')
            if not np.allclose(I_c, I_c.T, rtol=0.0, atol=1e-12):
                raise InvalidInputError(f'declare_payload: inertia expected symmetric, got '
                                        f'{I_c.tolist()}')
            w = np.linalg.eigvalsh(I_c)
            if w[0] < -1e-12 or w[2] > w[0] + w[1] + 1e-12:
                raise InvalidInputError(
                    'declare_payload: inertia expected positive semidefinite with principal '
                    f'moments obeying the triangle inequality, got eigenvalues {w.tolist()}')
        self._set_payload(inertial_parameters(float(mass), com, I_c),
                          c.declared_std_fraction * self.std0[PAYLOAD])

    def _set_payload(self, pi, std):
        st = self.state
        st.theta[PAYLOAD] = pi
        st.P[PAYLOAD, :] = 0.0
        st.P[:, PAYLOAD] = 0.0
        st.P[PAYLOAD, PAYLOAD] = np.diag(np.asarray(std) ** 2)

    # -- regressors -----------------------------------------------------------------------

    def momentum_regressors(self, q: np.ndarray, qdot: np.ndarray) -> tuple:
        """(Phi_p, Phi_b), each (6, 34): p = (M + A) qdot = Phi_p theta and
        beta = g - C^T qdot + Fv qdot + Fc tanh(qdot / eps) = Phi_b theta (module docstring)."""
        model, data = self.model, self.data
        pin.computeJointJacobiansTimeVariation(model, data, q, qdot)
        J, dJ = data.J, data.dJ
        oMi = data.oMi
        Xd = np.array([oMi[1].toDualActionMatrix(), oMi[2].toDualActionMatrix(),
                       oMi[3].toDualActionMatrix(), oMi[4].toDualActionMatrix(),
                       oMi[5].toDualActionMatrix(), oMi[6].toDualActionMatrix()])
        OI = Xd @ self._I_local @ Xd.transpose(0, 2, 1)  # world spatial inertias (6, 6, 6)
        ov = np.cumsum(J * qdot, axis=1)  # column b: world velocity of body b
        H = (OI @ ov.T[:, :, None])[:, :, 0].T  # column b: world momentum of body b (nominal)
        G = OI @ self._a0  # row b: body b's weight wrench (nominal), world
        Jt, dJt = J.T, dJ.T
        Phi_p = np.zeros((NJ, N_PARAMETERS))
        Phi_b = np.zeros((NJ, N_PARAMETERS))
        JH = Jt @ H
        JH *= _SUPPORT
        Phi_p[:, SCALE] = JH
        dJH = dJt @ H
        dJH *= _SUPPORT
        JG = Jt @ G.T
        JG *= _SUPPORT
        Phi_b[:, SCALE] = JG - dJH
        Xf = Xd[5] @ self._X_tool  # dual action matrix of the tool frame's placement
        Xft = Xf.T
        Bv = Xf @ body_regressor(Xft @ ov[:, 5])
        Bg = Xf @ body_regressor(Xft @ self._a0)
        Phi_p[:, PAYLOAD] = Jt @ Bv
        Phi_b[:, PAYLOAD] = Jt @ Bg - dJt @ Bv
        Phi_p[_DIAG, 16 + _DIAG] = qdot
        Phi_b[_DIAG, 22 + _DIAG] = qdot
        Phi_b[_DIAG, 28 + _DIAG] = np.tanh(qdot / self._eps)
        return Phi_p, Phi_b

    def torque_regressor(self, q, qdot, qddot) -> np.ndarray:
        """Y (6, 34) with tau = Y theta (from Pinocchio's joint torque regressor, a second
        route to the same dynamics)."""
        q = check_vector('q', q, NJ, 'rad')
        qdot = check_vector('qdot', qdot, NJ, 'rad/s')
        qddot = check_vector('qddot', qddot, NJ, 'rad/s^2')
        Y60 = pin.computeJointTorqueRegressor(self.model, self.data, q, qdot, qddot)
        Y = np.zeros((NJ, N_PARAMETERS))
        Y[:, PAYLOAD] = Y60[:, 50:60] @ self._T_payload
        Y[:, SCALE] = np.einsum('kbj,bj->kb', Y60.reshape(NJ, NJ, 10), self._pi_nominal)
        Y[_DIAG, 16 + _DIAG] = qddot
        Y[_DIAG, 22 + _DIAG] = qdot
        Y[_DIAG, 28 + _DIAG] = np.tanh(qdot / self._eps)
        return Y

    # -- one joint state ------------------------------------------------------------------

    def _coefficients(self, dt: float) -> tuple:
        if dt != self._dt_cached:
            x = self._lam * dt
            one_minus_a = -math.expm1(-x)
            b0 = 1.0 - one_minus_a / x
            self._coef = (1.0 - one_minus_a, one_minus_a - b0, b0)
            self._dt_cached = dt
        return self._coef

    def update(self, q, qdot, tau, t_ns: int) -> bool:
        """Take one joint state: positions q [rad], velocities qdot [rad/s], motor torques tau
        [N m], stamp t_ns [ns]. Returns True if the estimate was updated (False: the first
        sample, a filter restart after a gap, or a stamp not newer than the last).
        Raises InvalidInputError for non-finite or misshapen input."""
        q = check_vector('q', q, NJ, 'rad')
        qdot = check_vector('qdot', qdot, NJ, 'rad/s')
        tau = check_vector('tau', tau, NJ, 'N m')
        if isinstance(t_ns, bool) or not isinstance(t_ns, (int, np.integer)):
            raise InvalidInputError(f't_ns: expected an integer stamp [ns], got {t_ns!r}')
        t_ns = int(t_ns)
        st = self.state
        if st.t_ns is not None and t_ns <= st.t_ns:
            return False
        Phi_p, Phi_b = self.momentum_regressors(q, qdot)
        if st.t_ns is None or t_ns - st.t_ns > self._max_gap_ns:
            st.Z_p, st.Z_b, st.z_tau = Phi_p.copy(), np.zeros_like(Phi_b), np.zeros(NJ)
            st.U_p, st.U_b, st.u_tau = Phi_p, Phi_b, tau
            st.t_ns = t_ns
            return False
        dt = (t_ns - st.t_ns) * 1e-9
        a, b1, b0 = self._coefficients(dt)
        Z_p = st.Z_p
        Z_p *= a
        Z_p += b1 * st.U_p
        Z_p += b0 * Phi_p
        Z_b = st.Z_b
        Z_b *= a
        Z_b += b1 * st.U_b
        Z_b += b0 * Phi_b
        if self._torque_step:
            st.z_tau = a * st.z_tau + (b1 + b0) * tau
        else:
            st.z_tau = a * st.z_tau + b1 * st.u_tau + b0 * tau
        st.U_p, st.U_b, st.u_tau = Phi_p, Phi_b, tau
        st.t_ns = t_ns
        W = self._lam * (Phi_p - Z_p)
        W += Z_b
        self._rls(W, st.z_tau, dt)
        return True

    def _rls(self, W: np.ndarray, y: np.ndarray, dt: float):
        st = self.state
        c = self.config
        info = (W * W).T @ self._r_inv
        ae = math.exp(-dt / c.excitation_time_constant_s)
        st.excitation *= ae
        st.excitation += ((1.0 - ae) / dt) * info
        active = st.excitation * self._p0_diag >= c.excitation_floor
        st.frozen = ~active
        n_active = int(active.sum())
        if n_active == 0:
            return
        P, theta = st.P, st.theta
        nu = y - W @ theta
        if n_active < N_PARAMETERS:
            Wm = W * active  # the frozen columns out of the update (they stay in nu)
        else:
            Wm = W
        G = P @ Wm.T
        S = Wm @ G
        S += self._R
        ldlt = self._ldlt  # S and Sd are SPD 6x6: an Eigen LDLT (numpy's solve costs more)
        ldlt.compute(S)
        K = ldlt.solve(G.T).T
        if n_active < N_PARAMETERS:
            # K of the frozen rows is zero: Joseph form P - K G^T - G K^T + K S K^T, which
            # with the optimal K of the active rows is P - K G^T - G_F K^T (G_F: G's frozen
            # rows, the active ones zero).
            K *= active[:, None]
            P -= K @ G.T + (G * st.frozen[:, None]) @ K.T
        else:
            P -= K @ G.T
        theta += K @ nu
        Gd = self._pd_diag[:, None] * Wm.T  # anti-windup: P += Pd W^T (R + W Pd W^T)^-1 W Pd
        Sd = Wm @ Gd
        Sd += self._R
        ldlt.compute(Sd)
        P += Gd @ ldlt.solve(Gd.T)
        st.updates += 1
        if st.updates % SYMMETRIZE_EVERY == 0:
            P += P.T
            P *= 0.5

    def project(self, theta) -> np.ndarray:
        """The nearest physically meaningful parameters (module docstring), a new array."""
        c = self.config
        out = np.array(theta, dtype=float)
        rest = out[10:]
        np.clip(rest, self._lo_rest, self._hi_rest, out=rest)
        if out[:10].any():
            out[PAYLOAD] = project_payload(out[PAYLOAD], c.payload_mass_max, c.com_radius_max)
        return out

    # -- reading ---------------------------------------------------------------------------

    def estimate(self) -> Estimate:
        """The estimate now (copies)."""
        st = self.state
        return Estimate(self.project(st.theta), np.sqrt(np.maximum(np.diag(st.P), 0.0)),
                        st.frozen.copy(), st.updates)

    def estimated_model(self, theta=None) -> pin.Model:
        """The Pinocchio model of ``theta`` (default: the estimate now); see
        ``model_from_parameters``. Lambda, Pi and p follow from it with
        ``puma_osc.core.opspace.OperationalSpaceModel``."""
        theta = self.project(self.state.theta) if theta is None else theta
        return model_from_parameters(theta, self.config.prior.gravity)

    def friction(self, qdot, theta=None) -> np.ndarray:
        """Fv qdot + Fc tanh(qdot / eps) of the estimate (or ``theta``) [N m]."""
        theta = self.project(self.state.theta) if theta is None else theta
        return friction_torque(theta, qdot, self._eps)


class ModelWriter:
    """Writes parameters into an existing Pinocchio model in place: link inertias, payload and
    armature as ``model_from_parameters`` builds them (test_adaptation.py checks the two agree),
    without parsing the URDF again. The model must be a ``build_model`` PUMA 560 (any options:
    every inertia and the armature are overwritten)."""

    def __init__(self, gravity: float = 9.81):
        base = build_model(ModelOptions(rotor_inertia=False, gravity=gravity))
        self._nominal = [pin.Inertia(base.inertias[j]) for j in range(base.njoints)]
        frame = base.frames[base.getFrameId(robot.TOOL_FRAME)]
        self._tool_joint = frame.parentJoint
        self._tool_placement = pin.SE3(frame.placement)

    def write(self, theta, *models):
        """theta (34,) into each of ``models`` (their inertias and armature)."""
        theta = check_vector('theta', theta, N_PARAMETERS)
        scale = theta[SCALE]
        inertias = []
        for j in range(1, len(self._nominal)):
            nominal = self._nominal[j]
            s = float(scale[j - 1])
            inertias.append(pin.Inertia(nominal) if s == 1.0 else pin.Inertia(
                s * nominal.mass, nominal.lever.copy(), s * nominal.inertia.copy()))
        if np.any(theta[PAYLOAD] != 0.0):
            inertias[self._tool_joint - 1] += self._tool_placement.act(
                inertia_from_parameters(theta[PAYLOAD]))
        armature = np.array(theta[ROTOR], dtype=float)
        for model in models:
            for j, inertia in enumerate(inertias, start=1):
                model.inertias[j] = inertia
            model.armature = armature.copy()

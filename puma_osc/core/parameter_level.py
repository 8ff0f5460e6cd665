"""The parameter-evaluation level (the paper's 50 Hz level): its parameters, its schedule and
the model it evaluates.

``PARAMETER_NODE_PARAMETERS`` is the parameter node's table (config/parameter.yaml documents
it); ``make_parameter_config`` checks it. ``EvaluationSchedule`` says which joint states to
evaluate: in ``realtime`` the node's wall timer takes the newest one; in ``lockstep`` every
joint state whose stamp is a multiple of the period, once per stamp, and a stamp seen again
(the sim re-publishes while it waits) is answered again with the same evaluation.

``ModelLevel`` is what the level evaluates: Lambda-hat, Pi-hat, p-hat (eqs. 1-6) of the
controller's model. With ``adaptation`` off (the paper's level: a fixed model) that is the model
of the ``estimate_*`` parameters, exactly as built at start. With ``adaptation`` on, every joint
state (q, qdot and the applied torque tau, the JointState effort) goes to the online estimator
(``puma_osc.core.estimator.DynamicsEstimator``, Slotine & Li 1989's filtered regressor, with
the ``estimate_*`` model as its prior) and each evaluation writes the estimate into the
evaluation model in place (``ModelWriter``: link inertias, payload, armature) and adds the
estimated friction, which no Pinocchio model carries, to p:
    p-hat = J^-T (g-hat(q) + tau_f-hat(qdot)),   tau_f-hat = Fv qdot + Fc tanh(qdot / eps),
with qdot of the evaluated sample (the friction the motion of that sample asks for; it is
held, as Lambda and Pi are, until the next evaluation). A declared payload (``declare_payload``,
as franka's and UR's users declare a load) sets the estimator's payload with a small covariance
and applies to the model whether adaptation is on or not; ``reset`` forgets everything learnt.
"""

from dataclasses import dataclass

import numpy as np

from puma_osc.core import model as pm
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.estimator import (
    N_PARAMETERS,
    TORQUE_HOLDS,
    DynamicsEstimator,
    Estimate,
    EstimatorConfig,
    ModelWriter,
)
from puma_osc.core.opspace import COORDS, DEFAULT_COND_MAX, OperationalSpaceModel
from puma_osc.core.params import Param, check_values

CLOCK_MODES = ('realtime', 'lockstep')
REALTIME_READER_NODE = 'parameter_joint_states'
"""Real time: the node that holds the parameter level's one-sample /joint_states reader (no
executor spins it; the timer takes the newest sample from it)."""

PARAMETER_NODE_PARAMETERS = (
    Param('rate_hz', 50.0, 'evaluation rate [Hz] (paper: 50 Hz, parameter level)', lo=0.1,
          hi=1000.0),
    Param('clock_mode', 'realtime', 'realtime: wall timer; lockstep: every stamp that is a '
          'multiple of the period', kind='str', choices=CLOCK_MODES),
    Param('coords', 'planar', 'operational coordinates', kind='str', choices=COORDS),
    Param('estimate_mass_scale', 1.0, 'factor on link masses and inertias of the estimate [-]',
          lo=0.01, hi=100.0),
    Param('estimate_payload_mass', 0.0, 'payload the estimate assumes at the tool [kg]',
          lo=0.0, hi=50.0),
    Param('estimate_rotor_inertia', True, 'include Jm G^2 in the estimate [bool]',
          kind='bool'),
    Param('cond_max', DEFAULT_COND_MAX, 'largest cond(J) for which the model is published [-]',
          lo=1.0, hi=1e12),
    Param('adaptation', False, 'learn the model online from the joint states (q, qdot, applied '
          "torque) and evaluate Lambda, Pi, p with the estimate [bool] (off: the paper's fixed "
          'model)', kind='bool'),
    Param('estimator_torque_std', EstimatorConfig.torque_std, 'std of the measured joint torque '
          'the estimator assumes, sigma [N m]', lo=1e-6, hi=100.0),
    Param('estimator_torque_hold', 'step', 'how the JointState effort runs between samples: '
          'step (the torque held over the interval the sample ends: what the sim reports), '
          'linear (a sampled smooth torque)', kind='str', choices=TORQUE_HOLDS),
    Param('payload_mass', 0.0, 'declared payload mass (live: a change declares the payload of '
          'payload_mass, payload_com, payload_inertia) [kg]', lo=0.0,
          hi=EstimatorConfig.payload_mass_max, live=True),
    Param('payload_com', [0.0, 0.0, 0.0], 'declared payload centre of mass in the tool frame '
          '[m] (live)', kind='float_list', size=3, lo=-EstimatorConfig.com_radius_max,
          hi=EstimatorConfig.com_radius_max, live=True),
    Param('payload_inertia', [0.0] * 6, 'declared payload inertia about its centre of mass, '
          'tool axes, (Ixx, Ixy, Ixz, Iyy, Iyz, Izz) as geometry_msgs/Inertia [kg m^2] (live)',
          kind='float_list', size=6, lo=-10.0, hi=10.0, live=True),
)
PAYLOAD_PARAMETERS = ('payload_mass', 'payload_com', 'payload_inertia')


@dataclass(frozen=True)
class ParameterConfig:
    """The parameter node's checked parameters."""

    rate_hz: float
    period_ns: int
    clock_mode: str
    coords: str
    estimate: pm.ModelOptions
    cond_max: float
    adaptation: bool = False
    estimator: EstimatorConfig = EstimatorConfig()
    payload: 'tuple | None' = None  # (mass, com, inertia 3x3) declared at start, or None


def make_parameter_config(values: dict) -> ParameterConfig:
    """Check ``values`` (every name of the table); raises ConfigError."""
    v = check_values(PARAMETER_NODE_PARAMETERS, values)
    return ParameterConfig(
        rate_hz=v['rate_hz'], period_ns=int(round(1e9 / v['rate_hz'])),
        clock_mode=v['clock_mode'], coords=v['coords'],
        estimate=pm.ModelOptions(mass_scale=v['estimate_mass_scale'],
                                 payload_mass=v['estimate_payload_mass'],
                                 rotor_inertia=v['estimate_rotor_inertia']),
        cond_max=v['cond_max'], adaptation=v['adaptation'],
        estimator=EstimatorConfig(
            prior=pm.ModelOptions(mass_scale=v['estimate_mass_scale'],
                                  payload_mass=v['estimate_payload_mass'],
                                  rotor_inertia=v['estimate_rotor_inertia']),
            torque_std=v['estimator_torque_std'], torque_hold=v['estimator_torque_hold']),
        payload=declared_payload(v))


def declared_payload(values: dict):
    """(mass [kg], com (3,) [m], inertia (3, 3) [kg m^2]) of the payload parameters, None
    when they are all zero (nothing declared). Raises ConfigError for a payload the
    estimator would refuse (``DynamicsEstimator.check_payload``)."""
    mass = values['payload_mass']
    com = np.array(values['payload_com'], dtype=float)
    ixx, ixy, ixz, iyy, iyz, izz = values['payload_inertia']
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)
    if mass == 0.0 and not com.any() and not inertia.any():
        return None
    try:
        check_payload(mass, com, inertia)
    except InvalidInputError as err:
        raise ConfigError(str(err)) from None
    return mass, com, inertia


def check_payload(mass, com, inertia, config: 'EstimatorConfig | None' = None):
    """Raises InvalidInputError if ``DynamicsEstimator.declare_payload`` would refuse it."""
    config = EstimatorConfig() if config is None else config
    probe = _PROBE.get(config)
    if probe is None:
        probe = _PROBE[config] = DynamicsEstimator(config)
    probe.reset()
    probe.declare_payload(mass, com, inertia)


_PROBE = {}


class EvaluationSchedule:
    """Which joint states the parameter level evaluates (module docstring)."""

    def __init__(self, period_ns: int, lockstep: bool):
        self.period_ns = int(period_ns)
        self.lockstep = bool(lockstep)
        self.last_evaluated_ns = None

    def on_state(self, stamp_ns: int) -> str:
        """Lockstep: 'evaluate', 'resend' (a stamp evaluated before) or 'skip'."""
        if not self.lockstep or stamp_ns % self.period_ns:
            return 'skip'
        return self.on_evaluation_due(stamp_ns)

    def on_evaluation_due(self, stamp_ns: int) -> str:
        """A joint state is due for evaluation (lockstep grid, or the realtime timer):
        'evaluate', or 'resend' / 'skip' for a stamp evaluated before (lockstep re-sends)."""
        if stamp_ns == self.last_evaluated_ns:
            return 'resend' if self.lockstep else 'skip'
        self.last_evaluated_ns = stamp_ns
        return 'evaluate'


# -- the model the level evaluates ------------------------------------------------------------

ESTIMATE_LAYOUT = (('theta', N_PARAMETERS), ('std', N_PARAMETERS), ('frozen', N_PARAMETERS),
                   ('updates', 1), ('adaptation', 1), ('declared', 1))
"""/osc/estimate after its stamp: theta and std in the order of
``puma_osc.core.estimator.PARAMETER_NAMES`` (units there), frozen (1 = held: not excited),
updates so far, adaptation (1 = the model uses the estimate), declared (1 = a payload was
declared since the last reset)."""


class ModelLevel:
    """The model of the parameter level, fixed or learnt (module docstring).

    ``feed(t_ns, q, qdot, tau)`` per joint state (a no-op with adaptation off);
    ``evaluate(q, qdot)`` -> OpSpaceDynamics of the model now; ``estimate()``,
    ``declare_payload(mass, com, inertia)``, ``reset()``.
    """

    def __init__(self, cfg: ParameterConfig):
        self.adaptation = bool(cfg.adaptation)
        self.osm = OperationalSpaceModel(pm.build_model(cfg.estimate), cfg.coords,
                                         cond_max=cfg.cond_max)
        self.estimator = DynamicsEstimator(cfg.estimator)
        self.writer = ModelWriter(cfg.estimator.prior.gravity)
        self.declared = False
        self._dirty = False  # the evaluation model differs from the estimator's parameters
        self.written_theta = self.estimator.theta0
        self.refused_writes = 0  # estimates Pinocchio refused (the previous model was kept)
        self.last_refusal = ''
        if cfg.payload is not None:
            self.declare_payload(*cfg.payload)

    @property
    def learns(self) -> bool:
        """The evaluation model follows the estimator (adaptation on, or a payload declared)."""
        return self.adaptation or self.declared

    def feed(self, t_ns: int, q, qdot, tau) -> bool:
        """One joint state to the estimator (True: the estimate moved)."""
        if not self.adaptation:
            return False
        updated = self.estimator.update(q, qdot, tau, t_ns)
        self._dirty |= updated
        return updated

    def declare_payload(self, mass, com, inertia=None):
        """A known payload (``DynamicsEstimator.declare_payload``; InvalidInputError and
        nothing changed if refused)."""
        self.estimator.declare_payload(mass, com, inertia)
        self.declared = True
        self._dirty = True

    def reset(self):
        """Forget everything learnt and declared: the prior model again."""
        self.estimator.reset()
        self.declared = False
        self._dirty = True

    def estimate(self) -> Estimate:
        return self.estimator.estimate()

    def evaluate(self, q, qdot=None):
        """The operational-space model at q (eqs. 1-6) of the model now; with adaptation on
        and ``qdot`` given, p includes J^-T tau_f-hat(qdot) (module docstring)."""
        if self._dirty:
            theta = self.estimator.project(self.estimator.state.theta) if self.learns \
                else self.estimator.theta0
            try:
                self.writer.write(theta, self.osm.model, self.osm.model_no_gravity)
                self.written_theta = theta
            except (RuntimeError, ValueError) as err:  # Pinocchio refused an inertia: keep
                self.refused_writes += 1                # the model written last
                self.last_refusal = str(err)
            self._dirty = False
        dyn = self.osm.evaluate(q)
        if not (self.adaptation and qdot is not None):
            return dyn
        tau_f = self.estimator.friction(qdot, self.written_theta)
        p = dyn.p + np.linalg.solve(dyn.J.T, tau_f.take(self.osm.active))
        return dyn._replace(p=p)

    def estimate_fields(self) -> dict:
        """The /osc/estimate fields after the stamp (``ESTIMATE_LAYOUT``)."""
        e = self.estimate()
        return {'theta': e.theta, 'std': e.std, 'frozen': e.frozen.astype(float),
                'updates': [float(e.updates)], 'adaptation': [float(self.adaptation)],
                'declared': [float(self.declared)]}


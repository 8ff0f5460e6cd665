"""The parameter-evaluation level (the paper's 50 Hz level): its parameters and its schedule.

``PARAMETER_NODE_PARAMETERS`` is the parameter node's table (config/parameter.yaml documents
it); ``make_parameter_config`` checks it. ``EvaluationSchedule`` says which joint states to
evaluate: in ``realtime`` the node's wall timer takes the newest one; in ``lockstep`` every
joint state whose stamp is a multiple of the period, once per stamp, and a stamp seen again
(the sim re-publishes while it waits) is answered again with the same evaluation.
"""

from dataclasses import dataclass

from puma_osc.core import model as pm
from puma_osc.core.opspace import COORDS, DEFAULT_COND_MAX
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
)


@dataclass(frozen=True)
class ParameterConfig:
    """The parameter node's checked parameters."""

    rate_hz: float
    period_ns: int
    clock_mode: str
    coords: str
    estimate: pm.ModelOptions
    cond_max: float


def make_parameter_config(values: dict) -> ParameterConfig:
    """Check ``values`` (every name of the table); raises ConfigError."""
    v = check_values(PARAMETER_NODE_PARAMETERS, values)
    return ParameterConfig(
        rate_hz=v['rate_hz'], period_ns=int(round(1e9 / v['rate_hz'])),
        clock_mode=v['clock_mode'], coords=v['coords'],
        estimate=pm.ModelOptions(mass_scale=v['estimate_mass_scale'],
                                 payload_mass=v['estimate_payload_mass'],
                                 rotor_inertia=v['estimate_rotor_inertia']),
        cond_max=v['cond_max'])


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

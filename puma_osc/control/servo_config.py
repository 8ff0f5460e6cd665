"""The servo's parameters: one table (``SERVO_PARAMETERS``) and the frozen ``ServoConfig``.

config/servo.yaml documents every entry with its default (test_node_params.py checks it). The
Table 1 values are in SI with the paper's value and unit beside them in the descriptions
(1 in = 0.0254 m, see ``puma_osc.control.gains``). ``live=True`` parameters take effect at the
next tick when changed with ``ros2 param set`` (the gains, the singularity thresholds, the
time-outs); the others are read-only, so a change is refused instead of ignored.
"""

from dataclasses import dataclass

import numpy as np

from puma_osc.control import delay as delay_guard
from puma_osc.control import gains as G
from puma_osc.control import integral as integral_term
from puma_osc.control import obstacles as avoidance
from puma_osc.control.effort_command import DEFAULT_JOINTS
from puma_osc.control.overspeed import SpeedLimits
from puma_osc.control.rule import RuleConfig
from puma_osc.core import robot
from puma_osc.core.authority import check_node_name
from puma_osc.core.errors import ConfigError
from puma_osc.core.opspace import COORDS
from puma_osc.core.params import Param, check_values

CONTROLLERS = ('sliding', 'sliding_sgn', 'pd', 'velocity_pd')
CLOCK_MODES = ('realtime', 'lockstep')
REALTIME_TRIGGERS = ('joint_state', 'timer')

DERIVED = -1.0
"""The value of a ``*_orientation`` gain that asks for it to be derived from the position gain
and L = V_max / omega_max (``gains.orientation_gain``), anew at every (live) change of either;
any value >= 0 is taken as given."""


def _orientation(name: str, unit: str, paper: str, table1_position: float) -> Param:
    """The orientation twin of a position gain. Its default is the Table 1 constant through
    the principle, ``orientation_gain(table1_position, V_MAX, OMEGA_MAX)``: the number the
    YAML gives (to the last bit), not a derivation from the YAML's position value, which
    prints the constant in decimal and may differ from it in the last bit."""
    default = G.orientation_gain(table1_position, G.V_MAX, G.OMEGA_MAX)
    return Param(f'{name}_orientation', default, f'{paper} on the orientation axes [{unit}] '
                 f'(the Table 1 position value / L, L = V_max / omega_max); -1: derived from '
                 f'{name}_position, v_max and omega_max', lo=DERIVED, live=True)


SERVO_PARAMETERS = (
    Param('rate_hz', 100.0, 'servo rate [Hz] (paper: 100 Hz)', lo=1.0, hi=2000.0),
    Param('controller', 'sliding', 'control law: sliding (eqs. 15-35), sliding_sgn (eq. 20), '
          'pd (eq. 13), velocity_pd (eqs. 14-16)', kind='str', choices=CONTROLLERS),
    Param('coords', 'planar', 'operational coordinates (must match the parameter node)',
          kind='str', choices=COORDS),
    Param('clock_mode', 'realtime', 'realtime: ticks on the joint-state stamps or a wall '
          'timer; lockstep: one tick per joint state', kind='str', choices=CLOCK_MODES),
    Param('realtime_trigger', 'joint_state', 'realtime: joint_state = tick on the first joint '
          'state at or after each period boundary of the stamps (least latency; a wall timer '
          'only watches for silence); timer = tick on a wall timer with the latest joint '
          'state', kind='str', choices=REALTIME_TRIGGERS),
    Param('parameter_rate_hz', 50.0, 'rate of the parameter level [Hz] (lockstep schedule)',
          lo=0.1, hi=1000.0),
    Param('dynamics_timeout_s', 0.06, 'hold when the dynamics are older than this [s] '
          '(3 parameter periods at 50 Hz)', lo=0.0, hi=10.0, live=True),
    Param('state_timeout_s', 0.05, 'hold when no joint state came for this long [s] '
          '(wall clock)', lo=0.0, hi=10.0, live=True),
    Param('lockstep_dynamics_wait_s', 0.5, 'lockstep: longest wait for the dynamics of a '
          'tick [s] (wall)', lo=0.0, hi=60.0, live=True),
    Param('cond_slow', 60.0, 'cond(J) above which the speed limits shrink linearly [-]',
          lo=1.0, live=True),
    Param('cond_hold', 150.0, 'cond(J) at which the servo holds [-]', lo=1.0, live=True),
    Param('goal_path_samples', 12, "points of a goal's straight path checked by inverse "
          'kinematics (joint limits, singularities) [-]', kind='int', lo=1, hi=1000,
          live=True),
    Param('lockstep_state_timeout_s', 2.0, 'lockstep: say so when no joint state came for this '
          'long [s] (wall; the sim re-publishes every 0.1 s while it waits)', lo=0.1,
          hi=3600.0, live=True),
    Param('lockstep_start_on_goal', False, 'lockstep: answer no tick before the first goal, so '
          'the motion starts at t = 0 whatever the wall time it arrives at (bringup sets it; '
          'makes a whole run a function of its inputs) [bool]', kind='bool'),
    Param('dynamics_source', '/parameter', 'command authority: fully qualified name of the '
          'node whose /osc/dynamics the servo uses [-]; while any other publisher (or a second '
          'one of that name) is on /osc/dynamics every evaluation is refused and the servo '
          'holds', kind='str'),
    # --- Table 1 (sliding law) ---
    Param('lam', G.TABLE1_LAMBDA, 'lambda = k_p / k_v [1/s], bandwidth (Table 1: 35)', lo=0.0,
          live=True),
    Param('v_max', G.V_MAX, 'V_max [m/s] (Table 1: 15 in/s = 0.381 m/s)', lo=0.0, live=True),
    Param('omega_max', G.OMEGA_MAX, 'speed limit of the orientation block [rad/s] (not in the '
          'paper)', lo=0.0, live=True),
    Param('alpha_0_position', G.ALPHA_0, 'alpha_0 of eq. (23) on the position axes [m/s^2] '
          '(Table 1: 100 in/s^2)', live=True),
    _orientation('alpha_0', 'rad/s^2', 'alpha_0 of eq. (23)', G.ALPHA_0),
    Param('alpha_1_position', G.ALPHA_1, 'alpha_1 of eq. (23) on the position axes [1/m] '
          '(Table 1: 2.0 /in; used 0.2 /in)', live=True),
    _orientation('alpha_1', 'rad/m^2', 'alpha_1 of eq. (23)', G.ALPHA_1),
    Param('beta_0', G.TABLE1_BETA_0, 'beta_0, gain margin [-] (Table 1: 1.2)', lo=1.0,
          live=True),
    Param('g_0', G.TABLE1_G_0, 'g_0, gain estimate [-] (Table 1: 1.0)', lo=0.0, live=True),
    Param('eta_position', G.ETA, 'eta of eq. (21) on the position axes [m/s^2] (not in '
          'Table 1)', live=True),
    _orientation('eta', 'rad/s^2', 'eta of eq. (21)', G.ETA),
    Param('omega_c', G.TABLE1_OMEGA_C, 'omega_c, the -3 dB cutoff of the second-order filter '
          'that smooths the velocity-saturation switch [rad/s] (Table 1: 20; natural frequency '
          '1.554 omega_c at zeta_c = 1; unused with the default filter_on: none)', lo=0.0,
          live=True),
    Param('zeta_c', G.ZETA_C, 'damping ratio of the switch filter [-] (not in the paper; '
          'ours: critical)', lo=0.0, live=True),
    Param('filter_on', G.FILTER_ON_DEFAULT, "what the switch filter smooths: 'none' (the "
          "default: the C^1 speed profile needs no filter), 'sigma' (sigma = nudot / nu^2), "
          "'nu_dot' (nudot itself) [-]", kind='str', choices=G.FILTER_ON, live=True),
    Param('switch_band', G.SWITCH_BAND, 'half-width of the C^1 blend of the speed profile '
          "around the switch, in units of lambda |x~| / V_max [-] (0: the paper's "
          'nu = min(1, V_max / (lambda |x~|)))', lo=0.0, hi=0.95, live=True),
    Param('k_L_position', G.K_L, 'k_L of eq. (34) on the position axes [m/s^2] (Table 1: '
          '300 in/s^2)', live=True),
    _orientation('k_L', 'rad/s^2', 'k_L of eq. (34)', G.K_L),
    Param('alpha_L_position', G.ALPHA_L, 'alpha_L of eq. (34) on the position axes [m/s] '
          '(Table 1: 2.9 in/s)', live=True),
    _orientation('alpha_L', 'rad/s', 'alpha_L of eq. (34)', G.ALPHA_L),
    # --- PD baselines ---
    Param('kv', 35.0, 'k_v of eqs. (13), (14) [1/s] (equal bandwidth: lambda)', lo=0.0,
          live=True),
    Param('kp', 1225.0, 'k_p of eq. (13) [1/s^2] (lambda k_v)', lo=0.0, live=True),
    # --- obstacle avoidance (puma_osc.control.obstacles; Khatib, IJRR 1986) ---
    Param('obstacle_avoidance', True, 'apply the potential field of the obstacles received on '
          '/osc/obstacles (false: receive and report them, never act on them) [bool]',
          kind='bool'),
    Param('obstacle_eta', 8e-4, 'eta of the FIRAS potential U = eta/2 (1/rho - 1/rho_0)^2 per '
          'unit mass [m^4/s^2]', lo=0.0, live=True),
    Param('obstacle_rho_0', 0.05, 'rho_0, the influence distance of the potential (no force '
          'beyond it; goals closer to an obstacle are refused) [m]', lo=1e-3, hi=2.0,
          live=True),
    Param('obstacle_rho_stop', 0.02, 'distance at which the approach-speed limit reaches 0 '
          '(below rho_0) [m]', lo=0.0, hi=2.0, live=True),
    Param('obstacle_accel_max', 20.0, 'cap of the acceleration a = eta (1/rho - 1/rho_0) / '
          'rho^2 of the potential (and its value in contact) [m/s^2]', lo=0.0, live=True),
    Param('obstacle_mass_max', 10.0, 'cap of the size of a point force |Lambda_p a n| / a, '
          'Lambda_p = (J_p M^-1 J_p^T)^+ the point inertia [kg]', lo=0.0, live=True),
    Param('obstacle_scaling', 'inertia', 'force on a point subject to the potential: inertia '
          '= Lambda_p a n, its inertia times the acceleration of the potential (Khatib); unit '
          '= a n times 1 kg (F = -grad U)', kind='str', choices=avoidance.SCALINGS,
          live=True),
    Param('obstacle_points', ','.join(avoidance.DEFAULT_POINTS), 'the capsules subject to the '
          f'potential, comma separated, of {", ".join(avoidance.CAPSULES)} (the collision '
          'cylinders of the arm; tool ends at the task point)', kind='str'),
    Param('obstacle_approach_speed', 0.381, 'reference approach speed of the limit v_lim = '
          'f(rho) max(c, this) [m/s] (V_max)', lo=0.0, live=True),
    Param('obstacle_scale_min', 0.4, 'floor of the approach-speed scale of V_max [-]',
          lo=1e-3, hi=1.0, live=True),
    Param('stall_speed', 0.005, 'a stall is reported when the task point is slower than this '
          '(with stall_distance, stall_time_s) [m/s]', lo=1e-6, live=True),
    Param('stall_distance', 0.01, 'a stall needs the task point farther than this from the '
          'goal; it is cleared once it came this much closer than where it stalled [m]',
          lo=1e-6, live=True),
    Param('stall_time_s', 0.3, 'a stall needs the slow spell to last this long, with an '
          'obstacle within rho_0 [s]', lo=1e-3, live=True),
    Param('stall_response', 'hold', 'what a stall does: hold = stay where the field balances '
          'the law, keep the goal; escape = a bounded tangential acceleration, once per goal',
          kind='str', choices=avoidance.STALL_RESPONSES, live=True),
    Param('escape_accel', 2.0, 'magnitude of the tangential escape acceleration [m/s^2]',
          lo=0.0, live=True),
    Param('escape_time_s', 3.0, 'longest escape; then hold [s]', lo=1e-3, live=True),
    Param('obstacle_damping', 40.0, 'k_d of the approach damper: a point within rho_0 gets '
          'k_d (1 - f(rho)) max(0, -n . v) more acceleration away from the obstacle [1/s]',
          lo=0.0, live=True),
    # --- torque outputs (puma_osc.control.effort_command; docs/ros2-control.md) ---
    Param('publish_joint_torques', True, 'publish the torques on /joint_torques '
          '(sensor_msgs/JointState stamped with the joint state they answer: what the sim '
          'reads; lockstep needs it) [bool]', kind='bool'),
    Param('effort_command_topic', '', 'also publish the torques Gamma as std_msgs/'
          'Float64MultiArray on this topic, the command of a ros2_control effort_controllers/'
          "JointGroupEffortController (e.g. '/effort_controller/commands'); '' = off [-]",
          kind='str'),
    Param('effort_command_joints', DEFAULT_JOINTS, "the controller's joints parameter in its "
          'order, comma separated, a permutation of the six joints: data[i] is the torque of '
          'the i-th [N m] [-]', kind='str'),
    # --- integral of s (puma_osc.control.integral; sliding laws only; 0: off) ---
    Param('integral_gain', 0.0, 'k_I of u_I = -k_I int s dt, s integrated inside the boundary '
          'layer only [1/s^2] (0: no integral term; the paper has none)', lo=0.0, hi=1e4),
    Param('integral_limit', 2.0, 'clamp of |u_I| on the position axes [m/s^2] (orientation: '
          'times omega_max / V_max)', lo=0.0, hi=100.0),
    # the delay the law tolerates (puma_osc.control.delay; docs/servo-level.md, Delay)
    Param('delay_guard', True, 'measure the loop delay and keep the law within what it '
          'tolerates (scale the bandwidth down, then hold: delay) [bool]; off: the law runs '
          'at its gains whatever the delay', kind='bool', live=True),
    Param('delay_margin', 2.0, 'the loop delay allowed at full bandwidth is the one the law '
          'tolerates (its delay margin) divided by this [-]; above it the bandwidth is scaled '
          'down', lo=1.0, hi=100.0, live=True),
    Param('delay_min_scale', 0.25, 'the smallest bandwidth scale the servo runs at; a delay '
          'that would need less holds (hold: delay) [-]', lo=0.01, hi=1.0, live=True),
    Param('delay_window_s', 0.5, 'the measured delay is the largest joint-state age of the '
          'ticks within this span of stamps [s]', lo=0.001, hi=60.0, live=True),
    # the over-speed monitor (puma_osc.control.overspeed)
    Param('overspeed_monitor', True, 'hold (over-speed) while the tool is faster than '
          'overspeed_factor V_max or a joint faster than its limit [bool]', kind='bool',
          live=True),
    Param('overspeed_factor', 1.2, 'the over-speed limit of the tool, in units of v_max [-]',
          lo=1.001, hi=100.0, live=True),
)



def layout_of(coords: str) -> G.AxisLayout:
    """The position / orientation split of x in ``coords`` (as OperationalSpaceModel has it):
    planar (X, Z | theta), spatial (X, Y, Z | a, b, c)."""
    if coords == 'planar':
        return G.axis_layout(3, (0, 1), (2,))
    if coords == 'spatial':
        return G.axis_layout(6, (0, 1, 2), (3, 4, 5))
    raise ConfigError(f'coords: expected one of {COORDS}, got {coords!r}')


@dataclass(frozen=True)
class ServoConfig:
    """The servo's checked parameters; ``gains`` is the dataclass of the chosen law."""

    rate_hz: float
    period_ns: int
    controller: str
    coords: str
    clock_mode: str
    realtime_trigger: str
    parameter_rate_hz: float
    parameter_period_ns: int
    dynamics_timeout_s: float
    state_timeout_s: float
    lockstep_dynamics_wait_s: float
    cond_slow: float
    cond_hold: float
    goal_path_samples: int
    lockstep_state_timeout_s: float
    lockstep_start_on_goal: bool
    gains: object
    avoidance: 'avoidance.AvoidanceGains | None'
    values: dict  # every checked value by name (for a live change: changed copy -> new config)
    integral: 'integral_term.IntegralGains | None' = None  # None: no integral of s

    @property
    def lockstep(self) -> bool:
        return self.clock_mode == 'lockstep'

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def dynamics_timeout_ns(self) -> int:
        return int(round(self.dynamics_timeout_s * 1e9))


def make_gains(v: dict, layout: G.AxisLayout):
    """The gains dataclass of ``v['controller']`` from the checked values ``v``."""
    m = layout.m
    pos = layout.position_mask

    def pair(name):
        position, orientation = v[f'{name}_position'], v[f'{name}_orientation']
        if orientation == DERIVED:
            orientation = G.orientation_gain(position, v['v_max'], v['omega_max'])
        return np.where(pos, position, orientation)

    controller = v['controller']
    if controller in ('sliding', 'sliding_sgn'):
        return G.SlidingGains(
            lam=np.full(m, v['lam']), v_max=v['v_max'], omega_max=v['omega_max'],
            alpha_0=pair('alpha_0'), alpha_1=pair('alpha_1'), beta_0=v['beta_0'],
            g_0=v['g_0'], eta=pair('eta'), omega_c=v['omega_c'], zeta_c=v['zeta_c'],
            k_L=pair('k_L'), alpha_L=pair('alpha_L'),
            switching='sgn' if controller == 'sliding_sgn' else 'boundary_layer',
            filter_on=v['filter_on'], switch_band=v['switch_band'])
    if controller == 'pd':
        return G.PDGains(kp=np.full(m, v['kp']), kv=np.full(m, v['kv']))
    return G.VelocityPDGains(kv=np.full(m, v['kv']), lam=np.full(m, v['lam']),
                             v_max=v['v_max'], omega_max=v['omega_max'])


def make_servo_config(values: dict) -> ServoConfig:
    """Check ``values`` (every name of SERVO_PARAMETERS) and build the configuration.

    Raises:
        ConfigError: a value out of its bounds or choices, cond_hold <= cond_slow, a rate
            whose period is not a whole number of nanoseconds, or gains the law refuses.
    """
    v = check_values(SERVO_PARAMETERS, values)
    try:
        check_node_name('dynamics_source', v['dynamics_source'])
    except ValueError as err:
        raise ConfigError(str(err)) from None
    if v['cond_hold'] <= v['cond_slow']:
        raise ConfigError(f'cond_hold ({v["cond_hold"]:g}) must be larger than cond_slow '
                          f'({v["cond_slow"]:g})')
    return ServoConfig(
        rate_hz=v['rate_hz'], period_ns=int(round(1e9 / v['rate_hz'])),
        controller=v['controller'], coords=v['coords'], clock_mode=v['clock_mode'],
        realtime_trigger=v['realtime_trigger'], parameter_rate_hz=v['parameter_rate_hz'],
        parameter_period_ns=int(round(1e9 / v['parameter_rate_hz'])),
        dynamics_timeout_s=v['dynamics_timeout_s'], state_timeout_s=v['state_timeout_s'],
        lockstep_dynamics_wait_s=v['lockstep_dynamics_wait_s'], cond_slow=v['cond_slow'],
        cond_hold=v['cond_hold'], goal_path_samples=v['goal_path_samples'],
        lockstep_state_timeout_s=v['lockstep_state_timeout_s'],
        lockstep_start_on_goal=v['lockstep_start_on_goal'],
        gains=make_gains(v, layout_of(v['coords'])),
        avoidance=make_avoidance_gains(v),
        values=v, integral=make_integral_gains(v, layout_of(v['coords'])))


def make_integral_gains(v: dict, layout: G.AxisLayout) -> 'integral_term.IntegralGains | None':
    """The integral of s of the checked values (None: integral_gain 0, or not a sliding law)."""
    if v['integral_gain'] <= 0.0 or v['controller'] not in ('sliding', 'sliding_sgn'):
        return None
    rot = v['omega_max'] / v['v_max']
    limit = np.where(layout.position_mask, v['integral_limit'], v['integral_limit'] * rot)
    return integral_term.IntegralGains(gain=v['integral_gain'], limit=limit)


def make_avoidance_gains(v: dict) -> 'avoidance.AvoidanceGains | None':
    """The AvoidanceGains of the checked values (None with obstacle_avoidance false)."""
    if not v['obstacle_avoidance']:
        return None
    return avoidance.AvoidanceGains(
        eta=v['obstacle_eta'], rho_0=v['obstacle_rho_0'], rho_stop=v['obstacle_rho_stop'],
        accel_max=v['obstacle_accel_max'], mass_max=v['obstacle_mass_max'],
        scaling=v['obstacle_scaling'], points=avoidance.parse_points(v['obstacle_points']),
        approach_speed=v['obstacle_approach_speed'], scale_min=v['obstacle_scale_min'],
        stall_speed=v['stall_speed'], stall_distance=v['stall_distance'],
        stall_time_s=v['stall_time_s'], stall_response=v['stall_response'],
        escape_accel=v['escape_accel'], escape_time_s=v['escape_time_s'],
        damping=v['obstacle_damping'])


def rule_config(cfg: ServoConfig) -> RuleConfig:
    """What ``ServoRule`` takes of a ServoConfig."""
    v = cfg.values
    speed = (SpeedLimits(v_max=v['v_max'], factor=v['overspeed_factor'],
                         qdot_max=robot.QDOT_MAX) if v['overspeed_monitor'] else None)
    return RuleConfig(controller=cfg.controller, gains=cfg.gains, dt=1.0 / cfg.rate_hz,
                      period_ns=cfg.period_ns, dynamics_timeout_ns=cfg.dynamics_timeout_ns,
                      cond_slow=cfg.cond_slow, cond_hold=cfg.cond_hold,
                      avoidance=cfg.avoidance, integral=cfg.integral,
                      delay=delay_guard.DelayLimits(v['delay_margin'], v['delay_min_scale'],
                                                    v['delay_window_s'])
                      if v['delay_guard'] else None,
                      speed=speed)

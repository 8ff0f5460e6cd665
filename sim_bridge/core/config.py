"""The sim's parameters: one table (``SIM_PARAMETERS``) and the frozen ``SimConfig``.

config/sim.yaml documents every entry with its default (test_sim_node.py checks it). Every
parameter is read-only (the plant, the clocks and the protocol are built once at start, so a
change at run time is refused instead of silently ignored) except the payload attached during
the run, ``payload_attached_mass`` and ``payload_attached_com``: live, checked by
``check_attached_payload`` before a change is accepted (a refused change changes nothing).
``sim --help`` prints the table with its ``SYMBOLS`` (``puma_osc.core.params.help_text``).

``held_joints`` has no default (``None``): rclpy cannot declare an empty integer list, so it
is declared by type, and unset (or ``[]``) means no joint is held.
"""

from dataclasses import dataclass
import math

import numpy as np

from puma_osc.core import robot
from puma_osc.core.authority import check_node_name
from puma_osc.core.errors import ConfigError
from puma_osc.core.params import Param, check_values
from puma_osc.core.stamps import NS_PER_S as NS
from sim_bridge.core.plant import PlantOptions

CLOCK_MODES = ('realtime', 'lockstep')
GATE_CHECK_PERIOD_S = 0.005
"""[s] wall, how often a closed start gate looks at the graph."""

_POSE_DEG = [float(v) for v in np.degrees(robot.Q_PAPER_START).round(9)]
PAYLOAD_COM_MAX_M = 1.0
"""[m] the farthest centre of mass of a payload attached during the run from the tool frame."""

SIM_PARAMETERS = (
    Param('clock_mode', 'realtime', "clock mode: 'realtime' (wall-clock paced) or 'lockstep' "
          '(waits for the command answering each control tick, publishes /clock)', kind='str',
          choices=CLOCK_MODES),
    Param('gui', False, 'open the PyBullet GUI instead of the headless DIRECT server [bool]',
          kind='bool'),
    Param('physics_rate_hz', 1000.0, 'physics rate 1/dt [Hz]', lo=1e-9),
    Param('publish_rate_hz', 1000.0, 'realtime: /joint_states rate [Hz]; physics_rate_hz must '
          'be an integer multiple of it', lo=1e-9),
    Param('control_period_s', 0.01, 'lockstep: control period between ticks, t_k = k * period '
          '[s]; an integer number of physics steps', lo=1e-9),
    Param('lockstep_republish_s', 0.1, 'lockstep: re-publish the waiting tick every this many '
          'wall seconds [s]', lo=1e-9),
    Param('lockstep_timeout_s', 1.0, 'lockstep: advance with the held command when no answer '
          'came for this many wall seconds (once a controller has answered) [s]', lo=1e-9),
    Param('command_timeout_s', 0.05, 'watchdog: brakes on when no valid command came for this '
          'long [s] (wall time in realtime, sim time in lockstep)', lo=1e-9),
    Param('command_max_age_s', 0.05, 'brakes on when the command in force answers a joint '
          'state older than this (its stamp to the physics step applying it), and a command '
          'already older on arrival is refused [s]: bounds the loop delay, not only the '
          'silence (the watchdog); sim time in lockstep, the ROS clock in real time',
          lo=1e-9),
    Param('inject_state_delay_s', 0.0, 'lockstep: publish at each tick the joint state of '
          'this long before, stamped with its own sample time, so that the controllers act on '
          'old states deterministically [s]; whole control periods (the samples stay on the '
          'tick grid the servo and the parameter level answer); 0 = none', lo=0.0, hi=1.0),
    Param('inject_command_delay_s', 0.0, 'lockstep: apply each command this long after the '
          'tick it answers [s]; whole physics steps; 0 = none', lo=0.0, hi=1.0),
    Param('rotor_inertia', True, 'reflected rotor inertia A = Jm G^2 of [C94] in the plant '
          '[bool]', kind='bool'),
    Param('friction', False, '[C94] joint friction in the plant: viscous B G^2 and asymmetric '
          'Coulomb |G| Tc+- [bool]', kind='bool'),
    Param('friction_velocity_scale', 0.01, 'v_s of the smoothed Coulomb friction '
          'Tc tanh(qdot / v_s) [rad/s]'),
    Param('payload_mass', 0.0, 'point mass at the tool, unknown to the controllers [kg]'),
    Param('payload_com', [0.0, 0.0, 0.0], 'payload centre of mass in the tool frame [m]',
          kind='float_list', size=3),
    Param('held_joints', None, 'joints the brakes hold at all times, 1-based joint numbers '
          '[-] (the planar experiment holds [1, 4, 6]); empty or unset = none',
          kind='int_list', lo=1, hi=6),
    Param('initial_pose_deg', _POSE_DEG, 'initial and reset pose q_0 in DEGREES [deg] '
          '(default Q_PAPER_START)', kind='float_list', size=6),
    Param('brake_time_constant_s', 0.02, 'T_b: decay time of the position drift of a braked '
          'joint (its velocity is zeroed every step) [s]'),
    Param('max_catch_up_s', 0.02, 'realtime: when the loop is later than this, it drops the '
          'lag (an overrun) instead of catching up [s]; at least one physics step', lo=1e-9),
    Param('stats_rate_hz', 10.0, 'rate of /sim/stats (real-time factor, overruns, dropped '
          'time, largest lag, late steps, watchdog trips and the command counters, so a bag '
          'says what the sim did and when a stall hit the run) [Hz], wall clock', lo=1e-9),
    Param('report_period_s', 5.0, 'period of the status line (real-time factor, overruns, '
          'counters) in the log, wall time [s]', lo=1e-9),
    Param('reject_log_period_s', 1.0, 'at most one log line per rejection reason per this '
          'many seconds [s]', lo=1e-9),
    Param('start_subscribers', 0, 'start gate: hold the first /joint_states and /clock '
          'publication (and the realtime physics) until /joint_states has at least this many '
          'matched subscriptions [-]; 0 = publish at once', kind='int', lo=0),
    Param('commander', '/servo', 'command authority: fully qualified name of the node whose '
          '/joint_torques the sim obeys [-]; while any other publisher (or a second one of '
          'that name) is on /joint_torques every command is refused and the brakes are on',
          kind='str'),
    Param('effort_command_topic', '', "topic [-] of torque commands as "
          "std_msgs/Float64MultiArray, beside /joint_torques; '' = off (the ros2_control "
          "convention: '/<controller>/commands' of a JointGroupEffortController): data in N m, "
          'in the order of joints; no stamp, so in lockstep a command answers the waiting tick',
          kind='str'),
    Param('joints', list(robot.JOINT_NAMES), 'the joint order of the data of '
          'effort_command_topic [-] (each PUMA joint once; layout ignored)', kind='str_list'),
    Param('payload_attached_mass', 0.0, 'LIVE: payload attached during the run at the tool, on '
          'top of payload_mass, unknown to the controllers [kg]; > 0 attaches (or replaces), 0 '
          'releases', lo=0.0, live=True),
    Param('payload_attached_com', [0.0, 0.0, 0.0], 'LIVE: centre of mass of the attached '
          f'payload in the tool frame [m], at most {PAYLOAD_COM_MAX_M:g} m from its origin',
          kind='float_list', size=3, live=True),
    Param('position_noise_std', 0.0, 'std of the white Gaussian noise on the published joint '
          'positions [rad]; 0 = none', lo=0.0),
    Param('velocity_noise_std', 0.0, 'std of the white Gaussian noise on the published joint '
          'velocities [rad/s]; 0 = none', lo=0.0),
    Param('effort_noise_std', 0.0, 'std of the white Gaussian noise on the published joint '
          'efforts [N m]; 0 = none', lo=0.0),
    Param('noise_seed', 0, 'seed of the measurement noise generator [-] (same seed, same '
          'noise)', kind='int', lo=0),
)

SYMBOLS = {
    'physics_rate_hz': '1/dt', 'control_period_s': 't_k = k * period',
    'rotor_inertia': 'A = Jm G^2 [C94]', 'friction': 'B, Tc+- [C94]',
    'friction_velocity_scale': 'v_s', 'brake_time_constant_s': 'T_b',
    'initial_pose_deg': 'q_0',
    }
"""Paper (or plant model) symbols of the parameters that have one, for ``sim --help``."""
LIVE = tuple(p.name for p in SIM_PARAMETERS if p.live)


@dataclass(frozen=True)
class SimConfig:
    """The node's checked parameters (see ``SIM_PARAMETERS`` for units)."""

    clock_mode: str
    plant: PlantOptions
    publish_every: int  # physics steps per /joint_states sample (realtime)
    steps_per_tick: int  # physics steps per control period (lockstep)
    dt_ns: int
    period_ns: int
    lockstep_republish_s: float
    lockstep_timeout_s: float
    command_timeout_s: float
    max_catch_up_s: float
    report_period_s: float
    stats_rate_hz: float
    reject_log_period_s: float
    start_subscribers: int = 0
    commander: str = '/servo'
    effort_command_topic: str = ''
    joints: tuple = robot.JOINT_NAMES
    payload_attached: 'tuple | None' = None  # (mass [kg], com (3,) [m]) at start, or None
    command_max_age_ns: int = 50_000_000
    state_delay_steps: int = 0  # lockstep: injected delay of the joint states [physics steps]
    command_delay_steps: int = 0  # lockstep: injected delay of the commands [physics steps]

    @property
    def lockstep(self) -> bool:
        return self.clock_mode == 'lockstep'

    @property
    def command_timeout_ns(self) -> int:
        """The watchdog's time-out in sim time [ns] (lockstep)."""
        return round(self.command_timeout_s * NS)

    @property
    def lockstep_timer_s(self) -> float:
        """[s] wall, period of the lockstep timer: a quarter of the shorter of its two waits,
        in [2 ms, 50 ms]."""
        wait = min(self.lockstep_republish_s, self.lockstep_timeout_s)
        return min(max(wait / 4.0, 0.002), 0.05)


def _ratio(name: str, big: float, small: float) -> int:
    n = round(big / small)
    if n < 1 or abs(n * small - big) > 1e-9 * big:
        raise ConfigError(f'{name}: expected an integer multiple, got {big / small:g}')
    return int(n)


def make_sim_config(values: dict) -> SimConfig:
    """Check ``values`` (every name of SIM_PARAMETERS; ``held_joints`` may be None) and build
    the configuration; raises ConfigError saying what was wrong and what is expected."""
    v = check_values(SIM_PARAMETERS, {**values, 'held_joints': values.get('held_joints') or []})
    rate = v['physics_rate_hz']
    dt = 1.0 / rate
    dt_ns = round(dt * NS)
    if abs(dt_ns - dt * NS) > 1e-6:
        raise ConfigError(f'physics_rate_hz: 1/rate must be a whole number of ns, got {dt} s')
    publish_every = _ratio('physics_rate_hz / publish_rate_hz', rate, v['publish_rate_hz'])
    steps_per_tick = _ratio('control_period_s / physics step', v['control_period_s'], dt)
    held = v['held_joints']
    if len(set(held)) != len(held):
        raise ConfigError(f'held_joints: expected distinct joint numbers in 1..6, got {held}')
    plant = PlantOptions(
        dt=dt, rotor_inertia=v['rotor_inertia'], friction=v['friction'],
        friction_velocity_scale=v['friction_velocity_scale'],
        payload_mass=v['payload_mass'], payload_com=tuple(v['payload_com']),
        held_joints=tuple(j - 1 for j in held),
        q_initial=tuple(np.radians(v['initial_pose_deg'])),
        brake_time_constant_s=v['brake_time_constant_s'], gui=v['gui'],
        position_noise_std=v['position_noise_std'], velocity_noise_std=v['velocity_noise_std'],
        effort_noise_std=v['effort_noise_std'], noise_seed=v['noise_seed'])
    try:
        commander = check_node_name('commander', v['commander'])
    except ValueError as err:
        raise ConfigError(str(err)) from None
    if v['max_catch_up_s'] < dt:
        raise ConfigError(f'max_catch_up_s: expected at least one physics step ({dt} s)')
    joints = tuple(v['joints'])
    if sorted(joints) != sorted(robot.JOINT_NAMES):
        raise ConfigError(f'joints: expected the joints {list(robot.JOINT_NAMES)} once each '
                          f'(any order), got {list(joints)}')
    injected = [_steps(name, v[name], dt) for name in
                ('inject_state_delay_s', 'inject_command_delay_s')]
    max_age_ns = round(v['command_max_age_s'] * NS)
    if v['clock_mode'] == 'lockstep':
        if injected[0] % steps_per_tick:
            raise ConfigError(f'inject_state_delay_s: expected a whole number of control '
                              f'periods ({steps_per_tick * dt:g} s: a delayed sample keeps the '
                              f'stamp of its tick, on the grid the servo and the parameter '
                              f'level answer), got {v["inject_state_delay_s"]:g} s')
        held_ns = steps_per_tick * dt_ns + sum(injected) * dt_ns
        if max_age_ns <= held_ns:
            raise ConfigError(f'command_max_age_s: a lockstep command is held for a control '
                              f'period plus the injected delays ({held_ns / 1e6:g} ms); '
                              f'expected more than that, got {v["command_max_age_s"]:g} s')
    elif any(injected):
        raise ConfigError('inject_state_delay_s, inject_command_delay_s: lockstep only (real '
                          "time has the machine's own delays); expected 0 in realtime")
    topic = v['effort_command_topic']
    if topic and (not topic.startswith('/') or topic == '/joint_torques' or ' ' in topic):
        raise ConfigError(f"effort_command_topic: expected '' or an absolute topic name other "
                          f'than /joint_torques, got {topic!r}')
    return SimConfig(
        clock_mode=v['clock_mode'], plant=plant, publish_every=publish_every,
        steps_per_tick=steps_per_tick, dt_ns=dt_ns, period_ns=steps_per_tick * dt_ns,
        lockstep_republish_s=v['lockstep_republish_s'],
        lockstep_timeout_s=v['lockstep_timeout_s'], command_timeout_s=v['command_timeout_s'],
        max_catch_up_s=v['max_catch_up_s'], report_period_s=v['report_period_s'],
        stats_rate_hz=v['stats_rate_hz'], reject_log_period_s=v['reject_log_period_s'],
        start_subscribers=v['start_subscribers'], commander=commander,
        effort_command_topic=topic, joints=joints, payload_attached=check_attached_payload(v),
        command_max_age_ns=max_age_ns, state_delay_steps=injected[0],
        command_delay_steps=injected[1])


def _steps(name: str, seconds: float, dt: float) -> int:
    """``seconds`` as a whole number of physics steps of ``dt``; ConfigError otherwise."""
    n = round(seconds / dt)
    if abs(n * dt - seconds) > 1e-9:
        raise ConfigError(f'{name}: expected a whole number of physics steps ({dt:g} s), got '
                          f'{seconds:g} s')
    return int(n)


def check_attached_payload(values: dict) -> 'tuple | None':
    """(mass [kg], com (3,) [m]) of the payload attached during the run that ``values`` ask
    for (``payload_attached_mass``, ``payload_attached_com``), or None for none (mass 0);
    ConfigError for a negative or non-finite mass or a centre of mass that is not finite or
    farther than PAYLOAD_COM_MAX_M from the tool frame."""
    mass = values['payload_attached_mass']
    com = np.asarray(values['payload_attached_com'], dtype=float)
    if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not (
            math.isfinite(mass) and mass >= 0.0):
        raise ConfigError(f'payload_attached_mass: expected a finite mass >= 0 [kg], got '
                          f'{mass!r}')
    if com.shape != (3,) or not np.isfinite(com).all() or \
            np.linalg.norm(com) > PAYLOAD_COM_MAX_M:
        raise ConfigError(f'payload_attached_com: expected 3 finite coordinates within '
                          f'{PAYLOAD_COM_MAX_M:g} m of the tool frame [m], got '
                          f'{com.tolist()}')
    return (float(mass), tuple(com.tolist())) if mass > 0.0 else None


def payload_text(payload: 'tuple | None') -> str:
    """'2 kg at [0.0, 0.0, 0.1] m (tool frame)' or 'none'."""
    if payload is None:
        return 'none'
    return f'{payload[0]:g} kg at {list(payload[1])} m (tool frame)'


def _fmt(v, digits=3) -> str:
    return '[' + ', '.join(f'{x:.{digits}f}' for x in v) + ']'


def startup_line(c: SimConfig, armature) -> str:
    """The log line that says how the sim runs (``armature``: A = Jm G^2 [kg m^2])."""
    o = c.plant
    if c.lockstep:
        rates = (f'physics {1e9 / c.dt_ns:g} Hz, control period {c.period_ns / 1e6:g} ms '
                 f'(republish {c.lockstep_republish_s:g} s, timeout '
                 f'{c.lockstep_timeout_s:g} s wall)')
    else:
        rates = (f'physics {1e9 / c.dt_ns:g} Hz, joint states '
                 f'{1e9 / (c.dt_ns * c.publish_every):g} Hz')
    held = [j + 1 for j in o.held_joints] or 'none'
    payload = (f'{o.payload_mass:g} kg at {list(o.payload_com)} m (tool frame)'
               if o.payload_mass > 0 else 'none')
    friction = f'on (v_s {o.friction_velocity_scale:g} rad/s)' if o.friction else 'off'
    rotor = f'on, A = {_fmt(armature)} kg m^2' if o.rotor_inertia else 'off'
    return (f'sim: clock_mode {c.clock_mode}, {rates}, held joints {held}, payload {payload}, '
            f'friction {friction}, rotor inertia {rotor}, command_timeout_s '
            f'{c.command_timeout_s:g} s, initial pose {_fmt(np.degrees(o.q_initial), 1)} deg, '
            f'brakes on until the first valid command; attached payload '
            f'{payload_text(c.payload_attached)}, noise std q {o.position_noise_std:g} rad, '
            f'qdot {o.velocity_noise_std:g} rad/s, effort {o.effort_noise_std:g} N m (seed '
            f'{o.noise_seed}), effort_command_topic {c.effort_command_topic or "off"}')


def parameters_line(values: dict) -> str:
    """The effective parameters in one log line: ``sim parameters: name=value, ...``."""
    return 'sim parameters: ' + ', '.join(f'{p.name}={values.get(p.name)!r}'
                                          for p in SIM_PARAMETERS)

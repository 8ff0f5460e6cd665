"""The ``sim`` node: the PyBullet PUMA 560 (``sim_bridge.core.plant``) on ROS 2.

Topics and services (contracts in docs/design.md, QoS in ``puma_osc.ros.qos``):

* publishes ``/joint_states`` (sensor_msgs/JointState): position [rad], velocity [rad/s],
  effort = torque applied at the joint during the last physics step [N m] (clipped motor
  torque; brake torque on a braked joint); ``header.stamp`` = time of the sample.
* subscribes ``/joint_torques`` (sensor_msgs/JointState): ``name`` + ``effort`` [N m];
  ``header.stamp`` = stamp of the joint state the command answers. Held until the next valid
  one (zero-order hold), clipped to ``robot.TAU_MAX``.
* publishes ``/robot_description`` (std_msgs/String, transient local) once, and ``/clock``
  (rosgraph_msgs/Clock) in lockstep.
* service ``~/reset`` (std_srvs/Trigger): initial pose, at rest, brakes on every joint until
  the next valid command.
* subscribes ``/osc/obstacles`` (visualization_msgs/MarkerArray, ``puma_osc.core.obstacle_set``):
  each obstacle becomes a static collision body (``sim_bridge.core.obstacles``); a bad message
  is refused with a log line and the bodies stay. A marker stamped later than the sim time
  waits for it (lockstep: the tick whose time it is; realtime: the physics step).
* publishes ``/sim/clearance`` (std_msgs/Float64MultiArray, ``puma_osc.ros.osc_msgs``
  CLEARANCE_FIELDS) with every ``/joint_states`` sample while there is an obstacle: the smallest
  distance between the arm's collision shapes and each obstacle, from PyBullet's closest
  points (the ground truth of the obstacle metrics); a contact is logged.

Clock modes (parameter ``clock_mode``):

* ``realtime``: a dedicated thread steps the physics paced by the wall clock (sleep to the
  next deadline, catch up when late, drop time when more than ``max_catch_up_s`` late) and
  publishes every ``physics_rate_hz / publish_rate_hz`` steps, stamped with the ROS clock.
  The achieved real-time factor and the overruns are logged every ``report_period_s``.
* ``lockstep``: all in the executor thread. Tick k has sim time t_k = k * control_period_s.
  The node publishes ``/clock`` = t_k and the state of tick k, then waits for the
  ``/joint_torques`` with stamp t_k (older stamps: stale, ignored; newer: rejected), applies
  it for one control period and publishes tick k + 1. While waiting it re-publishes tick k
  every ``lockstep_republish_s`` wall seconds; once a controller has answered, a tick without
  an answer for ``lockstep_timeout_s`` wall seconds advances with the held command. Before
  the first answer it waits for ever (the arm is braked), so the stream does not depend on
  how long the controllers take to start.

Start gate: with ``start_subscribers`` N > 0 the node publishes nothing on ``/joint_states``
and ``/clock`` (and, in realtime, does not start its physics) until ``/joint_states`` has at
least N matched subscriptions, so that a recorder that is one of them holds the run from its
first tick. ``bringup`` sets N to its subscribers of ``/joint_states`` (parameter, servo,
record) plus a probe of its own that it makes only after the recorder said it had matched the
sim's publishers: the first tick is then sent when the sim and the recorder know each other in
both directions. N = 0 (the default) publishes at once.

Safety: the brakes hold every joint at start, after ``~/reset`` and when no valid command came
for ``command_timeout_s`` (wall time in realtime, sim time in lockstep); the next valid command
releases them. Invalid commands are rejected, counted and logged (throttled per reason).

Command authority (``puma_osc.ros.guard``): commands count only while the node named by
``commander`` (fully qualified, default ``/servo``) is the one publisher of ``/joint_torques``
that the graph reports. While any other publisher is on the topic (another name, or a second
node with the commander's name) the sim refuses every command and holds the brakes, logs each
intruder's name once, and takes commands again when the intruder has left (the next valid
command releases the brakes).
"""

from dataclasses import dataclass
import math
import threading
import time

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from puma_osc.core import robot
from puma_osc.core.authority import check_node_name
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.obstacle_set import ObstacleSet
from puma_osc.core.stamps import NS_PER_S as NS
from puma_osc.core.stamps import stamp_to_ns
from puma_osc.ros import qos
from puma_osc.ros.cdr import JointStateCodec, clock_message
from puma_osc.ros.guard import TopicGuard
from puma_osc.ros.markers import markers_from_msg
from puma_osc.ros.node import counted_publisher, run
from puma_osc.ros.osc_msgs import encode_clearance
from puma_osc.ros.records import encode_record, ns_to_stamp_fields
from sim_bridge.core.commands import (
    CommandRejected,
    RejectLog,
    check_stamp_order,
    torques_from_command,
)
from sim_bridge.core.obstacles import ObstacleBodies
from sim_bridge.core.plant import Plant, PlantOptions

# name -> (default, description). Every default is mirrored in config/sim.yaml.
PARAMETERS = {
    'clock_mode': ('realtime', "clock mode: 'realtime' (wall-clock paced) or 'lockstep' "
                         '(waits for the command answering each control tick, publishes /clock)'),
    'gui': (False, 'open the PyBullet GUI instead of the headless DIRECT server [bool]'),
    'physics_rate_hz': (1000.0, 'physics rate 1/dt [Hz]'),
    'publish_rate_hz': (1000.0, 'realtime: /joint_states rate [Hz]; physics_rate_hz must be '
                                'an integer multiple of it'),
    'control_period_s': (0.01, 'lockstep: control period between ticks, t_k = k * period [s]; '
                               'an integer number of physics steps'),
    'lockstep_republish_s': (0.1, 'lockstep: re-publish the waiting tick every this many '
                                  'wall seconds [s]'),
    'lockstep_timeout_s': (1.0, 'lockstep: advance with the held command when no answer came '
                                'for this many wall seconds (once a controller has answered) '
                                '[s]'),
    'command_timeout_s': (0.05, 'watchdog: brakes on when no valid command came for this long '
                              '[s] (wall time in realtime, sim time in lockstep)'),
    'rotor_inertia': (True, 'reflected rotor inertia A = Jm G^2 of [C94] in the plant [bool]'),
    'friction': (False, '[C94] joint friction in the plant: viscous B G^2 and asymmetric '
                        'Coulomb |G| Tc+- [bool]'),
    'friction_velocity_scale': (0.01, 'v_s of the smoothed Coulomb friction '
                                      'Tc tanh(qdot / v_s) [rad/s]'),
    'payload_mass': (0.0, 'point mass at the tool, unknown to the controllers [kg]'),
    'payload_com': ([0.0, 0.0, 0.0], 'payload centre of mass in the tool frame [m]'),
    'held_joints': (None, 'joints the brakes hold at all times, 1-based joint numbers '
                          '(the planar experiment holds [1, 4, 6]); empty or unset = none'),
    'initial_pose_deg': ([float(v) for v in np.degrees(robot.Q_PAPER_START).round(9)],
                         'initial and reset pose q_0 in DEGREES [deg] (default Q_PAPER_START)'),
    'brake_time_constant_s': (0.02, 'T_b: decay time of the position drift of a braked joint '
                                  '(its velocity is zeroed every step) [s]'),
    'max_catch_up_s': (0.02, 'realtime: when the loop is later than this, it drops the lag '
                             '(an overrun) instead of catching up [s]'),
    'stats_rate_hz': (10.0, 'rate of /sim/stats (overruns, dropped time, largest lag, late '
                            'steps and watchdog trips, so a bag says when a stall hit the '
                            'run) [Hz], wall clock'),
    'report_period_s': (5.0, 'period of the status line (real-time factor, overruns, '
                             'counters) in the log, wall time [s]'),
    'reject_log_period_s': (1.0, 'at most one log line per rejection reason per this many '
                                 'seconds [s]'),
    'start_subscribers': (0, 'start gate: hold the first /joint_states and /clock publication '
                             '(and the realtime physics) until /joint_states has at least this '
                             'many matched subscriptions [-]; 0 = publish at once'),
    'commander': ('/servo', 'command authority: fully qualified name of the node whose '
                            '/joint_torques the sim obeys [-]; while any other publisher (or a '
                            'second one of that name) is on /joint_torques every command is '
                            'refused and the brakes are on'),
}

GATE_CHECK_PERIOD_S = 0.005  # [s] wall, how often a closed start gate looks at the graph


@dataclass(frozen=True)
class SimConfig:
    """The node's validated parameters (see ``PARAMETERS`` for units)."""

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

    @property
    def lockstep(self) -> bool:
        return self.clock_mode == 'lockstep'


def _number(name: str, value) -> float:
    # Integers are welcome where a float is expected (YAML writes 2 for 2.0).
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{name}: expected a number, got {value!r}')
    return float(value)


def _positive(name: str, value) -> float:
    value = _number(name, value)
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f'{name}: expected a finite number > 0, got {value}')
    return value


def _flag(name: str, value) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f'{name}: expected true or false, got {value!r}')
    return value


def _numbers(name: str, value, size: int, unit: str) -> tuple:
    values = list(value) if isinstance(value, (list, tuple)) else [value]
    if len(values) != size:
        raise ConfigError(f'{name}: expected {size} numbers [{unit}], got {value!r}')
    return tuple(_number(name, v) for v in values)


def _ratio(name: str, big: float, small: float) -> int:
    n = round(big / small)
    if n < 1 or abs(n * small - big) > 1e-9 * big:
        raise ConfigError(f'{name}: expected an integer multiple, got {big / small:g}')
    return int(n)


def make_config(p: dict) -> SimConfig:
    """Validate the raw parameter values ``p`` (name -> value); raises ConfigError."""
    mode = p['clock_mode']
    if mode not in ('realtime', 'lockstep'):
        raise ConfigError(f"clock_mode: expected 'realtime' or 'lockstep', got {mode!r}")
    rate = _positive('physics_rate_hz', p['physics_rate_hz'])
    dt = 1.0 / rate
    dt_ns = round(dt * NS)
    if abs(dt_ns - dt * NS) > 1e-6:
        raise ConfigError(f'physics_rate_hz: 1/rate must be a whole number of ns, got {dt} s')
    publish_every = _ratio('physics_rate_hz / publish_rate_hz', rate,
                           _positive('publish_rate_hz', p['publish_rate_hz']))
    period = _positive('control_period_s', p['control_period_s'])
    steps_per_tick = _ratio('control_period_s / physics step', period, dt)
    held = [] if p['held_joints'] is None else list(p['held_joints'])
    if any(isinstance(j, bool) or not isinstance(j, int) or not 1 <= j <= 6 for j in held) \
            or len(set(held)) != len(held):
        raise ConfigError(f'held_joints: expected distinct joint numbers in 1..6, got {held}')
    pose = _numbers('initial_pose_deg', p['initial_pose_deg'], 6, 'deg')
    plant = PlantOptions(
        dt=dt, rotor_inertia=_flag('rotor_inertia', p['rotor_inertia']),
        friction=_flag('friction', p['friction']),
        friction_velocity_scale=_number('friction_velocity_scale', p['friction_velocity_scale']),
        payload_mass=_number('payload_mass', p['payload_mass']),
        payload_com=_numbers('payload_com', p['payload_com'], 3, 'm'),
        held_joints=tuple(j - 1 for j in held), q_initial=tuple(np.radians(pose)),
        brake_time_constant_s=_number('brake_time_constant_s', p['brake_time_constant_s']),
        gui=_flag('gui', p['gui']))
    gate = p['start_subscribers']
    if isinstance(gate, bool) or not isinstance(gate, int) or gate < 0:
        raise ConfigError(f'start_subscribers: expected an integer >= 0, got {gate!r}')
    try:
        commander = check_node_name('commander', p['commander'])
    except ValueError as err:
        raise ConfigError(str(err)) from None
    catch_up = _positive('max_catch_up_s', p['max_catch_up_s'])
    if catch_up < dt:
        raise ConfigError(f'max_catch_up_s: expected at least one physics step ({dt} s)')
    return SimConfig(
        clock_mode=mode, plant=plant, publish_every=publish_every, steps_per_tick=steps_per_tick,
        dt_ns=dt_ns, period_ns=steps_per_tick * dt_ns,
        lockstep_republish_s=_positive('lockstep_republish_s', p['lockstep_republish_s']),
        lockstep_timeout_s=_positive('lockstep_timeout_s', p['lockstep_timeout_s']),
        command_timeout_s=_positive('command_timeout_s', p['command_timeout_s']),
        max_catch_up_s=catch_up,
        report_period_s=_positive('report_period_s', p['report_period_s']),
        stats_rate_hz=_positive('stats_rate_hz', p['stats_rate_hz']),
        reject_log_period_s=_positive('reject_log_period_s', p['reject_log_period_s']),
        start_subscribers=gate, commander=commander)


def _fmt(v, digits=3) -> str:
    return '[' + ', '.join(f'{x:.{digits}f}' for x in v) + ']'


class SimNode(Node):
    """The simulated PUMA 560 on ROS 2 (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        self.cfg = make_config(self._declare_parameters())
        self.plant = Plant(self.cfg.plant)
        self._rejects = RejectLog(self.cfg.reject_log_period_s)
        self._lock = threading.Lock()
        self._brakes_on = True  # every joint braked (start, reset, watchdog)
        self._last_valid = None  # realtime: perf_counter [s]; lockstep: plant step
        self._accepted = 0
        self._stale = 0
        self._published = 0
        self._watchdog_trips = 0

        self._state_pub = counted_publisher(self, JointState, '/joint_states', qos.JOINT_STATES)
        self._description_pub = counted_publisher(self, String, '/robot_description',
                                                      qos.ROBOT_DESCRIPTION)
        with open(robot.urdf_path()) as f:
            self._description_pub.publish(String(data=f.read()))
        self._clock_pub = (counted_publisher(self, Clock, '/clock', qos.CLOCK)
                           if self.cfg.lockstep else None)
        self._codec = JointStateCodec(robot.JOINT_NAMES)
        self._authority = TopicGuard(self, '/joint_torques', self.cfg.commander,
                                     self._on_authority)
        self._authority.attach(self.create_subscription(
            JointState, '/joint_torques', self._on_command, qos.JOINT_TORQUES, raw=True,
            event_callbacks=self._authority.event_callbacks))
        self._obstacles = ObstacleSet()  # guarded by _lock (executor and physics threads)
        self._bodies = ObstacleBodies(self.plant.physics_client, self.plant.robot_body)
        self._bodies_version = self._obstacles.version
        self._in_contact = False
        self._clearance_pub = counted_publisher(self, Float64MultiArray, '/sim/clearance',
                                                qos.CLEARANCE)
        self.create_subscription(MarkerArray, '/osc/obstacles', self._on_obstacles,
                                 qos.OBSTACLES_READER)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._log_startup()

        self._report_wall = time.perf_counter()
        self._t0_wall = self._report_wall
        self._gate_opened = self.cfg.start_subscribers == 0
        if not self._gate_opened:
            self.get_logger().info(
                f'start gate: holding the first publication until /joint_states has '
                f'{self.cfg.start_subscribers} matched subscriptions')
        if self.cfg.lockstep:
            self._tick = 0
            self._started = False  # a controller has answered once
            self._timeouts = 0
            self._republished = 0
            self._report_tick = 0
            self._waiting_since = self._last_publish = time.monotonic()
            if self._gate_open():
                self._publish_tick()
            wait = min(self.cfg.lockstep_republish_s, self.cfg.lockstep_timeout_s)
            self.create_timer(min(max(wait / 4.0, 0.002), 0.05), self._on_lockstep_timer)
        else:
            self._inbox = None  # (tau, receipt perf_counter) from the executor thread
            self._last_stamp_ns = None
            self._min_stamp_ns = 0
            self._reset_request = None  # threading.Event while a reset is pending
            self._intruder_brake = False  # command authority: brakes on at the next step
            self._stop = threading.Event()
            self._steps = 0
            self._late = 0
            self._overruns = 0
            self._dropped = 0.0
            self._max_lag = 0.0
            self._window_lag = 0.0  # the largest lag since the last /sim/stats [s]
            self._report_steps = 0
            self._thread = threading.Thread(target=self._run_realtime, name='sim_physics',
                                            daemon=True)
        self.create_timer(self.cfg.report_period_s, self._report)
        self._stats_pub = counted_publisher(self, Float64MultiArray, '/sim/stats', qos.SIM_STATS)
        self.create_timer(1.0 / self.cfg.stats_rate_hz, self._publish_stats)

    # -- parameters -------------------------------------------------------------------------

    def _declare_parameters(self) -> dict:
        values = {}
        for name, (default, description) in PARAMETERS.items():
            try:
                if default is None:  # an integer list that may be empty: YAML [] leaves it unset
                    param = self.declare_parameter(
                        name, Parameter.Type.INTEGER_ARRAY,
                        ParameterDescriptor(description=description, read_only=True))
                else:  # dynamic typing: 2 for 2.0 is fine; make_config checks every type
                    param = self.declare_parameter(
                        name, default, ParameterDescriptor(description=description,
                                                           read_only=True, dynamic_typing=True))
            except Exception as err:  # noqa: B902 - rclpy's type errors, reported plainly
                raise ConfigError(f'{name}: {err}') from err
            values[name] = param.value
        return values

    def _log_startup(self):
        c, o = self.cfg, self.cfg.plant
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
        rotor = f'on, A = {_fmt(self.plant.armature)} kg m^2' if o.rotor_inertia else 'off'
        self.get_logger().info(
            f'sim: clock_mode {c.clock_mode}, {rates}, held joints {held}, payload {payload}, '
            f'friction {friction}, rotor inertia {rotor}, command_timeout_s '
            f'{c.command_timeout_s:g} s, '
            f'initial pose {_fmt(np.degrees(o.q_initial), 1)} deg, brakes on until the first '
            'valid command')

    # -- common -----------------------------------------------------------------------------

    def _gate_open(self) -> bool:
        """True once /joint_states has ``start_subscribers`` matched subscriptions (then for
        ever: the gate only holds the first publication)."""
        if not self._gate_opened:
            matched = self._state_pub.get_subscription_count()
            if matched >= self.cfg.start_subscribers:
                self._gate_opened = True
                self._t0_wall = self._report_wall = time.perf_counter()
                self.get_logger().info(
                    f'start gate open: /joint_states has {matched} matched subscriptions '
                    f'(start_subscribers {self.cfg.start_subscribers}); first publication')
        return self._gate_opened

    def _publish_state(self, stamp_ns: int):
        s = self.plant.state()
        # serialized by hand (ros/cdr: the bytes rclpy would write, padding aside)
        self._state_pub.publish(self._codec.state_message(stamp_ns, s.q, s.qdot, s.effort))
        self._published += 1
        if len(self._bodies):
            self._publish_clearance(stamp_ns)

    # -- obstacles --------------------------------------------------------------------------

    def _on_obstacles(self, msg: MarkerArray):
        # No message may kill the node: a bad one is refused and the bodies stay.
        before = len(self._obstacles)
        try:
            markers = markers_from_msg(msg)
            now = self._tick_ns() if self.cfg.lockstep else \
                self.get_clock().now().nanoseconds
            with self._lock:
                self._obstacles.receive(markers, now)
            if self.cfg.lockstep:
                self._sync_obstacles(now)
        except InvalidInputError as err:
            self.get_logger().warning(f'rejected /osc/obstacles: {err}; the {before} '
                                      'obstacle(s) in force stay')
        except Exception as err:  # noqa: B902 - deliberately broad
            self.get_logger().error(f'/osc/obstacles: {type(err).__name__}: {err}')

    def _sync_obstacles(self, now_ns: int):
        """Make the PyBullet bodies follow the obstacle set at sim time ``now_ns`` (in the
        thread that steps the physics)."""
        with self._lock:
            if self._obstacles.due(now_ns):
                self._obstacles.advance(now_ns)
            if self._obstacles.version == self._bodies_version:
                return
            self._bodies_version = self._obstacles.version
            obstacles = self._obstacles.ordered()
        count = len(self._bodies)
        self._bodies.sync(obstacles)
        if len(obstacles) != count:
            self.get_logger().info(f'obstacles: {len(obstacles)} collision bodies '
                                   f'({", ".join(o.label for o in obstacles)})')
        self._clearance_ids = [float(o.key[1]) for o in obstacles]

    def _publish_clearance(self, stamp_ns: int):
        c = self._bodies.clearance()
        self._clearance_pub.publish(encode_clearance(stamp_ns, self._clearance_ids, c.distance,
                                                     c.link, c.min_distance, c.contact))
        if c.contact and not self._in_contact:
            self.get_logger().warning(f'contact: the arm touches an obstacle (distance '
                                      f'{c.min_distance * 1e3:.1f} mm, sim time '
                                      f'{stamp_ns / NS:.3f} s)')
        self._in_contact = c.contact

    def _reject(self, reason: str, message: str):
        line = self._rejects.note(reason, message, time.monotonic())
        if line:
            self.get_logger().warning(line)

    def _read_command(self, raw: bytes):
        """(tau [N m] in joint order, stamp_ns) of a serialized command: the servo's layout
        parsed directly (ros/cdr), any other through rclpy; every check either way."""
        fast = self._codec.parse_command(raw)
        if fast is not None:
            stamp_ns, effort = fast
            return torques_from_command(self._codec.names, effort), stamp_ns
        try:
            msg = deserialize_message(raw, JointState)
        except Exception as err:  # noqa: BLE001 - bytes that are no JointState
            raise CommandRejected('malformed', f'expected a sensor_msgs/JointState, got bytes '
                                               f'that do not deserialize ({err})') from None
        return torques_from_command(msg.name, msg.effort), stamp_to_ns(msg.header.stamp)

    def _on_command(self, raw: bytes):
        # No message may kill the node: everything that goes wrong is a rejection.
        try:
            if not self._authority.allowed():
                return  # command authority: not from the commander alone (the guard counts)
            tau, stamp_ns = self._read_command(raw)
            if self.cfg.lockstep:
                self._lockstep_command(tau, stamp_ns)
            else:
                self._realtime_command(tau, stamp_ns)
        except CommandRejected as err:
            self._reject(err.reason, str(err))
        except Exception as err:  # noqa: B902 - deliberately broad
            self._reject('error', f'{type(err).__name__}: {err}')

    def _apply(self, tau, when):
        """Hold a valid command (runs in the physics thread / lockstep executor)."""
        self.plant.set_command(tau)
        self._last_valid = when
        if self._brakes_on:
            self.plant.release_brakes()
            self._brakes_on = False
            self.get_logger().info(f'brakes released by a valid command '
                                   f'(sim time {self.plant.time:.3f} s)')

    def _engage_brakes(self, age: float):
        self.plant.engage_brakes()
        self._brakes_on = True
        self._watchdog_trips += 1
        self.get_logger().warning(
            f'brakes on: no valid command for {age:.3f} s (command_timeout_s '
            f'{self.cfg.command_timeout_s:g} s, {"sim" if self.cfg.lockstep else "wall"} time), '
            f'sim time {self.plant.time:.3f} s; a fresh command releases them')

    def _on_authority(self, authority):
        """The verdict on /joint_torques changed: an intruder puts the brakes on now."""
        if authority.allowed or not authority.intruded:
            return
        if self.cfg.lockstep:
            self._brake_for_intruder()
        else:
            with self._lock:
                self._inbox = None
                self._intruder_brake = True

    def _brake_for_intruder(self):
        if not self._brakes_on:
            self.plant.engage_brakes()
            self._brakes_on = True
            self.get_logger().warning(
                f'brakes on: /joint_torques is not from {self.cfg.commander} alone (command '
                f'authority), sim time {self.plant.time:.3f} s; commands are refused until '
                'the intruder has left')

    def _reset_plant(self):
        self.plant.reset()
        self._brakes_on = True
        self.get_logger().info('reset: initial pose, at rest, brakes on until the next valid '
                               f'command (sim time {self.plant.time:.3f} s)')

    def _on_reset(self, request, response):
        try:
            if self.cfg.lockstep:
                self._reset_plant()
                self._advance()  # the answers to the old tick become stale
                response.success = True
            else:
                event = threading.Event()
                with self._lock:
                    self._reset_request = event
                response.success = event.wait(2.0)
            response.message = 'initial pose, brakes on' if response.success else 'timed out'
        except Exception as err:  # noqa: B902 - a service call must not kill the node
            response.success = False
            response.message = f'{type(err).__name__}: {err}'
            self.get_logger().error(f'reset failed: {response.message}')
        return response

    def _counters(self) -> str:
        clipped = self.plant.clip_count
        return (f'commands accepted {self._accepted}, refused {self._authority.refused} '
                f'(command authority), stale {self._stale}, rejected '
                f'{self._rejects.total} ({self._rejects.summary()}), clipped '
                f'{self.plant.commands_clipped} (per joint {clipped.tolist()}), watchdog trips '
                f'{self._watchdog_trips}, brakes {"on" if self._brakes_on else "off"}')

    # -- lockstep ---------------------------------------------------------------------------

    def _tick_ns(self) -> int:
        return self._tick * self.cfg.period_ns

    def _publish_tick(self):
        self._sync_obstacles(self._tick_ns())
        stamp_ns = self._tick_ns()
        self._clock_pub.publish(clock_message(stamp_ns))
        self._publish_state(stamp_ns)
        now = time.monotonic()
        self._waiting_since = now
        self._last_publish = now

    def _lockstep_command(self, tau, stamp_ns: int):
        t_k = self._tick_ns()
        if stamp_ns < t_k:
            self._stale += 1  # an answer to a re-published or older tick
            return
        if stamp_ns > t_k:
            raise CommandRejected('stamp_future', f'stamp {stamp_ns / NS:.9f} s answers no '
                                                  f'published tick (waiting for {t_k / NS:.9f} s)')
        self._accepted += 1
        self._started = True
        self._apply(tau, self.plant.step_count)
        self._advance()

    def _advance(self):
        """Apply the held command for one control period and publish the next tick."""
        timeout_ns = round(self.cfg.command_timeout_s * NS)
        for _ in range(self.cfg.steps_per_tick):
            if not self._brakes_on and self._last_valid is not None:
                age_ns = (self.plant.step_count - self._last_valid) * self.cfg.dt_ns
                if age_ns >= timeout_ns:
                    self._engage_brakes(age_ns / NS)
            self.plant.step()
        self._tick += 1
        self._publish_tick()

    def _on_lockstep_timer(self):
        try:
            if not self._gate_opened:
                if self._gate_open():
                    self._publish_tick()
                return
            now = time.monotonic()
            if self._started and now - self._waiting_since >= self.cfg.lockstep_timeout_s:
                self._timeouts += 1
                if self._timeouts == 1 or self._timeouts % 100 == 0:
                    self.get_logger().warning(
                        f'lockstep: no answer to tick {self._tick} (t = {self._tick_ns() / NS:.3f}'
                        f' s) for {self.cfg.lockstep_timeout_s:g} s: advancing with the held '
                        f'command ({self._timeouts} such advances so far)')
                self._advance()
            elif now - self._last_publish >= self.cfg.lockstep_republish_s:
                stamp_ns = self._tick_ns()
                self._clock_pub.publish(clock_message(stamp_ns))
                self._publish_state(stamp_ns)
                self._republished += 1
                self._last_publish = now
        except Exception as err:  # noqa: B902 - keep the loop alive, say why
            self.get_logger().error(f'lockstep timer: {type(err).__name__}: {err}',
                                    throttle_duration_sec=1.0)

    # -- realtime ---------------------------------------------------------------------------

    def start(self):
        """Start the physics thread (realtime; once the start gate is open); lockstep needs
        nothing."""
        self._t0_wall = time.perf_counter()
        self._report_wall = self._t0_wall
        if self.cfg.lockstep:
            return
        if self._gate_open():
            self._thread.start()
        else:
            self._gate_timer = self.create_timer(GATE_CHECK_PERIOD_S, self._on_gate_timer)

    def _on_gate_timer(self):
        # The EventsExecutor may run a timer event already queued after destroy_timer: start
        # the physics thread once only (a second start raised and killed the node).
        if self._gate_timer is not None and self._gate_open():
            self.destroy_timer(self._gate_timer)
            self._gate_timer = None
            self._thread.start()

    on_start = start  # hooks of puma_osc.ros.node.run

    def stop(self):
        """Stop the physics thread and log the summary."""
        if not self.cfg.lockstep and self._thread.is_alive():
            self._stop.set()
            self._thread.join(5.0)
        wall = time.perf_counter() - self._t0_wall
        if self.cfg.lockstep:
            self.get_logger().info(
                f'lockstep summary: {self._tick} ticks (sim {self._tick_ns() / NS:.3f} s) in '
                f'{wall:.1f} s wall ({self._tick / max(wall, 1e-9):.0f} ticks/s), timeouts '
                f'{self._timeouts}, republished {self._republished}, {self._counters()}')
        else:
            sim = self._steps * self.cfg.dt_ns / NS
            self.get_logger().info(
                f'realtime summary: RTF {sim / max(wall, 1e-9):.4f} (sim {sim:.3f} s / wall '
                f'{wall:.3f} s), overruns {self._overruns} (dropped {self._dropped:.3f} s), '
                f'late steps {self._late}, max lag {self._max_lag * 1e3:.1f} ms, joint states '
                f'{self._published}, {self._counters()}')
        self.plant.close()


    on_shutdown = stop

    def _realtime_command(self, tau, stamp_ns: int):
        """Executor thread: check the stamp, hand the command to the physics thread."""
        with self._lock:
            if stamp_ns < self._min_stamp_ns:
                self._stale += 1  # computed from a state before the last reset
                return
            check_stamp_order(stamp_ns, self._last_stamp_ns)
            self._last_stamp_ns = stamp_ns
            self._accepted += 1
            self._inbox = (tau, time.perf_counter())

    def _run_realtime(self):
        dt = self.cfg.dt_ns / NS
        next_t = time.perf_counter()
        while not self._stop.is_set() and self.context.ok():
            now = time.perf_counter()
            if now < next_t:
                time.sleep(next_t - now)
                continue
            lag = now - next_t
            if lag > self.cfg.max_catch_up_s:
                self._overruns += 1
                self._dropped += lag
                next_t = now
            elif lag > dt:
                self._late += 1
            self._max_lag = max(self._max_lag, lag)
            self._window_lag = max(self._window_lag, lag)
            try:
                self._realtime_step(now)
            except Exception as err:  # noqa: B902 - the loop must survive, say why
                if not self.context.ok():
                    break  # shutting down: the publishers are gone
                self.get_logger().error(f'physics step: {type(err).__name__}: {err}',
                                        throttle_duration_sec=1.0)
            next_t += dt

    def _realtime_step(self, now: float):
        with self._lock:
            command, self._inbox = self._inbox, None
            reset, self._reset_request = self._reset_request, None
            intruder, self._intruder_brake = self._intruder_brake, False
        if reset is not None:
            self._reset_plant()
            command = None
            with self._lock:
                self._inbox = None
                self._min_stamp_ns = self.get_clock().now().nanoseconds
            reset.set()
        if command is not None:
            self._apply(*command)
        if intruder:  # after a command taken before the intrusion was seen
            self._brake_for_intruder()
        if self._obstacles.version != self._bodies_version or self._obstacles.pending or \
                len(self._bodies):
            self._sync_obstacles(self.get_clock().now().nanoseconds)
        if not self._brakes_on and self._last_valid is not None:
            age = now - self._last_valid
            if age >= self.cfg.command_timeout_s:
                self._engage_brakes(age)
        self.plant.step()
        self._steps += 1
        if self._steps % self.cfg.publish_every == 0:
            self._publish_state(self.get_clock().now().nanoseconds)

    # -- report -----------------------------------------------------------------------------

    def _publish_stats(self):
        """/sim/stats: cumulative counters since the start and the largest lag of the physics
        loop since the last record (real time; 0 in lockstep), stamped with the sim's time;
        from the first joint state on (behind the start gate, like everything the sim sends)."""
        if self._published == 0:
            return
        try:
            if self.cfg.lockstep:
                stamp, overruns, dropped, late, lag = self._tick_ns(), 0, 0.0, 0, 0.0
            else:
                stamp = self.get_clock().now().nanoseconds
                overruns, dropped, late = self._overruns, self._dropped, self._late
                lag, self._window_lag = self._window_lag, 0.0
            self._stats_pub.publish(encode_record({
                'stamp': ns_to_stamp_fields(stamp), 'overruns': [float(overruns)],
                'dropped_s': [dropped], 'late_steps': [float(late)], 'max_lag_s': [lag],
                'watchdog_trips': [float(self._watchdog_trips)],
                'brakes_on': [float(self._brakes_on)]}))
        except Exception as err:  # noqa: B902 - a statistics record must not stop the sim
            self.get_logger().error(f'/sim/stats: {type(err).__name__}: {err}',
                                    throttle_duration_sec=5.0)

    def _report(self):
        now = time.perf_counter()
        wall = now - self._report_wall
        self._report_wall = now
        if self.cfg.lockstep:
            ticks = self._tick - self._report_tick
            self._report_tick = self._tick
            self.get_logger().info(
                f'lockstep: tick {self._tick} (sim {self._tick_ns() / NS:.3f} s), '
                f'{ticks / wall:.0f} ticks/s, timeouts {self._timeouts}, republished '
                f'{self._republished}, {self._counters()}')
        else:
            steps = self._steps - self._report_steps
            self._report_steps += steps
            sim = steps * self.cfg.dt_ns / NS
            self.get_logger().info(
                f'realtime: RTF {sim / wall:.4f} (sim {sim:.3f} s / wall {wall:.3f} s), overruns '
                f'{self._overruns} (dropped {self._dropped:.3f} s), late steps {self._late}, '
                f'max lag {self._max_lag * 1e3:.1f} ms, joint states {self._published}, '
                f'{self._counters()}')


def main(args=None):
    # EventsExecutor.spin() would not return on a signal in rclpy 7.1; run() spins once at a
    # time under its own signal handlers, so the summary is logged while the context is valid.
    return run(SimNode, args, executor_class=EventsExecutor)


if __name__ == '__main__':
    raise SystemExit(main())

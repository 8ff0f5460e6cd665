"""``servo``: the paper's servo level (100 Hz).

Each tick: the newest joint state -> x, xdot, J (its own kinematics) -> the law chosen by
``controller`` -> F = Lambda-hat u + Pi-hat v(xdot) + p-hat (8) with the newest /osc/dynamics ->
Gamma = J^T F (7), clipped to the peak torques -> /joint_torques (stamped with the joint state's
stamp) and every signal of the law on /osc/state.

Laws: ``sliding`` (section 3, eqs. 15-35), ``sliding_sgn`` (the same with the switching term
k sgn(s) of eq. 20 in place of the boundary layer), ``pd`` (eq. 13), ``velocity_pd``
(eqs. 14-16).

Safe behaviour: with no joint state for ``state_timeout_s``, dynamics older than
``dynamics_timeout_s``, cond(J) >= ``cond_hold`` or a non-finite torque, the servo stops
publishing torques (the simulator's watchdog then engages the brakes), says why once, keeps
publishing /osc/state with the reason in ``status``, and resumes - with the law's memory reset -
when fresh data comes. Between ``cond_slow`` and ``cond_hold`` the speed limits are scaled down
linearly to zero.

Goals (/osc/goal, geometry_msgs/PoseStamped of the tool in base_link) retarget from the current
state; a goal that is not finite, off the plane (planar), not reachable along a straight line
within the joint limits and away from singularities is rejected on /osc/goal_status and never
moves the robot. Without a goal the servo holds the pose it found at its first tick.
"""

import collections
import dataclasses
import json
import sys
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from puma_osc.control import gains as G
from puma_osc.control import pd as pd_laws
from puma_osc.control import sliding
from puma_osc.core import goals, robot
from puma_osc.core import model as pm
from puma_osc.core.errors import InvalidInputError, SingularConfigurationError
from puma_osc.core.opspace import COORDS, OperationalSpaceModel, velocity_products
from puma_osc.core.stamps import stamp_to_ns
from puma_osc.core.status import Status
from puma_osc.nodes.common import Throttle, counted_publisher, declare, run
from puma_osc.ros import qos
from puma_osc.ros.joints import joint_state_msg, read_joint_state
from puma_osc.ros.osc_msgs import decode_dynamics, encode_state

CONTROLLERS = ('sliding', 'sliding_sgn', 'pd', 'velocity_pd')
CLOCK_MODES = ('realtime', 'lockstep')
REALTIME_TRIGGERS = ('joint_state', 'timer')
# realtime_trigger joint_state: a joint state up to this much before a period boundary starts
# the tick of that boundary (half a sample of the sim's 1 kHz stream) [ns]
TRIGGER_SLACK_NS = 500_000


class ServoLaw:
    """The chosen law on arrays, with its memory; ``step`` returns every signal (m,)."""

    def __init__(self, controller: str, gains, layout, dt: float):
        self.controller = controller
        self.gains = gains
        self.layout = layout
        self.dt = dt
        self.reset()

    def reset(self):
        self.state = sliding.SlidingState() if self.controller.startswith('sliding') else None

    def step(self, x_tilde: np.ndarray, xdot: np.ndarray, speed_scale: float) -> dict:
        gains = self.gains
        if speed_scale < 1.0:
            # every law slows down near a singularity: the speed limits shrink, and PD of
            # eq. (13), which has none, servoes to a desired velocity -(k_p / k_v) x~ scaled
            # the same way (k_p scaled)
            if self.controller == 'pd':
                gains = dataclasses.replace(gains, kp=gains.kp * speed_scale)
            else:
                gains = dataclasses.replace(gains, v_max=gains.v_max * speed_scale,
                                            omega_max=gains.omega_max * speed_scale)
        zeros = np.zeros_like(x_tilde)
        if self.state is not None:
            out = sliding.sliding_step(gains, self.state, x_tilde, xdot, self.dt, self.layout)
            return {'nu': out.nu, 'nu_dot': out.nu_dot, 's': out.s, 'phi': out.phi, 'k': out.k,
                    'k_d': out.k_d, 'u_hat': out.u_hat, 'u_r': out.u_r, 'u_L': out.u_L,
                    'u': out.u}
        if self.controller == 'pd':
            out = pd_laws.pd_law(gains, x_tilde, xdot)
            nu, s = np.ones_like(x_tilde), zeros
        else:
            out = pd_laws.velocity_pd_law(gains, x_tilde, xdot, self.layout)
            nu, s = out.nu, out.s
        return {'nu': nu, 'nu_dot': zeros, 's': s, 'phi': zeros, 'k': zeros, 'k_d': zeros,
                'u_hat': zeros, 'u_r': zeros, 'u_L': zeros, 'u': out.u}


class ServoNode(Node):
    """The 100 Hz level: joint state and dynamics in, joint torques out."""

    def __init__(self):
        super().__init__('servo')
        d = self._declare
        self.rate_hz = d('rate_hz', 100.0, 'servo rate [Hz] (paper: 100 Hz)', lo=1.0, hi=2000.0)
        self.controller = d('controller', 'sliding', 'control law: sliding (eqs. 15-35), '
                            'sliding_sgn (eq. 20), pd (eq. 13), velocity_pd (eqs. 14-16)',
                            choices=CONTROLLERS)
        coords = d('coords', 'planar', 'operational coordinates', choices=COORDS)
        self.clock_mode = d('clock_mode', 'realtime', 'realtime: wall timer; lockstep: one '
                            'tick per joint state', choices=CLOCK_MODES)
        self.trigger = d('realtime_trigger', 'joint_state', 'realtime: joint_state = tick on '
                         'the first joint state at or after each period boundary of the '
                         'stamps (least latency; a wall timer only watches for silence); '
                         'timer = tick on a wall timer with the latest joint state',
                         choices=REALTIME_TRIGGERS)
        self.parameter_rate_hz = d('parameter_rate_hz', 50.0,
                                   'rate of the parameter level [Hz] (lockstep schedule)',
                                   lo=0.1, hi=1000.0)
        self.dynamics_timeout_s = d('dynamics_timeout_s', 0.06,
                                  'hold when the dynamics are older than this [s] '
                                  '(3 parameter periods at 50 Hz)', lo=0.0, hi=10.0)
        self.state_timeout_s = d('state_timeout_s', 0.05,
                               'hold when no joint state came for this long [s] (wall clock)',
                               lo=0.0, hi=10.0)
        self.lockstep_wait = d('lockstep_dynamics_wait_s', 0.5,
                               'lockstep: longest wait for the dynamics of a tick [s] (wall)',
                               lo=0.0, hi=60.0)
        self.cond_slow = d('cond_slow', 60.0, 'cond(J) above which the speed limits shrink '
                           'linearly [-]', lo=1.0)
        self.cond_hold = d('cond_hold', 150.0, 'cond(J) at which the servo holds [-]', lo=1.0)
        self.goal_path_samples = d('goal_path_samples', 12,
                                   "points of a goal's straight path checked by inverse "
                                   'kinematics (joint limits, singularities) [-]', lo=1, hi=1000)
        if self.cond_hold <= self.cond_slow:
            raise ValueError('cond_hold must be larger than cond_slow')
        self.osm = OperationalSpaceModel(pm.build_model(), coords)
        m = self.osm.m
        self.layout = G.axis_layout(m, self.osm.position_axes, self.osm.orientation_axes)
        self.gains = self._gains(m)
        self.dt = 1.0 / self.rate_hz
        self.law = ServoLaw(self.controller, self.gains, self.layout, self.dt)
        self.param_period_ns = int(round(1e9 / self.parameter_rate_hz))
        self.dynamics_timeout_ns = int(round(self.dynamics_timeout_s * 1e9))

        self.latest_state = None  # (msg, wall time received)
        self.dynamics = {}  # stamp_ns -> Dynamics (the last few)
        self.latest_dynamics = None
        self.goal = None
        self.goal_seq = 0
        self.goal_answers = {}  # stamp_ns -> the /osc/goal_status answer sent
        self.plane_y = None
        self.last_q = None
        self.status = None
        self.last_stamp = None
        self.last_torque_msg = None
        self.pending = None
        self.wait_timer = None
        self.period_ns = int(round(1e9 / self.rate_hz))
        self.next_tick_ns = None  # realtime_trigger joint_state: stamp of the next tick
        self.ticks = 0
        self.skipped_ticks = 0
        self.throttle = Throttle()
        self.compute_us = collections.deque(maxlen=100_000)  # the last ~17 min at 100 Hz

        self.torque_pub = counted_publisher(self, JointState, '/joint_torques',
                                            qos.JOINT_TORQUES)
        self.state_pub = counted_publisher(self, Float64MultiArray, '/osc/state', qos.STATE)
        self.status_pub = counted_publisher(self, String, '/osc/goal_status', qos.GOAL_STATUS)
        self.create_subscription(JointState, '/joint_states', self._on_joint_state,
                                 qos.JOINT_STATES)
        self.create_subscription(Float64MultiArray, '/osc/dynamics', self._on_dynamics,
                                 qos.DYNAMICS)
        self.create_subscription(PoseStamped, '/osc/goal', self._on_goal, qos.GOAL)
        self.lockstep_silence = d('lockstep_state_timeout_s', 2.0,
                                  'lockstep: say so when no joint state came for this long '
                                  '[s] (wall; the sim re-publishes every 0.1 s while it waits)',
                                  lo=0.1, hi=3600.0)
        self.start_on_goal = d('lockstep_start_on_goal', False,
                               'lockstep: answer no tick before the first goal, so the motion '
                               'starts at t = 0 whatever the wall time it arrives at (bringup '
                               'sets it; makes a whole run a function of its inputs) [bool]')
        self.first_state = None  # lockstep_start_on_goal: the state the sim waits on
        if self.clock_mode == 'realtime':
            self.create_timer(self.dt, self._on_timer)
        else:
            self.create_timer(min(1.0, self.lockstep_silence / 2), self._on_lockstep_watch)
        self.get_logger().info(
            f'servo: {self.controller}, {coords}, {self.rate_hz:g} Hz, {self.clock_mode}; '
            f'dynamics_timeout_s {self.dynamics_timeout_s * 1e3:g} ms, cond slow/hold '
            f'{self.cond_slow:g}/{self.cond_hold:g}')

    # -- parameters -----------------------------------------------------------------------

    def _declare(self, *args, **kwargs):
        return declare(self, *args, **kwargs)

    def _gains(self, m: int):
        d = self._declare
        t1 = G.SlidingGains.from_table1(m, self.osm.position_axes, self.osm.orientation_axes)
        pos = self.layout.position_mask

        def pair(name, default_pos, default_rot, desc):
            p = d(f'{name}_position', float(default_pos), f'{desc} on the position axes')
            r = d(f'{name}_orientation', float(default_rot), f'{desc} on the orientation axes')
            return np.where(pos, p, r)

        def first(v, mask):
            return float(np.asarray(v)[mask][0])

        lam = d('lam', float(first(t1.lam, pos)), 'lambda = k_p / k_v [1/s], bandwidth '
                '(Table 1: 35)', lo=0.0)
        v_max = d('v_max', float(t1.v_max), 'V_max [m/s] (Table 1: 15 in/s = 0.381 m/s)', lo=0.0)
        omega_max = d('omega_max', float(t1.omega_max), 'speed limit of the orientation '
                      'block [rad/s] (not in the paper)', lo=0.0)
        rot = ~pos
        # Every gain is declared whatever the controller, so the YAML documents all of them.
        sliding_gains = G.SlidingGains(
            lam=np.full(m, lam), v_max=v_max, omega_max=omega_max,
            alpha_0=pair('alpha_0', first(t1.alpha_0, pos), first(t1.alpha_0, rot),
                         'alpha_0 of eq. (23) [m/s^2 | rad/s^2] (Table 1: 100 in/s^2)'),
            alpha_1=pair('alpha_1', first(t1.alpha_1, pos), first(t1.alpha_1, rot),
                         'alpha_1 of eq. (23) [1/m] (Table 1: 2.0 /in; used 0.2 /in)'),
            beta_0=d('beta_0', float(t1.beta_0), 'beta_0, gain margin [-] (Table 1: 1.2)',
                     lo=1.0),
            g_0=d('g_0', float(t1.g_0), 'g_0, gain estimate [-] (Table 1: 1.0)', lo=0.0),
            eta=pair('eta', first(t1.eta, pos), first(t1.eta, rot),
                     'eta of eq. (21) [m/s^2 | rad/s^2] (not in Table 1)'),
            omega_c=d('omega_c', float(t1.omega_c), 'omega_c, cutoff of the nudot filter '
                      '[rad/s] (Table 1: 20)', lo=0.0),
            zeta_c=d('zeta_c', float(t1.zeta_c), 'damping ratio of the nudot filter [-]',
                     lo=0.0),
            k_L=pair('k_L', first(t1.k_L, pos), first(t1.k_L, rot),
                     'k_L of eq. (34) [m/s^2 | rad/s^2] (Table 1: 300 in/s^2)'),
            alpha_L=pair('alpha_L', first(t1.alpha_L, pos), first(t1.alpha_L, rot),
                         'alpha_L of eq. (34) [m/s | rad/s] (Table 1: 2.9 in/s)'),
            switching='sgn' if self.controller == 'sliding_sgn' else 'boundary_layer')
        kv = d('kv', 35.0, 'k_v of eqs. (13), (14) [1/s] (equal bandwidth: lambda)', lo=0.0)
        kp = d('kp', 1225.0, 'k_p of eq. (13) [1/s^2] (lambda k_v)', lo=0.0)
        if self.controller.startswith('sliding'):
            return sliding_gains
        if self.controller == 'pd':
            return G.PDGains(kp=np.full(m, kp), kv=np.full(m, kv))
        return G.VelocityPDGains(kv=np.full(m, kv), lam=np.full(m, lam), v_max=v_max,
                                 omega_max=omega_max)

    # -- inputs ---------------------------------------------------------------------------

    def _on_dynamics(self, msg: Float64MultiArray):
        try:
            dyn = decode_dynamics(msg)
            if dyn.p.size != self.osm.m:
                raise InvalidInputError(f'/osc/dynamics has m = {dyn.p.size}, the servo '
                                        f'needs {self.osm.m} ({self.osm.coords})')
        except InvalidInputError as e:
            if self.throttle('bad_dynamics'):
                self.get_logger().warning(f'rejected /osc/dynamics: {e}')
            return
        self.dynamics[dyn.stamp_ns] = dyn
        if len(self.dynamics) > 8:
            del self.dynamics[min(self.dynamics)]
        if self.latest_dynamics is None or dyn.stamp_ns >= self.latest_dynamics.stamp_ns:
            self.latest_dynamics = dyn
        if self.pending is not None and dyn.stamp_ns == self._needed_dynamics(self.pending):
            self._process_pending()

    def _on_joint_state(self, msg: JointState):
        self.latest_state = (msg, time.monotonic())
        if self.clock_mode != 'lockstep':
            if self.trigger == 'joint_state':
                self._on_realtime_state(msg)
            return
        stamp = stamp_to_ns(msg.header.stamp)
        if self.start_on_goal and self.goal_seq == 0:
            if self.first_state is None:
                self.get_logger().info('lockstep: waiting for the first goal before tick '
                                       f'{stamp * 1e-9:.3f} s')
            self.first_state = msg  # the sim re-publishes it while it waits
            try:
                self.last_q = read_joint_state(msg)[0]
                if self.plane_y is None:
                    self.plane_y = float(self._task_point_y(self.last_q))
            except InvalidInputError:
                pass
            return
        if self.last_stamp is not None and stamp <= self.last_stamp:
            if stamp < self.last_stamp:
                return
            if self.last_torque_msg is not None:
                self.torque_pub.publish(self.last_torque_msg)  # the sim asked again
                return
            # we held on this tick (holding does not advance the law): try it again below
        elif self.pending is not None and stamp_to_ns(self.pending.header.stamp) == stamp:
            return  # already waiting for this tick's dynamics
        self.pending = msg
        needed = self._needed_dynamics(msg)
        if needed in self.dynamics:
            self._process_pending()
        elif self.wait_timer is None:
            self.wait_timer = self.create_timer(self.lockstep_wait, self._on_wait_timeout)

    def _needed_dynamics(self, msg: JointState) -> int:
        """Lockstep: stamp of the latest parameter tick at or before this joint state."""
        stamp = stamp_to_ns(msg.header.stamp)
        return (stamp // self.param_period_ns) * self.param_period_ns

    def _on_wait_timeout(self):
        if self.pending is not None:
            if self.throttle('wait'):
                self.get_logger().warning(
                    f'lockstep: no dynamics for the tick after {self.lockstep_wait:g} s; '
                    'going on with what there is')
            self._process_pending()

    def _process_pending(self):
        if self.wait_timer is not None:
            self.destroy_timer(self.wait_timer)
            self.wait_timer = None
        msg, self.pending = self.pending, None
        needed = self._needed_dynamics(msg)
        dyn = self.dynamics.get(needed)
        if dyn is None:  # it did not come in time: the newest older one (maybe too old)
            older = [s for s in self.dynamics if s <= stamp_to_ns(msg.header.stamp)]
            dyn = self.dynamics[max(older)] if older else None
        self._tick(msg, dyn)

    def _on_lockstep_watch(self):
        """Lockstep has no servo timer: say once when the joint states stop (sim gone)."""
        if self.latest_state is None:
            return
        silent = time.monotonic() - self.latest_state[1]
        if silent > self.lockstep_silence and self.status != Status.HOLD_NO_DATA:
            self.status = Status.HOLD_NO_DATA
            self.get_logger().warning(
                f'holding ({Status.HOLD_NO_DATA.label}): no joint state for '
                f'{silent:.1f} s (wall) - is the sim running?')

    def _on_realtime_state(self, msg: JointState):
        """realtime_trigger joint_state: tick on the first sample at or after each period
        boundary of the stamps (within TRIGGER_SLACK_NS), so the command answers a sample
        that is one transport old, not up to a sample older (the timer's case)."""
        stamp = stamp_to_ns(msg.header.stamp)
        nxt = self.next_tick_ns
        if nxt is not None and stamp < nxt - TRIGGER_SLACK_NS:
            if stamp < nxt - 2 * self.period_ns:  # the stamps jumped back (a sim restart)
                self.next_tick_ns = None
            else:
                return
        if self.next_tick_ns is None or stamp - self.next_tick_ns >= self.period_ns:
            self.next_tick_ns = stamp + self.period_ns  # the first tick, or a gap: resync
        else:
            self.next_tick_ns += self.period_ns  # stay on the grid
        self._tick(msg, self.latest_dynamics)

    def _on_timer(self):
        if self.latest_state is None:
            return
        msg, received = self.latest_state
        if time.monotonic() - received > self.state_timeout_s:
            self._hold(Status.HOLD_NO_DATA, f'no joint state for more than '
                       f'{self.state_timeout_s * 1e3:g} ms', msg, None)
            return
        if self.trigger == 'joint_state':
            return  # the joint states trigger the ticks; this timer watches for silence
        if stamp_to_ns(msg.header.stamp) == self.last_stamp and self.status == Status.TRACKING:
            # No new sample since the last tick (the sim lags): the sim holds the last command;
            # stepping the law again on the same sample would integrate time that did not pass.
            self.skipped_ticks += 1
            return
        self._tick(msg, self.latest_dynamics)

    def _on_goal(self, msg: PoseStamped):
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if stamp_ns in self.goal_answers:
            # A goal is identified by its stamp: a client re-sends it until it hears the
            # answer (discovery may lose either); answer again, do not apply it twice.
            self.status_pub.publish(self.goal_answers[stamp_ns])
            return
        try:
            if msg.header.frame_id not in ('', 'base_link'):
                raise InvalidInputError(f'goal: frame_id must be base_link (or empty), got '
                                        f'{msg.header.frame_id!r}')
            if self.last_q is None:
                raise InvalidInputError('goal: no joint state received yet')
            p, o = msg.pose.position, msg.pose.orientation
            x_goal = goals.pose_to_x(self.osm, [p.x, p.y, p.z], [o.x, o.y, o.z, o.w],
                                     self.plane_y)
            goals.check_straight_path(self.osm, self.last_q, x_goal, self.cond_slow,
                                      samples=self.goal_path_samples)
        except (InvalidInputError, SingularConfigurationError) as e:
            self.get_logger().warning(f'goal rejected: {e}')
            self._goal_status(stamp_ns, False, str(e), None)
            return
        self.goal = x_goal
        self.goal_seq += 1
        self.law.reset()
        self.get_logger().info(f'goal {self.goal_seq} accepted: x = {np.round(x_goal, 5)}')
        self._goal_status(stamp_ns, True, '', x_goal)
        if self.first_state is not None and self.goal_seq == 1:
            first, self.first_state = self.first_state, None
            self._on_joint_state(first)  # start at the tick the sim has been waiting on

    def _goal_status(self, stamp_ns: int, accepted: bool, reason: str, x_goal):
        answer = String(data=json.dumps({
            'stamp_ns': stamp_ns, 'accepted': accepted, 'reason': reason,
            'goal': None if x_goal is None else [float(v) for v in x_goal],
            'goal_seq': self.goal_seq}))
        self.goal_answers[stamp_ns] = answer
        if len(self.goal_answers) > 64:
            del self.goal_answers[min(self.goal_answers)]
        self.status_pub.publish(answer)

    # -- the tick -------------------------------------------------------------------------

    def _tick(self, msg: JointState, dyn):
        t0 = time.perf_counter()
        stamp = stamp_to_ns(msg.header.stamp)
        try:
            q, qdot = read_joint_state(msg)
            kin = self.osm.kinematics(q, qdot)
        except InvalidInputError as e:
            if self.throttle('bad_state'):
                self.get_logger().warning(f'ignored /joint_states: {e}')
            return
        except SingularConfigurationError as e:
            self._hold(Status.HOLD_SINGULAR, str(e), msg, None)
            return
        self.last_q = q
        if self.plane_y is None:
            self.plane_y = float(self._task_point_y(q))
        if self.goal is None:
            self.goal = kin.x.copy()  # hold the pose found at the first tick
        if dyn is None:
            self._hold(Status.WAITING, 'no dynamics received yet', msg, kin)
            return
        age = (stamp - dyn.stamp_ns) * 1e-9
        # In whole nanoseconds: 60 ms = 3 periods is not older than a 60 ms timeout.
        if abs(stamp - dyn.stamp_ns) > self.dynamics_timeout_ns:
            self._hold(Status.HOLD_NO_DATA, f'dynamics are {age * 1e3:.0f} ms old (timeout '
                       f'{self.dynamics_timeout_s * 1e3:g} ms)', msg, kin, age)
            return
        cond = kin.condition_number
        if cond >= self.cond_hold:
            self._hold(Status.HOLD_SINGULAR, f'cond(J) = {cond:.3g} >= cond_hold', msg, kin, age)
            return
        scale = min(1.0, (self.cond_hold - cond) / (self.cond_hold - self.cond_slow))
        x_tilde = self.osm.task_error(kin.x, self.goal)
        if self.status != Status.TRACKING:
            if self.status is not None:
                self.get_logger().info('fresh data: resuming control')
            self.law.reset()
            self.status = Status.TRACKING
        try:
            sig = self.law.step(x_tilde, kin.xdot, scale)
            u = sig['u']
            # F = Lambda-hat u + Pi-hat v(xdot) + p-hat (8); Gamma = J^T F (7)
            F = dyn.Lambda @ u + dyn.Pi @ velocity_products(kin.xdot) + dyn.p
            tau = self.osm.joint_torques(kin.J, F)
        except Exception as e:  # noqa: BLE001 - a failing law must not kill the servo: hold
            self._hold(Status.HOLD_SINGULAR, f'the law failed: {type(e).__name__}: {e}', msg,
                       kin, age)
            return
        if not np.isfinite(tau).all():
            self._hold(Status.HOLD_SINGULAR, 'the law gave a non-finite torque', msg, kin, age)
            return
        clipped = np.clip(tau, -robot.TAU_MAX, robot.TAU_MAX)
        saturated = int(np.count_nonzero(clipped != tau))
        torque_msg = joint_state_msg(msg.header.stamp, effort=clipped)
        self.torque_pub.publish(torque_msg)
        self.last_torque_msg = torque_msg
        self.last_stamp = stamp
        self.ticks += 1
        self._publish_state(stamp, kin.x, kin.xdot, x_tilde, sig, F, clipped, age,
                            Status.TRACKING, cond, saturated)
        self.compute_us.append((time.perf_counter() - t0) * 1e6)

    def _task_point_y(self, q) -> float:
        import pinocchio as pin
        model, data = self.osm.model, self.osm.data
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[self.osm.frame_id].translation[1]

    def _hold(self, status: int, reason: str, msg: JointState, kin, age=float('nan')):
        if status != self.status:
            self.get_logger().warning(f'holding ({Status(status).label}): {reason}')
            self.status = status
        stamp = stamp_to_ns(msg.header.stamp)
        self.last_stamp = stamp
        self.last_torque_msg = None
        m = self.osm.m
        zeros = np.zeros(m)
        x = kin.x if kin is not None else np.full(m, np.nan)
        xdot = kin.xdot if kin is not None else np.full(m, np.nan)
        known = kin is not None and self.goal is not None
        x_tilde = self.osm.task_error(x, self.goal) if known else np.full(m, np.nan)
        sig = dict.fromkeys(('nu', 'nu_dot', 's', 'phi', 'k', 'k_d', 'u_hat', 'u_r', 'u_L', 'u'),
                            zeros)
        cond = kin.condition_number if kin is not None else float('nan')
        if status == Status.WAITING and self.clock_mode == 'lockstep':
            return  # a transport delay, not a control state: the tick is retried
        self._publish_state(stamp, x, xdot, x_tilde, sig, zeros, np.zeros(6), age, status,
                            cond, 0)

    def _publish_state(self, stamp, x, xdot, x_tilde, sig, F, tau, age, status, cond, sat):
        goal = self.goal if self.goal is not None else np.full(self.osm.m, np.nan)
        fields = {'stamp': stamp, 'x': x, 'xdot': xdot, 'x_goal': goal, 'x_tilde': x_tilde,
                  'F': F, 'tau': tau, 'dynamics_age': age, 'status': float(status),
                  'goal_seq': float(self.goal_seq), 'cond': cond, 'saturated': float(sat)}
        fields.update(sig)
        self.state_pub.publish(encode_state(fields))

    def on_shutdown(self):
        if self.compute_us:
            c = np.array(self.compute_us)
            self.get_logger().info(
                f'{self.ticks} ticks ({self.skipped_ticks} skipped: no new joint state); '
                f'compute per tick median {np.median(c):.0f} us, '
                f'p99 {np.percentile(c, 99):.0f} us')


def main(args=None):
    sys.exit(run(ServoNode, args, executor_class=EventsExecutor))


if __name__ == '__main__':
    main()

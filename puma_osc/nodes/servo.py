"""``servo``: the paper's servo level (100 Hz): joint states and dynamics in, torques out.

The node only converts and publishes. What a tick computes is ``puma_osc.control.rule``
(kinematics, holds, the law of ``controller``, F = Lambda u + Pi v + p (8), Gamma = J^T F (7),
clipping); when it ticks and with which dynamics is ``puma_osc.control.schedule``; goals are
checked and remembered by ``puma_osc.control.goal_desk``; the parameters are the table
``puma_osc.control.servo_config.SERVO_PARAMETERS`` (config/servo.yaml). The gains, the
singularity thresholds and the time-outs can be changed live (``ros2 param set``); the other
parameters are read-only.

Publishes /joint_torques (stamped with the joint state it answers), /osc/state (every signal of
every tick, holds included) and /osc/goal_status (one JSON answer per goal received, and the
stall events of the obstacle avoidance: the goal's answer with ``event`` and ``detail``).
Subscribes /osc/obstacles (visualization_msgs/MarkerArray, ``puma_osc.core.obstacle_set``): a bad
message is refused with a log line and the obstacles in force stay; goals within rho_0 of an
obstacle are refused; ``puma_osc.control.obstacles`` is what the rule does with them.
Without a goal the servo holds the pose it found at its first tick. When it holds it publishes
no torque (the simulator's watchdog engages the brakes), says why once and resumes, with the
law's memory reset, when fresh data comes.

Command authority (``puma_osc.ros.guard``): /osc/dynamics counts only while the node
named by ``dynamics_source`` (default ``/parameter``) is its one publisher. While another is on
the topic every evaluation is refused and each tick holds (``Status.HOLD_UNAUTHORISED``).
Goals stay open to any node.
"""

import collections
import math
import sys
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from puma_osc.control.goal_desk import GoalDesk
from puma_osc.control.obstacles import check_goal, stall_event_json
from puma_osc.control.rule import ServoRule
from puma_osc.control.schedule import DynamicsBuffer, LockstepSchedule, RealtimeGrid
from puma_osc.control.servo_config import SERVO_PARAMETERS, make_servo_config, rule_config
from puma_osc.core import model as pm
from puma_osc.core import robot
from puma_osc.core.changes import PERIOD_S as CHANGE_PERIOD_S
from puma_osc.core.changes import ChangeLog
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.obstacle_set import ObstacleSet
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.core.stamps import stamp_to_ns
from puma_osc.core.status import Status
from puma_osc.ros import qos
from puma_osc.ros.cdr import JointStateCodec
from puma_osc.ros.guard import TopicGuard
from puma_osc.ros.joints import read_sample
from puma_osc.ros.markers import markers_from_msg
from puma_osc.ros.node import Throttle, counted_publisher, declare_table, guarded, run
from puma_osc.ros.osc_msgs import DynamicsReader, StateWriter


class ServoNode(Node):
    """The servo level on ROS 2 (see the module docstring)."""

    def __init__(self):
        super().__init__('servo')
        self.throttle = Throttle()
        self.changes = ChangeLog()
        self.cfg = cfg = make_servo_config(
            declare_table(self, SERVO_PARAMETERS, self._on_parameters))
        self.osm = OperationalSpaceModel(pm.build_model(), cfg.coords)
        self.rule = ServoRule(self.osm, rule_config(cfg))
        self.desk = GoalDesk(self.osm, cfg.cond_slow, cfg.goal_path_samples,
                             checks=[self._goal_clear_of_obstacles],
                             preconditions=[self._goal_needs_usable_inputs])
        self.obstacle_set = ObstacleSet()
        self.goal_answer = None  # the answer to the goal in force (stall events quote it)
        self.dynamics = DynamicsBuffer()
        self.lockstep = (LockstepSchedule(cfg.parameter_period_ns, cfg.lockstep_start_on_goal,
                                          self.dynamics) if cfg.lockstep else None)
        self.grid = (RealtimeGrid(cfg.period_ns)
                     if not cfg.lockstep and cfg.realtime_trigger == 'joint_state' else None)
        self.latest_state = None  # (msg, wall time received)
        self.state_problem = None  # why the last joint state was ignored, until one is used
        self.last_q = None
        self.plane_y = None
        self.last_stamp = None
        self.wait_timer = None
        self.ticks = 0
        self.skipped_ticks = 0
        self.compute_us = collections.deque(maxlen=100_000)  # the last ~17 min at 100 Hz

        self.torque_pub = counted_publisher(self, JointState, '/joint_torques',
                                            qos.JOINT_TORQUES)
        self.state_pub = counted_publisher(self, Float64MultiArray, '/osc/state', qos.STATE)
        self.status_pub = counted_publisher(self, String, '/osc/goal_status', qos.GOAL_STATUS)
        self.codec = JointStateCodec(robot.JOINT_NAMES)
        self.state_writer = StateWriter()
        self.create_subscription(JointState, '/joint_states', self._on_joint_state,
                                 qos.JOINT_STATES, raw=True)
        self.dynamics_reader = DynamicsReader(self.osm.m)
        self.dynamics_guard = TopicGuard(self, '/osc/dynamics', cfg.values['dynamics_source'])
        self.dynamics_guard.attach(self.create_subscription(
            Float64MultiArray, '/osc/dynamics', self._on_dynamics, qos.DYNAMICS, raw=True,
            event_callbacks=self.dynamics_guard.event_callbacks))
        self.create_subscription(PoseStamped, '/osc/goal', self._on_goal, qos.GOAL)
        self.create_subscription(MarkerArray, '/osc/obstacles', self._on_obstacles,
                                 qos.OBSTACLES_READER)
        self.create_timer(CHANGE_PERIOD_S, self._flush_changes)
        if cfg.lockstep:
            self.create_timer(min(1.0, cfg.lockstep_state_timeout_s / 2), self._on_lockstep_watch)
        else:
            self.create_timer(cfg.period_s, self._on_timer)
        self.get_logger().info(
            f'servo: {cfg.controller}, {cfg.coords}, {cfg.rate_hz:g} Hz, {cfg.clock_mode}; '
            f'dynamics_timeout_s {cfg.dynamics_timeout_s * 1e3:g} ms, cond slow/hold '
            f'{cfg.cond_slow:g}/{cfg.cond_hold:g}')

    def _on_parameters(self, values: dict, check_only: bool = False):
        """A live change (declare_table): refuse what the configuration refuses, else apply."""
        cfg = make_servo_config(values)
        if check_only:
            return
        self.cfg = cfg  # (declare_table logged the old and new values; from the next tick)
        self.rule.configure(rule_config(cfg))
        self.desk.cond_limit, self.desk.path_samples = cfg.cond_slow, cfg.goal_path_samples

    # -- inputs ---------------------------------------------------------------------------

    @guarded
    def _on_dynamics(self, raw: bytes):
        if not self.dynamics_guard.allowed():
            return  # command authority: not from the parameter node alone
        try:
            dyn = self.dynamics_reader.read(raw)
            if dyn.p.size != self.osm.m:
                raise InvalidInputError(f'/osc/dynamics has m = {dyn.p.size}, the servo '
                                        f'needs {self.osm.m} ({self.osm.coords})')
        except InvalidInputError as e:
            if self.throttle('bad_dynamics'):
                self.get_logger().warning(f'rejected /osc/dynamics: {e}')
            return
        if self.lockstep is None:
            self.dynamics.add(dyn)
        else:
            self._do(self.lockstep.on_dynamics(dyn))

    def _read_state(self, raw: bytes):
        """(stamp_ns, q, qdot) of a serialized JointState (``read_sample``); None, and a
        throttled warning, if invalid."""
        try:
            return read_sample(self.codec, raw)
        except InvalidInputError as e:
            self.state_problem = str(e)
            if self.throttle('bad_state'):
                self.get_logger().warning(f'ignored /joint_states: {e}')
            return None

    @guarded
    def _on_joint_state(self, raw: bytes):
        sample = self._read_state(raw)
        if sample is None:
            return
        self.latest_state = (sample, time.monotonic())
        if self.lockstep is not None:
            self._do(self.lockstep.on_state(sample[0], sample))
        elif self.grid is not None and self.grid.offer(sample[0]):
            self._tick(sample, self.dynamics.latest)

    def _do(self, d):
        """Carry out a decision of the lockstep schedule."""
        if d.kind == 'tick':
            if self.wait_timer is not None:
                self.destroy_timer(self.wait_timer)
                self.wait_timer = None
            if d.late and self.throttle('wait'):
                self.get_logger().warning(
                    f'lockstep: no dynamics for the tick after '
                    f'{self.cfg.lockstep_dynamics_wait_s:g} s; going on with what there is')
            self._tick(d.state, d.dynamics)
        elif d.kind == 'wait':
            if self.wait_timer is None:
                self.wait_timer = self.create_timer(self.cfg.lockstep_dynamics_wait_s,
                                                    self._on_wait_timeout)
        elif d.kind == 'resend':
            self.torque_pub.publish(d.answer)
        elif d.kind == 'before_goal':
            if d.first:
                self.get_logger().info('lockstep: waiting for the first goal before tick '
                                       f'{d.state[0] * 1e-9:.3f} s')
            self._remember(d.state[1])

    @guarded
    def _on_wait_timeout(self):
        self._do(self.lockstep.on_wait_timeout())

    @guarded
    def _on_lockstep_watch(self):
        """Lockstep has no servo timer: say once when the joint states stop (sim gone)."""
        if self.latest_state is None:
            return
        silent = time.monotonic() - self.latest_state[1]
        if silent > self.cfg.lockstep_state_timeout_s and self.rule.status != \
                Status.HOLD_NO_DATA:
            self.rule.status = Status.HOLD_NO_DATA
            self.get_logger().warning(
                f'holding ({Status.HOLD_NO_DATA.label}): no joint state for {silent:.1f} s '
                '(wall) - is the sim running?')

    @guarded
    def _on_timer(self):
        if self.latest_state is None:
            return
        sample, received = self.latest_state
        if time.monotonic() - received > self.cfg.state_timeout_s:
            out = self.rule.hold_without_state(
                Status.HOLD_NO_DATA, f'no joint state for more than '
                f'{self.cfg.state_timeout_s * 1e3:g} ms', sample[0], self.desk.x_goal)
            self.last_stamp = out.stamp_ns
            self._publish(out)
            return
        if self.grid is not None:
            return  # the joint states trigger the ticks; this timer watches for silence
        if sample[0] == self.last_stamp and self.rule.status == Status.TRACKING:
            # No new sample since the last tick (the sim lags): the sim holds the last command;
            # stepping the law again on the same sample would integrate time that did not pass.
            self.skipped_ticks += 1
            return
        self._tick(sample, self.dynamics.latest)

    @guarded
    def _on_goal(self, msg: PoseStamped):
        p, o = msg.pose.position, msg.pose.orientation
        answer, new = self.desk.receive(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                                        [p.x, p.y, p.z], [o.x, o.y, o.z, o.w], self.last_q,
                                        self.plane_y)
        if new:
            if answer.accepted:
                self.goal_answer = answer
                self.rule.reset()
                self.get_logger().info(f'goal {answer.goal_seq} accepted: x = '
                                       f'{np.round(self.desk.x_goal, 5)}')
            else:
                self.get_logger().warning(f'goal rejected: {answer.reason}')
        self.status_pub.publish(String(data=answer.to_json()))
        if new and answer.accepted and self.lockstep is not None:
            self._do(self.lockstep.on_goal_accepted())

    @guarded
    def _on_obstacles(self, msg: MarkerArray):
        now = self.last_stamp if self.last_stamp is not None else 0
        before = len(self.obstacle_set)
        try:
            self.obstacle_set.receive(markers_from_msg(msg), now)
        except InvalidInputError as e:
            self.get_logger().warning(f'rejected /osc/obstacles: {e}; the {before} obstacle(s) '
                                      'in force stay')
            return
        self._obstacles_changed(before)

    def _obstacles_changed(self, before: int):
        self.rule.set_obstacles(self.obstacle_set.ordered())
        if len(self.obstacle_set) != before:
            self.get_logger().info(f'obstacles: {len(self.obstacle_set)} in force '
                                   f'({", ".join(o.label for o in self.obstacle_set.ordered())})')

    def _goal_needs_usable_inputs(self):
        """GoalDesk check: refuse a goal the servo could not execute now, because it ignores
        the joint states (a joint missing, planar held joints not held), or (real time) its
        newest dynamics are older than dynamics_timeout_s on the joint states' clock, or they
        come from an unauthorised publisher."""
        if self.state_problem is not None:
            raise InvalidInputError(f'goal: the servo ignores the joint states: '
                                    f'{self.state_problem}')
        if self.dynamics_guard.authority.intruded:
            raise InvalidInputError('goal: the servo refuses /osc/dynamics (not from '
                                    f'{self.cfg.values["dynamics_source"]} alone)')
        if self.lockstep is not None or self.latest_state is None:
            return  # lockstep: the schedule waits for the dynamics of each tick
        dyn, stamp = self.dynamics.latest, self.latest_state[0][0]
        limit = self.cfg.dynamics_timeout_s
        if dyn is None:
            raise InvalidInputError('goal: no /osc/dynamics received yet (is the parameter '
                                    'node running?)')
        age = (stamp - dyn.stamp_ns) * 1e-9
        if age > limit:
            raise InvalidInputError(f'goal: the newest /osc/dynamics is {age * 1e3:.0f} ms '
                                    f'older than the joint state (dynamics_timeout_s '
                                    f'{limit * 1e3:g} ms): is the parameter node running?')

    def _goal_clear_of_obstacles(self, x_goal, q_now):
        """GoalDesk check (``obstacles.check_goal``): refuse a goal in or near an obstacle."""
        if self.rule.field is not None and len(self.obstacle_set):
            check_goal(self.rule.field, self.obstacle_set.ordered(), x_goal, q_now,
                       self.desk.path_samples)

    def _remember(self, q):
        """The configuration goals are checked from, and the plane of motion (planar)."""
        self.last_q = q
        if self.plane_y is None:
            self.plane_y = float(self.osm.tool_position(q)[1])

    # -- the tick -------------------------------------------------------------------------

    def _tick(self, sample, dyn):
        """One tick on a joint-state sample (stamp_ns, q [rad], qdot [rad/s])."""
        t0 = time.perf_counter()
        stamp, q, qdot = sample
        if self.dynamics_guard.authority.intruded:
            self._hold_unauthorised(stamp)
            return
        if self.obstacle_set.due(stamp):
            before = len(self.obstacle_set)
            self.obstacle_set.advance(stamp)
            self._obstacles_changed(before)
        try:
            out = self.rule.update(q, qdot, stamp, dyn, self.desk.x_goal)
        except InvalidInputError as e:
            # q does not fit the coordinates (planar: held joints off 0): hold, say why once
            self.state_problem = str(e)
            self.last_stamp = stamp
            self._publish(self.rule.hold_without_state(Status.HOLD_BAD_STATE, str(e), stamp,
                                                       self.desk.x_goal))
            return
        self.state_problem = None
        if not math.isnan(out.cond):
            self._remember(q)
        torque = None
        if out.tau is not None:
            torque = self.codec.effort_message(stamp, out.tau)  # JointState, serialized
            self.torque_pub.publish(torque)
            self.ticks += 1
        self.last_stamp = stamp
        if self.lockstep is not None:
            self.lockstep.answered(stamp, torque)
            if out.status == Status.WAITING:
                self._log(out)
                return  # a transport delay, not a control state: the tick is retried
        self._publish(out)
        if torque is not None:
            self.compute_us.append((time.perf_counter() - t0) * 1e6)

    def _hold_unauthorised(self, stamp: int):
        """Command authority: an intruder on /osc/dynamics; hold (no torque) until it left."""
        out = self.rule.hold_without_state(
            Status.HOLD_UNAUTHORISED, f'/osc/dynamics is not from '
            f'{self.dynamics_guard.authority.entitled} alone '
            f'({self.dynamics_guard.authority.verdict.reason})', stamp, self.desk.x_goal)
        self.last_stamp = stamp
        if self.lockstep is not None:
            self.lockstep.answered(stamp, None)
        self._publish(out)

    def _log(self, out):
        """The rule's state changes (hold, resume), once per change, throttled when they
        flap (``ChangeLog``: a line per second at most, with the count of the others)."""
        if out.event is not None:
            self._say(self.changes.offer('state', out.status, *out.event, time.monotonic()))

    def _flush_changes(self):
        for line in self.changes.flush(time.monotonic()):
            self._say(line)

    def _say(self, line):
        if line is not None:  # (rclpy wants one severity per call site)
            level, text = line
            if level == 'info':
                self.get_logger().info(text)
            else:
                self.get_logger().warning(text)

    def _publish(self, out):
        self._log(out)
        if out.obstacle is not None and out.obstacle.event is not None:
            name, detail = out.obstacle.event
            self.get_logger().info(f'obstacles: {name}: {detail}')
            if self.goal_answer is not None:
                self.status_pub.publish(String(data=stall_event_json(self.goal_answer,
                                                                     out.obstacle.event)))
        self.state_pub.publish(self.state_writer.serialize(out, self.desk.goal_seq,
                                                           len(self.obstacle_set)))

    def on_shutdown(self):
        if self.compute_us:
            c = np.array(self.compute_us)
            self.get_logger().info(
                f'{self.ticks} ticks ({self.skipped_ticks} skipped: no new joint state); '
                f'compute per tick median {np.median(c):.0f} us, '
                f'p99 {np.percentile(c, 99):.0f} us')


def main(args=None):
    sys.exit(run(ServoNode, args, executor_class=EventsExecutor, table=SERVO_PARAMETERS,
               summary=__doc__.split('\n\n')[0]))


if __name__ == '__main__':
    main()

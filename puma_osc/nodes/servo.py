"""``servo``: the paper's servo level (100 Hz): joint states and dynamics in, torques out.

The node only converts messages to arrays, schedules and publishes. What each input decides
(the tick, the holds, the goal desk and its preconditions, the obstacles in force, lockstep's
answers, the lines to log) is ``puma_osc.control.servo_loop.ServoLoop``; one tick's
computation is ``puma_osc.control.rule`` (kinematics, the law of ``controller``,
F = Lambda u + Pi v + p (8), Gamma = J^T F (7), clipping); the parameters are the table
``puma_osc.control.servo_config.SERVO_PARAMETERS`` (config/servo.yaml). The gains, the
singularity thresholds and the time-outs can be changed live (``ros2 param set``); the other
parameters are read-only.

Publishes /joint_torques (stamped with the joint state it answers; ``publish_joint_torques``),
the same torques as std_msgs/Float64MultiArray on ``effort_command_topic`` if set (a ros2_control
JointGroupEffortController's command, in the order of ``effort_command_joints``:
``puma_osc.control.effort_command``, docs/ros2-control.md), /osc/state (every signal of every
tick, holds included) and /osc/goal_status (one JSON answer per goal received, and the stall
events of the obstacle avoidance: the goal's answer with ``event`` and ``detail``).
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
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from puma_osc.control.servo_config import SERVO_PARAMETERS, make_servo_config
from puma_osc.control.servo_loop import Answer, Log, Record, ServoLoop, Tick, Torque, Wait
from puma_osc.core import model as pm
from puma_osc.core import robot
from puma_osc.core.changes import PERIOD_S as CHANGE_PERIOD_S
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.core.stamps import stamp_to_ns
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
        self.cfg = cfg = make_servo_config(
            declare_table(self, SERVO_PARAMETERS, self._on_parameters))
        self.osm = OperationalSpaceModel(pm.build_model(), cfg.coords)
        self.dynamics_guard = TopicGuard(self, '/osc/dynamics', cfg.values['dynamics_source'])
        self.loop = loop = ServoLoop(self.osm, cfg, self.dynamics_guard.authority)
        self.rule, self.desk, self.dynamics = loop.rule, loop.desk, loop.dynamics
        self.wait_timer = None
        self.compute_us = collections.deque(maxlen=100_000)  # the last ~17 min at 100 Hz

        outputs = loop.outputs
        self.torque_pub = (counted_publisher(self, JointState, '/joint_torques',
                                             qos.JOINT_TORQUES)
                           if outputs.joint_torques else None)
        self.effort_pub = (counted_publisher(self, Float64MultiArray, outputs.topic,
                                             qos.JOINT_TORQUES) if outputs.topic else None)
        self.state_pub = counted_publisher(self, Float64MultiArray, '/osc/state', qos.STATE)
        self.status_pub = counted_publisher(self, String, '/osc/goal_status', qos.GOAL_STATUS)
        self.codec = JointStateCodec(robot.JOINT_NAMES)
        self.state_writer = StateWriter()
        # the newest joint state only: a servo that fell behind acts on the present, not on a
        # queue of states that are already old (docs/servo-level.md, Delay)
        self.create_subscription(JointState, '/joint_states', self._on_joint_state,
                                 qos.NEWEST_STATE, raw=True)
        self.dynamics_reader = DynamicsReader(self.osm.m)
        self.dynamics_guard.attach(self.create_subscription(
            Float64MultiArray, '/osc/dynamics', self._on_dynamics, qos.DYNAMICS, raw=True,
            event_callbacks=self.dynamics_guard.event_callbacks))
        self.create_subscription(PoseStamped, '/osc/goal', self._on_goal, qos.GOAL)
        self.create_subscription(MarkerArray, '/osc/obstacles', self._on_obstacles,
                                 qos.OBSTACLES_READER)
        self.create_timer(CHANGE_PERIOD_S, self._flush_changes)
        if cfg.lockstep:
            self.create_subscription(Clock, '/clock', self._on_clock, qos.CLOCK)
            self.create_timer(min(1.0, cfg.lockstep_state_timeout_s / 2), self._on_lockstep_watch)
        else:
            self.create_timer(cfg.period_s, self._on_timer)
        self.get_logger().info(
            f'servo: {cfg.controller}, {cfg.coords}, {cfg.rate_hz:g} Hz, {cfg.clock_mode}; '
            f'dynamics_timeout_s {cfg.dynamics_timeout_s * 1e3:g} ms, cond slow/hold '
            f'{cfg.cond_slow:g}/{cfg.cond_hold:g}; torques on {outputs.summary()}')

    @property
    def latest_state(self):
        """(sample, wall time received) of the newest joint state, or None."""
        return self.loop.latest_state

    @property
    def ticks(self) -> int:
        return self.loop.ticks

    def _on_parameters(self, values: dict, check_only: bool = False):
        """A live change (declare_table): refuse what the configuration refuses, else apply."""
        cfg = make_servo_config(values)
        if check_only:
            return
        self.cfg = cfg  # (declare_table logged the old and new values; from the next tick)
        self.loop.configure(cfg)

    # -- inputs: message -> arrays -> the loop --------------------------------------------

    @guarded
    def _on_dynamics(self, raw: bytes):
        if not self.dynamics_guard.allowed():
            return  # command authority: not from the parameter node alone
        try:
            dyn = self.dynamics_reader.read(raw)
        except InvalidInputError as e:
            self._send([Log('warning', f'rejected /osc/dynamics: {e}', 'bad_dynamics')])
            return
        self._send(self.loop.on_dynamics(dyn))

    @guarded
    def _on_joint_state(self, raw: bytes):
        try:
            sample = read_sample(self.codec, raw)  # (stamp_ns, q, qdot)
        except InvalidInputError as e:
            self._send(self.loop.bad_state(str(e)))
            return
        self._send(self.loop.on_state(sample, time.monotonic()))

    @guarded
    def _on_clock(self, msg: Clock):
        self.loop.on_clock(stamp_to_ns(msg.clock))

    def _now_ns(self) -> int:
        """The ROS clock [ns] (real time; lockstep measures on /clock in the loop)."""
        return self.get_clock().now().nanoseconds

    @guarded
    def _on_goal(self, msg: PoseStamped):
        p, o = msg.pose.position, msg.pose.orientation
        self._send(self.loop.on_goal(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                                     [p.x, p.y, p.z], [o.x, o.y, o.z, o.w]))

    @guarded
    def _on_obstacles(self, msg: MarkerArray):
        try:
            markers = markers_from_msg(msg)
        except InvalidInputError as e:
            self._send(self.loop.refuse_obstacles(e))
            return
        self._send(self.loop.on_obstacles(markers))

    # -- timers ---------------------------------------------------------------------------

    @guarded
    def _on_timer(self):
        self._send(self.loop.on_timer(time.monotonic()))

    @guarded
    def _on_wait_timeout(self):
        self._send(self.loop.on_wait_timeout())

    @guarded
    def _on_lockstep_watch(self):
        self._send(self.loop.on_lockstep_watch(time.monotonic()))

    def _flush_changes(self):
        self._send(self.loop.flush_changes(time.monotonic()))

    # -- the tick and the actions: arrays -> messages -------------------------------------

    def _tick(self, sample, dyn):
        """One tick on a joint-state sample (stamp_ns, q [rad], qdot [rad/s])."""
        t0 = time.perf_counter()
        if self._send(self.loop.tick(sample, dyn, time.monotonic(), self._now_ns())):
            self.compute_us.append((time.perf_counter() - t0) * 1e6)

    def _send(self, actions) -> bool:
        """Carry out the loop's actions in order; True if a torque was published."""
        commanded = False
        sent = None  # (stamp, age [s]) of the torque published in this batch
        for a in actions:
            kind = type(a)
            if kind is Record:
                age = sent[1] if sent is not None and sent[0] == a.out.stamp_ns else math.nan
                self.state_pub.publish(self.state_writer.serialize(a.out, a.goal_seq,
                                                                   a.obstacles, age))
            elif kind is Torque:
                if self.torque_pub is not None:
                    self.torque_pub.publish(self.codec.effort_message(a.stamp_ns, a.tau))
                if self.effort_pub is not None:
                    self.effort_pub.publish(Float64MultiArray(data=a.effort.tolist()))
                sent = (a.stamp_ns, self.loop.published(a.stamp_ns, self._now_ns()) * 1e-9)
                commanded = True
            elif kind is Log:
                self._say(a)
            elif kind is Answer:
                self.status_pub.publish(String(data=a.json))
            elif kind is Tick:
                self._tick(a.sample, a.dynamics)
            elif kind is Wait:
                self._wait(a.start)
        return commanded

    def _wait(self, start: bool):
        """Lockstep: the wall timer of the wait for a tick's dynamics on (True) or off."""
        if start and self.wait_timer is None:
            self.wait_timer = self.create_timer(self.cfg.lockstep_dynamics_wait_s,
                                                self._on_wait_timeout)
        elif not start and self.wait_timer is not None:
            self.destroy_timer(self.wait_timer)
            self.wait_timer = None

    def _say(self, line: Log):
        if line.throttle is not None and not self.throttle(line.throttle):
            return
        if line.level == 'info':  # (rclpy wants one severity per call site)
            self.get_logger().info(line.text)
        else:
            self.get_logger().warning(line.text)

    def on_shutdown(self):
        if self.compute_us:
            c = np.array(self.compute_us)
            self.get_logger().info(
                f'{self.loop.ticks} ticks ({self.loop.skipped_ticks} skipped: no new joint '
                f'state); compute per tick median {np.median(c):.0f} us, '
                f'p99 {np.percentile(c, 99):.0f} us')


def main(args=None):
    sys.exit(run(ServoNode, args, executor_class=EventsExecutor, table=SERVO_PARAMETERS,
               summary=__doc__.split('\n\n')[0]))


if __name__ == '__main__':
    main()

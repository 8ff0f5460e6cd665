"""The ``sim`` node: the PyBullet PUMA 560 (``sim_bridge.core.plant``) on ROS 2. The logic is
``sim_bridge.core.stepper.SimStepper``; this node converts, schedules and publishes.

Topics and services (docs/interfaces.md; QoS in ``puma_osc.ros.qos``):

* publishes ``/joint_states`` (q [rad], qdot [rad/s], effort applied in the last physics step
  [N m]; ``header.stamp`` = the time of the physics step it samples), ``/robot_description``
  once, ``/clock`` in lockstep, ``/sim/clearance`` beside each joint state while there are
  obstacles, ``/sim/stats`` (``sim_bridge.core.report``) every 1 / ``stats_rate_hz`` s.
* subscribes ``/joint_torques`` (sensor_msgs/JointState, stamp = that of the state it answers),
  and with ``effort_command_topic`` set that topic (std_msgs/Float64MultiArray, ``data`` in the
  order of ``joints``: the ros2_control effort convention), checked in
  ``sim_bridge.core.commands``, under the command authority (``puma_osc.ros.guard``: only
  ``commander``; an intruder puts the brakes on); ``/osc/obstacles`` (MarkerArray).
* service ``~/reset`` (std_srvs/Trigger): initial pose, at rest, brakes on.

Parameters: ``sim_bridge.core.config.SIM_PARAMETERS`` (config/sim.yaml, ``sim --help``),
read-only but for the payload attached during the run (``payload_attached_*``, live).
Clock modes: ``realtime``, a thread steps the physics paced by the wall clock; ``lockstep``,
all in the executor thread, tick by tick. The start gate (``start_subscribers``) holds the
first publication (and the real-time physics) until /joint_states has that many subscriptions.
"""

import threading
import time

from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from puma_osc.core import robot
from puma_osc.core.stamps import stamp_to_ns
from puma_osc.ros import qos
from puma_osc.ros.cdr import JointStateCodec, clock_message
from puma_osc.ros.guard import TopicGuard
from puma_osc.ros.markers import markers_from_msg
from puma_osc.ros.node import counted_publisher, declare_table, run
from puma_osc.ros.osc_msgs import encode_clearance
from puma_osc.ros.records import encode_record, ns_to_stamp_fields
from sim_bridge.core.commands import CommandRejected, torques_from_array, torques_from_command
from sim_bridge.core.config import (
    GATE_CHECK_PERIOD_S,
    LIVE,
    SIM_PARAMETERS,
    SYMBOLS,
    make_sim_config,
    parameters_line,
    startup_line,
)
from sim_bridge.core.obstacles import ObstacleWorld
from sim_bridge.core.plant import Plant
from sim_bridge.core.stepper import Outputs, SimStepper

"""The node's parameter table (docs/parameters.md is generated from it)."""


class SimNode(Node):
    """The simulated PUMA 560 on ROS 2 (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        values = declare_table(self, SIM_PARAMETERS,
                               on_change=lambda v, check_only=False: self.sim.live_change(
                                   v, check_only))
        self.cfg = cfg = make_sim_config(values)
        self.plant = Plant(cfg.plant)
        self._pub = {t: counted_publisher(self, m, t, q) for t, m, q in (
            ('/joint_states', JointState, qos.JOINT_STATES),
            ('/robot_description', String, qos.ROBOT_DESCRIPTION),
            ('/sim/clearance', Float64MultiArray, qos.CLEARANCE),
            ('/sim/stats', Float64MultiArray, qos.SIM_STATS),
            *((('/clock', Clock, qos.CLOCK),) if cfg.lockstep else ()))}
        with open(robot.urdf_path()) as f:
            self._pub['/robot_description'].publish(String(data=f.read()))
        self._codec = JointStateCodec(robot.JOINT_NAMES)
        self.get_logger().info(parameters_line(values))
        self.get_logger().info(startup_line(cfg, self.plant.armature))
        pub = self._pub
        self.sim = SimStepper(cfg, self.plant, ObstacleWorld(
            self.plant.physics_client, self.plant.robot_body), Outputs(
            state=lambda stamp_ns, s: pub['/joint_states'].publish(
                self._codec.state_message(stamp_ns, s.q, s.qdot, s.effort)),
            clearance=lambda stamp_ns, ids, c: pub['/sim/clearance'].publish(encode_clearance(
                stamp_ns, ids, c.distance, c.link, c.min_distance, c.contact)),
            clock=lambda stamp_ns: pub['/clock'].publish(clock_message(stamp_ns)),
            log=self._log, ros_now_ns=lambda: self.get_clock().now().nanoseconds,
            wall=time.monotonic, perf=time.perf_counter), {n: values[n] for n in LIVE})
        self._authorities = [self._guarded_subscription(
            '/joint_torques', JointState, self._on_command, qos.JOINT_TORQUES, raw=True)]
        if cfg.effort_command_topic:
            self._authorities.append(self._guarded_subscription(
                cfg.effort_command_topic, Float64MultiArray, self._on_effort_array,
                qos.JOINT_TORQUES, raw=False))
        self.create_subscription(MarkerArray, '/osc/obstacles', self._on_obstacles,
                                 qos.OBSTACLES_READER)
        self.create_service(Trigger, '~/reset', self._on_reset)
        if not self.sim.gate_opened:
            self.get_logger().info(f'start gate: holding the first publication until '
                                   f'/joint_states has {cfg.start_subscribers} matched '
                                   'subscriptions')
        if cfg.lockstep:
            if self.sim.gate_open(self._matched):
                self.sim.publish_tick()
            self.create_timer(cfg.lockstep_timer_s, self._on_lockstep_timer)
        else:
            self._stop = threading.Event()
            self._thread = threading.Thread(target=self.sim.run_realtime, name='sim_physics',
                                            daemon=True, args=(self._running, time.sleep))
        self.create_timer(cfg.report_period_s, self._report)
        self.create_timer(1.0 / cfg.stats_rate_hz, self._publish_stats)

    # -- plumbing ---------------------------------------------------------------------------

    def _guarded_subscription(self, topic, msg_type, callback, profile, raw):
        """A command subscription under the command authority (only ``commander``)."""
        guard = TopicGuard(self, topic, self.cfg.commander, self._on_authority)
        guard.attach(self.create_subscription(msg_type, topic, callback, profile, raw=raw,
                                              event_callbacks=guard.event_callbacks))
        return guard

    def _log(self, level: str, line: str):
        logger = self.get_logger()  # rclpy: one severity per call site
        if level == 'info':
            logger.info(line)
        elif level == 'warning':
            logger.warning(line)
        else:
            logger.error(line)

    def _matched(self) -> int:
        return self._pub['/joint_states'].get_subscription_count()

    def _refused(self) -> int:
        return sum(g.refused for g in self._authorities)

    # -- messages ---------------------------------------------------------------------------

    def _on_obstacles(self, msg: MarkerArray):
        self.sim.obstacles(lambda: markers_from_msg(msg))

    def _read_command(self, raw: bytes):
        """(tau [N m] in joint order, stamp_ns) of a serialized command: the servo's layout
        parsed directly (ros/cdr), any other through rclpy; every check either way."""
        fast = self._codec.parse_command(raw)
        if fast is not None:
            return torques_from_command(self._codec.names, fast[1]), fast[0]
        try:
            msg = deserialize_message(raw, JointState)
        except Exception as err:  # noqa: BLE001 - bytes that are no JointState
            raise CommandRejected('malformed', f'expected a sensor_msgs/JointState, got bytes '
                                               f'that do not deserialize ({err})') from None
        return torques_from_command(msg.name, msg.effort), stamp_to_ns(msg.header.stamp)

    def _on_command(self, raw: bytes):
        self.sim.command(lambda: self._read_command(raw), self._authorities[0].allowed())

    def _on_effort_array(self, msg: Float64MultiArray):
        self.sim.command(lambda: (torques_from_array(msg.data, self.cfg.joints), None),
                         self._authorities[1].allowed())

    def _on_authority(self, authority):
        """The verdict on a command topic changed: an intruder puts the brakes on now."""
        if not authority.allowed and authority.intruded:
            self.sim.intruder()

    def _on_reset(self, request, response):
        try:
            done = threading.Event()
            self.sim.reset(done)
            response.success = done.wait(2.0)
            response.message = 'initial pose, brakes on' if response.success else 'timed out'
        except Exception as err:  # noqa: B902 - a service call must not kill the node
            response.success = False
            response.message = f'{type(err).__name__}: {err}'
            self.get_logger().error(f'reset failed: {response.message}')
        return response

    # -- clocks -----------------------------------------------------------------------------

    def _on_lockstep_timer(self):
        try:
            self.sim.lockstep_timer(self._matched)
        except Exception as err:  # noqa: B902 - keep the loop alive, say why
            self.get_logger().error(f'lockstep timer: {type(err).__name__}: {err}',
                                    throttle_duration_sec=1.0)

    def on_start(self):
        """Start the physics thread (realtime; once the start gate is open)."""
        self.sim.restart_figures()
        if self.cfg.lockstep:
            return
        if self.sim.gate_open(self._matched):
            self._thread.start()
        else:
            self._gate_timer = self.create_timer(GATE_CHECK_PERIOD_S, self._on_gate_timer)

    def _on_gate_timer(self):
        # The EventsExecutor may run a timer event already queued after destroy_timer: start
        # the physics thread once only (a second start raised and killed the node).
        if self._gate_timer is not None and self.sim.gate_open(self._matched):
            self.destroy_timer(self._gate_timer)
            self._gate_timer = None
            self._thread.start()

    def _running(self) -> bool:
        return not self._stop.is_set() and self.context.ok()

    # -- figures ----------------------------------------------------------------------------

    def _publish_stats(self):
        """/sim/stats (``sim_bridge.core.report``), stamped with the sim's time; from the
        first joint state on (behind the start gate, like everything the sim sends)."""
        self.sim.flush_logs()
        if self.sim.published == 0:
            return
        try:
            f = self.sim.figures(window=True, authority_refused=self._refused())
            self._pub['/sim/stats'].publish(encode_record({
                'stamp': ns_to_stamp_fields(self.sim.now_ns()), **f.record_fields()}))
        except Exception as err:  # noqa: B902 - a statistics record must not stop the sim
            self.get_logger().error(f'/sim/stats: {type(err).__name__}: {err}',
                                    throttle_duration_sec=5.0)

    def _report(self):
        self.get_logger().info(self.sim.status_line(self._refused()))

    def on_shutdown(self):
        """Stop the physics thread, send the last /sim/stats and log the summary."""
        if not self.cfg.lockstep and self._thread.is_alive():
            self._stop.set()
            self._thread.join(5.0)
        self._publish_stats()
        self.sim.flush_logs()
        self.get_logger().info(self.sim.summary_line(self._refused()))
        self.plant.close()


def main(args=None):
    # EventsExecutor.spin() would not return on a signal in rclpy 7.1; run() spins once at a
    # time under its own signal handlers, so the summary is logged while the context is valid.
    return run(SimNode, args, executor_class=EventsExecutor, table=SIM_PARAMETERS,
               summary=__doc__.split('\n\n')[0], symbols=SYMBOLS)


if __name__ == '__main__':
    raise SystemExit(main())

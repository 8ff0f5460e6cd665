"""The ``sim`` node: the PyBullet PUMA 560 (``sim_bridge.core.plant``) on ROS 2.

Topics and services (contracts in docs/design.md, QoS in ``puma_osc.ros.qos``):

* publishes ``/joint_states`` (sensor_msgs/JointState): position [rad], velocity [rad/s],
  effort = torque applied at the joint during the last physics step [N m]; ``header.stamp`` =
  time of the sample. ``/robot_description`` (transient local) once; ``/clock`` in lockstep.
* subscribes ``/joint_torques`` (sensor_msgs/JointState, ``name`` + ``effort`` [N m], stamp =
  that of the state it answers; checks in ``sim_bridge.core.commands``): held until the next
  valid one, clipped to ``robot.TAU_MAX``.
* service ``~/reset`` (std_srvs/Trigger): initial pose, at rest, brakes on.
* subscribes ``/osc/obstacles`` (visualization_msgs/MarkerArray): static collision bodies
  (``sim_bridge.core.obstacles``); publishes ``/sim/clearance`` with every joint state while
  there is one.
* publishes ``/sim/stats`` (``sim_bridge.core.report``: the figures of the run, a last record at
  shutdown) every 1 / ``stats_rate_hz`` wall seconds from the first joint state on.

Parameters: the table ``sim_bridge.core.config.SIM_PARAMETERS`` (config/sim.yaml), read-only.

Clock modes: ``realtime``, a thread steps the physics paced by the wall clock
(``sim_bridge.core.realtime``) and publishes every ``physics_rate_hz / publish_rate_hz``
steps, stamped with the ROS clock; ``lockstep``, all in the executor thread, tick by tick
(``sim_bridge.core.lockstep``). Start gate: with ``start_subscribers`` N > 0 nothing is
published (and the realtime physics waits) until ``/joint_states`` has N matched
subscriptions. Brakes and watchdog: ``sim_bridge.core.watchdog``. Command authority
(``puma_osc.ros.guard``): commands count only while ``commander`` is the one publisher of
``/joint_torques``; an intruder puts the brakes on until it has left.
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
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.stamps import NS_PER_S as NS
from puma_osc.core.stamps import stamp_to_ns
from puma_osc.ros import qos
from puma_osc.ros.cdr import JointStateCodec, clock_message
from puma_osc.ros.guard import TopicGuard
from puma_osc.ros.markers import markers_from_msg
from puma_osc.ros.node import counted_publisher, declare_table, run
from puma_osc.ros.osc_msgs import encode_clearance
from puma_osc.ros.records import encode_record, ns_to_stamp_fields
from sim_bridge.core import lockstep, report
from sim_bridge.core.commands import CommandRejected, RejectLog, torques_from_command
from sim_bridge.core.config import (
    GATE_CHECK_PERIOD_S,
    SIM_PARAMETERS,
    make_sim_config,
    startup_line,
)
from sim_bridge.core.obstacles import ObstacleWorld
from sim_bridge.core.plant import Plant
from sim_bridge.core.realtime import Inbox, Pacer
from sim_bridge.core.watchdog import Brakes


class SimNode(Node):
    """The simulated PUMA 560 on ROS 2 (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        self.cfg = cfg = make_sim_config(declare_table(self, SIM_PARAMETERS))
        self.plant = Plant(cfg.plant)
        self._rejects = RejectLog(cfg.reject_log_period_s)
        self._published = 0
        self._pub = {t: counted_publisher(self, m, t, q) for t, m, q in (
            ('/joint_states', JointState, qos.JOINT_STATES),
            ('/robot_description', String, qos.ROBOT_DESCRIPTION),
            ('/sim/clearance', Float64MultiArray, qos.CLEARANCE),
            ('/sim/stats', Float64MultiArray, qos.SIM_STATS),
            *((('/clock', Clock, qos.CLOCK),) if cfg.lockstep else ()))}
        with open(robot.urdf_path()) as f:
            self._pub['/robot_description'].publish(String(data=f.read()))
        self._codec = JointStateCodec(robot.JOINT_NAMES)
        self._authority = TopicGuard(self, '/joint_torques', cfg.commander, self._on_authority)
        self._authority.attach(self.create_subscription(
            JointState, '/joint_torques', self._on_command, qos.JOINT_TORQUES, raw=True,
            event_callbacks=self._authority.event_callbacks))
        self._world = ObstacleWorld(self.plant.physics_client, self.plant.robot_body)
        self.create_subscription(MarkerArray, '/osc/obstacles', self._on_obstacles,
                                 qos.OBSTACLES_READER)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.get_logger().info(startup_line(cfg, self.plant.armature))
        self._t0_wall = time.perf_counter()
        self._reported = report.SimFigures()
        self._gate_opened = cfg.start_subscribers == 0
        if not self._gate_opened:
            self.get_logger().info(f'start gate: holding the first publication until '
                                   f'/joint_states has {cfg.start_subscribers} matched '
                                   'subscriptions')
        self._brakes = (Brakes(self.plant, cfg.command_timeout_ns, 'sim', 1.0 / NS,
                               cfg.command_timeout_s) if cfg.lockstep else  # sim time [ns]
                        Brakes(self.plant, cfg.command_timeout_s, 'wall', 1.0,
                               cfg.command_timeout_s))  # wall time [s]
        if cfg.lockstep:
            self._lockstep = lockstep.LockstepProtocol(
                cfg.period_ns, cfg.lockstep_republish_s, cfg.lockstep_timeout_s,
                time.monotonic())
            if self._gate_open():
                self._publish_tick()
            self.create_timer(cfg.lockstep_timer_s, self._on_lockstep_timer)
        else:
            self._pacer = Pacer(cfg.dt_ns / NS, cfg.max_catch_up_s)
            self._inbox = Inbox()
            self._stop = threading.Event()
            self._thread = threading.Thread(target=self._run_realtime, name='sim_physics',
                                            daemon=True)
        self.create_timer(cfg.report_period_s, self._report)
        self.create_timer(1.0 / cfg.stats_rate_hz, self._publish_stats)

    # -- common -----------------------------------------------------------------------------

    def _now_ns(self) -> int:
        """The sim's time [ns]: t_k in lockstep, the ROS clock in realtime."""
        return self._lockstep.t_k_ns if self.cfg.lockstep else self.get_clock().now().nanoseconds

    def _gate_open(self) -> bool:
        """True once /joint_states has ``start_subscribers`` matched subscriptions (then for
        ever: the gate only holds the first publication)."""
        if not self._gate_opened:
            matched = self._pub['/joint_states'].get_subscription_count()
            if matched >= self.cfg.start_subscribers:
                self._gate_opened = True
                self._t0_wall, self._reported = time.perf_counter(), report.SimFigures()
                self.get_logger().info(
                    f'start gate open: /joint_states has {matched} matched subscriptions '
                    f'(start_subscribers {self.cfg.start_subscribers}); first publication')
        return self._gate_opened

    def _publish_state(self, stamp_ns: int):
        s = self.plant.state()
        self._pub['/joint_states'].publish(
            self._codec.state_message(stamp_ns, s.q, s.qdot, s.effort))
        self._published += 1
        if len(self._world):
            c, began = self._world.clearance()
            self._pub['/sim/clearance'].publish(encode_clearance(
                stamp_ns, self._world.ids, c.distance, c.link, c.min_distance, c.contact))
            if began:
                self.get_logger().warning(f'contact: the arm touches an obstacle (distance '
                                          f'{c.min_distance * 1e3:.1f} mm, sim time '
                                          f'{stamp_ns / NS:.3f} s)')

    def _on_obstacles(self, msg: MarkerArray):
        # No message may kill the node: a bad one is refused and the bodies stay.
        try:
            now = self._now_ns()
            self._world.receive(markers_from_msg(msg), now)
            if self.cfg.lockstep:
                self._sync_obstacles(now)
        except InvalidInputError as err:
            self.get_logger().warning(f'rejected /osc/obstacles: {err}; the '
                                      f'{self._world.in_force()} obstacle(s) in force stay')
        except Exception as err:  # noqa: B902 - deliberately broad
            self.get_logger().error(f'/osc/obstacles: {type(err).__name__}: {err}')

    def _sync_obstacles(self, now_ns: int):
        obstacles = self._world.sync(now_ns)
        if obstacles is not None:
            self.get_logger().info(f'obstacles: {len(obstacles)} collision bodies '
                                   f'({", ".join(o.label for o in obstacles)})')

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
        # No message may kill the node: everything that goes wrong is a rejection.
        try:
            if not self._authority.allowed():
                return  # command authority: not from the commander alone (the guard counts)
            tau, stamp_ns = self._read_command(raw)
            if not self.cfg.lockstep:
                self._inbox.offer(tau, stamp_ns, time.perf_counter())
            elif self._lockstep.on_command(stamp_ns) == lockstep.ACCEPT:
                self._say(self._brakes.apply(tau, self.plant.step_count * self.cfg.dt_ns))
                self._advance()
        except CommandRejected as err:
            self._warn(self._rejects.note(err.reason, str(err), time.monotonic()))
        except Exception as err:  # noqa: B902 - deliberately broad
            self._warn(self._rejects.note('error', f'{type(err).__name__}: {err}',
                                         time.monotonic()))

    def _say(self, line: 'str | None'):
        if line:  # rclpy: one severity per call site
            self.get_logger().info(line)

    def _warn(self, line: 'str | None'):
        if line:
            self.get_logger().warning(line)

    def _on_authority(self, authority):
        """The verdict on /joint_torques changed: an intruder puts the brakes on now."""
        if authority.allowed or not authority.intruded:
            return
        if self.cfg.lockstep:
            self._brake_for_intruder()
        else:
            self._inbox.intruded()

    def _brake_for_intruder(self):
        self._warn(self._brakes.intruder(self.cfg.commander))

    def _on_reset(self, request, response):
        try:
            if self.cfg.lockstep:
                self._say(self._brakes.reset())
                self._advance()  # the answers to the old tick become stale
                response.success = True
            else:
                done = threading.Event()
                self._inbox.request_reset(done)
                response.success = done.wait(2.0)
            response.message = 'initial pose, brakes on' if response.success else 'timed out'
        except Exception as err:  # noqa: B902 - a service call must not kill the node
            response.success = False
            response.message = f'{type(err).__name__}: {err}'
            self.get_logger().error(f'reset failed: {response.message}')
        return response

    # -- lockstep ---------------------------------------------------------------------------

    def _publish_tick(self, republish: bool = False):
        stamp_ns = self._lockstep.t_k_ns
        if not republish:
            self._sync_obstacles(stamp_ns)
        self._pub['/clock'].publish(clock_message(stamp_ns))
        self._publish_state(stamp_ns)
        if not republish:
            self._lockstep.published(time.monotonic())

    def _advance(self):
        """Apply the held command for one control period and publish the next tick."""
        for _ in range(self.cfg.steps_per_tick):
            self._warn(self._brakes.check(self.plant.step_count * self.cfg.dt_ns))
            self.plant.step()
        self._lockstep.advance()
        self._publish_tick()

    def _on_lockstep_timer(self):
        try:
            if not self._gate_opened:
                if self._gate_open():
                    self._publish_tick()
                return
            event = self._lockstep.on_timer(time.monotonic())
            if event == lockstep.ADVANCE:
                if self._lockstep.timeout_worth_logging:
                    self.get_logger().warning(
                        f'lockstep: no answer to tick {self._lockstep.tick} (t = '
                        f'{self._lockstep.t_k_ns / NS:.3f} s) for {self.cfg.lockstep_timeout_s:g}'
                        f' s: advancing with the held command ({self._lockstep.timeouts} such '
                        'advances so far)')
                self._advance()
            elif event == lockstep.REPUBLISH:
                self._publish_tick(republish=True)
        except Exception as err:  # noqa: B902 - keep the loop alive, say why
            self.get_logger().error(f'lockstep timer: {type(err).__name__}: {err}',
                                    throttle_duration_sec=1.0)

    # -- realtime ---------------------------------------------------------------------------

    def on_start(self):
        """Start the physics thread (realtime; once the start gate is open)."""
        self._t0_wall, self._reported = time.perf_counter(), report.SimFigures()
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

    def _run_realtime(self):
        self._pacer.start(time.perf_counter())
        while not self._stop.is_set() and self.context.ok():
            now = time.perf_counter()
            wait = self._pacer.due(now)
            if wait > 0.0:
                time.sleep(wait)
                continue
            try:
                self._realtime_step(now)
            except Exception as err:  # noqa: B902 - the loop must survive, say why
                if not self.context.ok():
                    break  # shutting down: the publishers are gone
                self.get_logger().error(f'physics step: {type(err).__name__}: {err}',
                                        throttle_duration_sec=1.0)

    def _realtime_step(self, now: float):
        taken = self._inbox.take()
        if taken.reset is not None:
            self._say(self._brakes.reset())
            self._inbox.reset_done(self.get_clock().now().nanoseconds)
            taken.reset.set()
        elif taken.command is not None:
            self._say(self._brakes.apply(*taken.command))
        if taken.intruder:  # after a command taken before the intrusion was seen
            self._brake_for_intruder()
        if self._world.may_change():
            self._sync_obstacles(self.get_clock().now().nanoseconds)
        self._warn(self._brakes.check(now))
        self.plant.step()
        if self._pacer.steps % self.cfg.publish_every == 0:
            self._publish_state(self.get_clock().now().nanoseconds)

    # -- figures ----------------------------------------------------------------------------

    def _figures(self, max_lag_s: float) -> report.SimFigures:
        ls = self.cfg.lockstep
        src = self._lockstep if ls else self._inbox
        p = None if ls else self._pacer
        return report.SimFigures(
            overruns=p.overruns if p else 0, dropped_s=p.dropped_s if p else 0.0,
            late_steps=p.late if p else 0, max_lag_s=max_lag_s,
            watchdog_trips=self._brakes.watchdog.trips, brakes_on=self._brakes.watchdog.brakes_on,
            sim_time_s=(self._lockstep.t_k_ns if ls else p.steps * self.cfg.dt_ns) / NS,
            wall_s=time.perf_counter() - self._t0_wall, joint_states=self._published,
            commands_accepted=src.accepted, commands_stale=src.stale,
            commands_rejected=self._rejects.total, commands_refused=self._authority.refused,
            commands_clipped=self.plant.commands_clipped,
            lockstep_timeouts=self._lockstep.timeouts if ls else 0,
            lockstep_republished=self._lockstep.republished if ls else 0)

    def _counters(self, f: report.SimFigures) -> str:
        return report.counters_text(f, self._rejects.summary(), self.plant.clip_count.tolist())

    def _publish_stats(self):
        """/sim/stats (``sim_bridge.core.report``), stamped with the sim's time; from the
        first joint state on (behind the start gate, like everything the sim sends)."""
        if self._published == 0:
            return
        try:
            lag = 0.0 if self.cfg.lockstep else self._pacer.take_window()
            self._pub['/sim/stats'].publish(encode_record({
                'stamp': ns_to_stamp_fields(self._now_ns()),
                **self._figures(lag).record_fields()}))
        except Exception as err:  # noqa: B902 - a statistics record must not stop the sim
            self.get_logger().error(f'/sim/stats: {type(err).__name__}: {err}',
                                    throttle_duration_sec=5.0)

    def _report(self):
        f = self._figures(0.0 if self.cfg.lockstep else self._pacer.max_lag_s)
        self.get_logger().info(report.status_line(self.cfg.lockstep, f, self._reported,
                                                  self._counters(f), self.cfg.period_ns))
        self._reported = f

    def on_shutdown(self):
        """Stop the physics thread, send the last /sim/stats and log the summary."""
        if not self.cfg.lockstep and self._thread.is_alive():
            self._stop.set()
            self._thread.join(5.0)
        self._publish_stats()
        f = self._figures(0.0 if self.cfg.lockstep else self._pacer.max_lag_s)
        self.get_logger().info(report.summary_line(self.cfg.lockstep, f, self._counters(f),
                                                   self.cfg.period_ns))
        self.plant.close()


def main(args=None):
    # EventsExecutor.spin() would not return on a signal in rclpy 7.1; run() spins once at a
    # time under its own signal handlers, so the summary is logged while the context is valid.
    return run(SimNode, args, executor_class=EventsExecutor, table=SIM_PARAMETERS,
               summary=__doc__.split('\n\n')[0])


if __name__ == '__main__':
    raise SystemExit(main())

"""``parameter``: the paper's parameter-evaluation level (50 Hz).

Subscribes /joint_states and publishes /osc/dynamics: Lambda-hat, Pi-hat, p-hat (eqs. 1-6) of
the controller's *estimated* model at the configuration of one joint-state sample, stamped with
that sample's stamp. The estimate is the nominal model unless parameters set deliberate errors
(mass and inertia scale, payload estimate, rotor inertia on or off), a payload is declared, or
``adaptation`` is on: the level then learns the model from every joint state (q, qdot and the
effort, the torque applied) and evaluates the estimate (``puma_osc.core.parameter_level.
ModelLevel``). Each evaluation also publishes /osc/estimate: the estimate, its std, which
parameters are frozen (``puma_osc.ros.osc_msgs.ESTIMATE_FIELDS``).

Live: ``payload_mass``, ``payload_com``, ``payload_inertia`` declare a known payload (a bad one
is refused with the reason and nothing changes); the service ``~/reset_estimate``
(std_srvs/Trigger) forgets what was learnt and declared.

Parameters: ``puma_osc.core.parameter_level.PARAMETER_NODE_PARAMETERS`` (config/parameter.yaml);
all read-only (the model is built at start). Schedule: ``EvaluationSchedule`` of the same module
(realtime: the newest joint state on a wall timer at ``rate_hz``; lockstep: every stamp that is a
multiple of the period, once). A configuration where the model is singular or not defined is not
published (the servo then holds when its dynamics grow old) and is logged.

On the wire: in lockstep every joint state is a callback; in real time (1 kHz joint states, a
50 Hz level) the reader keeps the newest sample only, on a node of its own that no executor
spins (``REALTIME_READER_NODE``), and the timer takes it: a callback per joint state cost the
level a quarter of a core. With adaptation on the estimator needs every sample: that reader is
then as deep as /joint_states' QoS (100 samples, 0.1 s at 1 kHz) and the timer feeds every
sample waiting, oldest first, before it evaluates. The joint states are read raw, the sim's
layout parsed directly (``puma_osc.ros.cdr.JointStateCodec``; any other layout goes through
rclpy and ``read_joint_state``), and /osc/dynamics is published serialized (``RecordWriter``,
laid out as ``encode_dynamics`` lays it out); a lockstep re-send publishes the same bytes again.
"""

import struct
import sys

import numpy as np
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from puma_osc.core import robot
from puma_osc.core.errors import ConfigError, InvalidInputError, SingularConfigurationError
from puma_osc.core.parameter_level import (
    PARAMETER_NODE_PARAMETERS,
    PAYLOAD_PARAMETERS,
    REALTIME_READER_NODE,
    EvaluationSchedule,
    ModelLevel,
    declared_payload,
    make_parameter_config,
)
from puma_osc.core.stamps import ns_to_stamp_fields
from puma_osc.ros import qos
from puma_osc.ros.cdr import JointStateCodec, RecordWriter
from puma_osc.ros.joints import read_effort, read_sample
from puma_osc.ros.node import (
    Throttle,
    counted_publisher,
    declare_table,
    guarded,
    run,
    take_waiting,
)
from puma_osc.ros.osc_msgs import encode_dynamics, encode_estimate

NJ = len(robot.JOINT_NAMES)
_COUNT = struct.Struct('<I')


def _effort_offset(codec: JointStateCodec) -> int:
    """Where the efforts start in a joint state as the sim writes it (``state_message``): the
    last 8 n bytes, after their sequence's length and its padding to 8."""
    n = len(codec.names)
    return len(codec.state_message(0, np.zeros(n), np.zeros(n), np.zeros(n))) - 8 * n


def dynamics_writer(m: int) -> RecordWriter:
    """The serializer of /osc/dynamics records for m operational coordinates: the layout of
    ``encode_dynamics`` (stamp, q, x, Lambda, Pi, p, cond)."""
    template = encode_dynamics(0, np.zeros(6), np.zeros(m), np.zeros((m, m)),
                               np.zeros((m, m * (m + 1) // 2)), np.zeros(m), 0.0)
    return RecordWriter.like(template)


class ParameterNode(Node):
    """The 50 Hz level: joint state in, operational-space model out."""

    def __init__(self):
        super().__init__('parameter')
        self.cfg = cfg = make_parameter_config(
            declare_table(self, PARAMETER_NODE_PARAMETERS, self._on_parameters))
        self.level = ModelLevel(cfg)
        self.osm = self.level.osm
        self._payload = cfg.payload
        self.schedule = EvaluationSchedule(cfg.period_ns, cfg.clock_mode == 'lockstep')
        self.codec = JointStateCodec(robot.JOINT_NAMES)
        self.writer = dynamics_writer(self.osm.m)
        self.latest = None  # the newest joint-state sample (stamp_ns, q, qdot)
        self._effort_at = _effort_offset(self.codec)
        self.last_msg = None  # the last evaluation's /osc/dynamics, serialized
        self.evaluations = 0
        self.throttle = Throttle()
        self.pub = counted_publisher(self, Float64MultiArray, '/osc/dynamics', qos.DYNAMICS)
        self.estimate_pub = counted_publisher(self, Float64MultiArray, '/osc/estimate',
                                              qos.DYNAMICS)
        self.create_service(Trigger, '~/reset_estimate', self._on_reset)
        self.reader_node = None
        if cfg.clock_mode == 'realtime':
            self.reader_node = Node(REALTIME_READER_NODE, context=self.context,
                                    start_parameter_services=False, enable_rosout=False)
            self.reader = self.reader_node.create_subscription(
                JointState, '/joint_states', lambda _raw: None,
                qos.JOINT_STATES if cfg.adaptation else qos.NEWEST, raw=True)
            self.create_timer(1.0 / cfg.rate_hz, self._on_timer)
        else:
            self.create_subscription(JointState, '/joint_states', self._on_joint_state,
                                     qos.JOINT_STATES, raw=True)
        e = cfg.estimate
        self.get_logger().info(
            f'parameter level: {cfg.rate_hz:g} Hz, {cfg.clock_mode}, {cfg.coords} coordinates, '
            f'estimate: mass scale {e.mass_scale:g}, payload {e.payload_mass:g} kg, '
            f'rotor inertia {"on" if e.rotor_inertia else "off"}; adaptation '
            f'{"on" if cfg.adaptation else "off"}'
            + ('' if cfg.payload is None else f'; declared payload {cfg.payload[0]:g} kg'))

    def _on_parameters(self, values: dict, check_only: bool = False):
        """A live change of the declared payload: checked (ConfigError refuses it, nothing
        changed), then declared."""
        payload = declared_payload(values)  # raises ConfigError with the reason
        if check_only or payload == self._payload:
            return
        mass, com, inertia = payload if payload is not None else (0.0, [0.0] * 3, None)
        try:
            self.level.declare_payload(mass, com, inertia)
        except InvalidInputError as err:  # pragma: no cover - declared_payload checked it
            raise ConfigError(str(err)) from None
        self._payload = payload
        self.get_logger().info(f'payload declared: {mass:g} kg at {list(com)} m (tool frame)')

    def _on_reset(self, _request, response):
        self.level.reset()
        self._payload = None
        response.success = True
        response.message = ('estimate reset to the prior (' + ', '.join(PAYLOAD_PARAMETERS)
                            + ' keep their values until set again)')
        self.get_logger().info('estimate reset to the prior')
        return response

    def _read_effort(self, raw: bytes):
        """The effort of a serialized JointState [N m] (the sim's layout directly, any other
        through rclpy); None, with a throttled warning, if it has none."""
        at = self._effort_at
        if len(raw) >= at + 48 and _COUNT.unpack_from(raw, at - 8)[0] == NJ \
                and self.codec.parse(raw) is not None:
            tau = np.frombuffer(raw, '<f8', NJ, at)
        else:
            try:
                tau = read_effort(deserialize_message(raw, JointState))
            except InvalidInputError as e:
                if self.throttle('bad_effort'):
                    self.get_logger().warning(f'joint state not learnt from: {e}')
                return None
        if not np.isfinite(tau).all():
            if self.throttle('bad_effort'):
                self.get_logger().warning('joint state not learnt from: non-finite effort')
            return None
        return tau

    def _learn(self, raw: bytes, sample):
        """Feed one joint state to the estimator (adaptation on)."""
        tau = self._read_effort(raw)
        if tau is not None:
            stamp, q, qdot = sample
            self.level.feed(stamp, q, qdot, tau)

    def _read_state(self, raw: bytes):
        """(stamp_ns, q, qdot) of a serialized JointState (``read_sample``); None, and a
        throttled warning, if invalid."""
        try:
            return read_sample(self.codec, raw)
        except InvalidInputError as e:
            if self.throttle('bad_state'):
                self.get_logger().warning(f'ignored /joint_states: {e}')
            return None

    @guarded
    def _on_joint_state(self, raw: bytes):
        sample = self._read_state(raw)
        if sample is None:
            return
        if self.cfg.adaptation:
            self._learn(raw, sample)
        self.latest = sample
        self._act(self.schedule.on_state(sample[0]), sample)

    def _take_newest(self):
        """Real time: the newest valid sample the reader holds becomes ``latest``; with
        adaptation on every sample waiting goes to the estimator, oldest first."""
        learn = self.cfg.adaptation
        for raw, _ in take_waiting(self.reader):
            sample = self._read_state(raw)
            if sample is not None:
                if learn:
                    self._learn(raw, sample)
                self.latest = sample

    @guarded
    def _on_timer(self):
        self._take_newest()
        if self.latest is not None:
            self._act(self.schedule.on_evaluation_due(self.latest[0]), self.latest)

    def _act(self, what: str, sample):
        if what == 'resend':
            if self.last_msg is not None:
                self.pub.publish(self.last_msg)  # the sim re-published a state it waits on
        elif what == 'evaluate':
            self._evaluate(sample)

    def _evaluate(self, sample):
        stamp, q, qdot = sample
        self.last_msg = None
        self.estimate_pub.publish(encode_estimate(stamp, self.level.estimate_fields()))
        refused = self.level.refused_writes
        try:
            dyn = self.level.evaluate(q, qdot)
            if self.level.refused_writes != refused and self.throttle('refused_estimate'):
                self.get_logger().warning(
                    f'estimate not written into the model (the previous one kept): '
                    f'{self.level.last_refusal} ({self.level.refused_writes} so far)')
        except (InvalidInputError, SingularConfigurationError) as e:
            if self.throttle(type(e).__name__):
                self.get_logger().warning(
                    f'not publishing dynamics: {e} '
                    f'({self.throttle.counts[type(e).__name__]} so far)')
            return
        self.last_msg = self.writer.serialize_fields(
            (ns_to_stamp_fields(stamp), q, dyn.x, dyn.Lambda, dyn.Pi, dyn.p,
             dyn.condition_number))
        self.pub.publish(self.last_msg)
        self.evaluations += 1

    def on_shutdown(self):
        self.get_logger().info(f'{self.evaluations} evaluations published')

    def destroy_node(self):
        if self.reader_node is not None:
            self.reader_node.destroy_node()
        return super().destroy_node()


def main(args=None):
    sys.exit(run(ParameterNode, args, executor_class=EventsExecutor,
                 table=PARAMETER_NODE_PARAMETERS,
                 summary=__doc__.split('\n\n')[0]))


if __name__ == '__main__':
    main()

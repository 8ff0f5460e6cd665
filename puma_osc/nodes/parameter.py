"""``parameter``: the paper's parameter-evaluation level (50 Hz).

Subscribes /joint_states and publishes /osc/dynamics: Lambda-hat, Pi-hat, p-hat (eqs. 1-6) of
the controller's *estimated* model at the configuration of one joint-state sample, stamped with
that sample's stamp. The estimate is the nominal model unless parameters set deliberate errors
(mass and inertia scale, payload estimate, rotor inertia on or off).

Parameters: ``puma_osc.core.parameter_level.PARAMETER_NODE_PARAMETERS`` (config/parameter.yaml);
all read-only (the model is built at start). Schedule: ``EvaluationSchedule`` of the same module
(realtime: the newest joint state on a wall timer at ``rate_hz``; lockstep: every stamp that is a
multiple of the period, once). A configuration where the model is singular or not defined is not
published (the servo then holds when its dynamics grow old) and is logged.
"""

import sys

from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from puma_osc.core import model as pm
from puma_osc.core.errors import InvalidInputError, SingularConfigurationError
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.core.parameter_level import (
    PARAMETER_NODE_PARAMETERS,
    EvaluationSchedule,
    make_parameter_config,
)
from puma_osc.core.stamps import stamp_to_ns
from puma_osc.nodes.common import Throttle, counted_publisher, declare_table, run
from puma_osc.ros import qos
from puma_osc.ros.joints import read_joint_state
from puma_osc.ros.osc_msgs import encode_dynamics


class ParameterNode(Node):
    """The 50 Hz level: joint state in, operational-space model out."""

    def __init__(self):
        super().__init__('parameter')
        self.cfg = cfg = make_parameter_config(declare_table(self, PARAMETER_NODE_PARAMETERS))
        self.osm = OperationalSpaceModel(pm.build_model(cfg.estimate), cfg.coords,
                                         cond_max=cfg.cond_max)
        self.schedule = EvaluationSchedule(cfg.period_ns, cfg.clock_mode == 'lockstep')
        self.latest = None
        self.last_msg = None
        self.evaluations = 0
        self.throttle = Throttle()
        self.pub = counted_publisher(self, Float64MultiArray, '/osc/dynamics', qos.DYNAMICS)
        self.create_subscription(JointState, '/joint_states', self._on_joint_state,
                                 qos.JOINT_STATES)
        if cfg.clock_mode == 'realtime':
            self.create_timer(1.0 / cfg.rate_hz, self._on_timer)
        e = cfg.estimate
        self.get_logger().info(
            f'parameter level: {cfg.rate_hz:g} Hz, {cfg.clock_mode}, {cfg.coords} coordinates, '
            f'estimate: mass scale {e.mass_scale:g}, payload {e.payload_mass:g} kg, '
            f'rotor inertia {"on" if e.rotor_inertia else "off"}')

    def _on_joint_state(self, msg: JointState):
        self.latest = msg
        self._act(self.schedule.on_state(stamp_to_ns(msg.header.stamp)), msg)

    def _on_timer(self):
        if self.latest is not None:
            msg = self.latest
            self._act(self.schedule.on_evaluation_due(stamp_to_ns(msg.header.stamp)), msg)

    def _act(self, what: str, msg: JointState):
        if what == 'resend':
            if self.last_msg is not None:
                self.pub.publish(self.last_msg)  # the sim re-published a state it waits on
        elif what == 'evaluate':
            self._evaluate(msg)

    def _evaluate(self, msg: JointState):
        self.last_msg = None
        try:
            q, _ = read_joint_state(msg)
            dyn = self.osm.evaluate(q)
        except (InvalidInputError, SingularConfigurationError) as e:
            if self.throttle(type(e).__name__):
                self.get_logger().warning(
                    f'not publishing dynamics: {e} '
                    f'({self.throttle.counts[type(e).__name__]} so far)')
            return
        self.last_msg = encode_dynamics(stamp_to_ns(msg.header.stamp), q, dyn.x, dyn.Lambda,
                                        dyn.Pi, dyn.p, dyn.condition_number)
        self.pub.publish(self.last_msg)
        self.evaluations += 1

    def on_shutdown(self):
        self.get_logger().info(f'{self.evaluations} evaluations published')


def main(args=None):
    sys.exit(run(ParameterNode, args, executor_class=EventsExecutor))


if __name__ == '__main__':
    main()

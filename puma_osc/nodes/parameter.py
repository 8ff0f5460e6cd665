"""``parameter``: the paper's parameter-evaluation level (50 Hz).

Subscribes /joint_states and publishes /osc/dynamics: Lambda-hat, Pi-hat, p-hat (eqs. 1-6) of
the controller's *estimated* model at the configuration of one joint-state sample, stamped with
that sample's stamp. The estimate is the nominal model unless parameters set deliberate errors
(mass and inertia scale, payload estimate, rotor inertia on or off).

Schedule: ``realtime`` evaluates the newest joint state on a wall timer at ``rate_hz``;
``lockstep`` evaluates every joint state whose stamp is a multiple of 1 / ``rate_hz`` (once per
stamp), so the closed loop is deterministic. A configuration where the model is singular or not
defined is not published (the servo then holds when its dynamics grow old) and is logged.
"""

import sys

from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from puma_osc.core import model as pm
from puma_osc.core.errors import InvalidInputError, SingularConfigurationError
from puma_osc.core.opspace import COORDS, DEFAULT_COND_MAX, OperationalSpaceModel
from puma_osc.core.stamps import stamp_to_ns
from puma_osc.nodes.common import Throttle, counted_publisher, declare, run
from puma_osc.ros import qos
from puma_osc.ros.joints import read_joint_state
from puma_osc.ros.osc_msgs import encode_dynamics

CLOCK_MODES = ('realtime', 'lockstep')


class ParameterNode(Node):
    """The 50 Hz level: joint state in, operational-space model out."""

    def __init__(self):
        super().__init__('parameter')
        self.rate_hz = declare(self, 'rate_hz', 50.0,
                               'evaluation rate [Hz] (paper: 50 Hz, parameter level)',
                               lo=0.1, hi=1000.0)
        self.clock_mode = declare(self, 'clock_mode', 'realtime',
                                  'realtime: wall timer; lockstep: every stamp that is a '
                                  'multiple of the period', choices=CLOCK_MODES)
        coords = declare(self, 'coords', 'planar', 'operational coordinates', choices=COORDS)
        options = pm.ModelOptions(
            mass_scale=declare(self, 'estimate_mass_scale', 1.0,
                               'factor on link masses and inertias of the estimate [-]',
                               lo=0.01, hi=100.0),
            payload_mass=declare(self, 'estimate_payload_mass', 0.0,
                                 'payload the estimate assumes at the tool [kg]',
                                 lo=0.0, hi=50.0),
            rotor_inertia=declare(self, 'estimate_rotor_inertia', True,
                                  'include Jm G^2 in the estimate [bool]'),
        )
        cond_max = declare(self, 'cond_max', DEFAULT_COND_MAX,
                           'largest cond(J) for which the model is published [-]',
                           lo=1.0, hi=1e12)
        self.osm = OperationalSpaceModel(pm.build_model(options), coords, cond_max=cond_max)
        self.period_ns = int(round(1e9 / self.rate_hz))
        self.latest = None
        self.last_evaluated_ns = None
        self.last_msg = None
        self.evaluations = 0
        self.throttle = Throttle()
        self.pub = counted_publisher(self, Float64MultiArray, '/osc/dynamics', qos.DYNAMICS)
        self.create_subscription(JointState, '/joint_states', self._on_joint_state,
                                 qos.JOINT_STATES)
        if self.clock_mode == 'realtime':
            self.create_timer(1.0 / self.rate_hz, self._on_timer)
        self.get_logger().info(
            f'parameter level: {self.rate_hz:g} Hz, {self.clock_mode}, {coords} coordinates, '
            f'estimate: mass scale {options.mass_scale:g}, payload {options.payload_mass:g} kg, '
            f'rotor inertia {"on" if options.rotor_inertia else "off"}')

    def _on_joint_state(self, msg: JointState):
        self.latest = msg
        if self.clock_mode == 'lockstep':
            stamp = stamp_to_ns(msg.header.stamp)
            if stamp % self.period_ns == 0:
                self._evaluate(msg)

    def _on_timer(self):
        if self.latest is not None:
            self._evaluate(self.latest)

    def _evaluate(self, msg: JointState):
        stamp = stamp_to_ns(msg.header.stamp)
        if stamp == self.last_evaluated_ns:
            # Once per stamp. In lockstep the sim re-publishes a state while it waits (its
            # first one, or our answer, may have been lost to discovery): answer again.
            if self.clock_mode == 'lockstep' and self.last_msg is not None:
                self.pub.publish(self.last_msg)
            return
        self.last_evaluated_ns = stamp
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
        self.last_msg = encode_dynamics(stamp, q, dyn.x, dyn.Lambda, dyn.Pi, dyn.p,
                                        dyn.condition_number)
        self.pub.publish(self.last_msg)
        self.evaluations += 1

    def on_shutdown(self):
        self.get_logger().info(f'{self.evaluations} evaluations published')


def main(args=None):
    sys.exit(run(ParameterNode, args, executor_class=EventsExecutor))


if __name__ == '__main__':
    main()

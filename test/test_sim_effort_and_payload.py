"""The ``sim`` node over real DDS in its own process: torque commands in the ros2_control
convention (std_msgs/Float64MultiArray on ``effort_command_topic``) and the payload attached
during the run (live parameters)."""

import math
import signal

from graph import wait_for
import numpy as np
import pinocchio as pin
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
import test_sim_node
from test_sim_node import Peer, gravity

from puma_osc.core import robot
from puma_osc.core.model import ModelOptions, build_model
from puma_osc.ros import qos
from puma_osc.ros.joints import read_joint_state

pytestmark = pytest.mark.dds

peer, start_sim = test_sim_node.peer, test_sim_node.start_sim  # the fixtures
TOPIC = '/effort_controller/commands'
Q0 = robot.Q_PAPER_START


class States:
    """The latest /joint_states sample of the sim."""

    def __init__(self, peer: Peer):
        self.all = []
        peer.node.create_subscription(JointState, '/joint_states', self.all.append,
                                      qos.JOINT_STATES)

    @property
    def q(self) -> np.ndarray:
        return read_joint_state(self.all[-1])[0]

    @property
    def effort(self) -> np.ndarray:
        return np.array(self.all[-1].effort)


def _array(values) -> Float64MultiArray:
    return Float64MultiArray(data=[float(v) for v in values])


def test_a_float64multiarray_publisher_moves_the_arm(start_sim, peer):
    """Real time: gravity plus a push on joint 2, as Float64MultiArray in the reversed order
    of ``joints``, releases the brakes and moves joint 2 (and nothing else much)."""
    order = list(reversed(robot.JOINT_NAMES))
    sim = start_sim(effort_command_topic=TOPIC, joints='[' + ','.join(order) + ']')
    states = States(peer)
    pub = peer.node.create_publisher(Float64MultiArray, TOPIC, qos.JOINT_TORQUES)
    assert peer.spin_until(lambda: len(states.all) > 10, 30.0), sim.log()
    assert peer.spin_until(lambda: f'{peer.node.get_fully_qualified_name()} is the one '
                                   'publisher' in sim.log(), 10.0), sim.log()
    q_start = states.q

    def push():  # a PD around the start, with +40 N m on joint 2, in the order of `order`
        q, qdot = read_joint_state(states.all[-1])
        tau = gravity(q) - 30.0 * (q - q_start) - 10.0 * qdot
        tau[1] += 40.0
        pub.publish(_array(tau[::-1]))
        return abs(q[1] - q_start[1]) > 0.05

    assert peer.spin_until(push, 20.0), sim.log()
    assert 'brakes released by a valid command' in sim.log()
    assert np.max(np.abs(np.delete(states.q - q_start, 1))) < 0.05
    assert sim.stop(signal.SIGINT) == 0
    assert 'Traceback' not in sim.log()


def test_wrong_length_and_nan_are_refused_and_nothing_moves(start_sim, peer):
    """A command of 5 or 7 values, or with a NaN: refused with a warning naming the reason,
    counted; the brakes stay on, the arm stays where it is."""
    sim = start_sim(effort_command_topic=TOPIC)
    states = States(peer)
    pub = peer.node.create_publisher(Float64MultiArray, TOPIC, qos.JOINT_TORQUES)
    assert peer.spin_until(lambda: len(states.all) > 10, 30.0), sim.log()
    assert peer.spin_until(lambda: 'is the one publisher' in sim.log(), 10.0), sim.log()
    g = gravity(Q0)
    bad = (_array(g[:5]), _array(list(g) + [0.0]), _array([math.nan, *g[1:]]))
    sent = 0

    def send():
        nonlocal sent
        pub.publish(bad[sent % 3])
        sent += 1
        log = sim.log()
        return 'rejected command (length)' in log and 'rejected command (nonfinite)' in log
    assert peer.spin_until(send, 20.0), sim.log()
    peer.spin_for(0.2)
    log = sim.log()
    assert 'expected 6 efforts [N m] in the order of joints' in log
    assert 'brakes released' not in log
    np.testing.assert_allclose(states.q, Q0, rtol=0, atol=1e-9)
    assert sim.stop(signal.SIGINT) == 0
    assert 'Traceback' not in sim.log()


def _set(peer: Peer, client, name: str, value):
    v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)) \
        if not isinstance(value, list) else ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=value)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name,
                                                                           value=v)]))
    assert peer.spin_until(future.done, 10.0)
    return future.result().results[0]


def _gravity_with(mass: float, com) -> np.ndarray:
    model = build_model(ModelOptions(payload_mass=mass, payload_com=tuple(com)))
    return pin.computeGeneralizedGravity(model, model.createData(), Q0).copy()


def test_a_payload_attached_over_dds_changes_the_gravity_torque_as_pinocchio_says(start_sim,
                                                                                peer):
    """Braked at q_0 the published effort is the torque that holds the arm, g(q_0): with
    2 kg attached 0.1 m along the tool z it is Pinocchio's g(q_0) with that payload; released,
    g(q_0) again. A negative or NaN mass, a centre of mass 2 m away: refused, nothing
    changed."""
    sim = start_sim()
    states = States(peer)
    client = peer.node.create_client(SetParameters, '/sim/set_parameters')
    assert peer.spin_until(lambda: client.service_is_ready() and states.all, 30.0), sim.log()
    np.testing.assert_allclose(states.effort, gravity(Q0), rtol=0, atol=1e-6)
    com = [0.0, 0.0, 0.1]
    assert _set(peer, client, 'payload_attached_com', com).successful
    assert _set(peer, client, 'payload_attached_mass', 2.0).successful
    loaded = _gravity_with(2.0, com)
    assert np.max(np.abs(loaded - gravity(Q0))) > 1.0  # the payload is felt
    assert peer.spin_until(lambda: np.allclose(states.effort, loaded, rtol=0, atol=1e-6),
                           10.0), (states.effort, loaded, sim.log())
    for name, value in (('payload_attached_mass', -1.0), ('payload_attached_mass', math.nan),
                        ('payload_attached_com', [0.0, 0.0, 2.0])):
        result = _set(peer, client, name, value)
        assert not result.successful and name in result.reason, result.reason
    peer.spin_for(0.2)
    np.testing.assert_allclose(states.effort, loaded, rtol=0, atol=1e-6)
    assert _set(peer, client, 'payload_attached_mass', 0.0).successful
    assert peer.spin_until(lambda: np.allclose(states.effort, gravity(Q0), rtol=0, atol=1e-6),
                           10.0), sim.log()
    log = sim.log()
    assert 'parameters changed: payload_attached_mass 0.0 -> 2.0' in log
    assert 'none -> 2 kg at [0.0, 0.0, 0.1] m' in log
    assert wait_for(lambda: sim.stop(signal.SIGINT) == 0, 1.0)

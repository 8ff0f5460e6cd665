"""The servo's ros2_control effort command over real DDS (sim, parameter, servo in their own
processes; the test's subscriber stands in for a JointGroupEffortController).

The controller takes std_msgs/Float64MultiArray, ``data`` in the order of its ``joints``
parameter, on a reliable subscription (rclcpp's system-default QoS). Here the order is reversed,
so a servo that ignored ``effort_command_joints`` would fail.
"""

import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_nodes_graph import GOAL_DOWN, Graph, start_lockstep_move

from puma_osc.core import robot
from puma_osc.core.status import Status

pytestmark = pytest.mark.dds

TOPIC = '/effort_controller/commands'
JOINTS = tuple(reversed(robot.JOINT_NAMES))  # the controller's joints order
ORDER = [robot.JOINT_NAMES.index(n) for n in JOINTS]
CONTROLLER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20_000,
                            reliability=ReliabilityPolicy.RELIABLE)
SERVO = {'effort_command_topic': TOPIC, 'effort_command_joints': ','.join(JOINTS)}


def listen(g: Graph) -> dict:
    """The test's controller: every command on TOPIC, and every /joint_torques' efforts."""
    got = {'commands': [], 'layouts': [], 'joint_torques': []}

    def on_command(msg):
        got['commands'].append(tuple(msg.data))
        got['layouts'].append((len(msg.layout.dim), msg.layout.data_offset))

    def on_torque(msg):
        got['joint_torques'].append(tuple(msg.effort))

    g.peer.node.create_subscription(Float64MultiArray, TOPIC, on_command, CONTROLLER_QOS)
    g.peer.node.create_subscription(JointState, '/joint_torques', on_torque, CONTROLLER_QOS)
    return got


def check_commands(commands):
    """Six finite values each, an empty layout (the controller ignores it)."""
    assert commands
    data = np.array(commands)
    assert data.shape[1] == 6 and np.isfinite(data).all()


def test_lockstep_commands_equal_the_joint_torques_in_the_controllers_order(tmp_path):
    """Lockstep with both outputs on (the sim advances on /joint_torques): each command is the
    /joint_torques effort of the same tick, reversed as the joints parameter says."""
    g = start_lockstep_move('effort_lock', tmp_path, GOAL_DOWN, servo=SERVO)
    got = listen(g)

    def torques():
        return {tuple(np.array(e)[ORDER]) for e in got['joint_torques']}

    def enough():
        # the two topics reach this reader independently: stop at an instant when every
        # command received so far has its /joint_torques too (not between the two)
        if len(got['commands']) < 150 or len(got['joint_torques']) < 150:
            return False
        seen = torques()
        return all(c in seen for c in got['commands'])
    try:
        assert g.peer.spin_until(enough, 120.0), g.logs()
    finally:
        codes = g.stop()
    assert codes == {'sim': 0, 'servo': 0, 'parameter': 0}, g.logs()
    check_commands(got['commands'])
    assert set(got['layouts']) == {(0, 0)}
    seen = torques()
    assert all(c in seen for c in got['commands'])
    moving = np.array(got['commands'])
    assert np.ptp(moving, axis=0).max() > 1.0  # the move's torques change [N m]


def test_realtime_effort_only_publishes_no_joint_torques(tmp_path):
    """Real time with publish_joint_torques false: commands on TOPIC only (nothing on
    /joint_torques: the sim's watchdog brakes), each the tau of a tracking tick's record."""
    g = Graph('effort_rt', tmp_path, 'realtime', joint_states=False,
              servo={**SERVO, 'publish_joint_torques': 'false'})
    got = listen(g)
    try:
        for node in ('sim', 'parameter', 'servo'):
            g.start(node)
        assert g.peer.spin_until(lambda: len(got['commands']) >= 50, 60.0), g.logs()
        assert g.peer.node.count_publishers('/joint_torques') == 0
    finally:
        codes = g.stop()
    assert codes == {'sim': 0, 'servo': 0, 'parameter': 0}, g.logs()
    check_commands(got['commands'])
    assert got['joint_torques'] == []
    tracking = {tuple(np.array(r['tau'])[ORDER]) for r in g.peer.records
                if int(r['status'][0]) == Status.TRACKING}
    matched = [c for c in got['commands'] if c in tracking]
    # the peer's /osc/state reader may match after the command reader: the first few differ
    assert len(matched) >= len(got['commands']) - 10, (len(matched), len(got['commands']))
    assert 'torques on ' + TOPIC in g.procs['servo'].log()

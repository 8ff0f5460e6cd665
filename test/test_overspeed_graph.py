"""The over-speed monitor over DDS: the servo in its own process, this test as the plant. A
joint state whose tool speed is above 1.2 V_max, or whose joint speed is above the joint's
limit, holds the servo with the reason "over-speed" (status 7 on /osc/state, said once, no
torque published); slow joint states release it. Every wait is on messages and log lines."""

from builtin_interfaces.msg import Time
from graph import ContextNode, Proc
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from puma_osc.core import robot
from puma_osc.core.status import Status
from puma_osc.ros import qos
from puma_osc.ros.joints import joint_state_msg
from puma_osc.ros.osc_msgs import StateReader

pytestmark = pytest.mark.dds

FAILSAFE_S = 30.0
MS = 1_000_000


def test_the_servo_holds_for_over_speed_and_says_why(ros_env, tmp_path):
    servo = Proc('servo', ['servo', '--ros-args', '-p', 'coords:=spatial'], ros_env, tmp_path)
    peer = ContextNode(ros_env, 'overspeed_plant')
    try:
        states, torques, reader = [], [], StateReader()
        peer.node.create_subscription(Float64MultiArray, '/osc/state',
                                      lambda m: states.append(reader.read(m)), qos.STATE,
                                      raw=True)
        peer.node.create_subscription(JointState, '/joint_torques', torques.append,
                                      qos.JOINT_TORQUES)
        pub = peer.node.create_publisher(JointState, '/joint_states', qos.JOINT_STATES)
        n = [0]

        def send(qdot):
            now = peer.node.get_clock().now().nanoseconds
            sec, nsec = divmod(now, 10**9)
            pub.publish(joint_state_msg(Time(sec=sec, nanosec=nsec),
                                        position=robot.Q_PAPER_START, velocity=qdot))
            n[0] += 1

        def status_after(qdot, want: Status, log: str = '', count: int = 0) -> bool:
            """Send joint states (10 ms apart on the wall clock) until the servo's record
            says ``want`` (and its log holds ``log`` at least ``count`` times)."""
            def seen():
                send(qdot)
                return (bool(states) and int(states[-1]['status'][0]) == int(want)
                        and servo.log().count(log) >= count)
            return peer.spin_until(seen, FAILSAFE_S, check_period=0.01)

        assert status_after(np.zeros(6), Status.WAITING), servo.tail()  # no dynamics: waits
        fast_joint = np.zeros(6)
        fast_joint[5] = 1.1 * robot.QDOT_MAX[5]  # joint 6 above its limit (the tool point stays)
        assert status_after(fast_joint, Status.HOLD_OVERSPEED), servo.tail()
        assert peer.spin_until(lambda: 'over-speed: joint 6 at' in servo.log(), FAILSAFE_S)
        assert status_after(np.zeros(6), Status.WAITING), servo.tail()  # slow again: released
        # the servo logs at most one change of its state a second (core.changes): slow joint
        # states until the release has been logged, so that the next trip is logged as it comes
        assert status_after(np.zeros(6), Status.WAITING, log='no dynamics received yet', count=2)
        fast_tool = np.zeros(6)
        fast_tool[1] = 0.9 * robot.QDOT_MAX[1]  # joint 2 within its limit, the tool at ~1 m/s
        assert status_after(fast_tool, Status.HOLD_OVERSPEED)
        assert peer.spin_until(lambda: 'over-speed: tool' in servo.log(), FAILSAFE_S), servo.tail()
        assert '1.2 V_max' in servo.log() and torques == []
    finally:
        peer.close()
        servo.stop()

"""The servo node's wiring of its realtime triggers (in-process, no DDS traffic needed).

The grid itself (jitter, gaps, stamps going back) is tested without ROS in test_schedule.py;
here the node is built with rclpy initialised and nothing spinning, joint states with chosen
stamps are handed to its subscription callback and the ticks it takes are recorded.
"""

from builtin_interfaces.msg import Time
import numpy as np
import pytest
import rclpy
from rclpy.serialization import serialize_message

from puma_osc.core import robot
from puma_osc.nodes.servo import ServoNode
from puma_osc.ros.joints import joint_state_msg

pytestmark = pytest.mark.dds

MS = 1_000_000


def make_servo(env: dict, *params: str) -> ServoNode:
    """A ServoNode in its own domain with ``name:=value`` overrides; its ticks recorded."""
    args = ['--ros-args'] + [a for p in params for a in ('-p', p)]
    rclpy.init(args=args, domain_id=int(env['ROS_DOMAIN_ID']))
    node = ServoNode()
    ticks = []
    node._tick = lambda sample, dyn: ticks.append(sample[0])
    node.ticks_seen = ticks
    return node


@pytest.fixture
def servo(ros_env):
    node = make_servo(ros_env)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def feed(node, stamps_ns):
    for stamp in stamps_ns:
        sec, nsec = divmod(int(stamp), 10**9)
        msg = joint_state_msg(Time(sec=sec, nanosec=nsec), position=robot.Q_PAPER_START,
                              velocity=np.zeros(6))
        node._on_joint_state(serialize_message(msg))  # the subscription is raw


def test_default_trigger_is_the_joint_state(servo):
    assert servo.get_parameter('realtime_trigger').value == 'joint_state'
    assert servo.get_parameter('clock_mode').value == 'realtime'


def test_one_tick_per_period_on_the_stamp_grid(servo):
    """1 kHz samples for 1 s from t0: ticks at t0, t0 + 10 ms, ... (100 of them)."""
    t0 = 1_700_000_000 * 10**9 + 123 * MS
    feed(servo, [t0 + k * MS for k in range(1000)])
    assert servo.ticks_seen == [t0 + 10 * k * MS for k in range(100)]


def test_timer_trigger_takes_no_tick_from_the_subscription(ros_env):
    """realtime_trigger timer: joint states are only stored; the wall timer ticks."""
    node = make_servo(ros_env, 'realtime_trigger:=timer')
    try:
        feed(node, [10**10 + k * MS for k in range(100)])
        assert node.ticks_seen == []
        assert node.latest_state is not None
        node._on_timer()  # what the wall timer does: one tick on the latest sample
        assert node.ticks_seen == [10**10 + 99 * MS]
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_joint_state_trigger_timer_only_watches(servo):
    """With the joint-state trigger the wall timer takes no tick of its own."""
    feed(servo, [10**10])
    servo._on_timer()
    assert servo.ticks_seen == [10**10]

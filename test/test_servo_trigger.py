"""The servo's realtime trigger on joint states (in-process, no DDS traffic needed).

With ``realtime_trigger: joint_state`` the servo ticks on the first joint state at or after
each period boundary of the stamps, so the command answers a sample one transport old. The
node is built with rclpy initialised and nothing spinning; joint states with chosen stamps
are handed to its subscription callback and the ticks it takes are recorded.
"""

from builtin_interfaces.msg import Time
import numpy as np
import pytest
import rclpy

from puma_osc.core import robot
from puma_osc.nodes.servo import TRIGGER_SLACK_NS, ServoNode
from puma_osc.ros.joints import joint_state_msg

MS = 1_000_000


def make_servo(env: dict, *params: str) -> ServoNode:
    """A ServoNode in its own domain with ``name:=value`` overrides; its ticks recorded."""
    args = ['--ros-args'] + [a for p in params for a in ('-p', p)]
    rclpy.init(args=args, domain_id=int(env['ROS_DOMAIN_ID']))
    node = ServoNode()
    ticks = []
    node._tick = lambda msg, dyn: ticks.append(msg.header.stamp.sec * 10**9
                                               + msg.header.stamp.nanosec)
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
        node._on_joint_state(msg)


def test_default_trigger_is_the_joint_state(servo):
    assert servo.get_parameter('realtime_trigger').value == 'joint_state'
    assert servo.get_parameter('clock_mode').value == 'realtime'


def test_one_tick_per_period_on_the_stamp_grid(servo):
    """1 kHz samples for 1 s from t0: ticks at t0, t0 + 10 ms, ... (100 of them)."""
    t0 = 1_700_000_000 * 10**9 + 123 * MS
    feed(servo, [t0 + k * MS for k in range(1000)])
    assert servo.ticks_seen == [t0 + 10 * k * MS for k in range(100)]


def test_stamp_jitter_within_half_a_sample_keeps_the_grid(servo):
    """Samples +-0.4 ms off their millisecond still give one tick per 10 ms, none doubled."""
    rng = np.random.default_rng(3)
    t0 = 5 * 10**9
    stamps = [t0 + k * MS + int(rng.uniform(-0.4, 0.4) * MS) if k else t0 for k in range(500)]
    feed(servo, stamps)
    ticks = np.array(servo.ticks_seen)
    assert len(ticks) == 50
    assert np.all(np.abs(np.diff(ticks) - 10 * MS) <= 0.8 * MS + 1)
    assert TRIGGER_SLACK_NS < MS  # a sample half a millisecond early is the boundary's


def test_a_gap_resynchronises_and_stamps_going_back_restart(servo):
    """A 55 ms gap: the next sample ticks and the grid restarts there; a sim restarted with
    earlier stamps is followed too."""
    t0 = 10**10
    feed(servo, [t0 + k * MS for k in range(21)])  # ticks at 0, 10, 20 ms
    feed(servo, [t0 + (75 + k) * MS for k in range(21)])  # ticks at 75, 85, 95 ms
    assert servo.ticks_seen == [t0 + d * MS for d in (0, 10, 20, 75, 85, 95)]
    t1 = t0 - 10**9
    feed(servo, [t1 + k * MS for k in range(11)])
    assert servo.ticks_seen[-2:] == [t1, t1 + 10 * MS]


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

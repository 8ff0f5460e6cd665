"""Goals end up in the bag that ``record`` writes, with no help from bringup: from ``goal``,
and from a plain ``ros2 topic pub --once`` as Jazzy's ros2cli does it, given ``-w 2``; and the
recorder names a goal the servo answered that it did not get. Also the goal tool's input rules
and exit codes (no graph needed)."""

import json
import signal
import subprocess
import sys

from conftest import next_domain_id
from graph import Proc, command, wait_for
import pytest
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String
import yaml

from puma_osc.core.errors import InvalidInputError
from puma_osc.nodes import goal as goal_tool
from puma_osc.ros import bag, qos
from puma_osc.ros.paths import config_path

pytestmark = pytest.mark.dds

ACK_S = 60.0
"""[s] wall, a generous bound for a reliable writer's acknowledgements on a loaded machine."""

PAPER = yaml.safe_load(config_path('experiments', 'paper.yaml').read_text())
DOWN = PAPER['goals'][0]

# What `ros2 topic pub --once -w W --keep-alive K` does in Jazzy (ros2cli, ros2topic/verb/pub.py):
# a node with one publisher of the 'default' QoS profile (reliable, volatile, depth 10) waits,
# polling every 0.1 s, until the publisher has matched W subscriptions (W defaults to 1 with
# --once), publishes once (header stamp 'now' with expand_time_now), sleeps K seconds (default
# 0.1) and exits.
TOPIC_PUB_ONCE = """
import sys, time
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSPresetProfiles
wait, keep_alive, x, y, z = int(sys.argv[1]), float(sys.argv[2]), *map(float, sys.argv[3:6])
rclpy.init()
node = rclpy.create_node('topic_pub_once')
pub = node.create_publisher(PoseStamped, '/osc/goal', QoSPresetProfiles.get_from_short_key(
    'default'))
while pub.get_subscription_count() < wait:
    time.sleep(0.1)
msg = PoseStamped()
msg.header.frame_id = 'base_link'
msg.header.stamp = node.get_clock().now().to_msg()
msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
msg.pose.orientation.y = msg.pose.orientation.w = 0.7071067811865476
pub.publish(msg)
print(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, flush=True)
time.sleep(keep_alive)
node.destroy_node()
rclpy.shutdown()
"""


@pytest.fixture(scope='module')
def recorded_goals(tmp_path_factory):
    """A real-time graph with a recorder; a `goal` run, then a `ros2 topic pub --once -w 2`
    emulation; the bag and the outputs."""
    tmp = tmp_path_factory.mktemp('goals')
    env = {**__import__('os').environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_DOMAIN_ID': str(next_domain_id()), 'PYTHONUNBUFFERED': '1'}
    procs = {'record': Proc('record', ['record', '-o', str(tmp / 'bag')], env, tmp)}
    assert wait_for(lambda: 'record: recording' in procs['record'].log(), 20.0)
    procs['sim'] = Proc('sim', ['sim', '--ros-args', '-p', 'held_joints:=[1,4,6]'], env, tmp)
    for node in ('parameter', 'servo'):
        procs[node] = Proc(node, [node, '--ros-args', '--params-file',
                                  str(config_path(f'{node}.yaml'))], env, tmp)
    try:
        # as a user would: the graph is up (the recorder holds the servo's answers) before the
        # goals; the goals' own publishers are the tools' business
        for topic in ('/osc/goal_status', '/osc/state', '/joint_states'):
            assert wait_for(lambda t=topic: f'record: matched {t}, publishers: 1' in
                            procs['record'].log(), 30.0), procs['record'].log()
        sent = subprocess.run(
            [*command('goal'), '--xyz', *map(str, DOWN['xyz']), '--pitch', str(DOWN['pitch'])],
            env=env, capture_output=True, text=True, timeout=120)
        up = [str(DOWN['xyz'][0]), str(DOWN['xyz'][1]), '0.8790197058']
        pub = subprocess.run([sys.executable, '-c', TOPIC_PUB_ONCE, '2', '1.0', *up], env=env,
                             capture_output=True, text=True, timeout=120)
        # the servo's answer to the second goal: at its stop the servo waits until the
        # recorder has acknowledged it, and the recorder writes what it was delivered
        assert wait_for(lambda: 'goal 2 accepted' in procs['servo'].log()
                        or 'goal rejected' in procs['servo'].log(), 120.0), \
            procs['servo'].log()
    finally:
        codes = {name: procs[name].stop() for name in ('sim', 'servo', 'parameter', 'record')}
    return dict(bag=tmp / 'bag', goal=sent, pub=pub, codes=codes,
                record_log=(tmp / 'record.log').read_text())


def test_goal_and_topic_pub_once_are_in_the_bag(recorded_goals):
    """The goal tool's goal and the `ros2 topic pub --once -w 2` one are recorded on
    /osc/goal, and the servo's answers to both on /osc/goal_status."""
    r = recorded_goals
    assert r['goal'].returncode == 0, r['goal'].stdout + r['goal'].stderr
    assert r['pub'].returncode == 0, r['pub'].stderr
    assert set(r['codes'].values()) == {0}, r['codes']
    msgs = bag.read_topics(r['bag'], ['/osc/goal', '/osc/goal_status'])
    goals = {m.stamp_ns for m in msgs['/osc/goal']}
    answered = {json.loads(m.msg.data)['stamp_ns'] for m in msgs['/osc/goal_status']}
    assert int(r['pub'].stdout.split()[-1]) in goals
    assert len(goals) == 2 and answered == goals, (goals, answered)
    assert 'not in the bag' not in r['record_log']


def test_recorder_names_an_answered_goal_it_did_not_record(ros_env, tmp_path):
    """An answer on /osc/goal_status to a goal the bag does not hold: a warning at the stop and
    the stamp in the bag's custom_data goals_not_recorded."""
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = Node('fake_servo', context=context)
    try:
        status = node.create_publisher(String, '/osc/goal_status', qos.GOAL_STATUS)
        proc = Proc('record', ['record', '-o', str(tmp_path / 'bag')], ros_env, tmp_path)
        assert wait_for(lambda: 'record: matched /osc/goal_status, publishers: 1' in
                        proc.log(), 20.0), proc.log()
        status.publish(String(data=json.dumps({'stamp_ns': 123, 'accepted': True})))
        assert status.wait_for_all_acked(Duration(seconds=ACK_S))
        rc = proc.stop(signal.SIGINT)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert rc == 0
    log = proc.log_path.read_text()
    assert 'answered 1 goal(s) that are not in the bag (stamps [123] ns)' in log
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert json.loads(info['rosbag2_bagfile_information']['custom_data'][
        'goals_not_recorded']) == [123]


def test_waypoints_carry_their_own_tolerance_and_timeout():
    """A waypoint's tolerance [m] and timeout [s] are read; non-positive ones are refused."""
    wp = goal_tool.parse_waypoint({'xyz': [0.6, 0.0, 0.5], 'tolerance': 5e-4, 'timeout': 3})
    assert (wp.tolerance, wp.timeout) == (5e-4, 3.0)
    assert goal_tool.parse_waypoint({'xyz': [0.6, 0.0, 0.5]}).tolerance is None
    for bad in ({'tolerance': 0}, {'tolerance': -1e-3}, {'timeout': 0}, {'timeout': 'x'},
                {'tolerance': float('nan')}, {'speed': 1.0}):
        with pytest.raises(InvalidInputError):
            goal_tool.parse_waypoint({'xyz': [0.6, 0.0, 0.5], **bad})


def test_zero_tolerance_is_a_usage_error_not_a_default(tmp_path):
    """`--tolerance 0`, a sequence with tolerance 0 and a bad waypoint exit 2 (bad input),
    before any graph is needed; a rejected goal has its own code, 4."""
    assert goal_tool.EXIT_BAD_INPUT == 2 and goal_tool.EXIT_REJECTED == 4
    assert goal_tool.main(['--xyz', '0.6', '0', '0.5', '--tolerance', '0']) == 2
    seq = tmp_path / 'seq.yaml'
    seq.write_text('tolerance: 0\nwaypoints:\n  - {xyz: [0.6, 0.0, 0.5]}\n')
    assert goal_tool.main(['--sequence', str(seq)]) == 2
    seq.write_text('waypoints:\n  - {xyz: [0.6, 0.0, 0.5], timeout: -1}\n')
    assert goal_tool.main(['--sequence', str(seq)]) == 2
    help_text = ' '.join(goal_tool._parser().format_help().split())
    for text in ('2 usage error', '3 no servo', '4 rejected', 'ends a --sequence'):
        assert text in help_text, text

"""config/fastdds.xml: the participants' announcements, the writers' 50 ms heartbeat, and who
sets it.

With Fast DDS's default heartbeat (3 s) a reliable reader acknowledges the last samples only at
the next periodic heartbeat, so the nodes' wait at shutdown for their subscribers'
acknowledgements (nodes/common.wait_for_acks, at most 2 s) ran out on most lockstep runs.
"""

import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from puma_osc.experiment.bringup import ros_env
from puma_osc.ros.paths import DDS_PROFILE_VARIABLES, config_path, with_dds_profile

pytestmark = pytest.mark.dds

NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


def _seconds(element) -> float:
    return int(element.find(f'{NS}sec').text) + int(element.find(f'{NS}nanosec').text) * 1e-9


def test_the_profile_sets_the_participants_announcements_and_socket_buffers_only():
    root = ET.parse(config_path('fastdds.xml')).getroot()
    parts = root.findall(f'{NS}profiles/{NS}participant')
    assert len(parts) == 1 and parts[0].get('is_default_profile') == 'true'
    disc = parts[0].find(f'{NS}rtps/{NS}builtin/{NS}discovery_config')
    initial = disc.find(f'{NS}initialAnnouncements')
    assert int(initial.find(f'{NS}count').text) == 20
    assert _seconds(initial.find(f'{NS}period')) == 0.1
    assert _seconds(disc.find(f'{NS}leaseAnnouncement')) == 0.5
    assert [e.tag[len(NS):] for e in disc] == ['initialAnnouncements', 'leaseAnnouncement']
    rtps = parts[0].find(f'{NS}rtps')
    for size in ('sendSocketBufferSize', 'listenSocketBufferSize'):
        assert int(rtps.find(f'{NS}{size}').text) == 4 * 1024 * 1024
    assert [e.tag[len(NS):] for e in parts[0].iter()
            if e.tag[len(NS):] not in ('sec', 'nanosec', 'count', 'period')] == [
        'participant', 'rtps', 'sendSocketBufferSize', 'listenSocketBufferSize', 'builtin',
        'discovery_config', 'initialAnnouncements', 'leaseAnnouncement']


def test_the_profile_sets_the_default_writers_heartbeat_only():
    root = ET.parse(config_path('fastdds.xml')).getroot()
    writers = root.findall(f'{NS}profiles/{NS}data_writer')
    assert len(writers) == 1 and writers[0].get('is_default_profile') == 'true'
    assert _seconds(writers[0].find(f'{NS}times/{NS}heartbeatPeriod')) == 0.05
    # nothing but the heartbeat: every other QoS is the publishers' own
    assert [e.tag for e in writers[0].iter()] == [
        f'{NS}data_writer', f'{NS}times', f'{NS}heartbeatPeriod', f'{NS}sec', f'{NS}nanosec']


def test_bringup_and_the_tests_use_it_unless_a_profile_is_named():
    assert ros_env(environ={})[DDS_PROFILE_VARIABLES[0]] == str(config_path('fastdds.xml'))
    for var in DDS_PROFILE_VARIABLES:
        env = ros_env(environ={var: '/somewhere/mine.xml'})
        assert env[var] == '/somewhere/mine.xml'
        assert set(DDS_PROFILE_VARIABLES) & set(env) == {var}
    assert with_dds_profile({'FASTRTPS_DEFAULT_PROFILES_FILE': ' '})[
        'FASTRTPS_DEFAULT_PROFILES_FILE'] == str(config_path('fastdds.xml'))


SUBSCRIBER = r"""
import rclpy
from rclpy.qos import QoSProfile
from std_msgs.msg import UInt32
rclpy.init()
node = rclpy.create_node('ack_sub')
node.create_subscription(UInt32, '/ack_probe', lambda m: print(m.data, flush=True),
                         QoSProfile(depth=50))
try:
    rclpy.spin(node)
except BaseException:
    pass
"""

PUBLISHER = r"""
import sys, time, rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from std_msgs.msg import UInt32
rclpy.init()
node = rclpy.create_node('ack_pub')
pub = node.create_publisher(UInt32, '/ack_probe', QoSProfile(depth=50))
while pub.get_subscription_count() < 1:
    rclpy.spin_once(node, timeout_sec=0.05)
time.sleep(0.5)
for k in range(30):
    pub.publish(UInt32(data=k))
    time.sleep(0.003)
print('acked' if pub.wait_for_all_acked(Duration(seconds=float(sys.argv[1]))) else 'late')
"""


def test_a_reliable_writer_is_acknowledged_within_a_few_heartbeats(ros_env):
    # two processes (within one, Fast DDS delivers and acknowledges at once); 1 s = 20 of the
    # profile's heartbeats: with Fast DDS's own 3 s heartbeat this fails most times
    env = with_dds_profile({k: v for k, v in ros_env.items() if k not in DDS_PROFILE_VARIABLES})
    sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    try:
        r = subprocess.run([sys.executable, '-c', PUBLISHER, '1.0'], env=env,
                           capture_output=True, text=True, timeout=60)
    finally:
        sub.terminate()
        received = sub.communicate(timeout=30)[0]
    assert r.stdout.strip() == 'acked', r.stdout + r.stderr
    assert [int(x) for x in received.split() if x.isdigit()] == list(range(30))

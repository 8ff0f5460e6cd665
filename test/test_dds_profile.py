"""config/fastdds.xml: what its writers' heartbeat does (acknowledgements within a few of its
periods), and who sets it.

With Fast DDS's default heartbeat (3 s) a reliable reader acknowledges the last samples only at
the next periodic heartbeat, so the nodes' wait at shutdown for their subscribers'
acknowledgements (puma_osc.ros.node.wait_for_acks, at most ACK_TIMEOUT_S) ran out on most
lockstep runs.
"""

import subprocess
import sys
import xml.etree.ElementTree as ET

from graph import wait_for
import pytest

from puma_osc.experiment.bringup import ros_env
from puma_osc.experiment.process import Process
from puma_osc.ros.node import ACK_TIMEOUT_S
from puma_osc.ros.paths import DDS_PROFILE_VARIABLES, config_path, with_dds_profile

pytestmark = pytest.mark.dds

NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
FASTDDS_HEARTBEAT_S = 3.0
"""[s] Fast DDS's own default heartbeat period (what the profile replaces)."""
ACK_HEARTBEATS = 30
"""Heartbeat periods of the profile within which the samples must be acknowledged."""
MATCH_TIMEOUT_S = 60.0
"""[s] wall, a generous bound for discovery on a loaded machine (a failsafe only)."""


def _seconds(element) -> float:
    return int(element.find(f'{NS}sec').text) + int(element.find(f'{NS}nanosec').text) * 1e-9


def heartbeat_s() -> float:
    """[s] the default writer's heartbeat period of config/fastdds.xml."""
    root = ET.parse(config_path('fastdds.xml')).getroot()
    (writer,) = [w for w in root.findall(f'{NS}profiles/{NS}data_writer')
                 if w.get('is_default_profile') == 'true']
    return _seconds(writer.find(f'{NS}times/{NS}heartbeatPeriod'))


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
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import QoSProfile
from std_msgs.msg import UInt32
def on_matched(info):
    if info.current_count:
        print('matched', flush=True)
rclpy.init()
node = rclpy.create_node('ack_sub')
node.create_subscription(UInt32, '/ack_probe', lambda m: print(m.data, flush=True),
                         QoSProfile(depth=50),
                         event_callbacks=SubscriptionEventCallbacks(matched=on_matched))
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
sys.stdin.readline()  # the test's go: the subscriber has matched this writer too
for k in range(30):
    pub.publish(UInt32(data=k))
    time.sleep(0.003)
print('acked' if pub.wait_for_all_acked(Duration(seconds=float(sys.argv[1]))) else 'late')
"""


def test_a_reliable_writer_is_acknowledged_within_the_profiles_heartbeats(ros_env, tmp_path):
    """Two processes (within one, Fast DDS delivers and acknowledges at once): 30 samples are
    all delivered and acknowledged within ACK_HEARTBEATS of the profile's heartbeat periods.
    The bound is generous for a loaded machine, yet within the nodes' shutdown wait for
    acknowledgements and shorter than one heartbeat of Fast DDS's own (3 s), without which
    the profile makes no difference. The samples go out once both sides have matched (the
    writer its reader, the reader its writer): discovery is not what the bound measures."""
    bound = ACK_HEARTBEATS * heartbeat_s()
    assert bound <= ACK_TIMEOUT_S and bound < FASTDDS_HEARTBEAT_S, bound
    env = with_dds_profile({k: v for k, v in ros_env.items() if k not in DDS_PROFILE_VARIABLES})
    sub = Process('ack_sub', [sys.executable, '-c', SUBSCRIBER], env, tmp_path)
    pub = subprocess.Popen([sys.executable, '-c', PUBLISHER, str(bound)], env=env,
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: 'matched' in sub.log() or not sub.alive(), MATCH_TIMEOUT_S)
        assert 'matched' in sub.log(), sub.log()
        out, err = pub.communicate('go\n', timeout=60)
        # the samples acknowledged are in the subscriber; wait until it has printed them
        wait_for(lambda: len(_numbers(sub.log())) >= 30 or not sub.alive(), MATCH_TIMEOUT_S)
    finally:
        if pub.poll() is None:
            pub.kill()
            pub.wait()
        sub.stop()
    assert out.strip() == 'acked', out + err
    received = sub.log()
    assert _numbers(received) == list(range(30)), received


def _numbers(log: str) -> list:
    """The samples the subscriber printed, in order."""
    return [int(x) for x in log.split() if x.isdigit()]

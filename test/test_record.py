"""The ``record`` executable, in its own process over real DDS, against publishers in the test."""

import os
from pathlib import Path
import signal
import subprocess
import time

from builtin_interfaces.msg import Time
from conftest import next_domain_id
from graph import ContextNode, Proc, executable, wait_for
import pytest
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

from puma_osc.ros import bag, qos

pytestmark = pytest.mark.dds

ACK_S = 60.0
"""[s] wall, a generous bound for a reliable writer's acknowledgements on a loaded machine."""

N_JOINT_STATES = 300  # published at about RATE_HZ
N_STRINGS = 40
RATE_HZ = 300.0
MATCH_TIMEOUT_S = 60.0  # [s] wall, as bringup's: discovery on a loaded machine


def graph_env() -> dict:
    """Environment of one recording: loopback only, a domain id of its own."""
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(next_domain_id()),
               PYTHONUNBUFFERED='1')
    return env


class GraphNode(ContextNode):
    """An rclpy node of the test process on the recorder's domain, in a Context of its own."""

    def __init__(self, env: dict, name: str = 'record_test'):
        super().__init__(env, name)


def start_recorder(env: dict, log_dir: Path, out: Path, *args) -> Proc:
    proc = Proc('record', ['record', '-o', str(out), *args], env, log_dir)
    assert wait_for(lambda: 'record: recording' in proc.log() or not proc.alive(), 20.0), \
        proc.log()
    assert proc.alive(), proc.log()
    return proc


def wait_matched(proc: Proc, *topics):
    """Wait until the recorder says its reader of each topic has matched a publisher."""
    lines = [f'record: matched {t}, publishers: 1' for t in topics]
    assert wait_for(lambda: all(line in proc.log() for line in lines), MATCH_TIMEOUT_S), \
        proc.log()


def joint_state(k: int) -> JointState:
    msg = JointState()
    msg.header.stamp = Time(sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
    msg.name = [f'joint_{i}' for i in range(1, 7)]
    msg.position = [0.001 * k + i for i in range(6)]
    msg.velocity = [0.0] * 6
    msg.effort = [-0.5 * k] * 6
    return msg


@pytest.fixture(scope='module', params=[signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def recording(request, tmp_path_factory):
    """Record the default topics while the test publishes; stop the recorder with a signal."""
    tmp = tmp_path_factory.mktemp(request.param.name)
    env = graph_env()
    test = GraphNode(env)
    try:
        urdf = String(data='<robot name="puma560"/>')
        urdf_pub = test.node.create_publisher(String, '/robot_description', qos.ROBOT_DESCRIPTION)
        urdf_pub.publish(urdf)  # latched before the recorder exists
        js_pub = test.node.create_publisher(JointState, '/joint_states', qos.JOINT_STATES)
        status_pub = test.node.create_publisher(String, '/osc/goal_status', qos.GOAL_STATUS)
        out = tmp / 'bag'
        proc = start_recorder(env, tmp, out)
        wait_matched(proc, '/joint_states', '/osc/goal_status', '/robot_description')
        joint_states = [joint_state(k) for k in range(N_JOINT_STATES)]
        strings = [String(data=f'{{"stamp_ns": {k}, "accepted": true}}')
                   for k in range(N_STRINGS)]
        t_start = time.time_ns()
        every = N_JOINT_STATES // N_STRINGS
        for k, msg in enumerate(joint_states):
            js_pub.publish(msg)
            if k % every == 0 and k // every < N_STRINGS:
                status_pub.publish(strings[k // every])
            time.sleep(1.0 / RATE_HZ)
        for pub in (js_pub, status_pub, urdf_pub):
            assert pub.wait_for_all_acked(Duration(seconds=ACK_S)), 'not delivered'
        t_end = time.time_ns()
        hashes = {t: str(test.node.get_publishers_info_by_topic(t)[0].topic_type_hash)
                  for t in ('/joint_states', '/osc/goal_status')}
        rc = proc.stop(request.param)
    finally:
        test.close()
    return dict(out=out, rc=rc, log=proc.log_path.read_text(), t_start=t_start, t_end=t_end,
                published={'/joint_states': joint_states, '/osc/goal_status': strings,
                           '/robot_description': [urdf]},
                hashes=hashes)


def test_every_delivered_message_is_in_the_bag(recording):
    """Each message the recorder acknowledged before the signal is in the bag, once."""
    counts = bag.topic_counts(recording['out'])
    assert counts == {'/joint_states': N_JOINT_STATES, '/osc/goal_status': N_STRINGS,
                      '/robot_description': 1}, recording['log']


def test_recorder_exits_0_and_prints_one_count_line_per_topic(recording):
    """After the signal it exits 0 and prints ``<topic>: <count>`` for each subscribed topic."""
    assert recording['rc'] == 0, recording['log']
    lines = recording['log'].splitlines()
    assert f'/joint_states: {N_JOINT_STATES}' in lines
    assert f'/osc/goal_status: {N_STRINGS}' in lines
    assert '/robot_description: 1' in lines
    assert '/osc/state: 0' in lines


def test_stored_bytes_are_the_cdr_of_the_published_messages(recording):
    """The stored CDR (wire bytes) deserializes with rclpy to exactly the published message.

    Not compared with serialize_message byte for byte: that leaves alignment padding
    uninitialized, and the wire payload (as stored) ends padded to 4 bytes.
    """
    types = {'/joint_states': JointState, '/osc/goal_status': String,
             '/robot_description': String}
    with Reader(recording['out']) as reader:
        stored = {}
        for connection, _, data in reader.messages():
            stored.setdefault(connection.topic, []).append(bytes(data))
    for topic, messages in recording['published'].items():
        assert [deserialize_message(d, types[topic]) for d in stored[topic]] == messages, topic


def test_decoded_messages_match_and_log_times_are_receive_times(recording):
    """read_bag decodes the published content; log times lie within the publishing window."""
    grouped = bag.read_topics(recording['out'])
    joint_states = grouped['/joint_states']
    for sent, got in zip(recording['published']['/joint_states'], joint_states, strict=True):
        assert list(got.msg.name) == list(sent.name)
        assert list(got.msg.position) == list(sent.position)
        assert got.stamp_ns == sent.header.stamp.sec * 10**9 + sent.header.stamp.nanosec
    assert [m.msg.data for m in grouped['/osc/goal_status']] == \
        [m.data for m in recording['published']['/osc/goal_status']]
    times = [m.log_time_ns for m in joint_states]
    assert times == sorted(times)
    assert recording['t_start'] <= times[0] and times[-1] <= recording['t_end'] + 10**9


def test_metadata_yaml_has_counts_storage_mcap_and_offered_qos(recording):
    """metadata.yaml: version 9, storage mcap, right counts, types, Jazzy hashes, offered QoS."""
    info = yaml.safe_load((recording['out'] / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == N_JOINT_STATES + N_STRINGS + 1
    assert all(Path(f).suffix == '.mcap' for f in info['relative_file_paths'])
    assert (recording['out'] / info['relative_file_paths'][0]).is_file()
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert topics['/joint_states']['message_count'] == N_JOINT_STATES
    meta = {name: t['topic_metadata'] for name, t in topics.items()}
    assert meta['/joint_states']['type'] == 'sensor_msgs/msg/JointState'
    assert meta['/osc/goal_status']['type'] == 'std_msgs/msg/String'
    for topic, rihs01 in recording['hashes'].items():
        assert meta[topic]['type_description_hash'] == rihs01
    (urdf_qos,) = meta['/robot_description']['offered_qos_profiles']
    assert (urdf_qos['reliability'], urdf_qos['durability']) == ('reliable', 'transient_local')
    (js_qos,) = meta['/joint_states']['offered_qos_profiles']
    assert (js_qos['reliability'], js_qos['durability']) == ('reliable', 'volatile')
    assert all(t['serialization_format'] == 'cdr' for t in meta.values())


def test_a_burst_acknowledged_just_before_sigint_is_written_whole(ros_env, tmp_path):
    """Messages still queued in the recorder's reader when SIGINT comes are written too."""
    n = 400
    test = GraphNode(ros_env)
    try:
        deep = QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
        pub = test.node.create_publisher(JointState, '/osc/burst', deep)
        proc = start_recorder(ros_env, tmp_path, tmp_path / 'bag', '--topics', '/osc/burst')
        wait_matched(proc, '/osc/burst')
        for k in range(n):  # as fast as possible: faster than the recorder writes
            pub.publish(joint_state(k))
        assert pub.wait_for_all_acked(Duration(seconds=ACK_S)), 'not delivered'
        rc = proc.stop(signal.SIGINT)
    finally:
        test.close()
    assert rc == 0, proc.log_path.read_text()
    assert bag.topic_counts(tmp_path / 'bag') == {'/osc/burst': n}


def test_existing_output_directory_is_refused(ros_env, tmp_path):
    """An existing output directory is left alone: clear error, non-zero exit."""
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    r = subprocess.run([executable('record'), '-o', str(out)], env=ros_env,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode != 0
    assert 'exists' in r.stderr and str(out) in r.stderr
    assert [p.name for p in out.iterdir()] == ['keep.txt']


def test_all_adds_new_topics_with_their_offered_qos_and_stops_after_duration(ros_env, tmp_path):
    """--all subscribes a topic outside the system as offered (latched) and --duration ends it."""
    test = GraphNode(ros_env)
    try:
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = test.node.create_publisher(String, '/puma_test/latched', latched)
        pub.publish(String(data='latched before the recorder'))
        hidden = test.node.create_publisher(String, '/puma_test/_hidden', 10)
        proc = start_recorder(ros_env, tmp_path, tmp_path / 'bag', '--all', '--duration', '4')
        wait_matched(proc, '/puma_test/latched')
        hidden.publish(String(data='not recorded'))
        assert wait_for(lambda: not proc.alive(), 60.0), proc.log()
        rc = proc.stop()
    finally:
        test.close()
    log = proc.log_path.read_text()
    assert rc == 0, log
    assert 'record: added /puma_test/latched [std_msgs/msg/String]' in log
    messages = bag.read_topics(tmp_path / 'bag')
    assert [m.msg.data for m in messages['/puma_test/latched']] == ['latched before the recorder']
    assert '/puma_test/_hidden' not in messages
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    (topic,) = [t['topic_metadata'] for t in info['rosbag2_bagfile_information'][
        'topics_with_message_count'] if t['topic_metadata']['name'] == '/puma_test/latched']
    assert topic['offered_qos_profiles'][0]['durability'] == 'transient_local'


def test_use_sim_time_logs_messages_at_the_sim_clock(ros_env, tmp_path):
    """With --use-sim-time, log times come from /clock, not from the wall clock."""
    sim_ns = 1000 * 10**9
    test = GraphNode(ros_env)
    try:
        clock_pub = test.node.create_publisher(Clock, '/clock', qos.CLOCK)
        proc = start_recorder(ros_env, tmp_path, tmp_path / 'bag', '--use-sim-time',
                              '--topics', '/clock', '/osc/goal_status')
        wait_matched(proc, '/clock')
        # the recorder has two /clock readers (its time source and the recorded topic)
        assert wait_for(lambda: clock_pub.get_subscription_count() >= 2, MATCH_TIMEOUT_S)
        clock_pub.publish(Clock(clock=Time(sec=sim_ns // 10**9)))
        assert clock_pub.wait_for_all_acked(Duration(seconds=ACK_S))
        # The /clock sample is in both readers of the recorder now: the recorded one acknowledged
        # it, and its time source's (best effort) matched the writer in the same discovery step
        # and got the same delivery. A status publisher made only now matches later, so the
        # recorder prints that match in a pass of its executor that began after the sample had
        # arrived; in that pass its time source's subscription (the node's first) runs before
        # any reader it records. From that line on, every status it takes is logged at sim_ns.
        status_pub = test.node.create_publisher(String, '/osc/goal_status', qos.GOAL_STATUS)
        wait_matched(proc, '/osc/goal_status')
        assert wait_for(lambda: status_pub.get_subscription_count() >= 1, MATCH_TIMEOUT_S)
        for k in range(5):
            status_pub.publish(String(data=str(k)))
        assert status_pub.wait_for_all_acked(Duration(seconds=ACK_S))
        rc = proc.stop()
    finally:
        test.close()
    assert rc == 0, proc.log_path.read_text()
    status = bag.read_topics(tmp_path / 'bag')['/osc/goal_status']
    assert [m.log_time_ns for m in status] == [sim_ns] * 5
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert '/clock' in info['rosbag2_bagfile_information']['custom_data']['log_time']


def test_real_time_logs_the_dds_receive_time_and_sim_time_the_clock(ros_env):
    """Real time (no --use-sim-time): the log time is the sample's DDS receive time, not when
    the recorder's pass came round to it (PASS_S); with sim time it is the ROS clock (0 here:
    no /clock yet), whatever the receive time says."""
    from puma_osc.nodes.record import Recorder

    class Writer:
        def __init__(self):
            self.log_times = []

        def add_connection(self, topic, msgtype, **kwargs):
            return topic

        def write(self, connection, log_time_ns, data):
            self.log_times.append(log_time_ns)

    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    try:
        got = {}
        for sim in (False, True):
            writer = Writer()
            node = Recorder(writer, ['/joint_states'], False, sim, context=context)
            info = {'received_timestamp': 1_234_567_891, 'source_timestamp': 1_234_000_000}
            node._on_message('/joint_states', b'\x00' * 8, info)
            node._on_message('/joint_states', b'\x00' * 8, {'received_timestamp': 0})
            got[sim] = (node.dds_log_time, writer.log_times)
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert got[False][0] is True and got[False][1][0] == 1_234_567_891
    assert got[False][1][1] > 1_600_000_000 * 10**9  # no receive time: the system clock
    assert got[True][0] is False and got[True][1] == [0, 0]

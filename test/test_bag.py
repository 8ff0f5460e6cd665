"""puma_osc.ros.bag reads bags as ``ros2 bag record`` on Jazzy writes them (MCAP and sqlite3)."""

import numpy as np
import pytest
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from puma_osc.ros import bag

pytestmark = pytest.mark.pure

TS = get_typestore(Stores.ROS2_JAZZY)
INFINITE = QosTime(9223372036, 854775807)


def offered(durability=QosDurability.VOLATILE) -> Qos:
    """A publisher's offer as ``ros2 bag record`` stores it (history unknown, infinite times)."""
    return Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, durability, INFINITE, INFINITE,
               QosLiveliness.AUTOMATIC, INFINITE, False)


def joint_state(k: int):
    Time = TS.types['builtin_interfaces/msg/Time']
    Header = TS.types['std_msgs/msg/Header']
    return TS.types['sensor_msgs/msg/JointState'](
        header=Header(stamp=Time(sec=k // 1000, nanosec=(k % 1000) * 1_000_000), frame_id=''),
        name=[f'joint_{i}' for i in range(1, 7)], position=np.full(6, 0.1 * k),
        velocity=np.zeros(6), effort=np.arange(6, dtype=float))


def string(text: str):
    return TS.types['std_msgs/msg/String'](data=text)


T0 = 1_700_000_000_000_000_000  # [ns] log time of the first message


def write_like_ros2_bag(path, storage=StoragePlugin.MCAP, n=20):
    """A bag as ``ros2 bag record`` writes it: version 9, CDR from the typestore, offered QoS."""
    with Writer(path, version=9, storage_plugin=storage) as writer:
        js = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState', typestore=TS,
                                   offered_qos_profiles=[offered()])
        urdf = writer.add_connection(
            '/robot_description', 'std_msgs/msg/String', typestore=TS,
            offered_qos_profiles=[offered(QosDurability.TRANSIENT_LOCAL)])
        writer.write(urdf, T0, TS.serialize_cdr(string('<robot name="puma560"/>'),
                                                'std_msgs/msg/String'))
        for k in range(n):
            writer.write(js, T0 + (k + 1) * 1_000_000,
                         TS.serialize_cdr(joint_state(k), 'sensor_msgs/msg/JointState'))
    return path


# metadata.yaml as Jazzy's rosbag2 (yaml-cpp) writes it: key order, `custom_data: ~`, `_0` file.
JAZZY_METADATA = """rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: {duration}
  starting_time:
    nanoseconds_since_epoch: {start}
  message_count: {total}
  topics_with_message_count:
{topics}
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - {file}
  files:
    - path: {file}
      starting_time:
        nanoseconds_since_epoch: {start}
      duration:
        nanoseconds: {duration}
      message_count: {total}
  custom_data: ~
  ros_distro: jazzy
"""

JAZZY_TOPIC = """    - topic_metadata:
        name: {name}
        type: {type}
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: {durability}
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: {hash}
      message_count: {count}"""


def test_mcap_bag_of_ros2_bag_gives_every_message_decoded_in_order(tmp_path):
    """An MCAP bag (version 9) yields each message once, decoded, in log-time order."""
    path = write_like_ros2_bag(tmp_path / 'b')
    messages = list(bag.read_bag(path))
    assert [m.topic for m in messages] == ['/robot_description'] + ['/joint_states'] * 20
    assert [m.log_time_ns for m in messages] == [T0 + k * 1_000_000 for k in range(21)]
    assert messages[0].msg.data == '<robot name="puma560"/>'
    for k, m in enumerate(messages[1:]):
        assert list(m.msg.name) == [f'joint_{i}' for i in range(1, 7)]
        np.testing.assert_array_equal(m.msg.position, np.full(6, 0.1 * k))
        assert m.stamp_ns == k * 1_000_000
    topic, log_time_ns, msg = messages[1]  # unpacks as (topic, log time, message)
    assert (topic, log_time_ns) == ('/joint_states', T0 + 1_000_000)


def test_sqlite3_bag_reads_the_same_as_mcap(tmp_path):
    """A sqlite3 bag (``ros2 bag record -s sqlite3``) gives the same topics, times and data."""
    mcap = list(bag.read_bag(write_like_ros2_bag(tmp_path / 'm')))
    db3 = list(bag.read_bag(write_like_ros2_bag(tmp_path / 's', StoragePlugin.SQLITE3)))
    assert list((tmp_path / 's').glob('*.db3'))
    assert [(m.topic, m.log_time_ns, m.stamp_ns) for m in db3] == \
        [(m.topic, m.log_time_ns, m.stamp_ns) for m in mcap]
    np.testing.assert_array_equal(db3[-1].msg.position, mcap[-1].msg.position)
    assert bag.topic_counts(tmp_path / 's') == {'/joint_states': 20, '/robot_description': 1}


def test_jazzy_metadata_yaml_and_file_name_are_understood(tmp_path):
    """Jazzy's own metadata.yaml (custom_data ~, ros_distro jazzy, <name>_0.mcap) opens."""
    path = write_like_ros2_bag(tmp_path / 'rosbag2_2026_01_01-00_00_00', n=5)
    (path / f'{path.name}.mcap').rename(path / f'{path.name}_0.mcap')
    topics = '\n'.join(JAZZY_TOPIC.format(name=name, type=typ, durability=dur,
                                          hash=TS.hash_rihs01(typ), count=count)
                       for name, typ, dur, count in [
                           ('/robot_description', 'std_msgs/msg/String', 'transient_local', 1),
                           ('/joint_states', 'sensor_msgs/msg/JointState', 'volatile', 5)])
    (path / 'metadata.yaml').write_text(JAZZY_METADATA.format(
        duration=5_000_000, start=T0, total=6, topics=topics, file=f'{path.name}_0.mcap'))
    assert bag.topic_counts(path) == {'/joint_states': 5, '/robot_description': 1}
    assert bag.topic_types(path) == {'/joint_states': 'sensor_msgs/msg/JointState',
                                     '/robot_description': 'std_msgs/msg/String'}
    assert len(bag.read_topics(path)['/joint_states']) == 5


def test_topic_filter_and_grouping_by_topic(tmp_path):
    """``topics`` keeps only the named topics; read_topics groups them, empty lists included."""
    path = write_like_ros2_bag(tmp_path / 'b', n=7)
    assert {m.topic for m in bag.read_bag(path, ['/joint_states'])} == {'/joint_states'}
    grouped = bag.read_topics(path)
    assert {t: len(v) for t, v in grouped.items()} == {'/joint_states': 7,
                                                       '/robot_description': 1}
    assert [m.stamp_ns for m in grouped['/joint_states']] == [k * 1_000_000 for k in range(7)]


def test_bare_mcap_file_without_metadata_opens(tmp_path):
    """The storage file alone (metadata.yaml lost) still gives its messages."""
    path = write_like_ros2_bag(tmp_path / 'b', n=3)
    (path / 'metadata.yaml').unlink()
    assert len(list(bag.read_bag(path / 'b.mcap'))) == 4


def test_type_outside_jazzy_is_decoded_from_the_bags_definition(tmp_path):
    """A message type Jazzy does not have is decoded with the definition stored in the bag."""
    own = get_typestore(Stores.ROS2_JAZZY)
    own.register(get_types_from_msg('float64 gain\nstring label\n', 'puma_test/msg/Gain'))
    with Writer(tmp_path / 'b', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/gain', 'puma_test/msg/Gain', typestore=own)
        msg = own.types['puma_test/msg/Gain'](gain=2.5, label='k')
        writer.write(conn, T0, own.serialize_cdr(msg, 'puma_test/msg/Gain'))
    (message,) = bag.read_bag(tmp_path / 'b')
    assert (message.msg.gain, message.msg.label, message.stamp_ns) == (2.5, 'k', None)


def test_stamps_of_header_clock_and_record_messages():
    """stamp_ns reads header.stamp, Clock.clock and the (sec, nanosec) ``stamp`` of a record."""
    Time = TS.types['builtin_interfaces/msg/Time']
    clock = TS.types['rosgraph_msgs/msg/Clock'](clock=Time(sec=3, nanosec=20_000_000))
    Dim = TS.types['std_msgs/msg/MultiArrayDimension']
    layout = TS.types['std_msgs/msg/MultiArrayLayout'](
        dim=[Dim(label='q', size=2, stride=0), Dim(label='stamp', size=2, stride=2)],
        data_offset=0)
    record = TS.types['std_msgs/msg/Float64MultiArray'](
        layout=layout, data=np.array([0.5, 0.6, 12.0, 340_000_000.0]))
    assert bag.message_stamp_ns(joint_state(1500)) == 1_500_000_000
    assert bag.message_stamp_ns(clock) == 3_020_000_000
    assert bag.message_stamp_ns(record) == 12_340_000_000
    assert bag.message_stamp_ns(string('no stamp')) is None


def test_missing_bag_and_missing_topic_raise_bag_error(tmp_path):
    """A path without a bag or a topic not in the bag raises BagError naming what is there."""
    with pytest.raises(bag.BagError, match='no such bag'):
        bag.topic_counts(tmp_path / 'nothing')
    path = write_like_ros2_bag(tmp_path / 'b', n=1)
    with pytest.raises(bag.BagError, match="'/joint_states'"):
        list(bag.read_bag(path, ['/osc/state']))


def test_types_load_from_installed_msg_files_with_jazzys_hash():
    """register_from_share builds JointState and its dependencies from share/*/msg files."""
    store = get_typestore(Stores.EMPTY)
    assert bag.register_from_share(store, 'sensor_msgs/msg/JointState')
    assert {'sensor_msgs/msg/JointState', 'std_msgs/msg/Header',
            'builtin_interfaces/msg/Time'} <= set(store.fielddefs)
    assert store.hash_rihs01('sensor_msgs/msg/JointState') == \
        TS.hash_rihs01('sensor_msgs/msg/JointState')
    assert not bag.register_from_share(store, 'no_such_pkg/msg/Nothing')

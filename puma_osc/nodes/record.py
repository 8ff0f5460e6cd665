"""``record``: capture the system's topics into a rosbag2 bag (MCAP), bytes as received.

    record [-o OUT_DIR] [--topics T1 T2 ...] [--all] [--duration S] [--use-sim-time]

* Topics: by default every topic of ``docs/interfaces.md`` (Topics); ``--topics`` picks some
  (a topic outside the system is subscribed once it shows up on the graph); ``--all`` adds every
  topic the graph shows, looked up every ``DISCOVERY_PERIOD_S``.
* Subscriptions are raw (``raw=True``): the serialized CDR bytes are stored as received, never
  re-encoded. QoS: the profile of ``puma_osc.ros.qos`` for a system topic, else adapted to the
  publishers' offers as ``ros2 bag record`` does (reliable if all offer reliable, transient
  local if all offer it, e.g. a latched URDF); the reader keeps ``READER_DEPTH`` samples so a
  slow executor does not drop any.
* Bag: rosbag2 version 9, MCAP storage, written with ``rosbags.rosbag2.Writer``. Each topic's
  connection is made with its first message and stores the type name
  (``sensor_msgs/msg/JointState``), the definition and RIHS01 hash from rosbags' Jazzy
  typestore, and the publishers' offered QoS (what ``ros2 bag play`` re-offers).
* Log time = receive time on the node's ROS clock [ns] (the sim clock with ``--use-sim-time``
  or ``-p use_sim_time:=true``; 0 until the first ``/clock``).
* On SIGINT or SIGTERM (or after ``--duration`` wall seconds) it stops taking new topics, writes
  every message already delivered to its readers, closes the bag (``metadata.yaml``), prints
  one ``<topic>: <count>`` line per topic and exits 0. An existing output directory is refused
  (exit 1). One line ``record: recording ...`` says when the subscriptions are up, and
  ``record: matched <topic>, publishers: <n>`` each time a publisher connects or leaves (what
  a publisher sends after that line is recorded).
* Goals: the recorder keeps the stamps of the goals it recorded on ``/osc/goal`` and of the
  goals the servo answered on ``/osc/goal_status``. A goal that the servo answered but that is
  not in the bag (published before the recorder's reader and the goal's publisher had matched
  each other: a volatile message cannot reach a reader its writer did not know yet) is named in
  a warning at the stop and in the bag's ``custom_data`` (``goals_not_recorded``, JSON list of
  stamps [ns]). ``goal`` waits for every subscription it sees, and ``ros2 topic pub --once``
  needs ``-w 2 --keep-alive 1`` for a recorder to hold its goal (README).
* Gaps: the recorder follows each topic's publication sequence numbers
  (``puma_osc.core.gaps``; topics with one publisher, goals aside) and names every jump, i.e.
  samples it never got (a reliable KEEP_LAST writer dropped them before it could repair them,
  as after a cut link): one line at the stop per gap and the list in the bag's ``custom_data``
  (``gaps``: JSON list of {topic, first_missing, last_missing, missing, after_log_time_ns,
  before_log_time_ns}). ``delivery_ms`` in ``custom_data`` gives per topic the DDS delivery
  time (received minus source timestamp, both on the system clock) [ms]: n, p50, p99, max.
"""

import argparse
import collections
import datetime
import importlib
import json
import os
from pathlib import Path
import signal
import sys
import time

import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer

from puma_osc.core.gaps import GapTracker
from puma_osc.ros import qos
from puma_osc.ros.bag import jazzy_typestore, register_from_share
from puma_osc.ros.node import take_waiting
from puma_osc.ros.paths import with_dds_profile

# Topics of the system (docs/interfaces.md, Topics): type and the QoS its publisher offers.
SYSTEM_TOPICS = {
    '/joint_states': ('sensor_msgs/msg/JointState', qos.JOINT_STATES),
    '/joint_torques': ('sensor_msgs/msg/JointState', qos.JOINT_TORQUES),
    '/clock': ('rosgraph_msgs/msg/Clock', qos.CLOCK),
    '/robot_description': ('std_msgs/msg/String', qos.ROBOT_DESCRIPTION),
    '/osc/dynamics': ('std_msgs/msg/Float64MultiArray', qos.DYNAMICS),
    '/osc/estimate': ('std_msgs/msg/Float64MultiArray', qos.DYNAMICS),
    '/osc/state': ('std_msgs/msg/Float64MultiArray', qos.STATE),
    '/osc/goal': ('geometry_msgs/msg/PoseStamped', qos.GOAL),
    '/osc/goal_status': ('std_msgs/msg/String', qos.GOAL_STATUS),
    '/sim/stats': ('std_msgs/msg/Float64MultiArray', qos.SIM_STATS),
    '/osc/obstacles': ('visualization_msgs/msg/MarkerArray', qos.OBSTACLES),
    '/sim/clearance': ('std_msgs/msg/Float64MultiArray', qos.CLEARANCE),
}

TAKE_BATCH = 100
"""Messages a callback takes from each reader (Recorder._on_messages)."""
PASS_S = 0.005
"""[s] after a pass that wrote something the recorder lets the samples gather this long before
it waits again, and a callback takes what every reader holds. Each wait of the executor costs
~0.2 ms of Python here, and one wait per message starved the graph being recorded: at 1 kHz in
real time, and in lockstep, where the recorder took 1.1-1.3 ms of CPU per tick (0.25 ms so).
Log times: in real time each sample's DDS receive time (``received_timestamp``, the system
clock), not the time the pass came round to it; with sim time the ROS clock (from /clock) at
the pass, as any recorder of sim time has it when it takes the sample."""
READER_DEPTH = 20000
"""Samples each reader keeps while the executor is busy: 20 s at 1 kHz. The DDS threads go on
receiving while the Python executor stalls; a depth of 1000 lost 44 consecutive lockstep ticks
(3.5 s at ~300 ticks/s) when the recorder was starved on a loaded machine."""
DISCOVERY_PERIOD_S = 0.5  # [s] wall, graph look-up for --all and for topics not yet seen
SPIN_PERIOD_S = 0.1  # [s] longest wait before a signal is noticed
DRAIN_TIMEOUT_S = 2.0  # [s] longest time spent writing what the readers hold at shutdown
DRAIN_IDLE_PASSES = 3  # empty executor passes that mean the readers are drained
NS_PER_S = 1_000_000_000
GOAL_TOPICS = ('/osc/goal', '/osc/goal_status')
LATCHED_TOO = ('/osc/goal',)
"""Topics read by a second, TRANSIENT_LOCAL reader besides the volatile one: a goal tool writes
transient local (qos.GOAL_WRITER), so its goals reach the bag even when the recorder's side of
discovery completes after they were sent; a volatile writer (``ros2 topic pub``) matches only
the volatile reader. A sample both readers get (same source time stamp and sequence number) is
written once."""
SEEN_KEPT = 4096  # (source time stamp, sequence number) pairs remembered per topic
DELIVERY_KEPT = 200_000  # delivery times kept per topic (minutes at 1 kHz)


def default_output_dir(now: datetime.datetime | None = None) -> Path:
    """``bags/rosbag2_YYYY_MM_DD-HH_MM_SS`` (local time), like ``ros2 bag record``."""
    now = now or datetime.datetime.now()
    return Path('bags') / now.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def import_message_type(name: str):
    """``'sensor_msgs/msg/JointState'`` -> the Python message class."""
    package, kind, short = name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), short)


def _qos_time(duration) -> QosTime:
    sec, nsec = divmod(int(duration.nanoseconds), NS_PER_S)
    return QosTime(sec, nsec)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbags stores it in ``offered_qos_profiles``."""
    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               _qos_time(profile.deadline), _qos_time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)),
               _qos_time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def reader_qos(profile: QoSProfile, depth: int = READER_DEPTH) -> QoSProfile:
    """Reader QoS for a publisher offering ``profile``: its reliability and durability, deeper.

    KEEP_LAST with at least ``depth`` samples, so a busy executor loses nothing.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(int(profile.depth), depth),
                      reliability=profile.reliability, durability=profile.durability)


def adapted_qos(offers) -> QoSProfile:
    """Reader QoS compatible with every offered profile (the rule of ``ros2 bag record``)."""
    reliable = all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


def is_hidden(topic: str) -> bool:
    """A topic with a name part starting with ``_`` (not recorded by ``--all``)."""
    return any(part.startswith('_') for part in topic.split('/'))


class Recorder(Node):
    """Raw subscriptions that write every received message to a rosbag2 writer."""

    def __init__(self, writer: Writer, topics, discover_all: bool, use_sim_time: bool,
                 **node_kwargs):
        overrides = [Parameter('use_sim_time', value=True)] if use_sim_time else []
        super().__init__('record', parameter_overrides=overrides, **node_kwargs)
        self._writer = writer
        self.dds_log_time = not use_sim_time  # real time: DDS receive times (PASS_S)
        self._typestore = jazzy_typestore()
        self._discover_all = discover_all
        self._wanted = set(topics)  # outside the system: subscribed once seen on the graph
        self._subs = {}  # topic -> (subscription, type name, offered QoS if none is reported)
        self._extra = {}  # topic -> the further subscriptions of a LATCHED_TOO topic
        self._seen = {}  # topic -> the (source stamp, sequence) pairs written (LATCHED_TOO)
        self._connections = {}
        self._counts = {}
        self._skipped = set()
        self.received = 0  # callbacks run (the drain at shutdown watches it)
        self.goal_stamps = set()  # [ns] of the goals recorded on /osc/goal
        self.answered_stamps = set()  # [ns] of the goals the servo answered
        self.gaps = GapTracker()
        self.matched_publishers = {}  # topic -> matched publishers (the last matched event)
        self.delivery_ns = {}  # topic -> received minus source timestamps [ns]
        for topic in sorted(self._wanted & SYSTEM_TOPICS.keys()):
            msgtype, offered = SYSTEM_TOPICS[topic]
            self._subscribe(topic, msgtype, reader_qos(offered), offered)
        self._timer = self.create_timer(DISCOVERY_PERIOD_S, self._discover)

    @property
    def topics(self) -> list:
        return sorted(self._subs)

    @property
    def waiting_for(self) -> list:
        return sorted(self._wanted - self._subs.keys())

    def _subscribe(self, topic: str, msgtype: str, profile: QoSProfile, offered: QoSProfile):
        if msgtype not in self._typestore.fielddefs and not register_from_share(
                self._typestore, msgtype):
            self._skip(topic, f'type {msgtype} has no definition in the Jazzy typestore '
                       'nor an installed .msg file')
            return False
        try:
            msg_class = import_message_type(msgtype)
        except (ImportError, AttributeError, ValueError) as err:
            self._skip(topic, f'type {msgtype} cannot be imported ({err})')
            return False
        if topic in LATCHED_TOO:
            subs = []
            self._seen[topic] = collections.OrderedDict()
            for durability, tag in ((profile.durability, ''),
                                    (DurabilityPolicy.TRANSIENT_LOCAL, ' (transient local)')):
                p = QoSProfile(history=profile.history, depth=profile.depth,
                               reliability=profile.reliability, durability=durability)
                subs.append(self.create_subscription(
                    msg_class, topic,
                    lambda data, info, topic=topic: self._on_message_once(topic, data, info),
                    p, raw=True, event_callbacks=SubscriptionEventCallbacks(
                        matched=lambda i, topic=topic, tag=tag: self._on_matched(topic, i, tag),
                        incompatible_qos=lambda _: None)))  # a volatile writer: expected
            sub = subs[0]
            self._extra[topic] = subs[1:]
        else:
            sub = self.create_subscription(
                msg_class, topic,
                lambda data, info, topic=topic: self._on_messages(topic, data, info),
                profile, raw=True, event_callbacks=SubscriptionEventCallbacks(
                    matched=lambda info, topic=topic: self._on_matched(topic, info)))
        self._subs[topic] = (sub, msgtype, offered)
        self._counts[topic] = 0
        return True

    def _skip(self, topic: str, reason: str):
        if topic not in self._skipped:
            self._skipped.add(topic)
            self.get_logger().warning(f'not recording {topic}: {reason}')

    def _discover(self):
        """Subscribe to topics that appeared on the graph (all of them with --all)."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._skipped:
                continue
            if not (topic in self._wanted or (self._discover_all and not is_hidden(topic))):
                continue
            offers = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            if not offers:
                continue  # only subscribers so far: wait for a publisher to adapt to
            if len(types) > 1:
                self._skip(topic, f'it has several types {types}')
                continue
            if topic in SYSTEM_TOPICS and SYSTEM_TOPICS[topic][0] == types[0]:
                msgtype, offered = SYSTEM_TOPICS[topic]
                profile = reader_qos(offered)
            else:
                msgtype, offered, profile = types[0], offers[0], adapted_qos(offers)
            if self._subscribe(topic, msgtype, profile, offered):
                print(f'record: added {topic} [{msgtype}]', flush=True)

    def _on_matched(self, topic: str, info, tag: str = ''):
        """Say when a publisher connects or leaves: from then on its messages are received."""
        if not tag:
            self.matched_publishers[topic] = int(info.current_count)
        print(f'record: matched {topic}{tag}, publishers: {info.current_count}', flush=True)

    def _on_message_once(self, topic: str, data: bytes, info: dict):
        """A message of a LATCHED_TOO topic: written unless the other reader had it."""
        key = (info.get('source_timestamp'), info.get('publication_sequence_number'))
        seen = self._seen[topic]
        if key in seen:
            self.received += 1
            return
        seen[key] = None
        if len(seen) > SEEN_KEPT:
            seen.popitem(last=False)
        self._on_message(topic, data)

    def _on_messages(self, topic: str, data: bytes, info: dict):
        """A message, then what every reader already holds (at most TAKE_BATCH each).

        The executor runs one callback per message, at ~300 us of CPU each here (its wait set,
        its task); taking the rest straight from the subscriptions (as the executor's own
        _take_subscription does) costs a tenth of that, and with PASS_S between passes the
        recorder no longer starves the graph it records on two cores."""
        self._on_message(topic, data, info)
        for other in self._subs:  # every reader (the latched ones by their own callbacks)
            if other not in LATCHED_TOO:
                self._take(other)

    def _take(self, topic: str):
        """Write what the topic's reader holds, at most TAKE_BATCH messages."""
        for data, info in take_waiting(self._subs[topic][0], TAKE_BATCH):
            self._on_message(topic, data, info)

    def _on_message(self, topic: str, data: bytes, info=None):
        received = info.get('received_timestamp') if (self.dds_log_time and info) else None
        log_time_ns = int(received) if received else self.get_clock().now().nanoseconds
        self.received += 1
        if info is not None:
            self._follow(topic, info, log_time_ns)
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._connect(topic)
        self._writer.write(connection, log_time_ns, data)
        self._counts[topic] += 1
        if topic in GOAL_TOPICS:
            self._note_goal(topic, data)

    def _note_goal(self, topic: str, data: bytes):
        """Keep the stamp of a recorded goal, or of a goal the servo answered."""
        try:
            msg = deserialize_message(data, import_message_type(SYSTEM_TOPICS[topic][0]))
            if topic == '/osc/goal':
                self.goal_stamps.add(msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec)
            else:
                self.answered_stamps.add(int(json.loads(msg.data)['stamp_ns']))
        except Exception:  # noqa: BLE001 - not a goal or answer of ours: nothing to check
            pass

    def _follow(self, topic: str, info: dict, log_time_ns: int):
        """Sequence numbers (gaps) and delivery times of a topic's samples."""
        seq = info.get('publication_sequence_number')
        if seq is not None and topic not in LATCHED_TOO:
            self.gaps.note(topic, int(seq), log_time_ns,
                           self.matched_publishers.get(topic, 1))
        sent, got = info.get('source_timestamp'), info.get('received_timestamp')
        if sent and got:
            kept = self.delivery_ns.setdefault(topic, [])
            if len(kept) < DELIVERY_KEPT:
                kept.append(int(got) - int(sent))

    def delivery_ms(self) -> dict:
        """``{topic: {'n', 'p50', 'p99', 'max'}}`` of the delivery times [ms]."""
        import numpy as np
        out = {}
        for topic, values in sorted(self.delivery_ns.items()):
            v = np.asarray(values, dtype=float) * 1e-6
            p50, p99 = np.percentile(v, [50, 99])
            out[topic] = {'n': int(v.size), 'p50': round(float(p50), 4),
                          'p99': round(float(p99), 4), 'max': round(float(v.max()), 4)}
        return out

    def goals_not_recorded(self) -> list:
        """Stamps [ns] of the goals the servo answered that are not in the bag (sorted); empty
        when /osc/goal is not recorded."""
        if '/osc/goal' not in self._subs:
            return []
        return sorted(self.answered_stamps - self.goal_stamps)

    def _connect(self, topic: str):
        """The bag connection of ``topic``, with the QoS its publishers offer right now."""
        _, msgtype, fallback = self._subs[topic]
        offers = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)] or [fallback]
        connection = self._writer.add_connection(
            topic, msgtype, typestore=self._typestore,
            offered_qos_profiles=[to_bag_qos(o) for o in offers])
        self._connections[topic] = connection
        return connection

    def stop_discovery(self):
        self._timer.cancel()
        self.destroy_timer(self._timer)

    def unsubscribe(self) -> dict:
        """Destroy the subscriptions; return ``{topic: messages written}``."""
        for sub, _, _ in self._subs.values():
            self.destroy_subscription(sub)
        for extra in self._extra.values():
            for sub in extra:
                self.destroy_subscription(sub)
        return dict(sorted(self._counts.items()))


def drain(executor, recorder: Recorder) -> int:
    """Run the callbacks of what the readers already hold, until they are empty.

    Returns the number of messages written meanwhile.
    """
    deadline = time.monotonic() + DRAIN_TIMEOUT_S
    start = recorder.received
    idle = 0
    while idle < DRAIN_IDLE_PASSES and time.monotonic() < deadline:
        before = recorder.received
        executor.spin_once(timeout_sec=0.0)
        idle = idle + 1 if recorder.received == before else 0
    return recorder.received - start


class _Stop:
    """Set by SIGINT / SIGTERM; the main loop polls it every SPIN_PERIOD_S."""

    def __init__(self):
        self.signal = None

    def __call__(self, signum, frame):
        self.signal = signum

    def __bool__(self):
        return self.signal is not None


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='record', description='Record topics of puma_osc into a rosbag2 bag (MCAP).')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='bag directory to create (default: bags/rosbag2_<date-time>); '
                             'it must not exist')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='topics to record (default: every topic of the system)')
    parser.add_argument('--all', action='store_true',
                        help='also record every topic that appears on the graph')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='stop after S wall-clock seconds [s] (default: until SIGINT)')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='log times from /clock (the sim clock) instead of the system clock')
    opts = parser.parse_args(argv)
    if opts.duration is not None and not opts.duration > 0:
        parser.error(f'--duration must be a positive number of seconds, got {opts.duration}')
    topics = opts.topics if opts.topics is not None else list(SYSTEM_TOPICS)
    opts.topics = sorted({t if t.startswith('/') else '/' + t for t in topics})
    return opts


def main(args=None):
    argv = remove_ros_args(args if args is not None else sys.argv)[1:]
    opts = parse_args(argv)
    out = opts.output or default_output_dir()
    if out.exists():
        print(f'record: error: {out} exists already; not overwriting it '
              '(give a new directory with -o)', file=sys.stderr)
        return 1

    stop = _Stop()
    with_dds_profile(os.environ)  # config/fastdds.xml unless a Fast DDS profile is named
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_custom_data('recorded_by', 'puma_osc record')
    node = None
    counts = {}
    queued = 0
    missing = []
    gaps = []
    try:
        writer.open()
        node = Recorder(writer, opts.topics, opts.all, opts.use_sim_time)
        sim = node.get_parameter('use_sim_time').value
        writer.set_custom_data('log_time', 'receive time [ns], ROS time from /clock (use_sim_time)'
                               if sim else 'receive time [ns], system clock')
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        what = node.topics + (['+ every topic on the graph'] if opts.all else [])
        if node.waiting_for:
            what.append(f'(waiting for {" ".join(node.waiting_for)})')
        print(f'record: recording {" ".join(what)} to {out}', flush=True)
        end = None if opts.duration is None else time.monotonic() + opts.duration
        while not stop and (end is None or time.monotonic() < end):
            before = node.received
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
            if node.received != before:
                time.sleep(PASS_S)
        node.stop_discovery()
        why = signal.Signals(stop.signal).name if stop else f'--duration {opts.duration:g} s'
        print(f'record: stopping ({why})', flush=True)
        queued = drain(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            counts = node.unsubscribe()
            missing = node.goals_not_recorded()
            gaps = [g.as_dict() for g in node.gaps.gaps]
            if writer.storage is not None:
                writer.set_custom_data('goals_not_recorded', json.dumps(missing))
                writer.set_custom_data('gaps', json.dumps(gaps))
                writer.set_custom_data('delivery_ms', json.dumps(node.delivery_ms()))
            node.destroy_node()
        if writer.storage is not None:
            writer.close()
        rclpy.try_shutdown()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    for g in gaps:
        print(f"record: gap on {g['topic']}: {g['missing']} messages never received (sequence "
              f"{g['first_missing']}..{g['last_missing']}) between log times "
              f"{g['after_log_time_ns'] / NS_PER_S:.3f} s and "
              f"{g['before_log_time_ns'] / NS_PER_S:.3f} s", flush=True)
    total = sum(counts.values())
    print(f'record: wrote {total} messages ({queued} still queued at the stop) on '
          f'{len(counts)} topics to {out}')
    for topic, count in counts.items():
        print(f'{topic}: {count}')
    if missing:
        print(f'record: warning: the servo answered {len(missing)} goal(s) that are not in the '
              f'bag (stamps {missing} ns): they were published before the recorder matched '
              'their publisher; send goals with `goal`, or `ros2 topic pub --once -w 2 '
              '--keep-alive 1 /osc/goal ...`', flush=True)
    sys.stdout.flush()
    return 0


if __name__ == '__main__':
    sys.exit(main())

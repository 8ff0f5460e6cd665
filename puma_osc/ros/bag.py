"""Reading rosbag2 bags (MCAP or sqlite3) for the analysis, with rosbags and no rclpy.

A bag is a rosbag2 directory (``metadata.yaml`` plus storage files) as written by ``record`` or
by ``ros2 bag record`` on Jazzy, or one bare ``.mcap`` / ``.db3`` storage file. Messages are
decoded with rosbags' typestore of ROS 2 Jazzy (``Stores.ROS2_JAZZY``); a type the store does
not know is taken from the definition stored in the bag, and a type whose stored hash
(RIHS01) differs from Jazzy's is decoded with the bag's own definition.

* ``read_bag(path, topics=None)`` -> ``BagMessage(topic, log_time_ns, msg)`` in log-time order;
  ``BagMessage.stamp_ns`` is the message's own stamp (see ``message_stamp_ns``).
* ``read_topics(path, topics=None)`` -> ``{topic: [BagMessage, ...]}``.
* ``topic_counts(path)`` -> ``{topic: message count}``, ``topic_types(path)`` -> ``{topic: type}``.

Times: ``log_time_ns`` [ns] is the receive time on the recorder's ROS clock (the sim clock when
it ran with ``use_sim_time``); ``stamp_ns`` [ns] is the time the message says it belongs to.
"""

from collections import defaultdict
from contextlib import contextmanager
import os
from pathlib import Path
import sys
from typing import Dict, Iterator, List, NamedTuple, Optional

from rosbags.interfaces import MessageDefinitionFormat, Nodetype
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from puma_osc.core.errors import PumaOscError
from puma_osc.core.stamps import stamp_fields_to_ns, stamp_to_ns


class BagError(PumaOscError):
    """A bag cannot be opened or one of its messages cannot be decoded."""


def jazzy_typestore() -> Typestore:
    """A fresh typestore with the message types of ROS 2 Jazzy."""
    return get_typestore(Stores.ROS2_JAZZY)


def message_stamp_ns(msg) -> Optional[int]:
    """The stamp a decoded message carries [ns], or None when it has none.

    ``header.stamp`` (JointState, PoseStamped, ...), ``clock`` (rosgraph_msgs/Clock), or the
    ``stamp`` field (sec, nanosec) of a record in a Float64MultiArray (``/osc/dynamics``,
    ``/osc/state``; layout in ``puma_osc.ros.records``).
    """
    header = getattr(msg, 'header', None)
    if header is not None and hasattr(header, 'stamp'):
        return stamp_to_ns(header.stamp)
    clock = getattr(msg, 'clock', None)
    if clock is not None and hasattr(clock, 'nanosec'):
        return stamp_to_ns(clock)
    layout = getattr(msg, 'layout', None)
    if layout is not None:
        for dim in layout.dim:
            if dim.label == 'stamp' and int(dim.size) == 2:
                start = int(dim.stride)
                if start + 2 <= len(msg.data):
                    return stamp_fields_to_ns(msg.data[start:start + 2])
    return None


class BagMessage(NamedTuple):
    """One message of a bag: its topic, its log time [ns] and the decoded message."""

    topic: str
    log_time_ns: int
    msg: object

    @property
    def stamp_ns(self) -> Optional[int]:
        """The message's own stamp [ns] (``message_stamp_ns``), None when it has none."""
        return message_stamp_ns(self.msg)


def read_bag(path, topics=None) -> Iterator[BagMessage]:
    """Yield the messages of the bag at ``path`` in log-time order, decoded.

    ``topics``: an iterable of topic names to keep (all topics when None). Raises BagError
    when the bag cannot be opened or a requested topic is not in it.
    """
    with _open(path) as reader:
        connections = _select(reader, topics, path)
        stores = {c.id: _typestore_for(c) for c in connections}
        for connection, log_time_ns, rawdata in reader.messages(connections=connections):
            try:
                msg = stores[connection.id].deserialize_cdr(rawdata, connection.msgtype)
            except Exception as err:  # rosbags raises several types for corrupt data
                raise BagError(f'{path}: cannot decode a {connection.msgtype} message on '
                               f'{connection.topic} at {log_time_ns} ns: {err}') from err
            yield BagMessage(connection.topic, int(log_time_ns), msg)


def read_topics(path, topics=None) -> Dict[str, List[BagMessage]]:
    """The messages of the bag grouped by topic, each list in log-time order."""
    out: Dict[str, List[BagMessage]] = defaultdict(list)
    if topics is not None:
        topics = list(topics)
        for topic in topics:
            out[topic] = []
    for message in read_bag(path, topics):
        out[message.topic].append(message)
    return dict(out)


def topic_counts(path) -> Dict[str, int]:
    """Number of messages per topic, from the bag's index (no message is decoded)."""
    with _open(path) as reader:
        return {topic: info.msgcount for topic, info in sorted(reader.topics.items())}


def topic_types(path) -> Dict[str, str]:
    """Message type of each topic, e.g. ``{'/joint_states': 'sensor_msgs/msg/JointState'}``."""
    with _open(path) as reader:
        return {topic: info.msgtype for topic, info in sorted(reader.topics.items())}


def custom_data(path) -> Dict[str, str]:
    """The ``custom_data`` strings of a rosbag2 directory's metadata.yaml ({} if it has none,
    or for a bare .mcap/.db3 file)."""
    import yaml
    meta = Path(path) / 'metadata.yaml'
    if not meta.is_file():
        return {}
    try:
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
    except (yaml.YAMLError, KeyError, TypeError) as err:
        raise BagError(f'{meta}: cannot read the metadata: {err}') from err
    return {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()}


@contextmanager
def _open(path) -> Iterator[Reader]:
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag (expected a rosbag2 directory or a .mcap/.db3 file)')
    try:
        reader = Reader(path)
        reader.open()
    except Exception as err:  # ReaderError, YAML and storage errors
        raise BagError(f'{path}: cannot open the bag: {err}') from err
    try:
        yield reader
    finally:
        reader.close()


def _select(reader: Reader, topics, path) -> list:
    if topics is None:
        return list(reader.connections)
    wanted = set(topics)
    missing = wanted - {c.topic for c in reader.connections}
    if missing:
        raise BagError(f'{path}: no topic {sorted(missing)} in the bag; it has '
                       f'{sorted({c.topic for c in reader.connections})}')
    return [c for c in reader.connections if c.topic in wanted]


def _typestore_for(connection) -> Typestore:
    """Jazzy's typestore when it knows the type as stored, else the bag's own definition."""
    store = jazzy_typestore()
    known = connection.msgtype in store.fielddefs
    if known and (not connection.digest or store.hash_rihs01(connection.msgtype)
                  == connection.digest):
        return store
    definition = connection.msgdef
    if definition.format == MessageDefinitionFormat.NONE or not definition.data:
        if known:
            return store  # hash differs but the bag has no definition: Jazzy's is the best guess
        raise BagError(f'topic {connection.topic}: type {connection.msgtype} is not a ROS 2 '
                       'Jazzy type and the bag stores no definition of it')
    own = get_typestore(Stores.EMPTY)
    own.register(_types_from_definition(connection.msgtype, definition))
    return own


def _types_from_definition(msgtype: str, definition) -> dict:
    """Parse a stored definition (``ros2msg`` or ``ros2idl``, with its dependencies)."""
    if definition.format == MessageDefinitionFormat.MSG:
        return get_types_from_msg(definition.data, msgtype)
    sep = '=' * 80 + '\n'
    typs = {}
    for part in definition.data.split(sep):
        if part.strip():
            body = part.split('\n', 1)[1] if part.startswith('IDL: ') else part
            typs.update(get_types_from_idl(body))
    return typs


def register_from_share(store: Typestore, msgtype: str) -> bool:
    """Add ``msgtype`` and the types it uses to ``store`` from installed ``.msg`` files.

    Looks for ``<prefix>/share/<package>/msg/<Name>.msg`` in the prefixes of
    ``AMENT_PREFIX_PATH`` and in this Python's prefix (a pip-installed ROS). Returns False when
    a file is not found (the store is then left as it was).
    """
    typs, todo = {}, [msgtype]
    while todo:
        name = todo.pop()
        if name in typs or name in store.fielddefs:
            continue
        path = _installed_definition(name)
        if path is None:
            return False
        parsed = get_types_from_msg(path.read_text(), name)
        typs.update(parsed)
        for _, fields in parsed.values():
            for _, desc in fields:
                used = _used_types(desc)
                if used:
                    todo.append(used)
    store.register(typs)
    return True


def _installed_definition(msgtype: str) -> Optional[Path]:
    parts = msgtype.split('/')
    if len(parts) != 3:
        return None
    package, kind, short = parts
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        path = Path(prefix) / 'share' / package / kind / f'{short}.msg'
        if path.is_file():
            return path
    return None


def _used_types(desc) -> Optional[str]:
    """The message type a field refers to (through arrays and sequences), None for a base type."""
    node, detail = desc
    if node == Nodetype.NAME:
        return detail
    if node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _used_types(detail[0])
    return None

"""The servo's hand-made CDR (puma_osc.ros.cdr) against rclpy's own serializer.

rclpy (Fast CDR) leaves the alignment padding uninitialised and may append a few bytes, so the
bytes are compared where they carry data: every byte outside the padding, and the message that
deserialize_message reads back.
"""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from puma_osc.core import robot
from puma_osc.core.errors import InvalidInputError
from puma_osc.ros.cdr import JointStateCodec, RecordReader, RecordWriter, clock_message
from puma_osc.ros.joints import joint_state_msg
from puma_osc.ros.records import encode_record

pytestmark = pytest.mark.pure

CODEC = JointStateCodec(robot.JOINT_NAMES)


def _same_but_padding(mine: bytes, ref: bytes, padding):
    """Equal bytes at every offset of ``mine`` that is not alignment padding (``padding``:
    offsets in the message, header included); rclpy may add bytes at the end."""
    assert len(ref) >= len(mine)
    skip = set(padding)
    diff = [i for i in range(len(mine)) if i not in skip and mine[i] != ref[i]]
    assert not diff, f'bytes differ at {diff[:10]}'


def _stamp(ns):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


@pytest.mark.parametrize('fields', [
    {'stamp': [1.0, 2.0], 'x': np.arange(3.0), 'tau': np.linspace(-1, 1, 6)},
    {'a': [5.0]},
    {'stamp': [0.0, 1e8], 'long_name_of_a_field': np.ones(7), 'b': np.zeros(1)},
])
def test_a_record_is_the_bytes_rclpy_writes(fields):
    """RecordWriter's bytes read back as encode_record's message (labels, sizes, strides,
    values) and equal rclpy's bytes wherever those are not padding."""
    msg = encode_record(fields)
    writer = RecordWriter([(d.label, d.size) for d in msg.layout.dim])
    data = np.concatenate([np.asarray(v, float).ravel() for v in fields.values()])
    mine, ref = writer.serialize(data), serialize_message(msg)
    back = deserialize_message(mine, Float64MultiArray)
    assert [(d.label, d.size, d.stride) for d in back.layout.dim] == \
        [(d.label, d.size, d.stride) for d in msg.layout.dim]
    np.testing.assert_array_equal(np.array(back.data), data)
    _same_but_padding(mine, ref, writer.padding)


@pytest.mark.parametrize('stamp_ns', [0, 1_234_567_890_123, 10**9 - 1])
def test_a_torque_command_is_the_bytes_rclpy_writes(stamp_ns):
    """effort_message reads back as the JointState the servo used to build (stamp, names,
    empty position and velocity, the efforts) and equals rclpy's bytes but for padding."""
    effort = np.array([0.0, -12.5, 3.25, 1e-300, -0.0, 186.4])
    msg = joint_state_msg(_stamp(stamp_ns), effort=effort)
    mine = CODEC.effort_message(stamp_ns, effort)
    back = deserialize_message(mine, JointState)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == divmod(stamp_ns, 10**9)
    assert back.header.frame_id == '' and list(back.name) == list(robot.JOINT_NAMES)
    assert list(back.position) == [] and list(back.velocity) == []
    np.testing.assert_array_equal(np.array(back.effort), effort)
    _same_but_padding(mine, serialize_message(msg), CODEC.command_padding)


def test_a_joint_state_parses_to_its_values_and_other_layouts_are_left_to_rclpy():
    """parse() of the sim's layout gives the stamp, positions and velocities exactly; names in
    another order, a frame_id, or a missing velocity give None (the slow, checked path)."""
    rng = np.random.default_rng(1)
    q, qd, e = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
    raw = serialize_message(joint_state_msg(_stamp(5_000_000_123), q, qd, e))
    stamp, q2, qd2 = CODEC.parse(raw)
    assert stamp == 5_000_000_123
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(qd2, qd)
    other = joint_state_msg(_stamp(1), q, qd, e, names=list(reversed(robot.JOINT_NAMES)))
    framed = joint_state_msg(_stamp(1), q, qd, e)
    framed.header.frame_id = 'base_link'
    no_velocity = joint_state_msg(_stamp(1), q, None, e)
    for msg in (other, framed, no_velocity, JointState()):
        assert CODEC.parse(serialize_message(msg)) is None
    assert CODEC.parse(b'') is None and CODEC.parse(raw[:40]) is None


def test_the_servo_state_record_is_the_message_encode_output_builds():
    """StateWriter's bytes read back (decode_state) as encode_output's message, field by field,
    for a tracking tick and a hold with NaNs."""
    from rclpy.serialization import deserialize_message as load

    from puma_osc.control.rule import RuleConfig, ServoRule
    from puma_osc.control.servo_config import SERVO_PARAMETERS, make_servo_config, rule_config
    from puma_osc.core.model import build_model
    from puma_osc.core.opspace import Dynamics, OperationalSpaceModel
    from puma_osc.core.status import Status
    from puma_osc.ros.osc_msgs import StateWriter, decode_state, encode_output
    osm = OperationalSpaceModel(build_model(), 'planar')
    rule = ServoRule(osm, rule_config(make_servo_config({p.name: p.default
                                                         for p in SERVO_PARAMETERS})))
    assert isinstance(rule.config, RuleConfig)
    q = robot.Q_PAPER_START
    d = osm.evaluate(q)
    dyn = Dynamics(0, q, d.x, d.Lambda, d.Pi, d.p, d.condition_number)
    outs = [rule.update(q, np.zeros(6), 10_000_000, dyn, d.x - [0, 0.3, 0]),
            rule.hold_without_state(Status.HOLD_NO_DATA, 'silence', 20_000_000)]
    writer = StateWriter()
    for out in outs:
        ref = decode_state(encode_output(out, 3))
        mine = decode_state(load(writer.serialize(out, 3), Float64MultiArray))
        assert list(mine) == list(ref)
        for name in ref:
            np.testing.assert_array_equal(np.asarray(mine[name]), np.asarray(ref[name]))


@pytest.mark.parametrize('stamp_ns', [0, 3_390_000_000, 1_797_316_232_192_704_869])
def test_the_sims_joint_state_is_the_bytes_rclpy_writes(stamp_ns):
    """state_message reads back as the JointState the sim used to build (stamp, names,
    position, velocity, effort), equals rclpy's bytes but for padding, and parse() reads it."""
    rng = np.random.default_rng(stamp_ns % 1000)
    q, qd, e = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6) * 100
    mine = CODEC.state_message(stamp_ns, q, qd, e)
    ref = serialize_message(joint_state_msg(_stamp(stamp_ns), q, qd, e))
    back = deserialize_message(mine, JointState)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == divmod(stamp_ns, 10**9)
    assert back.header.frame_id == '' and list(back.name) == list(robot.JOINT_NAMES)
    for got, want in zip((back.position, back.velocity, back.effort), (q, qd, e), strict=True):
        np.testing.assert_array_equal(np.array(got), want)
    _same_but_padding(mine, ref, CODEC.state_padding)
    stamp, q2, qd2 = CODEC.parse(mine)
    assert stamp == stamp_ns
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(qd2, qd)
    with pytest.raises(InvalidInputError, match='expected 6 values'):
        CODEC.state_message(0, q[:5], qd, e)


def test_a_command_parses_to_its_efforts_and_other_layouts_are_left_to_rclpy():
    """parse_command() of the servo's layout (ours or rclpy's bytes) gives the stamp and the
    efforts exactly, non-finite ones included (the caller checks them); names in another order
    or fewer, a position, a frame_id or a state give None."""
    effort = np.array([0.0, -12.5, 3.25, np.nan, -0.0, np.inf])
    for raw in (CODEC.effort_message(7_000_000_011, effort),
                serialize_message(joint_state_msg(_stamp(7_000_000_011), effort=effort))):
        stamp, got = CODEC.parse_command(raw)
        assert stamp == 7_000_000_011
        np.testing.assert_array_equal(got, effort)
    names = list(robot.JOINT_NAMES)
    other = joint_state_msg(_stamp(1), effort=effort, names=list(reversed(names)))
    fewer = JointState(name=names[:5], effort=list(effort[:5]))
    with_position = joint_state_msg(_stamp(1), np.zeros(6), None, effort)
    framed = joint_state_msg(_stamp(1), effort=effort)
    framed.header.frame_id = 'base_link'
    state = joint_state_msg(_stamp(1), np.zeros(6), np.zeros(6), effort)
    for msg in (other, fewer, with_position, framed, state, JointState()):
        assert CODEC.parse_command(serialize_message(msg)) is None
    raw = CODEC.effort_message(1, effort)
    assert CODEC.parse_command(raw[:-8]) is None
    assert CODEC.parse_command(b'') is None


@pytest.mark.parametrize('stamp_ns', [0, 10**9 - 1, 1_797_316_232_192_704_869])
def test_a_clock_message_is_the_bytes_rclpy_writes(stamp_ns):
    from rosgraph_msgs.msg import Clock
    ref = serialize_message(Clock(clock=_stamp(stamp_ns)))
    assert clock_message(stamp_ns) == ref[:len(clock_message(stamp_ns))]
    back = deserialize_message(clock_message(stamp_ns), Clock)
    assert (back.clock.sec, back.clock.nanosec) == divmod(stamp_ns, 10**9)


def test_a_record_reader_reads_its_layout_only():
    """RecordReader reads RecordWriter's and rclpy's bytes of its table of contents exactly;
    another label, size, order or data offset gives None (the slow, checked path)."""
    fields = {'stamp': [1.0, 2.0], 'x': np.arange(3.0), 'Lambda': np.linspace(-1, 1, 9)}
    msg = encode_record(fields)
    layout = [(d.label, d.size) for d in msg.layout.dim]
    reader = RecordReader(layout)
    data = np.concatenate([np.ravel(v) for v in fields.values()])
    for raw in (RecordWriter(layout).serialize(data), serialize_message(msg)):
        np.testing.assert_array_equal(reader.read(raw), data)
    renamed = encode_record({'stamp': [1.0, 2.0], 'y': np.arange(3.0),
                             'Lambda': np.linspace(-1, 1, 9)})
    resized = encode_record({'stamp': [1.0, 2.0], 'x': np.arange(4.0),
                             'Lambda': np.linspace(-1, 1, 8)})
    reordered = encode_record({'x': np.arange(3.0), 'stamp': [1.0, 2.0],
                               'Lambda': np.linspace(-1, 1, 9)})
    offset = encode_record(fields)
    offset.layout.data_offset = 1
    for other in (renamed, resized, reordered, offset, Float64MultiArray()):
        assert reader.read(serialize_message(other)) is None
    assert reader.read(serialize_message(msg)[:-8]) is None


def test_the_servos_dynamics_reader_reads_what_decode_dynamics_reads():
    """DynamicsReader on the parameter level's layout (ours or rclpy's bytes) gives the
    Dynamics decode_dynamics gives; a record of other m takes the slow path (the servo then
    refuses its m); non-finite values and bytes that are no Float64MultiArray are refused."""
    from puma_osc.core.model import build_model
    from puma_osc.core.opspace import OperationalSpaceModel
    from puma_osc.nodes.parameter import dynamics_writer
    from puma_osc.ros.osc_msgs import (
        DynamicsReader,
        decode_dynamics,
        dynamics_fields,
        encode_dynamics,
    )
    for coords, m in (('planar', 3), ('spatial', 6)):
        osm = OperationalSpaceModel(build_model(), coords)
        d = osm.evaluate(robot.Q_PAPER_START)
        msg = encode_dynamics(1_234_567_890_123, robot.Q_PAPER_START, d.x, d.Lambda, d.Pi, d.p,
                              d.condition_number)
        assert [(x.label, x.size) for x in msg.layout.dim] == list(dynamics_fields(m))
        assert dynamics_writer(m).fields == dynamics_fields(m)  # the parameter level's bytes
        ref = decode_dynamics(msg)
        reader = DynamicsReader(m)
        values = np.concatenate([np.ravel(np.asarray(v, float)) for v in (
            [ref.stamp_ns // 10**9, ref.stamp_ns % 10**9], ref.q, ref.x, ref.Lambda, ref.Pi,
            ref.p, [ref.cond])])
        for raw in (serialize_message(msg), RecordWriter(dynamics_fields(m)).serialize(values)):
            got = reader.read(raw)
            assert got.stamp_ns == ref.stamp_ns and got.cond == ref.cond
            for name in ('q', 'x', 'Lambda', 'Pi', 'p'):
                np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
        other = DynamicsReader(3 if m == 6 else 6).read(serialize_message(msg))
        assert other.p.size == m  # the slow path: the servo refuses it by its m
        bad = values.copy()
        bad[9] = np.nan
        with pytest.raises(InvalidInputError, match='non-finite'):
            reader.read(RecordWriter(dynamics_fields(m)).serialize(bad))
    with pytest.raises(InvalidInputError, match='not a Float64MultiArray'):
        DynamicsReader(3).read(b'\x00\x01\x00\x00\xff\xff\xff\xff')


@pytest.mark.parametrize('coords', ['planar', 'spatial'])
def test_the_dynamics_record_is_the_message_encode_dynamics_builds(coords):
    """The parameter node's /osc/dynamics bytes read back as encode_dynamics's message (labels,
    sizes, strides, every value; decode_dynamics alike) and equal rclpy's bytes but for
    padding."""
    from puma_osc.core.model import build_model
    from puma_osc.core.opspace import OperationalSpaceModel
    from puma_osc.core.stamps import ns_to_stamp_fields
    from puma_osc.nodes.parameter import dynamics_writer
    from puma_osc.ros.osc_msgs import decode_dynamics, encode_dynamics
    osm = OperationalSpaceModel(build_model(), coords)
    q = robot.Q_PAPER_START.copy()
    if coords == 'spatial':
        q[3], q[5] = 0.3, 0.2
    d = osm.evaluate(q)
    stamp_ns = 3_020_000_000
    msg = encode_dynamics(stamp_ns, q, d.x, d.Lambda, d.Pi, d.p, d.condition_number)
    writer = dynamics_writer(osm.m)
    mine = writer.serialize_fields((ns_to_stamp_fields(stamp_ns), q, d.x, d.Lambda, d.Pi, d.p,
                                    d.condition_number))
    back = deserialize_message(mine, Float64MultiArray)
    assert [(b.label, b.size, b.stride) for b in back.layout.dim] == \
        [(m.label, m.size, m.stride) for m in msg.layout.dim]
    assert back.layout.data_offset == 0
    np.testing.assert_array_equal(np.array(back.data), np.array(msg.data))
    ours, ref = decode_dynamics(back), decode_dynamics(msg)
    assert ours.stamp_ns == ref.stamp_ns == stamp_ns and ours.cond == ref.cond
    for name in ('q', 'x', 'Lambda', 'Pi', 'p'):
        np.testing.assert_array_equal(getattr(ours, name), getattr(ref, name))
    _same_but_padding(mine, serialize_message(msg), writer.padding)


def test_serialize_fields_checks_each_size():
    """A field given the wrong number of values is refused, naming the field."""
    writer = RecordWriter([('a', 2), ('M', 4)])
    back = deserialize_message(writer.serialize_fields(([1.0, 2.0], np.eye(2))),
                               Float64MultiArray)
    np.testing.assert_array_equal(np.array(back.data), [1, 2, 1, 0, 0, 1])
    with pytest.raises(InvalidInputError, match="'M'"):
        writer.serialize_fields(([1.0, 2.0], np.eye(3)))


def test_the_state_reader_reads_what_decode_state_decodes():
    """osc_msgs.StateReader: the first record the slow way, the next ones of the same layout
    read from their bytes: the same values as decode_state, record after record; another
    layout (a planar record after spatial ones) is read right too; bytes that are no record
    raise InvalidInputError."""
    import numpy as np
    import pytest
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from puma_osc.core.errors import InvalidInputError
    from puma_osc.ros.osc_msgs import STATE_FIELDS, StateReader, decode_state, encode_state

    rng = np.random.default_rng(3)

    def record(m, k):
        fields = {name: rng.normal(size=m) for name in STATE_FIELDS[1:]}
        fields.update(stamp=1_000_000_000 + k * 10_000_000, tau=rng.normal(size=6),
                      dynamics_age=[0.01], status=[0.0], goal_seq=[float(k)], cond=[3.0],
                      saturated=[0.0])
        return serialize_message(encode_state(fields))

    reader = StateReader()
    for m in (6, 6, 6, 3, 3):
        raw = record(m, m)
        got, want = reader.read(raw), decode_state(deserialize_message(raw, Float64MultiArray))
        for name in STATE_FIELDS:
            np.testing.assert_array_equal(got[name], want[name])
        assert got['stamp_ns'] == want['stamp_ns']
        assert reader._reader is not None and reader._reader.size == sum(
            d.size for d in deserialize_message(raw, Float64MultiArray).layout.dim)
    with pytest.raises(InvalidInputError):
        reader.read(b'\x00\x01\x00\x00garbage')

"""The /osc/dynamics and /osc/state records (layouts in docs/interfaces.md, Records)."""

import numpy as np

from puma_osc.core.errors import InvalidInputError
from puma_osc.core.obstacle_set import MAX_OBSTACLES
from puma_osc.core.opspace import Dynamics
from puma_osc.core.parameter_level import ESTIMATE_LAYOUT
from puma_osc.core.stamps import stamp_fields_to_ns
from puma_osc.ros.cdr import RecordReader, RecordWriter
from puma_osc.ros.records import decode_record, encode_record, ns_to_stamp_fields

DYNAMICS_FIELDS = ('stamp', 'q', 'x', 'Lambda', 'Pi', 'p', 'cond')
STATE_AXIS_FIELDS = ('x', 'xdot', 'x_goal', 'x_tilde', 'nu', 'nu_dot', 'nu_dot_used', 's', 'phi',
                     'k', 'k_d', 'u_hat', 'u_r', 'u_L', 'u', 'F')
STATE_FIELDS = ('stamp',) + STATE_AXIS_FIELDS + (
    'tau', 'dynamics_age', 'status', 'goal_seq', 'cond', 'saturated')
OBSTACLE_STATE_FIELDS = (
    'obstacle_count', 'obstacle_within', 'obstacle_scale', 'stall', 'u_obstacle',
    'tau_obstacle', 'obstacle_id', 'obstacle_point', 'obstacle_rho', 'obstacle_force')
"""The obstacle fields of /osc/state (after STATE_FIELDS; a record without them, e.g. in an
older bag, still decodes): obstacles in force (1), within rho_0 (1), the approach-speed scale
(1) [-], stall (1: 0 none, 1 holding, 2 escaping), u_obstacle (m) [m/s^2 | rad/s^2],
tau_obstacle (6) [N m], and per obstacle within rho_0, nearest first, in MAX_OBSTACLES slots
(NaN where empty): its marker id, the index of its nearest point in the servo's
obstacle_points, rho [m] and the force on that point [N]."""
DELAY_STATE_FIELDS = ('delay', 'delay_window', 'delay_scale')
"""The delay fields of /osc/state (after OBSTACLE_STATE_FIELDS; older records without them still
decode): the joint state's age when this tick's torque was published (NaN when it held) [s],
the largest age of the servo's delay window at the tick [s], and the bandwidth scale kappa the
law ran at (0: it held) [-] (``puma_osc.control.delay``)."""
CLEARANCE_FIELDS = ('stamp', 'count', 'min_distance', 'contact', 'obstacle_id', 'distance',
                    'link')
"""/sim/clearance: the sim's stamp (2), obstacles (1), the smallest distance between the arm and
any obstacle (1) [m], contact (1: 0 or 1), and per obstacle in MAX_OBSTACLES slots (NaN where
empty; the obstacles sorted by (ns, id)): marker id, distance [m] (negative: penetration), the
arm's nearest link (PyBullet link index, -1 the pedestal)."""


def encode_dynamics(stamp_ns: int, q, x, Lambda, Pi, p, cond: float):
    return encode_record({'stamp': ns_to_stamp_fields(stamp_ns), 'q': q, 'x': x,
                          'Lambda': Lambda, 'Pi': Pi, 'p': p, 'cond': [cond]})


def decode_dynamics(msg) -> Dynamics:
    """Decode and check the sizes (m from p; Lambda m*m; Pi m*m(m+1)/2)."""
    return _checked_dynamics(decode_record(msg, DYNAMICS_FIELDS))


def dynamics_fields(m: int) -> tuple:
    """(name, size) of the /osc/dynamics record for m task coordinates, in order."""
    return (('stamp', 2), ('q', 6), ('x', m), ('Lambda', m * m), ('Pi', m * m * (m + 1) // 2),
            ('p', m), ('cond', 1))


class DynamicsReader:
    """/osc/dynamics records of m task coordinates read from their CDR bytes (the servo's
    subscription is raw): the layout the parameter level writes is read directly
    (cdr.RecordReader), any other goes through rclpy and decode_dynamics; the same checks."""

    def __init__(self, m: int):
        self.m = m
        self._reader = RecordReader(dynamics_fields(m))
        ends = np.cumsum([s for _, s in self._reader.fields])
        self._slices = tuple((name, slice(int(e) - s, int(e)))
                             for (name, s), e in zip(self._reader.fields, ends, strict=True))

    def read(self, raw: bytes) -> Dynamics:
        values = self._reader.read(raw)
        if values is None:
            from rclpy.serialization import deserialize_message
            from std_msgs.msg import Float64MultiArray
            try:
                msg = deserialize_message(raw, Float64MultiArray)
            except Exception as err:  # noqa: BLE001 - the bytes are not a Float64MultiArray
                raise InvalidInputError(f'/osc/dynamics: not a Float64MultiArray ({err})') \
                    from None
            return decode_dynamics(msg)
        return _checked_dynamics({name: values[sl] for name, sl in self._slices})


def _checked_dynamics(r: dict) -> Dynamics:
    m = r['p'].size
    if r['Lambda'].size != m * m or r['Pi'].size != m * m * (m + 1) // 2 or r['x'].size != m \
            or r['q'].size != 6 or r['stamp'].size != 2:
        raise InvalidInputError(
            f'/osc/dynamics: inconsistent sizes for m = {m}: '
            f'{ {k: int(v.size) for k, v in r.items()} }')
    if not all(np.isfinite(v).all() for v in r.values()):
        raise InvalidInputError('/osc/dynamics: non-finite values')
    return Dynamics(stamp_ns=stamp_fields_to_ns(r['stamp']), q=r['q'], x=r['x'],
                    Lambda=r['Lambda'].reshape(m, m), Pi=r['Pi'].reshape(m, -1), p=r['p'],
                    cond=float(r['cond'][0]))


def encode_state(fields: dict):
    """Encode a servo tick; ``fields`` has every name of STATE_FIELDS ('stamp' as ns), and
    those of OBSTACLE_STATE_FIELDS it has are added after them."""
    out = {'stamp': ns_to_stamp_fields(fields['stamp'])}
    for name in STATE_FIELDS[1:]:
        out[name] = np.atleast_1d(fields[name])
    for name in OBSTACLE_STATE_FIELDS + DELAY_STATE_FIELDS:
        if name in fields:
            out[name] = np.atleast_1d(fields[name])
    return encode_record(out)


_NO_OBSTACLE = {}


def obstacle_fields(obstacle, m: int, count: int) -> dict:
    """The OBSTACLE_STATE_FIELDS of a tick: ``obstacle`` the rule's AvoidanceOutput (None: no
    obstacle term: constant arrays, built once per m), ``count`` the obstacles in force."""
    if obstacle is None:
        base = _NO_OBSTACLE.get(m)
        if base is None:
            nan = np.full(MAX_OBSTACLES, np.nan)
            base = _NO_OBSTACLE[m] = {
                'obstacle_within': 0.0, 'obstacle_scale': 1.0, 'stall': 0.0,
                'u_obstacle': np.zeros(m), 'tau_obstacle': np.zeros(6), 'obstacle_id': nan,
                'obstacle_point': nan, 'obstacle_rho': nan, 'obstacle_force': nan}
        return {'obstacle_count': float(count), **base}
    return {'obstacle_count': float(count), 'obstacle_within': float(obstacle.within),
            'obstacle_scale': obstacle.scale, 'stall': float(obstacle.stall),
            'u_obstacle': obstacle.u_obstacle, 'tau_obstacle': obstacle.tau,
            'obstacle_id': obstacle.ids, 'obstacle_point': obstacle.point,
            'obstacle_rho': obstacle.rho, 'obstacle_force': obstacle.force}


RECORD_FIELDS = STATE_FIELDS + OBSTACLE_STATE_FIELDS + DELAY_STATE_FIELDS
"""Every field of a servo tick's /osc/state record, in order."""


def state_fields(out, goal_seq: int, obstacle_count: int = 0,
                 age_s: float = float('nan')) -> dict:
    """The /osc/state fields of one servo tick (a ``puma_osc.control.rule.ServoOutput``), the
    number of goals accepted so far and of the obstacles in force, and the joint state's age
    when the tick's torque was published (NaN: none was), in RECORD_FIELDS order ('stamp' as
    ns)."""
    s = out.signals
    return {
        'stamp': out.stamp_ns, 'x': out.x, 'xdot': out.xdot, 'x_goal': out.x_goal,
        'x_tilde': out.x_tilde, 'nu': s.nu, 'nu_dot': s.nu_dot, 'nu_dot_used': s.nu_dot_used,
        's': s.s, 'phi': s.phi, 'k': s.k, 'k_d': s.k_d, 'u_hat': s.u_hat, 'u_r': s.u_r,
        'u_L': s.u_L, 'u': s.u, 'F': out.F, 'tau': out.tau_record,
        'dynamics_age': out.dynamics_age_s, 'status': float(out.status),
        'goal_seq': float(goal_seq), 'cond': out.cond, 'saturated': float(out.saturated),
        **obstacle_fields(out.obstacle, out.x.shape[0], obstacle_count),
        'delay': age_s, 'delay_window': out.delay_s, 'delay_scale': out.delay_scale}


def encode_output(out, goal_seq: int, obstacle_count: int = 0, age_s: float = float('nan')):
    """The /osc/state message of one servo tick (``state_fields``)."""
    return encode_state(state_fields(out, goal_seq, obstacle_count, age_s))


class StateWriter:
    """The /osc/state record of a ServoOutput, serialized directly (``puma_osc.ros.cdr``): the
    message ``encode_output`` builds, without building it (test_cdr.py compares them). The
    values are written into one preallocated buffer, field by field in RECORD_FIELDS order."""

    def __init__(self):
        self._writers = {}  # m -> (RecordWriter, buffer, slices)

    def serialize(self, out, goal_seq: int, obstacle_count: int = 0,
                  age_s: float = float('nan')) -> bytes:
        fields = state_fields(out, goal_seq, obstacle_count, age_s)
        fields['stamp'] = ns_to_stamp_fields(fields['stamp'])
        m = out.x.size  # every size follows from m: the axis fields m, tau 6, the rest fixed
        entry = self._writers.get(m)
        if entry is None:
            key = tuple(np.size(fields[name]) for name in RECORD_FIELDS)
            writer = RecordWriter(zip(RECORD_FIELDS, key, strict=True))
            ends = np.cumsum(key)
            slices = [slice(int(e - k), int(e)) for e, k in zip(ends, key, strict=True)]
            entry = self._writers[m] = (writer, np.empty(writer.size), slices)
        writer, buf, slices = entry
        for name, sl in zip(RECORD_FIELDS, slices, strict=True):
            buf[sl] = fields[name]
        return writer.serialize(buf)


def decode_state(msg) -> dict:
    """Decode a /osc/state message to {name: array}, 'stamp_ns' added."""
    r = decode_record(msg, STATE_FIELDS)
    r['stamp_ns'] = stamp_fields_to_ns(r['stamp'])
    return r


class StateReader:
    """/osc/state records read from their CDR bytes: the first one of a layout goes through
    rclpy and ``decode_state`` (every check), and the records with exactly its table of contents
    after it are read directly (cdr.RecordReader: the same values, a few microseconds). Any
    other layout takes the slow way again; bytes that are no record raise InvalidInputError."""

    def __init__(self):
        self._reader = None
        self._slices = ()

    def read(self, raw: bytes) -> dict:
        if self._reader is not None:
            values = self._reader.read(raw)
            if values is not None:
                r = {name: values[sl] for name, sl in self._slices}
                r['stamp_ns'] = stamp_fields_to_ns(r['stamp'])
                return r
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Float64MultiArray
        try:
            msg = deserialize_message(raw, Float64MultiArray)
        except Exception as err:  # noqa: BLE001 - the bytes are not a Float64MultiArray
            raise InvalidInputError(f'/osc/state: not a Float64MultiArray ({err})') from None
        r = decode_state(msg)
        dims = [(d.label, int(d.size)) for d in msg.layout.dim]
        offsets = [int(d.stride) for d in msg.layout.dim]
        ends = np.cumsum([n for _, n in dims])
        if msg.layout.data_offset == 0 and offsets == [int(e - n) for (_, n), e in
                                                        zip(dims, ends, strict=True)]:
            self._reader = RecordReader(dims)
            self._slices = tuple((name, slice(int(e) - n, int(e)))
                                 for (name, n), e in zip(dims, ends, strict=True))
        return r


def encode_clearance(stamp_ns: int, ids, distance, link, min_distance: float,
                     contact: bool):
    """The /sim/clearance record (CLEARANCE_FIELDS) of one sample of the sim."""
    k = len(distance)
    slots = np.full((3, MAX_OBSTACLES), np.nan)
    slots[0, :k], slots[1, :k], slots[2, :k] = ids, distance, link
    return encode_record({'stamp': ns_to_stamp_fields(stamp_ns), 'count': [float(k)],
                          'min_distance': [min_distance], 'contact': [float(contact)],
                          'obstacle_id': slots[0], 'distance': slots[1], 'link': slots[2]})


def decode_clearance(msg) -> dict:
    """Decode a /sim/clearance message to {name: array}, 'stamp_ns' added."""
    r = decode_record(msg, CLEARANCE_FIELDS)
    r['stamp_ns'] = stamp_fields_to_ns(r['stamp'])
    return r


ESTIMATE_FIELDS = ('stamp', 'theta', 'std', 'frozen', 'updates', 'adaptation', 'declared')
"""/osc/estimate (the parameter level's estimate of the model, one per evaluation): the
evaluated joint state's stamp (2), theta (34) and its std (34) in the order of
``puma_osc.core.estimator.PARAMETER_NAMES`` (units there), frozen (34: 1 = held, not
excited), updates so far (1), adaptation (1: 1 = the evaluated model is the estimate) and
declared (1: 1 = a payload was declared since the last reset);
``puma_osc.core.parameter_level.ESTIMATE_LAYOUT``."""


def encode_estimate(stamp_ns: int, fields: dict):
    """The /osc/estimate message of ``fields`` (``ModelLevel.estimate_fields``)."""
    return encode_record({'stamp': ns_to_stamp_fields(stamp_ns),
                          **{name: fields[name] for name in ESTIMATE_FIELDS[1:]}})


def decode_estimate(msg) -> dict:
    """{name: array} of an /osc/estimate message, 'stamp' as ns; the sizes checked."""
    r = decode_record(msg, ESTIMATE_FIELDS)
    for name, size in ESTIMATE_LAYOUT:
        if r[name].size != size:
            raise InvalidInputError(f'/osc/estimate: {name} has {r[name].size} values, '
                                    f'expected {size}')
    r['stamp'] = stamp_fields_to_ns(r['stamp'])
    return r

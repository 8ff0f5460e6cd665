"""The /osc/dynamics and /osc/state records (layouts in docs/design.md and the README)."""

import numpy as np

from puma_osc.control.rule import Dynamics
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.stamps import stamp_fields_to_ns
from puma_osc.ros.cdr import RecordReader, RecordWriter
from puma_osc.ros.records import decode_record, encode_record, ns_to_stamp_fields

DYNAMICS_FIELDS = ('stamp', 'q', 'x', 'Lambda', 'Pi', 'p', 'cond')
STATE_AXIS_FIELDS = ('x', 'xdot', 'x_goal', 'x_tilde', 'nu', 'nu_dot', 'nu_dot_used', 's', 'phi',
                     'k', 'k_d', 'u_hat', 'u_r', 'u_L', 'u', 'F')
STATE_FIELDS = ('stamp',) + STATE_AXIS_FIELDS + (
    'tau', 'dynamics_age', 'status', 'goal_seq', 'cond', 'saturated')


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
    """Encode a servo tick; ``fields`` has every name of STATE_FIELDS ('stamp' as ns)."""
    out = {'stamp': ns_to_stamp_fields(fields['stamp'])}
    for name in STATE_FIELDS[1:]:
        out[name] = np.atleast_1d(fields[name])
    return encode_record(out)


def state_fields(out, goal_seq: int) -> dict:
    """The /osc/state fields of one servo tick (a ``puma_osc.control.rule.ServoOutput``) and
    the number of goals accepted so far, in STATE_FIELDS order ('stamp' as ns)."""
    s = out.signals
    return {
        'stamp': out.stamp_ns, 'x': out.x, 'xdot': out.xdot, 'x_goal': out.x_goal,
        'x_tilde': out.x_tilde, 'nu': s.nu, 'nu_dot': s.nu_dot, 'nu_dot_used': s.nu_dot_used,
        's': s.s, 'phi': s.phi, 'k': s.k, 'k_d': s.k_d, 'u_hat': s.u_hat, 'u_r': s.u_r,
        'u_L': s.u_L, 'u': s.u, 'F': out.F, 'tau': out.tau_record,
        'dynamics_age': out.dynamics_age_s, 'status': float(out.status),
        'goal_seq': float(goal_seq), 'cond': out.cond, 'saturated': float(out.saturated)}


def encode_output(out, goal_seq: int):
    """The /osc/state message of one servo tick (``state_fields``)."""
    return encode_state(state_fields(out, goal_seq))


class StateWriter:
    """The /osc/state record of a ServoOutput, serialized directly (``puma_osc.ros.cdr``): the
    message ``encode_output`` builds, without building it (test_cdr.py compares them). The
    values are written into one preallocated buffer, field by field in STATE_FIELDS order."""

    def __init__(self):
        self._writers = {}  # m -> (RecordWriter, buffer, slices)

    def serialize(self, out, goal_seq: int) -> bytes:
        fields = state_fields(out, goal_seq)
        fields['stamp'] = ns_to_stamp_fields(fields['stamp'])
        m = out.x.size  # every size follows from m: the axis fields m, tau 6, the rest 1 or 2
        entry = self._writers.get(m)
        if entry is None:
            key = tuple(np.size(fields[name]) for name in STATE_FIELDS)
            writer = RecordWriter(zip(STATE_FIELDS, key, strict=True))
            ends = np.cumsum(key)
            slices = [slice(int(e - k), int(e)) for e, k in zip(ends, key, strict=True)]
            entry = self._writers[m] = (writer, np.empty(writer.size), slices)
        writer, buf, slices = entry
        for name, sl in zip(STATE_FIELDS, slices, strict=True):
            buf[sl] = fields[name]
        return writer.serialize(buf)


def decode_state(msg) -> dict:
    """Decode a /osc/state message to {name: array}, 'stamp_ns' added."""
    r = decode_record(msg, STATE_FIELDS)
    r['stamp_ns'] = stamp_fields_to_ns(r['stamp'])
    return r

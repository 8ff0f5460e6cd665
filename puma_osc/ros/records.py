"""Named records in ``std_msgs/msg/Float64MultiArray`` (only common_interfaces types are used).

A record is an ordered set of named float fields. In the message, ``layout.dim`` is the table
of contents: one ``MultiArrayDimension`` per field with ``label`` = field name, ``size`` = number
of values and ``stride`` = offset of its first value in ``data``; ``layout.data_offset`` is 0.
Matrices are stored row-major. Stamps are stored as two exact float64 values (sec, nanosec).

``encode_record`` / ``decode_record`` are the only functions that know this layout; the README
documents the fields of ``/osc/dynamics`` and ``/osc/state``.
"""

import array

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from puma_osc.core import stamps
from puma_osc.core.errors import InvalidInputError


def ns_to_stamp_fields(ns: int) -> np.ndarray:
    """Integer nanoseconds -> the record's ``stamp`` field (sec, nanosec) as exact floats."""
    return np.array(stamps.ns_to_stamp_fields(ns))


_LAYOUTS = {}


def encode_record(fields: dict) -> Float64MultiArray:
    """Pack ``{name: array}`` (scalars, vectors, matrices) into a Float64MultiArray.

    The layout of a given set of (name, size) is built once and shared (messages are only
    read after publishing), which keeps this cheap enough for every servo tick.
    """
    flats = [np.asarray(value, dtype=float).ravel() for value in fields.values()]
    key = tuple(zip(fields, (f.size for f in flats), strict=True))
    layout = _LAYOUTS.get(key)
    if layout is None:
        dims, offset = [], 0
        for name, size in key:
            dims.append(MultiArrayDimension(label=name, size=size, stride=offset))
            offset += size
        layout = _LAYOUTS[key] = MultiArrayLayout(dim=dims, data_offset=0)
    msg = Float64MultiArray()
    msg.layout = layout
    msg.data = array.array('d', np.concatenate(flats).tobytes()) if flats else []
    return msg


def decode_record(msg, required=()) -> dict:
    """Unpack a Float64MultiArray written by ``encode_record`` into ``{name: 1-D array}``.

    Raises InvalidInputError when the table of contents does not fit the data or a required
    field is missing.
    """
    data = np.asarray(msg.data, dtype=float)
    out = {}
    for dim in msg.layout.dim:
        start, size = int(dim.stride), int(dim.size)
        if start < 0 or start + size > data.size:
            raise InvalidInputError(
                f'record field {dim.label!r}: offset {start} + size {size} exceeds the '
                f'{data.size} values of the message')
        out[dim.label] = data[start:start + size]
    missing = [name for name in required if name not in out]
    if missing:
        raise InvalidInputError(f'record: missing fields {missing}, has {list(out)}')
    return out

"""Time stamps as integer nanoseconds: the one conversion every module uses.

ROS stamps (``builtin_interfaces/msg/Time``, rosbags' decoded ``Time``) have ``sec`` and
``nanosec``; a record of ``puma_osc.ros.records`` stores them as two exact float64 values.
Integer nanoseconds compare exactly, so lockstep ticks (t_k = k x period) are matched with
``==`` and never through floats.
"""

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp) -> int:
    """A stamp with ``sec`` and ``nanosec`` (any message or decoded type) -> integer ns."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_sec_nanosec(ns: int) -> tuple:
    """Integer ns -> (sec, nanosec), nanosec in [0, 1e9) (negative times borrow a second)."""
    return divmod(int(ns), NS_PER_S)


def stamp_fields_to_ns(fields) -> int:
    """(sec, nanosec) as floats (a record's ``stamp`` field) -> integer ns."""
    return int(round(fields[0])) * NS_PER_S + int(round(fields[1]))


def ns_to_stamp_fields(ns: int) -> tuple:
    """Integer ns -> (sec, nanosec) as exact floats (a record's ``stamp`` field)."""
    sec, nanosec = ns_to_sec_nanosec(ns)
    return float(sec), float(nanosec)

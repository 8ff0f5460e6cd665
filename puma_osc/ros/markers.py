"""``/osc/obstacles`` (visualization_msgs/MarkerArray) <-> ``puma_osc.core.obstacle_set``.

The one module that knows the Marker message: ``markers_from_msg`` gives the plain
``MarkerData`` the obstacle sets check; ``marker_array`` builds a MarkerArray (drawn by RViz and
Foxglove as it is: translucent red solids in base_link) from MarkerData. The meaning of every
field is in ``puma_osc.core.obstacle_set``.
"""

from builtin_interfaces.msg import Duration
from visualization_msgs.msg import Marker, MarkerArray

from puma_osc.core.obstacle_set import MarkerData
from puma_osc.core.stamps import ns_to_sec_nanosec, stamp_to_ns

COLOR = (0.85, 0.15, 0.1, 0.6)  # r, g, b, a of a drawn obstacle


def _duration_ns(d) -> int:
    return int(d.sec) * 1_000_000_000 + int(d.nanosec)


def markers_from_msg(msg: MarkerArray) -> list:
    """The MarkerData of every marker of ``msg``, in order (no check: ObstacleSet checks)."""
    out = []
    for m in msg.markers:
        p, o, s = m.pose.position, m.pose.orientation, m.scale
        out.append(MarkerData(
            ns=m.ns, id=int(m.id), type=int(m.type), action=int(m.action),
            frame_id=m.header.frame_id, stamp_ns=stamp_to_ns(m.header.stamp),
            position=(p.x, p.y, p.z), orientation=(o.x, o.y, o.z, o.w),
            scale=(s.x, s.y, s.z), lifetime_ns=_duration_ns(m.lifetime)))
    return out


def marker_msg(d: MarkerData) -> Marker:
    """One Marker with the fields of ``d`` (colour COLOR)."""
    m = Marker()
    m.header.frame_id = d.frame_id
    m.header.stamp.sec, m.header.stamp.nanosec = ns_to_sec_nanosec(int(d.stamp_ns))
    m.ns, m.id, m.type, m.action = d.ns, int(d.id), int(d.type), int(d.action)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in d.position)
    (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
     m.pose.orientation.w) = (float(v) for v in d.orientation)
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in d.scale)
    m.color.r, m.color.g, m.color.b, m.color.a = COLOR
    sec, nanosec = divmod(int(d.lifetime_ns), 1_000_000_000)
    m.lifetime = Duration(sec=sec, nanosec=nanosec)
    return m


def marker_array(markers) -> MarkerArray:
    """A MarkerArray of the MarkerData ``markers``, in order."""
    return MarkerArray(markers=[marker_msg(d) for d in markers])

"""Obstacles as data: the markers of ``/osc/obstacles`` checked and kept, without ROS.

``/osc/obstacles`` is a visualization_msgs/MarkerArray, so RViz and Foxglove draw it as it is.
``puma_osc.ros.markers`` turns each Marker into a ``MarkerData`` (plain fields); this module
decides what a message does to the set of obstacles in force. The servo and the sim each keep
an ``ObstacleSet`` fed by the same messages.

What a marker means:

* ``type``: SPHERE (2), CYLINDER (3) or CUBE (1); any other type is refused.
* ``header.frame_id``: ``base_link`` (empty means base_link, as for goals); any other frame is
  refused (no TF here).
* ``pose``: the solid's centre [m] and orientation (unit quaternion, x y z w; a cylinder's axis
  is its local z). ``scale`` [m]: SPHERE x = y = z = the diameter; CYLINDER x = y = the
  diameter, z = the height; CUBE x, y, z = the side lengths (RViz's reading).
* ``action``: ADD/MODIFY (0) puts the solid under key (ns, id), replacing one there; DELETE (2)
  removes key (ns, id) (an unknown key is no error); DELETEALL (3) removes every obstacle, or
  only those of ``ns`` when ns is not empty (the message's own definition).
* ``header.stamp``: the time the marker takes effect. Zero: when the message is received
  (``now_ns`` of ``receive``). A stamp later than ``now_ns`` waits until the node's clock
  reaches it (``advance``), so that the servo and the sim switch to a moved obstacle at the same
  tick, whatever the delivery delay, as long as the message comes before its stamp.
* ``lifetime``: the obstacle is removed once ``stamp + lifetime`` has passed (0 = for ever);
  the stamp is the effective one above.

A message is applied whole or not at all: if any marker of it is bad (non-finite pose or
size, a size <= 0, a sphere or cylinder whose x and y (and z) scales differ, another frame,
another type, a quaternion whose norm is not 1 within ``QUATERNION_NORM_TOLERANCE``, an
unknown action, a negative lifetime, or a set that would hold more than ``MAX_OBSTACLES``),
``receive`` raises ``InvalidInputError`` naming every bad marker and the set in force stays
as it was. Within one message the markers apply in order (a later one wins).
"""

from dataclasses import dataclass
import math

import numpy as np
import pinocchio as pin
from pinocchio import coal

from puma_osc.core.checks import all_finite as _finite
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.goals import quaternion_to_matrix

# visualization_msgs/Marker constants
CUBE, SPHERE, CYLINDER = 1, 2, 3
ADD, DELETE, DELETEALL = 0, 2, 3
KINDS = {SPHERE: 'sphere', CYLINDER: 'cylinder', CUBE: 'box'}
TYPE_OF_KIND = {kind: t for t, kind in KINDS.items()}

FRAMES = ('', 'base_link')
"""Frames an obstacle may be given in (empty means base_link)."""

MAX_OBSTACLES = 16
"""Obstacles in force at most: /osc/state reports every obstacle within rho_0 in this many
slots, and the servo's tick stays short."""

QUATERNION_NORM_TOLERANCE = 1e-3
"""|norm - 1| a marker's quaternion may have (the goals' tolerance)."""

SCALE_EQUAL_TOLERANCE = 1e-6
"""[m] how far a sphere's (or a cylinder's x and y) scales may differ."""

MAX_PENDING = 256
"""Messages with a future stamp kept at most (the oldest due first)."""


@dataclass(frozen=True)
class MarkerData:
    """One visualization_msgs/Marker as plain fields (no ROS types).

    stamp_ns, lifetime_ns [ns]; position (3,) [m]; orientation (x, y, z, w); scale (3,) [m].
    """

    ns: str
    id: int
    type: int
    action: int
    frame_id: str = 'base_link'
    stamp_ns: int = 0
    position: tuple = (0.0, 0.0, 0.0)
    orientation: tuple = (0.0, 0.0, 0.0, 1.0)
    scale: tuple = (0.0, 0.0, 0.0)
    lifetime_ns: int = 0

    @property
    def key(self) -> tuple:
        return (self.ns, int(self.id))

    @property
    def label(self) -> str:
        return f'{self.ns}/{self.id}' if self.ns else str(self.id)


@dataclass(frozen=True)
class Obstacle:
    """A solid in base_link: ``kind`` 'sphere' | 'cylinder' | 'box', centre (3,) [m], rotation
    R (3, 3), ``size``: sphere (radius,), cylinder (radius, half height), box half extents
    (3,) [m]; ``expires_ns`` [ns] or None (for ever). ``key`` = (ns, id)."""

    key: tuple
    kind: str
    center: np.ndarray
    R: np.ndarray
    size: tuple
    quaternion: tuple
    expires_ns: 'int | None' = None

    @property
    def label(self) -> str:
        ns, i = self.key
        return f'{ns}/{i}' if ns else str(i)

    @property
    def bounding_radius(self) -> float:
        """[m] radius of the smallest sphere about the centre that holds the solid."""
        if self.kind == 'sphere':
            return float(self.size[0])
        if self.kind == 'cylinder':
            return math.hypot(self.size[0], self.size[1])
        return math.sqrt(sum(h * h for h in self.size))

    def scale(self) -> tuple:
        """The marker scale (x, y, z) [m] that draws this solid."""
        if self.kind == 'sphere':
            return (2 * self.size[0],) * 3
        if self.kind == 'cylinder':
            return (2 * self.size[0], 2 * self.size[0], 2 * self.size[1])
        return tuple(2 * h for h in self.size)


def obstacle_from_marker(m: MarkerData, effective_ns: int) -> Obstacle:
    """The Obstacle an ADD marker describes; InvalidInputError saying what is wrong."""
    if m.type not in KINDS:
        raise InvalidInputError(f'marker {m.label}: type {m.type} is not SPHERE (2), '
                                'CYLINDER (3) or CUBE (1)')
    if m.frame_id not in FRAMES:
        raise InvalidInputError(f'marker {m.label}: frame_id must be base_link (or empty), '
                                f'got {m.frame_id!r}')
    pos, quat, scale = (tuple(float(v) for v in x) for x in (m.position, m.orientation,
                                                                 m.scale))
    if len(pos) != 3 or len(quat) != 4 or len(scale) != 3:
        raise InvalidInputError(f'marker {m.label}: expected a position (3), a quaternion (4) '
                                'and a scale (3)')
    if not _finite(pos) or not _finite(quat):
        raise InvalidInputError(f'marker {m.label}: the pose is not finite (position '
                                f'{list(pos)}, orientation {list(quat)})')
    if not _finite(scale) or min(scale) <= 0.0:
        raise InvalidInputError(f'marker {m.label}: expected a finite scale > 0 [m] on x, y '
                                f'and z, got {list(scale)}')
    norm = math.sqrt(sum(v * v for v in quat))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InvalidInputError(f'marker {m.label}: the orientation quaternion must have norm '
                                f'1, has {norm:.6g}')
    kind = KINDS[m.type]
    sx, sy, sz = scale
    if kind == 'sphere':
        if max(scale) - min(scale) > SCALE_EQUAL_TOLERANCE:
            raise InvalidInputError(f'marker {m.label}: a SPHERE needs scale x = y = z (the '
                                    f'diameter; an ellipsoid is not supported), got {list(scale)}')
        size = (sx / 2.0,)
    elif kind == 'cylinder':
        if abs(sx - sy) > SCALE_EQUAL_TOLERANCE:
            raise InvalidInputError(f'marker {m.label}: a CYLINDER needs scale x = y (the '
                                    f'diameter; an elliptic one is not supported), got '
                                    f'{list(scale)}')
        size = (sx / 2.0, sz / 2.0)
    else:
        size = (sx / 2.0, sy / 2.0, sz / 2.0)
    if m.lifetime_ns < 0:
        raise InvalidInputError(f'marker {m.label}: lifetime must be >= 0 (0 = for ever), got '
                                f'{m.lifetime_ns * 1e-9:g} s')
    q = tuple(v / norm for v in quat)
    expires = effective_ns + int(m.lifetime_ns) if m.lifetime_ns > 0 else None
    return Obstacle(m.key, kind, np.array(pos), quaternion_to_matrix(*q), size, q, expires)


def marker_for(obstacle: Obstacle, stamp_ns: int = 0, lifetime_ns: int = 0) -> MarkerData:
    """An ADD marker that describes ``obstacle`` (for publishing it)."""
    ns, i = obstacle.key
    return MarkerData(ns, i, TYPE_OF_KIND[obstacle.kind], ADD, 'base_link', int(stamp_ns),
                      tuple(float(v) for v in obstacle.center), tuple(obstacle.quaternion),
                      obstacle.scale(), int(lifetime_ns))


class ObstacleSet:
    """The obstacles in force, fed with marker messages (module docstring).

    ``obstacles`` (key -> Obstacle) is the set in force; ``version`` counts its changes (a
    consumer rebuilds what it derives from the set when it changed).
    """

    def __init__(self):
        self.obstacles = {}
        self.version = 0
        self._pending = []  # [(stamp_ns, sequence, [MarkerData])], sorted
        self._sequence = 0

    def __len__(self) -> int:
        return len(self.obstacles)

    def ordered(self) -> list:
        """The obstacles in force, sorted by key (a stable order for arrays and reports)."""
        return [self.obstacles[k] for k in sorted(self.obstacles)]

    def receive(self, markers, now_ns: int) -> int:
        """Take one message (a sequence of MarkerData) at the node's time ``now_ns`` [ns].

        Markers stamped later than ``now_ns`` wait for ``advance``; the rest apply now.
        Returns the number of markers applied now. Raises InvalidInputError (the set in force
        and the waiting messages unchanged) when any marker is bad.
        """
        markers = list(markers)
        errors = []
        for m in markers:
            if m.action == ADD:
                try:
                    obstacle_from_marker(m, 0)
                except InvalidInputError as e:
                    errors.append(str(e))
            elif m.action not in (DELETE, DELETEALL):
                errors.append(f'marker {m.label}: action {m.action} is not ADD/MODIFY (0), '
                              'DELETE (2) or DELETEALL (3)')
        if errors:
            raise InvalidInputError('; '.join(errors))
        due = [m for m in markers if m.stamp_ns <= now_ns]
        later = [m for m in markers if m.stamp_ns > now_ns]
        if due:
            self._apply(due, now_ns)
        for stamp in sorted({m.stamp_ns for m in later}):
            self._sequence += 1
            self._pending.append((stamp, self._sequence, [m for m in later
                                                          if m.stamp_ns == stamp]))
        self._pending.sort(key=lambda e: (e[0], e[1]))
        del self._pending[:-MAX_PENDING]
        return len(due)

    def advance(self, now_ns: int) -> bool:
        """Apply the waiting markers whose stamp has come and drop the obstacles whose lifetime
        has passed, at the node's time ``now_ns`` [ns]. Returns True when the set changed.

        A waiting message that would now break the set (more than MAX_OBSTACLES) is dropped
        (the ``dropped`` list says why)."""
        changed = False
        self.dropped = []
        while self._pending and self._pending[0][0] <= now_ns:
            stamp, _, markers = self._pending.pop(0)
            try:
                self._apply(markers, stamp)
                changed = True
            except InvalidInputError as e:
                self.dropped.append(str(e))
        gone = [k for k, o in self.obstacles.items()
                if o.expires_ns is not None and o.expires_ns <= now_ns]
        for k in gone:
            del self.obstacles[k]
        if gone:
            self.version += 1
            changed = True
        return changed

    def due(self, now_ns: int) -> bool:
        """True when ``advance(now_ns)`` has something to do (a waiting message whose stamp
        has come, or an obstacle whose lifetime has passed): a cheap test for every tick."""
        if self._pending and self._pending[0][0] <= now_ns:
            return True
        return any(o.expires_ns is not None and o.expires_ns <= now_ns
                   for o in self.obstacles.values())

    @property
    def pending(self) -> int:
        """Messages waiting for their stamp."""
        return len(self._pending)

    def _apply(self, markers, now_ns: int):
        new = dict(self.obstacles)
        for m in markers:
            effective = m.stamp_ns if m.stamp_ns > 0 else now_ns
            if m.action == ADD:
                new[m.key] = obstacle_from_marker(m, effective)
            elif m.action == DELETE:
                new.pop(m.key, None)
            else:  # DELETEALL: every obstacle, or those of its namespace
                new = {k: o for k, o in new.items() if m.ns and k[0] != m.ns}
        if len(new) > MAX_OBSTACLES:
            raise InvalidInputError(f'the message would make {len(new)} obstacles; at most '
                                    f'{MAX_OBSTACLES} are supported')
        self.obstacles = new
        self.version += 1


def coal_shape(kind: str, size):
    """The coal solid of an obstacle's ``kind`` and ``size`` (``Obstacle``): 'sphere'
    (radius,), 'box' half extents (3,), 'cylinder' (radius, half height) [m]; coal's Box and
    Cylinder take full lengths, a Cylinder's axis is its local z (as the marker's)."""
    if kind == 'sphere':
        return coal.Sphere(float(size[0]))
    if kind == 'box':
        return coal.Box(*(2.0 * float(h) for h in size))
    if kind == 'cylinder':
        return coal.Cylinder(float(size[0]), 2.0 * float(size[1]))
    raise InvalidInputError(f"kind: expected 'sphere', 'box' or 'cylinder', got {kind!r}")


def signed_distance(obstacle: Obstacle, point) -> float:
    """[m] coal's signed distance from ``point`` (3,) [m] to the solid: > 0 outside, the
    penetration depth (< 0) inside (a point is a sphere of radius 0)."""
    result = coal.DistanceResult()
    return coal.distance(coal.Sphere(0.0), coal.Transform3s(np.eye(3), np.asarray(point, float)),
                         coal_shape(obstacle.kind, obstacle.size),
                         coal.Transform3s(pin.SE3(obstacle.R, obstacle.center)),
                         coal.DistanceRequest(), result)


def clear_of_obstacles(obstacles, point, margin: float, what: str = 'the task point'):
    """InvalidInputError when ``point`` (3,) [m] lies inside an obstacle or closer than
    ``margin`` [m] to one (the influence distance rho_0 of the potential)."""
    for o in obstacles:
        d = signed_distance(o, point)
        if d <= 0.0:
            raise InvalidInputError(f'goal: {what} would be inside obstacle {o.label} '
                                    f'({o.kind}, {-d * 1e3:.1f} mm deep)')
        if d < margin:
            raise InvalidInputError(f'goal: {what} would be {d * 1e3:.1f} mm from obstacle '
                                    f'{o.label}, within its influence distance rho_0 = '
                                    f'{margin * 1e3:.0f} mm')


# -- obstacles from an experiment file -------------------------------------------------------


CONFIG_NS = 'experiment'
"""The marker namespace of obstacles from an experiment file (unless an entry gives one)."""


def _rpy_quaternion(rpy) -> tuple:
    """(x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll) for rpy = (roll, pitch, yaw) [rad]."""
    r, p, y = (float(v) / 2.0 for v in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def _floats(entry: dict, key: str, size: int, where: str, unit: str) -> tuple:
    value = entry.get(key)
    if not isinstance(value, (list, tuple)) or len(value) != size or \
            any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise InvalidInputError(f'{where}: {key} must be {size} numbers [{unit}], got {value!r}')
    return tuple(float(v) for v in value)


def _number(entry: dict, key: str, where: str, unit: str) -> float:
    value = entry.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidInputError(f'{where}: {key} must be a number [{unit}], got {value!r}')
    return float(value)


def markers_from_config(entries) -> list:
    """The obstacles of an experiment file: [(MarkerData (ADD), velocity (3,) [m/s] or None)].

    Each entry: ``id`` (int), ``type`` sphere | cylinder | box, ``position`` [x, y, z] [m] in
    base_link, sphere ``radius`` [m]; cylinder ``radius`` and ``height`` [m] (axis: local z);
    box ``size`` [x, y, z] (side lengths) [m]; optional ``rpy`` [roll, pitch, yaw] [rad]
    (R = Rz(yaw) Ry(pitch) Rx(roll)), ``ns`` (default CONFIG_NS), ``lifetime_s`` [s] (0: for
    ever) and ``velocity`` [vx, vy, vz] [m/s]: the obstacle moves at that constant velocity
    from the goal's first tick (bringup publishes its pose at the experiment's
    ``obstacle_rate_hz``). Every marker is checked as ``ObstacleSet.receive`` would; raises
    InvalidInputError naming the entry."""
    if entries is None:
        return []
    if not isinstance(entries, (list, tuple)):
        raise InvalidInputError(f'obstacles: expected a list of obstacles, got {entries!r}')
    out = []
    for i, e in enumerate(entries):
        where = f'obstacles[{i}]'
        if not isinstance(e, dict):
            raise InvalidInputError(f'{where}: expected a mapping, got {e!r}')
        known = {'id', 'type', 'position', 'radius', 'height', 'size', 'rpy', 'ns',
                 'lifetime_s', 'velocity'}
        unknown = sorted(set(e) - known)
        if unknown:
            raise InvalidInputError(f'{where}: unknown key(s) {unknown}; expected some of '
                                    f'{sorted(known)}')
        kind = e.get('type')
        if kind not in TYPE_OF_KIND:
            raise InvalidInputError(f'{where}: type must be one of {sorted(TYPE_OF_KIND)}, got '
                                    f'{kind!r}')
        marker_id = e.get('id')
        if isinstance(marker_id, bool) or not isinstance(marker_id, int):
            raise InvalidInputError(f'{where}: id must be an integer, got {marker_id!r}')
        position = _floats(e, 'position', 3, where, 'm')
        if kind == 'sphere':
            d = 2.0 * _number(e, 'radius', where, 'm')
            scale = (d, d, d)
        elif kind == 'cylinder':
            d = 2.0 * _number(e, 'radius', where, 'm')
            scale = (d, d, _number(e, 'height', where, 'm'))
        else:
            scale = _floats(e, 'size', 3, where, 'm')
        rpy = _floats(e, 'rpy', 3, where, 'rad') if 'rpy' in e else (0.0, 0.0, 0.0)
        lifetime = _number(e, 'lifetime_s', where, 's') if 'lifetime_s' in e else 0.0
        velocity = _floats(e, 'velocity', 3, where, 'm/s') if 'velocity' in e else None
        ns = e.get('ns', CONFIG_NS)
        if not isinstance(ns, str):
            raise InvalidInputError(f'{where}: ns must be a string, got {ns!r}')
        m = MarkerData(ns, marker_id, TYPE_OF_KIND[kind], ADD, 'base_link', 0, position,
                       _rpy_quaternion(rpy), scale, int(round(lifetime * 1e9)))
        try:
            obstacle_from_marker(m, 0)
        except InvalidInputError as err:
            raise InvalidInputError(f'{where}: {err}') from None
        out.append((m, velocity))
    return out


class ObstacleMover:
    """The whole obstacle set of an experiment, moved: message k (k = 0, 1, ...) holds every
    obstacle (ADD) at its pose at t_k = t0 + k period [ns], stamped t_k, a moving one at
    position + velocity (t_k - t0); ``due(now_ns)`` gives the messages not sent yet whose stamp
    is at most now_ns + lead_ns (sent ahead, so that they arrive before their stamp: the
    receivers apply a marker at its stamp)."""

    def __init__(self, entries, period_ns: int, lead_ns: int):
        self.entries = list(entries)
        self.period_ns = int(period_ns)
        self.lead_ns = int(lead_ns)
        self.t0_ns = None
        self.next_k = 0

    @property
    def moving(self) -> bool:
        return any(v is not None for _, v in self.entries)

    def start(self, t0_ns: int):
        """The motion starts at t0_ns [ns] (the goal's first tick)."""
        self.t0_ns = int(t0_ns)
        self.next_k = 0

    def message(self, k: int) -> list:
        """The MarkerData of message k."""
        stamp = self.t0_ns + k * self.period_ns
        dt = k * self.period_ns * 1e-9
        out = []
        for m, v in self.entries:
            position = m.position if v is None else tuple(p + vi * dt for p, vi in
                                                          zip(m.position, v, strict=True))
            out.append(MarkerData(m.ns, m.id, m.type, m.action, m.frame_id, stamp, position,
                                  m.orientation, m.scale, m.lifetime_ns))
        return out

    def due(self, now_ns: int) -> list:
        """The messages to send now (module doc), in order; none before ``start``."""
        if self.t0_ns is None or not self.moving:
            return []
        out = []
        while self.t0_ns + self.next_k * self.period_ns <= now_ns + self.lead_ns:
            out.append(self.message(self.next_k))
            self.next_k += 1
        return out

"""Obstacles in the plant: static PyBullet collision bodies, and the arm's clearance from them.

No ROS here. ``ObstacleBodies.sync`` makes the PyBullet world hold exactly the obstacles given
(``puma_osc.core.obstacle_set.Obstacle``): one static body (mass 0) per obstacle, a sphere, a box
or a cylinder (PyBullet's cylinder axis is its local z, as the marker's). A new obstacle gets a
body, a moved one is moved (``resetBasePositionAndOrientation``), one whose kind or size changed
is rebuilt, one that is gone is removed. The arm collides with them: a real contact pushes the
arm (PyBullet's contact impulses; the plant's rotor-inertia correction does not see them, as it
does not see the joint stops, so the motion in contact is approximate).

``ObstacleBodies.clearance`` is the ground truth of every obstacle metric: for each obstacle,
the smallest distance between the arm's collision shapes (every link of the URDF, the pedestal
included: the cylinders of ``puma_osc.core.robot.LINK_SHAPES``) and the obstacle, from
PyBullet's closest points (``getClosestPoints``, negative when they penetrate), with the
link it belongs to. It is independent of the controller's geometry (capsules and coal's
distances through Pinocchio, ``puma_osc.control.obstacles``).
"""

from dataclasses import dataclass
import math
import threading

import numpy as np
import pybullet

from puma_osc.core.obstacle_set import ObstacleSet

CLEARANCE_RANGE = 3.0
"""[m] distances are looked for up to this far (the arm reaches less than 1.5 m from its base;
an obstacle farther from every link is reported at this distance)."""

CONTACT_DISTANCE = 0.0
"""[m] a closest distance at or below this is a contact."""


@dataclass(frozen=True)
class Clearance:
    """The arm's clearance from each obstacle, in the order given to ``sync``.

    distance (K,) [m] (negative: penetration), link (K,) (PyBullet link index of the arm's
    nearest link; -1 the pedestal), min_distance [m] (inf with no obstacle), contact: some
    distance <= CONTACT_DISTANCE.
    """

    distance: np.ndarray
    link: np.ndarray
    min_distance: float
    contact: bool


def _pose(obstacle):
    x, y, z, w = (float(v) for v in obstacle.quaternion)
    return [float(v) for v in obstacle.center], [x, y, z, w]


class ObstacleBodies:
    """The obstacles of one PyBullet client (``client``) around the arm's body (``robot``)."""

    def __init__(self, client: int, robot: int):
        self.client = client
        self.robot = robot
        self._bodies = {}  # key -> (body id, kind, size)
        self._order = []  # keys in the order of the last sync

    def __len__(self) -> int:
        return len(self._order)

    def _create(self, obstacle) -> int:
        c = self.client
        if obstacle.kind == 'sphere':
            shape = pybullet.createCollisionShape(pybullet.GEOM_SPHERE,
                                                  radius=float(obstacle.size[0]),
                                                  physicsClientId=c)
        elif obstacle.kind == 'box':
            shape = pybullet.createCollisionShape(pybullet.GEOM_BOX,
                                                  halfExtents=[float(h) for h in obstacle.size],
                                                  physicsClientId=c)
        else:
            shape = pybullet.createCollisionShape(pybullet.GEOM_CYLINDER,
                                                  radius=float(obstacle.size[0]),
                                                  height=2.0 * float(obstacle.size[1]),
                                                  physicsClientId=c)
        position, orientation = _pose(obstacle)
        return pybullet.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape,
                                        basePosition=position, baseOrientation=orientation,
                                        physicsClientId=c)

    def sync(self, obstacles):
        """Make the world hold exactly ``obstacles`` (a sequence of Obstacle)."""
        c = self.client
        wanted = {o.key: o for o in obstacles}
        for key in [k for k in self._bodies if k not in wanted]:
            pybullet.removeBody(self._bodies.pop(key)[0], physicsClientId=c)
        for key, o in wanted.items():
            have = self._bodies.get(key)
            shape = (o.kind, tuple(float(v) for v in o.size))
            if have is not None and have[1:] != shape:
                pybullet.removeBody(have[0], physicsClientId=c)
                have = None
            if have is None:
                self._bodies[key] = (self._create(o),) + shape
            else:
                position, orientation = _pose(o)
                pybullet.resetBasePositionAndOrientation(have[0], position, orientation,
                                                         physicsClientId=c)
        self._order = [o.key for o in obstacles]

    def clearance(self) -> Clearance:
        """The arm's clearance from every obstacle now (module docstring)."""
        n = len(self._order)
        distance = np.full(n, CLEARANCE_RANGE)
        link = np.full(n, -2, dtype=int)
        for i, key in enumerate(self._order):
            points = pybullet.getClosestPoints(self.robot, self._bodies[key][0],
                                               CLEARANCE_RANGE, physicsClientId=self.client)
            for p in points:
                if p[8] < distance[i]:
                    distance[i] = p[8]
                    link[i] = p[3]
        low = float(distance.min()) if n else math.inf
        return Clearance(distance, link, low, bool(n and low <= CONTACT_DISTANCE))

    def remove_all(self):
        """Remove every obstacle body."""
        self.sync(())


class ObstacleWorld:
    """The obstacles of the plant fed from two threads: the executor receives the messages
    (``receive``), the thread that steps the physics makes the bodies follow the set
    (``sync``) and measures the clearance (``clearance``). One lock guards the set.

    Attributes:
        ids: the marker ids of the bodies, in the order of ``clearance`` (floats, as
            /sim/clearance carries them).
        in_contact: the last clearance was a contact.
    """

    def __init__(self, client: int, robot: int):
        self._lock = threading.Lock()
        self._set = ObstacleSet()
        self._bodies = ObstacleBodies(client, robot)
        self._version = self._set.version
        self.ids = []
        self.in_contact = False

    def __len__(self) -> int:
        """Bodies in the world (what ``clearance`` measures)."""
        return len(self._bodies)

    def in_force(self) -> int:
        """Obstacles in force in the set (received, not yet expired) [-]."""
        return len(self._set)

    def receive(self, markers, now_ns: int):
        """One /osc/obstacles message at sim time ``now_ns``; InvalidInputError if refused
        (the set unchanged)."""
        with self._lock:
            self._set.receive(markers, now_ns)

    def may_change(self) -> bool:
        """Something for ``sync`` to do, or bodies to measure (cheap; every real-time step)."""
        return self._set.version != self._version or bool(self._set.pending) or \
            bool(len(self._bodies))

    def sync(self, now_ns: int) -> 'list | None':
        """Make the bodies follow the set at sim time ``now_ns``; the obstacles now in the
        world when their number changed (to say so), else None."""
        with self._lock:
            if self._set.due(now_ns):
                self._set.advance(now_ns)
            if self._set.version == self._version:
                return None
            self._version = self._set.version
            obstacles = self._set.ordered()
        count = len(self._bodies)
        self._bodies.sync(obstacles)
        self.ids = [float(o.key[1]) for o in obstacles]
        return obstacles if len(obstacles) != count else None

    def clearance(self) -> 'tuple[Clearance, bool]':
        """The clearance now, and whether a contact began with it."""
        c = self._bodies.clearance()
        began = c.contact and not self.in_contact
        self.in_contact = c.contact
        return c, began

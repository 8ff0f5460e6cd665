"""Obstacles in the plant (sim_bridge.core.obstacles): PyBullet bodies that follow the obstacle
set, the clearance that is the metrics' ground truth, and real contacts."""

import distance_oracle as dist
import numpy as np
import pinocchio as pin
import pytest

from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.core.obstacle_set import ADD, CUBE, CYLINDER, SPHERE, MarkerData, ObstacleSet
from sim_bridge.core.obstacles import CLEARANCE_RANGE, ObstacleBodies
from sim_bridge.core.plant import Plant, PlantOptions

pytestmark = pytest.mark.closed_loop

PLANE_Y = -0.15005
TOOL = np.array([0.6709662599, PLANE_Y, 0.8790197058])  # task point at Q_PAPER_START


@pytest.fixture
def plant():
    p = Plant(PlantOptions(held_joints=tuple(robot.PLANAR_HELD)))
    yield p
    p.close()


def _set(*markers):
    s = ObstacleSet()
    s.receive(list(markers), 0)
    return s.ordered()


def _sphere(i, c, r=0.05):
    return MarkerData('', i, SPHERE, ADD, position=tuple(c), scale=(2 * r,) * 3)


def _exact_clearance(q, obstacle) -> float:
    """The exact distance between the URDF's collision cylinders (robot.LINK_SHAPES) at q and
    a sphere: the sphere centre's distance to each solid cylinder minus its radius."""
    model = build_model()
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    best = np.inf
    for link, shapes in robot.LINK_SHAPES.items():
        for a, b, r in shapes:
            M = data.oMi[link]
            p0, p1 = M.act(np.array(a, float)), M.act(np.array(b, float))
            axis = (p1 - p0) / np.linalg.norm(p1 - p0)
            z = np.array([0.0, 0.0, 1.0])
            v = np.cross(z, axis)
            R = np.eye(3) if np.linalg.norm(v) < 1e-12 else \
                pin.exp3(v / np.linalg.norm(v) * np.arccos(np.clip(z @ axis, -1, 1)))
            c = dist.point_to_solid(obstacle.center, (p0 + p1) / 2, R, 'cylinder',
                                    (r, np.linalg.norm(p1 - p0) / 2))
            best = min(best, c.depth - obstacle.size[0])
    return best


def test_clearance_agrees_with_exact_geometry(plant):
    """PyBullet's closest distance between the arm and a sphere equals the exact distance to
    the URDF's cylinders within 2 mm (PyBullet's collision margin), for spheres near the
    tool, the forearm and the elbow."""
    bodies = ObstacleBodies(plant.physics_client, plant.robot_body)
    for c in (TOOL + [0.02, 0.0, -0.12], (0.40, PLANE_Y, 1.08), (0.36, -0.10, 1.17)):
        obstacles = _set(_sphere(1, c))
        bodies.sync(obstacles)
        got = bodies.clearance()
        assert got.distance[0] == pytest.approx(_exact_clearance(plant.state().q,
                                                                 obstacles[0]), abs=2e-3)
        assert not got.contact


def test_bodies_follow_the_set(plant):
    """sync adds, moves, rebuilds (another size) and removes bodies; the clearance follows
    (each time equal to the exact one within 2 mm)."""
    bodies = ObstacleBodies(plant.physics_client, plant.robot_body)
    q = plant.state().q
    below = TOOL + [0.0, 0.0, -0.2]
    for obstacles in (_set(_sphere(1, below)), _set(_sphere(1, below + [0.0, 0.0, 0.05])),
                      _set(_sphere(1, below, r=0.08))):
        bodies.sync(obstacles)
        assert bodies.clearance().distance[0] == pytest.approx(
            _exact_clearance(q, obstacles[0]), abs=2e-3)
    bodies.sync(_set(_sphere(1, below, r=0.08),
                     MarkerData('', 2, CUBE, ADD, position=(0.0, 0.6, 0.5),
                                scale=(0.1, 0.1, 0.1)),
                     MarkerData('', 3, CYLINDER, ADD, position=(0.0, -0.6, 0.5),
                                scale=(0.1, 0.1, 0.3))))
    c = bodies.clearance()
    assert len(bodies) == 3 and c.min_distance == pytest.approx(c.distance.min())
    assert c.distance[1] > 0.3 and c.distance[2] > 0.3
    bodies.sync(())
    assert len(bodies) == 0 and bodies.clearance().min_distance == np.inf
    assert CLEARANCE_RANGE >= 1.0


def test_a_real_contact_is_seen_and_stops_the_arm(plant):
    """An arm that falls under gravity (no torque) onto a box below the tool touches it: the
    clearance reaches 0 (contact) and the tool does not pass through the box."""
    bodies = ObstacleBodies(plant.physics_client, plant.robot_body)
    top = TOOL[2] - 0.03 - 0.02  # the tool cylinder (r 0.03) 2 cm above the box
    bodies.sync(_set(MarkerData('', 1, CUBE, ADD, position=(TOOL[0], PLANE_Y, top - 0.05),
                                scale=(0.3, 0.3, 0.1))))
    plant.release_brakes()
    model = build_model()
    data = model.createData()
    contact, lowest = False, np.inf
    for _ in range(600):
        plant.step()
        contact |= bodies.clearance().contact
        pin.framesForwardKinematics(model, data, plant.state().q)
        lowest = min(lowest, float(data.oMf[model.getFrameId('tool')].translation[2]))
    assert contact
    assert lowest > top - 0.01  # held by the box (it would have fallen 0.1 m and more)

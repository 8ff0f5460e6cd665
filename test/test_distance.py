"""Distances between segments (and points) and solids: the oracle (test/distance_oracle.py)
checked against brute-force sampling (the solids' surfaces sampled densely, the segments
sampled densely), then coal's distances as the servo and the goal check compute them
(``ObstacleField.pairs``, ``obstacle_set.signed_distance``) checked against the oracle."""

import distance_oracle as dist
import numpy as np
import pinocchio as pin
import pytest

from puma_osc.control import obstacles as av
from puma_osc.core import robot
from puma_osc.core.goals import quaternion_to_matrix
from puma_osc.core.model import build_model
from puma_osc.core.obstacle_set import ADD, TYPE_OF_KIND, MarkerData, ObstacleSet, signed_distance
from puma_osc.core.opspace import OperationalSpaceModel

pytestmark = pytest.mark.pure

RNG = np.random.default_rng(11)


def _rotation():
    q = RNG.normal(size=4)
    return quaternion_to_matrix(*(q / np.linalg.norm(q)))


def _sphere_surface(c, r, n=200):
    u, v = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, 2 * n))
    pts = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1)
    return c + r * pts.reshape(-1, 3)


def _box_surface(c, R, h, n=120):
    faces = []
    g = np.linspace(-1, 1, n)
    a, b = np.meshgrid(g, g)
    a, b = a.ravel(), b.ravel()
    for axis in range(3):
        for sign in (-1, 1):
            p = np.zeros((a.size, 3))
            others = [i for i in range(3) if i != axis]
            p[:, axis] = sign * h[axis]
            p[:, others[0]] = a * h[others[0]]
            p[:, others[1]] = b * h[others[1]]
            faces.append(p)
    return c + np.vstack(faces) @ R.T


def _cylinder_surface(c, R, radius, half, n=160):
    ang = np.linspace(0, 2 * np.pi, 2 * n)
    z = np.linspace(-half, half, n)
    A, Z = np.meshgrid(ang, z)
    side = np.stack([radius * np.cos(A), radius * np.sin(A), Z], -1).reshape(-1, 3)
    rr = np.linspace(0, radius, n // 2)
    Ar, Rr = np.meshgrid(ang, rr)
    caps = [np.stack([Rr * np.cos(Ar), Rr * np.sin(Ar), np.full_like(Ar, s * half)],
                     -1).reshape(-1, 3) for s in (-1, 1)]
    return c + np.vstack([side] + caps) @ R.T


def _cases(kind):
    for _ in range(6):
        c = RNG.uniform(-0.2, 0.2, 3)
        R = _rotation()
        a = c + RNG.uniform(-0.5, 0.5, 3)
        b = a + RNG.uniform(-0.4, 0.4, 3)
        yield c, R, a, b
    c, R = np.zeros(3), np.eye(3)
    yield c, R, np.array([0.3, 0.0, 0.0]), np.array([0.3, 0.0, 0.0])  # a point
    yield c, R, np.array([-0.3, 0.02, 0.01]), np.array([0.3, 0.02, 0.01])  # through it


SOLIDS = {
    'sphere': (0.08, lambda c, R: _sphere_surface(c, 0.08),
               lambda p, c, R: np.linalg.norm(p - c) <= 0.08),
    'box': ((0.05, 0.1, 0.03), lambda c, R: _box_surface(c, R, np.array([0.05, 0.1, 0.03])),
            lambda p, c, R: bool(np.all(np.abs(R.T @ (p - c)) <= [0.05, 0.1, 0.03]))),
    'cylinder': ((0.04, 0.1), lambda c, R: _cylinder_surface(c, R, 0.04, 0.1),
                 lambda p, c, R: bool(np.hypot(*(R.T @ (p - c))[:2]) <= 0.04
                                      and abs((R.T @ (p - c))[2]) <= 0.1)),
}


def _closest(kind, a, b, c, R):
    size = SOLIDS[kind][0]
    if kind == 'sphere':
        return dist.segment_to_sphere(a, b, c, size)
    return dist.segment_to_solid(a, b, c, R, kind, size)


@pytest.mark.parametrize('kind', sorted(SOLIDS))
def test_point_distance_matches_surface_sampling(kind):
    """A point's distance to the solid equals the least distance to ~10^5 samples of its
    surface (within their spacing), for random points outside, with random rotations."""
    size, surface, inside = SOLIDS[kind]
    for _ in range(12):
        c, R = RNG.uniform(-0.1, 0.1, 3), _rotation()
        S = surface(c, R)
        p = c + RNG.normal(size=3) * 0.15
        if inside(p, c, R):
            continue
        got = dist.point_to_solid(p, c, R, kind, size)
        ref = float(np.sqrt(((S - p) ** 2).sum(1).min()))
        assert got.d == pytest.approx(ref, abs=1.5e-3)
        assert np.linalg.norm(got.p - got.q) == pytest.approx(got.d, abs=1e-12)
        assert _on_surface(kind, size, R.T @ (got.q - c)), (kind, got.q)  # exactly there


def _on_surface(kind, size, q) -> bool:
    """q (the solid's frame) lies on the surface of the solid, by its definition."""
    tol = 1e-9
    if kind == 'sphere':
        return abs(np.linalg.norm(q) - size) < tol
    if kind == 'box':
        h = np.asarray(size)
        return bool(np.all(np.abs(q) <= h + tol) and np.any(np.abs(np.abs(q) - h) < tol))
    radius, half = size
    r = float(np.hypot(q[0], q[1]))
    side = abs(r - radius) < tol and abs(q[2]) <= half + tol
    cap = abs(abs(q[2]) - half) < tol and r <= radius + tol
    return side or cap


@pytest.mark.parametrize('kind', sorted(SOLIDS))
def test_segment_distance_is_the_minimum_over_dense_samples(kind):
    """A segment's distance equals the minimum of the point distances over 4000 samples of
    the segment (never above it, within 1e-5 m of it), random segments and rotations, a
    degenerate one and one through the solid (0)."""
    size, _, inside = SOLIDS[kind]
    for c, R, a, b in _cases(kind):
        got = _closest(kind, a, b, c, R)
        P = a + np.linspace(0, 1, 4000)[:, None] * (b - a)
        sampled = min(dist.point_to_solid(p, c, R, kind, size).d for p in P)
        assert got.d <= sampled + 1e-12
        assert got.d == pytest.approx(sampled, abs=1e-5)
        if any(inside(p, c, R) for p in P):
            assert got.d == 0.0 and got.depth <= 0.0
        else:
            np.testing.assert_allclose(got.p - got.q, got.d * got.n, atol=1e-9)


def test_direction_is_the_gradient_of_the_distance():
    """n is the gradient of d with respect to a translation of the segment (finite
    differences, 1e-6 m)."""
    c, R = np.zeros(3), _rotation()
    a, b = np.array([0.2, 0.15, -0.1]), np.array([0.25, -0.1, 0.12])
    for kind, size in (('box', (0.05, 0.1, 0.03)), ('cylinder', (0.04, 0.1))):
        got = dist.segment_to_solid(a, b, c, R, kind, size)
        eps = 1e-6
        grad = [(dist.segment_to_solid(a + e, b + e, c, R, kind, size).d
                 - dist.segment_to_solid(a - e, b - e, c, R, kind, size).d) / (2 * eps)
                for e in np.eye(3) * eps]
        np.testing.assert_allclose(grad, got.n, atol=1e-6)


def test_depth_inside_is_negative_with_an_outward_normal():
    """A point inside a box is reported at d = 0 with depth = minus the distance to the
    nearest face, and n that face's outward normal."""
    got = dist.point_to_solid(np.array([0.04, 0.0, 0.0]), np.zeros(3), np.eye(3), 'box',
                              (0.05, 0.1, 0.03))
    assert got.d == 0.0
    assert got.depth == pytest.approx(-0.01)
    np.testing.assert_allclose(got.n, [1.0, 0.0, 0.0])


def test_many_segments_to_points_matches_the_single_function():
    """The vectorised segments-to-points distances equal segment_to_sphere's (radius 0)."""
    A = RNG.uniform(-0.5, 0.5, (5, 3))
    B = A + RNG.uniform(-0.3, 0.3, (5, 3))
    C = RNG.uniform(-0.5, 0.5, (7, 3))
    t, P, r = dist.segments_to_points(A, B, C)
    for s in range(5):
        for k in range(7):
            one = dist.segment_to_sphere(A[s], B[s], C[k], 0.0)
            assert r[s, k] == pytest.approx(np.linalg.norm(one.p - C[k]), abs=1e-12)
            assert t[s, k] == pytest.approx(one.t, abs=1e-12)


# -- coal's distances, as the package computes them, against the oracle -----------------------

def _obstacle(kind, c, R):
    """An Obstacle of SOLIDS[kind] at c with rotation R (through a marker, as the servo's)."""
    size = SOLIDS[kind][0]
    if kind == 'sphere':
        scale = (2 * size,) * 3
    elif kind == 'box':
        scale = tuple(2 * h for h in size)
    else:
        scale = (2 * size[0], 2 * size[0], 2 * size[1])
    quat = tuple(pin.Quaternion(R).coeffs())  # x, y, z, w
    s = ObstacleSet()
    s.receive([MarkerData('', 1, TYPE_OF_KIND[kind], ADD, position=tuple(c), orientation=quat,
                          scale=scale)], 0)
    return s.ordered()[0]


@pytest.mark.parametrize('coords', ['planar', 'spatial'])
def test_capsule_distances_from_coal_match_the_oracle(coords):
    """ObstacleField.pairs (coal through Pinocchio) gives, for every capsule and a sphere, a
    box and a cylinder placed at random near the arm in random configurations, the oracle's
    rho = d(axis, solid) - radius (1e-7 m), its axis point P and its direction N (1e-5)
    wherever they do not touch."""
    osm = OperationalSpaceModel(build_model(), coords)
    field = av.ObstacleField(osm, av.AvoidanceGains(rho_0=0.3, points=tuple(av.CAPSULES)))
    compared = 0
    for _ in range(8):
        q = robot.Q_PAPER_START + RNG.uniform(-0.4, 0.4, 6) * (
            [0, 1, 1, 0, 1, 0] if coords == 'planar' else 1.0)
        pin.forwardKinematics(osm.model, osm.data, q)
        tool = osm.data.oMi[6].translation
        obstacles = [_obstacle(kind, tool + RNG.uniform(-0.25, 0.25, 3), _rotation())
                     for kind in ('sphere', 'box', 'cylinder')]
        arrays = av.ObstacleArrays(obstacles)
        s, k, rho, P, N, _ = field.pairs(arrays)
        for si, ki, r, p, n in zip(s, k, rho, P, N, strict=True):
            cap = av.CAPSULES[field.gains.points[si]]
            H = osm.data.oMi[cap.joint]
            a, b = H.act(np.array(cap.a)), H.act(np.array(cap.b))
            o = obstacles[ki]
            ref = _closest(o.kind, a, b, o.center, o.R)
            if ref.d <= cap.radius + 1e-4:
                continue  # touching: coal's penetration depth is another measure
            assert r == pytest.approx(ref.d - cap.radius, abs=1e-7)
            np.testing.assert_allclose(n, ref.n, atol=1e-5)
            np.testing.assert_allclose(p, ref.p, atol=1e-5)
            compared += 1
    assert compared >= 20


@pytest.mark.parametrize('kind', sorted(SOLIDS))
def test_signed_distance_of_a_point_from_coal_matches_the_oracle(kind):
    """obstacle_set.signed_distance (coal) equals the oracle's distance outside and its depth
    (minus the distance to the nearest face) inside, for random points and rotations."""
    size = SOLIDS[kind][0]
    for _ in range(30):
        c, R = RNG.uniform(-0.1, 0.1, 3), _rotation()
        p = c + RNG.normal(size=3) * 0.07
        ref = dist.point_to_solid(p, c, R, kind, size)
        got = signed_distance(_obstacle(kind, c, R), p)
        assert got == pytest.approx(ref.d if ref.d > 0.0 else ref.depth, abs=1e-7)

"""The tests' oracle: exact distances between segments (capsule axes, points) and convex
solids: sphere, box, finite cylinder, written out in numpy. The package computes its distances
with coal through Pinocchio (``puma_osc.control.obstacles``, ``obstacle_set.signed_distance``);
test_distance.py checks this oracle by brute-force sampling and coal against it.

Conventions (every length in metres, in one frame, e.g. base_link):

* a segment is its two end points ``a``, ``b`` (3,); a point is the segment with a == b;
* a solid is given by its centre ``c`` (3,), its rotation ``R`` (3, 3) (columns: the solid's
  axes in the frame; a cylinder's axis is its local z, as in visualization_msgs/Marker) and
  its size: sphere radius; box half extents ``h`` (3,); cylinder radius and half height.

Every function returns a ``Closest``: the distance d >= 0 between the segment and the solid
(0 when they touch or intersect), the segment's parameter t in [0, 1] and point
p = a + t (b - a) where it is reached, the solid's point q closest to p, and the unit
direction n from q to p. While d > 0, n is the gradient of d with respect to a translation of
the segment (moving the segment by dx changes d by n . dx to first order: the envelope theorem
at the minimising pair), so a force along n pushes the segment away from the solid.

When the segment meets the solid (d = 0) ``depth`` says how deep: the solid's signed distance at
the segment point closest to the solid's centre (negative inside, e.g. -0.01 for 1 cm deep),
and n is the outward normal there (sphere: radial; box: the nearest face; cylinder: radial or
axial, whichever face is nearer). Outside, depth = d.

How (``segment_to_solid``): d(t)^2 = |p(t) - proj(p(t))|^2 is convex in t (the squared
distance to a convex set along a line) and C^1, with derivative 2 (p - proj(p)) . (b - a)
(the gradient of a squared distance to a convex set is twice the offset to its projection).
Its minimiser over [0, 1] is an end point or the root of that derivative, found by a
bracketed secant iteration (Illinois) to ``T_TOLERANCE``; d itself is then accurate to second
order. The sphere has a closed form (the segment point closest to the centre).
"""

from dataclasses import dataclass
import math

import numpy as np

T_TOLERANCE = 1e-12
"""[-] bracket width on the segment parameter at which the secant iteration stops."""

MAX_ITERATIONS = 60
"""Secant steps at most (the iteration halves the bracket when it stalls, so this bounds it)."""

_EPS = 1e-15


@dataclass(frozen=True)
class Closest:
    """The closest pair between a segment and a solid (see the module docstring).

    d [m] >= 0; t [-]; p, q (3,) [m] on the segment and on the solid; n (3,) unit, from q to p
    (outward); depth [m]: d outside, the signed depth (<= 0) when they meet.
    """

    d: float
    t: float
    p: np.ndarray
    q: np.ndarray
    n: np.ndarray
    depth: float


# -- projections of a point onto a solid, in the solid's frame ---------------------------------


def _project_box(x, y, z, hx, hy, hz):
    """The point of the box [-h, h]^3 closest to (x, y, z) (itself when inside)."""
    return (min(max(x, -hx), hx), min(max(y, -hy), hy), min(max(z, -hz), hz))


def _project_cylinder(x, y, z, radius, half):
    """The point of the solid cylinder {x^2 + y^2 <= radius^2, |z| <= half} closest to
    (x, y, z) (itself when inside)."""
    r = math.hypot(x, y)
    if r > radius:
        f = radius / r
        x, y = x * f, y * f
    return x, y, min(max(z, -half), half)


def _signed_box(x, y, z, hx, hy, hz):
    """(signed distance, outward normal) of a point to the box; inside: minus the distance to
    the nearest face, whose normal is returned."""
    qx, qy, qz = _project_box(x, y, z, hx, hy, hz)
    dx, dy, dz = x - qx, y - qy, z - qz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d > 0.0:
        return d, (dx / d, dy / d, dz / d)
    gaps = (hx - abs(x), hy - abs(y), hz - abs(z))
    i = min(range(3), key=gaps.__getitem__)
    n = [0.0, 0.0, 0.0]
    n[i] = 1.0 if (x, y, z)[i] >= 0.0 else -1.0
    return -gaps[i], tuple(n)


def _signed_cylinder(x, y, z, radius, half):
    """(signed distance, outward normal) of a point to the solid cylinder."""
    qx, qy, qz = _project_cylinder(x, y, z, radius, half)
    dx, dy, dz = x - qx, y - qy, z - qz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d > 0.0:
        return d, (dx / d, dy / d, dz / d)
    r = math.hypot(x, y)
    side, cap = radius - r, half - abs(z)
    if side <= cap and r > _EPS:
        return -side, (x / r, y / r, 0.0)
    if side <= cap:  # on the axis: any radial direction; take the solid's x
        return -side, (1.0, 0.0, 0.0)
    return -cap, (0.0, 0.0, 1.0 if z >= 0.0 else -1.0)


# -- the segment against a solid given by its projection ---------------------------------------


def _minimise(project, ax, ay, az, dx, dy, dz):
    """argmin over t in [0, 1] of |p(t) - proj(p(t))|, p(t) = a + t d (solid frame)."""

    def slope(t):
        x, y, z = ax + t * dx, ay + t * dy, az + t * dz
        qx, qy, qz = project(x, y, z)
        return (x - qx) * dx + (y - qy) * dy + (z - qz) * dz

    if dx * dx + dy * dy + dz * dz <= _EPS * _EPS:
        return 0.0
    lo, hi = 0.0, 1.0
    g_lo, g_hi = slope(lo), slope(hi)
    if g_lo >= 0.0:
        return 0.0
    if g_hi <= 0.0:
        return 1.0
    side = 0
    for _ in range(MAX_ITERATIONS):
        if hi - lo <= T_TOLERANCE:
            break
        t = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if not lo < t < hi:
            t = 0.5 * (lo + hi)
        g = slope(t)
        if g == 0.0:
            return t
        if g < 0.0:
            lo, g_lo = t, g
            if side == -1:
                g_hi *= 0.5  # Illinois: the same end kept twice, halve the other's value
            side = -1
        else:
            hi, g_hi = t, g
            if side == 1:
                g_lo *= 0.5
            side = 1
    return 0.5 * (lo + hi)


def segment_to_solid(a, b, c, R, kind: str, size) -> Closest:
    """The closest pair between segment [a, b] and a box or cylinder (module docstring).

    kind: 'box' with size = half extents (3,) [m], or 'cylinder' with size = (radius, half
    height) [m]; c (3,) centre [m]; R (3, 3) rotation of the solid in the frame of a, b.
    """
    R = np.asarray(R, dtype=float)
    c = np.asarray(c, dtype=float)
    a_loc = R.T @ (np.asarray(a, dtype=float) - c)
    d_loc = R.T @ (np.asarray(b, dtype=float) - np.asarray(a, dtype=float))
    if kind == 'box':
        hx, hy, hz = (float(v) for v in size)

        def project(x, y, z):
            return _project_box(x, y, z, hx, hy, hz)

        def signed(x, y, z):
            return _signed_box(x, y, z, hx, hy, hz)
    elif kind == 'cylinder':
        radius, half = float(size[0]), float(size[1])

        def project(x, y, z):
            return _project_cylinder(x, y, z, radius, half)

        def signed(x, y, z):
            return _signed_cylinder(x, y, z, radius, half)
    else:
        raise ValueError(f"kind: expected 'box' or 'cylinder', got {kind!r}")
    ax, ay, az = a_loc.tolist()
    dx, dy, dz = d_loc.tolist()
    t = _minimise(project, ax, ay, az, dx, dy, dz)
    p_loc = (ax + t * dx, ay + t * dy, az + t * dz)
    q_loc = project(*p_loc)
    off = (p_loc[0] - q_loc[0], p_loc[1] - q_loc[1], p_loc[2] - q_loc[2])
    d = math.sqrt(off[0] ** 2 + off[1] ** 2 + off[2] ** 2)
    if d > 0.0:
        n_loc = (off[0] / d, off[1] / d, off[2] / d)
        depth = d
    else:
        # They meet: the segment point nearest the centre, its depth and the nearest face.
        dd = dx * dx + dy * dy + dz * dz
        t = 0.0 if dd <= _EPS * _EPS else min(max(-(ax * dx + ay * dy + az * dz) / dd, 0.0),
                                              1.0)
        p_loc = (ax + t * dx, ay + t * dy, az + t * dz)
        depth, n_loc = signed(*p_loc)
        depth = min(depth, 0.0)
        q_loc = p_loc
    p = c + R @ np.array(p_loc)
    q = c + R @ np.array(q_loc)
    return Closest(d, t, p, q, R @ np.array(n_loc), depth)


def segment_to_sphere(a, b, c, radius: float) -> Closest:
    """The closest pair between segment [a, b] and a sphere (centre c, radius) (closed form:
    the segment point nearest the centre)."""
    a = np.asarray(a, dtype=float)
    c = np.asarray(c, dtype=float)
    d_vec = np.asarray(b, dtype=float) - a
    dd = float(d_vec @ d_vec)
    t = 0.0 if dd <= _EPS * _EPS else min(max(float((c - a) @ d_vec) / dd, 0.0), 1.0)
    p = a + t * d_vec
    off = p - c
    r = float(math.sqrt(off @ off))
    n = off / r if r > _EPS else np.array([1.0, 0.0, 0.0])
    depth = r - radius
    q = c + radius * n
    if depth <= 0.0:
        return Closest(0.0, t, p, p.copy(), n, depth)
    return Closest(depth, t, p, q, n, depth)


def point_to_solid(p, c, R, kind: str, size) -> Closest:
    """``segment_to_sphere`` / ``segment_to_solid`` for the point p (a == b)."""
    if kind == 'sphere':
        return segment_to_sphere(p, p, c, float(size))
    return segment_to_solid(p, p, c, R, kind, size)


# -- many segments against many spheres at once --------------------------------------------


def segments_to_points(A, B, C):
    """For every segment i (A[i], B[i]) (S, 3) and point j C[j] (K, 3): the parameter t (S, K)
    of the segment point nearest to C[j], that point P (S, K, 3) and the distance r (S, K)
    [m]. The sphere distances are r - radius; a solid inside a sphere of radius rb around C[j]
    is at least r - rb away."""
    D = B - A  # (S, 3)
    dd = (D * D).sum(axis=1)
    dd[dd <= _EPS * _EPS] = 1.0
    AC = C[None, :, :] - A[:, None, :]  # (S, K, 3)
    t = np.clip((AC @ D[:, :, None])[:, :, 0] / dd[:, None], 0.0, 1.0)
    P = A[:, None, :] + t[:, :, None] * D[:, None, :]
    off = P - C[None, :, :]
    r = np.sqrt((off * off).sum(axis=2))
    return t, P, r

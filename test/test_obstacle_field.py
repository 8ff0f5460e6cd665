"""The avoidance law (puma_osc.control.obstacles): the FIRAS potential and its force, the
torque mapping Gamma = sum J_p^T F_p, the inertia scaling, the approach-speed limit, local
minima, and the goal check. Finite differences with fixed steps; no ROS."""

from dataclasses import replace
import math

import numpy as np
import pinocchio as pin
import pytest

from puma_osc.control import obstacles as av
from puma_osc.control import sliding
from puma_osc.control.gains import SlidingGains, axis_layout
from puma_osc.core import robot
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.model import build_model
from puma_osc.core.obstacle_set import ADD, CUBE, CYLINDER, SPHERE, MarkerData, ObstacleSet
from puma_osc.core.opspace import OperationalSpaceModel

pytestmark = pytest.mark.pure

G = av.AvoidanceGains()
Q0 = robot.Q_PAPER_START.copy()
PLANE_Y = -0.15005
TOOL = np.array([0.6709662599, PLANE_Y, 0.8790197058])  # the task point at Q0


def _arrays(*markers):
    s = ObstacleSet()
    s.receive(list(markers), 0)
    return av.ObstacleArrays(s.ordered())


def _sphere(i, c, r=0.05):
    return MarkerData('', i, SPHERE, ADD, position=tuple(c), scale=(2 * r,) * 3)


def _field(coords='planar', **kw):
    osm = OperationalSpaceModel(build_model(), coords)
    return osm, av.ObstacleField(osm, av.AvoidanceGains(**kw))


def _evaluate(osm, field, q, arrays, x_tilde=None, state=None, stamp=0):
    kin = osm.kinematics(q, np.zeros(6))
    d = osm.evaluate(q)
    osm.kinematics(q, np.zeros(6))  # the field reads the placements of the last kinematics
    m = osm.m
    x_tilde = np.zeros(m) if x_tilde is None else x_tilde
    layout = axis_layout(m, osm.position_axes, osm.orientation_axes)
    gains = SlidingGains.from_table1(m, osm.position_axes, osm.orientation_axes)
    desired = av.desired_velocity_blocks('sliding', gains, layout, x_tilde)
    return field.evaluate(q, kin.J, x_tilde, np.zeros(m), d.Lambda, desired, arrays,
                          state or av.AvoidanceState(), stamp)


# -- the potential -------------------------------------------------------------------------

def test_force_is_minus_the_derivative_of_the_potential():
    """a(rho) = -dU/drho by central differences (1e-7 m), inside rho_0, where the cap acts
    (below rho_cap) and between."""
    rho_cap = G.rho_cap
    for rho in np.r_[np.linspace(0.3 * rho_cap, 0.999 * G.rho_0, 40), rho_cap * 1.01]:
        h = 1e-7
        du = (av.firas_potential(rho + h, G.eta, G.rho_0, G.accel_max)
              - av.firas_potential(rho - h, G.eta, G.rho_0, G.accel_max)) / (2 * h)
        assert av.firas_accel(rho, G.eta, G.rho_0, G.accel_max) == pytest.approx(-du,
                                                                                 rel=1e-5)


def test_firas_formula():
    """U = eta/2 (1/rho - 1/rho_0)^2 and a = eta (1/rho - 1/rho_0) / rho^2 where not capped."""
    rho = 0.04
    assert av.firas_potential(rho, 2.0, 0.05) == pytest.approx(0.5 * 2.0 * (25 - 20) ** 2)
    assert av.firas_accel(rho, 2.0, 0.05) == pytest.approx(2.0 * 5 / 0.04 ** 2)
    assert av.firas_accel(-0.01, G.eta, G.rho_0, G.accel_max) == G.accel_max


def test_zero_beyond_rho_0():
    """No potential and no force at or beyond rho_0; a sphere just beyond rho_0 of every
    capsule gives no torque, no pair, scale 1."""
    for rho in (G.rho_0, G.rho_0 * 1.001, 1.0, 10.0):
        assert av.firas_accel(rho, G.eta, G.rho_0, G.accel_max) == 0.0
        assert av.firas_potential(rho, G.eta, G.rho_0, G.accel_max) == 0.0
    osm, field = _field()
    # below the tool: the tool capsule (r 0.03) is the nearest; 1 mm beyond rho_0
    c = TOOL - [0.0, 0.0, 0.05 + 0.03 + G.rho_0 + 1e-3]
    out = _evaluate(osm, field, Q0, _arrays(_sphere(1, c)))
    assert not out.tau.any() and out.scale == 1.0 and out.within == 0


def test_continuity_at_rho_0():
    """The potential, the force and the torque go to 0 as rho -> rho_0 from inside; the
    approach fraction goes to 1."""
    eps = 1e-6
    assert av.firas_potential(G.rho_0 - eps, G.eta, G.rho_0) < 1e-10
    assert av.firas_accel(G.rho_0 - eps, G.eta, G.rho_0) < 1e-2
    assert av.approach_fraction(G.rho_0 - eps, G.rho_stop, G.rho_0) == pytest.approx(1.0,
                                                                                     abs=1e-4)
    osm, field = _field()
    taus = []
    for gap in (G.rho_0 - 1e-3, G.rho_0 - 1e-4, G.rho_0 - 1e-5):
        c = TOOL - [0.0, 0.0, 0.05 + 0.03 + gap]
        taus.append(np.abs(_evaluate(osm, field, Q0, _arrays(_sphere(1, c))).tau).max())
    # a(rho) ~ (rho_0 - rho) near rho_0: ten times nearer, ten times smaller
    assert taus[0] > 0 and taus[1] / taus[0] == pytest.approx(0.1, rel=0.1)
    assert taus[2] / taus[1] == pytest.approx(0.1, rel=0.1)


# -- the torque mapping ----------------------------------------------------------------------

def _potential(osm, field, q, arrays):
    """V(q) = sum over pairs of U(rho) [J per kg]: 1 kg per PSP (scaling 'unit')."""
    pin.forwardKinematics(osm.model, osm.data, q)
    _, _, rho, _, _, _ = field.pairs(arrays)
    g = field.gains
    return float(np.sum(av.firas_potential(rho, g.eta, g.rho_0, g.accel_max)))


@pytest.mark.parametrize('coords', ['planar', 'spatial'])
def test_torque_is_minus_the_joint_gradient_of_the_potential(coords):
    """With scaling 'unit' (F = -grad U, 1 kg), Gamma_O = sum J_p^T F_p equals -dV/dq by
    central differences (1e-5 rad: coal's GJK resolves a box's or a cylinder's distance to
    about 1e-12 m, which a 1e-7 rad step would divide into the derivative) for a sphere, a box
    and a cylinder near the tool, the wrist and the forearm at once (rotated generically: a
    segment parallel to a face has a kink in its distance, where no derivative exists)."""
    osm, field = _field(coords, scaling='unit', points=tuple(av.CAPSULES))
    c = 2 ** -0.5
    arrays = _arrays(
        _sphere(1, TOOL + [0.02, 0.0, -0.11]),
        MarkerData('', 2, CUBE, ADD, position=(0.60, PLANE_Y, 0.99),
                   orientation=tuple(np.array([0.2, 0.3, 0.1, 0.9]) / math.sqrt(0.95)),
                   scale=(0.06, 0.3, 0.04)),
        MarkerData('', 3, CYLINDER, ADD, position=(0.40, PLANE_Y + 0.02, 0.89),
                   orientation=(c, 0.0, 0.0, c), scale=(0.05, 0.05, 0.3)))
    q = Q0.copy()
    out = _evaluate(osm, field, q, arrays)
    assert out.within == 3
    for k in osm.active:
        e = np.zeros(6)
        e[k] = 1e-5
        dv = (_potential(osm, field, q + e, arrays) - _potential(osm, field, q - e, arrays)) \
            / 2e-5
        assert out.tau[k] == pytest.approx(-dv, rel=1e-5, abs=1e-6)
    held = np.setdiff1d(np.arange(6), osm.active)
    assert not out.tau[held].any()


def test_inertia_scaling_gives_the_point_the_potentials_acceleration():
    """With scaling 'inertia', the torque of one PSP alone accelerates that point by a n
    (J_p M^-1 Gamma = a n), 6 joints free, a sphere near the forearm."""
    osm, field = _field('spatial', points=('forearm',), mass_max=1e6)
    arrays = _arrays(_sphere(1, (0.40, PLANE_Y, 1.02)))
    q = Q0.copy()
    pin.forwardKinematics(osm.model, osm.data, q)
    s, k, rho, P, N, _ = field.pairs(arrays)
    assert rho.size == 1
    out = _evaluate(osm, field, q, arrays)
    M = pin.crba(osm.model, osm.data, q)
    M = np.triu(M) + np.triu(M, 1).T
    Jp = field.jacobians(s, P)[0]
    accel = av.firas_accel(rho[0], field.gains.eta, field.gains.rho_0, field.gains.accel_max)
    np.testing.assert_allclose(Jp @ np.linalg.solve(M, out.tau), accel * N[0], rtol=1e-8,
                               atol=1e-10)


def _three_spheres(osm):
    """Spheres near the tool, the forearm and the shoulder (every capsule within 0.3 m)."""
    pin.forwardKinematics(osm.model, osm.data, Q0)
    shoulder = osm.data.oMi[2].translation + [0.25, 0.0, 0.0]
    return _arrays(_sphere(1, TOOL + [0.05, 0.0, -0.15]), _sphere(2, (0.35, PLANE_Y, 1.05)),
                   _sphere(3, shoulder))


@pytest.mark.parametrize('coords', ['planar', 'spatial'])
def test_point_jacobians_are_the_points_velocities(coords):
    """J_p (one computeJointJacobians, shifted to the point) times a unit joint rate is the
    velocity of the PSP fixed on its link, by central differences of its placement (1e-6 rad),
    for a PSP on every capsule; zero for the joints downstream of its link."""
    osm, field = _field(coords, rho_0=0.3, points=tuple(av.CAPSULES))
    arrays = _three_spheres(osm)
    q = Q0 + np.array([0.0, 0.1, -0.2, 0.0, 0.3, 0.0])
    if coords == 'spatial':
        q += [0.2, 0.0, 0.0, 0.4, 0.0, -0.3]
    pin.forwardKinematics(osm.model, osm.data, q)
    s, _, _, P, _, _ = field.pairs(arrays)
    assert set(s.tolist()) == set(range(len(av.CAPSULES)))
    Jp = field.jacobians(s, P)
    joints = [av.CAPSULES[field.gains.points[i]].joint for i in s]
    local = [osm.data.oMi[j].actInv(p) for j, p in zip(joints, P, strict=True)]
    data = osm.model.createData()
    for col, k in enumerate(osm.active):
        e = np.zeros(6)
        e[k] = 1e-6
        moved = []
        for dq in (e, -e):
            pin.forwardKinematics(osm.model, data, q + dq)
            moved.append([data.oMi[j].act(x) for j, x in zip(joints, local, strict=True)])
        fd = (np.array(moved[0]) - np.array(moved[1])) / 2e-6
        np.testing.assert_allclose(Jp[:, :, col], fd, atol=1e-8)


@pytest.mark.parametrize('coords', ['planar', 'spatial'])
def test_inertia_scaling_is_the_pseudo_inverse_of_each_point(coords):
    """forces() equals, PSP by PSP, pinv(J_p M^-1 J_p^T) a n (eigenvalues below
    RANK_TOLERANCE of the largest dropped) capped at mass_max a: every capsule, the upper arm
    moved by one joint in the plane (rank 1), the shoulder on joint 2's axis (rank 0 in the
    plane) and the others (rank 2, 3 in space): both the inverse and the pseudo-inverse."""
    osm, field = _field(coords, rho_0=0.3, points=tuple(av.CAPSULES))
    arrays = _three_spheres(osm)
    q = Q0 + np.array([0.3, 0.1, -0.2, 0.4, 0.3, -0.3]) * (
        [0, 1, 1, 0, 1, 0] if coords == 'planar' else 1.0)
    pin.forwardKinematics(osm.model, osm.data, q)
    s, _, rho, P, N, _ = field.pairs(arrays)
    Jp = field.jacobians(s, P)
    accel = np.linspace(1.0, 20.0, rho.size)
    F = field.forces(q, Jp, N, accel)
    a = osm.active
    M = pin.crba(osm.model, osm.data, q)
    M = (np.triu(M) + np.triu(M, 1).T)[np.ix_(a, a)]
    ranks = set()
    for i in range(rho.size):
        inv_lam = Jp[i] @ np.linalg.solve(M, Jp[i].T)
        lam = np.linalg.pinv(inv_lam, rcond=av.RANK_TOLERANCE, hermitian=True)
        ranks.add(int(np.linalg.matrix_rank(lam, rtol=av.RANK_TOLERANCE, hermitian=True)))
        f = lam @ (accel[i] * N[i])
        size = np.linalg.norm(f)
        if size > field.gains.mass_max * accel[i]:
            f *= field.gains.mass_max * accel[i] / size
        np.testing.assert_allclose(F[i], f, rtol=1e-7, atol=1e-9)
    d = 2 if coords == 'planar' else 3
    assert d in ranks and min(ranks) < d, ranks


def test_moved_obstacles_move_the_geometry_without_rebuilding_it():
    """A new ObstacleArrays with the same shapes moves the obstacle objects in the same
    GeometryModel, and the distances equal a fresh field's; other shapes rebuild it; the same
    ObstacleArrays again changes nothing."""
    osm, field = _field(rho_0=0.3)
    pin.forwardKinematics(osm.model, osm.data, Q0)
    first = _arrays(_sphere(1, TOOL + [0.05, 0.0, -0.15]))
    field.pairs(first)
    model = field.geometry_model
    moved = _arrays(_sphere(1, TOOL + [0.0, 0.0, -0.12]))
    got = field.pairs(moved)
    assert field.geometry_model is model
    assert field.pairs(moved)[2].tolist() == got[2].tolist()
    fresh_osm, fresh = _field(rho_0=0.3)
    pin.forwardKinematics(fresh_osm.model, fresh_osm.data, Q0)
    want = fresh.pairs(moved)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)
    assert not np.allclose(field.pairs(first)[2][:1], got[2][:1])
    field.pairs(_arrays(_sphere(1, TOOL + [0.0, 0.0, -0.12], r=0.04)))
    assert field.geometry_model is not model


def test_planar_inertia_scaling_acts_in_the_plane_only():
    """In planar coordinates a PSP can move in the x-z plane only: its acceleration is a
    times n projected on that plane."""
    osm, field = _field('planar', points=('tool',), mass_max=1e6)
    arrays = _arrays(_sphere(1, TOOL + [0.03, 0.04, -0.11]))
    q = Q0.copy()
    out = _evaluate(osm, field, q, arrays)
    pin.forwardKinematics(osm.model, osm.data, q)
    s, _, rho, P, N, _ = field.pairs(arrays)
    a = osm.active
    M = pin.crba(osm.model, osm.data, q)
    M = (np.triu(M) + np.triu(M, 1).T)[np.ix_(a, a)]
    acc = field.jacobians(s, P)[0] @ np.linalg.solve(M, out.tau[a])
    expected = av.firas_accel(rho[0], field.gains.eta, field.gains.rho_0,
                              field.gains.accel_max) * N[0] * [1.0, 0.0, 1.0]
    np.testing.assert_allclose(acc, expected, rtol=1e-8, atol=1e-10)


# -- the approach-speed limit ----------------------------------------------------------------

def test_approach_scale_limits_the_approach_speed():
    """Towards a sphere below the tool, the scale makes the law's desired approach speed of
    the nearest PSP f(rho) max(c, v_ref) (at most), and stays 1 when the goal lies away
    from it."""
    osm, field = _field()
    gap = 0.5 * (G.rho_0 + G.rho_stop)  # halfway into the field: f = 0.5
    c = TOOL - [0.0, 0.0, 0.05 + 0.03 + gap]
    down = np.array([0.0, 0.3, 0.0])  # x~ = x - x_goal: the goal 0.3 m below
    out = _evaluate(osm, field, Q0, _arrays(_sphere(1, c)), x_tilde=down)
    f = float(av.approach_fraction(gap, G.rho_stop, G.rho_0))
    # the law's desired velocity at scale 1 is V_max down: the tool approaches at V_max
    assert out.scale == pytest.approx(max(G.scale_min, f), rel=1e-6)
    up = _evaluate(osm, field, Q0, _arrays(_sphere(1, c)), x_tilde=-down)
    assert up.scale == 1.0


def test_the_approach_scale_is_found_on_the_laws_own_speed_profile():
    """Near the goal, in the C^1 profile's band (lambda |x~| / V = 0.6 at scale 1): the scale
    found is the one at which the law itself, run with its limits scaled by it
    (sliding.desired_velocity on the scaled gains), approaches at the limit f(rho) V; the
    paper's plain min would give f(rho) there (a desired velocity the servo does not
    command)."""
    osm, field = _field()
    f = 0.55
    gap = G.rho_stop + f * (G.rho_0 - G.rho_stop)
    c = TOOL - [0.0, 0.0, 0.05 + 0.03 + gap]
    gains = SlidingGains.from_table1(3, osm.position_axes, osm.orientation_axes)
    x_tilde = np.array([0.0, 0.6 * gains.v_max / float(np.max(gains.lam)), 0.0])
    s = _evaluate(osm, field, Q0, _arrays(_sphere(1, c)), x_tilde=x_tilde).scale
    layout = axis_layout(3, osm.position_axes, osm.orientation_axes)
    law = sliding.desired_velocity(replace(gains, v_max=s * gains.v_max,
                                           omega_max=s * gains.omega_max), x_tilde, layout)
    at_one = np.linalg.norm(sliding.desired_velocity(gains, x_tilde, layout)[:2])
    limit = f * max(at_one, G.approach_speed)
    assert abs(law[1]) == pytest.approx(limit, rel=1e-6)
    assert s > f + 0.05  # the plain min's answer is f


def test_the_largest_scale_agrees_with_a_bisection_on_the_profile():
    """The closed form (a quadratic per piece of the profile) against a bisection on the
    law's own scaled_speed, to 1e-9, for random approaches, limits, ratios around the band
    and the bands 0 (the paper's min), 0.5 (the default) and 0.9, with a PD-like block."""
    rng = np.random.default_rng(7)

    def bisect(cp, limit, ratios, band):
        full = [sliding.scaled_speed(r, band, 1.0) for r in ratios]

        def fits(s):
            q = np.array([sliding.scaled_speed(r, band, s) / f
                          for r, f in zip(ratios, full, strict=True)])
            return bool((cp @ q <= limit).all())
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if fits(mid) else (lo, mid)
        return lo

    for band in (0.0, 0.5, 0.9):
        for _ in range(200):
            ratios = list(rng.uniform(0.05, 3.0, size=int(rng.integers(1, 3))))
            if rng.random() < 0.1:
                ratios[0] = math.inf
            cp = rng.uniform(0.0, 1.0, size=(int(rng.integers(1, 6)), len(ratios)))
            limit = rng.uniform(0.0, 1.0, size=cp.shape[0]) * cp.sum(axis=1)
            assert av.largest_scale(cp, limit, ratios, band) == pytest.approx(
                bisect(cp, limit, ratios, band), abs=1e-9), (band, ratios)


def test_a_tiny_orientation_error_does_not_floor_the_scale():
    """A position block cruising at V_max beside a tiny orientation error (its own block in
    its linear range) gives the same scale as without it: each block's desired velocity
    shrinks with the scale in its own way (a single sigma for both floored the scale and
    made it jump between 1 and scale_min, tick after tick)."""
    osm, field = _field()
    gap = 0.5 * (G.rho_0 + G.rho_stop)
    c = TOOL - [0.0, 0.0, 0.05 + 0.03 + gap]
    arrays = _arrays(_sphere(1, c))
    alone = _evaluate(osm, field, Q0, arrays, x_tilde=np.array([0.0, 0.3, 0.0])).scale
    tilted = _evaluate(osm, field, Q0, arrays, x_tilde=np.array([0.0, 0.3, 1e-4])).scale
    assert alone < 0.9 and tilted == pytest.approx(alone, abs=0.02)


def test_the_approach_damper_is_one_sided_and_vanishes_at_rho_0():
    """A PSP moving towards the obstacle gets more force than at rest, one moving away the
    same as at rest (the damper never attracts), and at rho_0 the damper adds nothing."""
    osm, field = _field(points=('tool',))
    gap = 0.5 * (G.rho_0 + G.rho_stop)
    c = TOOL - [0.0, 0.0, 0.05 + 0.03 + gap]
    arrays = _arrays(_sphere(1, c))
    kin = osm.kinematics(Q0, np.zeros(6))
    d = osm.evaluate(Q0)
    layout = axis_layout(3, osm.position_axes, osm.orientation_axes)
    desired = av.desired_velocity_blocks('sliding', SlidingGains.from_table1(3, [0, 1], [2]),
                                         layout, np.zeros(3))

    def force(v_z, sphere_c=c):
        osm.kinematics(Q0, np.zeros(6))
        return field.evaluate(Q0, kin.J, np.zeros(3), np.array([0.0, v_z, 0.0]), d.Lambda,
                              desired, _arrays(_sphere(1, sphere_c)), av.AvoidanceState(),
                              0).force[0]
    rest, towards, away = force(0.0), force(-0.1), force(0.1)
    a = av.firas_accel(gap, G.eta, G.rho_0, G.accel_max)
    f = float(av.approach_fraction(gap, G.rho_stop, G.rho_0))
    assert towards / rest == pytest.approx((a + G.damping * (1 - f) * 0.1) / a, rel=0.01)
    assert away == pytest.approx(rest, rel=1e-12)
    edge = TOOL - [0.0, 0.0, 0.05 + 0.03 + G.rho_0 - 1e-6]
    assert force(-0.3, edge) == pytest.approx(force(0.0, edge), abs=1e-2)  # vs 12 N mid-way
    assert arrays is not None


# -- local minima ----------------------------------------------------------------------------

def _stall_sequence(response, speeds, near=True, error=0.2, dt_ns=10_000_000, **kw):
    osm, field = _field(stall_response=response, **kw)
    st = av.AvoidanceState()
    pin.forwardKinematics(osm.model, osm.data, Q0)  # the wrist's place for an escape
    out = []
    for i, v in enumerate(speeds):
        x_tilde = np.array([0.0, error, 0.0])
        xdot = np.array([0.0, -v, 0.0])
        u_field = np.array([0.0, 1.0, 0.0])
        out.append(field._stall(st, i * dt_ns, x_tilde, xdot, near, True, u_field))
    return out, st


def test_a_stall_is_reported_after_stall_time():
    """Slower than stall_speed for stall_time_s, far from the goal, an obstacle near: one
    'stalled' event at stall_time_s, then STALL_HOLD; no event before, none when moving."""
    out, _ = _stall_sequence('hold', [0.001] * 50, stall_time_s=0.3)
    codes = [o[0] for o in out]
    events = [(i, o[1][0]) for i, o in enumerate(out) if o[1] is not None]
    assert events == [(30, 'stalled')]
    assert set(codes[:30]) == {av.STALL_NONE} and set(codes[30:]) == {av.STALL_HOLD}
    moving, _ = _stall_sequence('hold', [0.05] * 50)
    assert all(o[0] == av.STALL_NONE and o[1] is None for o in moving)
    no_obstacle, _ = _stall_sequence('hold', [0.0] * 50, near=False)
    assert all(o[0] == av.STALL_NONE for o in no_obstacle)
    at_goal, _ = _stall_sequence('hold', [0.0] * 50, error=0.005)
    assert all(o[0] == av.STALL_NONE for o in at_goal)


def test_escape_is_bounded_latched_and_once():
    """With 'escape' the stall starts an escape of constant direction and size escape_accel
    (never switching), which ends after escape_time_s ('escape_failed') and holds; it is not
    tried twice for the goal."""
    out, st = _stall_sequence('escape', [0.0] * 200, stall_time_s=0.1, escape_time_s=0.5,
                              escape_accel=1.5)
    events = [(i, o[1][0]) for i, o in enumerate(out) if o[1] is not None]
    assert events == [(10, 'escaping'), (61, 'escape_failed')]
    escapes = np.array([o[2] for o in out[10:61]])
    assert np.allclose(escapes, escapes[0]) and np.linalg.norm(escapes[0]) == \
        pytest.approx(1.5)
    assert escapes[0] @ [0.0, 1.0, 0.0] == pytest.approx(0.0, abs=1e-12)  # across the goal
    assert all(not o[2].any() for o in out[61:])
    assert {o[0] for o in out[61:]} == {av.STALL_HOLD} and st.escape_tried


def test_a_stall_clears_with_progress():
    """A stall is cleared (one 'stall_cleared') once the task point is stall_distance nearer
    the goal than where it stalled."""
    osm, field = _field(stall_time_s=0.1)
    st = av.AvoidanceState()
    pin.forwardKinematics(osm.model, osm.data, Q0)
    events = []
    for i in range(60):
        error = 0.2 if i < 30 else 0.2 - (i - 29) * 0.001
        o = field._stall(st, i * 10_000_000, np.array([0.0, error, 0.0]),
                         np.array([0.0, 0.0 if i < 30 else -0.1, 0.0]), True, True,
                         np.zeros(3))
        if o[1] is not None:
            events.append((i, o[1][0]))
    assert events == [(10, 'stalled'), (39, 'stall_cleared')]


# -- gains and the goal check ----------------------------------------------------------------

def test_gains_are_checked():
    """Gains out of range are refused with the name."""
    with pytest.raises(ConfigError, match='rho_stop'):
        av.AvoidanceGains(rho_stop=0.2)
    with pytest.raises(ConfigError, match='points'):
        av.AvoidanceGains(points=('tool', 'nose'))
    with pytest.raises(ConfigError, match='eta'):
        av.AvoidanceGains(eta=-1.0)
    assert av.parse_points(' tool, wrist ,forearm') == ('tool', 'wrist', 'forearm')


def test_goal_check_refuses_the_task_point_and_the_arm_near_obstacles():
    """A goal is refused when its task point is within rho_0 of an obstacle, or when at its
    configuration a capsule is (here the forearm); a goal clear of both is accepted."""
    osm, field = _field()
    x_goal = osm.forward(Q0) + [0.0, -0.3, 0.0]
    goal_point = TOOL + [0.0, 0.0, -0.3]
    near_point = ObstacleSet()
    near_point.receive([_sphere(1, goal_point + [0.11, 0.0, 0.0])], 0)
    with pytest.raises(InvalidInputError, match='within its influence distance'):
        av.check_goal(field, near_point.ordered(), x_goal, Q0, 12)
    near_arm = ObstacleSet()
    near_arm.receive([_sphere(1, (0.49, PLANE_Y, 0.73))], 0)
    with pytest.raises(InvalidInputError, match='at the goal the forearm'):
        av.check_goal(field, near_arm.ordered(), x_goal, Q0, 12)
    clear = ObstacleSet()
    clear.receive([_sphere(1, (0.69, PLANE_Y, 0.729))], 0)
    av.check_goal(field, clear.ordered(), x_goal, Q0, 12)
    assert math.isfinite(field.clearance_at(Q0, av.ObstacleArrays(clear.ordered()))[0])

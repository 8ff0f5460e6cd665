"""Obstacle avoidance beside the goal-positioned sliding law: Khatib's artificial potential
field, an approach-speed limit, and local minima said and handled. Pure: numpy and Pinocchio.

Source: O. Khatib, "Real-time obstacle avoidance for manipulators and mobile robots",
IJRR 5(1), 1986 [K86]: the FIRAS potential (his eq. 19), its force on a point subject to the
potential (PSP, eq. 20), the PSPs on the links (section 4) and the operational-space
formulation F = Lambda F* (eq. 6): the potential is specified per unit mass and scaled by the
point's inertia. The paper this package follows ends where [K86] begins: its u_L (eq. 34)
monitors convergence "when the algorithm is used in the context of obstacle avoidance".

Symbol -> code name:
    rho           rho        shortest distance from a PSP's capsule to an obstacle [m]
    rho_0         rho_0      influence distance: no force beyond it [m]
    eta           eta        gain of the potential [m^4/s^2]
    U* = eta/2 (1/rho - 1/rho_0)^2      potential per unit mass [m^2/s^2] (rho <= rho_0)
    a = -dU*/drho = eta (1/rho - 1/rho_0) / rho^2    its acceleration [m/s^2], capped at
                  accel_max (a contact, rho <= 0, gets accel_max)
    n             n          unit gradient of rho at the PSP (away from the obstacle)
    J_p           -          Jacobian of the PSP (the capsule point closest to the obstacle)
    Lambda_p      -          the PSP's inertia (J_p M^-1 J_p^T)^+ (Khatib's Lambda_p(q); the
                             pseudo-inverse keeps only the directions the joints can move it
                             in), |F_p| capped at mass_max a; scaling='unit': 1 kg, F = -grad U
    F_p = Lambda_p a n       force on the PSP [N];  Gamma_O = sum_p J_p^T F_p  [N m]
    k_d           damping    the approach damper: a += k_d (1 - f(rho)) max(0, -n . v_p) [1/s]

The points subject to the potential are capsules: the segments of the arm's collision
cylinders (``puma_osc.core.robot.LINK_SHAPES``, the shapes the simulator collides) with their
radii, named in ``CAPSULES``. 'tool' is the flange cylinder, which ends at the task point, so
the task point is one of its points. For each capsule and obstacle, rho is the distance
between the capsule's surface and the solid and the PSP the point of the capsule's axis
closest to the obstacle.

The distances come from coal (Pinocchio's collision library). The capsules are coal Capsules
in a Pinocchio GeometryModel, each a GeometryObject on its joint (the placement that lays its
axis on the segment); the obstacles are coal Spheres, Boxes and Cylinders on the universe
joint, one collision pair per capsule and obstacle. The obstacles are made when the set of
obstacles changes (``ObstacleArrays``, one per marker change): the same shapes are moved
(their placements), other shapes rebuild the GeometryModel. Per tick, on the joint
placements the servo's kinematics left in the model's data: updateGeometryPlacements, then
computeDistances over every pair (capsule-sphere pairs in closed form, the others by GJK /
EPA), which also names the closest pair. When that one is beyond rho_0 nothing more is read;
else the pairs within rho_0 are read: rho = min_distance (negative: the penetration depth),
coal's normal n_c (capsule -> solid) and nearest point p_1 on the capsule's surface, so
n = -n_c and the PSP p = p_1 + r n (r the capsule's radius).

The force mapping, for the n PSPs within rho_0 at once (``jacobians``, ``forces``):

    J_p = (J_v + [p]_x^T J_w) D_s          J_v, J_w: the linear and angular rows of the
                                           joint Jacobians in the world (one
                                           computeJointJacobians per tick), the velocity of
                                           the point at the origin and the axis of each
                                           joint; D_s keeps the joints upstream of the link
                                           ([p]_x^T w = w x p)
    Lambda_p^-1 = J_p M^-1 J_p^T            one LU of M (CRBA, the active joints) for all
                                           PSPs, over the rows the joints move a PSP along
                                           (planar: x and z; spatial: x, y, z), d of them
    Lambda_p a n                           where det > RANK_TOLERANCE tr^d (then every
                                           eigenvalue clears RANK_TOLERANCE of the largest,
                                           since lambda_min / lambda_max >= det / tr^d):
                                           Cayley-Hamilton, A^-1 = (tr I - A) / det for
                                           d = 2, (A^2 - tr A + c_2 I) / det for d = 3;
                                           elsewhere (a link moved by fewer joints than d,
                                           a singular pose) the pseudo-inverse by
                                           eigenvalues, those below RANK_TOLERANCE of the
                                           largest dropped
    Gamma_O = sum_p J_p^T F_p,  n . v_p = (J_p^T n) . qdot

How it enters the servo (``puma_osc.control.rule``):

    F     = Lambda (u + u_esc) + Pi v(xdot) + p          (8), u the law's (35)
    Gamma = J^T F + Gamma_O,  clipped                     (7) + [K86] eq. (20) per PSP

Gamma_O is what the potential adds; in the operational space of the law it is the acceleration
u_O = Lambda^-1 J^-T Gamma_O of the unit mass (reported in /osc/state as ``u_obstacle``, with
u_esc). The law does not know of it: to the sliding law the field is a disturbance. Inside the
boundary layer u_r = -kbar sat(s / phi) resists it like a velocity servo of gain kbar / phi
(about lambda / beta_0 = 29 /s); when the field pushes s out of the layer, u_L (34) adds up to
k_L more, always towards the surface s = 0, and phi grows with k_d as usual. Both are bounded
(|u_r| <= kbar, |u_L| < k_L); a grows without bound as rho -> 0, so near an obstacle the field
always wins: the arm stops where a(rho) equals the law's push. The goal is never changed.

The approach-speed limit keeps that push small near an obstacle, so that a fast approach
cannot overrun the field: it lowers the law's speed scale (the one that also slows the law
near a singularity; the sliding law and velocity PD scale V_max and omega_max, PD of eq. (13)
scales k_p). For a PSP at rho, f(rho) = clip((rho - rho_stop) / (rho_0 - rho_stop), 0, 1) and
c the speed at which the PSP would approach the obstacle if the arm followed the law's desired
velocity at scale 1 (c = -n . J_p J^-1 xdot_d). The PSP may approach at no more than
v_lim = f(rho) max(c, approach_speed); the scale is the largest that keeps every PSP within
its limit (the desired velocity at scale s is the law's own, eq. 15 with its C^1 speed profile
and the limits scaled by s: ``desired_velocity_blocks``, ``_approach_scale``), floored at
scale_min. At rho_0 it
is 1 (continuous), at rho_stop scale_min: the law then asks for at most scale_min V_max
towards the obstacle, and the field stops the arm well before contact. Moving away or past
an obstacle is not slowed.

The size of the force is capped at mass_max a (10 kg): near the base the points are heavy (the
elbow's inertia is mostly joint 2's rotor, about 30 kg there), and an arm that starts near an
obstacle would get a kick from its first tick.

The approach damper. FIRAS is a spring without damping; on a heavy link the spring and the
law's velocity servo make a lightly damped mode. Within rho_0 each PSP's acceleration gets
k_d (1 - f(rho)) max(0, -n . v_p) (v_p = J_p J^-1 xdot its velocity): it damps the approach
only, never attracts, and vanishes at rho_0 (continuous); the sum is capped at accel_max.

Local minima. An obstacle on the straight line can balance the goal's attraction. A stall is
reported when the task point has moved slower than ``stall_speed`` for ``stall_time_s``,
farther than ``stall_distance`` from the goal, with an obstacle within rho_0. Then, by
``stall_response``:

* 'hold': nothing changes; the arm rests where the field balances the law (a stable
  equilibrium, no switching, so no chattering) and keeps its goal; it moves on by itself when
  the obstacle moves away (the stall is then cleared) or takes a new goal.
* 'escape': a tangential acceleration u_esc = escape_accel t (bounded), t a unit vector of the
  position block perpendicular to the direction of the goal (``_escape_direction``): in
  spatial coordinates around joint 1's axis, out of the arm's plane; in planar ones towards
  joint 1's axis, the only side on which the arm's links can follow the tool past an obstacle
  near the tool's line (they trail behind it towards the base). It is chosen once and kept
  (no switching: no chattering) until the stall is cleared, or for escape_time_s at most, after
  which the arm holds as above ('escape failed'); one escape per goal.

A stall is cleared when the task point has come ``stall_distance`` closer to the goal than
where it stalled, or no obstacle is within rho_0 any more, or the way is free: the law's
desired velocity (towards the goal) no longer leads any PSP towards its obstacle. Every change
is an ``event`` ('stalled', 'escaping', 'stall_cleared', 'escape_failed') that the servo reports on
/osc/goal_status; /osc/state carries ``stall`` (0 none, 1 stalled and holding, 2 escaping).
"""

from dataclasses import dataclass
import json
import math

import eigenpy
import numpy as np
import pinocchio as pin
from pinocchio import coal

from puma_osc.control import sliding
from puma_osc.core import goals, robot
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.obstacle_set import MAX_OBSTACLES, clear_of_obstacles, coal_shape

# -- the points subject to the potential ---------------------------------------------------


@dataclass(frozen=True)
class Capsule:
    """A segment [a, b] in the frame of Pinocchio joint ``joint`` (1..6) [m] with a radius [m]."""

    name: str
    joint: int
    a: tuple
    b: tuple
    radius: float


def _capsule(name: str, link: int, k: int) -> Capsule:
    a, b, r = robot.LINK_SHAPES[link][k]
    return Capsule(name, link, tuple(float(v) for v in a), tuple(float(v) for v in b), float(r))


CAPSULES = {c.name: c for c in (
    _capsule('tool', 6, 0),  # wrist centre -> flange (the task point), r 0.03
    _capsule('wrist', 5, 0),  # across the wrist centre along joint 5's axis, r 0.04
    _capsule('forearm', 3, 1),  # joint 4 -> 0.06 m short of the wrist centre, r 0.05
    _capsule('forearm_root', 4, 0),  # just behind joint 4, r 0.045
    _capsule('elbow', 3, 0),  # the elbow's offset d_3 across, r 0.06
    _capsule('upper_arm', 2, 1),  # joint 2 -> joint 3, r 0.07
    _capsule('shoulder', 2, 0),  # the shoulder, r 0.09
)}
"""The arm's collision cylinders as capsules (``robot.LINK_SHAPES``), by name."""

DEFAULT_POINTS = ('tool', 'wrist', 'forearm', 'elbow', 'upper_arm')

SCALINGS = ('inertia', 'unit')
STALL_RESPONSES = ('hold', 'escape')
STALL_NONE, STALL_HOLD, STALL_ESCAPE = 0, 1, 2

_TINY = 1e-12
APPROACH_SPEED_TOLERANCE = 1e-4
"""[m/s] a PSP the desired velocity moves towards its obstacle slower than this is not
approaching it (the way to the goal is free)."""
RANK_TOLERANCE = 1e-6
"""Eigenvalues of J_p M^-1 J_p^T below this fraction of the largest are directions the joints
cannot move the PSP in (the pseudo-inverse ignores them)."""
GJK_TOLERANCE = 1e-12
"""[m] coal's GJK stops when its distance is this close to converged (coal's default 1e-6);
capsule-sphere pairs are exact (closed form), boxes and cylinders go through GJK."""

_CROSS = np.zeros((3, 3, 3))  # (w x p)_a = eps_abc w_b p_c = (p @ _CROSS)[3 a + b] w_b
_CROSS[2, 0, 1] = _CROSS[0, 1, 2] = _CROSS[1, 2, 0] = 1.0
_CROSS[1, 0, 2] = _CROSS[2, 1, 0] = _CROSS[0, 2, 1] = -1.0
_CROSS = _CROSS.reshape(3, 9)
_NO_PAIRS = (np.zeros(0, dtype=int), np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, 3)),
             np.zeros((0, 3)))


# -- gains -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class AvoidanceGains:
    """The avoidance parameters (servo parameters ``obstacle_*``, ``stall_*``, ``escape_*``).

    eta [m^4/s^2], rho_0 [m], rho_stop [m] (< rho_0), accel_max [m/s^2], mass_max [kg],
    scaling ('inertia' | 'unit'), points (names of CAPSULES), approach_speed [m/s],
    scale_min [-] in (0, 1], stall_speed [m/s], stall_distance [m], stall_time_s [s],
    stall_response ('hold' | 'escape'), escape_accel [m/s^2], escape_time_s [s], damping
    k_d [1/s] of the approach damper.
    """

    eta: float = 8e-4
    rho_0: float = 0.05
    rho_stop: float = 0.02
    accel_max: float = 20.0
    mass_max: float = 10.0
    scaling: str = 'inertia'
    points: tuple = DEFAULT_POINTS
    approach_speed: float = 0.381
    scale_min: float = 0.4
    stall_speed: float = 0.005
    stall_distance: float = 0.01
    stall_time_s: float = 0.3
    stall_response: str = 'hold'
    escape_accel: float = 2.0
    escape_time_s: float = 3.0
    damping: float = 40.0

    def __post_init__(self):
        for name in ('eta', 'rho_0', 'accel_max', 'mass_max', 'approach_speed', 'stall_speed',
                     'stall_distance', 'stall_time_s', 'escape_time_s'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f'{name}: expected a finite number > 0, got {v!r}')
        if not 0.0 <= self.rho_stop < self.rho_0:
            raise ConfigError(f'rho_stop: expected 0 <= rho_stop < rho_0 = {self.rho_0:g} m, '
                              f'got {self.rho_stop!r}')
        if not 0.0 < self.scale_min <= 1.0:
            raise ConfigError(f'scale_min: expected a number in (0, 1], got {self.scale_min!r}')
        for name in ('escape_accel', 'damping'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ConfigError(f'{name}: expected a finite number >= 0, got {v!r}')
        if not (math.isfinite(self.escape_accel) and self.escape_accel >= 0.0):
            raise ConfigError(f'escape_accel: expected a finite number >= 0, got '
                              f'{self.escape_accel!r}')
        if self.scaling not in SCALINGS:
            raise ConfigError(f'scaling: expected one of {SCALINGS}, got {self.scaling!r}')
        if self.stall_response not in STALL_RESPONSES:
            raise ConfigError(f'stall_response: expected one of {STALL_RESPONSES}, got '
                              f'{self.stall_response!r}')
        unknown = [p for p in self.points if p not in CAPSULES]
        if unknown or not self.points or len(set(self.points)) != len(self.points):
            raise ConfigError(f'points: expected distinct names of {list(CAPSULES)}, got '
                              f'{list(self.points)}')

    @property
    def rho_cap(self) -> float:
        """[m] the distance below which a is capped at accel_max (a(rho_cap) = accel_max)."""
        return _rho_at_accel(self.eta, self.rho_0, self.accel_max)


def parse_points(text: str) -> tuple:
    """'tool, wrist,forearm' -> ('tool', 'wrist', 'forearm')."""
    return tuple(p.strip() for p in str(text).split(',') if p.strip())


# -- the potential (per unit mass) ---------------------------------------------------------


def _rho_at_accel(eta: float, rho_0: float, accel: float) -> float:
    """The rho in (0, rho_0) with eta (1/rho - 1/rho_0) / rho^2 = accel (decreasing in rho)."""
    lo, hi = 1e-9, rho_0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if eta * (1.0 / mid - 1.0 / rho_0) / (mid * mid) > accel:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def firas_accel(rho, eta: float, rho_0: float, accel_max: float = math.inf):
    """a(rho) = eta (1/rho - 1/rho_0) / rho^2 for 0 < rho <= rho_0, 0 beyond, min(., accel_max)
    and accel_max for rho <= 0 [m/s^2] ([K86] eq. 20 per unit mass). Scalar or array."""
    r = np.asarray(rho, dtype=float)
    safe = np.where(r > 0.0, r, 1.0)
    a = np.where(r < rho_0, eta * (1.0 / safe - 1.0 / rho_0) / (safe * safe), 0.0)
    a = np.where(r > 0.0, np.minimum(a, accel_max), accel_max)
    return float(a) if a.ndim == 0 else a


def firas_potential(rho, eta: float, rho_0: float, accel_max: float = math.inf):
    """U*(rho) = eta / 2 (1/rho - 1/rho_0)^2 for rho <= rho_0, 0 beyond ([K86] eq. 19 per unit
    mass) [m^2/s^2]; below rho_cap, where the force is capped, the potential of the capped
    force: U*(rho_cap) + accel_max (rho_cap - rho). Scalar or array."""
    r = np.asarray(rho, dtype=float)
    if math.isinf(accel_max):
        safe = np.where(r > 0.0, r, 1.0)
        u = np.where(r < rho_0, 0.5 * eta * (1.0 / safe - 1.0 / rho_0) ** 2, 0.0)
        u = np.where(r > 0.0, u, math.inf)
    else:
        rc = _rho_at_accel(eta, rho_0, accel_max)
        u_rc = 0.5 * eta * (1.0 / rc - 1.0 / rho_0) ** 2
        safe = np.maximum(r, rc)
        u = np.where(r < rho_0, 0.5 * eta * (1.0 / safe - 1.0 / rho_0) ** 2, 0.0)
        u = np.where(r < rc, u_rc + accel_max * (rc - r), u)
    return float(u) if u.ndim == 0 else u


def approach_fraction(rho, rho_stop: float, rho_0: float):
    """f(rho) = clip((rho - rho_stop) / (rho_0 - rho_stop), 0, 1) [-]: the share of the
    approach speed a PSP at rho may keep (1 at and beyond rho_0)."""
    return np.clip((np.asarray(rho, dtype=float) - rho_stop) / (rho_0 - rho_stop), 0.0, 1.0)


# -- obstacles as arrays -------------------------------------------------------------------


class ObstacleArrays:
    """The obstacles in force (``ObstacleSet.ordered()``), made once per change of the set:
    the Obstacles, their marker ids (K,), their coal shapes and placements in base_link. An
    ``ObstacleField`` given a new one moves its obstacle objects to these placements (same
    shapes) or replaces them (other shapes); given the same one again, it does nothing."""

    def __init__(self, obstacles):
        self.obstacles = list(obstacles)
        self.ids = np.array([o.key[1] for o in self.obstacles], dtype=float)
        self.shapes = tuple((o.kind, tuple(float(v) for v in o.size)) for o in self.obstacles)
        self.placements = [pin.SE3(np.asarray(o.R, dtype=float),
                                   np.asarray(o.center, dtype=float)) for o in self.obstacles]

    def __len__(self) -> int:
        return len(self.obstacles)


def capsule_placement(a, b) -> tuple:
    """(placement in its joint's frame, length [m]) of coal's Capsule (axis: local z, centred
    at the origin) whose axis is the segment [a, b] [m]."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > _TINY else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return pin.SE3(np.column_stack([x, np.cross(z, x), z]), 0.5 * (a + b)), length


# -- memory and output ---------------------------------------------------------------------


@dataclass
class AvoidanceState:
    """The avoidance's memory (the rule owns it; ``reset`` for a new goal).

    slow_since_ns: first tick of the present slow spell (None: moving); stalled: a stall is
    reported; error_at_stall [m]: distance to the goal when it stalled; escape: the unit
    direction (m,) of the escape (None: none); escape_since_ns; escape_tried: this goal had
    its escape.
    """

    slow_since_ns: 'int | None' = None
    stalled: bool = False
    error_at_stall: float = 0.0
    escape: 'np.ndarray | None' = None
    escape_since_ns: int = 0
    escape_tried: bool = False

    def reset(self):
        self.slow_since_ns = None
        self.stalled = False
        self.error_at_stall = 0.0
        self.escape = None
        self.escape_since_ns = 0
        self.escape_tried = False


@dataclass(frozen=True)
class AvoidanceOutput:
    """What the avoidance adds to one tick.

    tau: Gamma_O (6,) [N m] (zero on held joints); scale: the approach-speed scale [-];
    u_escape: (m,) [m/s^2] added to u (zeros unless escaping); u_obstacle: (m,) the whole
    term as an acceleration of the unit mass, Lambda^-1 J^-T Gamma_O + u_escape [m/s^2];
    report: per obstacle in force, in slots of MAX_OBSTACLES (NaN where empty): ``ids``
    (marker id), ``point`` (index into the points), ``rho`` [m], ``force`` [N] of its nearest
    PSP, for the obstacles within rho_0 (sorted by rho); ``within``: their count;
    min_rho [m] over every pair (coal computes them all; inf: no obstacle); stall: STALL_*;
    event: None or (name, detail).
    """

    tau: np.ndarray
    scale: float
    u_escape: np.ndarray
    u_obstacle: np.ndarray
    ids: np.ndarray
    point: np.ndarray
    rho: np.ndarray
    force: np.ndarray
    within: int
    min_rho: float
    stall: int
    event: 'tuple | None' = None


_NAN_SLOTS = np.full(MAX_OBSTACLES, np.nan)


# -- the desired velocity of the law, for the approach limit -------------------------------


def desired_velocity_blocks(controller: str, gains, layout, x_tilde: np.ndarray):
    """(xdot_d at speed scale 1 (m,), r per axis (m,), band): the law's own desired velocity
    (the sliding laws and velocity PD: ``sliding.desired_velocity``, eq. 15 with the C^1 speed
    profile of ``switch_band``; PD of eq. 13: -(k_p / k_v) x~), and what it does at a speed
    scale s: on each block its magnitude is V ``sliding.scaled_speed(r, band, s)`` with r =
    lambda |x~_block| / V the block's (the same on its axes); PD: r = inf, the desired
    velocity shrinks with s."""
    m = x_tilde.shape[0]
    if controller == 'pd':
        return -(np.asarray(gains.kp) / np.asarray(gains.kv)) * x_tilde, np.full(m, math.inf), 0.0
    xdot_d = sliding.desired_velocity(gains, x_tilde, layout)
    w = (np.asarray(gains.lam, dtype=float) * x_tilde).tolist()
    ratio = [0.0] * m
    for axes, limit in ((layout.position_axes, gains.v_max), (layout.orientation_axes,
                                                               gains.omega_max)):
        r = math.sqrt(sum(w[i] * w[i] for i in axes)) / limit if len(axes) else 0.0
        for i in axes:
            ratio[i] = r
    return xdot_d, np.array(ratio), float(getattr(gains, 'switch_band', 0.0))


def speed_piece(r: float, band: float, lo: float, hi: float) -> tuple:
    """(a, b, c) with ``sliding.scaled_speed(r, band, s)`` = a + b s + c / s for s in [lo, hi]
    (an interval on which the block's profile does not change its piece): saturated (r / s >=
    1 + band) s; linear (r / s <= 1 - band) r; in the band, g's parabola times s,
    r - (r - s (1 - band))^2 / (4 band s). r = inf: s."""
    if math.isinf(r):
        return 0.0, 1.0, 0.0
    u = 2.0 * r / (lo + hi)
    if u >= 1.0 + band:
        return 0.0, 1.0, 0.0
    if u <= 1.0 - band:
        return r, 0.0, 0.0
    k = 0.25 / band
    return r + 2.0 * k * r * (1.0 - band), -k * (1.0 - band) ** 2, -k * r * r


def speed_breaks(ratios, band: float) -> list:
    """The scales in (0, 1) where a block's profile changes its piece (``speed_piece``), with 0
    and 1, sorted."""
    inner = set()
    for r in ratios:
        if not math.isinf(r):
            for x in (r / (1.0 + band), r / (1.0 - band)):
                if 0.0 < x < 1.0:
                    inner.add(x)
    return [0.0, *sorted(inner), 1.0]


def largest_scale(cp, limit, ratios, band: float) -> float:
    """The largest s in [0, 1] with h_i(s) = sum_b cp[i, b] q_b(s) <= limit[i] for every row i
    (``ObstacleField._approach_scale``; cp >= 0 (n, blocks), limit >= 0 (n,), every row over
    its limit at s = 1; q_b(s) = scaled_speed(ratios[b], band, s) / its value at 1)."""
    full = np.array([sliding.scaled_speed(r, band, 1.0) for r in ratios])
    scale = np.ones(limit.size)
    solved = np.zeros(limit.size, dtype=bool)
    breaks = speed_breaks(ratios, band)
    for lo, hi in zip(breaks, breaks[1:], strict=False):
        coef = np.array([speed_piece(r, band, lo, hi) for r in ratios]) / full[:, None]
        a0, b1, c1 = (cp @ coef).T  # h(s) = a0 + b1 s + c1 / s on [lo, hi]
        cross = ~solved & (a0 + b1 * hi + c1 / hi > limit)
        if cross.any():
            scale[cross] = _root_in(b1[cross], a0[cross] - limit[cross], c1[cross], lo, hi)
            solved |= cross
    return float(scale.min())


def _root_in(a, b, c, lo: float, hi: float):
    """The root in [lo, hi] of a s^2 + b s + c = 0 (arrays), the one a monotone a s + b + c / s
    crossing zero there has (the stable form of the quadratic formula); clipped to [lo, hi]."""
    linear = np.abs(a) < _TINY
    with np.errstate(divide='ignore', invalid='ignore'):
        sq = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
        q = -0.5 * (b + np.copysign(sq, b))
        r1 = np.where(linear, -c / b, q / a)
        r2 = np.where(linear, r1, c / q)
    slack = 1e-12 * max(1.0, hi)
    inside = (r1 >= lo - slack) & (r1 <= hi + slack)
    return np.clip(np.where(inside, r1, r2), lo, hi)


# -- the field -----------------------------------------------------------------------------


class ObstacleField:
    """The avoidance of one servo: capsules of ``gains.points`` on the model of ``osm`` (an
    ``OperationalSpaceModel``) in a Pinocchio GeometryModel with the obstacles; ``evaluate``
    is one tick (module docstring)."""

    def __init__(self, osm, gains: AvoidanceGains):
        self.osm = osm
        self.model = osm.model
        self.data = osm.data
        self.configure(gains)
        self.active = np.array(osm.active)
        na = len(self.active)
        caps = [CAPSULES[p] for p in gains.points]
        self.cap_joint = np.array([c.joint for c in caps])
        self.cap_r = np.array([c.radius for c in caps], dtype=float)
        # moves[s, k]: active joint k (0-based index a_k) moves capsule s (it is upstream)
        self.moves = np.array([[self.active[k] + 1 <= c.joint for k in range(na)]
                               for c in caps], dtype=float)
        a = self.active
        lo, hi = np.minimum.outer(a, a), np.maximum.outer(a, a)
        self._idx_M = lo * 6 + hi  # the moving block of M from CRBA's upper triangle
        self.pos = np.asarray(osm.position_axes)
        self._blocks = [list(axes) for axes in (osm.position_axes.tolist(),
                                                osm.orientation_axes.tolist()) if len(axes)]
        self.m = osm.m
        # rows of J_p the active joints can move a PSP along: planar, x and z (the joints'
        # axes are normal to the plane of motion: J_p's y row is zero); spatial, all three
        self._rows = slice(0, 3, 2) if osm.coords == 'planar' else slice(0, 3)
        self._capsules = []
        for c in caps:
            placement, length = capsule_placement(c.a, c.b)
            self._capsules.append(pin.GeometryObject(c.name, int(c.joint), 0, placement,
                                                     coal.Capsule(c.radius, length)))
        self._synced = None  # the ObstacleArrays the geometry shows
        self._build(ObstacleArrays(()))

    def configure(self, gains: AvoidanceGains):
        if hasattr(self, 'gains') and tuple(gains.points) != tuple(self.gains.points):
            raise ConfigError('obstacle_points cannot change while the servo runs')
        self.gains = gains
        self.rho_cap = gains.rho_cap

    # -- geometry ---------------------------------------------------------------------------

    def _build(self, obstacles: ObstacleArrays):
        """A new GeometryModel: the capsules on their joints, the obstacles on the universe,
        every (capsule, obstacle) pair in the order s * K + k."""
        gm = pin.GeometryModel()
        for capsule in self._capsules:
            gm.addGeometryObject(capsule)
        S, K = len(self._capsules), len(obstacles)
        for k, (shape, placement) in enumerate(zip(obstacles.shapes, obstacles.placements,
                                                   strict=True)):
            gm.addGeometryObject(pin.GeometryObject(f'obstacle_{k}', 0, 0, placement,
                                                    coal_shape(*shape)))
        for s in range(S):
            for k in range(K):
                gm.addCollisionPair(pin.CollisionPair(s, S + k))
        gd = pin.GeometryData(gm)
        for request in gd.distanceRequests:
            request.gjk_tolerance = GJK_TOLERANCE
        self.geometry_model, self.geometry_data = gm, gd
        # live views of the C++ objects (no wrapper is made per tick)
        self._results = list(gd.distanceResults)
        self._obstacle_objects = [gm.geometryObjects[S + k] for k in range(K)]
        self._shapes = obstacles.shapes
        self._synced = obstacles

    def sync(self, obstacles: ObstacleArrays):
        """Show ``obstacles`` in the geometry: nothing if it is the set shown; the same shapes
        in the same order are moved; else the GeometryModel is rebuilt."""
        if obstacles is self._synced:
            return
        if obstacles.shapes != self._shapes:
            self._build(obstacles)
            return
        for obj, placement in zip(self._obstacle_objects, obstacles.placements, strict=True):
            obj.placement = placement
        self._synced = obstacles

    def _distances(self, obstacles: ObstacleArrays) -> int:
        """coal's distance of every pair at the joint placements in ``data`` (the servo's
        kinematics just ran on it); the index of the closest pair (-1: no obstacle)."""
        self.sync(obstacles)
        if not len(obstacles):
            return -1
        pin.updateGeometryPlacements(self.model, self.data, self.geometry_model,
                                     self.geometry_data)
        return pin.computeDistances(self.geometry_model, self.geometry_data)

    def pairs(self, obstacles: ObstacleArrays):
        """Every (capsule s, obstacle k) pair with rho < rho_0 at the joint placements in
        ``data``: arrays s, k, rho [m], P (n, 3) the PSPs (on the capsules' axes), N (n, 3) the
        unit directions away from the obstacles; and the smallest rho over every pair [m]
        (inf: no obstacle)."""
        closest = self._distances(obstacles)
        rho_0 = self.gains.rho_0
        results = self._results
        min_rho = results[closest].min_distance if closest >= 0 else math.inf
        if min_rho >= rho_0:
            return _NO_PAIRS + (min_rho,)
        d = [r.min_distance for r in results]
        near = [i for i in range(len(d)) if d[i] < rho_0]
        s, k = np.divmod(np.array(near), len(obstacles))
        rho = np.array([d[i] for i in near])
        p1, normal = [], []  # on the capsule's surface; coal's normal: capsule -> solid
        for i in near:
            r = results[i]
            p1.append(r.getNearestPoint1())
            normal.append(r.normal)
        N = -np.array(normal)
        return s, k, rho, np.array(p1) + self.cap_r[s][:, None] * N, N, min_rho

    def jacobians(self, s, P) -> np.ndarray:
        """J_p (n, 3, na) of the PSPs P (n, 3) on capsules s over the active joints, from one
        computeJointJacobians on the placements in ``data`` (module docstring)."""
        J = pin.computeJointJacobians(self.model, self.data).take(self.active, axis=1)
        X = (P @ _CROSS).reshape(-1, 3, 3)  # X_i w = w x p_i
        return (J[:3] + X @ J[3:]) * self.moves[s][:, None, :]

    def forces(self, q, Jp, N, accel) -> np.ndarray:
        """F_p (n, 3) [N]: with scaling='inertia' Lambda_p (a n), Lambda_p = (J_p M^-1
        J_p^T)^+ the PSP's inertia (M: joint-space inertia of the active joints, rotor inertia
        included; the pseudo-inverse drops the directions the joints cannot move the PSP in,
        e.g. out of the plane), so that alone it would accelerate the PSP by a n (projected on
        what it can do); its size is capped at mass_max a. With scaling='unit': a n times 1 kg
        (F = -grad U). Every PSP at once (module docstring)."""
        g = self.gains
        aN = accel[:, None] * N
        if g.scaling == 'unit':
            return aN
        n, na = Jp.shape[0], Jp.shape[2]
        rows = self._rows
        Jd = Jp[:, rows]  # (n, d, na): the directions the active joints can move in
        M = pin.crba(self.model, self.data, q).take(self._idx_M)
        # M^-1 J_p^T of every PSP (one solve), then Lambda_p^-1 = J_p M^-1 J_p^T (n, d, d)
        d = Jd.shape[1]
        X = eigenpy.PartialPivLU(M).solve(np.transpose(Jd, (2, 0, 1)).reshape(na, d * n))
        A = Jd @ np.transpose(X.reshape(na, n, d), (1, 0, 2))
        v = aN[:, rows]
        if d == 2:  # Cayley-Hamilton: A^-1 = (tr I - A) / det, tr I - A = [[e, -b], [-c, a]]
            a, b, c, e = np.reshape(A, (n, 4)).T
            tr = a + e
            det = a * e - b * c
            v0, v1 = v[:, 0], v[:, 1]
            Fd = np.column_stack((e * v0 - b * v1, a * v1 - c * v0))
        else:  # A^-1 = (A^2 - tr A + c_2 I) / det, c_2 = (tr^2 - tr A^2) / 2
            Av = (A @ v[:, :, None])[:, :, 0]
            tr = np.trace(A, axis1=1, axis2=2)
            c2 = 0.5 * (tr * tr - np.einsum('iab,iba->i', A, A))
            det = np.linalg.det(A)
            Fd = (A @ Av[:, :, None])[:, :, 0] - tr[:, None] * Av + c2[:, None] * v
        # lambda_min / lambda_max >= det / tr^d: where that clears RANK_TOLERANCE every
        # eigenvalue is kept (the inverse); elsewhere the pseudo-inverse by eigenvalues
        strong = det > RANK_TOLERANCE * tr ** d
        Fd = np.divide(Fd, det[:, None], out=np.zeros_like(Fd), where=strong[:, None])
        if not strong.all():
            weak = np.flatnonzero(~strong)
            Aw = A[weak]
            vals, vecs = np.linalg.eigh(0.5 * (Aw + np.transpose(Aw, (0, 2, 1))))
            keep = vals > RANK_TOLERANCE * vals[:, -1:]  # ascending: the last is the largest
            inv_vals = np.where(keep, 1.0 / np.where(keep, vals, 1.0), 0.0)
            Fd[weak] = np.einsum('iab,ib->ia', vecs,
                                 inv_vals * np.einsum('iba,ib->ia', vecs, v[weak]))
        # |F_p| <= mass_max a
        size = np.sqrt((Fd * Fd).sum(axis=1))
        cap = g.mass_max * accel
        Fd *= np.divide(cap, size, out=np.ones(n), where=size > cap)[:, None]
        F = np.zeros((n, 3))
        F[:, rows] = Fd
        return F

    def clearance_at(self, q, obstacles: ObstacleArrays) -> tuple:
        """(rho [m], point name, obstacle label) of the closest capsule-obstacle pair at the
        configuration q [rad] (forward kinematics on this model's data); rho is inf with no
        obstacle."""
        self.sync(obstacles)
        if not len(obstacles):
            return math.inf, '', ''
        i = pin.computeDistances(self.model, self.data, self.geometry_model,
                                 self.geometry_data, np.asarray(q, dtype=float))
        s, k = divmod(i, len(obstacles))
        return (self._results[i].min_distance, self.gains.points[s],
                obstacles.obstacles[k].label)

    # -- one tick ---------------------------------------------------------------------------

    def evaluate(self, q, J, x_tilde, xdot, Lambda, desired, obstacles: ObstacleArrays,
                 state: AvoidanceState, stamp_ns: int, qdot=None) -> AvoidanceOutput:
        """The avoidance at one tick (module docstring): q [rad] (6,), J (m, m) the task
        Jacobian over the active joints (the servo's kinematics of q just ran on this model's
        data), x_tilde, xdot (m,), Lambda (m, m) of the dynamics in use, ``desired`` =
        ``desired_velocity_blocks(...)`` (or a function that returns it, called only when an
        obstacle is within rho_0), the obstacles, the memory (updated), the stamp [ns];
        qdot (6,) [rad/s] (None: J^-1 xdot on the active joints).
        """
        m = self.m
        s, k, rho, P, N, min_rho = self.pairs(obstacles)
        tau = np.zeros(6)
        scale = 1.0
        u_field = np.zeros(m)
        n_pairs = rho.size
        force = np.zeros(n_pairs)
        approaching = False
        if n_pairs:
            Jp = self.jacobians(s, P)
            W = (N[:, None, :] @ Jp)[:, 0]  # J_p^T n per PSP
            qdot_a = eigenpy.PartialPivLU(J).solve(xdot) if qdot is None else \
                np.asarray(qdot, dtype=float).take(self.active)
            accel = self._accel(rho, W @ qdot_a)  # W qdot = n . v_p: speeds away
            F = self.forces(q, Jp, N, accel)
            force = np.sqrt((F * F).sum(axis=1))
            tau_a = (F[:, None, :] @ Jp).sum(axis=0)[0]  # sum_p J_p^T F_p
            tau[self.active] = tau_a
            # u_O = Lambda^-1 J^-T Gamma_O: the field as an acceleration of the unit mass
            u_field = eigenpy.PartialPivLU(J.T @ Lambda).solve(tau_a)
            if callable(desired):
                desired = desired()
            scale, approaching = self._approach_scale(J, W, rho, desired)
        report = self._report(obstacles, s, k, rho, force)
        stall, event, u_esc = self._stall(state, stamp_ns, x_tilde, xdot, n_pairs > 0,
                                          approaching, u_field)
        return AvoidanceOutput(tau, scale, u_esc, u_field + u_esc, *report, min_rho, stall,
                               event)

    def _accel(self, rho, v_n):
        """a(rho) of the potential plus the approach damper k_d (1 - f(rho)) max(0, -v_n)
        (v_n = n . v_p), capped at accel_max [m/s^2], for PSPs within rho_0 (arrays (n,); a
        contact, rho <= 0, gets accel_max)."""
        g = self.gains
        a = firas_accel(rho, g.eta, g.rho_0)  # uncapped: the damper adds, then the cap
        if g.damping > 0.0:
            f = approach_fraction(rho, g.rho_stop, g.rho_0)
            a -= g.damping * (1.0 - f) * np.minimum(v_n, 0.0)
        a[rho <= 0.0] = g.accel_max
        return np.minimum(a, g.accel_max)

    def _approach_scale(self, J, W, rho, desired) -> tuple:
        """(the largest speed scale in [scale_min, 1] that keeps every PSP's approach speed
        within v_lim = f(rho) max(c, approach_speed) (module docstring), whether some PSP
        would approach its obstacle (c > 0) at all).

        Per PSP and block b (position, orientation): c_b = -w . J^-1 (xdot_d on block b), the
        approach the block's desired velocity causes at scale 1; at scale s it causes c_b q_b(s)
        with q_b(s) = scaled_speed(r_b, band, s) / scaled_speed(r_b, band, 1), the law's own
        profile (``desired_velocity_blocks``). Each q_b is nondecreasing in s, and so is the
        approach h(s) = sum_b max(c_b, 0) q_b(s): the scale is the largest s with h(s) <=
        v_lim for every PSP. Between the profile's breaks h(s) = a + b s + c / s
        (``speed_piece``), so each PSP's crossing is the root of a quadratic in the interval
        where h first exceeds v_lim: exact to rounding."""
        g = self.gains
        xd, ratio, band = desired[0].tolist(), desired[1].tolist(), desired[2]
        columns, ratios = [], []
        for axes in self._blocks:
            if any(abs(xd[i]) > _TINY for i in axes):
                columns.append([xd[i] if i in axes else 0.0 for i in range(len(xd))])
                ratios.append(ratio[axes[0]])
        if not columns:
            return 1.0, False
        # c_b = -w . J^-1 (xdot_d on block b): one solve for both blocks
        qdot_d = eigenpy.PartialPivLU(J).solve(np.array(columns).T)
        cb = -(W @ np.reshape(qdot_d, (J.shape[1], len(columns))))  # (n, blocks)
        c = cb.sum(axis=1)  # approach speed of each PSP at scale 1 [m/s]
        approaching = bool((c > APPROACH_SPEED_TOLERANCE).any())
        limit = approach_fraction(rho, g.rho_stop, g.rho_0) * np.maximum(c, g.approach_speed)
        cp = np.maximum(cb, 0.0)
        over = cp.sum(axis=1) > limit  # h(1)
        if not over.any():
            return 1.0, approaching
        scale = largest_scale(cp[over], limit[over], ratios, band)
        return max(g.scale_min, min(1.0, scale)), approaching

    def _report(self, obstacles, s, k, rho, force):
        """The report slots (``AvoidanceOutput``): per obstacle within rho_0 its nearest pair,
        sorted by rho, and their count."""
        ids = _NAN_SLOTS.copy()
        point = _NAN_SLOTS.copy()
        rho_out = _NAN_SLOTS.copy()
        force_out = _NAN_SLOTS.copy()
        if not rho.size:
            return ids, point, rho_out, force_out, 0
        order = np.lexsort((rho, k))  # by obstacle, then rho: the first of each is its nearest
        first = order[np.r_[True, k[order][1:] != k[order][:-1]]]
        best = first[np.argsort(rho[first], kind='stable')][:MAX_OBSTACLES]
        used = best.size
        ids[:used] = obstacles.ids[k[best]]
        point[:used] = s[best]
        rho_out[:used] = rho[best]
        force_out[:used] = force[best]
        return ids, point, rho_out, force_out, first.size

    # -- local minima -----------------------------------------------------------------------

    def _stall(self, st: AvoidanceState, stamp_ns: int, x_tilde, xdot, near: bool,
               approaching: bool, u_field):
        """(stall code, event, u_escape) for this tick; updates the memory. ``near``: some
        obstacle within rho_0; ``approaching``: the law's desired velocity leads some PSP
        towards its obstacle; u_field: u_O (m,)."""
        g = self.gains
        pos = self.pos
        error = math.sqrt(sum(v * v for v in x_tilde[pos].tolist()))
        speed = math.sqrt(sum(v * v for v in xdot[pos].tolist()))
        u_esc = np.zeros(self.m)
        event = None
        if st.stalled:
            cleared = (not near or not approaching or error <= g.stall_distance
                       or error <= st.error_at_stall - g.stall_distance)
            if cleared:
                event = ('stall_cleared', f'{error * 1e3:.1f} mm from the goal, '
                         f'{speed:.3f} m/s')
                st.stalled = False
                st.escape = None
                st.slow_since_ns = None
            elif st.escape is not None:
                if (stamp_ns - st.escape_since_ns) * 1e-9 > g.escape_time_s:
                    st.escape = None
                    event = ('escape_failed', f'no progress after {g.escape_time_s:g} s of '
                             f'escape; holding {error * 1e3:.1f} mm from the goal')
                else:
                    u_esc[pos] = g.escape_accel * st.escape
        else:
            slow = near and speed < g.stall_speed and error > g.stall_distance
            if not slow:
                st.slow_since_ns = None
            elif st.slow_since_ns is None:
                st.slow_since_ns = stamp_ns
            elif (stamp_ns - st.slow_since_ns) * 1e-9 >= g.stall_time_s:
                st.stalled = True
                st.error_at_stall = error
                detail = (f'local minimum: {speed * 1e3:.1f} mm/s for '
                          f'{(stamp_ns - st.slow_since_ns) * 1e-9:.2f} s, '
                          f'{error * 1e3:.1f} mm from the goal')
                if g.stall_response == 'escape' and not st.escape_tried and g.escape_accel > 0:
                    st.escape = self._escape_direction(x_tilde, u_field)
                    st.escape_since_ns = stamp_ns
                    st.escape_tried = True
                    u_esc[pos] = g.escape_accel * st.escape
                    event = ('escaping', detail + f'; escaping along '
                             f'{np.round(st.escape, 3).tolist()}')
                else:
                    event = ('stalled', detail + '; holding')
        code = STALL_NONE if not st.stalled else (STALL_ESCAPE if st.escape is not None
                                                   else STALL_HOLD)
        return code, event, u_esc

    def _escape_direction(self, x_tilde, u_field) -> np.ndarray:
        """The escape's unit direction in the position block, across the goal direction:
        spatial, around joint 1's axis, out of the arm's vertical plane (the sense the field
        pushes to, else counter-clockwise seen from above); planar, towards joint 1's axis (the
        arm's links trail behind the tool towards the base, so passing an obstacle on that
        side keeps the whole chain on one side of it). Else the first axis across."""
        pos = self.pos
        goal_dir = -x_tilde[pos]
        goal_dir = goal_dir / max(float(np.linalg.norm(goal_dir)), _TINY)

        def across(v):
            v = np.asarray(v, dtype=float)
            return v - (v @ goal_dir) * goal_dir

        wrist = self.data.oMi[5].translation  # joint 5's origin: the wrist centre
        radial = np.array([wrist[0], wrist[1], 0.0])
        radial /= max(float(np.linalg.norm(radial)), _TINY)
        if len(pos) == 3:
            first = np.array([-radial[1], radial[0], 0.0])
            if float(u_field[pos] @ first) < 0.0:
                first = -first
        else:
            first = np.array([-radial[0], 0.0])  # (X, Z): towards the axis
        for v in (first, *np.eye(len(pos))):
            t = across(v)
            size = float(np.linalg.norm(t))
            if size > 0.1:
                return t / size
        return np.eye(len(pos))[0]  # pragma: no cover - the axes span the block


def check_goal(field: ObstacleField, obstacles, x_goal, q_now, samples: int):
    """Refuse (InvalidInputError, with the reason) a goal x_goal (m,) whose task point lies in an
    obstacle or within rho_0 of one (``obstacle_set.clear_of_obstacles``), or at whose
    configuration (the straight path's end, ``goals.check_straight_path`` from q_now [rad]
    with ``samples`` points) a capsule of ``field`` would be within rho_0 of one: the field
    would then hold the arm off the goal. ``obstacles``: the Obstacles in force."""
    obstacles = list(obstacles)
    if not obstacles:
        return
    osm = field.osm
    rho_0 = field.gains.rho_0
    if osm.coords == 'planar':
        point = [x_goal[0], float(osm.tool_position(q_now)[1]), x_goal[1]]
    else:
        point = x_goal[:3]
    clear_of_obstacles(obstacles, point, rho_0)
    q_goal = goals.check_straight_path(osm, q_now, x_goal, math.inf, samples=samples)
    rho, name, label = field.clearance_at(q_goal, ObstacleArrays(obstacles))
    if rho < rho_0:
        raise InvalidInputError(
            f'goal: at the goal the {name} would be {rho * 1e3:.1f} mm from obstacle {label}, '
            f'within its influence distance rho_0 = {rho_0 * 1e3:.0f} mm: the field would '
            'hold the arm off the goal')


def stall_event_json(answer, event: tuple) -> str:
    """The /osc/goal_status message of a stall event for the goal ``answer`` (a GoalAnswer):
    the goal's answer with ``event`` and ``detail`` added (clients that match answers by stamp
    read it as the same accepted goal)."""
    name, detail = event
    return json.dumps({'stamp_ns': answer.stamp_ns, 'accepted': answer.accepted,
                       'reason': answer.reason,
                       'goal': None if answer.goal is None else list(answer.goal),
                       'goal_seq': answer.goal_seq, 'event': name, 'detail': detail})

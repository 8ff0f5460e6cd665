"""Operational-space model of the PUMA 560, eqs. (1)-(7) of the paper.

Equation (1): Lambda(x) xddot + mu(x, xdot) + p(x) = F, with Gamma = J^T(q) F (7).

Paper symbol -> code name:
    x, xdot           x, xdot           operational coordinates and their rates
    J(q)              J                 Jacobian of x with respect to the moving joints
    Lambda(x)         Lambda            kinetic energy matrix, (J M^-1 J^T)^-1         (1)
    mu(x, xdot)       mu                centrifugal and Coriolis forces                (2), (4)
    Pi(x)             Pi                m x m(m+1)/2 matrix of Christoffel symbols     (3), (5)
    v(xdot)           velocity_products(xdot)   products xdot_j xdot_k, j <= k         (6)
    p(x)              p                 gravity forces
    Gamma             Gamma             joint torques, J^T F                           (7)

Coordinates (``coords``):
  * ``planar``: the paper's experiment. Joints 2, 3, 5 move; joints 1, 4, 6 are held (q1 = q4 = 0
    is required, q6 is free: it does not move the task point or the angle). x = (X, Z, theta):
    the task point's horizontal and vertical coordinates in the base frame [m] and the tool's
    pitch theta [rad] about the base y axis, theta = atan2(R[0, 2], R[2, 2]) = -(q2 + q3 + q5).
    Singular only where the arm is (elbow stretched); theta wraps at +-pi.
  * ``spatial``: all 6 joints. x = (X, Y, Z, a, b, c) with R = Ry(a) Rx(b) Rz(c) (intrinsic
    y-x-z Euler angles). With q1 = q4 = 0, a equals the planar theta and b = c = 0 - the
    representation is regular over the planar experiment. It is singular where cos b = 0, i.e.
    where the tool z axis points along the base y axis (+-90 degrees of b); J (the Jacobian of x,
    rates of Euler angles) then blows up and is reported as singular. The wrist singularity
    (q5 = 0) and the elbow and shoulder singularities of the arm are singular as well.

mu and Pi come from the joint-space dynamics, exactly: with qdot = J^-1 xdot,
    mu(xdot) = J^-T b(q, qdot) - Lambda (Jdot qdot)(xdot),   b = C(q, qdot) qdot,
a quadratic form in xdot, whose coefficients are the columns of Pi in the order of eq. 5.
``evaluate`` builds it from quadratic forms in qdot (one Coriolis matrix and one Jacobian time
variation per moving joint give b and Jdot qdot), pulled back to xdot by qdot = J^-1 xdot.
test/test_opspace.py checks Pi against the Christoffel symbols of eq. (3) taken by finite
differences of Lambda along x, and mu against an independent route (RNEA and the frame's
classical acceleration: ``mu_direct`` of test/opspace_reference.py).

Singular configurations: ``evaluate`` and ``kinematics`` compute cond(J) (2-norm). When J is not
finite or cond(J) > ``cond_max`` they raise ``SingularConfigurationError`` carrying the condition
number; nothing returns inf or NaN. The nodes use lower thresholds to slow down or hold first.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple

import eigenpy
import numpy as np
import pinocchio as pin

from puma_osc.core import robot
from puma_osc.core.checks import check_vector
from puma_osc.core.errors import InvalidInputError, SingularConfigurationError

COORDS = ('planar', 'spatial')
DEFAULT_COND_MAX = 1.0e4
# Planar coordinates need the held joints 1 and 4 at zero (the plane of motion is then x-z).
PLANAR_HELD_TOLERANCE = 1e-6  # [rad]
_SPATIAL_EULER_EPS = 1e-9
_F64 = np.dtype(np.float64)
_LWA = pin.LOCAL_WORLD_ALIGNED


_TRIU = {m: np.triu_indices(m) for m in range(1, 7)}


def velocity_products(xdot: np.ndarray) -> np.ndarray:
    """v(xdot) of eq. (6): (x1^2, x1 x2, ..., x1 xm, x2^2, x2 x3, ..., xm^2) of the rates."""
    xdot = np.asarray(xdot, dtype=float)
    m = xdot.shape[0]
    iu = _TRIU.get(m) or np.triu_indices(m)
    return np.outer(xdot, xdot)[iu]


def pair_indices(m: int):
    """The (j, k) pairs, j <= k, in the column order of eq. (5)."""
    iu0, iu1 = np.triu_indices(m)
    return [(int(j), int(k)) for j, k in zip(iu0, iu1, strict=True)]


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi) [rad]."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Kinematics:
    """x, xdot and J at one joint state (what the servo level needs every tick)."""

    x: np.ndarray
    xdot: np.ndarray
    J: np.ndarray
    condition_number: float


class OpSpaceDynamics(NamedTuple):
    """The operational-space model at one configuration.

    Units: x [m, m, rad] (planar) or [m, m, m, rad, rad, rad] (spatial); Lambda [kg] / [kg m] /
    [kg m^2] by block; p [N] or [N m]; Pi such that Pi v(xdot) is a force like p. (An immutable
    record; a NamedTuple because a frozen dataclass costs ~0.15 us per field to build.)
    """

    coords: str
    q: np.ndarray
    x: np.ndarray
    J: np.ndarray
    Jdot_qdot: np.ndarray  # zeros, read-only, when no qdot was given
    Lambda: np.ndarray
    Pi: np.ndarray
    p: np.ndarray
    mu: object  # np.ndarray, or None when no qdot was given
    condition_number: float


def euler_yxz(R: np.ndarray) -> np.ndarray:
    """(a, b, c) with R = Ry(a) Rx(b) Rz(c) [rad]."""
    a = math.atan2(R[0, 2], R[2, 2])
    b = math.atan2(-R[1, 2], math.hypot(R[0, 2], R[2, 2]))
    c = math.atan2(R[1, 0], R[1, 1])
    return np.array([a, b, c])


def _euler_rate_matrix_inv(a: float, b: float) -> np.ndarray:
    """E^-1(a, b) in closed form (det E = -cos b)."""
    return _euler_rate_matrix_inv_cs(math.cos(a), math.sin(a), math.cos(b), math.sin(b))


def _euler_rate_matrix_inv_cs(ca: float, sa: float, cb: float, sb: float) -> np.ndarray:
    """E^-1 from the cosines and sines of a and b."""
    return np.array((sa * sb / cb, 1.0, ca * sb / cb,
                     ca, 0.0, -sa,
                     sa / cb, 0.0, ca / cb)).reshape(3, 3)


def _euler_rate_matrix_dot_times(a: float, b: float, rdot: np.ndarray) -> np.ndarray:
    """Edot rdot (quadratic in rdot): d/dt E(a, b) applied to rdot."""
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    ad, bd, cd = rdot
    dE_da = np.array([[0.0, -sa, ca * cb], [0.0, 0.0, 0.0], [0.0, -ca, -sa * cb]])
    dE_db = np.array([[0.0, 0.0, -sa * sb], [0.0, 0.0, -cb], [0.0, 0.0, -ca * sb]])
    return (ad * dE_da + bd * dE_db) @ rdot


def _euler_rate_pair_sums(ca: float, sa: float, cb: float, sb: float) -> list:
    """Edot rdot as a quadratic form in rdot, by pairs: with Q[l, i, j] = d E[l, j] / d r_i
    (r = (a, b, c); E does not depend on c), the coefficients Q[l, i, j] + Q[l, j, i] of
    rdot_i rdot_j for the pairs (i, j) = (a, b), (a, c), (b, c), row l by row l (the
    diagonal ones, Q[l, i, i], are zero):
        dE/da = [[0, -sa, ca cb], [0, 0, 0], [0, -ca, -sa cb]],
        dE/db = [[0, 0, -sa sb], [0, 0, -cb], [0, 0, -ca sb]]
    (from the cosines and sines of a and b).
    """
    return [-sa, ca * cb, -sa * sb,
            0.0, 0.0, -cb,
            -ca, -sa * cb, -ca * sb]


def euler_yxz_to_matrix(r) -> np.ndarray:
    """R = Ry(a) Rx(b) Rz(c) for r = (a, b, c) [rad]."""
    a, b, c = r
    ca, sa, cb, sb, cc, sc = (math.cos(a), math.sin(a), math.cos(b), math.sin(b),
                              math.cos(c), math.sin(c))
    Ry = np.array([[ca, 0, sa], [0, 1, 0], [-sa, 0, ca]])
    Rx = np.array([[1, 0, 0], [0, cb, -sb], [0, sb, cb]])
    Rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return Ry @ Rx @ Rz


def _largest_eigenvalue_gram3(a, b, c, d, e, f, g, h, i) -> float:
    """Largest eigenvalue of A^T A for the 3x3 A = [[a, b, c], [d, e, f], [g, h, i]]
    (= |A|_2^2), in closed form.

    Symmetric S = A^T A: lambda_max = q + 2 p cos(phi) with q = tr(S) / 3,
    p^2 = (|S - q I|_F^2) / 6, phi = acos(det((S - q I) / p) / 2) / 3 (the trigonometric
    solution of the characteristic cubic).
    """
    s00, s11, s22 = a * a + d * d + g * g, b * b + e * e + h * h, c * c + f * f + i * i
    s01, s02, s12 = a * b + d * e + g * h, a * c + d * f + g * i, b * c + e * f + h * i
    q = (s00 + s11 + s22) / 3.0
    off = s01 * s01 + s02 * s02 + s12 * s12
    t0, t1, t2 = s00 - q, s11 - q, s22 - q
    p = math.sqrt((t0 * t0 + t1 * t1 + t2 * t2 + 2.0 * off) / 6.0)
    if p == 0.0:
        return q  # S = q I
    r = (t0 * (t1 * t2 - s12 * s12) - s01 * (s01 * t2 - s12 * s02)
         + s02 * (s01 * s12 - t1 * s02)) / (2.0 * p * p * p)
    r = -1.0 if r < -1.0 else (1.0 if r > 1.0 else r)
    return q + 2.0 * p * math.cos(math.acos(r) / 3.0)


class OperationalSpaceModel:
    """x(q), J(q), Jdot qdot, Lambda, Pi, p and mu of a Pinocchio model of the PUMA 560.

    Args:
        model: a Pinocchio model from ``puma_osc.core.model.build_model`` (its armature counts).
        coords: ``planar`` or ``spatial`` (see the module docstring).
        frame: the task frame (default: the tool frame).
        cond_max: largest cond(J) accepted before SingularConfigurationError [-].
    """

    def __init__(self, model: pin.Model, coords: str = 'planar', frame: str = robot.TOOL_FRAME,
                 cond_max: float = DEFAULT_COND_MAX):
        if coords not in COORDS:
            raise InvalidInputError(f'coords: expected one of {COORDS}, got {coords!r}')
        if not model.existFrame(frame):
            raise InvalidInputError(f'frame: {frame!r} is not a frame of the model')
        if not (cond_max > 1.0):
            raise InvalidInputError(f'cond_max: expected a number > 1, got {cond_max}')
        self.coords = coords
        self._planar = coords == 'planar'
        self.model = model
        self.data = model.createData()
        self._oMf = self.data.oMf  # the placements' vector (a live view; one lookup saved)
        self.model_no_gravity = model.copy()
        self.model_no_gravity.gravity.setZero()
        self.frame_id = model.getFrameId(frame)
        self.cond_max = float(cond_max)
        self.active = np.array(robot.PLANAR_ACTIVE if coords == 'planar' else range(6))
        self.m = len(self.active)
        self._pairs = pair_indices(self.m)
        # rows of the LOCAL_WORLD_ALIGNED frame Jacobian (vx vy vz wx wy wz) behind xdot
        self._task_rows = (0, 2, 4) if coords == 'planar' else tuple(range(6))
        self._units = [np.eye(6)[k] for k in self.active]
        # S[(a, b)] -> Pi column of the pair (a <= b): weight 1 for (a, b) and, off the
        # diagonal, 1 for (b, a) as well (eq. 5's factor 2 on mixed terms).
        npairs = len(self._pairs)
        self._pair_map = np.zeros((self.m * self.m, npairs))
        for col, (j, k) in enumerate(self._pairs):
            self._pair_map[j * self.m + k, col] = 1.0
            self._pair_map[k * self.m + j, col] = 1.0
        # Flat indices for ndarray.take (one call each, no fancy-index temporaries):
        # the task rows and moving columns of the 6x6 frame Jacobian,
        self._idx_J = (np.array(self._task_rows)[:, None] * 6 + self.active[None, :])
        # the moving block of M read from the upper triangle CRBA fills (M[i, j], i > j, is
        # read at [j, i]),
        lo, hi = np.minimum.outer(self.active, self.active), np.maximum.outer(self.active,
                                                                               self.active)
        self._idx_M = lo * 6 + hi
        # The 6x6 blocks C(q, e_k) (k < n) then dJ(q, e_k) stacked (raw[k], raw[n + k]), and
        # the quadratic forms in the moving joints' rates that evaluate() takes from them in
        # one piece, one form per row (a: moving joints, r: task rows):
        #   BD[i, j * n + k] = C(q, e_k)[a_i, a_j]        (b_i = qdot^T B_i qdot)
        #   BD[n + l, j * n + k] = dJ(q, e_k)[r_l, a_j]   ((Jdot qdot)_l = qdot^T D_l qdot)
        n = self.m
        rows = np.array(self._task_rows)
        i, j, k = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing='ij')
        self._idx_BD = np.concatenate([
            (k * 36 + self.active[i] * 6 + self.active[j]).reshape(n, n * n),
            ((n + k) * 36 + rows[i] * 6 + self.active[j]).reshape(n, n * n)])
        if coords == 'spatial':
            # the Euler-rate term's pairs, Pi columns of (3 + a, 3 + b), a < b: where the pair
            # sums of _euler_rate_pair_sums go in a 3 x (number of pairs) matrix
            cols = [self._pairs.index((3 + a, 3 + b)) for a, b in ((0, 1), (0, 2), (1, 2))]
            self._euler_pairs = np.zeros((3, npairs))
            self._euler_put = np.array([l * npairs + c for l in range(3) for c in cols])
        self._ones = np.ones(self.m * self.m)
        self._no_drift = np.zeros(self.m)  # Jdot qdot without qdot (shared, read-only)
        self._no_drift.flags.writeable = False
        # Eigen's decompositions of an m x m matrix, allocated once (m > 3)
        self._svd = eigenpy.NoPrecondJacobiSVD(self.m, self.m)
        self._lu = eigenpy.PartialPivLU(self.m)

    # -- coordinates --------------------------------------------------------------------

    def _check_q(self, q) -> np.ndarray:
        # The common case in Python floats: a float64 6-vector whose sum is finite has finite
        # entries only (NaN and inf propagate). Anything else takes the checked path below,
        # which says what is wrong (a finite sum that overflows lands there too).
        if type(q) is np.ndarray and q.dtype is _F64 and q.shape == (6,):
            v = q.tolist()
            if math.isfinite(v[0] + v[1] + v[2] + v[3] + v[4] + v[5]) and (
                    not self._planar or (abs(v[0]) <= PLANAR_HELD_TOLERANCE
                                         and abs(v[3]) <= PLANAR_HELD_TOLERANCE)):
                return q
        q = check_vector('q', q, 6, 'rad')
        if self.coords == 'planar' and (abs(q[0]) > PLANAR_HELD_TOLERANCE
                                        or abs(q[3]) > PLANAR_HELD_TOLERANCE):
            raise InvalidInputError(
                'planar coordinates need the held joints 1 and 4 at 0 rad (the plane of motion '
                f'is then the base x-z plane), got q1 = {q[0]:.6g}, q4 = {q[3]:.6g}')
        return q

    def _x_from_placement(self, oMf: pin.SE3) -> np.ndarray:
        h = oMf.homogeneous.ravel().tolist()  # row-major 4x4: R[i, j] = h[4 i + j], t = h[3::4]
        if self._planar:
            return np.array([h[3], h[11], math.atan2(h[2], h[10])])
        # euler_yxz of R, in floats
        return np.array([h[3], h[7], h[11], math.atan2(h[2], h[10]),
                         math.atan2(-h[6], math.hypot(h[2], h[10])), math.atan2(h[4], h[5])])

    def _select(self, J6: np.ndarray, x: np.ndarray, Einv=None) -> np.ndarray:
        """Rows of the 6xn world-aligned frame Jacobian that give xdot, active columns
        (spatial: ``Einv`` = E^-1(x) if the caller has it). ``J6`` is Pinocchio's fresh copy,
        used up: spatial coordinates turn its angular rows into Euler-angle rates in place."""
        if self._planar:
            return J6.take(self._idx_J)
        J6[3:] = (_euler_rate_matrix_inv(x[3], x[4]) if Einv is None else Einv) @ J6[3:]
        return J6

    def _check_spatial_representation(self, x: np.ndarray):
        if not self._planar and abs(math.cos(x[4])) < _SPATIAL_EULER_EPS:
            raise SingularConfigurationError(
                'spatial coordinates: the Euler angle b is at +-90 deg (tool z axis along the '
                'base y axis), where the y-x-z Euler representation is singular', math.inf)

    def _condition(self, J: np.ndarray) -> float:
        """cond(J) (2-norm), checked against cond_max (no inverse formed)."""
        return self._inverse_and_condition(J, inverse=False)[1]

    def _check_condition(self, cond: float) -> float:
        if not cond <= self.cond_max:
            raise SingularConfigurationError(
                f'singular configuration: cond(J) = {cond:.4g} exceeds cond_max = '
                f'{self.cond_max:.4g}', cond)
        return cond

    def _inverse_and_condition(self, J: np.ndarray, inverse: bool = True) -> tuple:
        """(J^-1, cond(J)) with cond(J) = sigma_max / sigma_min (2-norm); J^-1 is None when
        ``inverse`` is false. Raises SingularConfigurationError when J is not finite or
        cond(J) > cond_max.

        3x3 (planar): in Python floats, J^-1 = adj(J) / det(J) and cond(J) = |J|_2 |J^-1|_2,
        each 2-norm the square root of the largest eigenvalue of a symmetric 3x3 (closed form,
        ``_largest_eigenvalue_gram3``): a few microseconds instead of an SVD and an LU. The
        largest eigenvalue is well conditioned, so this stays accurate to ~cond * 1e-16.
        Otherwise an Eigen SVD and LU (eigenpy).
        """
        if self.m == 3:
            a, b, c, d, e, f, g, h, i = J.ravel().tolist()
            if not math.isfinite(a + b + c + d + e + f + g + h + i):
                raise SingularConfigurationError('the task Jacobian is not finite', math.inf)
            c0, c1, c2 = e * i - f * h, f * g - d * i, d * h - e * g  # cofactors of row 0
            det = a * c0 + b * c1 + c * c2
            if det == 0.0:
                self._check_condition(math.inf)  # raises: exactly singular
            r = 1.0 / det
            inv = (c0 * r, (c * h - b * i) * r, (b * f - c * e) * r,
                   c1 * r, (a * i - c * g) * r, (c * d - a * f) * r,
                   c2 * r, (b * g - a * h) * r, (a * e - b * d) * r)
            cond = self._check_condition(math.sqrt(
                _largest_eigenvalue_gram3(a, b, c, d, e, f, g, h, i)
                * _largest_eigenvalue_gram3(*inv)))
            return (np.array(inv).reshape(3, 3) if inverse else None), cond
        # an SVD of a non-finite matrix returns garbage (NaN and inf propagate into the sum)
        if not math.isfinite(J.ravel().dot(self._ones)) and not np.isfinite(J).all():
            raise SingularConfigurationError('the task Jacobian is not finite', math.inf)
        svd = self._svd
        svd.compute(J)  # singular values only, descending
        sv = svd.singularValues().tolist()
        cond = self._check_condition(math.inf if sv[-1] <= 0.0 else sv[0] / sv[-1])
        if not inverse:
            return None, cond
        lu = self._lu
        lu.compute(J)
        return lu.inverse(), cond

    def forward(self, q) -> np.ndarray:
        """x(q) (no Jacobian, no singularity check)."""
        q = self._check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self._x_from_placement(self._oMf[self.frame_id])

    def tool_position(self, q) -> np.ndarray:
        """Position of the task point in base_link (3,) [m] (no singularity check)."""
        q = self._check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self._oMf[self.frame_id].translation.copy()

    def kinematics(self, q, qdot) -> Kinematics:
        """x, xdot = J qdot and J at a joint state (held joints' rates are ignored)."""
        q = self._check_q(q)
        qdot = check_vector('qdot', qdot, 6, 'rad/s')
        J6 = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id,
                                      pin.LOCAL_WORLD_ALIGNED)
        x = self._x_from_placement(self._oMf[self.frame_id])
        self._check_spatial_representation(x)
        J = self._select(J6, x)
        cond = self._condition(J)
        return Kinematics(x=x, xdot=J @ qdot.take(self.active), J=J, condition_number=cond)

    # -- dynamics -----------------------------------------------------------------------

    def evaluate(self, q, qdot=None) -> OpSpaceDynamics:
        """The full operational-space model at q; Jdot qdot and mu too when qdot is given.

        The quadratic terms as forms in the moving joints' rates: b = C(q, qdot) qdot has
        b_i = qdot^T B_i qdot with B_i[j, k] = C(q, e_k)[i, j], and the drift Jdot qdot has
        (Jdot qdot)_l = qdot^T D_l qdot with D_l[j, k] = dJ(q, e_k)[l, j] (the Euler angles'
        rows mapped by E^-1). Then mu = J^-T b - Lambda Jdot qdot = qdot^T T_i qdot with
        T = J^-T B - Lambda D, and with qdot = J^-1 xdot, mu_i = xdot^T S_i xdot with
        S_i = J^-T T_i J^-1, plus the Euler-rate term of the spatial coordinates. Pi's column
        (j, k) is S_i,jj for j = k and S_i,jk + S_i,kj for j < k (eq. 5).
        """
        q = self._check_q(q)
        if qdot is not None:
            qdot = check_vector('qdot', qdot, 6, 'rad/s')
        model, data, fid = self.model, self.data, self.frame_id
        J6 = pin.computeFrameJacobian(model, data, q, fid, _LWA)
        x = self._x_from_placement(self._oMf[fid])
        if self._planar:
            Einv = None
            J = J6.take(self._idx_J)
        else:
            a, b = x[3], x[4]
            trig = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
            if abs(trig[2]) < _SPATIAL_EULER_EPS:
                self._check_spatial_representation(x)  # raises
            Einv = _euler_rate_matrix_inv_cs(*trig)
            J = self._select(J6, x, Einv)
        Jinv, cond = self._inverse_and_condition(J)
        JinvT = Jinv.T
        M = pin.crba(model, data, q).take(self._idx_M)  # the moving block, symmetric
        g = pin.computeGeneralizedGravity(model, data, q).take(self.active)
        # Lambda = (J M^-1 J^T)^-1 = J^-T M J^-1 for a square, regular J (eq. 1); p = J^-T g.
        Lambda = JinvT @ M @ Jinv
        Lambda = 0.5 * (Lambda + Lambda.T)  # symmetric to the last bit
        p = JinvT @ g
        # Quadratic terms (eqs. 2-5): per moving joint k one Coriolis matrix C(q, e_k) and the
        # frame's dJ(q, e_k), stacked for the forms to be taken from. computeCoriolisMatrix's
        # forward pass leaves the joint Jacobians' time variation at qdot = e_k in data (the
        # very expressions of computeJointJacobiansTimeVariation), which dJ is read from.
        coriolis, jacobian_dot = pin.computeCoriolisMatrix, pin.getFrameJacobianTimeVariation
        C, dJ = [], []  # Pinocchio's fresh copies, kept (no copy into a buffer)
        for e_k in self._units:
            C.append(coriolis(model, data, q, e_k))
            dJ.append(jacobian_dot(model, data, fid, _LWA))
        n = self.m
        # rows: the forms B_0 .. B_n-1, D_0 .. D_n-1
        BD = np.concatenate(C + dJ).take(self._idx_BD)
        B, D = BD[:n], BD[n:]
        if Einv is not None:
            D[3:] = Einv @ D[3:]  # rates of the Euler angles
        # T = J^-T B - Lambda D, S_i = J^-T T_i J^-1 (the right factor as one product of the
        # stacked rows), and Pi's columns from S by eq. 5's pairs.
        T = (JinvT @ B - Lambda @ D).reshape(n, n, n)
        S = ((JinvT @ T).reshape(n * n, n) @ Jinv).reshape(n, n * n)
        Pi = S @ self._pair_map
        if Einv is not None:
            # xddot_rot = E^-1 (omegadot - Edot rdot): the -E^-1 Edot rdot part of the drift,
            # quadratic in rdot = xdot[3:], enters mu with the sign of -Lambda drift.
            R = self._euler_pairs
            R.put(self._euler_put, _euler_rate_pair_sums(*trig))
            Pi += (Lambda[:, 3:] @ Einv) @ R
        mu = None
        Jdot_qdot = self._no_drift
        if qdot is not None:
            qa = qdot.take(self.active)
            Jdot_qdot = D @ np.outer(qa, qa).ravel()
            xdot = J @ qa
            if Einv is not None:
                Jdot_qdot[3:] -= Einv @ _euler_rate_matrix_dot_times(x[3], x[4], xdot[3:])
            mu = Pi @ velocity_products(xdot)
        return OpSpaceDynamics(self.coords, q, x, J, Jdot_qdot, Lambda, Pi, p, mu, cond)

    def joint_torques(self, J: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Gamma = J^T F (eq. 7), as a full 6-vector (zero on held joints) [N m]."""
        gamma = np.zeros(6)
        gamma[self.active] = J.T @ F
        return gamma

    # -- task-space helpers -------------------------------------------------------------

    def task_error(self, x: np.ndarray, x_goal: np.ndarray) -> np.ndarray:
        """x~ = x - x_d (eq. 16), angles wrapped to [-pi, pi)."""
        e = np.asarray(x, float) - np.asarray(x_goal, float)
        rot = slice(2, 3) if self.coords == 'planar' else slice(3, 6)
        e[rot] = wrap_angle(e[rot])
        return e

    @property
    def position_axes(self) -> np.ndarray:
        """Indices of the position coordinates of x."""
        return np.arange(2) if self.coords == 'planar' else np.arange(3)

    @property
    def orientation_axes(self) -> np.ndarray:
        """Indices of the orientation coordinates of x."""
        return np.arange(2, 3) if self.coords == 'planar' else np.arange(3, 6)


@dataclass(frozen=True)
class Dynamics:
    """One evaluation of the parameter level (what /osc/dynamics carries): the estimated
    model at the joint state of
    ``stamp_ns`` [ns]: q (6,) [rad], x (m,), Lambda (m, m), Pi (m, m(m+1)/2), p (m,),
    cond = cond(J) [-] (units of eqs. 1-6)."""

    stamp_ns: int
    q: np.ndarray
    x: np.ndarray
    Lambda: np.ndarray
    Pi: np.ndarray
    p: np.ndarray
    cond: float

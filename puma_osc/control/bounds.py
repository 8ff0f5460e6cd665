"""The bounds of eqs. (24)-(26): how large the model error is, and the gains it asks for.

Pure (numpy and pinocchio). The servo commands F = Lambda-hat u + Pi-hat v(xdot) + p-hat (8)
with the ESTIMATED model; the TRUE arm then obeys (9):

    xddot = G u + eps + d,   G = Lambda^-1 Lambda-hat,   eps = Lambda^-1 (Pi~ v(xdot) + p~)  (10)

with Pi~ = Pi-hat - Pi, p~ = p-hat - p (11) and d(t) every force that is not in the structure
of eq. (1) at all (here joint friction). This module evaluates, over a grid of the task's
workspace (``Workspace``), the quantities eqs. (24)-(26) bound, and the gains the sliding law
of section 3 then needs (``servo_gains``).

Paper symbol -> code name:
    Lambda, Lambda-hat   Lambda, Lambda_hat  true and estimated kinetic-energy matrices (1)
    G                    G                   Lambda^-1 Lambda-hat                       (10)
    sigma_min, max       sigma_min, sigma_max  bounds on the singular values of G       (26)
    beta_0, g_0          beta_0, g_0         sqrt(smax / smin), sqrt(smin smax)         (25)
    alpha_0, alpha_1     alpha_0, alpha_1    bounds of eps = alpha_0 + alpha_1 |v|      (23)-(24)
    d(t)                 friction            disturbance outside eq. (9)'s eps          (9)

Readings and choices (docs/paper-notes.md; the printed eqs. are garbled):

* Eq. (25) is Slotine's: beta_0 = sqrt(sigma_max / sigma_min) >= 1, g_0 = sqrt(sigma_min
  sigma_max), so that G / g_0 lies in [1 / beta_0, beta_0].
* Eq. (26), norm: sigma_min = min over the grid of the smallest singular value of G (i.e.
  1 / ||G^-1||_2), sigma_max = max over the grid of ||G||_2. G has mixed units (the
  orientation coordinate is in rad), so its singular values depend on the scale of that
  coordinate; they are taken in the coordinates where the orientation angle is measured in
  ``orientation_scale = V_max / omega_max`` metres per radian - the same conversion through which
  the servo's orientation gains are derived from Table 1 (puma_osc.control.gains) - i.e. of
  S G S^-1 with S = diag(1, .., 1, c, .., c). ``Bounds.sigma_*_si`` are the unscaled ones.
* Eq. (24) as printed bounds the whole vector with products of 2-norms, ||Lambda^-1|| ||p~||
  and ||Lambda^-1|| ||Pi~||: reported as ``alpha_0_eq24``, ``alpha_1_eq24`` (SI, mixed units).
  What eq. (22) needs is a bound of each |eps_i|, and
  |eps_i| <= |(Lambda^-1 p~)_i| + ||(Lambda^-1 Pi~ T)_i,:||_2 |v(xdot_L)|
  (Cauchy-Schwarz, with |v| the Euclidean norm of eq. 6's products of the rates in length units
  xdot_L = (xdot_p, L omega), L = V_max / omega_max, as the servo computes it: v(xdot) =
  T v(xdot_L) with T = diag(L^-n), n the number of orientation rates in each product);
  ``alpha_0_axis``, ``alpha_1_axis`` are these per-axis maxima over the grid. They satisfy
  eq. (24)'s inequalities too (||Lambda^-1 p~|| <= ||Lambda^-1|| ||p~||) and are the values
  the gains are set from (per block: the largest over the block's axes).
* An unknown payload is a model error of the PLANT: Lambda, Pi and p of the truth carry it,
  the estimate does not (p~ = -p_payload, and G != I).
* A stale estimate (the parameter level runs slower than the servo): the estimate used at time t
  was evaluated up to ``estimate_age_s`` earlier. At a grid point x the estimate is taken at
  the point the arm occupied that long before when moving at V_max along the path
  (x - V_max age direction), which bounds the staleness of a cruise along the task's line.
* Friction is not in eq. (9)'s eps at all: it is a joint torque tau_f, so it enters as
  d = Lambda^-1 J^-T tau_f = J (M + A)^-1 tau_f. Bounded separately (``friction_axis``) at the
  path's speed V_max along the path direction, with the worst case of the Coulomb signs:
  |d_i| <= sum_j |(J (M + A)^-1)_ij| (B_j |qdot_j| + max(Tc+_j, |Tc-_j|)). It adds to alpha_0
  in ``servo_gains`` (Slotine: the disturbance bound adds to the uncertainty bound).
* G's off-diagonal part (``coupling``): eq. (22) treats each axis as a scalar system with a gain
  in [sigma_min, sigma_max]. It is reported, not bounded away.

* An ADAPTED model (``ModelError.adapted``, an ``Adaptation``: the parameter level learns the
  model online, puma_osc.core.estimator): the estimate is no longer the scenario's estimate
  but the truth plus what the estimator has not removed,
      theta-hat = Proj(theta + r (theta_0 - theta) + k sigma_track sgn(theta_0 - theta)),
  theta the truth's parameters, theta_0 the prior's (the scenario's estimate), r the
  convergence allowance (``convergence``: the share of the prior's error the gains must still
  cover, the estimate before it has converged or after a load change), sigma_track the
  estimator's steady-state std (P tends to Pd = (tracking_fraction std0)^2 along the excited
  directions) taken k = ``sigmas`` times, Proj the estimator's projection (a physical
  payload). The estimate's age enters as above (``estimate_age_s``). Friction is in the
  adapted model's p (J^-T tau_f-hat): what stays outside it is the residual friction
  tau_f - tau_f-hat: |B - B-hat| |qdot| + max(|Tc+ - Fc-hat|, |Tc- + Fc-hat|) per joint (the
  estimator's Coulomb term is symmetric; the plant's is not).

Beyond the model: the switch lambda |x~| = V_max. With the paper's nu = min(1, .) its second-
order filter (the paper does not say where it sits; ours acts on sigma = nudot / nu^2, see
puma_osc.control.sliding) deliberately makes uhat differ from the exact -d/dt(lambda nu x~),
and that difference enters sdot exactly like an eps although the model is exact; with our
default C^1 speed profile uhat is exact, but the servo's zero-order hold still lags a braking
that starts within a few ticks, and a model error's G couples one axis's braking into the
others (its off-diagonal terms, which eq. 22's per-axis gains do not see). ``filter_allowance``
finds, on the unit mass of eq. (9) (eps = 0, the servo's zero-order hold) with G = I and with
the model error's worst G matrices (``Bounds.G_cases``), the smallest addition to alpha_0 that
keeps s inside the boundary layer through the switch; ``servo_gains`` adds it.

A worst G on which the sampled law cannot settle is left out of that search
(``sampled_radius``): near the goal the law is linear, u = -(lambda / g_0) ((1 + 1 / beta_0)
xdot + (lambda / beta_0) x~), alpha_0 does not enter it, and with the zero-order hold the goal
is an unstable equilibrium once G / g_0 is large enough (beta_0 = 18 without the rotor inertia:
the sampled loop grows 3.7 times per tick). On such a G the unit mass never settles: it wanders
and blows up at a time a rounding difference decides, so whether the run passes is no function
of alpha_0, and a bisection on it returned whichever pass-fail flip it met (which moved with the
BLAS kernel). ``servo_gains`` reports the radius of every worst G and how many were left out.
"""

from dataclasses import dataclass, field, replace
import math
from typing import Optional, Sequence

import numpy as np

from puma_osc.control import gains as G
from puma_osc.control import sliding
from puma_osc.core import estimator as E
from puma_osc.core import robot
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.goals import solve_ik
from puma_osc.core.model import ModelOptions, build_model, mass_matrix
from puma_osc.core.opspace import OperationalSpaceModel, pair_indices

# -- the task's workspace and the model error ---------------------------------------------


@dataclass(frozen=True)
class Workspace:
    """A grid of planar task points x = (X, Z, theta) around the paper's straight line.

    Attributes:
        x_range, z_range: [m] limits of X and Z (the paper's line: X = 0.671, Z 0.879 -> 0.579).
        theta: [rad] the tool's pitch (pi / 2: tool horizontal, as in the experiment).
        nx, nz: grid points along X and Z (>= 1 each).
    """

    x_range: tuple = (0.60, 0.75)
    z_range: tuple = (0.55, 0.90)
    theta: float = math.pi / 2
    nx: int = 7
    nz: int = 8

    def __post_init__(self):
        for name in ('x_range', 'z_range'):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise InvalidInputError(f'{name}: expected (low, high) with low <= high [m], '
                                        f'got {getattr(self, name)}')
        if int(self.nx) < 1 or int(self.nz) < 1:
            raise InvalidInputError(f'nx, nz: expected >= 1 grid points, got {self.nx}, '
                                    f'{self.nz}')

    def points(self) -> np.ndarray:
        """(nx nz, 3) task points, in a serpentine order (each one next to the one before)."""
        xs = np.linspace(*self.x_range, int(self.nx))
        zs = np.linspace(self.z_range[1], self.z_range[0], int(self.nz))
        out = []
        for i, z in enumerate(zs):
            row = xs if i % 2 == 0 else xs[::-1]
            out += [(x, z, self.theta) for x in row]
        return np.array(out)


@dataclass(frozen=True)
class Adaptation:
    """What an adapted model still gets wrong (module docstring, "An ADAPTED model").

    Attributes:
        convergence: r, the share of the prior's parameter error left [-] (0: converged).
        sigmas: k, the estimator's steady-state std counted this many times [-].
        estimator: the estimator's configuration (its std0 and tracking_fraction); its prior
            is replaced by the scenario's estimate.
    """

    convergence: float = 0.05
    sigmas: float = 2.0
    estimator: E.EstimatorConfig = field(default_factory=E.EstimatorConfig)

    def __post_init__(self):
        for name in ('convergence', 'sigmas'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InvalidInputError(f'{name}: expected a finite number >= 0, got {v!r}')
        if self.convergence > 1.0:
            raise InvalidInputError(f'convergence: expected a share in [0, 1], got '
                                    f'{self.convergence}')


def plant_parameters(truth: ModelOptions, friction: bool) -> np.ndarray:
    """theta (the estimator's 34 parameters) of the plant: link scales from truth.mass_scale,
    the payload a point mass, armature A or 0, [C94] friction as the symmetric estimator sees
    it (Fc = max(Tc+, |Tc-|)) or 0."""
    theta = np.zeros(E.N_PARAMETERS)
    if truth.payload_mass > 0.0:
        theta[E.PAYLOAD] = E.inertial_parameters(truth.payload_mass, truth.payload_com)
    theta[E.SCALE] = truth.mass_scale
    theta[E.ROTOR] = robot.ROTOR_INERTIA if truth.rotor_inertia else 0.0
    if friction:
        theta[E.VISCOUS] = robot.JOINT_VISCOUS
        theta[E.COULOMB] = np.maximum(robot.JOINT_COULOMB_POS, -robot.JOINT_COULOMB_NEG)
    return theta


def adapted_parameters(error: 'ModelError') -> np.ndarray:
    """theta-hat of an adapted model (module docstring)."""
    a = error.adapted
    est = E.DynamicsEstimator(replace(a.estimator, prior=error.estimate))
    theta = plant_parameters(error.truth, error.friction)
    delta = est.theta0 - theta
    sigma = a.estimator.tracking_fraction * est.std0
    direction = np.where(delta < 0.0, -1.0, 1.0)
    return est.project(theta + a.convergence * delta + a.sigmas * sigma * direction)


@dataclass(frozen=True)
class ModelError:
    """What the servo does not know: the plant's truth against the controller's estimate.

    Attributes:
        truth: the plant (sim): rotor inertia, payload (mass_scale stays 1: the truth).
        estimate: the parameter level's model (mass scale, payload estimate, rotor inertia).
        friction: the plant has [C94] joint friction (robot.JOINT_VISCOUS, JOINT_COULOMB_*).
        estimate_age_s: [s] largest age of the estimate the servo uses (parameter period
            minus servo period in lockstep: 0 at 100 Hz, 10 ms at 50 Hz, 90 ms at 10 Hz).
        v_max: [m/s] the path speed (for the staleness and the friction bound).
        omega_max: [rad/s] orientation speed limit (orientation scale V_max / omega_max).
        direction: unit vector of the path in the (X, Z) plane (the paper's: straight down).
        adapted: None (the estimate is ``estimate``, fixed) or an ``Adaptation``: the
            parameter level learns the model, ``estimate`` is its prior.
    """

    truth: ModelOptions = field(default_factory=ModelOptions)
    estimate: ModelOptions = field(default_factory=ModelOptions)
    friction: bool = False
    estimate_age_s: float = 0.0
    v_max: float = G.V_MAX
    omega_max: float = G.OMEGA_MAX
    direction: tuple = (0.0, -1.0)
    adapted: Optional[Adaptation] = None

    def __post_init__(self):
        if not (math.isfinite(self.estimate_age_s) and self.estimate_age_s >= 0.0):
            raise InvalidInputError(f'estimate_age_s: expected a finite age >= 0 [s], got '
                                    f'{self.estimate_age_s}')
        d = np.asarray(self.direction, dtype=float)
        if d.shape != (2,) or not np.isfinite(d).all() or abs(np.linalg.norm(d) - 1) > 1e-9:
            raise InvalidInputError(f'direction: expected a unit vector (dX, dZ), got '
                                    f'{self.direction}')
        for name in ('v_max', 'omega_max'):
            if not getattr(self, name) > 0:
                raise InvalidInputError(f'{name}: expected a speed > 0, got '
                                        f'{getattr(self, name)}')

    @property
    def orientation_scale(self) -> float:
        """c = V_max / omega_max [m/rad]: the length one radian counts for in sigma (26)."""
        return self.v_max / self.omega_max


# -- one point ------------------------------------------------------------------------------


@dataclass(frozen=True)
class PointErrors:
    """The model error at one task point (planar, m = 3).

    G_scaled: S G S^-1 (module docstring); eps0: Lambda^-1 p~ [m/s^2, rad/s^2];
    eps1_rows: ||(Lambda^-1 Pi~)_i,:||_2 per axis; friction: the worst-case |d_i| at the path
    speed; eq24_0, eq24_1: ||Lambda^-1|| ||p~|| and ||Lambda^-1|| ||Pi~|| (2-norms, SI).
    """

    x: np.ndarray
    q: np.ndarray
    G: np.ndarray
    G_scaled: np.ndarray
    eps0: np.ndarray
    eps1_rows: np.ndarray
    friction: np.ndarray
    eq24_0: float
    eq24_1: float


class BoundsModels:
    """The true and the estimated operational-space models of a ModelError (built once)."""

    def __init__(self, error: ModelError):
        self.error = error
        self.truth = OperationalSpaceModel(build_model(error.truth), 'planar')
        self.theta_hat = None
        if error.adapted is None:
            self.estimate = OperationalSpaceModel(build_model(error.estimate), 'planar')
        else:
            self.theta_hat = adapted_parameters(error)
            self.estimate = OperationalSpaceModel(
                E.model_from_parameters(self.theta_hat, error.estimate.gravity), 'planar')
        c = error.orientation_scale
        self.S = np.diag([1.0, 1.0, c])
        self.S_inv = np.diag([1.0, 1.0, 1.0 / c])
        # v(xdot) = T v(xdot_L): each product of eq. (6) divided by L per orientation rate in it
        self.T = np.diag([c ** -((j >= 2) + (k >= 2)) for j, k in pair_indices(3)])
        self.coulomb = np.maximum(robot.JOINT_COULOMB_POS, np.abs(robot.JOINT_COULOMB_NEG))

    def lagged_point(self, x: np.ndarray) -> np.ndarray:
        """Where the arm was estimate_age_s earlier at V_max along the path (module doc)."""
        e = self.error
        back = e.v_max * e.estimate_age_s * np.asarray(e.direction, dtype=float)
        return np.array([x[0] - back[0], x[1] - back[1], x[2]])

    def at(self, x: np.ndarray, q: np.ndarray) -> PointErrors:
        """PointErrors at task point x, joint configuration q (IK of x)."""
        e = self.error
        tru = self.truth.evaluate(q)
        q_hat = q
        if e.estimate_age_s > 0.0:
            q_hat = solve_ik(self.estimate, self.lagged_point(x), q)
        est = self.estimate.evaluate(q_hat)
        Lam = tru.Lambda
        Gm = np.linalg.solve(Lam, est.Lambda)
        eps0 = np.linalg.solve(Lam, est.p - tru.p)
        Pi_err = est.Pi - tru.Pi
        eps1 = np.linalg.solve(Lam, Pi_err) @ self.T
        lam_inv_norm = 1.0 / float(np.linalg.eigvalsh(Lam)[0])  # ||Lambda^-1||_2, SPD
        a = self.truth.active
        friction = np.zeros(3)
        if e.friction:
            # J (M + A)^-1 = Lambda^-1 J^-T (crba includes the armature A)
            Ma = mass_matrix(self.truth.model, self.truth.data, q)[np.ix_(a, a)]
            JMinv = np.linalg.solve(Ma.T, tru.J.T).T
            xdot = np.array([e.v_max * e.direction[0], e.v_max * e.direction[1], 0.0])
            qdot = np.linalg.solve(tru.J, xdot)
            if self.theta_hat is None:
                per_joint = robot.JOINT_VISCOUS[a] * np.abs(qdot) + self.coulomb[a]
            else:  # what the adapted model's p does not take (module docstring)
                th = self.theta_hat
                fc = th[E.COULOMB][a]
                per_joint = (np.abs(robot.JOINT_VISCOUS[a] - th[E.VISCOUS][a]) * np.abs(qdot)
                             + np.maximum(np.abs(robot.JOINT_COULOMB_POS[a] - fc),
                                          np.abs(-robot.JOINT_COULOMB_NEG[a] - fc)))
            friction = np.abs(JMinv) @ per_joint
        return PointErrors(
            x=np.asarray(x, float), q=np.asarray(q, float), G=Gm,
            G_scaled=self.S @ Gm @ self.S_inv, eps0=eps0,
            eps1_rows=np.linalg.norm(eps1, axis=1), friction=friction,
            eq24_0=lam_inv_norm * float(np.linalg.norm(est.p - tru.p)),
            eq24_1=lam_inv_norm * float(np.linalg.norm(Pi_err, 2)))


def grid_configurations(osm: OperationalSpaceModel, workspace: Workspace,
                        q_seed: Optional[np.ndarray] = None) -> tuple:
    """(points (N, 3), q (N, 6)): inverse kinematics of every grid point, by continuation from
    ``q_seed`` (default: the paper's start pose) along the serpentine order of the grid."""
    q = np.array(robot.Q_PAPER_START if q_seed is None else q_seed, dtype=float)
    points = workspace.points()
    qs = []
    for x in points:
        q = solve_ik(osm, x, q)
        qs.append(q.copy())
    return points, np.array(qs)


# -- the bounds -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Bounds:
    """Eqs. (24)-(26) over a grid (module docstring). Per-axis arrays are (X, Z, theta).

    sigma_min, sigma_max: of G in the scaled coordinates (26); beta_0, g_0: eq. (25);
    sigma_min_si, sigma_max_si: the same without the scaling; alpha_0_eq24, alpha_1_eq24: eq.
    (24) as printed [SI, mixed]; alpha_0_axis [m/s^2 | rad/s^2], alpha_1_axis [1/m | rad/m^2]:
    per-axis bounds of |eps_i| = alpha_0 + alpha_1 |v|; friction_axis: bound of |d_i| at the
    path speed [m/s^2 | rad/s^2] (0 without friction); coupling: largest |off-diagonal| of the
    scaled G; diag_min, diag_max: range of its diagonal; worst: the task points (X, Z) where
    sigma_min, sigma_max, alpha_0 (Z axis) are reached; n_points: grid size.
    """

    sigma_min: float
    sigma_max: float
    beta_0: float
    g_0: float
    sigma_min_si: float
    sigma_max_si: float
    alpha_0_eq24: float
    alpha_1_eq24: float
    alpha_0_axis: np.ndarray
    alpha_1_axis: np.ndarray
    friction_axis: np.ndarray
    coupling: float
    diag_min: float
    diag_max: float
    worst: dict
    n_points: int
    G_cases: tuple = ()

    def as_dict(self) -> dict:
        """JSON-ready (lists for arrays)."""
        out = {}
        for k, v in self.__dict__.items():
            out[k] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


TIE_RTOL = 1e-12
"""[-] grid values within this of the extreme (relative to it, or to 1 when it is smaller: G is
near 1, eps0 a few m/s^2) are a tie, which goes to the first point in grid order."""


def first_extreme(values, largest: bool) -> int:
    """Index of the grid point where ``values`` is largest (or smallest), ties (``TIE_RTOL``)
    to the first: on a grid where G = I everywhere every point ties up to rounding, and the
    rounding of the SVD must not pick the point."""
    v = np.asarray(values, dtype=float)
    extreme = float(v.max() if largest else v.min())
    tol = TIE_RTOL * max(1.0, abs(extreme))
    return int(np.argmax(v >= extreme - tol if largest else v <= extreme + tol))


def bounds_from_points(points: Sequence[PointErrors]) -> Bounds:
    """Eqs. (24)-(26) over the given points (module docstring for every definition)."""
    if not points:
        raise InvalidInputError('bounds: expected at least one task point')
    sv = np.array([np.linalg.svd(p.G_scaled, compute_uv=False) for p in points])
    sv_si = np.array([np.linalg.svd(p.G, compute_uv=False) for p in points])
    smin, smax = float(sv[:, -1].min()), float(sv[:, 0].max())
    if not smin > 0.0:
        raise InvalidInputError('bounds: G is singular somewhere on the grid (the estimate has '
                                'no inertia along some direction)')
    eps0 = np.array([np.abs(p.eps0) for p in points])
    eps1 = np.array([p.eps1_rows for p in points])
    fric = np.array([p.friction for p in points])
    off = [np.max(np.abs(p.G_scaled - np.diag(np.diag(p.G_scaled)))) for p in points]
    diag = np.array([np.diag(p.G_scaled) for p in points])

    def where(i):
        return [round(float(points[i].x[0]), 4), round(float(points[i].x[1]), 4)]

    i_min = first_extreme(sv[:, -1], largest=False)
    i_max = first_extreme(sv[:, 0], largest=True)
    i_off = first_extreme(off, largest=True)
    return Bounds(
        sigma_min=smin, sigma_max=smax, beta_0=math.sqrt(smax / smin),
        g_0=math.sqrt(smin * smax),
        sigma_min_si=float(sv_si[:, -1].min()), sigma_max_si=float(sv_si[:, 0].max()),
        alpha_0_eq24=float(max(p.eq24_0 for p in points)),
        alpha_1_eq24=float(max(p.eq24_1 for p in points)),
        alpha_0_axis=eps0.max(axis=0), alpha_1_axis=eps1.max(axis=0),
        friction_axis=fric.max(axis=0), coupling=float(max(off)),
        diag_min=float(diag.min()), diag_max=float(diag.max()),
        G_cases=tuple(points[i].G.tolist() for i in sorted({i_min, i_max, i_off})),
        worst={'sigma_min_at': where(i_min), 'sigma_max_at': where(i_max),
               'alpha_0_z_at': where(first_extreme(eps0[:, 1], largest=True))},
        n_points=len(points))


def compute_bounds(error: ModelError, workspace: Workspace = Workspace()) -> Bounds:
    """The bounds of eqs. (24)-(26) of ``error`` over ``workspace``'s grid."""
    models = BoundsModels(error)
    points, qs = grid_configurations(models.truth, workspace)
    return bounds_from_points([models.at(x, q) for x, q in zip(points, qs, strict=True)])


# -- the filter's share of alpha_0 ------------------------------------------------------------

UNIT_MASS_DT = 0.01
"""[s] the zero-order hold of the unit-mass runs: the servo's period at its 100 Hz."""

SETTLING_RADIUS = 1.0
"""[-] a sampled loop settles when its spectral radius is below this (``sampled_radius``)."""


@dataclass(frozen=True)
class UnitMassRun:
    """A run of the sliding law on the exact unit mass: largest excursion after the entry of
    max_i (|s_i| - phi_i) / phi_i (<= 0: inside), entry time [s], final error [m]."""

    excursion: float
    entry_s: Optional[float]
    final_error_m: float


def unit_mass_run(gains: G.SlidingGains, start_error=(0.0, 0.30, 0.0), dt: float = UNIT_MASS_DT,
                  duration_s: float = 2.0, plant_gain=None) -> UnitMassRun:
    """The sliding law (puma_osc.control.sliding) on the plant its gains are designed for,
    xddot = g_0 u (G = g_0 I, eps = d = 0), or xddot = plant_gain u for a 3x3 ``plant_gain``
    (a G = Lambda^-1 Lambda-hat of the model error, off-diagonal coupling included), with the
    servo's zero-order hold over dt (the double integrator integrated exactly over each hold),
    from rest at x~ = start_error (default: the paper's 0.30 m straight down). A run that
    diverges has excursion inf."""
    Gm = None if plant_gain is None else np.asarray(plant_gain, dtype=float)
    layout = G.axis_layout(3, (0, 1), (2,))
    state = sliding.SlidingState()
    x_t = np.array(start_error, dtype=float)
    v = np.zeros(3)
    entered, t_entry, worst = False, None, -math.inf
    for k in range(int(round(duration_s / dt))):
        if not (np.isfinite(x_t).all() and np.isfinite(v).all()) or np.abs(v).max() > 1e3:
            return UnitMassRun(math.inf, t_entry, math.inf)
        out = sliding.sliding_step(gains, state, x_t, v, dt, layout)
        rel = np.max((np.abs(out.s) - out.phi) / np.maximum(out.phi, 1e-12))
        if not entered and rel <= 0.0:
            entered, t_entry = True, k * dt
        if entered:
            worst = max(worst, float(rel))
        acc = gains.g_0 * out.u if Gm is None else Gm @ out.u
        x_t = x_t + v * dt + 0.5 * acc * dt * dt
        v = v + acc * dt
    return UnitMassRun(worst if entered else math.inf, t_entry,
                       float(np.linalg.norm(x_t[:2])))


def sampled_radius(gains: G.SlidingGains, plant_gain=None, dt: float = UNIT_MASS_DT) -> float:
    """Spectral radius [-] of the sliding law's linearization at the goal on the unit mass
    xddot = G u (G = ``plant_gain``, default g_0 I) under ``unit_mass_run``'s zero-order hold of
    dt [s]: below ``SETTLING_RADIUS`` the goal is a stable equilibrium of the sampled loop; at
    or above it no run on G settles, whatever alpha_0.

    Near the goal, inside the layer: nu = 1 and nudot = 0 (15; a switch filter's own state
    decays apart), s = xdot + lambda x~ (17), uhat = -lambda xdot (19), kbar = (lambda /
    beta_0) phi (29; its alpha_1 term is of second order in the rates), u_r = -kbar s / phi =
    -(lambda / beta_0) s (27), u_L = 0 (34), so u = -(lambda / g_0) ((1 + 1 / beta_0) xdot +
    (lambda / beta_0) x~) (35): alpha_0 and eta set phi, not kbar / phi, and do not enter.
    Held over dt, x' = x + dt xdot + dt^2 / 2 G u, xdot' = xdot + dt G u.

    Raises:
        InvalidInputError: sgn switching (eq. 20 has no linearization), or a plant gain that
            is not a finite m x m matrix.
    """
    if gains.switching != 'boundary_layer':
        raise InvalidInputError(f'sampled_radius: expected boundary_layer switching (eq. 27), '
                                f'got {gains.switching!r}')
    m = 3 if gains.m is None else gains.m
    H = np.eye(m) if plant_gain is None else np.asarray(plant_gain, dtype=float) / gains.g_0
    if H.shape != (m, m) or not np.isfinite(H).all():
        raise InvalidInputError(f'plant_gain: expected a finite {m} x {m} matrix, got shape '
                                f'{H.shape}')
    lam = np.broadcast_to(np.asarray(gains.lam, dtype=float), (m,))
    b0 = float(gains.beta_0)
    HKv = H * (lam * (1.0 + 1.0 / b0))  # G / g_0 times the gain on xdot (columns)
    HKx = H * (lam * lam / b0)  # G / g_0 times the gain on x~
    eye = np.eye(m)
    A = np.block([[eye - 0.5 * dt * dt * HKx, dt * eye - 0.5 * dt * dt * HKv],
                  [-dt * HKx, eye - dt * HKv]])
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def settling_plants(gains: G.SlidingGains, plant_gains=(), dt: float = UNIT_MASS_DT) -> list:
    """The plant gains on which the sampled law settles (``sampled_radius`` below
    ``SETTLING_RADIUS``), in their order."""
    return [p for p in plant_gains if sampled_radius(gains, p, dt) < SETTLING_RADIUS]


def filter_allowance(gains: G.SlidingGains, safety: float = 1.2, hi: float = 20.0,
                     tol: float = 1e-3, plant_gains=()) -> float:
    """The share of alpha_0 [m/s^2] the discrete-time switch needs beyond the model's eps
    (module docstring): ``safety`` times the smallest a >= 0 such that the sliding law with
    alpha_0 + a on the position axes (orientation: + a omega_max / V_max, the conversion of
    puma_osc.control.gains) keeps every |s_i| <= phi_i after the entry on the unit mass
    (``unit_mass_run``) with G = g_0 I and with each G of ``plant_gains`` (the model error's
    worst G matrices: their off-diagonal terms couple the braking of one axis into the others,
    which eq. 22's per-axis gains do not see) on which the sampled law settles
    (``settling_plants``; on the others the run's outcome is no function of a, module
    docstring). Bisection on [0, hi]; 0 when alpha_0 alone does it."""
    if not safety >= 1.0:
        raise InvalidInputError(f'safety: expected a factor >= 1, got {safety}')
    rot = gains.omega_max / gains.v_max
    pos = np.array([1.0, 1.0, rot])

    plants = [None, *settling_plants(gains, plant_gains)]

    def ok(a):
        g = replace(gains, alpha_0=np.asarray(gains.alpha_0) + a * pos)
        return all(unit_mass_run(g, plant_gain=p).excursion <= 0.0 for p in plants)

    if ok(0.0):
        return 0.0
    if not ok(hi):
        raise InvalidInputError(f'filter_allowance: even alpha_0 + {hi:g} m/s^2 does not keep s '
                                'inside the boundary layer on the unit mass')
    lo = 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return safety * hi


# -- gains ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DerivedGains:
    """The sliding gains the bounds ask for, in the servo's parameter names, and their parts.

    alpha_0 per block = model (eps0 bound) + friction (d bound) + filter (``filter_allowance``);
    alpha_1 per block = the eps1 bound; beta_0, g_0 from eq. (25). ``parts`` also holds the
    ``sampled_radius`` of each worst G (``G_cases_radius``) and how many of them the filter's
    share left out (``G_cases_left_out``: those on which the sampled law cannot settle).
    """

    params: dict
    parts: dict


def servo_gains(bounds: Bounds, v_max: float = G.V_MAX, omega_max: float = G.OMEGA_MAX,
                safety: float = 1.2, eta_position: float = G.ETA) -> DerivedGains:
    """The servo parameters (alpha_0_*, alpha_1_*, beta_0, g_0) for ``bounds`` (see
    DerivedGains); eta, lambda, k_L, alpha_L, omega_c stay at the servo's values."""
    rot = omega_max / v_max
    a0_model = (float(bounds.alpha_0_axis[:2].max()), float(bounds.alpha_0_axis[2]))
    a0_fric = (float(bounds.friction_axis[:2].max()), float(bounds.friction_axis[2]))
    a1 = (float(bounds.alpha_1_axis[:2].max()), float(bounds.alpha_1_axis[2]))
    # The filter's share on its own (alpha_0 = 0 on the unit mass): it adds to the model's,
    # since at the switch both act at once.
    base = G.SlidingGains.from_table1(
        3, (0, 1), (2,), beta_0=bounds.beta_0, g_0=bounds.g_0, alpha_0=np.zeros(3),
        alpha_1=np.array([a1[0]] * 2 + [a1[1]]),
        eta=np.array([eta_position] * 2 + [eta_position * rot]), omega_max=omega_max,
        v_max=v_max)
    a_f = filter_allowance(base, safety=safety, plant_gains=bounds.G_cases)
    radii = [sampled_radius(base, p) for p in bounds.G_cases]
    params = {
        'alpha_0_position': a0_model[0] + a0_fric[0] + a_f,
        'alpha_0_orientation': a0_model[1] + a0_fric[1] + a_f * rot,
        'alpha_1_position': a1[0],
        'alpha_1_orientation': a1[1],
        'beta_0': float(bounds.beta_0),
        'g_0': float(bounds.g_0),
    }
    parts = {'alpha_0_model': list(a0_model), 'alpha_0_friction': list(a0_fric),
             'alpha_0_filter': [a_f, a_f * rot], 'filter_safety': safety,
             'G_cases_radius': radii,
             'G_cases_left_out': sum(r >= SETTLING_RADIUS for r in radii)}
    return DerivedGains({k: float(v) for k, v in params.items()}, parts)

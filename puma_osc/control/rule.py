"""The servo rule: one tick of the servo level on arrays (no ROS). The node, the closed-loop
test and the benchmark all call ``ServoRule.update``, so the equations below exist once.

Each tick: the joint state -> x, xdot, J and cond(J) (the servo's own kinematics) -> the checks
that make it hold -> the law chosen by ``controller`` on x~ = x - x_goal (16) ->
F = Lambda-hat u + Pi-hat v(xdot) + p-hat (8) with the parameter level's newest evaluation
(``operational_force``, the package's one copy of eq. 8) ->
Gamma = J^T F (7), clipped to the peak torques.

It holds (no torque: the simulator's watchdog then brakes the arm) when:
    * J is singular or cond(J) >= cond_hold            Status.HOLD_SINGULAR
    * the dynamics are older than dynamics_timeout     Status.HOLD_NO_DATA
    * there are no dynamics yet                        Status.WAITING
    * the law gives a non-finite torque, or fails      Status.HOLD_SINGULAR
    * the tool or a joint is faster than its limit     Status.HOLD_OVERSPEED
    * the loop delay exceeds what the law tolerates    Status.HOLD_DELAY
      at its smallest bandwidth
and resumes with the law's memory reset when the condition clears. Between cond_slow and
cond_hold every law's speed is scaled down linearly to 0 (``speed_scale``): the sliding law and
velocity PD scale V_max and omega_max, PD of eq. (13) scales k_p (its desired velocity
-(k_p / k_v) x~); none of them ever raises there.

Delay (``puma_osc.control.delay``): each tick is given the age of its joint state (the clock
at the tick minus the stamp; the node also reports the age at each publication). While the
largest age of the window, plus half a period (the torque's hold), is within what the law
tolerates (over ``delay_margin``) nothing
changes; above it the law runs with its bandwidth scaled down by kappa (``delay_scale`` in the
record), and beyond ``delay_min_scale`` it holds.

Time: the law's memory (phi of eq. 28 and the filter) advances by the nominal period at each
tick. When two consecutive tracking ticks are not one period apart (real time: ticks missed in
a stall, stamps that jitter), the next tick first stretches or shrinks that advance to the real
interval between the stamps (``sliding.sliding_catch_up``), at most ``MAX_GAP_PERIODS`` periods:
the time that passed is integrated, not lost. In lockstep the interval is always one period,
so nothing changes there.

Memory: the law's state (phi, the filter), the status, the pose held before the first goal, the
stamp of the last tracking tick.

Obstacles (``puma_osc.control.obstacles``): with ``RuleConfig.avoidance`` set and obstacles in
force (``set_obstacles``), each tracking tick also evaluates the potential field on the arm's
capsules: its speed scale joins the singularity band's (the smaller wins), its escape
acceleration joins u in eq. (8) and its torques Gamma_O join J^T F before the clip. With no
obstacle in force none of it runs: the tick computes exactly what it computed before.
"""

from dataclasses import dataclass, field
import math
from typing import NamedTuple

import numpy as np

from puma_osc.control import delay as delay_guard
from puma_osc.control import gains as G
from puma_osc.control import integral as integral_term
from puma_osc.control import obstacles as avoidance
from puma_osc.control import pd as pd_laws
from puma_osc.control import sliding
from puma_osc.control.overspeed import OverspeedMonitor, SpeedLimits
from puma_osc.core import robot
from puma_osc.core.errors import InvalidInputError, SingularConfigurationError
from puma_osc.core.opspace import Dynamics, OperationalSpaceModel, velocity_products
from puma_osc.core.status import Status

MAX_GAP_PERIODS = 5
"""The longest interval between two tracking ticks that the law integrates, in periods (50 ms at
100 Hz, the watchdog's time-out): beyond it the arm was braked, and the extra time is not
integrated."""


class LawSignals(NamedTuple):
    """The law's signals of one tick, (m,) each (units: puma_osc.control.sliding). PD laws
    report nu (1 for eq. 13), s (velocity PD) and u; their other signals are 0.

    nu_dot is the derivative of the nu that s uses (analytic, from x~ and xdot: its integral
    over time is the change of nu); nu_dot_used is the nudot that uhat (19) used: the same with
    ``filter_on: none``, the filtered value with the other placements.
    """

    nu: np.ndarray
    nu_dot: np.ndarray
    nu_dot_used: np.ndarray
    s: np.ndarray
    phi: np.ndarray
    k: np.ndarray
    k_d: np.ndarray
    u_hat: np.ndarray
    u_r: np.ndarray
    u_L: np.ndarray
    u: np.ndarray

    @classmethod
    def zeros(cls, m: int) -> 'LawSignals':
        z = np.zeros(m)
        return cls(*([z] * len(cls._fields)))


class ServoOutput(NamedTuple):
    """What one tick decided.

    tau: the torques to publish (6,) [N m], clipped; None when holding (publish none).
    status, reason: Status and why (empty when tracking).
    x, xdot, x_goal, x_tilde, F: (m,) (NaN where unknown, e.g. no kinematics); F [N | N m].
    tau_record: the torques for the record (zeros when holding) (6,) [N m].
    signals: LawSignals (zeros when holding).
    dynamics_age_s: stamp of the joint state minus that of the dynamics used [s] (NaN: none).
    cond: cond(J) [-] (NaN: unknown); saturated: number of clipped joints [-].
    event: (level, text) to log once when the status changed, else None.
    (Immutable records, NamedTuples: a frozen dataclass costs ~1 us per field to build.)
    """

    stamp_ns: int
    status: Status
    reason: str
    tau: 'np.ndarray | None'
    x: np.ndarray
    xdot: np.ndarray
    x_goal: np.ndarray
    x_tilde: np.ndarray
    signals: LawSignals
    F: np.ndarray
    tau_record: np.ndarray
    dynamics_age_s: float
    cond: float
    saturated: int
    event: 'tuple | None' = None
    obstacle: 'avoidance.AvoidanceOutput | None' = None  # None: no obstacle term this tick
    delay_s: float = 0.0  # the largest joint-state age of the delay window [s]
    delay_scale: float = 1.0  # kappa, the law's bandwidth scale for that delay [-]


@dataclass(frozen=True)
class RuleConfig:
    """What the rule needs of the servo's configuration (see ServoConfig for units)."""

    controller: str
    gains: object
    dt: float  # the nominal servo period 1 / rate_hz [s]
    period_ns: int  # the same in whole nanoseconds
    dynamics_timeout_ns: int
    cond_slow: float
    cond_hold: float
    tau_max: np.ndarray = field(default_factory=lambda: robot.TAU_MAX)
    avoidance: 'avoidance.AvoidanceGains | None' = None  # None: obstacles are ignored
    integral: 'integral_term.IntegralGains | None' = None  # None: no integral of s
    delay: 'delay_guard.DelayLimits | None' = None  # None: the delay is not guarded
    speed: 'SpeedLimits | None' = None  # None: no over-speed monitor

    def __post_init__(self):
        if self.controller not in ('sliding', 'sliding_sgn', 'pd', 'velocity_pd'):
            raise InvalidInputError(f'controller: unknown law {self.controller!r}')
        if not self.cond_hold > self.cond_slow >= 1.0:
            raise InvalidInputError(f'expected cond_hold > cond_slow >= 1, got '
                                    f'{self.cond_hold:g}, {self.cond_slow:g}')


def operational_force(dynamics: Dynamics, u: np.ndarray, xdot: np.ndarray) -> np.ndarray:
    """F = Lambda-hat u + Pi-hat v(xdot) + p-hat (8) [N | N m]: the force that makes the
    modelled end-effector the unit mass xddot = u of eq. (9), with the parameter level's
    evaluation ``dynamics`` and the rates xdot (m,) [m/s | rad/s]; u (m,) [m/s^2 | rad/s^2]."""
    return dynamics.Lambda @ u + dynamics.Pi @ velocity_products(xdot) + dynamics.p


class ServoRule:
    """The servo tick on arrays (see the module docstring)."""

    def __init__(self, osm: OperationalSpaceModel, config: RuleConfig):
        self.osm = osm
        self.layout = G.axis_layout(osm.m, osm.position_axes, osm.orientation_axes)
        self.status = None
        self.hold_x = None  # the pose held before the first goal (the first tick's x)
        self.last_tick_ns = None  # stamp of the last tick the law ran on
        self._zeros = LawSignals.zeros(osm.m)
        self._nan_m = np.full(osm.m, np.nan)
        self.field = None  # the ObstacleField (config.avoidance)
        self.obstacles = None  # ObstacleArrays in force, None when there is none
        self.avoid_state = avoidance.AvoidanceState()
        self.integral = integral_term.IntegralState()  # int s dt (config.integral)
        self.delay = None  # the DelayGuard (config.delay)
        self.overspeed = None  # the OverspeedMonitor (config.speed)
        self._scaled = {}  # kappa -> the gains at that bandwidth
        self.configure(config)

    def configure(self, config: RuleConfig):
        """Take new gains or thresholds (a live parameter change); the law's memory stays."""
        self.config = config
        self.dt = config.dt
        self.sliding = config.controller.startswith('sliding')
        if not self.sliding:
            self.state = None
        elif getattr(self, 'state', None) is None:
            self.state = sliding.SlidingState()
        self._scaled = {1.0: config.gains}
        if config.delay is None:
            self.delay = None
        else:
            kv, kp = delay_guard.law_stiffness(config.controller, config.gains)
            tolerated = delay_guard.tolerated_delay(kv, kp)
            hold = 0.5 * config.dt  # the torque is held for a period: half of it, on average
            if self.delay is None:
                self.delay = delay_guard.DelayGuard(config.delay, tolerated, hold)
            else:
                self.delay.configure(config.delay, tolerated, hold)
        if config.speed is None:
            self.overspeed = None
        elif self.overspeed is None:
            self.overspeed = OverspeedMonitor(config.speed)
        else:
            self.overspeed.limits = config.speed
        if config.avoidance is None:
            self.field = None
        elif self.field is None:
            self.field = avoidance.ObstacleField(self.osm, config.avoidance)
        else:
            self.field.configure(config.avoidance)

    def set_obstacles(self, obstacles):
        """The obstacles in force (a list of ``obstacle_set.Obstacle``; empty: none)."""
        obstacles = list(obstacles)
        self.obstacles = avoidance.ObstacleArrays(obstacles) if obstacles else None

    def reset(self):
        """Forget the law's memory (a new goal, or resuming after a hold) and the avoidance's
        (its stall state belongs to a goal: ``reset_law`` on resuming keeps it)."""
        self.avoid_state.reset()
        self.reset_law()

    def reset_law(self):
        """Forget the law's memory only (resuming after a hold)."""
        self.last_tick_ns = None
        if self.sliding:
            self.state = sliding.SlidingState()
        self.integral = integral_term.IntegralState()

    # -- the law ----------------------------------------------------------------------

    def gains_at(self, kappa: float):
        """The gains of the law at the bandwidth scale ``kappa`` (1: the configured ones)."""
        g = self._scaled.get(kappa)
        if g is None:
            g = self._scaled[kappa] = delay_guard.scaled_gains(self.config.controller,
                                                               self.config.gains, kappa)
        return g

    def law(self, x_tilde: np.ndarray, xdot: np.ndarray, speed_scale: float,
            kappa: float = 1.0) -> LawSignals:
        """The chosen law's signals for x~, xdot [m | rad, m/s | rad/s], the speed scale
        in [0, 1] of the singularity band and the bandwidth scale ``kappa`` of the delay."""
        c = self.config
        gains = self.gains_at(kappa)
        if self.sliding:
            o = sliding.sliding_step(gains, self.state, x_tilde, xdot, self.dt, self.layout,
                                     speed_scale=speed_scale)
            u = o.u
            if c.integral is not None:  # u_I = -k_I int s dt (puma_osc.control.integral)
                u = u + integral_term.integral_step(c.integral, self.integral, o.s, o.phi,
                                                    self.dt)
            return LawSignals(o.nu, o.nu_dot_raw, o.nu_dot, o.s, o.phi, o.k, o.k_d, o.u_hat,
                              o.u_r, o.u_L, u)
        z = self._zeros.u
        if c.controller == 'pd':
            o = pd_laws.pd_law(gains, x_tilde, xdot, speed_scale=speed_scale)
            return LawSignals(np.ones_like(x_tilde), z, z, z, z, z, z, z, z, z, o.u)
        o = pd_laws.velocity_pd_law(gains, x_tilde, xdot, self.layout,
                                    speed_scale=speed_scale)
        return LawSignals(o.nu, z, z, o.s, z, z, z, z, z, z, o.u)

    # -- one tick -----------------------------------------------------------------------

    def update(self, q, qdot, stamp_ns: int, dynamics: 'Dynamics | None',
               goal: 'np.ndarray | None', age_ns: int = 0) -> ServoOutput:
        """One tick at the joint state (q [rad], qdot [rad/s], stamp [ns]) with the newest
        dynamics (or None) towards ``goal`` (x_goal (m,), or None: hold the first tick's pose);
        ``age_ns``: the joint state's age at this tick (the clock minus its stamp) [ns].

        Raises:
            InvalidInputError: q or qdot not 6 finite values, or (planar) held joints off 0.
        """
        c = self.config
        try:
            kin = self.osm.kinematics(q, qdot)
        except SingularConfigurationError as e:
            return self._hold(Status.HOLD_SINGULAR, str(e), stamp_ns, None, goal)
        if goal is None:
            if self.hold_x is None:
                self.hold_x = kin.x.copy()
            goal = self.hold_x
        if self.overspeed is not None:
            tool_speed = float(np.linalg.norm(kin.xdot[self.layout.position_axes]))
            why = self.overspeed.check(tool_speed, qdot)
            if why is not None:
                return self._hold(Status.HOLD_OVERSPEED, why, stamp_ns, kin, goal)
        if dynamics is None:
            return self._hold(Status.WAITING, 'no dynamics received yet', stamp_ns, kin, goal)
        age = (stamp_ns - dynamics.stamp_ns) * 1e-9
        # In whole nanoseconds: 60 ms = 3 periods is not older than a 60 ms timeout.
        if abs(stamp_ns - dynamics.stamp_ns) > c.dynamics_timeout_ns:
            return self._hold(Status.HOLD_NO_DATA, f'dynamics are {age * 1e3:.0f} ms old '
                              f'(timeout {c.dynamics_timeout_ns * 1e-6:g} ms)', stamp_ns, kin,
                              goal, age)
        kappa, delay = (1.0, 0.0) if self.delay is None else self.delay.scale(stamp_ns, age_ns)
        if kappa == 0.0:
            g = self.delay
            return self._hold(Status.HOLD_DELAY, f'the loop delay is {delay * 1e3:.1f} ms; the '
                              f'law tolerates {g.tolerated_s * 1e3:.1f} ms and runs down to '
                              f'{g.limits.min_scale:g} of its bandwidth, for at most '
                              f'{g.allowed_s / g.limits.min_scale * 1e3:.1f} ms', stamp_ns,
                              kin, goal, age, delay)
        cond = kin.condition_number
        if cond >= c.cond_hold:
            return self._hold(Status.HOLD_SINGULAR, f'cond(J) = {cond:.3g} >= cond_hold',
                              stamp_ns, kin, goal, age, delay)
        scale = min(1.0, (c.cond_hold - cond) / (c.cond_hold - c.cond_slow))
        x_tilde = self.osm.task_error(kin.x, goal)
        event = None
        if self.status != Status.TRACKING:
            if self.status is not None:
                event = ('info', 'fresh data: resuming control')
            self.reset_law()
            self.status = Status.TRACKING
        try:
            if self.sliding and self.last_tick_ns is not None:
                gap = stamp_ns - self.last_tick_ns
                if gap != c.period_ns and gap > 0:
                    gap = min(gap, MAX_GAP_PERIODS * c.period_ns)
                    sliding.sliding_catch_up(c.gains, self.state, (gap - c.period_ns) * 1e-9)
            self.last_tick_ns = stamp_ns
            obstacle = None
            if self.obstacles is not None and self.field is not None:
                obstacle = self.field.evaluate(
                    np.asarray(q, dtype=float), kin.J, x_tilde, kin.xdot, dynamics.Lambda,
                    lambda: avoidance.desired_velocity_blocks(c.controller, c.gains,
                                                              self.layout, x_tilde),
                    self.obstacles, self.avoid_state, stamp_ns, qdot)
                scale = min(scale, obstacle.scale)
            sig = self.law(x_tilde, kin.xdot, scale, kappa)
            u = sig.u if obstacle is None else sig.u + obstacle.u_escape
            F = operational_force(dynamics, u, kin.xdot)  # (8)
            tau = self.osm.joint_torques(kin.J, F)  # Gamma = J^T F (7)
            if obstacle is not None:
                tau = tau + obstacle.tau  # Gamma_O = sum_p J_p^T F_p ([K86] eq. 20)
        except Exception as e:  # noqa: BLE001 - a law that fails must not kill the servo: hold
            return self._hold(Status.HOLD_SINGULAR, f'the law failed: {type(e).__name__}: {e}',
                              stamp_ns, kin, goal, age)
        if not math.isfinite(float(tau.dot(tau))):
            return self._hold(Status.HOLD_SINGULAR, 'the law gave a non-finite torque',
                              stamp_ns, kin, goal, age)
        clipped = np.clip(tau, -c.tau_max, c.tau_max)
        saturated = int(np.count_nonzero(clipped != tau))
        return ServoOutput(stamp_ns, Status.TRACKING, '', clipped, kin.x, kin.xdot, goal,
                           x_tilde, sig, F, clipped, age, cond, saturated, event, obstacle,
                           delay, kappa)

    def hold_without_state(self, status: Status, reason: str, stamp_ns: int,
                           goal=None) -> ServoOutput:
        """A hold with no usable joint state (e.g. the joint states stopped); ``goal`` None
        means the pose held before the first goal."""
        return self._hold(status, reason, stamp_ns, None,
                          goal if goal is not None else self.hold_x)

    def _hold(self, status: Status, reason: str, stamp_ns: int, kin, goal,
              age: float = float('nan'), delay: float = 0.0) -> ServoOutput:
        event = None
        if status != self.status:
            event = ('warning', f'holding ({status.label}): {reason}')
            self.status = status
        m = self.osm.m
        nan = self._nan_m
        x = kin.x if kin is not None else nan
        xdot = kin.xdot if kin is not None else nan
        known = kin is not None and goal is not None
        x_tilde = self.osm.task_error(x, goal) if known else nan
        x_goal = goal if goal is not None else nan
        cond = kin.condition_number if kin is not None else float('nan')
        return ServoOutput(stamp_ns, status, reason, None, x, xdot, x_goal, x_tilde,
                           self._zeros, np.zeros(m), np.zeros(6), age, cond, 0, event,
                           None, delay, 0.0)

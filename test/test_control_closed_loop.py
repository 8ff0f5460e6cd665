"""Closed loop without ROS: the sliding law (and PD) on the Pinocchio model of the PUMA 560.

The paper's planar experiment (section 4): joints 2, 3, 5 move, joints 1, 4, 6 are held; the
operational-space model (Lambda, Pi, p) is evaluated at 50 Hz, the servo runs at 100 Hz with a
zero-order hold on the torques, the plant is integrated at 1 kHz (semi-implicit Euler on the
reduced dynamics M_aa qddot_a = tau_a - h_a). The servo is the production ``ServoRule``:
F = Lambda u + Pi v(xdot) + p (8), Gamma = J^T F (7), clipped to TAU_MAX. The task: 0.30 m
straight up in Z from Q_PAPER_START at constant X and theta, at V_max = 0.381 m/s.

PD of eq. (13) with "comparable" gains: the same lambda = k_p / k_v = 35 /s as the sliding law
(eq. 15 reads eq. 13 as a velocity servo towards lambda (x_d - x)) and k_v = lambda, the
bandwidth of the sliding law, so k_p = lambda^2 = 1225 /s^2.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from puma_osc.control import PDGains, SlidingGains
from puma_osc.control.rule import RuleConfig, ServoRule
from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.core.opspace import Dynamics, OperationalSpaceModel
from puma_osc.core.status import Status

pytestmark = pytest.mark.closed_loop

PLANT_DT = 1e-3  # [s]
SERVO_EVERY = 10  # plant steps per servo tick (100 Hz)
DYNAMICS_EVERY = 20  # plant steps per parameter evaluation (50 Hz)
DURATION = 2.0  # [s]
RISE = 0.30  # [m], straight up in Z
LAM = 35.0  # [1/s]


@dataclass
class Run:
    """Servo-tick samples of one simulated motion."""

    t: np.ndarray  # (n,) [s]
    x: np.ndarray  # (n, 3) [m, m, rad]
    xdot: np.ndarray  # (n, 3)
    x_start: np.ndarray
    x_goal: np.ndarray
    saturated: np.ndarray  # (n,) joints clipped by the rule [-]
    tau: np.ndarray  # (n, 6) applied (clipped) [N m]
    outputs: list  # LawSignals of each tick


def simulate(law: str, gains=None, servo_every: int = SERVO_EVERY, state_delay: int = 0,
             delay=None) -> Run:
    """Run the planar experiment with ``law`` = 'sliding' or 'pd' for DURATION seconds, the
    servo being the production ServoRule (the node's tick without ROS) at one tick per
    ``servo_every`` plant steps, acting on the joint state of ``state_delay`` plant steps
    before (its age given to the rule) with the delay guard ``delay`` (DelayLimits or None)."""
    model = build_model()  # rotor inertia on
    data = model.createData()
    osm = OperationalSpaceModel(model, 'planar')
    active, pos, ori = osm.active, osm.position_axes, osm.orientation_axes
    ix = np.ix_(active, active)
    q, qdot = robot.Q_PAPER_START.copy(), np.zeros(6)
    x_start = osm.kinematics(q, qdot).x.copy()
    x_goal = x_start + np.array([0.0, RISE, 0.0])
    if law == 'sliding':
        gains = gains or SlidingGains.from_table1(3, pos, ori)
    else:
        gains = gains or PDGains(kp=LAM**2, kv=LAM)
    dt_servo = servo_every * PLANT_DT
    rule = ServoRule(osm, RuleConfig(controller=law, gains=gains, dt=dt_servo,
                                     period_ns=servo_every * 1_000_000,
                                     dynamics_timeout_ns=60_000_000, cond_slow=60.0,
                                     cond_hold=150.0, delay=delay))
    past = [(q.copy(), qdot.copy())] * (state_delay + 1)  # the joint states, oldest first
    zero = np.zeros(6)
    tau = np.zeros(6)
    log = dict(t=[], x=[], xdot=[], saturated=[], tau=[], outputs=[])
    for i in range(int(round(DURATION / PLANT_DT)) + 1):
        stamp_ns = i * 1_000_000
        past = past[1:] + [(q.copy(), qdot.copy())]
        if i % servo_every == 0:
            q_seen, qdot_seen = past[0]
            seen_ns = max(i - state_delay, 0) * 1_000_000
            if i % DYNAMICS_EVERY == 0:
                d = osm.evaluate(q_seen)
                dyn = Dynamics(seen_ns, q_seen.copy(), d.x, d.Lambda, d.Pi, d.p,
                               d.condition_number)
            out = rule.update(q_seen, qdot_seen, seen_ns, dyn, x_goal, stamp_ns - seen_ns)
            assert out.status == Status.TRACKING, out.reason
            tau = out.tau
            for key, value in (('t', i * PLANT_DT), ('x', out.x), ('xdot', out.xdot),
                               ('saturated', out.saturated), ('tau', tau),
                               ('outputs', out.signals)):
                log[key].append(value)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.rnea(model, data, q, qdot, zero)
        qdot[active] += PLANT_DT * np.linalg.solve(M[ix], tau[active] - h[active])
        q[active] += PLANT_DT * qdot[active]
    arrays = {k: np.array(v) for k, v in log.items() if k != 'outputs'}
    return Run(x_start=x_start, x_goal=x_goal, outputs=log['outputs'], **arrays)


def path_deviation(run: Run) -> float:
    """Largest distance of the task point from the vertical line through start and goal [m]."""
    return float(np.abs(run.x[:, 0] - run.x_start[0]).max())


@pytest.fixture(scope='module')
def sliding_run():
    return simulate('sliding')


@pytest.fixture(scope='module')
def pd_run():
    return simulate('pd')


def _cruise_speed(run: Run) -> float:
    nu = np.array([o.nu[1] for o in run.outputs])
    speed = np.hypot(run.xdot[:, 0], run.xdot[:, 1])
    return float(np.median(speed[nu < 1.0]))


def test_sliding_path_is_straight(sliding_run):
    """The sliding law keeps the task point within 1 mm of the straight line (and theta)."""
    assert path_deviation(sliding_run) < 1e-3
    assert np.abs(sliding_run.x[:, 2] - sliding_run.x_start[2]).max() < 1e-3


def test_sliding_cruises_at_v_max(sliding_run):
    """The median speed while nu < 1 is within 3 % of V_max."""
    assert _cruise_speed(sliding_run) == pytest.approx(0.381, rel=0.03)


def test_sliding_reaches_the_goal(sliding_run):
    """After 2 s the error is below 0.5 mm (and 0.5 mrad); Z overshoots by less than 1 mm."""
    assert sliding_run.t[-1] == pytest.approx(DURATION)
    assert np.abs(sliding_run.x[-1] - sliding_run.x_goal).max() < 5e-4
    assert (sliding_run.x[:, 1] - sliding_run.x_goal[1]).max() < 1e-3


def test_sliding_starts_outside_the_layer_and_enters_within_0_1_s(sliding_run):
    """|s_Z| > phi_Z at the first tick; |s_Z| <= phi_Z within 0.1 s and from then on."""
    s = np.array([o.s[1] for o in sliding_run.outputs])
    phi = np.array([o.phi[1] for o in sliding_run.outputs])
    assert abs(s[0]) > phi[0]
    inside = np.abs(s) <= phi
    first = int(np.argmax(inside))
    assert inside[first] and sliding_run.t[first] <= 0.1
    assert inside[first:].all()


def test_sliding_stays_within_the_torque_limits(sliding_run):
    """The rule never clips a torque of the sliding law (the commands stay below TAU_MAX)."""
    assert not sliding_run.saturated.any()
    assert np.all(np.abs(sliding_run.tau) < robot.TAU_MAX)


def test_pd_deviates_ten_times_more(sliding_run, pd_run):
    """PD of eq. (13) saturates the torques, bows the path 10x more than the sliding law and
    overshoots the goal by more than 1 cm."""
    assert pd_run.saturated.any()
    assert path_deviation(pd_run) > 10.0 * max(path_deviation(sliding_run), 1e-4)
    assert (pd_run.x[:, 1] - pd_run.x_goal[1]).max() > 0.01


def test_filtering_nu_dot_itself_slows_the_cruise():
    """With the filter on nudot (not on sigma = nudot / nu^2) the cruise is > 2 % below V_max
    (the filter lags the 1 / |x~|^2 growth of nudot; with sigma it cruises at V_max)."""
    run = simulate('sliding', SlidingGains.from_table1(3, [0, 1], [2], filter_on='nu_dot'))
    assert _cruise_speed(run) < 0.98 * 0.381


# -- the velocity-saturation switch ---------------------------------------------------------------

def _switch_figures(run: Run) -> dict:
    from puma_osc.analysis.metrics import layer_ratio_after_reaching
    s = np.array([o.s for o in run.outputs])
    phi = np.array([o.phi for o in run.outputs])
    u_hat = np.array([o.u_hat for o in run.outputs])
    u = np.array([o.u for o in run.outputs])
    return dict(margin=layer_ratio_after_reaching(s, phi), cruise=_cruise_speed(run) / 0.381,
                overshoot=float((run.x[:, 1] - run.x_goal[1]).max()),
                peak_u_hat=float(np.abs(u_hat[:, 1]).max()),
                max_step_u=float(np.abs(np.diff(u[:, 1])).max()))


@pytest.fixture(scope='module')
def paper_switch_run():
    """The paper's saturation nu = min(1, V / (lambda |x~|)) with the switch filter on sigma."""
    return simulate('sliding', SlidingGains.from_table1(3, [0, 1], [2], switch_band=0.0,
                                                        filter_on='sigma'))


def test_the_c1_profile_keeps_s_inside_the_layer_through_the_switch(sliding_run,
                                                                    paper_switch_run):
    """With the default C^1 speed profile (no filter) max |s|/phi after the reaching transient
    stays <= 0.8 (the paper's filtered switch: > 0.9), the cruise is within 1 % of V_max, the
    overshoot below 1 mm, and no step of u is larger than the paper's filtered u_hat peak."""
    new, old = _switch_figures(sliding_run), _switch_figures(paper_switch_run)
    assert old['margin'] > 0.9
    assert new['margin'] <= 0.8
    assert abs(new['cruise'] - 1.0) <= 0.01
    assert new['overshoot'] <= 1e-3
    assert new['max_step_u'] <= old['peak_u_hat']


def test_the_reported_nu_dot_is_the_derivative_of_nu(sliding_run, paper_switch_run):
    """With the C^1 profile the nu_dot the law reports (and uhat uses) integrates to the change
    of nu over the move within 1 %. With the paper's filtered switch the nudot uhat used
    (nu_dot_used) integrates to more than twice that change: the filter keeps feeding it after
    the switch, where nu no longer changes (the reported nu_dot stays the derivative: within
    10 %, the sampled kink of min(1, .) costing the rest)."""
    def integrals(run):
        nu = np.array([o.nu[1] for o in run.outputs])
        raw = np.trapezoid([o.nu_dot[1] for o in run.outputs], run.t)
        used = np.trapezoid([o.nu_dot_used[1] for o in run.outputs], run.t)
        return nu[-1] - nu[0], raw, used

    change, raw, used = integrals(sliding_run)
    assert raw == pytest.approx(change, rel=0.01) and used == pytest.approx(change, rel=0.01)
    change, raw, used = integrals(paper_switch_run)
    assert raw == pytest.approx(change, rel=0.1)
    assert used > 2.0 * change

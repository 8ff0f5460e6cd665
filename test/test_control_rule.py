"""ServoRule, the servo tick on arrays: holds, resumption, the singular band, the torques."""

import numpy as np
import pytest

from puma_osc.control import gains as G
from puma_osc.control.rule import RuleConfig, ServoRule
from puma_osc.control.servo_config import CONTROLLERS
from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.core.opspace import Dynamics, OperationalSpaceModel, velocity_products
from puma_osc.core.status import Status

pytestmark = pytest.mark.pure

MS = 1_000_000
OSM = OperationalSpaceModel(build_model(), 'planar')
Q0 = robot.Q_PAPER_START.copy()
X_TILDE = np.array([0.0, 0.30, 0.0])  # 0.30 m from the goal [m]
X0 = OSM.forward(Q0)
GOAL = X0 - X_TILDE


def _gains(controller):
    if controller.startswith('sliding'):
        return G.SlidingGains.from_table1(
            3, (0, 1), (2,), switching='sgn' if controller == 'sliding_sgn' else
            'boundary_layer')
    if controller == 'pd':
        return G.PDGains(kp=np.full(3, 1225.0), kv=np.full(3, 35.0))
    return G.VelocityPDGains(kv=np.full(3, 35.0), lam=np.full(3, 35.0), v_max=0.381,
                             omega_max=1.0)


def make_rule(controller='sliding', **kw) -> ServoRule:
    cfg = dict(controller=controller, gains=_gains(controller), dt=0.01, period_ns=10 * MS,
               dynamics_timeout_ns=60 * MS, cond_slow=60.0, cond_hold=150.0)
    cfg.update(kw)
    return ServoRule(OSM, RuleConfig(**cfg))


def dynamics_at(q, stamp_ns) -> Dynamics:
    d = OSM.evaluate(q)
    return Dynamics(stamp_ns, q, d.x, d.Lambda, d.Pi, d.p, d.condition_number)


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_every_law_runs_in_the_singularity_band(controller):
    """A speed scale below 1 (cond_slow < cond(J) < cond_hold) raises for no law."""
    u = make_rule(controller).law(X_TILDE, np.zeros(3), 0.5).u
    assert np.isfinite(u).all()


def test_pd_slows_down_in_the_band():
    """PD of eq. (13) has no speed limit: in the band its k_p, i.e. the desired velocity
    -(k_p / k_v) x~ it servoes to, is scaled like the other laws' speed limits."""
    rule = make_rule('pd')
    full = rule.law(X_TILDE, np.zeros(3), 1.0).u
    half = rule.law(X_TILDE, np.zeros(3), 0.5).u
    np.testing.assert_allclose(half, 0.5 * full, rtol=1e-15)


@pytest.mark.parametrize('controller', ('sliding', 'velocity_pd'))
def test_speed_limited_laws_slow_down_in_the_band(controller):
    """The sliding law and velocity PD saturate the desired speed at speed_scale x V_max."""
    rule = make_rule(controller)
    s_full = rule.law(X_TILDE, np.zeros(3), 1.0).s
    rule.reset()
    s_half = rule.law(X_TILDE, np.zeros(3), 0.5).s
    np.testing.assert_allclose(np.linalg.norm(s_full[:2]), 0.381, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(s_half[:2]), 0.5 * 0.381, rtol=1e-12)


def test_the_torque_is_j_transpose_of_lambda_u_plus_pi_v_plus_p():
    """Tracking: tau = clip(J^T (Lambda u + Pi v(xdot) + p)) (eqs. 7, 8) with the law's u."""
    rule = make_rule()
    qdot = np.array([0.0, 0.1, -0.2, 0.0, 0.05, 0.0])
    out = rule.update(Q0, qdot, 0, dynamics_at(Q0, 0), GOAL)
    assert out.status == Status.TRACKING and out.reason == ''
    kin = OSM.kinematics(Q0, qdot)
    d = OSM.evaluate(Q0)
    F = d.Lambda @ out.signals.u + d.Pi @ velocity_products(kin.xdot) + d.p
    np.testing.assert_allclose(out.F, F, rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(out.tau, np.clip(OSM.joint_torques(kin.J, F), -robot.TAU_MAX,
                                                robot.TAU_MAX), rtol=1e-14, atol=1e-12)
    np.testing.assert_array_equal(out.tau, out.tau_record)


def test_without_dynamics_it_waits_and_holds_the_first_pose():
    """No dynamics yet: WAITING, no torque; with no goal the first tick's pose is the goal."""
    rule = make_rule()
    out = rule.update(Q0, np.zeros(6), 0, None, None)
    assert out.status == Status.WAITING and out.tau is None
    np.testing.assert_array_equal(out.x_goal, X0)
    assert out.event[0] == 'warning' and 'waiting for dynamics' in out.event[1]


def test_stale_dynamics_hold_and_fresh_ones_resume_with_the_memory_reset():
    """Dynamics older than the time-out: HOLD_NO_DATA, said once; fresh: TRACKING again, the
    boundary layer restarted at eq. (30)'s phi(0)."""
    rule = make_rule()
    first = rule.update(Q0, np.zeros(6), 0, dynamics_at(Q0, 0), GOAL)
    phi0 = first.signals.phi.copy()
    for k in range(1, 5):
        rule.update(Q0, np.zeros(6), 10 * k * MS, dynamics_at(Q0, 0), GOAL)
    old = dynamics_at(Q0, 0)
    held = rule.update(Q0, np.zeros(6), 70 * MS, old, GOAL)
    assert held.status == Status.HOLD_NO_DATA and held.tau is None and held.event is not None
    assert 'ms old' in held.reason
    again = rule.update(Q0, np.zeros(6), 80 * MS, old, GOAL)
    assert again.status == Status.HOLD_NO_DATA and again.event is None  # said once
    back = rule.update(Q0, np.zeros(6), 90 * MS, dynamics_at(Q0, 80 * MS), GOAL)
    assert back.status == Status.TRACKING and back.event == ('info', 'fresh data: resuming '
                                                             'control')
    np.testing.assert_allclose(back.signals.phi, phi0, rtol=1e-12)


def test_dynamics_exactly_as_old_as_the_timeout_still_count():
    """Ages compare in whole nanoseconds: 60 ms old dynamics with a 60 ms time-out track."""
    out = make_rule().update(Q0, np.zeros(6), 60 * MS, dynamics_at(Q0, 0), GOAL)
    assert out.status == Status.TRACKING and out.dynamics_age_s == pytest.approx(0.06)


def test_cond_at_cond_hold_holds():
    """cond(J) >= cond_hold: HOLD_SINGULAR with the condition number in the reason."""
    cond = OSM.kinematics(Q0, np.zeros(6)).condition_number
    rule = make_rule(cond_slow=1.0, cond_hold=cond * 0.999)
    out = rule.update(Q0, np.zeros(6), 0, dynamics_at(Q0, 0), GOAL)
    assert out.status == Status.HOLD_SINGULAR and 'cond_hold' in out.reason


def test_a_law_that_raises_makes_the_servo_hold_not_die():
    """Whatever a law raises, the rule holds with the reason (no exception escapes)."""
    rule = make_rule()

    def broken(*args):
        raise AttributeError("'PDGains' object has no attribute 'v_max'")

    rule.law = broken
    out = rule.update(Q0, np.zeros(6), 0, dynamics_at(Q0, 0), GOAL)
    assert out.status == Status.HOLD_SINGULAR and out.tau is None
    assert 'AttributeError' in out.reason


def test_bad_joint_states_raise_invalid_input():
    """Non-finite joint states are the caller's to reject (the node logs and ignores them)."""
    from puma_osc.core.errors import InvalidInputError
    with pytest.raises(InvalidInputError):
        make_rule().update(np.full(6, np.nan), np.zeros(6), 0, None, None)


def test_a_late_tick_integrates_the_time_that_passed():
    """Real time, a tick 40 ms after the last one (three missed): the boundary layer used at
    that tick has relaxed over the 40 ms between the stamps (eq. 28 with the last tick's k_d
    held), not over the nominal 10 ms (the time lost before the fix)."""
    rule = make_rule()
    qdot = np.array([0.0, 0.2, -0.4, 0.0, 0.1, 0.0])
    rule.update(Q0, np.zeros(6), 0, dynamics_at(Q0, 0), GOAL)
    rule.update(Q0, qdot, 10 * MS, dynamics_at(Q0, 0), GOAL)
    phi, phi_eq = rule.state.copy().phi, np.array(rule.state.phi_eq)  # phi advanced by 10 ms
    assert np.any(phi != phi_eq)
    late = rule.update(Q0, qdot, 50 * MS, dynamics_at(Q0, 40 * MS), GOAL)
    gains = rule.config.gains
    # phi was phi_10 = eq + (phi_at_tick - eq) r(10 ms); at 50 ms it is eq + (phi_at_tick - eq)
    # r(40 ms): from the advanced value, r(30 ms) more, on the same branch
    rate = np.where(phi >= phi_eq, 35.0 / gains.beta_0 ** 2, 35.0)
    np.testing.assert_allclose(late.signals.phi, phi_eq + (phi - phi_eq) * np.exp(-rate * 0.03),
                               rtol=1e-13)
    on_time = make_rule()
    on_time.update(Q0, np.zeros(6), 0, dynamics_at(Q0, 0), GOAL)
    on_time.update(Q0, qdot, 10 * MS, dynamics_at(Q0, 0), GOAL)
    next_tick = on_time.update(Q0, qdot, 20 * MS, dynamics_at(Q0, 20 * MS), GOAL)
    np.testing.assert_array_equal(next_tick.signals.phi, phi)  # one period: no catch-up
    moved = phi != phi_eq
    assert np.all(np.abs(late.signals.phi - phi)[moved] > 1e-6)


def test_a_gap_longer_than_the_bound_integrates_only_the_bound():
    """A 200 ms interval is integrated as MAX_GAP_PERIODS periods (the arm was braked)."""
    from puma_osc.control.rule import MAX_GAP_PERIODS
    a, b, c = make_rule(), make_rule(), make_rule()
    qdot = np.array([0.0, 0.2, -0.4, 0.0, 0.1, 0.0])
    outs = []
    for rule, gap in ((a, 200 * MS), (b, MAX_GAP_PERIODS * 10 * MS), (c, 30 * MS)):
        rule.update(Q0, np.zeros(6), 0, dynamics_at(Q0, 0), GOAL)
        rule.update(Q0, qdot, 10 * MS, dynamics_at(Q0, 0), GOAL)
        t = 10 * MS + gap
        outs.append(rule.update(Q0, qdot, t, dynamics_at(Q0, t - 10 * MS), GOAL).signals.phi)
    np.testing.assert_array_equal(outs[0], outs[1])
    assert np.any(outs[0] != outs[2])

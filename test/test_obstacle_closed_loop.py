"""Closed loop without ROS (puma_osc.studies.obstacles.stall.simulate): the production ServoRule on
the PyBullet plant with obstacles as collision bodies; the clearance is PyBullet's (the
ground truth), not the controller's."""

import numpy as np
import pytest

from puma_osc.control.rule import Dynamics, ServoRule
from puma_osc.control.servo_config import make_servo_config, rule_config
from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.studies.obstacles.stall import servo_values, simulate, sphere

pytestmark = pytest.mark.closed_loop

RHO_0 = servo_values()['obstacle_rho_0']
X_LINE, PLANE_Y, Z_MID = 0.6709662599, -0.15005, 0.7290197058
OFFSET = (X_LINE + 0.02, PLANE_Y, Z_MID)
NEAR_ELBOW = (0.36, -0.10, 1.10)


@pytest.fixture(scope='module', params=['sliding', 'velocity_pd'])
def around(request):
    return request.param, simulate([sphere(1, OFFSET, 0.05)], duration=4.5,
                                   servo={'controller': request.param})


def test_goes_around_the_sphere_on_the_line_and_arrives(around):
    """The paper move with a 5 cm sphere on the line (offset 2 cm): the task point leaves the
    line by more than 5 cm, never touches, stays at least 0.5 rho_0 away (the plant's
    clearance), arrives within 1 mm, reports no stall and never clips a torque."""
    law, run = around
    assert np.abs(run.x[:, 0] - X_LINE).max() > 0.05, law
    assert not run.contact.any() and run.clearance.min() >= 0.5 * RHO_0, run.clearance.min()
    assert run.arrived and run.error[-1] < 1e-3, (law, run.error[-1])
    assert not run.stalled and not run.saturated.any()


def test_the_feature_costs_nothing_when_no_obstacle_is_in_force():
    """Without obstacles the rule with avoidance configured gives the same torques, bit for
    bit, as the rule without it, tick after tick of the paper move (no plant: the same
    inputs to both)."""
    osm = OperationalSpaceModel(build_model(), 'planar')
    with_field = ServoRule(osm, rule_config(make_servo_config(servo_values())))
    cfg = make_servo_config(servo_values(obstacle_avoidance=False))
    assert cfg.avoidance is None
    without = ServoRule(OperationalSpaceModel(build_model(), 'planar'), rule_config(cfg))
    with_field.set_obstacles([])
    q, qdot = robot.Q_PAPER_START.copy(), np.zeros(6)
    goal = osm.forward(q) + [0.0, -0.3, 0.0]
    rng = np.random.default_rng(3)
    for k in range(200):
        d = osm.evaluate(q)
        dyn = Dynamics(k * 10_000_000, q.copy(), d.x, d.Lambda, d.Pi, d.p, d.condition_number)
        a = with_field.update(q, qdot, k * 10_000_000, dyn, goal)
        b = without.update(q, qdot, k * 10_000_000, dyn, goal)
        assert a.obstacle is None
        assert np.array_equal(a.tau, b.tau)
        qdot[list(robot.PLANAR_ACTIVE)] += rng.normal(0, 0.02, 3)
        q[list(robot.PLANAR_ACTIVE)] += 0.01 * qdot[list(robot.PLANAR_ACTIVE)]


def test_a_blocked_elbow_stalls_without_chattering():
    """A sphere just above the elbow's path (16.7 mm without avoidance): the link points stop
    the arm at least 0.5 rho_0 from it, a stall is reported once ('stalled', hold) and the arm
    then rests: no switching, the torques change by less than 0.05 N m per tick over its last
    second, the task point moves less than 0.5 mm."""
    run = simulate([sphere(1, NEAR_ELBOW, 0.05)], duration=5.0)
    assert not run.contact.any() and run.clearance.min() >= 0.5 * RHO_0
    assert [e[1] for e in run.events] == ['stalled']
    assert not run.arrived and run.stall[-1] == 1
    last = run.t >= run.t[-1] - 1.0
    assert np.abs(np.diff(run.tau[last], axis=0)).max() < 0.05
    assert np.ptp(run.x[last, :2], axis=0).max() < 5e-4


def test_the_elbow_passes_the_sphere_too_close_without_the_field():
    """The same placement with the avoidance off: the elbow passes the sphere closer than
    0.5 rho_0 (what the field prevents in the test above)."""
    run = simulate([sphere(1, NEAR_ELBOW, 0.05)], duration=2.0,
                   servo={'obstacle_avoidance': False})
    assert run.clearance.min() < 0.5 * RHO_0


def test_a_crossing_sphere_is_avoided():
    """A sphere crossing the line at 0.1 m/s (moved every 20 ms): no contact, at least 0.5
    rho_0 away, the goal reached."""
    def at(t):
        return [sphere(1, (X_LINE, PLANE_Y - 0.10 + 0.1 * t, Z_MID), 0.05)]
    run = simulate(at(0.0), duration=4.0, moving=at)
    assert not run.contact.any() and run.clearance.min() >= 0.5 * RHO_0
    assert run.arrived

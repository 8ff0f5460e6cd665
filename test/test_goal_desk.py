"""The servo's goal desk without ROS: each goal checked once, answered the same when re-sent."""

import json

import numpy as np
import pytest

from puma_osc.control.goal_desk import GoalDesk
from puma_osc.core import goals, robot
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.model import build_model
from puma_osc.core.opspace import OperationalSpaceModel

pytestmark = pytest.mark.pure

OSM = OperationalSpaceModel(build_model(), 'planar')
Q0 = robot.Q_PAPER_START.copy()
PLANE_Y = float(OSM.tool_position(Q0)[1])
X0 = OSM.forward(Q0)
DOWN = [X0[0], PLANE_Y, X0[1] - 0.30]  # the paper's goal, 0.30 m straight down
HORIZONTAL = goals.pitch_quaternion(float(X0[2]))


def desk(**kw):
    return GoalDesk(OSM, cond_limit=60.0, path_samples=12, **kw)


def test_a_reachable_goal_is_accepted_once_and_answered_again_when_re_sent():
    """Accepted: goal_seq 1 and x_goal set; the same stamp again gets the same answer, marked
    not new, and applies nothing twice."""
    d = desk()
    answer, new = d.receive(7, 'base_link', DOWN, HORIZONTAL, Q0, PLANE_Y)
    assert new and answer.accepted and answer.goal_seq == 1 and d.goal_seq == 1
    np.testing.assert_allclose(d.x_goal, [X0[0], X0[1] - 0.30, X0[2]], atol=1e-9)
    again, new = d.receive(7, 'base_link', DOWN, HORIZONTAL, Q0, PLANE_Y)
    assert again is answer and not new and d.goal_seq == 1
    doc = json.loads(answer.to_json())
    assert list(doc) == ['stamp_ns', 'accepted', 'reason', 'goal', 'goal_seq']
    assert doc['stamp_ns'] == 7 and doc['goal'] == list(answer.goal)


def test_rejected_goals_say_why_and_leave_the_goal_in_force():
    """Another frame, no joint state yet, non-finite, off the plane, unreachable: rejected
    with the reason; the accepted goal stays."""
    d = desk()
    d.receive(1, '', DOWN, HORIZONTAL, Q0, PLANE_Y)
    kept = d.x_goal.copy()
    cases = {
        2: (('map', DOWN, HORIZONTAL, Q0), 'frame_id'),
        3: (('base_link', DOWN, HORIZONTAL, None), 'no joint state'),
        4: (('base_link', [np.nan, 0, 0], HORIZONTAL, Q0), 'finite'),
        5: (('base_link', [DOWN[0], PLANE_Y + 0.1, DOWN[2]], HORIZONTAL, Q0), 'plane'),
        6: (('base_link', [3.0, PLANE_Y, 0.5], HORIZONTAL, Q0), 'straight path'),
    }
    for stamp, ((frame, pos, quat, q), words) in cases.items():
        answer, new = d.receive(stamp, frame, pos, quat, q, PLANE_Y)
        assert new and not answer.accepted and words in answer.reason, answer.reason
        assert answer.goal is None and answer.goal_seq == 1
    np.testing.assert_array_equal(d.x_goal, kept)


def test_extra_checks_can_refuse_a_goal():
    """A check added to the desk (e.g. obstacles) refuses with its own reason."""
    def no_goals_below(x_goal, q):
        if x_goal[1] < 0.7:
            raise InvalidInputError('goal: below the table')

    answer, _ = desk(checks=[no_goals_below]).receive(1, '', DOWN, HORIZONTAL, Q0, PLANE_Y)
    assert not answer.accepted and answer.reason == 'goal: below the table'


def test_a_precondition_refuses_before_anything_else_and_without_a_joint_state():
    """A precondition (the servo cannot execute any goal now) refuses with its reason even
    when no usable joint state came (q unknown), and the goal in force stays."""
    def unusable():
        raise InvalidInputError('goal: the servo ignores the joint states: q4 off 0')

    d = desk(preconditions=[unusable])
    answer, new = d.receive(1, '', DOWN, HORIZONTAL, None, PLANE_Y)
    assert new and not answer.accepted
    assert answer.reason == 'goal: the servo ignores the joint states: q4 off 0'
    assert d.x_goal is None and d.goal_seq == 0

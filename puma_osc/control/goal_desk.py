"""The servo's goal desk: checks each goal once, remembers its answer (no ROS).

A goal is a tool pose in base_link identified by its stamp [ns]. Clients re-send a goal until
they hear its answer (discovery may lose either), so the desk answers a stamp it has seen
again with the same answer and never applies it twice. A goal is accepted when it is finite,
in base_link (or an empty frame), on the plane of motion (planar) and reachable along the
straight line the law will follow: every sample of the line has an inverse-kinematics solution
continuous with the present configuration, inside the joint limits and with cond(J) below
``cond_limit`` (``puma_osc.core.goals.check_straight_path``). Extra checks (callables that
raise InvalidInputError with the reason) can be added: ``preconditions()`` before any other
(the servo cannot execute a goal now, whatever it is), ``checks(x_goal, q_now)`` after. A
rejected goal never moves the robot: the goal in force stays.
"""

from dataclasses import dataclass
import json

from puma_osc.core import goals
from puma_osc.core.errors import InvalidInputError, SingularConfigurationError
from puma_osc.core.opspace import OperationalSpaceModel

FRAMES = ('', 'base_link')
"""Frames a goal may be given in (empty means base_link)."""

ANSWERS_KEPT = 64
"""Answers remembered for re-sent goals."""

NO_STATE_YET = 'goal: no joint state received yet'
"""The answer to a goal that came before the first joint state: a client may wait for the
servo's state and send it again (with a new stamp)."""


@dataclass(frozen=True)
class GoalAnswer:
    """The answer to one goal (what /osc/goal_status carries as JSON)."""

    stamp_ns: int
    accepted: bool
    reason: str
    goal: 'tuple | None'  # x_goal (m,) [m | rad] when accepted
    goal_seq: int  # accepted goals so far, this one included

    def to_json(self) -> str:
        return json.dumps({'stamp_ns': self.stamp_ns, 'accepted': self.accepted,
                           'reason': self.reason,
                           'goal': None if self.goal is None else list(self.goal),
                           'goal_seq': self.goal_seq})


class GoalDesk:
    """Accepts or rejects goals; holds the goal in force (``x_goal``) and ``goal_seq``."""

    def __init__(self, osm: OperationalSpaceModel, cond_limit: float, path_samples: int,
                 checks=(), preconditions=()):
        self.osm = osm
        self.preconditions = list(preconditions)
        self.cond_limit = float(cond_limit)
        self.path_samples = int(path_samples)
        self.checks = list(checks)
        self.x_goal = None
        self.goal_seq = 0
        self.answers = {}  # stamp_ns -> GoalAnswer

    def receive(self, stamp_ns: int, frame_id: str, position, quaternion, q_now,
                plane_y) -> tuple:
        """Check a goal against the configuration ``q_now`` [rad] (None: no joint state yet)
        and the plane of motion ``plane_y`` [m] (planar).

        Returns:
            (answer, new): ``new`` is False for a stamp answered before (the same answer).
        """
        if stamp_ns in self.answers:
            return self.answers[stamp_ns], False
        try:
            for precondition in self.preconditions:
                precondition()
            if frame_id not in FRAMES:
                raise InvalidInputError(f'goal: frame_id must be base_link (or empty), got '
                                        f'{frame_id!r}')
            if q_now is None:
                raise InvalidInputError(NO_STATE_YET)
            x_goal = goals.pose_to_x(self.osm, position, quaternion, plane_y)
            goals.check_straight_path(self.osm, q_now, x_goal, self.cond_limit,
                                      samples=self.path_samples)
            for check in self.checks:
                check(x_goal, q_now)
        except (InvalidInputError, SingularConfigurationError) as e:
            answer = GoalAnswer(stamp_ns, False, str(e), None, self.goal_seq)
        else:
            self.x_goal = x_goal
            self.goal_seq += 1
            answer = GoalAnswer(stamp_ns, True, '', tuple(float(v) for v in x_goal),
                                self.goal_seq)
        self.answers[stamp_ns] = answer
        if len(self.answers) > ANSWERS_KEPT:
            del self.answers[min(self.answers)]
        return answer, True

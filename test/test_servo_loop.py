"""The servo's loop without ROS (``puma_osc.control.servo_loop``) on scripted input sequences:
goals refused while the inputs are unusable, the holds of a tick, lockstep's answers, the
obstacle set's advance, the torque outputs (ros2_control order, commands never sent)."""

import json

import numpy as np
from opspace_reference import x_to_pose
import pytest

from puma_osc.control.effort_command import EffortOutputs, check_command, joint_order
from puma_osc.control.servo_config import SERVO_PARAMETERS, make_servo_config
from puma_osc.control.servo_loop import (
    GOAL_DYNAMICS_AGE_S,
    NO_DYNAMICS_YET,
    Answer,
    Log,
    Record,
    ServoLoop,
    Tick,
    Torque,
    Wait,
)
from puma_osc.core import robot
from puma_osc.core.authority import Authority
from puma_osc.core.errors import ConfigError, InvalidInputError
from puma_osc.core.model import build_model
from puma_osc.core.obstacle_set import ADD, SPHERE, MarkerData
from puma_osc.core.opspace import Dynamics, OperationalSpaceModel
from puma_osc.core.params import defaults
from puma_osc.core.status import Status

pytestmark = pytest.mark.pure

MS = 1_000_000
T0 = 1_000 * 10**9  # [ns] the first joint state's stamp
OSM = OperationalSpaceModel(build_model(), 'planar')
Q0 = robot.Q_PAPER_START.copy()


def config(**overrides):
    return make_servo_config({**defaults(SERVO_PARAMETERS), **overrides})


def authority(*publishers):
    """The verdict on /osc/dynamics with these publishers on it."""
    a = Authority('/osc/dynamics', '/parameter')
    a.observe(list(publishers), len(publishers))
    return a


def make_loop(**overrides) -> ServoLoop:
    return ServoLoop(OSM, config(**overrides), authority('/parameter'))


def dynamics(stamp_ns: int, q=Q0) -> Dynamics:
    d = OSM.evaluate(q)
    return Dynamics(stamp_ns, q, d.x, d.Lambda, d.Pi, d.p, d.condition_number)


def sample(stamp_ns: int, q=Q0):
    return (stamp_ns, np.array(q, dtype=float), np.zeros(6))


def run(loop: ServoLoop, actions, now_s: float = 0.0) -> list:
    """Carry out the actions as the node does: a Tick runs the loop's tick; the rest is
    returned in order (what the node would publish, log or time)."""
    out = []
    for a in actions:
        if type(a) is Tick:
            out += run(loop, loop.tick(a.sample, a.dynamics, now_s), now_s)
        else:
            out.append(a)
    return out


def state(loop: ServoLoop, s: tuple, now_s: float = 0.0) -> list:
    """A joint state received at wall time ``now_s`` and what it leads to."""
    return run(loop, loop.on_state(s, now_s), now_s)


def of(kind, actions) -> list:
    return [a for a in actions if type(a) is kind]


def goal_pose(dz: float = 0.05):
    """A goal dz [m] above the start pose: (position, quaternion)."""
    x = OSM.forward(Q0) + np.array([0.0, dz, 0.0])
    return x_to_pose(OSM, x, float(OSM.tool_position(Q0)[1]))


def send_goal(loop, stamp_ns: int, dz: float = 0.05) -> dict:
    position, quaternion = goal_pose(dz)
    actions = run(loop, loop.on_goal(stamp_ns, 'base_link', position, quaternion))
    return json.loads(of(Answer, actions)[0].json)


# -- real time --------------------------------------------------------------------------------


def test_realtime_ticks_on_the_grid_and_commands_only_with_dynamics():
    """1 kHz joint states tick every 10 ms; with no dynamics yet the tick waits (a record, no
    torque), then each tick publishes one torque and one record."""
    loop = make_loop()
    first = state(loop, sample(T0), 0.0)
    assert of(Torque, first) == [] and of(Record, first)[0].out.status == Status.WAITING
    loop.on_dynamics(dynamics(T0))
    acts = []
    for k in range(1, 40):
        acts += state(loop, sample(T0 + k * MS), 0.0)
    assert [t.stamp_ns for t in of(Torque, acts)] == [T0 + 10 * MS, T0 + 20 * MS, T0 + 30 * MS]
    assert len(of(Record, acts)) == 3 and loop.ticks == 3
    assert all(t.effort is None for t in of(Torque, acts))  # no effort topic by default


def test_a_goal_is_refused_until_dynamics_come_and_while_they_are_stale():
    """Real time: no dynamics, or dynamics older than GOAL_DYNAMICS_AGE_S on the joint
    states' clock (the parameter node is gone), refuse the goal with the reason; late ones (a
    tick's hold, not a dead level) and fresh ones let it in."""
    loop = make_loop()
    state(loop, sample(T0), 0.0)
    answer = send_goal(loop, 1)
    assert not answer['accepted'] and answer['reason'] == NO_DYNAMICS_YET
    old_ns = T0 - int(GOAL_DYNAMICS_AGE_S * 1e9) - MS
    loop.on_dynamics(dynamics(old_ns))
    answer = send_goal(loop, 2)
    assert not answer['accepted'] and 'older than the joint state' in answer['reason']
    loop.on_dynamics(dynamics(T0 - 200 * MS))
    answer = send_goal(loop, 3)
    assert answer['accepted'] and answer['goal_seq'] == 1
    assert send_goal(loop, 3) == answer  # a re-sent goal: the same answer, not applied twice
    assert loop.desk.goal_seq == 1


def test_an_ignored_joint_state_refuses_goals_until_a_good_one_is_used():
    """A bad /joint_states is logged with its throttle key and goals are refused while it is
    the last word on the joint states; the next usable tick clears it."""
    loop = make_loop()
    loop.on_dynamics(dynamics(T0))
    state(loop, sample(T0), 0.0)
    assert loop.bad_state('missing joint_3') == [
        Log('warning', 'ignored /joint_states: missing joint_3', 'bad_state')]
    answer = send_goal(loop, 1)
    assert not answer['accepted'] and 'ignores the joint states' in answer['reason']
    state(loop, sample(T0 + 10 * MS), 0.0)
    assert send_goal(loop, 2)['accepted']


def test_a_q_off_the_plane_holds_bad_state_and_refuses_goals():
    """Planar with joint 1 off 0: the tick holds (HOLD_BAD_STATE, no torque, said once), the
    goal desk refuses; back on the plane the servo resumes."""
    loop = make_loop()
    loop.on_dynamics(dynamics(T0))
    off = Q0 + np.array([0.2, 0, 0, 0, 0, 0])
    acts = state(loop, sample(T0, off), 0.0)
    acts += state(loop, sample(T0 + 10 * MS, off), 5.0)
    assert of(Torque, acts) == []
    assert [r.out.status for r in of(Record, acts)] == [Status.HOLD_BAD_STATE] * 2
    warnings = [a.text for a in of(Log, acts) if 'holding' in a.text]
    assert len(warnings) == 1 and 'held joints' in warnings[0]
    assert not send_goal(loop, 1)['accepted']
    loop.on_dynamics(dynamics(T0 + 20 * MS))
    acts = state(loop, sample(T0 + 20 * MS), 10.0)
    assert len(of(Torque, acts)) == 1 and loop.state_problem is None
    assert any('resuming' in a.text for a in of(Log, acts))


def test_an_intruder_on_the_dynamics_holds_and_refuses_goals():
    """While /osc/dynamics has an intruder every tick holds (HOLD_UNAUTHORISED) naming it,
    and goals are refused; once it left the ticks command again."""
    auth = authority('/parameter', '/rogue')
    loop = ServoLoop(OSM, config(), auth)
    loop.on_dynamics(dynamics(T0))
    acts = state(loop, sample(T0), 0.0)
    assert of(Torque, acts) == []
    (record,) = of(Record, acts)
    assert record.out.status == Status.HOLD_UNAUTHORISED and '/rogue' in record.out.reason
    answer = send_goal(loop, 1)
    assert not answer['accepted'] and '/parameter' in answer['reason']
    auth.observe(['/parameter'], 1)
    acts = state(loop, sample(T0 + 10 * MS), 0.0)
    assert len(of(Torque, acts)) == 1


def test_the_timer_holds_on_silence_and_skips_a_sample_ticked_on():
    """realtime_trigger timer: one tick per new sample, none twice on the same one; no joint
    state for longer than state_timeout_s (wall) holds HOLD_NO_DATA."""
    loop = make_loop(realtime_trigger='timer')
    loop.on_dynamics(dynamics(T0))
    assert loop.on_state(sample(T0), 100.0) == []  # stored, not ticked on
    acts = run(loop, loop.on_timer(100.01))
    assert len(of(Torque, acts)) == 1
    assert run(loop, loop.on_timer(100.02)) == [] and loop.skipped_ticks == 1
    acts = run(loop, loop.on_timer(100.2))
    assert of(Torque, acts) == [] and of(Record, acts)[0].out.status == Status.HOLD_NO_DATA


def test_the_plane_of_motion_is_the_first_usable_ticks():
    """plane_y is the tool's y at the first usable tick and stays; q follows every tick."""
    loop = make_loop()
    loop.on_dynamics(dynamics(T0))
    state(loop, sample(T0), 0.0)
    y0 = loop.plane_y
    assert y0 == pytest.approx(float(OSM.tool_position(Q0)[1]))
    q1 = Q0 + np.array([0, 0.05, -0.05, 0, 0.02, 0])
    state(loop, sample(T0 + 10 * MS, q1), 0.0)
    assert loop.plane_y == y0 and np.array_equal(loop.last_q, q1)


# -- obstacles --------------------------------------------------------------------------------


def test_obstacles_stamped_later_take_effect_at_the_tick_of_their_stamp():
    """A set stamped in the future waits; the first tick at or after its stamp puts it in
    force (a line says so) and the rule gets it; a goal near it is then refused."""
    loop = make_loop()
    loop.on_dynamics(dynamics(T0))
    state(loop, sample(T0), 0.0)
    x_goal = OSM.forward(Q0) + np.array([0.0, 0.05, 0.0])
    ball = MarkerData('box', 1, SPHERE, ADD, stamp_ns=T0 + 15 * MS,
                      position=(x_goal[0], float(loop.plane_y), x_goal[1]), scale=(0.04,) * 3)
    assert loop.on_obstacles([ball]) == []
    acts = state(loop, sample(T0 + 10 * MS), 0.0)
    assert len(loop.obstacle_set) == 0 and loop.rule.obstacles is None
    loop.on_dynamics(dynamics(T0 + 20 * MS))
    acts = state(loop, sample(T0 + 20 * MS), 0.0)
    assert Log('info', 'obstacles: 1 in force (box/1)') in acts
    assert loop.rule.obstacles is not None and of(Record, acts)[0].obstacles == 1
    answer = send_goal(loop, 1)
    assert not answer['accepted'] and 'obstacle' in answer['reason']


def test_a_bad_obstacle_message_is_refused_and_the_set_stays():
    loop = make_loop()
    good = MarkerData('', 1, SPHERE, ADD, position=(0.5, 0.0, 0.7), scale=(0.1,) * 3)
    loop.on_obstacles([good])
    bad = MarkerData('', 2, SPHERE, ADD, position=(0.5, 0.0, 0.7), scale=(-1.0,) * 3)
    (line,) = loop.on_obstacles([bad])
    assert line.level == 'warning' and 'the 1 obstacle(s) in force stay' in line.text
    assert len(loop.obstacle_set) == 1


# -- lockstep ---------------------------------------------------------------------------------


def test_lockstep_waits_for_the_first_goal_then_answers_and_resends():
    """start_on_goal: the first state is kept (said once), the goal releases it: one tick with
    its dynamics; the sim asking again for that stamp gets the same Torque; a state whose
    dynamics have not come starts the wait, its timeout ticks late with a throttled line."""
    loop = make_loop(clock_mode='lockstep', lockstep_start_on_goal=True)
    loop.on_dynamics(dynamics(0))
    first = state(loop, sample(0), 0.0)
    again = state(loop, sample(0), 0.1)
    assert [a.level for a in first] == ['info'] and again == []
    assert loop.last_q is not None  # goals are checked from the kept state
    position, quaternion = goal_pose()
    acts = run(loop, loop.on_goal(7, 'base_link', position, quaternion))
    assert json.loads(of(Answer, acts)[0].json)['accepted']
    assert Wait(False) in acts
    (torque,) = of(Torque, acts)
    assert torque.stamp_ns == 0
    assert loop.on_state(sample(0), 0.2) == [torque]  # re-sent: the very same answer
    assert len(of(Torque, state(loop, sample(10 * MS), 0.3))) == 1  # its dynamics: stamp 0
    assert state(loop, sample(100 * MS), 0.4) == [Wait(True)]  # needs the dynamics of 100 ms
    acts = run(loop, loop.on_wait_timeout(), 1.0)
    late = [a for a in of(Log, acts) if a.throttle == 'wait']
    assert len(late) == 1 and 'no dynamics for the tick' in late[0].text
    assert acts[0] == Wait(False) and of(Torque, acts) == []  # 100 ms old dynamics: hold
    assert of(Record, acts)[0].out.status == Status.HOLD_NO_DATA


def test_lockstep_ignores_the_age_of_the_dynamics_for_goals():
    """Lockstep: the schedule waits for each tick's dynamics, so a goal is not refused for
    their age (real time would refuse it)."""
    loop = make_loop(clock_mode='lockstep')
    loop.on_dynamics(dynamics(0))
    state(loop, sample(0), 0.0)
    state(loop, sample(500 * MS), 0.0)  # held: no dynamics of its grid
    assert send_goal(loop, 1)['accepted']


def test_lockstep_watch_says_once_when_the_sim_is_silent():
    loop = make_loop(clock_mode='lockstep')
    loop.on_dynamics(dynamics(0))
    state(loop, sample(0), 10.0)
    assert loop.on_lockstep_watch(11.0) == []
    (line,) = loop.on_lockstep_watch(13.0)
    assert 'no joint state for 3.0 s' in line.text
    assert loop.on_lockstep_watch(20.0) == [] and loop.rule.status == Status.HOLD_NO_DATA


# -- torque outputs ---------------------------------------------------------------------------


def test_the_effort_command_is_in_the_controllers_joint_order():
    """effort_command_joints reversed: data[i] is the torque of the i-th named joint."""
    names = ','.join(reversed(robot.JOINT_NAMES))
    loop = make_loop(effort_command_topic='/effort_controller/commands',
                     effort_command_joints=names)
    loop.on_dynamics(dynamics(T0))
    (torque,) = of(Torque, state(loop, sample(T0), 0.0))
    assert np.array_equal(torque.effort, torque.tau[::-1])
    assert np.count_nonzero(torque.tau) > 0 and np.isfinite(torque.effort).all()


def test_a_non_finite_command_is_never_sent_and_the_hold_is_said_once():
    """A torque a controller would drop (non-finite): no Torque, a hold (HOLD_SINGULAR) logged
    once over several such ticks; the servo resumes when the torques are finite again."""
    loop = make_loop(effort_command_topic='/effort_controller/commands')
    update = loop.rule.update
    broken = [True]

    def nan_tau(*args):
        out = update(*args)
        if broken[0] and out.tau is not None:
            out = out._replace(tau=np.full(6, np.nan))
        return out

    loop.rule.update = nan_tau
    acts = []
    for k in range(3):
        loop.on_dynamics(dynamics(T0 + 10 * k * MS))
        acts += run(loop, loop.on_state(sample(T0 + 10 * k * MS), 2.0 * k))
    assert of(Torque, acts) == [] and loop.ticks == 0
    assert [r.out.status for r in of(Record, acts)] == [Status.HOLD_SINGULAR] * 3
    holds = [a for a in of(Log, acts) if 'holding' in a.text]
    assert len(holds) == 1 and 'finite' in holds[0].text
    broken[0] = False
    loop.on_dynamics(dynamics(T0 + 30 * MS))
    assert len(of(Torque, state(loop, sample(T0 + 30 * MS), 8.0))) == 1


def test_check_command_refuses_what_a_controller_refuses():
    tau = np.arange(6.0)
    assert check_command(tau) is tau
    for bad in (np.arange(5.0), np.arange(7.0), [0, 0, np.inf, 0, 0, 0], [np.nan] * 6):
        with pytest.raises(InvalidInputError, match='torque command'):
            check_command(bad)


def test_the_joint_list_must_be_a_permutation_of_the_six_joints():
    assert joint_order(','.join(robot.JOINT_NAMES)) == (0, 1, 2, 3, 4, 5)
    assert joint_order('joint_2, joint_1,joint_3,joint_4,joint_5,joint_6')[:2] == (1, 0)
    for bad in ('joint_1,joint_2', 'joint_1,joint_1,joint_3,joint_4,joint_5,joint_6',
                'joint_1,joint_2,joint_3,joint_4,joint_5,joint_6,gripper', ''):
        with pytest.raises(ConfigError, match='effort_command_joints'):
            joint_order(bad)


@pytest.mark.parametrize('overrides, words', [
    ({'publish_joint_torques': False}, 'no torque at all'),
    ({'publish_joint_torques': False, 'clock_mode': 'lockstep',
      'effort_command_topic': '/effort_controller/commands'}, 'lockstep'),
    ({'effort_command_topic': '/joint_torques'}, 'another message type'),
    ({'effort_command_topic': 'bad topic'}, 'ROS topic name'),
    ({'effort_command_topic': '/a//b'}, 'ROS topic name'),
])
def test_outputs_that_cannot_work_are_refused_at_start(overrides, words):
    """No output, lockstep without the stamped /joint_torques, a topic of another type or not
    a topic name: a ConfigError saying so."""
    with pytest.raises(ConfigError, match=words):
        EffortOutputs.from_values({**defaults(SERVO_PARAMETERS), **overrides})


def test_only_the_effort_topic_is_possible_in_real_time():
    o = EffortOutputs.from_values({**defaults(SERVO_PARAMETERS), 'publish_joint_torques': False,
                                   'effort_command_topic': '/effort_controller/commands'})
    assert not o.joint_torques and o.topic == '/effort_controller/commands'
    assert o.summary() == ('/effort_controller/commands (Float64MultiArray, '
                           + ','.join(robot.JOINT_NAMES) + ')')

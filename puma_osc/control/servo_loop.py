"""The servo level between its messages: what each input decides (no ROS).

``ServoLoop`` is everything the servo node does that is not message I/O. The node turns each
message into arrays, hands them to one method here and carries out the actions it returns, in
order; test_servo_loop.py drives it with scripted sequences. It owns:

* the rule (``puma_osc.control.rule.ServoRule``: one tick on arrays, eqs. 7, 8, 16-35);
* the goal desk (``puma_osc.control.goal_desk``) and its checks: a goal is refused while the
  servo ignores the joint states, while /osc/dynamics has an intruder, in real time while the
  newest dynamics are older than ``dynamics_timeout_s`` on the joint states' clock (or there
  are none), and near an obstacle (``obstacles.check_goal``);
* the obstacle set in force and its advance on the joint states' clock;
* the schedule (``puma_osc.control.schedule``): which joint state starts a tick, lockstep's
  answers, re-sends and waits;
* the tick's decisions: hold on an intruder (``Status.HOLD_UNAUTHORISED``), hold on a q that
  does not fit the coordinates (``Status.HOLD_BAD_STATE``), publish the torque or not (a command
  ``effort_command.check_command`` refuses is a hold: ``Status.HOLD_SINGULAR``), what lockstep
  was answered;
* the configuration goals are checked from (q) and the plane of motion (planar, y of the tool
  at the first usable tick);
* the lines to log (state changes through ``ChangeLog``, the others with a throttle key).

Wall time [s] (``now_s``, monotonic) is an argument wherever it matters (silence of the joint
states, the change log), so a sequence replays the same way.

Actions (NamedTuples; the node dispatches on the type):
    Torque(stamp_ns, tau, effort)   publish the command: /joint_torques with tau (6,) [N m],
                                    the Float64MultiArray with ``effort`` (controller order)
    Record(out, goal_seq, obstacles)  publish /osc/state (``ServoOutput``)
    Answer(json)                    publish /osc/goal_status
    Log(level, text, throttle)      log ('info' | 'warning'); throttle: a key or None (always)
    Tick(sample, dynamics)          run ``tick`` on this sample (the node's ``_tick``)
    Wait(start)                     lockstep: start the wall timer of the dynamics wait (True)
                                    or stop it (False)
"""

import math
from typing import NamedTuple

import numpy as np

from puma_osc.control.effort_command import EffortOutputs, check_command
from puma_osc.control.goal_desk import GoalDesk
from puma_osc.control.obstacles import check_goal, stall_event_json
from puma_osc.control.rule import ServoRule
from puma_osc.control.schedule import DynamicsBuffer, LockstepSchedule, RealtimeGrid
from puma_osc.control.servo_config import ServoConfig, rule_config
from puma_osc.core.changes import ChangeLog
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.obstacle_set import ObstacleSet
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.core.status import Status


class Torque(NamedTuple):
    stamp_ns: int
    tau: np.ndarray  # (6,) [N m], robot.JOINT_NAMES order
    effort: 'np.ndarray | None'  # (6,) [N m] in the controller's joints order (None: no topic)


class Record(NamedTuple):
    out: object  # ServoOutput
    goal_seq: int
    obstacles: int


class Answer(NamedTuple):
    json: str


GOAL_DYNAMICS_AGE_S = 1.0
"""[s] dynamics older than this (on the joint states' clock) refuse a goal in real time."""
NO_DYNAMICS_YET = 'goal: no /osc/dynamics received yet (is the parameter node running?)'
"""The answer to a goal that came before the first dynamics: a client may wait for the servo
to track and send it again."""


class Log(NamedTuple):
    level: str
    text: str
    throttle: 'str | None' = None


class Tick(NamedTuple):
    sample: tuple  # (stamp_ns, q [rad], qdot [rad/s])
    dynamics: object  # Dynamics or None


class Wait(NamedTuple):
    start: bool


class ServoLoop:
    """The servo's state between messages and what each input does (module docstring).

    ``authority``: the verdict on /osc/dynamics (``puma_osc.core.authority.Authority``:
    ``intruded``, ``entitled``, ``verdict.reason``), observed by the node.
    """

    def __init__(self, osm: OperationalSpaceModel, cfg: ServoConfig, authority):
        self.osm = osm
        self.cfg = cfg
        self.authority = authority
        self.outputs = EffortOutputs.from_values(cfg.values)
        self.rule = ServoRule(osm, rule_config(cfg))
        self.desk = GoalDesk(osm, cfg.cond_slow, cfg.goal_path_samples,
                             checks=[self._goal_clear_of_obstacles],
                             preconditions=[self._goal_needs_usable_inputs])
        self.obstacle_set = ObstacleSet()
        self.goal_answer = None  # the answer to the goal in force (stall events quote it)
        self.dynamics = DynamicsBuffer()
        self.lockstep = (LockstepSchedule(cfg.parameter_period_ns, cfg.lockstep_start_on_goal,
                                          self.dynamics) if cfg.lockstep else None)
        self.grid = (RealtimeGrid(cfg.period_ns)
                     if not cfg.lockstep and cfg.realtime_trigger == 'joint_state' else None)
        self.changes = ChangeLog()
        self.latest_state = None  # (sample, wall time received [s])
        self.state_problem = None  # why the last joint state was ignored, until one is used
        self.last_q = None
        self.plane_y = None
        self.last_stamp = None
        self.clock_ns = None  # lockstep: the newest /clock [ns]
        self.ticks = 0  # ticks that published a torque
        self.skipped_ticks = 0  # timer ticks with no new joint state

    def configure(self, cfg: ServoConfig):
        """A live change of the parameters, from the next tick."""
        self.cfg = cfg
        self.rule.configure(rule_config(cfg))
        self.desk.cond_limit, self.desk.path_samples = cfg.cond_slow, cfg.goal_path_samples

    # -- inputs ---------------------------------------------------------------------------

    def on_dynamics(self, dyn) -> list:
        """An authorised evaluation of the parameter level (``Dynamics``)."""
        if dyn.p.size != self.osm.m:
            return [Log('warning', f'rejected /osc/dynamics: /osc/dynamics has m = '
                        f'{dyn.p.size}, the servo needs {self.osm.m} ({self.osm.coords})',
                        'bad_dynamics')]
        if self.lockstep is None:
            self.dynamics.add(dyn)
            return []
        return self._schedule(self.lockstep.on_dynamics(dyn))

    def bad_state(self, problem: str) -> list:
        """A /joint_states message that is no valid state (``problem``: why)."""
        self.state_problem = problem
        return [Log('warning', f'ignored /joint_states: {problem}', 'bad_state')]

    def on_state(self, sample: tuple, now_s: float) -> list:
        """A joint state (stamp_ns, q [rad], qdot [rad/s]) received at wall time ``now_s``."""
        self.latest_state = (sample, now_s)
        if self.lockstep is not None:
            return self._schedule(self.lockstep.on_state(sample[0], sample))
        if self.grid is not None and self.grid.offer(sample[0]):
            return [Tick(sample, self.dynamics.latest)]
        return []

    def on_clock(self, stamp_ns: int):
        """Lockstep: the sim's /clock (the tick it waits on) [ns]; the ages are measured on it."""
        self.clock_ns = stamp_ns

    def age_ns(self, stamp_ns: int, now_ns: 'int | None') -> int:
        """The age [ns] of the joint state stamped ``stamp_ns`` at ``now_ns``, the ROS clock
        (real time; lockstep measures on the newest /clock); 0 without a clock."""
        if self.lockstep is not None:
            now_ns = self.clock_ns
        return max(now_ns - stamp_ns, 0) if now_ns is not None else 0

    def published(self, stamp_ns: int, now_ns: 'int | None') -> int:
        """The torque answering the joint state of ``stamp_ns`` went out at ``now_ns`` (as
        ``age_ns``): its age then, the servo's compute included, is a measured delay of the
        loop; returned [ns]."""
        age = self.age_ns(stamp_ns, now_ns)
        if self.rule.delay is not None:
            self.rule.delay.offer(stamp_ns, age)
        return age

    def on_goal(self, stamp_ns: int, frame_id: str, position, quaternion) -> list:
        """A goal pose (position [m], quaternion x, y, z, w) in ``frame_id``."""
        answer, new = self.desk.receive(stamp_ns, frame_id, position, quaternion, self.last_q,
                                        self.plane_y)
        actions = []
        if new:
            if answer.accepted:
                self.goal_answer = answer
                self.rule.reset()
                actions.append(Log('info', f'goal {answer.goal_seq} accepted: x = '
                                           f'{np.round(self.desk.x_goal, 5)}'))
            else:
                actions.append(Log('warning', f'goal rejected: {answer.reason}'))
        actions.append(Answer(answer.to_json()))
        if new and answer.accepted and self.lockstep is not None:
            actions += self._schedule(self.lockstep.on_goal_accepted())
        return actions

    def on_obstacles(self, markers) -> list:
        """A whole obstacle set (``obstacle_set.MarkerData`` list) received."""
        now = self.last_stamp if self.last_stamp is not None else 0
        before = len(self.obstacle_set)
        try:
            self.obstacle_set.receive(markers, now)
        except InvalidInputError as e:
            return self.refuse_obstacles(e)
        return self._obstacles_changed(before)

    def refuse_obstacles(self, error) -> list:
        """A /osc/obstacles message that was refused (``error``: why)."""
        return [Log('warning', f'rejected /osc/obstacles: {error}; the '
                               f'{len(self.obstacle_set)} obstacle(s) in force stay')]

    # -- timers ---------------------------------------------------------------------------

    def on_timer(self, now_s: float) -> list:
        """The real-time wall timer: hold when the joint states stopped; with the timer
        trigger, tick on the latest sample unless it was ticked on already."""
        if self.latest_state is None:
            return []
        sample, received = self.latest_state
        if now_s - received > self.cfg.state_timeout_s:
            out = self.rule.hold_without_state(
                Status.HOLD_NO_DATA, f'no joint state for more than '
                f'{self.cfg.state_timeout_s * 1e3:g} ms', sample[0], self.desk.x_goal)
            self.last_stamp = out.stamp_ns
            return self._record(out, now_s)
        if self.grid is not None:
            return []  # the joint states trigger the ticks; this timer watches for silence
        if sample[0] == self.last_stamp and self.rule.status == Status.TRACKING:
            # No new sample since the last tick (the sim lags): the sim holds the last command;
            # stepping the law again on the same sample would integrate time that did not pass.
            self.skipped_ticks += 1
            return []
        return [Tick(sample, self.dynamics.latest)]

    def on_wait_timeout(self) -> list:
        """Lockstep: the wall-clock wait for a tick's dynamics ran out."""
        return self._schedule(self.lockstep.on_wait_timeout())

    def on_lockstep_watch(self, now_s: float) -> list:
        """Lockstep has no servo timer: say once when the joint states stop (sim gone)."""
        if self.latest_state is None:
            return []
        silent = now_s - self.latest_state[1]
        if silent > self.cfg.lockstep_state_timeout_s and \
                self.rule.status != Status.HOLD_NO_DATA:
            self.rule.status = Status.HOLD_NO_DATA
            return [Log('warning', f'holding ({Status.HOLD_NO_DATA.label}): no joint state for '
                                   f'{silent:.1f} s (wall) - is the sim running?')]
        return []

    def flush_changes(self, now_s: float) -> list:
        """The state changes the change log held back, now due."""
        return [Log(level, text) for level, text in self.changes.flush(now_s)]

    # -- the tick -------------------------------------------------------------------------

    def tick(self, sample: tuple, dyn, now_s: float, now_ns: 'int | None' = None) -> list:
        """One tick on a joint-state sample (stamp_ns, q [rad], qdot [rad/s]) with the
        dynamics ``dyn`` (or None); ``now_ns``: the ROS clock now (real time; lockstep uses the
        newest /clock), from which the sample's age is measured (None: age 0)."""
        stamp, q, qdot = sample
        age_ns = self.age_ns(stamp, now_ns)
        if self.authority.intruded:
            return self._hold_unauthorised(stamp, now_s)
        actions = []
        if self.obstacle_set.due(stamp):
            before = len(self.obstacle_set)
            self.obstacle_set.advance(stamp)
            actions += self._obstacles_changed(before)
        try:
            out = self.rule.update(q, qdot, stamp, dyn, self.desk.x_goal, age_ns)
        except InvalidInputError as e:
            # q does not fit the coordinates (planar: held joints off 0): hold, say why once
            self.state_problem = str(e)
            self.last_stamp = stamp
            return actions + self._record(self.rule.hold_without_state(
                Status.HOLD_BAD_STATE, str(e), stamp, self.desk.x_goal), now_s)
        self.state_problem = None
        if not math.isnan(out.cond):
            self.remember(q)
        torque = None
        if out.tau is not None:
            try:
                tau = check_command(out.tau)
            except InvalidInputError as e:  # never sent: a controller would refuse it
                out = self.rule.hold_without_state(Status.HOLD_SINGULAR, str(e), stamp,
                                                   self.desk.x_goal)
            else:
                torque = Torque(stamp, tau, self.outputs.effort(tau))
                actions.append(torque)
                self.ticks += 1
        self.last_stamp = stamp
        if self.lockstep is not None:
            self.lockstep.answered(stamp, torque)
            if out.status == Status.WAITING:
                return actions + self._changes(out, now_s)  # a transport delay: retried
        return actions + self._record(out, now_s)

    def remember(self, q):
        """The configuration goals are checked from, and the plane of motion (planar)."""
        self.last_q = q
        if self.plane_y is None:
            self.plane_y = float(self.osm.tool_position(q)[1])

    # -- internals ------------------------------------------------------------------------

    def _schedule(self, d) -> list:
        """The actions of a decision of the lockstep schedule."""
        if d.kind == 'tick':
            actions = [Wait(False)]
            if d.late:
                actions.append(Log('warning', f'lockstep: no dynamics for the tick after '
                                              f'{self.cfg.lockstep_dynamics_wait_s:g} s; going '
                                              'on with what there is', 'wait'))
            return actions + [Tick(d.state, d.dynamics)]
        if d.kind == 'wait':
            return [Wait(True)]
        if d.kind == 'resend':
            return [d.answer]  # the Torque that answered this stamp
        if d.kind == 'before_goal':
            self.remember(d.state[1])
            if d.first:
                return [Log('info', 'lockstep: waiting for the first goal before tick '
                                    f'{d.state[0] * 1e-9:.3f} s')]
        return []

    def _hold_unauthorised(self, stamp: int, now_s: float) -> list:
        """Command authority: an intruder on /osc/dynamics; hold (no torque) until it left."""
        out = self.rule.hold_without_state(
            Status.HOLD_UNAUTHORISED, f'/osc/dynamics is not from {self.authority.entitled} '
            f'alone ({self.authority.verdict.reason})', stamp, self.desk.x_goal)
        self.last_stamp = stamp
        if self.lockstep is not None:
            self.lockstep.answered(stamp, None)
        return self._record(out, now_s)

    def _changes(self, out, now_s: float) -> list:
        """The rule's state changes (hold, resume), once per change, throttled when they
        flap (``ChangeLog``: a state logged within the period is counted, not repeated)."""
        if out.event is None:
            return []
        line = self.changes.offer('state', out.status, *out.event, now_s)
        return [] if line is None else [Log(*line)]

    def _record(self, out, now_s: float) -> list:
        """The lines, stall event and /osc/state record of a tick's output."""
        actions = self._changes(out, now_s)
        if out.obstacle is not None and out.obstacle.event is not None:
            name, detail = out.obstacle.event
            actions.append(Log('info', f'obstacles: {name}: {detail}'))
            if self.goal_answer is not None:
                actions.append(Answer(stall_event_json(self.goal_answer, out.obstacle.event)))
        actions.append(Record(out, self.desk.goal_seq, len(self.obstacle_set)))
        return actions

    def _obstacles_changed(self, before: int) -> list:
        self.rule.set_obstacles(self.obstacle_set.ordered())
        if len(self.obstacle_set) == before:
            return []
        return [Log('info', f'obstacles: {len(self.obstacle_set)} in force '
                            f'({", ".join(o.label for o in self.obstacle_set.ordered())})')]

    def _goal_needs_usable_inputs(self):
        """GoalDesk check: refuse a goal the servo could not execute now, because it ignores
        the joint states (a joint missing, planar held joints not held), or (real time) it has
        no dynamics or its newest are older than GOAL_DYNAMICS_AGE_S on the joint states'
        clock (the parameter node is gone: a late evaluation only holds a tick), or they come
        from an unauthorised publisher."""
        if self.state_problem is not None:
            raise InvalidInputError(f'goal: the servo ignores the joint states: '
                                    f'{self.state_problem}')
        if self.authority.intruded:
            raise InvalidInputError('goal: the servo refuses /osc/dynamics (not from '
                                    f'{self.cfg.values["dynamics_source"]} alone)')
        if self.lockstep is not None or self.latest_state is None:
            return  # lockstep: the schedule waits for the dynamics of each tick
        dyn, stamp = self.dynamics.latest, self.latest_state[0][0]
        if dyn is None:
            raise InvalidInputError(NO_DYNAMICS_YET)
        age = (stamp - dyn.stamp_ns) * 1e-9
        if age > GOAL_DYNAMICS_AGE_S:
            raise InvalidInputError(f'goal: the newest /osc/dynamics is {age:.1f} s older '
                                    'than the joint state: is the parameter node running?')

    def _goal_clear_of_obstacles(self, x_goal, q_now):
        """GoalDesk check (``obstacles.check_goal``): refuse a goal in or near an obstacle."""
        if self.rule.field is not None and len(self.obstacle_set):
            check_goal(self.rule.field, self.obstacle_set.ordered(), x_goal, q_now,
                       self.desk.path_samples)

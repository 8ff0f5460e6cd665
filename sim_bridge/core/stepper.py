"""What the sim does, without ROS: one object that the ``sim`` node feeds and that steps the
plant, decides the brakes, stamps the samples and keeps the figures.

``SimStepper`` holds the plant, the brakes (``watchdog``), the obstacles, the lockstep
protocol (``lockstep``) or the real-time pacer and inbox (``realtime``), and the counters. The
node converts messages to arrays and hands them over (``command``, ``obstacles``, ``reset``,
``set_payload``, ``intruder``); the stepper publishes and logs through the callables of
``Outputs``, and reads the clocks through them too, so scripted sequences test every path.

Stamps (REP 145, sensor_msgs: ``header.stamp`` is when the sample was acquired): every sample
is stamped with the time of the physics step it samples, the same for /joint_states and
/sim/clearance. Lockstep: t_k = k * control period, sim time. Real time: the ROS time step n
was scheduled at, T_0 + (n - 1) dt plus the lags dropped (``Pacer.step_time_ns``; T_0 the ROS
clock at the first deadline), however late the loop ran it. A lag dropped at an overrun is time
the physics did not run: the stamps jump over it (a gap in the stream, ``dropped_s``), so that
they never trail the ROS clock for the rest of the run (the servo reads the age of a sample from
its stamp). The publication delay (the ROS clock when published minus the stamp: the loop's
lateness, the publication cost) goes into /sim/stats. Obstacles follow the ROS clock, as their
stamps do.

Delay (``command_max_age_s``): a command answers the joint state of its stamp; the age of a
command is the stamp of the physics step applying it minus that stamp (the whole loop: the
sim's publication, the transport, the controller, the transport back). A command already older
than the bound on arrival is refused (``too_old``), and the brakes go on when the command in
force grows older than it (``Brakes.check_age``). The ages go into /sim/stats. Lockstep can
inject delay (``inject_state_delay_s``: each tick publishes the sample of that long before,
stamped with its own time, and waits for the answer to that stamp; ``inject_command_delay_s``:
an answer is applied that long after its tick), so that a loop delay reproduces without load.

Threads (real time): the executor thread calls ``command``, ``obstacles``, ``reset``,
``set_payload``, ``intruder`` and the figures; the physics thread ``realtime_step``. They
meet in the Inbox, the ObstacleWorld and the DelayWindow (each with its lock) and in the log
of brake changes (``ChangeLog``, under the stepper's lock). Lockstep: one thread.
"""

from collections import deque
from dataclasses import dataclass
import threading
from typing import Callable

from puma_osc.core.changes import ChangeLog
from puma_osc.core.errors import InvalidInputError
from puma_osc.core.stamps import NS_PER_S as NS
from sim_bridge.core import lockstep, report
from sim_bridge.core.commands import CommandRejected, RejectLog
from sim_bridge.core.config import LIVE, SimConfig, check_attached_payload, payload_text
from sim_bridge.core.realtime import NO_PAYLOAD, DelayWindow, Inbox, Pacer
from sim_bridge.core.watchdog import Brakes

INFO, WARNING, ERROR = 'info', 'warning', 'error'


@dataclass(frozen=True)
class Outputs:
    """What the stepper needs from its node: publishers, the log and the clocks.

    state(stamp_ns, PlantState): publish a joint state. clearance(stamp_ns, ids, Clearance):
    publish /sim/clearance. clock(stamp_ns): publish /clock (lockstep). log(level, line):
    level one of INFO, WARNING, ERROR. ros_now_ns(): the ROS clock [ns]. wall(): a monotonic
    wall clock [s] (the lockstep waits, the log throttles). perf(): the real-time loop's clock
    [s] (its watchdog, and the gate's figures).
    """

    state: Callable
    clearance: Callable
    clock: Callable
    log: Callable
    ros_now_ns: Callable
    wall: Callable
    perf: Callable


class SimStepper:
    """The sim's logic (module docstring); ``plant`` and ``world`` (an ObstacleWorld on the
    plant) are built by the caller, who closes the plant."""

    def __init__(self, cfg: SimConfig, plant, world, out: Outputs, live: 'dict | None' = None):
        self.cfg = cfg
        self.live = live  # the live parameters' values ({name: value})
        self.plant = plant
        self.world = world
        self.out = out
        self.rejects = RejectLog(cfg.reject_log_period_s)
        self.changes = ChangeLog()
        self._log_lock = threading.Lock()
        self.published = 0
        self.latest_stamp_ns = 0  # of the last sample published (what a stampless command answers)
        self.delays = DelayWindow()
        self.command_ages = DelayWindow()  # [ns] of the commands applied (stamp to step)
        self.t0_wall = out.perf()
        self.reported = report.SimFigures()
        self.gate_opened = cfg.start_subscribers == 0
        if cfg.lockstep:  # watchdog on sim time [ns]
            self.brakes = Brakes(plant, cfg.command_timeout_ns, 'sim', 1.0 / NS,
                                 cfg.command_timeout_s, cfg.command_max_age_ns)
            # injected delays: the samples of the last state_delay_steps steps, the commands
            # waiting to be applied ((apply at [ns], tau, stamp [ns]))
            self.history = deque(maxlen=cfg.state_delay_steps + 1)
            self.queued = deque()
            self.lockstep = lockstep.LockstepProtocol(
                cfg.period_ns, cfg.lockstep_republish_s, cfg.lockstep_timeout_s, out.wall())
        else:  # watchdog on wall time [s]
            self.brakes = Brakes(plant, cfg.command_timeout_s, 'wall', 1.0, cfg.command_timeout_s,
                                 cfg.command_max_age_ns)
            self.pacer = Pacer(cfg.dt_ns / NS, cfg.max_catch_up_s)
            self.inbox = Inbox()
            self._t0_ros_ns = None
        self.payload = None
        if cfg.payload_attached is not None:
            self._apply_payload(cfg.payload_attached)

    # -- the log ----------------------------------------------------------------------------

    def _say(self, level: str, line: 'str | None'):
        if line:
            self.out.log(level, line)

    def _brake_change(self, level: str, line: 'str | None'):
        """A change of the brakes: logged once per change, throttled when they flap."""
        if not line:
            return
        with self._log_lock:
            state = 'on' if line.startswith('brakes on') else 'off'
            said = self.changes.offer('brakes', state, level, line, self.out.wall())
        if said is not None:
            self.out.log(*said)

    def flush_logs(self):
        """Say where the brakes ended after changes that were not logged (periodically)."""
        with self._log_lock:
            lines = self.changes.flush(self.out.wall())
        for level, line in lines:
            self.out.log(level, line)

    # -- the start gate ---------------------------------------------------------------------

    def gate_open(self, matched: Callable) -> bool:
        """True once ``matched()`` (the matched subscriptions of /joint_states) reached
        ``start_subscribers`` (then for ever: the gate only holds the first publication)."""
        if not self.gate_opened:
            n = matched()
            if n >= self.cfg.start_subscribers:
                self.gate_opened = True
                self.restart_figures()
                self.out.log(INFO, f'start gate open: /joint_states has {n} matched '
                                   f'subscriptions (start_subscribers '
                                   f'{self.cfg.start_subscribers}); first publication')
        return self.gate_opened

    def restart_figures(self):
        """The run's wall time starts now."""
        self.t0_wall, self.reported = self.out.perf(), report.SimFigures()

    # -- samples ----------------------------------------------------------------------------

    def publish_state(self, stamp_ns: int, state=None):
        """Publish the plant's sample stamped ``stamp_ns`` (``state``: an older sample of the
        plant, lockstep's injected delay; None: the plant now), and the clearance, if any."""
        self.out.state(stamp_ns, self.plant.state() if state is None else state)
        self.published += 1
        self.latest_stamp_ns = stamp_ns
        if not self.cfg.lockstep:
            self.delays.add(self.out.ros_now_ns() - stamp_ns)
        if len(self.world):
            c, began = self.world.clearance()
            self.out.clearance(stamp_ns, self.world.ids, c)
            if began:
                self.out.log(WARNING, f'contact: the arm touches an obstacle (distance '
                                      f'{c.min_distance * 1e3:.1f} mm, sim time '
                                      f'{stamp_ns / NS:.3f} s)')

    def now_ns(self) -> int:
        """The sim's time [ns]: t_k in lockstep, the ROS clock in real time."""
        return self.lockstep.t_k_ns if self.cfg.lockstep else self.out.ros_now_ns()

    # -- what the node hands over -----------------------------------------------------------

    def obstacles(self, read: Callable):
        """An /osc/obstacles message: ``read()`` gives its markers. A bad one is refused and
        the bodies stay; nothing raises."""
        try:
            now = self.now_ns()
            self.world.receive(read(), now)
            if self.cfg.lockstep:
                self._sync_obstacles(now)
        except InvalidInputError as err:
            self.out.log(WARNING, f'rejected /osc/obstacles: {err}; the '
                                  f'{self.world.in_force()} obstacle(s) in force stay')
        except Exception as err:  # noqa: B902 - deliberately broad
            self.out.log(ERROR, f'/osc/obstacles: {type(err).__name__}: {err}')

    def _sync_obstacles(self, now_ns: int):
        obstacles = self.world.sync(now_ns)
        if obstacles is not None:
            self.out.log(INFO, f'obstacles: {len(obstacles)} collision bodies '
                               f'({", ".join(o.label for o in obstacles)})')

    def command(self, read: Callable, allowed: bool = True):
        """A torque command: ``read()`` gives (tau [N m] in joint order, stamp_ns or None: no
        stamp, it answers the latest sample) or raises CommandRejected. ``allowed``: the
        command authority let it through (refused ones are counted by the guard). Nothing
        raises: a bad command is a counted, throttled rejection, and feeds no watchdog."""
        try:
            if not allowed:
                return
            tau, stamp_ns = read()
            if stamp_ns is None:
                stamp_ns = self.latest_stamp_ns
            if not self.cfg.lockstep:
                self.inbox.offer(tau, stamp_ns, self.out.perf())
            elif self.lockstep.on_command(stamp_ns) == lockstep.ACCEPT:
                now_ns = self.plant.step_count * self.cfg.dt_ns
                if self.cfg.command_delay_steps:
                    self.queued.append((now_ns + self.cfg.command_delay_steps * self.cfg.dt_ns,
                                        tau, stamp_ns))
                else:
                    self._apply(tau, now_ns, stamp_ns, now_ns)
                self.advance()
        except CommandRejected as err:
            self._say(WARNING, self.rejects.note(err.reason, str(err), self.out.wall()))
        except Exception as err:  # noqa: B902 - deliberately broad
            self._say(WARNING, self.rejects.note('error', f'{type(err).__name__}: {err}',
                                                 self.out.wall()))

    def _apply(self, tau, now, stamp_ns: int, step_stamp_ns: int) -> bool:
        """Apply a command answering the joint state of ``stamp_ns`` at the physics step
        stamped ``step_stamp_ns`` (``now``: the watchdog's clock); False if it is older than
        ``command_max_age_s`` (refused, counted, nothing applied)."""
        age = step_stamp_ns - stamp_ns
        if age > self.cfg.command_max_age_ns:
            self._say(WARNING, self.rejects.note(
                'too_old', f'the command answers a joint state {age / 1e6:.1f} ms old '
                f'(command_max_age_s {self.cfg.command_max_age_ns / NS:g} s)', self.out.wall()))
            return False
        self.command_ages.add(age)
        self._brake_change(INFO, self.brakes.apply(tau, now, stamp_ns))
        return True

    def intruder(self):
        """The command authority broke (another publisher): brakes on now (lockstep) or at
        the next physics step (real time)."""
        if self.cfg.lockstep:
            self._brake_change(WARNING, self.brakes.intruder(self.cfg.commander))
        else:
            self.inbox.intruded()

    def reset(self, done: threading.Event):
        """Initial pose, at rest, brakes on; ``done`` is set once the plant is reset (at once
        in lockstep, at the next physics step in real time)."""
        if self.cfg.lockstep:
            self._say(INFO, self.brakes.reset())
            self.history.clear()
            self.queued.clear()
            self.advance()  # the answers to the old tick become stale
            done.set()
        else:
            self.inbox.request_reset(done)

    def set_payload(self, payload: 'tuple | None'):
        """Attach ``payload`` ((mass [kg], com [m], checked by
        ``config.check_attached_payload``)), or release it (None): now in lockstep, at the
        next physics step in real time."""
        if self.cfg.lockstep:
            self._apply_payload(payload)
        else:
            self.inbox.request_payload(NO_PAYLOAD if payload is None else payload)

    def live_change(self, values: dict, check_only: bool = False):
        """A change of the live parameters (``values``: all of them, checked by their table):
        ConfigError refuses it (nothing changed); else it is logged, old and new, and the
        payload set (``set_payload``)."""
        payload = check_attached_payload(values)
        if check_only:
            return
        old = self.live or {}
        changed = [f'{n} {old.get(n)!r} -> {values[n]!r}' for n in LIVE
                   if values[n] != old.get(n)]
        self.out.log(INFO, 'parameters changed: ' + (', '.join(changed) or 'none'))
        self.live = {n: values[n] for n in LIVE}
        self.set_payload(payload)

    def _apply_payload(self, payload: 'tuple | None'):
        before = self.payload
        if payload is None:
            self.plant.release_payload()
        else:
            self.plant.attach_payload(payload[0], payload[1])
        self.payload = payload
        self.out.log(INFO, f'payload attached during the run: {payload_text(before)} -> '
                           f'{payload_text(payload)} (sim time {self.plant.time:.3f} s)')

    # -- lockstep ---------------------------------------------------------------------------

    def publish_tick(self, republish: bool = False):
        """Publish the waiting tick (/clock, joint state); the first time, obstacles follow.
        With an injected state delay the sample is the oldest of the history (the plant's
        state that long before, or the first one), stamped with its own time: the tick then
        waits for the answer to that stamp."""
        t_k = self.lockstep.t_k_ns
        if not republish:
            self._sync_obstacles(t_k)
        self.out.clock(t_k)
        if self.cfg.state_delay_steps:
            self._seed_history()
            stamp_ns, state = self.history[0]
            self.lockstep.expected_ns = stamp_ns
            self.publish_state(stamp_ns, state)
        else:
            self.publish_state(t_k)
        if not republish:
            self.lockstep.published(self.out.wall())

    def advance(self):
        """Apply the held command for one control period and publish the next tick."""
        dt_ns = self.cfg.dt_ns
        if self.cfg.state_delay_steps:
            self._seed_history()  # after a reset: the plant's state at its new start
        for _ in range(self.cfg.steps_per_tick):
            now_ns = self.plant.step_count * dt_ns
            while self.queued and self.queued[0][0] <= now_ns:  # injected command delay
                _, tau, stamp_ns = self.queued.popleft()
                self._apply(tau, now_ns, stamp_ns, now_ns)
            self._brake_change(WARNING, self.brakes.check(now_ns))
            self._brake_change(WARNING, self.brakes.check_age(now_ns))
            self.plant.step()
            if self.cfg.state_delay_steps:
                self.history.append((now_ns + dt_ns, self.plant.state()))
        self.lockstep.advance()
        self.publish_tick()

    def _seed_history(self):
        """Injected state delay: an empty history (the start, a reset) starts with the plant's
        state now, stamped with its step's time."""
        if not self.history:
            self.history.append((self.plant.step_count * self.cfg.dt_ns, self.plant.state()))

    def lockstep_timer(self, matched: Callable):
        """The lockstep wall timer: behind the gate, publish the first tick once it opens;
        then advance after a time-out, or re-publish the waiting tick."""
        if not self.gate_opened:
            if self.gate_open(matched):
                self.publish_tick()
            return
        event = self.lockstep.on_timer(self.out.wall())
        if event == lockstep.ADVANCE:
            if self.lockstep.timeout_worth_logging:
                self.out.log(WARNING, f'lockstep: no answer to tick {self.lockstep.tick} (t = '
                                      f'{self.lockstep.t_k_ns / NS:.3f} s) for '
                                      f'{self.cfg.lockstep_timeout_s:g} s: advancing with the '
                                      f'held command ({self.lockstep.timeouts} such advances '
                                      'so far)')
            self.advance()
        elif event == lockstep.REPUBLISH:
            self.publish_tick(republish=True)

    # -- real time --------------------------------------------------------------------------

    def start_realtime(self, now: float):
        """The first physics step is due at ``now`` [s, perf()]; the ROS clock now is T_0."""
        self.pacer.start(now)
        self._t0_ros_ns = self.out.ros_now_ns()

    def run_realtime(self, running: Callable, sleep: Callable):
        """The physics thread's loop while ``running()``: sleep until a step is due, take it.
        An error in a step is logged (at most once a second, with the count) and the loop goes
        on."""
        self.start_realtime(self.out.perf())
        while running():
            now = self.out.perf()
            wait = self.pacer.due(now)
            if wait > 0.0:
                sleep(wait)
                continue
            try:
                self.realtime_step(now)
            except Exception as err:  # noqa: B902 - the loop must survive, say why
                if not running():
                    break  # shutting down: the publishers are gone
                with self._log_lock:
                    said = self.changes.offer('physics_error', type(err).__name__, ERROR,
                                              f'physics step: {type(err).__name__}: {err}',
                                              self.out.wall())
                if said is not None:
                    self.out.log(*said)

    def step_stamp_ns(self) -> int:
        """T_0 + (n - 1) dt [ns], n the step just counted by the pacer: the stamp of its
        sample."""
        return self._t0_ros_ns + self.pacer.step_time_ns

    def realtime_step(self, now: float):
        """One physics step at ``now`` [s, perf()], due by the pacer: take what the executor
        handed over, check the watchdog, step, publish every ``publish_every`` steps."""
        stamp_ns = self.step_stamp_ns()
        taken = self.inbox.take()
        if taken.reset is not None:
            self._say(INFO, self.brakes.reset())
            self.inbox.reset_done(stamp_ns)  # commands answering older samples are stale
            taken.reset.set()
        elif taken.command is not None:
            tau, received, cmd_stamp_ns = taken.command
            self._apply(tau, received, cmd_stamp_ns, stamp_ns)
        if taken.payload is not None:
            self._apply_payload(None if taken.payload == NO_PAYLOAD else taken.payload)
        if taken.intruder:  # after a command taken before the intrusion was seen
            self._brake_change(WARNING, self.brakes.intruder(self.cfg.commander))
        if self.world.may_change():
            self._sync_obstacles(self.out.ros_now_ns())
        self._brake_change(WARNING, self.brakes.check(now))
        self._brake_change(WARNING, self.brakes.check_age(stamp_ns))
        self.plant.step()
        if self.pacer.steps % self.cfg.publish_every == 0:
            self.publish_state(stamp_ns)

    # -- figures ----------------------------------------------------------------------------

    def figures(self, window: bool = False, authority_refused: int = 0) -> report.SimFigures:
        """The counters now; ``window``: the largest lag and the publication delays since
        the last window (a /sim/stats record), else the run's largest lag."""
        ls = self.cfg.lockstep
        src = self.lockstep if ls else self.inbox
        p = None if ls else self.pacer
        lag = 0.0 if ls else (p.take_window() if window else p.max_lag_s)
        delay = self.delays.take() if window and not ls else (0.0, 0.0)
        age = self.command_ages.take() if window else (0.0, 0.0)
        return report.SimFigures(
            overruns=p.overruns if p else 0, dropped_s=p.dropped_s if p else 0.0,
            late_steps=p.late if p else 0, max_lag_s=lag,
            watchdog_trips=self.brakes.watchdog.trips, brakes_on=self.brakes.watchdog.brakes_on,
            sim_time_s=(self.lockstep.t_k_ns if ls else p.steps * self.cfg.dt_ns) / NS,
            wall_s=self.out.perf() - self.t0_wall, joint_states=self.published,
            commands_accepted=src.accepted, commands_stale=src.stale,
            commands_rejected=self.rejects.total, commands_refused=authority_refused,
            commands_clipped=self.plant.commands_clipped,
            lockstep_timeouts=self.lockstep.timeouts if ls else 0,
            lockstep_republished=self.lockstep.republished if ls else 0,
            publish_delay_p50_ms=delay[0], publish_delay_max_ms=delay[1],
            command_age_p50_ms=age[0], command_age_max_ms=age[1],
            commands_too_old=self.rejects.counts.get('too_old', 0),
            age_trips=self.brakes.age_trips)

    def counters(self, f: report.SimFigures) -> str:
        return report.counters_text(f, self.rejects.summary(), self.plant.clip_count.tolist())

    def status_line(self, authority_refused: int) -> str:
        """The periodic log line (rates since the last one)."""
        f = self.figures(authority_refused=authority_refused)
        line = report.status_line(self.cfg.lockstep, f, self.reported, self.counters(f),
                                  self.cfg.period_ns)
        self.reported = f
        return line

    def summary_line(self, authority_refused: int) -> str:
        """The log line at shutdown, over the whole run."""
        f = self.figures(authority_refused=authority_refused)
        return report.summary_line(self.cfg.lockstep, f, self.counters(f), self.cfg.period_ns)

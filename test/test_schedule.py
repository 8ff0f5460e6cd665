"""The servo's schedules on scripted message sequences, without ROS (jitter, gaps, stamps
going back; dynamics late, early, twice or never; re-sends; start on the first goal)."""

from dataclasses import dataclass

import numpy as np
import pytest

from puma_osc.control.schedule import (
    KEEP_DYNAMICS,
    TRIGGER_SLACK_NS,
    DynamicsBuffer,
    LockstepSchedule,
    RealtimeGrid,
)

pytestmark = pytest.mark.pure

MS = 1_000_000
TICK = 10 * MS  # servo period
PARAM = 20 * MS  # parameter period (50 Hz)


@dataclass(frozen=True)
class Dyn:
    stamp_ns: int


def ticks_of(grid: RealtimeGrid, stamps):
    return [s for s in stamps if grid.offer(s)]


# -- realtime grid ----------------------------------------------------------------------------

def test_one_tick_per_period_on_the_stamp_grid():
    """1 kHz samples for 1 s from t0: ticks at t0, t0 + 10 ms, ... (100 of them)."""
    t0 = 1_700_000_000 * 10**9 + 123 * MS
    assert ticks_of(RealtimeGrid(TICK), [t0 + k * MS for k in range(1000)]) == \
        [t0 + 10 * k * MS for k in range(100)]


def test_stamp_jitter_within_half_a_sample_keeps_the_grid():
    """Samples +-0.4 ms off their millisecond still give one tick per 10 ms, none doubled."""
    rng = np.random.default_rng(3)
    t0 = 5 * 10**9
    stamps = [t0 + k * MS + int(rng.uniform(-0.4, 0.4) * MS) if k else t0 for k in range(500)]
    ticks = np.array(ticks_of(RealtimeGrid(TICK), stamps))
    assert len(ticks) == 50
    assert np.all(np.abs(np.diff(ticks) - TICK) <= 0.8 * MS + 1)
    assert TRIGGER_SLACK_NS < MS  # a sample half a millisecond early is the boundary's


def test_a_gap_resynchronises_and_stamps_going_back_restart():
    """A 55 ms gap: the next sample ticks and the grid restarts there; a sim restarted with
    earlier stamps is followed too."""
    grid = RealtimeGrid(TICK)
    t0 = 10**10
    got = ticks_of(grid, [t0 + k * MS for k in range(21)])
    got += ticks_of(grid, [t0 + (75 + k) * MS for k in range(21)])
    assert got == [t0 + d * MS for d in (0, 10, 20, 75, 85, 95)]
    t1 = t0 - 10**9
    assert ticks_of(grid, [t1 + k * MS for k in range(11)]) == [t1, t1 + TICK]


def test_a_stamp_slightly_back_is_not_a_restart():
    """A sample a little older than the last tick (reordered delivery) takes no tick."""
    grid = RealtimeGrid(TICK)
    assert grid.offer(10**10) and not grid.offer(10**10 - 3 * MS)
    assert grid.offer(10**10 + TICK)


# -- dynamics buffer --------------------------------------------------------------------------

def test_the_buffer_keeps_the_last_few_and_finds_the_newest_older_one():
    """At most KEEP_DYNAMICS evaluations; ``at_or_before`` is the newest not after a stamp;
    ``latest`` never goes back when an old evaluation arrives late."""
    buf = DynamicsBuffer()
    for k in range(KEEP_DYNAMICS + 3):
        buf.add(Dyn(k * PARAM))
    assert len(buf.by_stamp) == KEEP_DYNAMICS and min(buf.by_stamp) == 3 * PARAM
    assert buf.at_or_before(5 * PARAM + 5 * MS).stamp_ns == 5 * PARAM
    assert buf.at_or_before(2 * PARAM) is None
    buf.add(Dyn(4 * PARAM))
    assert buf.latest.stamp_ns == (KEEP_DYNAMICS + 2) * PARAM


# -- lockstep -------------------------------------------------------------------------------

def test_the_tick_uses_the_latest_parameter_tick_not_after_it():
    """At t = 30 ms (parameter ticks at 0, 20, 40 ms) the tick waits for the dynamics of 20 ms,
    not those of 0 ms it already has."""
    s = LockstepSchedule(PARAM)
    s.on_dynamics(Dyn(0))
    assert s.on_state(30 * MS, 'q30').kind == 'wait'
    assert s.on_dynamics(Dyn(0)).kind == 'none'  # twice: nothing new
    d = s.on_dynamics(Dyn(20 * MS))
    assert (d.kind, d.state, d.dynamics.stamp_ns) == ('tick', 'q30', 20 * MS)


def test_dynamics_early_tick_at_once():
    """Dynamics that came before the state: the state ticks immediately with them."""
    s = LockstepSchedule(PARAM)
    s.on_dynamics(Dyn(20 * MS))
    d = s.on_state(20 * MS, 'q')
    assert d.kind == 'tick' and d.dynamics.stamp_ns == 20 * MS and not d.late


def test_dynamics_never_came_the_wait_times_out_with_what_there_is():
    """No dynamics for the tick: after the wait, the newest older one (or None) is used."""
    s = LockstepSchedule(PARAM)
    assert s.on_state(0, 'q0').kind == 'wait'
    d = s.on_wait_timeout()
    assert d.kind == 'tick' and d.dynamics is None and d.late
    s.answered(0, None)
    s.on_dynamics(Dyn(0))
    assert s.on_state(20 * MS, 'q20').kind == 'wait'
    d = s.on_wait_timeout()
    assert d.dynamics.stamp_ns == 0 and d.late
    assert s.on_wait_timeout().kind == 'none'  # nothing pending any more


def test_a_state_seen_again_is_answered_again_and_a_held_tick_is_retried():
    """The sim re-publishes a state while it waits: an answered stamp gets the same answer; a
    stamp the servo held on is ticked again; an older stamp is stale; the same pending stamp
    twice waits once."""
    s = LockstepSchedule(PARAM)
    s.on_dynamics(Dyn(0))
    assert s.on_state(0, 'q0').kind == 'tick'
    s.answered(0, 'torque0')
    d = s.on_state(0, 'q0')
    assert (d.kind, d.answer) == ('resend', 'torque0')
    assert s.on_state(10 * MS, 'q10').kind == 'tick'
    s.answered(10 * MS, None)  # held (e.g. waiting)
    assert s.on_state(10 * MS, 'q10').kind == 'tick'  # retried
    assert s.on_state(0, 'q0').kind == 'none'  # stale
    assert s.on_state(20 * MS, 'q20').kind == 'wait'
    assert s.on_state(20 * MS, 'q20').kind == 'none'  # already waiting


def test_a_different_evaluation_does_not_release_the_pending_tick():
    """Only the evaluation the pending tick needs releases it (an early next one is stored)."""
    s = LockstepSchedule(PARAM)
    assert s.on_state(20 * MS, 'q20').kind == 'wait'
    assert s.on_dynamics(Dyn(40 * MS)).kind == 'none'
    assert s.on_dynamics(Dyn(20 * MS)).kind == 'tick'


def test_start_on_goal_answers_nothing_before_the_first_goal():
    """With start_on_goal the states before the first goal are kept, not answered; the first
    accepted goal ticks the state the sim waits on; later goals change nothing here."""
    s = LockstepSchedule(PARAM, start_on_goal=True)
    s.on_dynamics(Dyn(0))
    first = s.on_state(0, 'q0')
    assert first.kind == 'before_goal' and first.first
    again = s.on_state(0, 'q0 again')
    assert again.kind == 'before_goal' and not again.first
    d = s.on_goal_accepted()
    assert (d.kind, d.state) == ('tick', 'q0 again')
    assert s.on_goal_accepted().kind == 'none'


def test_without_start_on_goal_the_first_state_ticks():
    """By default the first state is answered whether or not a goal came."""
    s = LockstepSchedule(PARAM)
    s.on_dynamics(Dyn(0))
    assert s.on_state(0, 'q0').kind == 'tick'
    assert s.on_goal_accepted().kind == 'none'

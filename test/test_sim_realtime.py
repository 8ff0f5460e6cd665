"""Real-time pacing and the thread hand-over (sim_bridge.core.realtime), scripted clocks."""

import threading

import pytest

from sim_bridge.core.commands import CommandRejected
from sim_bridge.core.realtime import Inbox, Pacer

pytestmark = pytest.mark.pure

DT = 0.001


def test_on_time_steps_sleep_to_each_deadline():
    """Called early it says how long to sleep; at the deadline it steps and moves it by dt."""
    p = Pacer(DT, 0.02)
    p.start(10.0)
    assert p.due(10.0) == 0.0 and p.steps == 1
    assert p.due(10.0004) == pytest.approx(0.0006)
    assert p.due(10.001) == 0.0 and p.due(10.002) == 0.0
    assert (p.steps, p.late, p.overruns) == (3, 0, 0)


def test_a_late_loop_catches_up_and_a_very_late_one_drops_the_lag():
    """Late by more than dt: caught up (late steps counted, the next deadline still on the
    grid); by more than max_catch_up_s: an overrun, the lag dropped, the grid restarts."""
    p = Pacer(DT, 0.02)
    p.start(0.0)
    p.due(0.0)
    assert p.due(0.005) == 0.0  # 4 ms late
    assert p.late == 1 and p.next_t == pytest.approx(0.002)
    for _ in range(3):  # caught up at once: each step is due
        assert p.due(0.005) == 0.0
    assert p.due(0.005) == 0.0  # the deadline 0.005 itself
    assert p.due(0.0055) > 0.0
    assert p.due(0.1) == 0.0  # 94 ms late: dropped
    assert p.overruns == 1 and p.dropped_s == pytest.approx(0.094)
    assert p.next_t == pytest.approx(0.101)
    assert p.max_lag_s == pytest.approx(0.094)


def test_the_window_lag_is_the_largest_since_the_last_take():
    """take_window gives the largest lag since the previous call, then 0."""
    p = Pacer(DT, 0.02)
    p.start(0.0)
    p.due(0.003)
    assert p.take_window() == pytest.approx(0.003)
    assert p.take_window() == 0.0
    assert p.max_lag_s == pytest.approx(0.003)


def test_the_inbox_hands_over_the_newest_command_once():
    """Two offers before a take: the newer wins; a take empties it; stamps must not go back."""
    box = Inbox()
    assert box.offer('a', 10, 1.0) and box.offer('b', 20, 2.0)
    assert box.take().command == ('b', 2.0, 20)
    assert box.take().command is None
    with pytest.raises(CommandRejected) as err:
        box.offer('c', 15, 3.0)
    assert err.value.reason == 'stamp_backwards'
    assert box.accepted == 2


def test_a_reset_drops_the_waiting_command_and_makes_older_stamps_stale():
    """After reset_done(t) a command stamped before t is stale, not rejected."""
    box = Inbox()
    done = threading.Event()
    box.offer('a', 10, 1.0)
    box.request_reset(done)
    taken = box.take()
    assert taken.reset is done and taken.command == ('a', 1.0, 10)
    box.offer('b', 30, 2.0)
    box.reset_done(50)
    assert box.take().command is None
    assert box.offer('c', 40, 3.0) is False and box.stale == 1
    assert box.offer('d', 50, 3.0) is True


def test_an_intruder_drops_the_waiting_command_and_asks_for_the_brakes():
    """intruded(): the next take has no command and the intruder flag, once."""
    box = Inbox()
    box.offer('a', 10, 1.0)
    box.intruded()
    taken = box.take()
    assert taken.command is None and taken.intruder
    assert not box.take().intruder

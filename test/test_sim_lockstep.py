"""The sim's lockstep protocol (sim_bridge.core.lockstep) driven by scripted event sequences."""

import pytest

from sim_bridge.core.commands import CommandRejected
from sim_bridge.core.lockstep import ACCEPT, ADVANCE, REPUBLISH, STALE, LockstepProtocol

pytestmark = pytest.mark.pure

PERIOD_NS = 10_000_000


def protocol(now=0.0) -> LockstepProtocol:
    p = LockstepProtocol(PERIOD_NS, republish_s=0.1, timeout_s=1.0, now=now)
    p.published(now)
    return p


def test_the_answer_to_the_waiting_tick_is_accepted_older_ones_are_stale():
    """t_k = k * period; the stamp t_k is accepted, an older one is stale and counted."""
    p = protocol()
    assert p.on_command(0) == ACCEPT
    p.advance()
    assert p.t_k_ns == PERIOD_NS
    assert p.on_command(0) == STALE  # a late answer to tick 0
    assert p.on_command(PERIOD_NS) == ACCEPT
    assert (p.accepted, p.stale) == (2, 1)


def test_a_stamp_of_no_published_tick_is_rejected_and_changes_nothing():
    """A stamp newer than t_k answers nothing: CommandRejected 'stamp_future', not started."""
    p = protocol()
    with pytest.raises(CommandRejected) as err:
        p.on_command(PERIOD_NS // 2)
    assert err.value.reason == 'stamp_future' and 'waiting for 0.000000000 s' in str(err.value)
    assert p.tick == 0 and not p.started and p.accepted == 0


def test_before_the_first_answer_it_waits_for_ever_republishing():
    """No time-out before a controller answered: only re-publications, every republish_s."""
    p = protocol()
    events = [p.on_timer(t) for t in (0.05, 0.1, 0.15, 0.2, 5.0, 100.0)]
    assert events == [None, REPUBLISH, None, REPUBLISH, REPUBLISH, REPUBLISH]
    assert p.timeouts == 0 and p.republished == 4 and p.tick == 0


def test_once_answered_a_silent_tick_advances_after_the_timeout():
    """After the first answer, timeout_s without one gives ADVANCE (counted); re-publishing
    does not restart the wait; the wait of the next tick starts when it is published."""
    p = protocol()
    p.on_command(0)
    p.advance()
    p.published(1.0)
    assert [p.on_timer(t) for t in (1.05, 1.1, 1.95)] == [None, REPUBLISH, REPUBLISH]
    assert p.on_timer(2.0) == ADVANCE and p.timeouts == 1 and p.timeout_worth_logging
    p.advance()
    p.published(2.0)
    assert p.on_timer(2.05) is None and p.on_timer(3.0) == ADVANCE
    assert p.timeouts == 2 and not p.timeout_worth_logging and p.tick == 2


def test_only_the_first_and_every_hundredth_timeout_is_worth_a_log_line():
    """Timeouts 1, 100, 200 are logged; 2..99 are not."""
    p = protocol()
    p.on_command(0)
    logged = []
    for k in range(1, 201):
        t = float(k) * 2.0
        assert p.on_timer(t) == ADVANCE
        p.advance()
        p.published(t)
        if p.timeout_worth_logging:
            logged.append(p.timeouts)
    assert logged == [1, 100, 200]

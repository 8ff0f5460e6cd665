"""The sim's brakes and watchdog (sim_bridge.core.watchdog) with scripted command times."""

import numpy as np
import pytest

from sim_bridge.core.watchdog import Brakes, Watchdog

pytestmark = pytest.mark.pure


def test_brakes_are_on_until_the_first_valid_command():
    """At start the brakes are on, the watchdog has nothing to time; a command releases."""
    w = Watchdog(50)
    assert w.brakes_on and w.check(10**9) is None
    assert w.command(0) is True and not w.brakes_on
    assert w.command(10) is False  # already released


def test_the_watchdog_trips_at_the_timeout_once_and_a_command_releases():
    """Age >= timeout trips once (counted, the age returned); not again while braked."""
    w = Watchdog(50)
    w.command(100)
    assert [w.check(t) for t in (100, 140, 149)] == [None, None, None]
    assert w.check(150) == 50 and w.brakes_on and w.trips == 1
    assert w.check(400) is None and w.trips == 1
    assert w.command(400) is True and w.check(449) is None and w.check(450) == 50
    assert w.trips == 2


def test_reset_and_the_authority_engage_without_a_trip():
    """engage() puts the brakes on (True if they were off) and counts no trip."""
    w = Watchdog(0.05)
    w.command(0.0)
    assert w.engage() is True and w.engage() is False
    assert w.trips == 0 and w.check(10.0) is None


class FakePlant:
    """What Brakes calls on a plant, recorded."""

    def __init__(self):
        self.calls = []
        self.time = 1.25

    def set_command(self, tau):
        self.calls.append(('command', tuple(tau)))

    def release_brakes(self):
        self.calls.append(('release',))

    def engage_brakes(self):
        self.calls.append(('engage',))

    def reset(self):
        self.calls.append(('reset',))


def test_brakes_drive_the_plant_and_say_what_happened():
    """A command is held and releases the plant's brakes (said once); the trip engages them
    with the age in seconds; an intruder is said only while the brakes were off."""
    plant = FakePlant()
    b = Brakes(plant, 50_000_000, 'sim', 1e-9, 0.05)
    assert 'brakes released' in b.apply(np.ones(6), 0)
    assert b.apply(np.zeros(6), 10_000_000) is None
    line = b.check(60_000_000)
    assert line.startswith('brakes on: no valid command for 0.050 s') and '(sim' not in line
    assert 'sim time)' in line
    assert b.intruder('/servo') is None  # already on
    b.apply(np.zeros(6), 70_000_000)
    assert '/servo alone' in b.intruder('/servo')
    assert b.reset().startswith('reset: initial pose')
    assert [c[0] for c in plant.calls] == ['command', 'release', 'command', 'engage', 'command',
                                          'release', 'engage', 'reset']

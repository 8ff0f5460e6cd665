"""The sim's bound on the age of a command and lockstep's injected delays (a PyBullet plant,
scripted sequences, no ROS): sim_bridge.core.stepper, watchdog.Brakes.check_age."""

import numpy as np
import pytest
import test_sim_stepper
from test_sim_stepper import PERIOD_NS, T0_ROS_NS, _gravity_tau  # noqa: F401

from puma_osc.core.errors import ConfigError
from puma_osc.core.params import defaults
from sim_bridge.core.config import SIM_PARAMETERS, make_sim_config

pytestmark = pytest.mark.pure

MS = 1_000_000
make = test_sim_stepper.make  # the stepper's fixture: a sim on a scripted transport


def _q(state) -> np.ndarray:
    return np.asarray(state.q, dtype=float)


def test_an_injected_state_delay_publishes_older_samples_stamped_with_their_own_time(make):
    """inject_state_delay_s 20 ms at a 10 ms period: each tick publishes the sample of 20 ms
    before (the first one until there is one), stamped with its own time, and waits for the
    answer to that stamp; /clock stays on the ticks."""
    sim, s = make(clock_mode='lockstep', inject_state_delay_s=0.02)
    sim.publish_tick()
    tau = _gravity_tau(sim) * 0.0  # no gravity compensation: the arm falls and moves
    for _ in range(5):
        sim.command(lambda: (tau, s.states[-1][0]))
    assert s.clocks == [k * PERIOD_NS for k in range(6)]
    assert [st for st, _ in s.states] == [0, 0, 0, 1 * PERIOD_NS, 2 * PERIOD_NS, 3 * PERIOD_NS]
    # the sample stamped 10 ms is the plant's state at 10 ms: the same as a run without delay
    ref, r = make(clock_mode='lockstep')
    ref.publish_tick()
    ref.command(lambda: (tau, 0))
    assert np.array_equal(_q(s.states[3][1]), _q(r.states[1][1]))
    assert not np.array_equal(_q(s.states[5][1]), _q(s.states[4][1]))  # it moves
    assert sim.lockstep.stale == 0


def test_an_injected_command_delay_applies_each_answer_that_long_after_its_tick(make):
    """inject_command_delay_s 20 ms: the brakes stay on for the first 20 ms of sim time (no
    answer applied yet), then each answer acts 20 ms after its tick; /sim/stats says 20 ms."""
    sim, s = make(clock_mode='lockstep', inject_command_delay_s=0.02)
    sim.publish_tick()
    tau = _gravity_tau(sim)
    for _ in range(2):
        sim.command(lambda: (tau, s.states[-1][0]))
    assert not s.said('brakes released') and sim.brakes.watchdog.brakes_on
    sim.command(lambda: (tau, s.states[-1][0]))
    assert s.said('brakes released by a valid command (sim time 0.020 s)')
    f = sim.figures(window=True)
    assert f.command_age_p50_ms == pytest.approx(20.0) and f.command_age_max_ms == 20.0


def test_the_command_in_force_older_than_the_bound_puts_the_brakes_on(make):
    """Real time: a command answering a sample 30 ms old is applied under a 50 ms bound, then
    the brakes go on once the command in force is older than 50 ms (the watchdog's 100 ms
    has not run out), with the reason; a command older than the bound on arrival is refused
    (too_old) and releases nothing."""
    sim, s = make(command_max_age_s=0.05, command_timeout_s=0.1)
    sim.start_realtime(s.perf_s)
    tau = _gravity_tau(sim)
    for n in range(40):
        s.perf_s = 50.0 + n * 1e-3
        s.ros_ns = T0_ROS_NS + n * MS
        if n == 0:  # stamped 30 ms before the first step
            sim.command(lambda: (tau, T0_ROS_NS - 30 * MS))
        assert sim.pacer.due(s.perf_s) == 0.0
        sim.realtime_step(s.perf_s)
    released = s.said('brakes released')
    on = s.said('brakes on: the command in force answers a joint state')
    assert released and len(on) == 1 and '51.0 ms old' in on[0]
    assert sim.brakes.age_trips == 1 and sim.brakes.watchdog.trips == 0
    sim.command(lambda: (tau, T0_ROS_NS - 30 * MS + 1))  # 69 ms old at the next step
    s.perf_s += 1e-3
    assert sim.pacer.due(s.perf_s) == 0.0
    sim.realtime_step(s.perf_s)
    assert sim.rejects.counts['too_old'] == 1 and s.said('rejected command (too_old)')
    assert sim.brakes.watchdog.brakes_on
    f = sim.figures(window=True)
    assert f.commands_too_old == 1 and f.age_trips == 1
    assert f.command_age_max_ms == pytest.approx(30.0)


def test_the_delays_are_checked_against_the_clock_mode_and_the_bound():
    """Injected delays are lockstep only and whole physics steps, a joint-state delay whole
    control periods (its samples stay on the tick grid: half a 10 ms period would stamp every
    sample off the grid the parameter level evaluates, and the servo would wait for dynamics
    that never come); in lockstep the bound must exceed what a command is held for (a period
    plus the injected delays)."""
    base = {**defaults(SIM_PARAMETERS), 'clock_mode': 'lockstep'}
    assert make_sim_config({**base, 'inject_state_delay_s': 0.02}).state_delay_steps == 20
    with pytest.raises(ConfigError, match='whole number of physics steps'):
        make_sim_config({**base, 'inject_state_delay_s': 0.0205})
    with pytest.raises(ConfigError, match='whole number of control periods'):
        make_sim_config({**base, 'inject_state_delay_s': 0.005})
    fast = {**base, 'control_period_s': 0.001}
    assert make_sim_config({**fast, 'inject_state_delay_s': 0.005}).state_delay_steps == 5
    assert make_sim_config({**base, 'inject_command_delay_s': 0.005}).command_delay_steps == 5
    with pytest.raises(ConfigError, match='lockstep only'):
        make_sim_config({**base, 'clock_mode': 'realtime', 'inject_command_delay_s': 0.01})
    with pytest.raises(ConfigError, match='held for a control period plus the injected'):
        make_sim_config({**base, 'inject_state_delay_s': 0.03, 'inject_command_delay_s': 0.01})

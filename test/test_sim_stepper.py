"""sim_bridge.core.stepper: the sim's logic on scripted sequences (a PyBullet plant, no ROS)."""

import subprocess
import threading

from graph import command
import numpy as np
import pytest

from puma_osc.core import robot
from puma_osc.core.errors import ConfigError
from puma_osc.core.params import defaults, help_text
from sim_bridge.core.commands import CommandRejected, torques_from_array
from sim_bridge.core.config import (
    SIM_PARAMETERS,
    SYMBOLS,
    check_attached_payload,
    make_sim_config,
)
from sim_bridge.core.obstacles import ObstacleWorld
from sim_bridge.core.plant import Plant
from sim_bridge.core.stepper import Outputs, SimStepper

pytestmark = pytest.mark.pure

NS = 1_000_000_000
T0_ROS_NS = 1_700_000_000 * NS  # the ROS clock when the real-time physics starts
PERIOD_NS = 10_000_000


class Script:
    """Clocks set by the test and everything the stepper sent."""

    def __init__(self):
        self.ros_ns = T0_ROS_NS
        self.wall_s = 1000.0
        self.perf_s = 50.0
        self.states, self.clocks, self.logs = [], [], []

    def outputs(self) -> Outputs:
        return Outputs(state=lambda stamp, s: self.states.append((stamp, s)),
                       clearance=lambda *a: None, clock=self.clocks.append,
                       log=lambda level, line: self.logs.append((level, line)),
                       ros_now_ns=lambda: self.ros_ns, wall=lambda: self.wall_s,
                       perf=lambda: self.perf_s)

    def said(self, words: str) -> list:
        return [line for _, line in self.logs if words in line]


@pytest.fixture
def make():
    made = []

    def build(**params):
        cfg = make_sim_config({**defaults(SIM_PARAMETERS), **params})
        plant = Plant(cfg.plant)
        made.append(plant)
        script = Script()
        sim = SimStepper(cfg, plant, ObstacleWorld(plant.physics_client, plant.robot_body),
                         script.outputs())
        return sim, script

    yield build
    for plant in made:
        plant.close()


def _gravity_tau(sim) -> np.ndarray:
    import pinocchio as pin
    return pin.computeGeneralizedGravity(sim.plant.model, sim.plant.data,
                                         sim.plant.true_state().q).copy()


def test_lockstep_an_answer_advances_one_tick_stale_and_future_ones_do_not(make):
    """Lockstep: tick 0 at t = 0, the answer stamped 0 gives tick 1 at one period; an answer
    to tick 0 again is stale, one to no published tick is rejected and logged."""
    sim, s = make(clock_mode='lockstep')
    sim.publish_tick()
    assert s.clocks == [0] and [st for st, _ in s.states] == [0]
    tau = _gravity_tau(sim)
    sim.command(lambda: (tau, 0))
    assert s.clocks == [0, PERIOD_NS] and s.states[-1][0] == PERIOD_NS
    assert len(s.said('brakes released')) == 1
    sim.command(lambda: (tau, 0))
    assert sim.lockstep.stale == 1 and s.states[-1][0] == PERIOD_NS
    sim.command(lambda: (tau, PERIOD_NS + 1))
    assert s.said('rejected command (stamp_future)') and s.states[-1][0] == PERIOD_NS


def test_a_stampless_command_answers_the_waiting_tick_in_lockstep(make):
    """A Float64MultiArray command (no stamp) is the answer to the latest published tick."""
    sim, s = make(clock_mode='lockstep')
    sim.publish_tick()
    data = _gravity_tau(sim).tolist()
    sim.command(lambda: (torques_from_array(data), None))
    sim.command(lambda: (torques_from_array(data), None))
    assert [st for st, _ in s.states] == [0, PERIOD_NS, 2 * PERIOD_NS]


def test_a_rejected_command_moves_nothing_and_the_node_is_told_once(make):
    """Wrong length and NaN: rejected with the reason, nothing stepped, one line per reason
    within the log period."""
    sim, s = make(clock_mode='lockstep')
    sim.publish_tick()
    for data in ([0.0] * 5, [0.0] * 7, [float('nan')] + [0.0] * 5):
        sim.command(lambda data=data: (torques_from_array(data), None))
    assert sim.rejects.counts['length'] == 2 and sim.rejects.counts['nonfinite'] == 1
    assert len(s.said('rejected command (length)')) == 1
    assert len(s.states) == 1 and sim.plant.step_count == 0


def test_realtime_samples_are_stamped_at_the_scheduled_step_however_late(make):
    """Real time: the sample of step n is stamped T_0 + (n - 1) dt whatever the loop's
    lateness; the publication delay (ROS clock when published - stamp) is what /sim/stats
    reports; a dropped lag is a jump of the stamps, not an offset they keep: after it the
    publication delay is back to the loop's own (a lasting offset would read as a delay)."""
    sim, s = make(publish_rate_hz=500.0)  # every second physics step
    sim.start_realtime(s.perf_s)
    late_ms = [0.0, 0.3, 1.7, 0.2, 4.0, 0.1, 0.0, 2.5]
    for n, late in enumerate(late_ms):  # step n due at perf 50 + n ms, run `late` ms after
        s.perf_s = 50.0 + n * 1e-3 + late * 1e-3
        s.ros_ns = T0_ROS_NS + n * 1_000_000 + round(late * 1e6) + 50_000  # 50 us to publish
        assert sim.pacer.due(s.perf_s) == 0.0
        sim.realtime_step(s.perf_s)
    stamps = [st for st, _ in s.states]
    assert stamps == [T0_ROS_NS + n * 1_000_000 for n in (1, 3, 5, 7)]
    f = sim.figures(window=True)
    delays = sorted(late_ms[n] + 0.05 for n in (1, 3, 5, 7))
    assert f.publish_delay_max_ms == pytest.approx(delays[-1])
    assert f.publish_delay_p50_ms == pytest.approx(0.5 * (delays[1] + delays[2]))
    assert sim.figures(window=True).publish_delay_max_ms == 0.0  # the window was taken
    s.perf_s += 0.5  # a stall of 0.5 s: dropped (an overrun); the physics did not run
    s.ros_ns += 500_000_000
    for _ in range(2):
        assert sim.pacer.due(s.perf_s) == 0.0
        sim.realtime_step(s.perf_s)
        s.perf_s += 1e-3
    assert sim.pacer.overruns == 1
    dropped_ns = sim.pacer.dropped_ns
    assert dropped_ns == pytest.approx(500e6 - 1e6 + 2.5e6, abs=1e3)  # the stall less step 8
    assert s.states[-1][0] == T0_ROS_NS + 9 * 1_000_000 + dropped_ns
    assert sim.figures(window=True).publish_delay_max_ms < 2.0


def test_realtime_reset_makes_answers_to_earlier_samples_stale(make):
    """A reset at a step: a command stamped with a sample before it is stale, one with the
    sample after it is accepted."""
    sim, s = make()
    sim.start_realtime(s.perf_s)

    def step():
        sim.pacer.due(s.perf_s)
        sim.realtime_step(s.perf_s)
        s.perf_s += 1e-3
    step()
    before = s.states[-1][0]
    done = threading.Event()
    sim.reset(done)
    assert not done.is_set()
    step()
    assert done.is_set() and s.said('reset: initial pose')
    tau = np.zeros(6)
    sim.command(lambda: (tau, before))
    assert sim.inbox.stale == 1
    sim.command(lambda: (tau, s.states[-1][0]))
    assert sim.inbox.accepted == 1


def test_flapping_brakes_are_logged_once_per_second_with_the_count(make):
    """Brakes released and tripped every few steps: the first release and the first trip
    logged, the others counted; after a second the newest state and how many were not
    logged."""
    sim, s = make(command_timeout_s=0.002)
    sim.start_realtime(s.perf_s)
    tau = _gravity_tau(sim)
    for k in range(40):
        if k % 4 == 0:
            sim.command(lambda: (tau, s.states[-1][0] if s.states else 0))
        sim.pacer.due(s.perf_s)
        sim.realtime_step(s.perf_s)
        s.perf_s += 1e-3
        s.wall_s += 1e-3
    assert sim.brakes.watchdog.trips >= 5
    brake_lines = s.said('brakes')
    assert len(brake_lines) == 2 and 'brakes released' in brake_lines[0]
    assert brake_lines[1].startswith('brakes on')
    s.wall_s += 1.0
    sim.flush_logs()
    last = s.said('brakes')[-1]
    assert last.startswith('now: brakes') and 'changes not logged' in last


def test_a_payload_attached_during_the_run_is_applied_and_logged(make):
    """set_payload attaches (now in lockstep; at the next step in real time) and releases,
    each logged with the old and the new payload."""
    sim, s = make(clock_mode='lockstep')
    sim.set_payload((2.0, (0.0, 0.0, 0.1)))
    assert sim.plant.payload[0] == 2.0
    sim.set_payload(None)
    assert sim.plant.payload is None
    assert s.said('none -> 2 kg at [0.0, 0.0, 0.1] m') and s.said('-> none')
    rt, s2 = make()
    rt.start_realtime(s2.perf_s)
    rt.set_payload((1.0, (0.0, 0.0, 0.0)))
    assert rt.plant.payload is None  # the physics thread applies it
    rt.pacer.due(s2.perf_s)
    rt.realtime_step(s2.perf_s)
    assert rt.plant.payload[0] == 1.0


def test_the_attached_payload_check_refuses_bad_values():
    """Negative or NaN mass, a centre of mass not finite or beyond 1 m: ConfigError."""
    base = defaults(SIM_PARAMETERS)
    assert check_attached_payload(base) is None
    assert check_attached_payload({**base, 'payload_attached_mass': 2.0}) == (2.0,
                                                                            (0.0, 0.0, 0.0))
    for name, value in (('payload_attached_mass', -1.0),
                        ('payload_attached_mass', float('nan')),
                        ('payload_attached_com', [0.0, 0.0, 1.5]),
                        ('payload_attached_com', [0.0, float('inf'), 0.0])):
        with pytest.raises(ConfigError, match=name):
            check_attached_payload({**base, name: value})


def test_joints_must_name_each_puma_joint_once_and_reorder_the_data():
    """joints is a permutation of the PUMA's joints; the data follows it."""
    with pytest.raises(ConfigError, match='joints'):
        make_sim_config({**defaults(SIM_PARAMETERS), 'joints': ['joint_1'] * 6})
    order = list(reversed(robot.JOINT_NAMES))
    tau = torques_from_array([6.0, 5.0, 4.0, 3.0, 2.0, 1.0], order)
    np.testing.assert_array_equal(tau, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    with pytest.raises(CommandRejected, match='expected 6 efforts'):
        torques_from_array([1.0, 2.0])


def test_help_lists_every_parameter_with_unit_and_whether_live():
    """sim --help: every parameter of the table with its unit; the payload ones live, the
    brakes' time constant read-only with its symbol."""
    text = help_text('sim', 'the sim', SIM_PARAMETERS, SYMBOLS)
    for p in SIM_PARAMETERS:
        assert f'  {p.name} (' in text
    line = next(ln for ln in text.splitlines() if ln.startswith('  payload_attached_mass ('))
    assert 'live' in line
    assert '[kg]' in text.split('  payload_attached_mass (')[1].split('\n')[1]
    line = next(ln for ln in text.splitlines() if ln.startswith('  brake_time_constant_s ('))
    assert 'read-only' in line and 'symbol T_b' in line


def test_the_noise_parameters_reach_the_plant_and_default_to_none():
    """Noise stds and seed go to the plant's options; the defaults make no noise at all (the
    lockstep streams stay bit-identical); a negative std is refused."""
    base = defaults(SIM_PARAMETERS)
    assert not make_sim_config(base).plant.noisy
    cfg = make_sim_config({**base, 'position_noise_std': 1e-4, 'velocity_noise_std': 2e-3,
                           'effort_noise_std': 0.5, 'noise_seed': 7})
    o = cfg.plant
    assert (o.position_noise_std, o.velocity_noise_std, o.effort_noise_std, o.noise_seed) == \
        (1e-4, 2e-3, 0.5, 7) and o.noisy
    with pytest.raises(ConfigError, match='velocity_noise_std'):
        make_sim_config({**base, 'velocity_noise_std': -1.0})


def test_sim_help_prints_the_table_and_exits_0_without_ros():
    """`sim --help` (and -h): the parameter table on stdout, exit 0, no node started."""
    for flag in ('--help', '-h'):
        out = subprocess.run(command('sim') + [flag], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 0, out.stderr
        assert 'payload_attached_mass' in out.stdout and 'usage: sim' in out.stdout
        assert '[INFO]' not in out.stdout + out.stderr  # no node, no ROS logging

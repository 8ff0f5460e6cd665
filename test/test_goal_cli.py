"""`goal` says what happened, over real DDS: sim, parameter and servo in their own processes.

Each graph has a domain of its own on loopback. A move is made slow (V_max lowered to a
tenth) so that a kill lands during it on any machine: the kill waits for the goal's
'accepted' line, an event, not for a wall-clock instant.
"""

from pathlib import Path
import signal
import subprocess
import threading
import time

from conftest import next_domain_id
from graph import Proc, command, wait_for
import pytest
import yaml

pytestmark = pytest.mark.dds

CONFIG = Path(__file__).resolve().parents[1] / 'config'
PAPER = yaml.safe_load((CONFIG / 'experiments' / 'paper.yaml').read_text())
GOAL_DOWN = PAPER['goals'][0]
GOAL_ARGS = ['--xyz', *(str(v) for v in GOAL_DOWN['xyz']), '--pitch', str(GOAL_DOWN['pitch'])]
SLOW = {'v_max': 0.0381}  # [m/s] the 0.3 m move takes about 8 s


def graph_env(ros_env) -> dict:
    env = dict(ros_env)
    env['ROS_DOMAIN_ID'] = str(next_domain_id())
    return env


def start(node: str, env: dict, tmp_path: Path, **params) -> Proc:
    args = [node, '--ros-args']
    if node != 'sim':
        args += ['--params-file', str(CONFIG / f'{node}.yaml')]
    for k, v in params.items():
        args += ['-p', f'{k}:={v}']
    return Proc(node, args, env, tmp_path)


class GoalRun:
    """`goal` in its own process; its output lines collected as they come."""

    def __init__(self, env: dict, *args):
        self.popen = subprocess.Popen(command('goal') + list(args), env=env, text=True,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        self.lines = []
        self.times = []  # time.monotonic() when each line was read
        self._seen = threading.Condition()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self):
        for line in self.popen.stdout:
            with self._seen:
                self.times.append(time.monotonic())
                self.lines.append(line.rstrip('\n'))
                self._seen.notify_all()
        with self._seen:
            self._seen.notify_all()

    def wait_line(self, text: str, timeout: float = 120.0) -> bool:
        """Wait until a line containing ``text`` came (False if the tool ended without)."""
        with self._seen:
            return self._seen.wait_for(
                lambda: any(text in s for s in self.lines) or not self._thread.is_alive(),
                timeout) and any(text in s for s in self.lines)

    def finish(self, timeout: float = 120.0) -> int:
        code = self.popen.wait(timeout)
        self._thread.join(10.0)
        return code

    def time_of(self, text: str) -> float:
        """When the first line containing ``text`` was read [s, time.monotonic]."""
        return next(t for t, s in zip(self.times, self.lines, strict=True)
                    if text in s)

    @property
    def output(self) -> str:
        return '\n'.join(self.lines)


def logs(*procs) -> str:
    return '\n'.join(f'--- {p.name} ---\n{p.log()[-2000:]}' for p in procs)


@pytest.fixture
def graph(ros_env, tmp_path):
    """A real-time graph (planar, held joints 1, 4, 6) with a slow servo; torn down after."""
    env = graph_env(ros_env)
    procs = {'sim': start('sim', env, tmp_path, held_joints='[1,4,6]'),
             'parameter': start('parameter', env, tmp_path),
             'servo': start('servo', env, tmp_path, **SLOW)}
    yield env, procs
    for p in procs.values():
        p.stop(signal.SIGINT)


def test_goal_arrives_and_prints_the_settled_error(graph):
    """Exit 0 and 'arrived' only once the tool settled: the error printed is far below the
    tolerance (the first tick inside 1 mm still moves), with its speed."""
    env, procs = graph
    run = GoalRun(env, *GOAL_ARGS, '--timeout', '120')
    assert run.finish(180.0) == 0, run.output + logs(*procs.values())
    line = [s for s in run.lines if s.startswith('arrived: position error')]
    assert line, run.output
    # settled: the speed printed is below the settle speed (default 1 mm/s), the error within
    # the tolerance; the first tick inside 1 mm of this move runs at about V_max
    assert float(line[0].split()[3]) <= 1.0  # [mm]
    speed = float(line[0].split('settled: speed ')[1].split()[0])  # [mm/s]
    assert speed <= 1.0, line[0]
    assert 'nan' not in run.output


def test_a_servo_killed_mid_move_is_reported_lost_with_exit_3(graph):
    """SIGKILL of the servo after the goal was accepted: `goal` says the servo was lost (no
    /osc/state) and exits 3 instead of waiting out its timeout."""
    env, procs = graph
    run = GoalRun(env, *GOAL_ARGS, '--timeout', '600', '--silence-timeout', '2')
    assert run.wait_line('accepted'), run.output + logs(*procs.values())
    procs['servo'].stop(signal.SIGKILL)
    assert run.finish(300.0) == 3, run.output
    assert 'servo lost during the move: no /osc/state' in run.output, run.output
    assert 'timed out' not in run.output


def test_a_hold_during_the_move_is_said_and_ends_the_wait_with_exit_3(graph):
    """SIGKILL of the sim mid-move: the servo holds (no fresh data); `goal` prints
    'holding: no fresh data' (never a NaN distance) and, after --hold-timeout, exits 3 with
    the servo's reason."""
    env, procs = graph
    run = GoalRun(env, *GOAL_ARGS, '--timeout', '600', '--hold-timeout', '1')
    assert run.wait_line('accepted'), run.output + logs(*procs.values())
    procs['sim'].stop(signal.SIGKILL)
    assert run.finish(300.0) == 3, run.output + logs(*procs.values())
    assert 'holding: no fresh data' in run.output, run.output
    assert 'servo lost during the move: the servo held for' in run.output, run.output
    assert '(no fresh data)' in run.output and 'nan' not in run.output


def test_a_goal_is_refused_while_the_servo_ignores_the_joint_states(ros_env, tmp_path):
    """The sim started without held joints and the wrist rolled 5 deg: the planar servo
    ignores the joint states, so it refuses the goal with that reason (exit 4), printed once
    without a repeated 'goal:' prefix; nothing moves."""
    env = graph_env(ros_env)
    pose = [0.0, 60.0, -170.0, 5.0, 20.0, 0.0]  # the paper's start, q4 rolled 5 deg
    procs = [start('sim', env, tmp_path, held_joints='[]',
                   initial_pose_deg='[' + ','.join(str(v) for v in pose) + ']'),
             start('parameter', env, tmp_path), start('servo', env, tmp_path)]
    try:
        servo = procs[2]
        # the servo has seen the joint states and holds on them (an event, in its log)
        assert wait_for(lambda: 'joint states unusable' in servo.log(), 120.0), logs(*procs)
        run = GoalRun(env, *GOAL_ARGS, '--timeout', '60')
        assert run.finish(180.0) == 4, run.output + logs(*procs)
        assert 'goal rejected: the servo ignores the joint states: planar coordinates need ' \
               'the held joints 1 and 4 at 0 rad' in run.output, run.output
        assert 'rejected: goal:' not in run.output
    finally:
        for p in procs:
            p.stop(signal.SIGINT)


def test_no_servo_is_said_within_the_match_timeout(ros_env):
    """No servo in the domain: exit 3, and the message names the --match-timeout that
    bounded the search."""
    env = graph_env(ros_env)
    run = GoalRun(env, *GOAL_ARGS, '--match-timeout', '1.5')
    assert run.finish(120.0) == 3, run.output
    assert 'no servo found within --match-timeout 1.5 s' in run.output, run.output


@pytest.mark.parametrize('args,text', [
    (['--xyz', '0.6', '-0.15', '0.5', '--pitch', 'x'],
     "pitch: expected a finite number [rad], got 'x'"),
    (['--xyz', '0.6', 'nan', '0.5'], 'xyz: expected 3 finite numbers [m]'),
    (['--xyz', '0.6', '-0.15', '0.5', '--hold-timeout', '0'],
     '--hold-timeout: expected a finite number > 0 [s]'),
])
def test_bad_input_is_refused_with_units_and_singulars_right(ros_env, args, text):
    """Malformed input: exit 2 and a message with the unit and the right number."""
    run = GoalRun(graph_env(ros_env), *args)
    assert run.finish(60.0) == 2, run.output
    assert text in run.output, run.output

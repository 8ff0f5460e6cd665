"""A node killed with SIGKILL and started again: the graph takes it back at once, over DDS.

A killed participant sends no goodbye; its endpoints stay matched until its lease runs out
(config/fastdds.xml: 1.5 s; Fast DDS's default is 20 s, when a restarted servo counted as a
second publisher of /joint_torques and the sim kept its brakes on for about 15 s). Each test
kills one node of a real-time graph during a slow move (the kill waits for the goal's
'accepted' line), starts it again, sends a goal with `goal` and checks that it arrives, that
the arm did not jump over the restart, and (servo) that a second live servo is still refused.
"""

from pathlib import Path
import signal
import time

from graph import ContextNode
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from test_goal_cli import GOAL_ARGS, SLOW, GoalRun, graph_env, logs, start

from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.ros import qos

pytestmark = pytest.mark.dds

CONFIG = Path(__file__).resolve().parents[1] / 'config'
OSM = OperationalSpaceModel(build_model(), 'planar')
X_START = OSM.forward(robot.Q_PAPER_START)
PLANE_Y = -0.15005
BACK_UP = ['--xyz', str(X_START[0]), str(PLANE_Y), str(X_START[1]),
           '--pitch', str(float(X_START[2]))]
MID_MOVE_M = 0.03
"""[m] the tool has moved this far down when the node is killed (of 0.3 m)."""
ARRIVAL_BOUND_S = 10.0
ACCEPTED = '/osc/dynamics: /parameter is the one publisher'
TAKEN_BACK = {
    'parameter': lambda procs: procs['servo'].log().count(ACCEPTED) >= 2,
    'servo': lambda procs: ACCEPTED in procs['servo'].log(),
}
"""victim -> when the servo has taken the restarted node's graph back (its log lines)."""
"""[s] from the goal's acceptance to its arrival after a restart: generous (the move takes
about 1 s; the lease 1.5 s); with Fast DDS's default lease it took over 15 s."""


class JointWatch(ContextNode):
    """The test's reader of /joint_states: the tool position of every sample."""

    def __init__(self, env):
        super().__init__(env, 'restart_watch')
        self.samples = []  # (wall time [s], tool x-z [m])
        self.node.create_subscription(JointState, '/joint_states', self._on_state,
                                      qos.JOINT_STATES)

    def _on_state(self, msg):
        x = OSM.forward(np.array(msg.position, dtype=float))
        self.samples.append((time.monotonic(), x[:2].copy()))


def goal_until_mid_move(env, watch, procs) -> GoalRun:
    """Send the paper move's goal (no time limits of its own) and wait, on ``watch``'s joint
    states, until the tool is MID_MOVE_M along it; the goal's run."""
    first = GoalRun(env, *GOAL_ARGS, '--timeout', '600', '--hold-timeout', '600',
                    '--silence-timeout', '600')
    assert first.wait_line('accepted'), first.output + logs(*procs.values())
    assert watch.spin_until(lambda: len(watch.samples) > 10, 60.0)
    start_x = watch.samples[0][1]
    moved = lambda: np.linalg.norm(watch.samples[-1][1] - start_x) > MID_MOVE_M  # noqa
    assert watch.spin_until(moved, 120.0), logs(*procs.values())  # mid-move: an event
    return first


@pytest.mark.parametrize('victim', ['servo', 'parameter', 'sim'])
def test_a_node_killed_mid_move_and_restarted_lets_the_next_goal_arrive(ros_env, tmp_path,
                                                                       victim):
    """SIGKILL of ``victim`` mid-move, then the same executable again: the next goal is
    accepted and arrives within ARRIVAL_BOUND_S of its acceptance. After the servo's restart
    the arm stays where it stopped until the new goal (brakes, then the new servo holds the
    pose it finds: no jump) and a second live servo is still refused; after the parameter
    node's, the servo resumes the goal in force."""
    env = graph_env(ros_env)
    params = {'sim': {'held_joints': '[1,4,6]'}, 'parameter': {}, 'servo': dict(SLOW)}
    procs = {n: start(n, env, tmp_path, **p) for n, p in params.items()}
    watch = JointWatch(env)
    later = tmp_path / 'restarted'
    later.mkdir()
    try:
        first = goal_until_mid_move(env, watch, procs)
        procs[victim].stop(signal.SIGKILL)
        first.popen.kill()
        first.finish(60.0)
        watch.spin_for(1.0)  # the arm stops: the servo holds, the sim's brakes engage
        restarted_at = time.monotonic()
        procs[victim] = start(victim, env, later, **{**params[victim], 'v_max': 0.381}
                              if victim == 'servo' else params[victim])
        # the restarted node taken back before the next goal (its start-up takes over a second
        # on a loaded machine: a goal sent before then is rightly refused for stale dynamics)
        taken = TAKEN_BACK.get(victim)
        if taken is not None:
            assert watch.spin_until(lambda: taken(procs), 60.0), logs(*procs.values())
            print(f'{victim} restarted: taken back '
                  f'{time.monotonic() - restarted_at:.2f} s after its start')
        run = GoalRun(env, *BACK_UP, '--timeout', '60')
        # the watch reads the joint states while the goal runs (no jump until it is accepted)
        assert watch.spin_until(lambda: run.popen.poll() is not None, 180.0), run.output
        code = run.finish(30.0)
        assert code == 0, run.output + logs(*procs.values())
        took = run.time_of('arrived') - run.time_of('accepted')
        print(f'{victim} restarted: the next goal arrived {took:.2f} s after its acceptance')
        assert took < ARRIVAL_BOUND_S, run.output + logs(*procs.values())
        if victim == 'servo':  # (a restarted parameter node lets the servo resume its goal)
            watch.spin_for(0.1)
            accepted = run.time_of('accepted')
            before = [x for t, x in watch.samples if t <= restarted_at]
            between = [x for t, x in watch.samples if restarted_at < t < accepted]
            assert before and between
            jump = max(float(np.linalg.norm(x - before[-1])) for x in between)
            assert jump < 1e-3, f'the tool moved {jump * 1e3:.2f} mm over the restart'
        if victim == 'servo':
            sim = procs['sim']
            seen = len(sim.log())
            rogue = start('servo', env, tmp_path)
            rogue.name = 'second_servo'
            try:
                assert watch.spin_until(
                    lambda: 'publishers named /servo' in sim.log()[seen:], 60.0), \
                    sim.log()[seen:]
            finally:
                rogue.stop(signal.SIGINT)
    finally:
        watch.close()
        for p in procs.values():
            p.stop(signal.SIGINT)

"""A node stopped mid-move (SIGSTOP) for longer than the participant lease and woken (SIGCONT):
it is taken back, over DDS; and a node killed after that and restarted still is.

While a node is stopped the others miss its announcements and drop its participant after the
lease (config/fastdds.xml: 1.5 s), and with it the node names of the ROS graph. When it wakes
DDS matches its writers again, but the graph no longer names them; the command authority knows
them by their GIDs (puma_osc.core.authority). Without that the servo (or the sim) refused the
woken node for good: the goal in force and every later one never arrived. Each step waits on
an event: the reader's guard saying the node is gone (its lease ran out there) before the
SIGCONT, the guard taking it back, fresh control, the goals' lines.
"""

import os
import signal
import time

from graph import ContextNode
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from test_goal_cli import GOAL_ARGS, SLOW, GoalRun, graph_env, logs, start
from test_restart import BACK_UP, OSM, goal_until_mid_move

from puma_osc.ros import qos
from puma_osc.studies.two_hosts.link_metrics import log_events

pytestmark = pytest.mark.dds

FREEZE_S = 2.0
"""[s] wall, the shortest stop: longer than the lease (1.5 s), and the guard's line that the
node is gone is waited for besides."""
READER = {'parameter': ('servo', '/osc/dynamics', '/parameter'),
          'servo': ('sim', '/joint_torques', '/servo')}
"""The stopped node -> the node whose guard takes it back, the topic, the entitled name."""
NS = 1_000_000_000
BRAKED_STILL_M = 1e-4
"""[m] the tool moves less than this while the brakes hold it."""
HELD_SAMPLES = 100
"""Consecutive joint states (0.1 s of the sim's 1 kHz) in which the braked tool stays within
BRAKED_STILL_M, among those received while the node is stopped (it stops for seconds)."""


class ToolWatch(ContextNode):
    """The test's reader of /joint_states: the tool position of every sample, stamped with the
    system clock (as the nodes' log lines are)."""

    def __init__(self, env):
        super().__init__(env, 'freeze_watch')
        self.samples = []  # (time.time_ns() [ns], tool x-z [m])
        self.node.create_subscription(JointState, '/joint_states', self._on_state,
                                      qos.JOINT_STATES)

    def _on_state(self, msg):
        x = OSM.forward(np.array(msg.position, dtype=float))
        self.samples.append((time.time_ns(), x[:2].copy()))

    def longest_still(self, start_ns: int, end_ns: int) -> int:
        """The most consecutive samples received between ``start_ns`` and ``end_ns`` [ns] in
        which the tool stays within BRAKED_STILL_M of the first of them."""
        xs = [x for t, x in self.samples if start_ns <= t <= end_ns]
        best, first = 0, 0
        for k, x in enumerate(xs):
            if np.linalg.norm(x - xs[first]) >= BRAKED_STILL_M:
                first = k
            best = max(best, k - first + 1)
        return best


def since(proc, offset: int) -> str:
    """What ``proc`` logged after the first ``offset`` characters."""
    return proc.log()[offset:]


def first_at(proc, offset: int, text: str) -> int:
    """[ns, system clock] when ``proc`` first logged a line containing ``text`` after
    ``offset`` characters."""
    return log_events(since(proc, offset), text, 0, 2**63)[0][0]


def freeze(victim, reader, watch, entitled: str) -> dict:
    """SIGSTOP ``victim`` until ``reader``'s guard said it is gone and FREEZE_S passed, then
    SIGCONT; wait until the guard takes it back. Returns the stamps [ns, system clock]."""
    seen = len(reader.log())
    os.kill(victim.popen.pid, signal.SIGSTOP)
    stopped = time.time_ns()
    try:
        gone = f'{entitled} is gone from the graph'
        assert watch.spin_until(lambda: gone in since(reader, seen)
                                and time.time_ns() - stopped >= FREEZE_S * NS, 120.0), \
            since(reader, seen)
    finally:
        os.kill(victim.popen.pid, signal.SIGCONT)
    woke = time.time_ns()
    back = f'{entitled} is the one publisher again'
    assert watch.spin_until(lambda: back in since(reader, seen), 120.0), \
        logs(reader, victim)
    return {'stopped': stopped, 'woke': woke, 'seen': seen,
            'gone': first_at(reader, seen, gone), 'back': first_at(reader, seen, back)}


@pytest.mark.parametrize('victim', ['parameter', 'servo'])
def test_a_node_stopped_mid_move_is_taken_back_when_it_wakes(ros_env, tmp_path, victim):
    """SIGSTOP of ``victim`` mid-move until the reader's guard dropped it (at least FREEZE_S),
    then SIGCONT: the arm is held while it is stopped (the servo holds for want of dynamics, the
    sim's brakes hold the arm still), the guard takes the woken node back, control resumes,
    the goal in force arrives and so does the next one. After the parameter node's freeze it is
    killed and restarted: the restarted node (new GIDs, its name) is taken back too."""
    env = graph_env(ros_env)
    params = {'sim': {'held_joints': '[1,4,6]'}, 'parameter': {}, 'servo': dict(SLOW)}
    procs = {n: start(n, env, tmp_path, **p) for n, p in params.items()}
    reader_name, topic, entitled = READER[victim]
    reader, servo, sim = procs[reader_name], procs['servo'], procs['sim']
    watch = ToolWatch(env)
    try:
        first = goal_until_mid_move(env, watch, procs)
        servo_seen, sim_seen = len(servo.log()), len(sim.log())
        t = freeze(procs[victim], reader, watch, entitled)
        # held while stopped: the servo said why (unless it is the one stopped), the brakes
        # went on and held the tool still
        if victim == 'parameter':
            hold = first_at(servo, servo_seen, 'holding (hold: no fresh data)')
            assert t['stopped'] <= hold <= t['woke'], since(servo, servo_seen)
        assert log_events(since(sim, sim_seen), 'brakes on:', t['stopped'], t['woke']), \
            since(sim, sim_seen)
        still = watch.longest_still(t['stopped'], t['woke'])
        assert still >= HELD_SAMPLES, (f'the tool was still for {still} joint states at most\n'
                                       + since(sim, sim_seen) + since(servo, servo_seen))
        # fresh control after the wake: torques again, the brakes released, the goal arrives
        fresh = 'fresh data: resuming control'
        assert watch.spin_until(lambda: log_events(since(servo, servo_seen), fresh, t['woke'],
                                                   2**63), 120.0), since(servo, servo_seen)
        resumed = log_events(since(servo, servo_seen), fresh, t['woke'], 2**63)[0][0]
        assert watch.spin_until(lambda: first.popen.poll() is not None, 300.0), first.output
        assert first.finish(30.0) == 0, first.output + logs(*procs.values())
        print(f'{victim} stopped {(t["woke"] - t["stopped"]) / NS:.2f} s (gone at the '
              f'{reader_name} after {(t["gone"] - t["stopped"]) / NS:.2f} s): taken back '
              f'{(t["back"] - t["woke"]) / NS:.3f} s after SIGCONT, fresh control after '
              f'{(resumed - t["woke"]) / NS:.3f} s')
        run = GoalRun(env, *BACK_UP, '--timeout', '120')
        assert run.finish(180.0) == 0, run.output + logs(*procs.values())
        if victim == 'parameter':
            restart_and_arrive(procs, params, env, tmp_path, watch)
    finally:
        watch.close()
        for p in procs.values():
            if p.alive():
                os.kill(p.popen.pid, signal.SIGCONT)
            p.stop(signal.SIGINT)


def restart_and_arrive(procs, params, env, tmp_path, watch):
    """SIGKILL of the parameter node (after its freeze) and the same executable again: the
    servo takes the restarted node back by its name and the next goal arrives."""
    servo = procs['servo']
    seen = len(servo.log())
    procs['parameter'].stop(signal.SIGKILL)
    later = tmp_path / 'restarted'
    later.mkdir()
    procs['parameter'] = start('parameter', env, later, **params['parameter'])
    restarted = time.time_ns()
    # 'is the one publisher', or 'is its only publisher again' after the dead one's lease
    assert watch.spin_until(lambda: 'accepting its messages' in since(servo, seen), 120.0), \
        logs(servo, procs['parameter'])
    back = first_at(servo, seen, 'accepting its messages')
    assert 'again (its writer came back' not in since(servo, seen)  # by its name
    run = GoalRun(env, *GOAL_ARGS, '--timeout', '120')
    assert run.finish(180.0) == 0, run.output + logs(*procs.values())
    up = first_at(procs['parameter'], 0, 'parameters:')  # its first line: imports done
    print(f'parameter restarted: taken back {(back - restarted) / NS:.2f} s after its start, '
          f'{(back - up) / NS:.3f} s after its first line')

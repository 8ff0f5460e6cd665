"""Helpers for tests that run the package's executables in their own processes over DDS."""

import json
import time

import numpy as np

from puma_osc.experiment.process import Process
from puma_osc.ros import bag, node, paths


def command(name: str) -> list:
    """The argv that runs an executable of this package (``puma_osc.ros.paths.executable``: the
    venv's console script after ``make install``, else the checkout's module)."""
    return paths.executable(name)


def executable(name: str) -> str:
    """Path of an installed executable of this package (``command`` when it is one file)."""
    argv = paths.executable(name)
    if len(argv) != 1:
        raise FileNotFoundError(f'{name}: not installed (make install); from the checkout it '
                                f'runs as {argv[:2]}...: use graph.command')
    return argv[0]


class Proc(Process):
    """A node of this package in its own process (``puma_osc.experiment.process.Process``),
    ``args[0]`` the executable's name; output in ``log_dir/<name>.log``."""

    def __init__(self, name: str, args, env: dict, log_dir):
        super().__init__(name, command(args[0]) + list(args[1:]), env, log_dir)


def wait_for(predicate, timeout: float, period: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` [s] passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())


def check_complete_bag(run: dict, lockstep: bool) -> dict:
    """Assert that a bringup run's bag holds the whole run: every topic's recorded count equals
    its published count (run.json), the goal(s) sent are in it, every answered goal too, and
    the servo's first tick used a joint state of the bag; in lockstep the /joint_states stamps
    are 0, 10 ms, 20 ms, ... with none missing. Returns the bag's messages by topic."""
    assert run['status'] == 'ok' and run['messages_complete'], run
    counts = bag.topic_counts(run['bag'])
    for topic, c in run['messages'].items():
        assert c['published'] == c['recorded'] == counts.get(topic, 0), (topic, c)
    for topic in ('/joint_states', '/joint_torques', '/osc/dynamics', '/osc/state',
                  '/osc/goal', '/osc/goal_status'):
        assert run['messages'][topic]['recorded'] > 0, topic
    msgs = bag.read_topics(run['bag'], ['/joint_states', '/osc/state', '/osc/goal',
                                        '/osc/goal_status', '/joint_torques'])
    states = np.array([m.stamp_ns for m in msgs['/joint_states']], dtype=np.int64)
    goals = {m.stamp_ns for m in msgs['/osc/goal']}
    answered = {int(json.loads(m.msg.data)['stamp_ns']) for m in msgs['/osc/goal_status']}
    assert answered and answered <= goals, (answered, goals)
    servo = np.array([m.stamp_ns for m in msgs['/osc/state']], dtype=np.int64)
    assert servo.min() in set(states.tolist()), 'the first servo tick used a state not in the bag'
    if lockstep:
        unique = np.unique(states)
        assert unique[0] == 0, 'the first tick (t = 0) is not in the bag'
        np.testing.assert_array_equal(unique, np.arange(unique.size) * 10_000_000)
        torques = {m.stamp_ns for m in msgs['/joint_torques']}
        assert torques <= set(unique.tolist())
    return msgs


class ContextNode(node.ContextNode):
    """An rclpy node of the test process on a graph's domain (``env['ROS_DOMAIN_ID']``), in a
    Context of its own (``puma_osc.ros.node.ContextNode``)."""

    def __init__(self, env: dict, name: str):
        super().__init__(int(env['ROS_DOMAIN_ID']), name)

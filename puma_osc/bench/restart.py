"""Benchmark: a servo killed mid-move and started again, then a goal: how soon it arrives.

    python -m puma_osc.bench.restart [--tries 5] [--victim servo|parameter|sim]

A real-time graph (sim, parameter, servo: each in its own process, on loopback and a domain
of its own) runs the paper's move down with V_max lowered to a tenth (the servo's live
parameter), so that the kill lands during the move. Each try: send the goal down with
``goal``; when the tool has moved ``MID_MOVE_M`` (read from /joint_states: an event), SIGKILL
the victim; start it again; send the goal back up to the start pose (the restarted servo at
Table 1's V_max) and time it: from the start of the ``goal`` process to its 'accepted' line,
and from there to its 'arrived' line (the tool settled within 1 mm). The target (a goal
arrives within ``TARGET_S`` of being sent) is checked on the median of accepted -> arrived;
the goal tool's own start-up is shown beside it. The figures depend on the machine: no
asserts. Fast DDS drops a killed participant when its lease runs out (config/fastdds.xml);
with its default lease of 20 s this took about 15 s.
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from puma_osc.core import robot
from puma_osc.core.model import build_model
from puma_osc.core.opspace import OperationalSpaceModel
from puma_osc.experiment.bringup import Process
from puma_osc.ros.domains import domain_id
from puma_osc.ros.node import ContextNode
from puma_osc.ros.paths import config_path, executable, with_dds_profile

TARGET_S = 2.0
"""[s] the goal after a restart arrives within this of being sent (on the median)."""
MID_MOVE_M = 0.03
"""[m] the tool has moved this far when the victim is killed."""
SLOW_VMAX = 0.0381
"""[m/s] V_max of the first move: a tenth of Table 1's, so the kill lands during it."""
PLANE_Y = -0.15005
GOAL_DOWN = ('0.671', str(PLANE_Y), '0.579', '--pitch', '1.5708')


def _start(node: str, env: dict, log_dir: Path, tag: str, **params) -> Process:
    argv = list(executable(node)) + ['--ros-args']
    if node != 'sim':
        argv += ['--params-file', str(config_path(f'{node}.yaml'))]
    for k, v in params.items():
        argv += ['-p', f'{k}:={v}']
    return Process(f'{node}-{tag}', argv, env, log_dir)


class _Goal:
    """`goal` in its own process; the time each of its lines came."""

    def __init__(self, env, *args):
        self.t0 = time.monotonic()
        self.popen = subprocess.Popen(list(executable('goal')) + list(args), env=env,
                                      text=True, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT)
        self.lines = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        for line in self.popen.stdout:
            self.lines.append((time.monotonic(), line.rstrip()))

    def when(self, text: str):
        return next((t for t, s in self.lines if text in s), None)

    def wait(self, text: str, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and self.when(text) is None and self.popen.poll() is None:
            time.sleep(0.01)
        return self.when(text) is not None


class _Tool(ContextNode):
    """The newest tool position [m], from /joint_states (this process's node on the graph's
    domain), and the servo's live v_max."""

    def __init__(self, env):
        from sensor_msgs.msg import JointState

        from puma_osc.ros import qos
        super().__init__(int(env['ROS_DOMAIN_ID']), 'bench_restart')
        self.osm = OperationalSpaceModel(build_model(), 'planar')
        self.x = None
        self.node.create_subscription(JointState, '/joint_states', self._on, qos.JOINT_STATES)

    def _on(self, msg):
        self.x = self.osm.forward(np.array(msg.position, dtype=float))[:2]

    def wait_moved(self, metres: float, timeout: float) -> bool:
        """Wait until the tool has moved ``metres`` from where it was first seen."""
        end = time.monotonic() + timeout
        if not self.spin_until(lambda: self.x is not None, timeout):
            return False
        start = self.x.copy()
        return self.spin_until(lambda: np.linalg.norm(self.x - start) > metres,
                               max(0.0, end - time.monotonic()))

    def set_vmax(self, value: float, timeout: float = 60.0) -> bool:
        """Set the servo's live v_max [m/s] (its parameter service)."""
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        client = AsyncParameterClient(self.node, 'servo')
        if not client.wait_for_services(timeout_sec=timeout):
            return False
        future = client.set_parameters([Parameter('v_max', value=float(value))])
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        return future.done() and all(r.successful for r in future.result().results)


def one_try(env: dict, procs: dict, victim: str, log_dir: Path, k: int, tool: _Tool) -> dict:
    """One kill and restart; the figures of the goal that follows."""
    if not tool.set_vmax(SLOW_VMAX):
        return {'error': 'could not slow the servo down (v_max)'}
    first = _Goal(env, '--xyz', *GOAL_DOWN, '--timeout', '600', '--hold-timeout', '600',
                  '--silence-timeout', '600')
    if not first.wait('accepted', 120.0) or not tool.wait_moved(MID_MOVE_M, 120.0):
        first.popen.kill()
        return {'error': 'the first move did not start'}
    os.killpg(procs[victim].popen.pid, signal.SIGKILL)
    procs[victim].stop()
    first.popen.kill()
    first.popen.wait()
    params = {'held_joints': '[1,4,6]'} if victim == 'sim' else {}
    procs[victim] = _start(victim, env, log_dir, f'restart{k}', **params)
    osm = OperationalSpaceModel(build_model(), 'planar')
    x0 = osm.forward(robot.Q_PAPER_START)
    back = _Goal(env, '--xyz', str(x0[0]), str(PLANE_Y), str(x0[1]), '--pitch',
                 str(float(x0[2])), '--timeout', '120')
    code = back.popen.wait(300.0)
    back.thread.join(5.0)
    accepted, arrived = back.when('accepted'), back.when('arrived')
    if code != 0 or accepted is None or arrived is None:
        return {'error': f'goal exit {code}: ' + ' | '.join(s for _, s in back.lines[-3:])}
    return {'start_to_accepted_s': accepted - back.t0, 'accepted_to_arrived_s': arrived - accepted}


def _interrupt(*_):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench.restart', description=__doc__.split('\n')[0])
    ap.add_argument('--tries', type=int, default=5)
    ap.add_argument('--victim', choices=('servo', 'parameter', 'sim'), default='servo')
    ns = ap.parse_args(argv)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1',
               ROS_DOMAIN_ID=str(domain_id(None, 150, 200)))
    with_dds_profile(env)
    # SIGTERM ends the benchmark as Ctrl-C does: the finally below stops the graph's nodes
    signal.signal(signal.SIGTERM, _interrupt)
    log_dir = Path(tempfile.mkdtemp(prefix='bench-restart-'))
    procs = {'sim': _start('sim', env, log_dir, '0', held_joints='[1,4,6]'),
             'parameter': _start('parameter', env, log_dir, '0'),
             'servo': _start('servo', env, log_dir, '0')}
    tool = _Tool(env)
    rows = []
    try:
        for k in range(ns.tries):
            r = one_try(env, procs, ns.victim, log_dir, k + 1, tool)
            rows.append(r)
            print(f'  try {k + 1}: ' + (r['error'] if 'error' in r else
                  f'goal start -> accepted {r["start_to_accepted_s"]:.2f} s, accepted -> '
                  f'arrived {r["accepted_to_arrived_s"]:.2f} s'), flush=True)
    finally:
        tool.close()
        for p in procs.values():
            p.stop()
    ok = [r for r in rows if 'error' not in r]
    if not ok:
        print(f'{ns.victim} restart: no try arrived (logs in {log_dir})')
        return 1
    arrive = np.array([r['accepted_to_arrived_s'] for r in ok])
    start = np.array([r['start_to_accepted_s'] for r in ok])
    met = 'met' if np.median(arrive) <= TARGET_S else 'MISSED'
    print(f'{ns.victim} killed mid-move and restarted, {len(ok)}/{len(rows)} tries arrived: '
          f'accepted -> arrived median {np.median(arrive):.2f} s, max {arrive.max():.2f} s '
          f'(target <= {TARGET_S:g} s: {met}); goal start -> accepted median '
          f'{np.median(start):.2f} s (start-up and discovery of the goal tool)')
    return 0


if __name__ == '__main__':
    sys.exit(main())

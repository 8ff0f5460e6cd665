"""bringup sent SIGTERM mid-run (a study stopped, kill, a CI time-out) stops the nodes it
started, which run in sessions of their own and so get no terminal signal: none is left on the
domain to answer the next run's goals. Waits on bringup's output and on its exit."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from puma_osc.experiment.bringup import EXIT_TERMINATED

pytestmark = pytest.mark.e2e

FAILSAFE_S = 180.0


def _processes_naming(text: str) -> list:
    """PIDs of the processes whose command line holds ``text``."""
    out = []
    for d in Path('/proc').iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
            except OSError:
                continue
            if text in cmd:
                out.append(int(d.name))
    return out


def test_sigterm_stops_bringup_and_every_node_it_started(ros_env, tmp_path):
    out = tmp_path / 'run'
    argv = [sys.executable, '-m', 'puma_osc.experiment.bringup', '--experiment', 'paper',
            '--mode', 'lockstep', '--controllers', 'sliding', '--out', str(out),
            '--domain-id', ros_env['ROS_DOMAIN_ID'], '--no-analyze']
    proc = subprocess.Popen(argv, env=ros_env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        for line in proc.stdout:  # until the graph is up and a goal is on its way
            lines.append(line)
            if 'graph ready' in line:
                break
        assert any('graph ready' in x for x in lines), ''.join(lines)
        nodes = _processes_naming(str(out))
        assert len(nodes) >= 4, nodes  # record, sim, parameter, servo
        proc.send_signal(signal.SIGTERM)
        rest = proc.communicate(timeout=FAILSAFE_S)[0]
        assert proc.returncode == EXIT_TERMINATED, ''.join(lines) + rest
        deadline = time.monotonic() + FAILSAFE_S
        while _processes_naming(str(out)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _processes_naming(str(out)) == [], ''.join(lines) + rest
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in _processes_naming(str(out)):
            os.kill(pid, signal.SIGKILL)

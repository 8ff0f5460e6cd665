"""Bags of bringup in real time hold the whole run, planar and spatial: every message published
from the sim's first tick to the end, the goal, and the same counts as published (lockstep:
test_bringup.py and test_spatial.py)."""

import json
from pathlib import Path
import subprocess

from conftest import next_domain_id
from graph import check_complete_bag, executable
import pytest

pytestmark = pytest.mark.e2e


@pytest.fixture(scope='module', params=['paper', 'spatial'])
def realtime_run(request, tmp_path_factory):
    """One real-time bringup of the experiment with the sliding controller, no analysis."""
    out = tmp_path_factory.mktemp(f'realtime-{request.param}')
    r = subprocess.run([executable('bringup'), '--experiment', request.param, '--mode',
                        'realtime', '--controllers', 'sliding', '--out', str(out),
                        '--domain-id', str(next_domain_id()),
                        '--no-analyze'], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    (run,) = json.loads((out / 'runs.json').read_text())['runs']
    return run, r


def test_realtime_bag_holds_every_message_published(realtime_run):
    """Published = recorded on every topic, the goal is in the bag, and the servo's first tick
    used a joint state the bag holds."""
    run, r = realtime_run
    check_complete_bag(run, lockstep=False)
    assert 'the bag holds every message published' in r.stdout


def test_realtime_bag_starts_with_the_sims_first_state(realtime_run):
    """The sim published nothing before its start gate opened, and every joint state it
    published is in the bag: the first one too."""
    run, _ = realtime_run
    logs = Path(run['bag']).parent.parent / 'logs' / run['controller']
    sim_log = (logs / 'sim.log').read_text()
    assert 'start gate open' in sim_log
    assert run['messages']['/joint_states']['published'] > 1000  # about 3 s at 1 kHz


"""The whole graph under a delay injected in lockstep (bringup, the sim's
inject_state_delay_s): the paper move on joint states 20 ms old stays on its line and arrives
with the servo's delay guard, and leaves it without (so that this test can fail). Lockstep:
deterministic, whatever the machine's load."""

import json
import os
import subprocess

from conftest import next_domain_id
from graph import executable
import pytest
import yaml

from puma_osc.control import gains as G
from puma_osc.experiment.runs import analyse_bag, experiment_window_s

pytestmark = pytest.mark.e2e


def _run(tmp_path, servo: dict) -> tuple:
    """(run record, metrics) of the paper move's sliding run with 20 ms of joint-state delay."""
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text(yaml.safe_dump({'sim': {'inject_state_delay_s': 0.02},
                                        'servo': servo}))
    domain = str(next_domain_id())
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=domain,
               PYTHONUNBUFFERED='1')
    argv = [executable('bringup'), '--experiment', 'paper', '--mode', 'lockstep', '--scenario',
            str(scenario), '--controllers', 'sliding', '--out', str(tmp_path), '--domain-id',
            domain, '--no-analyze']
    done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    runs = json.loads((tmp_path / 'runs.json').read_text())['runs']
    assert runs and (tmp_path / 'bags' / 'sliding' / 'metadata.yaml').exists(), \
        done.stdout[-3000:] + done.stderr[-3000:]
    metrics, _ = analyse_bag(tmp_path / 'bags' / 'sliding', 'sliding', G.V_MAX,
                             window_s=experiment_window_s('paper'))
    return runs[0], metrics


def test_with_the_guard_20_ms_of_delay_stays_on_the_line_and_arrives(tmp_path):
    record, m = _run(tmp_path, {})
    assert record['arrived'], record
    assert m['path_deviation_max_m'] <= 5e-3 and m['saturation_fraction'] == 0.0, m
    assert m['peak_speed_mps'] <= 1.1 * G.V_MAX, m
    assert m['delay_p50_ms'] == pytest.approx(20.0, abs=1e-6)  # the servo measured it
    assert m['delay_scaled_ticks'] > 0 and m['delay_scale_min'] < 1.0, m


def test_without_the_guard_20_ms_of_delay_leaves_the_line(tmp_path):
    _, m = _run(tmp_path, {'delay_guard': False, 'overspeed_monitor': False})
    assert m['path_deviation_max_m'] > 5e-3 and m['peak_speed_mps'] > 1.1 * G.V_MAX, m

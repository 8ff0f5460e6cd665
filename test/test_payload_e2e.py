"""The pick-up experiment end to end, in lockstep with adaptation on: bringup attaches the
payload before the move up, and the estimate learns it."""

import os
import subprocess

from conftest import next_domain_id
from graph import executable
import pytest
import yaml

from puma_osc.studies import payload

pytestmark = pytest.mark.e2e


def test_lockstep_pickup_attaches_2kg_and_the_estimate_learns_it(tmp_path):
    """The run arrives, the run record has the stamp the payload was set at, and the mass
    estimate ends within 5 % of the plant's 2 kg."""
    scen = tmp_path / 'adapt.yaml'
    scen.write_text(yaml.safe_dump({'parameter': {'adaptation': True}}))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    r = subprocess.run([executable('bringup'), '--experiment', 'payload', '--scenario',
                        str(scen), '--mode', 'lockstep', '--out', str(tmp_path),
                        '--domain-id', str(next_domain_id()), '--no-analyze'], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    metrics, _ = payload.analyse_variant(tmp_path)
    assert metrics['attach_s'] > 0.5  # at the bottom of the first move, not at the start
    assert [m['after_pickup'] for m in metrics['moves']] == [False, True, True]
    assert abs(metrics['final_mass_kg'] - 2.0) <= payload.MASS_TOLERANCE * 2.0
    assert metrics['learn_from_attach_s'] is not None

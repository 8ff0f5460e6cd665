"""The robustness study in lockstep: relative properties of sliding, PD and sgn(s) runs under
model error (the scenarios of config/scenarios with the gains of the bounds tool)."""

import subprocess

from conftest import next_domain_id
from graph import executable
import pytest
import yaml

from puma_osc.studies.robustness import run as R
from puma_osc.studies.robustness.bounds_cli import load_scenario

pytestmark = pytest.mark.e2e

SCENARIOS = {'nominal': ['sliding', 'pd', 'sliding_sgn'], 'payload_2kg': ['sliding', 'pd']}


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """scenario -> controller -> metrics (run_metrics + robustness_metrics) of lockstep
    bringups of the scenario files (one bringup per scenario)."""
    import os
    out = {}
    for name, controllers in SCENARIOS.items():
        d = tmp_path_factory.mktemp(name)
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1',
                   ROS_DOMAIN_ID=str(next_domain_id()))
        # as the study runs it: the law alone, the over-speed monitor off (R.LAW_ONLY)
        scenario = d / 'scenario.yaml'
        scenario.write_text(yaml.safe_dump(R.law_only(load_scenario(name)[1]), sort_keys=False))
        argv = [executable('bringup'), '--experiment', 'paper', '--mode', 'lockstep',
                '--scenario', str(scenario), '--controllers', *controllers, '--out', str(d),
                '--domain-id', env['ROS_DOMAIN_ID'], '--no-analyze']
        r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=240)
        if 'bringup: FAILED' in r.stderr:
            # a graph that failed to come up or lost a message (bringup's own tests cover
            # that): the properties checked here need the runs, so try once more
            r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=240)
        assert 'bringup: FAILED' not in r.stderr, r.stdout[-3000:] + r.stderr[-3000:]
        for c in controllers:
            assert (d / 'bags' / c / 'metadata.yaml').exists(), \
                f'{name}/{c}: no bag (bringup exit {r.returncode}):\n' + r.stdout[-3000:] + \
                r.stderr[-3000:]
        series = {}
        out[name] = {}
        for c in controllers:
            out[name][c], series[c] = R.analyse_bag(d / 'bags' / c, c, 0.381)
        for c in controllers:
            out[name][c].update(R.robustness_metrics(series[c], R.LAMBDA))
    return out


@pytest.mark.parametrize('scenario', list(SCENARIOS))
def test_sliding_keeps_the_path_within_its_bound_where_pd_does_not(runs, scenario):
    """The sliding run's largest distance from the line is within its boundary layer's
    precision phi/lambda; the PD run of eq. (13) leaves that bound, by far."""
    s, pd = runs[scenario]['sliding'], runs[scenario]['pd']
    bound = s['layer_bound_m']
    assert bound is not None and bound > 0.0
    assert s['path_deviation_max_m'] <= bound
    assert pd['path_deviation_max_m'] > bound
    assert pd['path_deviation_max_m'] > 5.0 * s['path_deviation_max_m']


def test_pd_is_ten_times_worse_than_sliding_on_the_exact_model(runs):
    """Exact model: PD's path deviation is at least 10 times the sliding run's."""
    r = runs['nominal']
    assert r['pd']['path_deviation_max_m'] >= 10.0 * r['sliding']['path_deviation_max_m']


@pytest.mark.parametrize('scenario', list(SCENARIOS))
def test_sliding_stays_in_the_boundary_layer_and_ends_within_its_bound(runs, scenario):
    """With the gains of the bounds tool, s never leaves the layer once inside, and the final
    error is within phi / lambda on each position axis."""
    s = runs[scenario]['sliding']
    assert s['stays_in_boundary_layer_after_entry'] is True
    assert s['within_layer_bound'] is True
    assert s['final_error_m'] <= s['layer_bound_m']


def test_boundary_layer_removes_the_sgn_chattering(runs):
    """The torque total variation of sgn(s) is at least 10 times the boundary layer's."""
    r = runs['nominal']
    ratio = (r['sliding_sgn']['torque_tv_window_nm_per_s']
             / r['sliding']['torque_tv_window_nm_per_s'])
    assert ratio >= 10.0


def test_the_payload_costs_sliding_precision_but_not_the_goal(runs):
    """An unknown 2 kg payload makes the sliding run deviate and end farther from the goal than
    on the exact model, yet it comes to rest within its bound (it does not stall short)."""
    nom, pay = runs['nominal']['sliding'], runs['payload_2kg']['sliding']
    assert pay['path_deviation_max_m'] > nom['path_deviation_max_m']
    assert pay['final_error_m'] > nom['final_error_m']
    assert pay['stall_s'] == 0.0
    assert pay['final_error_m'] <= pay['layer_bound_m']

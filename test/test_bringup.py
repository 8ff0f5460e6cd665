"""bringup runs the paper experiment end to end; its lockstep metrics meet the targets."""

import csv
import json
from pathlib import Path
import subprocess

from conftest import next_domain_id
from graph import check_complete_bag, executable
import pytest

pytestmark = pytest.mark.e2e

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / 'results' / 'paper-lockstep' / 'metrics.json'
REL_TOL = 1e-6
"""Relative tolerance of a fresh lockstep run against the committed metrics: lockstep is
bit-identical run to run on one machine; another machine (CPU, libm, BLAS) changes the last
digits of the floats, far below this."""
ABS_TOL = 1e-9
"""[m, s, ...] absolute floor, for values that are zero up to rounding (final errors ~1e-15)."""
NOT_COMPARED = {'bag', 'label', 'metadata_from', 'stamp_ns'}
"""Keys that name the run's files or carry wall-clock stamps, not results."""

PNG = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def paper_lockstep(tmp_path_factory):
    """One lockstep bringup of the paper experiment (sliding and pd): (result, out dir)."""
    import os
    out = tmp_path_factory.mktemp('paper')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    domain = next_domain_id()
    r = subprocess.run([executable('bringup'), '--experiment', 'paper', '--mode', 'lockstep',
                        '--out', str(out), '--domain-id', str(domain)], env=env,
                       capture_output=True, text=True, timeout=300)
    return r, out


def metrics(out):
    runs = json.loads((out / 'metrics.json').read_text())['runs']
    return {r['controller']: r for r in runs}


def test_bringup_starts_and_stops_the_whole_graph_cleanly(paper_lockstep):
    """Every phase is reported, every process exits 0 and each run's bag is closed."""
    r, out = paper_lockstep
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for controller in ('sliding', 'pd'):
        assert f'{controller}: all processes exited 0, bag closed' in r.stdout
        assert (out / 'bags' / controller / 'metadata.yaml').exists()
    assert 'graph ready' in r.stdout and 'arrived' in r.stdout


def test_lockstep_sliding_run_meets_the_fidelity_targets(paper_lockstep):
    """Sliding: starts outside the layer and enters within 0.1 s, straight to 0.5 mm, cruises
    within 3 % of V_max, final error <= 0.1 mm, settles to 1 mm within 1.2 s, no saturation."""
    _, out = paper_lockstep
    m = metrics(out)['sliding']
    assert m['starts_outside_boundary_layer'] is True
    assert m['boundary_layer_entry_s'] <= 0.1
    assert m['path_deviation_max_m'] <= 0.5e-3
    assert abs(m['cruise_speed_mps'] / m['vmax_mps'] - 1.0) <= 0.03
    assert m['final_error_m'] <= 0.1e-3
    assert m['settle_time_s'] <= 1.2
    assert m['saturation_fraction'] == 0.0
    assert m['servo_rate_hz'] == pytest.approx(100.0, rel=1e-3)
    assert m['parameter_rate_hz'] == pytest.approx(50.0, rel=1e-3)


def test_pd_run_shows_the_poor_coordination(paper_lockstep):
    """PD of eq. (13): path deviation >= 10 mm and at least 20 times the sliding run's."""
    _, out = paper_lockstep
    m = metrics(out)
    assert m['pd']['path_deviation_max_m'] >= 10e-3
    assert m['pd']['path_deviation_max_m'] >= 20 * m['sliding']['path_deviation_max_m']


def test_figures_and_csv_are_written(paper_lockstep):
    """The paper's figures are PNG files; the CSV has the documented header."""
    _, out = paper_lockstep
    for name in ('trajectory', 'velocity_horizontal', 'velocity_vertical', 'nu',
                 'sliding_surface', 'u_hat', 'u_r', 'u_L', 'u_total', 'x2'):
        data = (out / f'{name}.png').read_bytes()
        assert data.startswith(PNG) and len(data) > 5000, name
    with open(out / 'signals-sliding.csv') as f:
        header = next(csv.reader(f))
    assert header[:3] == ['t', 'x_0', 'xdot_0'] and header[-1] == 'dynamics_age'
    assert len(header) == 1 + 3 * 15 + 6 + 1


def test_a_node_that_dies_is_reported_and_the_rest_stopped(tmp_path, ros_env):
    """A servo that exits at start-up is named with its last log lines; bringup exits 1."""
    scenario = tmp_path / 'broken.yaml'
    scenario.write_text('servo: {cond_slow: 200.0, cond_hold: 100.0}\n')
    r = subprocess.run([executable('bringup'), '--experiment', 'paper', '--mode', 'lockstep',
                        '--controllers', 'sliding', '--scenario', str(scenario), '--out',
                        str(tmp_path / 'out'), '--domain-id', ros_env['ROS_DOMAIN_ID']],
                       env=ros_env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert 'servo' in r.stderr and 'must be larger than cond_slow' in r.stderr
    assert 'Traceback' not in r.stdout


def test_lockstep_bringup_gives_the_same_csv_and_metrics_every_time(paper_lockstep, tmp_path,
                                                                    ros_env):
    """A second lockstep run of the sliding controller writes the same CSV and metrics."""
    _, first = paper_lockstep
    r = subprocess.run([executable('bringup'), '--experiment', 'paper', '--mode', 'lockstep',
                        '--controllers', 'sliding', '--out', str(tmp_path),
                        '--domain-id', ros_env['ROS_DOMAIN_ID']], env=ros_env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert (tmp_path / 'signals.csv').read_bytes() == \
        (first / 'signals-sliding.csv').read_bytes()
    again = json.loads((tmp_path / 'metrics.json').read_text())['runs'][0]
    _compare(again, metrics(first)['sliding'], 'sliding', rel=0.0, abs_=0.0)


def test_every_bag_holds_the_whole_run(paper_lockstep):
    """Each bag holds every message published (counts in runs.json), the goal, and every tick
    from t = 0 with none missing."""
    _, out = paper_lockstep
    runs = json.loads((out / 'runs.json').read_text())
    assert runs['status'] == 'ok' and runs['error'] is None
    for run in runs['runs']:
        check_complete_bag(run, lockstep=True)


def test_run_records_say_ok_and_name_the_executables(paper_lockstep):
    """run.json of each run: status ok, no error, the processes it started, the domain id."""
    _, out = paper_lockstep
    for controller in ('sliding', 'pd'):
        run = json.loads((out / 'bags' / f'{controller}.run.json').read_text())
        assert run['status'] == 'ok' and run['error'] is None and run['arrived'] is True
        assert set(run['executables']) == {'record', 'sim', 'parameter', 'servo'}
        assert isinstance(run['domain_id'], int)


def _compare(fresh, committed, where='', rel=REL_TOL, abs_=ABS_TOL):
    """Every value of ``committed`` (but NOT_COMPARED keys) is in ``fresh``: floats within
    rel / abs_, everything else equal."""
    if isinstance(committed, dict):
        for key, value in committed.items():
            if key not in NOT_COMPARED:
                assert key in fresh, f'{where}.{key} missing'
                _compare(fresh[key], value, f'{where}.{key}', rel, abs_)
    elif isinstance(committed, list):
        assert isinstance(fresh, list) and len(fresh) == len(committed), where
        for i, (a, b) in enumerate(zip(fresh, committed, strict=True)):
            _compare(a, b, f'{where}[{i}]', rel, abs_)
    elif isinstance(committed, float):
        assert fresh == pytest.approx(committed, rel=rel, abs=abs_), where
    else:
        assert fresh == committed, where


def test_a_fresh_lockstep_run_gives_the_committed_numbers(paper_lockstep):
    """Every value of results/paper-lockstep/metrics.json (as committed) is what a fresh
    lockstep run gives, floats within REL_TOL (ABS_TOL near zero)."""
    _, out = paper_lockstep
    committed = {m['controller']: m for m in json.loads(COMMITTED.read_text())['runs']}
    fresh = metrics(out)
    assert set(fresh) == set(committed)
    for controller, values in committed.items():
        _compare(fresh[controller], values, controller)


def test_a_lockstep_goal_times_out_on_sim_time(tmp_path):
    """A goal that cannot arrive (a tolerance below what the arm reaches within the limit:
    1e-16 m) ends after goal_timeout_s of the servo's stamps, sim time in lockstep, then
    settle_s: the bag spans about 1.0 + 0.5 s of sim time after the goal, not the several
    times more a wall-clock limit gives a loop that runs faster than real time."""
    import os

    import yaml

    from puma_osc.ros import bag as rbag
    from puma_osc.ros.osc_msgs import decode_state
    from puma_osc.ros.paths import config_path
    exp = yaml.safe_load(config_path('experiments', 'paper.yaml').read_text())
    exp.update(controllers=['sliding'], tolerance_m=1e-16, goal_timeout_s=1.0, settle_s=0.5,
               analysis_window_s=1.0)
    path = tmp_path / 'unreachable.yaml'
    path.write_text(yaml.safe_dump(exp))
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain_id()))
    r = subprocess.run([executable('bringup'), '--experiment', str(path), '--mode', 'lockstep',
                        '--out', str(tmp_path / 'out'), '--no-analyze'], capture_output=True,
                       text=True, timeout=300, env=env)
    assert r.returncode == 1, r.stdout[-2000:]  # it did not arrive: a failed run
    assert 'did NOT arrive' in r.stdout, r.stdout[-2000:]
    states = [decode_state(m.msg) for m in
              rbag.read_topics(tmp_path / 'out' / 'bags' / 'sliding', ['/osc/state'])
              ['/osc/state']]
    moving = [s['stamp_ns'] for s in states if int(s['goal_seq'][0]) == 1]
    span_s = (moving[-1] - moving[0]) * 1e-9
    assert 1.0 + 0.5 - 0.05 <= span_s <= 1.0 + 0.5 + 0.2, span_s


def test_the_run_record_says_up_to_where_every_run_records(paper_lockstep):
    """recorded_until_ns = the arrival tick's stamp (the first within 1 mm of the goal) plus
    settle_s, on the servo's stamps; the bag goes on past it (the stop takes a few ticks), and
    an analysis up to it gives the same numbers on every lockstep run (make robustness)."""
    import numpy as np

    from puma_osc.ros import bag as rbag
    from puma_osc.ros.osc_msgs import decode_state
    _, out = paper_lockstep
    for run in json.loads((out / 'runs.json').read_text())['runs']:
        states = [decode_state(m.msg) for m in
                  rbag.read_topics(run['bag'], ['/osc/state'])['/osc/state']]
        moving = [s for s in states if int(s['goal_seq'][0]) == 1]
        arrival = next(s['stamp_ns'] for s in moving
                       if np.linalg.norm(s['x_tilde'][:2]) <= 1e-3)
        assert run['recorded_until_ns'] == arrival + 2_500_000_000, run['controller']
        assert moving[-1]['stamp_ns'] >= run['recorded_until_ns']

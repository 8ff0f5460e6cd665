"""The 6-DOF experiment (config/experiments/spatial.yaml) end to end in lockstep: all six
joints move, the task point goes straight at V_max, the tool turns 30 deg, and it arrives; the
bags hold the whole run."""

import json
import subprocess

from conftest import next_domain_id
from graph import check_complete_bag, executable
import numpy as np
import pytest
import yaml

from puma_osc.ros import bag
from puma_osc.ros.paths import config_path

pytestmark = pytest.mark.e2e

V_MAX = 0.381  # [m/s] config/servo.yaml


@pytest.fixture(scope='module')
def spatial(tmp_path_factory):
    """One lockstep bringup of the spatial experiment (sliding and velocity_pd)."""
    out = tmp_path_factory.mktemp('spatial')
    env_domain = str(next_domain_id())
    r = subprocess.run([executable('bringup'), '--experiment', 'spatial', '--mode', 'lockstep',
                        '--out', str(out), '--domain-id', env_domain], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    runs = json.loads((out / 'runs.json').read_text())['runs']
    metrics = {m['controller']: m for m in json.loads((out / 'metrics.json').read_text())['runs']}
    return {r['controller']: (r, metrics[r['controller']]) for r in runs}


def test_the_experiment_frees_every_joint_and_turns_the_tool():
    """spatial.yaml: coords spatial, no held joint, a 0.30 m move and a 30 deg turn."""
    exp = yaml.safe_load(config_path('experiments', 'spatial.yaml').read_text())
    assert exp['coords'] == 'spatial' and exp['sim']['held_joints'] == []
    assert exp['controllers'] == ['sliding', 'velocity_pd']


@pytest.mark.parametrize('controller', ['sliding', 'velocity_pd'])
def test_spatial_move_is_straight_at_vmax_and_arrives(spatial, controller):
    """Straight to 0.5 mm, cruise within 3 % of V_max, final position error <= 0.1 mm and
    orientation error <= 1e-3 rad, settled within 1.2 s, no saturation; the goal is 0.30 m
    away and 30 deg (pi/6 about the tool axis, the c coordinate) turned."""
    _, m = spatial[controller]
    assert m['coords'] == 'spatial'
    assert m['distance_m'] == pytest.approx(0.30, abs=1e-4)
    assert m['path_deviation_max_m'] <= 0.5e-3
    assert abs(m['cruise_speed_mps'] / V_MAX - 1.0) <= 0.03
    assert m['final_error_m'] <= 0.1e-3
    assert m['final_orientation_error_rad'] <= 1e-3
    assert m['settle_time_s'] <= 1.2
    assert m['saturation_fraction'] == 0.0
    (goal,) = m['goals']
    assert goal['accepted'] and goal['recorded']
    start_orientation = np.array([np.pi / 2, 0.0, 0.0])
    turn = np.array(goal['x_goal'][3:]) - start_orientation
    np.testing.assert_allclose(turn, [0.0, 0.0, np.pi / 6], atol=1e-6)


@pytest.mark.parametrize('controller', ['sliding', 'velocity_pd'])
def test_every_joint_moves_and_the_bag_is_complete(spatial, controller):
    """All six joints move (by more than 1 deg); the bag holds every message from tick 0 on."""
    run, _ = spatial[controller]
    msgs = check_complete_bag(run, lockstep=True)
    q = np.array([m.msg.position for m in msgs['/joint_states']])
    travel = np.degrees(q.max(axis=0) - q.min(axis=0))
    assert np.all(travel > 1.0), travel
    assert bag.topic_counts(run['bag'])['/clock'] == run['messages']['/clock']['published']


def test_the_sliding_run_reaches_its_layer_and_stays_well_inside(spatial):
    """Like the planar move: the arm starts outside the boundary layer and enters it within
    0.1 s, and after reaching it max |s_i| / phi_i <= 0.8. Before eq. (23) took the
    orientation rates in length units, the turn widened the position layer above
    s_Z and the run started inside."""
    _, m = spatial['sliding']
    assert m['starts_outside_boundary_layer'] is True
    assert m['boundary_layer_entry_s'] <= 0.1
    assert m['s_over_phi_after_reaching'] <= 0.8
    assert m['stays_in_boundary_layer_after_entry'] is True

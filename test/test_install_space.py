"""The package as a ROS 2 user gets it: colcon build, then run from the install space alone.

The package is copied into a fresh workspace (``<tmp>/ws/src/puma_osc``) and built with
``colcon build --packages-select puma_osc`` (colcon-ros, from the pinned requirements). The
environment is what ``source install/setup.bash`` gives (AMENT_PREFIX_PATH, PYTHONPATH of the
install space; nothing of the checkout), the working directory is outside the checkout, and
each executable is found as ``ros2 run puma_osc NAME`` finds it: ``<prefix from the ament
index>/lib/puma_osc/NAME``. ``model --json`` and a lockstep ``bringup`` of the paper
experiment then run from there; bringup's siblings, its YAMLs and its Python modules must all
be the install space's.
"""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

from conftest import next_domain_id
import pytest

from puma_osc.ros.paths import EXECUTABLES

pytestmark = pytest.mark.e2e

ROOT = Path(__file__).resolve().parents[1]
COPY_IGNORE = shutil.ignore_patterns('.venv', 'build', 'install', 'log', 'results', '.git',
                                     '__pycache__', '*.egg-info', '.pytest_cache', '.ruff_cache',
                                     'bags')
Q = ['0', '1.0472', '-2.9671', '0', '0.3491', '0']


def _inside(path, root: Path) -> bool:
    try:
        Path(path).resolve().relative_to(root)
        return True
    except ValueError:
        return False


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    """(prefix of puma_osc from the ament index, the sourced environment, a work directory)."""
    colcon = Path(sys.executable).parent / 'colcon'
    assert colcon.is_file(), f'{colcon} not found: colcon is in requirements.in (make install)'
    ws = tmp_path_factory.mktemp('ws')
    shutil.copytree(ROOT, ws / 'src' / 'puma_osc', ignore=COPY_IGNORE)
    base = {k: v for k, v in os.environ.items()
            if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH')}
    base['PATH'] = f'{colcon.parent}{os.pathsep}{base.get("PATH", "")}'
    build = subprocess.run([str(colcon), 'build', '--packages-select', 'puma_osc'], cwd=ws,
                           env=base, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    sourced = subprocess.run(['bash', '-c', 'source install/setup.bash && env -0'], cwd=ws,
                             env=base, capture_output=True, timeout=60)
    assert sourced.returncode == 0, sourced.stderr
    env = dict(item.split('=', 1) for item in sourced.stdout.decode().split('\0') if '=' in item)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    work = tmp_path_factory.mktemp('elsewhere')
    found = subprocess.run(
        [sys.executable, '-c', 'from ament_index_python.packages import get_package_prefix; '
         "print(get_package_prefix('puma_osc'))"], cwd=work, env=env, capture_output=True,
        text=True, timeout=60)
    assert found.returncode == 0, found.stderr
    prefix = Path(found.stdout.strip())
    assert prefix == ws / 'install' / 'puma_osc'
    return prefix, env, work


def test_the_environment_holds_the_install_space_and_not_the_checkout(install):
    """PYTHONPATH and AMENT_PREFIX_PATH name the install space; nothing names the checkout."""
    prefix, env, work = install
    assert not _inside(work, ROOT)
    for var in ('PYTHONPATH', 'AMENT_PREFIX_PATH'):
        entries = [e for e in env.get(var, '').split(os.pathsep) if e]
        assert entries and all(_inside(e, prefix) for e in entries), (var, entries)


def test_colcon_installs_every_executable_and_the_shared_files(install):
    """lib/puma_osc has every console script; share/puma_osc has package.xml, the YAMLs of
    every node, the experiments, the launch file and the URDF."""
    prefix, _, _ = install
    for name in EXECUTABLES:
        assert os.access(prefix / 'lib' / 'puma_osc' / name, os.X_OK), name
    share = prefix / 'share' / 'puma_osc'
    for rel in ('package.xml', 'config/sim.yaml', 'config/parameter.yaml', 'config/servo.yaml',
                'config/experiments/paper.yaml', 'config/experiments/spatial.yaml',
                'launch/puma_osc.launch.py', 'urdf/puma560.urdf'):
        assert (share / rel).is_file(), rel


def test_the_install_space_imports_and_resolves_its_own_copy(install):
    """From the install space, puma_osc is imported from it, its share dir is the install's and
    its siblings are <prefix>/lib/puma_osc/NAME."""
    prefix, env, work = install
    code = ('import json, puma_osc.ros.paths as p, sim_bridge; print(json.dumps([p.__file__, '
            'sim_bridge.__file__, str(p.share_dir()), p.executable("sim")]))')
    r = subprocess.run([sys.executable, '-c', code], cwd=work, env=env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    module, sim_module, share, sim = json.loads(r.stdout)
    assert _inside(module, prefix) and _inside(sim_module, prefix)
    assert Path(share) == prefix / 'share' / 'puma_osc'
    assert sim == [str(prefix / 'lib' / 'puma_osc' / 'sim')]


def test_model_json_from_the_install_space(install):
    """``<prefix>/lib/puma_osc/model --q .. --json`` prints the model at the start pose."""
    prefix, env, work = install
    r = subprocess.run([str(prefix / 'lib' / 'puma_osc' / 'model'), '--q', *Q, '--json'],
                       cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out['coords'] == 'planar'
    assert out['x'][:2] == pytest.approx([0.671, 0.879], abs=1e-3)
    assert len(out['Lambda']) == 3 and out['condition_number'] > 1.0


@pytest.fixture(scope='module')
def bringup_run(install):
    """A lockstep bringup of the paper experiment from the install space."""
    prefix, env, work = install
    env = dict(env, ROS_DOMAIN_ID=str(next_domain_id()))
    out = work / 'paper'
    r = subprocess.run([str(prefix / 'lib' / 'puma_osc' / 'bringup'), '--experiment', 'paper',
                        '--mode', 'lockstep', '--out', str(out)], cwd=work, env=env,
                       capture_output=True, text=True, timeout=600)
    return r, out


def test_bringup_from_the_install_space_runs_its_siblings(install, bringup_run):
    """bringup exits 0, every run is ok with complete bags, and every process it started was
    an executable of <prefix>/lib/puma_osc."""
    prefix, _, _ = install
    r, out = bringup_run
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    runs = json.loads((out / 'runs.json').read_text())
    assert runs['status'] == 'ok'
    for run in runs['runs']:
        assert run['status'] == 'ok' and run['messages_complete'], run
        assert set(run['executables']) == {'record', 'sim', 'parameter', 'servo'}
        for name, argv in run['executables'].items():
            assert argv[0] == str(prefix / 'lib' / 'puma_osc' / name), argv


def test_bringup_from_the_install_space_meets_the_fidelity_targets(bringup_run):
    """Sliding: outside the layer at the start, inside within 0.1 s, path deviation <= 0.5 mm,
    cruise within 3 % of V_max, final error <= 0.1 mm, settled within 1.2 s, no saturation;
    PD >= 10 mm off the line and >= 20 times sliding."""
    _, out = bringup_run
    runs = {m['controller']: m for m in json.loads((out / 'metrics.json').read_text())['runs']}
    s, pd = runs['sliding'], runs['pd']
    assert s['starts_outside_boundary_layer'] is True
    assert s['boundary_layer_entry_s'] <= 0.1
    assert s['path_deviation_max_m'] <= 0.5e-3
    assert abs(s['cruise_speed_ratio'] - 1.0) <= 0.03
    assert s['final_error_m'] <= 0.1e-3
    assert s['settle_time_s'] <= 1.2
    assert s['saturation_fraction'] == 0.0
    assert pd['path_deviation_max_m'] >= 10e-3
    assert pd['path_deviation_max_m'] >= 20 * s['path_deviation_max_m']

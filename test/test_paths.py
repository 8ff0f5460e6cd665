"""puma_osc.ros.paths finds the executables and the shared files in every layout.

Fake trees for each layout (colcon install, pip/venv, ament index, source checkout) check the
order of the look-up; the real venv and the real checkout run ``model``. The real colcon install
space is test_install_space.py.
"""

import ast
import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

from puma_osc.ros import paths

pytestmark = pytest.mark.pure

ROOT = Path(__file__).resolve().parents[1]
Q = ['0', '1.0472', '-2.9671', '0', '0.3491', '0']


def _exe(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('#!/bin/sh\n')
    path.chmod(0o755)
    return path


def _module(prefix: Path) -> Path:
    """Where paths.py sits in an install prefix."""
    return prefix / 'lib' / 'python3.11' / 'site-packages' / 'puma_osc' / 'ros' / 'paths.py'


def _register(prefix: Path):
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'puma_osc'
    index.parent.mkdir(parents=True, exist_ok=True)
    index.write_text('')
    (prefix / 'share' / 'puma_osc' / 'config').mkdir(parents=True, exist_ok=True)


def test_colcon_install_runs_its_own_siblings(tmp_path):
    """Modules in <prefix>/lib/pythonX.Y/site-packages: <prefix>/lib/puma_osc/NAME wins over
    the ament index, a venv beside the interpreter and PATH."""
    prefix = tmp_path / 'install' / 'puma_osc'
    own = _exe(prefix / 'lib' / 'puma_osc' / 'bringup')
    other = tmp_path / 'other'
    _register(other)
    _exe(other / 'lib' / 'puma_osc' / 'bringup')
    venv_bin = tmp_path / 'venv' / 'bin'
    _exe(venv_bin / 'bringup')
    argv = paths.resolve_executable('bringup', module_file=_module(prefix),
                                    python=str(venv_bin / 'python'),
                                    environ={'AMENT_PREFIX_PATH': str(other),
                                             'PATH': str(venv_bin)})
    assert argv == [str(own)]


def test_venv_runs_the_console_scripts_in_its_bin(tmp_path):
    """Modules in <venv>/lib/pythonX.Y/site-packages: <venv>/bin/NAME."""
    venv = tmp_path / 'venv'
    own = _exe(venv / 'bin' / 'sim')
    argv = paths.resolve_executable('sim', module_file=_module(venv),
                                    python='/usr/bin/python3', environ={'PATH': ''})
    assert argv == [str(own)]


def test_ament_index_then_interpreter_then_path_when_not_installed_here(tmp_path):
    """Modules outside any prefix or checkout: the ament index (ros2 run's look-up), then the
    interpreter's directory, then PATH, in this order."""
    module = tmp_path / 'loose' / 'puma_osc' / 'ros' / 'paths.py'
    ament = tmp_path / 'ws' / 'install' / 'puma_osc'
    _register(ament)
    in_index = _exe(ament / 'lib' / 'puma_osc' / 'goal')
    beside = _exe(tmp_path / 'venv' / 'bin' / 'goal')
    on_path = _exe(tmp_path / 'path' / 'goal')
    python = str(tmp_path / 'venv' / 'bin' / 'python')
    env = {'AMENT_PREFIX_PATH': str(ament), 'PATH': str(on_path.parent)}
    resolve = paths.resolve_executable
    assert resolve('goal', module_file=module, python=python, environ=env) == [str(in_index)]
    in_index.unlink()
    assert resolve('goal', module_file=module, python=python, environ=env) == [str(beside)]
    beside.unlink()
    assert resolve('goal', module_file=module, python=python, environ=env) == [str(on_path)]


def test_checkout_with_nothing_installed_runs_the_modules_from_the_checkout(tmp_path):
    """A checkout (setup.py, package.xml) and no executable anywhere: python -c that imports
    the module's main from the checkout."""
    root = tmp_path / 'src'
    (root / 'puma_osc').mkdir(parents=True)
    (root / 'setup.py').write_text('')
    (root / 'package.xml').write_text('')
    argv = paths.resolve_executable('record', module_file=root / 'puma_osc' / 'ros' / 'paths.py',
                                    python='/x/python', environ={'PATH': ''})
    assert argv[:2] == ['/x/python', '-c']
    assert repr(str(root)) in argv[2] and 'from puma_osc.nodes.record import main' in argv[2]


def test_nothing_anywhere_is_an_error_that_says_where_it_looked(tmp_path):
    """No layout holds it: ExecutableNotFound with the places looked at; unknown names too."""
    module = tmp_path / 'loose' / 'puma_osc' / 'ros' / 'paths.py'
    with pytest.raises(paths.ExecutableNotFound, match='looked at: .*loose'):
        paths.resolve_executable('servo', module_file=module, python=str(tmp_path / 'python'),
                                 environ={'PATH': ''})
    with pytest.raises(paths.ExecutableNotFound, match='expected one of'):
        paths.executable('rosbag')


def test_share_dir_follows_the_copy_that_runs(tmp_path):
    """share/puma_osc of the modules' prefix, else the checkout, else the ament index."""
    prefix = tmp_path / 'install' / 'puma_osc'
    _register(prefix)
    other = tmp_path / 'other'
    _register(other)
    env = {'AMENT_PREFIX_PATH': str(other)}
    assert paths.share_dir(_module(prefix), env) == prefix / 'share' / 'puma_osc'
    assert paths.share_dir(ROOT / 'puma_osc' / 'ros' / 'paths.py', env) == ROOT
    assert paths.share_dir(tmp_path / 'loose' / 'puma_osc' / 'ros' / 'paths.py', env) == \
        other / 'share' / 'puma_osc'
    assert paths.share_dir(_module(prefix), {'PUMA_OSC_SHARE': '/elsewhere'}) == \
        Path('/elsewhere')


def test_the_executable_table_is_setup_py_console_scripts():
    """paths.EXECUTABLES lists exactly setup.py's console_scripts, with the same modules."""
    tree = ast.parse((ROOT / 'setup.py').read_text())
    scripts = next(ast.literal_eval(k.value)['console_scripts'] for node in ast.walk(tree)
                   if isinstance(node, ast.Call) for k in node.keywords
                   if k.arg == 'entry_points')
    table = {}
    for line in scripts:
        name, target = (part.strip() for part in line.split('='))
        module, func = target.split(':')
        assert func == 'main', line
        table[name] = module
    assert table == paths.EXECUTABLES


def _run_model(argv, cwd):
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}
    r = subprocess.run([*argv, '--q', *Q, '--json'], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_the_real_checkout_runs_model_from_anywhere(tmp_path):
    """The checkout's source command runs `model --json` from another directory with no
    PYTHONPATH, importing the checkout."""
    out = _run_model(paths.source_command('model', ROOT, sys.executable), tmp_path)
    assert out['coords'] == 'planar' and len(out['x']) == 3


def test_the_real_venv_runs_its_console_script(tmp_path):
    """The venv of make install: its copy of paths resolves `model` to <venv>/bin/model."""
    venv = Path(sys.prefix)
    installed = sorted(venv.glob('lib/python3*/site-packages/puma_osc/ros/paths.py'))
    assert installed, f'puma_osc is not installed in {venv} (make install)'
    argv = paths.resolve_executable('model', module_file=installed[0], python=sys.executable,
                                    environ={'PATH': ''})
    assert argv == [str(venv / 'bin' / 'model')]
    out = _run_model(argv, tmp_path)
    assert out['coords'] == 'planar'

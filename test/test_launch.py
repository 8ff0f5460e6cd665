"""launch/puma_osc.launch.py against the package (ros2 launch is not installable here).

The file is read as Python source (its launch imports are not importable without a ROS 2
install): every Node it starts must be an installed executable of setup.py with a config file
that exists and names that node; every parameter it sets must be one the node declares (the
YAML lists exactly the declared ones, test_node_params.py); every LaunchConfiguration must be
declared, with choices equal to what the nodes accept; setup.py must install the file.
"""

import ast
from pathlib import Path

import pytest
import yaml

from puma_osc.control import servo_config as servo
from puma_osc.core.opspace import COORDS

pytestmark = pytest.mark.pure

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'launch' / 'puma_osc.launch.py'


def _calls(tree, name):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, 'id', getattr(n.func, 'attr', None)) == name]


def _kw(call, name):
    for k in call.keywords:
        if k.arg == name:
            return k.value
    return None


@pytest.fixture(scope='module')
def tree():
    source = LAUNCH.read_text()
    compile(source, str(LAUNCH), 'exec')
    return ast.parse(source)


def _entry_points():
    setup = ast.parse((ROOT / 'setup.py').read_text())
    scripts = next(n for n in ast.walk(setup) if isinstance(n, ast.Dict)
                   and any(isinstance(k, ast.Constant) and k.value == 'console_scripts'
                           for k in n.keys))
    lines = ast.literal_eval(scripts.values[0])
    return {line.split('=')[0].strip() for line in lines}


def _arguments(tree):
    out = {}
    for call in _calls(tree, 'DeclareLaunchArgument'):
        name = call.args[0].value
        choices = _kw(call, 'choices')
        out[name] = (_kw(call, 'default_value').value,
                     ast.literal_eval(choices) if choices is not None else None)
    return out


def test_every_node_is_an_installed_executable_with_its_config(tree):
    nodes = _calls(tree, 'Node')
    names = [_kw(n, 'executable').value for n in nodes]
    assert names == ['sim', 'parameter', 'servo']
    assert set(names) <= _entry_points()
    for node in nodes:
        exe = _kw(node, 'executable').value
        assert _kw(node, 'name').value == exe  # the YAML's top-level key matches the node
        files = [c.args[-1].value for c in _calls(node, 'join')]
        assert files == [f'{exe}.yaml']
        doc = yaml.safe_load((ROOT / 'config' / files[0]).read_text())
        declared = set(doc[exe]['ros__parameters'])
        overrides = next(a for a in _kw(node, 'parameters').elts if isinstance(a, ast.Dict))
        keys = {k.value for k in overrides.keys}
        assert keys <= declared, keys - declared


def test_every_launch_configuration_is_declared_with_the_nodes_choices(tree):
    args = _arguments(tree)
    used = {c.args[0].value for c in _calls(tree, 'LaunchConfiguration')}
    assert used == set(args)
    assert args['clock_mode'] == ('realtime', list(servo.CLOCK_MODES))
    assert args['controller'] == ('sliding', list(servo.CONTROLLERS))
    assert args['coords'] == ('planar', list(COORDS))
    assert yaml.safe_load(args['held_joints'][0]) == [1, 4, 6]
    assert yaml.safe_load(args['start_on_goal'][0]) is False


def test_setup_installs_the_launch_file():
    source = (ROOT / 'setup.py').read_text()
    assert "share('launch', '*.launch.py')" in source
    assert LAUNCH.name.endswith('.launch.py')
    xml = (ROOT / 'package.xml').read_text()
    for dep in ('launch', 'launch_ros', 'ament_index_python'):
        assert f'<exec_depend>{dep}</exec_depend>' in xml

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
from puma_osc.core import robot
from puma_osc.core.opspace import COORDS
from puma_osc.core.parameter_level import PARAMETER_NODE_PARAMETERS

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
    # the default is the planar experiment: the joints it holds (1-based), as the servo
    # expects for planar coordinates
    assert [j - 1 for j in yaml.safe_load(args['held_joints'][0])] == list(robot.PLANAR_HELD)


def _overrides(node) -> dict:
    """{parameter: launch argument name or literal value} of a Node call."""
    d = next(a for a in _kw(node, 'parameters').elts if isinstance(a, ast.Dict))
    out = {}
    for k, v in zip(d.keys, d.values, strict=True):
        if isinstance(v, ast.Call):  # LaunchConfiguration('name')
            out[k.value] = ('arg', v.args[0].value)
        elif isinstance(v, ast.Name):
            out[k.value] = ('var', v.id)
        else:
            out[k.value] = ('value', ast.literal_eval(v))
    return out


def _variables(tree) -> dict:
    """{variable: launch argument name} of the ``x = LaunchConfiguration('name')`` lines."""
    return {n.targets[0].id: n.value.args[0].value for n in ast.walk(tree)
            if isinstance(n, ast.Assign) and isinstance(n.value, ast.Call)
            and getattr(n.value.func, 'id', None) == 'LaunchConfiguration'}


@pytest.mark.parametrize('executable, table', [
    ('servo', servo.SERVO_PARAMETERS), ('parameter', PARAMETER_NODE_PARAMETERS)])
def test_every_value_the_launch_can_give_a_controller_is_one_it_accepts(tree, executable,
                                                                          table):
    """Each parameter the launch file sets on the servo and the parameter node, with every
    choice of its launch argument (or its default), read as YAML as launch does, passes the
    node's own parameter check (puma_osc.core.params.Param.check)."""
    node = next(n for n in _calls(tree, 'Node') if _kw(n, 'executable').value == executable)
    args, variables = _arguments(tree), _variables(tree)
    by_name = {p.name: p for p in table}
    for param, (kind, what) in _overrides(node).items():
        assert param in by_name, f'{executable} has no parameter {param}'
        if kind == 'value':
            values = [what]
        else:
            default, choices = args[variables[what] if kind == 'var' else what]
            values = [yaml.safe_load(v) for v in (choices or [default])]
        for value in values:
            by_name[param].check(value)  # raises ConfigError with the reason


def test_setup_installs_the_launch_file():
    source = (ROOT / 'setup.py').read_text()
    assert "share('launch', '*.launch.py')" in source
    xml = (ROOT / 'package.xml').read_text()
    for dep in ('launch', 'launch_ros', 'ament_index_python'):
        assert f'<exec_depend>{dep}</exec_depend>' in xml

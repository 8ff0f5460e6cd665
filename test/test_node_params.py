"""The nodes' declared parameters against config/<node>.yaml (in-process, no YAML loaded).

Each node class is instantiated with rclpy initialised and no parameter overrides, so what it
reports is its code defaults; they must equal the YAML that documents them, and every one must
carry a description (unit, paper symbol).
"""

import math
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter
import yaml

from puma_osc.control.servo_config import SERVO_PARAMETERS, make_servo_config
from puma_osc.core.errors import ConfigError
from puma_osc.core.parameter_level import PARAMETER_NODE_PARAMETERS
from puma_osc.nodes.parameter import ParameterNode
from puma_osc.nodes.servo import ServoNode
from sim_bridge.sim_node import SimNode

pytestmark = pytest.mark.dds

CONFIG = Path(__file__).resolve().parents[1] / 'config'
# Declared by rclpy itself for every node, not by ours.
RCLPY_PARAMETERS = {'use_sim_time', 'start_type_description_service'}
NODES = {'servo': ServoNode, 'parameter': ParameterNode, 'sim': SimNode}


def yaml_parameters(name: str) -> dict:
    doc = yaml.safe_load((CONFIG / f'{name}.yaml').read_text())
    assert list(doc) == [name], f'{name}.yaml: expected one top-level key {name!r}'
    return doc[name]['ros__parameters']


def value_of(node, name: str):
    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:  # declared with a type and no default
        return None


@pytest.fixture(scope='module')
def declared():
    """{node name: {parameter: (value, description)}} of each node built with its defaults."""
    rclpy.init(args=[])
    out = {}
    try:
        for name, cls in NODES.items():
            node = cls()
            try:
                names = set(node.list_parameters([], 0).names) - RCLPY_PARAMETERS
                out[name] = {n: (value_of(node, n), node.describe_parameter(n).description)
                             for n in names}
            finally:
                if name == 'sim':
                    node.plant.close()
                node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return out


def same(code, documented) -> bool:
    """Equal values; floats to the last bit or two (the YAML prints them in decimal)."""
    if isinstance(code, bool) or isinstance(documented, bool):
        return code is documented
    if isinstance(code, (int, float)) and isinstance(documented, (int, float)):
        return math.isclose(code, documented, rel_tol=1e-15, abs_tol=0.0)
    if isinstance(code, (list, tuple)) or hasattr(code, 'tolist'):
        code = list(code)
        return len(code) == len(documented) and all(map(same, code, documented))
    return code == documented


@pytest.mark.parametrize('name', sorted(NODES))
def test_the_yaml_lists_exactly_the_declared_parameters(declared, name):
    """config/<node>.yaml names every parameter the node declares, and no other."""
    assert sorted(declared[name]) == sorted(yaml_parameters(name))


def _cases():
    for name in sorted(NODES):
        for param in yaml_parameters(name):
            yield pytest.param(name, param, id=f'{name}.{param}')


@pytest.mark.parametrize('name, param', list(_cases()))
def test_code_default_matches_the_yaml(declared, name, param):
    """The node's code default of the parameter equals the value in config/<node>.yaml."""
    documented = yaml_parameters(name)[param]
    assert param in declared[name], f'{param} is in {name}.yaml but not declared'
    value = declared[name][param][0]
    if name == 'sim' and param == 'held_joints':
        assert value is None and documented == []  # declared without a default: unset = none
        return
    assert same(value, documented), (value, documented)


@pytest.mark.parametrize('name', sorted(NODES))
def test_every_declared_parameter_has_a_description(declared, name):
    """No parameter of the node is declared without a description."""
    empty = [p for p, (_, description) in declared[name].items() if not description.strip()]
    assert empty == []


# -- the tables without ROS, and live changes ---------------------------------------------------

TABLES = {'servo': SERVO_PARAMETERS, 'parameter': PARAMETER_NODE_PARAMETERS}


@pytest.mark.parametrize('name', sorted(TABLES))
def test_the_table_is_the_yaml(name):
    """The node's parameter table has exactly the YAML's names and defaults, every one with a
    unit in its description (no rclpy needed)."""
    table = TABLES[name]
    documented = yaml_parameters(name)
    assert [p.name for p in table] == list(documented)
    for p in table:
        assert same(p.default, documented[p.name]), p.name
        assert p.kind in ('str', 'bool') or '[' in p.description, p.name
        p.check(documented[p.name])  # the YAML's value passes the table's own check


def test_the_servo_configuration_refuses_what_its_table_refuses():
    """Out of bounds, unknown choice, cond_hold <= cond_slow: ConfigError with the name."""
    base = {p.name: p.default for p in SERVO_PARAMETERS}
    for name, value, words in (('lam', -1.0, 'lam'), ('controller', 'lqr', 'controller'),
                               ('cond_hold', 50.0, 'cond_hold'), ('goal_path_samples', 1.5,
                                                                   'integer')):
        with pytest.raises(ConfigError, match=words):
            make_servo_config({**base, name: value})


@pytest.fixture
def live_servo(ros_env):
    rclpy.init(args=[], domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = ServoNode()
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_a_live_gain_change_takes_effect(live_servo):
    """``ros2 param set /servo lam 10`` reaches the law: the rule's gains have lambda 10 (an
    integer is taken as a float)."""
    result = live_servo.set_parameters([Parameter('lam', value=10)])[0]
    assert result.successful, result.reason
    np.testing.assert_array_equal(live_servo.rule.config.gains.lam, [10.0, 10.0, 10.0])
    assert live_servo.cfg.values['lam'] == 10.0


def test_read_only_and_invalid_changes_are_refused_with_the_reason(live_servo):
    """A parameter that cannot change live is refused (not silently ignored), as is a value
    out of bounds or one the configuration refuses; nothing changes."""
    before = live_servo.rule.config
    for name, value, words in (('controller', 'pd', 'read-only'), ('lam', -5.0, 'lam'),
                               ('cond_slow', 500.0, 'cond_hold')):
        result = live_servo.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and words in result.reason, (name, result.reason)
    assert live_servo.rule.config is before


def test_an_unknown_override_is_an_error_with_a_hint(ros_env):
    """A misspelt or old parameter name (here the old ``dynamics_timeout``) stops the node
    with the name it probably meant, instead of being ignored."""
    rclpy.init(args=['--ros-args', '-p', 'dynamics_timeout:=0.1'],
               domain_id=int(ros_env['ROS_DOMAIN_ID']))
    try:
        with pytest.raises(ConfigError, match='dynamics_timeout_s'):
            ServoNode()
    finally:
        rclpy.try_shutdown()

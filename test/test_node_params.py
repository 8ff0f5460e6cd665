"""The nodes' declared parameters against config/<node>.yaml (in-process, no YAML loaded).

Each node class is instantiated with rclpy initialised and no parameter overrides, so what it
reports is its code defaults; they must equal the YAML that documents them, and every one must
carry a description (unit, paper symbol).
"""

import math
from pathlib import Path

import pytest
import rclpy
from rclpy.exceptions import ParameterUninitializedException
import yaml

from puma_osc.nodes.parameter import ParameterNode
from puma_osc.nodes.servo import ServoNode
from sim_bridge.sim_node import SimNode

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

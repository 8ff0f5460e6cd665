"""package.xml declares what the code imports: every ROS package (messages, services, rclpy,
launch, the ament index) and every third-party Python module of puma_osc, sim_bridge and the
launch file is an <exec_depend> (a rosdep key), so that `rosdep install` on a Jazzy machine
brings what `ros2 run` needs."""

import ast
from pathlib import Path
import sys
import xml.etree.ElementTree as ET

import pytest

pytestmark = pytest.mark.pure

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ('puma_osc', 'sim_bridge', 'launch')
ROS = {'rclpy', 'launch', 'launch_ros', 'ament_index_python'}
THIRD_PARTY = {  # module -> its rosdep key
    'numpy': 'python3-numpy', 'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
    'pinocchio': 'pinocchio', 'eigenpy': 'eigenpy', 'pybullet': 'python3-pybullet-pip',
    'rosbags': 'python3-rosbags-pip',
}
OURS = {'puma_osc', 'sim_bridge', 'conftest', 'graph'}


def imported_modules() -> set:
    names = set()
    for folder in SOURCES:
        for path in (ROOT / folder).rglob('*.py'):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names |= {a.name.split('.')[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names.add(node.module.split('.')[0])
    return names


def exec_depends() -> set:
    root = ET.parse(ROOT / 'package.xml').getroot()
    return {e.text.strip() for e in root.iter('exec_depend')}


def test_every_imported_package_is_an_exec_depend():
    deps = exec_depends()
    missing = []
    for name in sorted(imported_modules() - OURS):
        if name in sys.stdlib_module_names:
            continue
        key = THIRD_PARTY.get(name, name)
        is_ros = name in ROS or name.endswith(('_msgs', '_srvs', '_interfaces'))
        assert is_ros or name in THIRD_PARTY, f'{name}: imported, neither ROS nor a known key'
        if key not in deps:
            missing.append(f'{name} ({key})')
    assert not missing, f'imported but not in package.xml: {missing}'


def test_the_check_sees_the_message_packages():
    # the check is only as good as the scan: it must find what the nodes plainly import
    names = imported_modules()
    assert {'sensor_msgs', 'visualization_msgs', 'rclpy', 'pinocchio', 'numpy'} <= names

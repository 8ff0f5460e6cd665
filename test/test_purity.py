"""Purity by folder: every module under a pure folder imports no ROS and no plotting.

The pure folders are ``puma_osc/core`` (robot, model, operational space, goals, obstacles),
``puma_osc/control`` (the laws, bounds, the servo rule, the schedulers) and
``sim_bridge/core`` (the plant and the command checks). The test walks them: a module added
there is checked without editing a list. Which pure folder may import which is
test/test_layering.py's.
"""

import ast
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = pytest.mark.pure

ROOT = Path(__file__).resolve().parents[1]
PURE_FOLDERS = ('puma_osc/core', 'puma_osc/control', 'sim_bridge/core')
ALLOWED_THIRD_PARTY = {'numpy', 'pinocchio', 'eigenpy'}
ALLOWED_BY_FOLDER = {'sim_bridge/core': {'pybullet'}}
FORBIDDEN_LOADED = ('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'visualization_msgs',
                    'builtin_interfaces', 'rosgraph_msgs', 'matplotlib')


def pure_modules():
    """(folder, module name) of every .py file under the pure folders."""
    out = []
    for folder in PURE_FOLDERS:
        for path in sorted((ROOT / folder).rglob('*.py')):
            rel = path.relative_to(ROOT).with_suffix('')
            parts = rel.parts[:-1] if rel.name == '__init__' else rel.parts
            out.append((folder, '.'.join(parts), path))
    return out


def imported_modules(path: Path, is_module=None) -> set:
    """Names of every module the file imports, also inside functions (absolute imports);
    with ``is_module``, also ``X.Y`` of each ``from X import Y`` for which it says True."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            if is_module is not None:
                names.update(f'{node.module}.{a.name}' for a in node.names
                             if is_module(f'{node.module}.{a.name}'))
    return names


def test_the_pure_folders_hold_the_math():
    """The folders exist and hold the modules the design names pure."""
    names = {name for _, name, _ in pure_modules()}
    for expected in ('puma_osc.core.opspace', 'puma_osc.core.goals', 'puma_osc.control.bounds',
                     'puma_osc.control.rule', 'puma_osc.control.sliding',
                     'sim_bridge.core.plant', 'sim_bridge.core.commands'):
        assert expected in names


@pytest.mark.parametrize('folder,name,path', pure_modules(), ids=lambda v: str(v))
def test_pure_module_imports_only_the_standard_library_numpy_and_pinocchio(folder, name,
                                                                           path):
    """Every import statement of a pure module (lazy ones too) names the standard library,
    numpy, Pinocchio, or a module of the pure folders."""
    allowed = ALLOWED_THIRD_PARTY | ALLOWED_BY_FOLDER.get(folder, set())
    pure_prefixes = tuple(f.replace('/', '.') for f in PURE_FOLDERS)
    bad = []
    for module in imported_modules(path):
        root = module.split('.')[0]
        if root in ('puma_osc', 'sim_bridge'):
            if not module.startswith(pure_prefixes):
                bad.append(module)
        elif root not in sys.stdlib_module_names and root not in allowed:
            bad.append(module)
    assert not bad, f'{name} imports {sorted(set(bad))}: a pure module may import only the ' \
                    f'standard library, {sorted(allowed)} and the pure folders {PURE_FOLDERS}'


def test_importing_every_pure_module_loads_no_ros_and_no_matplotlib():
    """Importing all pure modules in a fresh interpreter leaves rclpy, every ROS message
    package and matplotlib unloaded."""
    names = [name for _, name, _ in pure_modules()]
    code = ('import sys\n'
            f'for name in {names!r}:\n'
            '    __import__(name)\n'
            f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {FORBIDDEN_LOADED!r})\n"
            'print(bad)\n'
            'sys.exit(1 if bad else 0)\n')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr

"""The folders are the architecture: each imports only the folders below it.

Floors, lowest first (``LAYERS``): ``puma_osc.core`` (what a running node needs), then the
laws (``puma_osc.control``) beside the simulator's pure core (``sim_bridge.core``), the ROS
plumbing (``puma_osc.ros``), the executables (``puma_osc.nodes`` beside ``sim_bridge``'s
node), the analysis after a run, the experiment harness, the studies and the benchmarks.
A module may import its own folder and any floor below; a study (a module or a package
directly under ``puma_osc.studies``) is imported by nothing but itself. Every folder says in
its docstring what lives there and what it may import. The test walks the tree: a module
added anywhere is checked without editing a list.
"""

import ast
from pathlib import Path

import pytest
from test_purity import imported_modules

pytestmark = pytest.mark.pure

ROOT = Path(__file__).resolve().parents[1]
LAYERS = (
    ('puma_osc.core',),
    ('puma_osc.control', 'sim_bridge.core'),
    ('puma_osc.ros',),
    ('puma_osc.nodes', 'sim_bridge'),
    ('puma_osc.analysis',),
    ('puma_osc.experiment',),
    ('puma_osc.studies',),
    ('puma_osc.bench',),
)
"""Floors from the lowest; folders on one floor do not import each other."""


def folder_of(module: str) -> 'tuple[int, str]':
    """(floor, folder) of a dotted module name: the longest folder prefix decides."""
    best = None
    for floor, folders in enumerate(LAYERS):
        for folder in folders:
            if module == folder or module.startswith(folder + '.'):
                if best is None or len(folder) > len(best[1]):
                    best = (floor, folder)
    if best is None:
        raise LookupError(f'{module} lies in no floor of {LAYERS}')
    return best


def study_of(module: str) -> 'str | None':
    """'puma_osc.studies.<name>' for a module of a study, else None."""
    parts = module.split('.')
    return '.'.join(parts[:3]) if parts[:2] == ['puma_osc', 'studies'] and len(parts) > 2 \
        else None


def modules():
    """(dotted name, path) of every module of the two packages."""
    out = []
    for top in ('puma_osc', 'sim_bridge'):
        for path in sorted((ROOT / top).rglob('*.py')):
            rel = path.relative_to(ROOT).with_suffix('')
            parts = rel.parts[:-1] if rel.name == '__init__' else rel.parts
            out.append(('.'.join(parts), path))
    return out


def is_package_module(name: str) -> bool:
    """True when the dotted name is a module or package of the checkout."""
    path = ROOT / name.replace('.', '/')
    return path.with_suffix('.py').is_file() or (path / '__init__.py').is_file()


def package_imports(path: Path):
    """Dotted names this file imports from the two packages (lazy imports too), with the
    imported names of ``from X import Y`` resolved to modules where they are modules."""
    return {n for n in imported_modules(path, is_package_module)
            if n.split('.')[0] in ('puma_osc', 'sim_bridge')}


def violations(module: str, imports) -> list:
    """What ``module`` may not import of ``imports``, each with the rule it breaks."""
    if module in ('puma_osc', 'sim_bridge'):
        return []
    floor, folder = folder_of(module)
    bad = []
    for name in sorted(imports):
        if name in ('puma_osc', 'sim_bridge'):
            continue
        their_floor, their_folder = folder_of(name)
        study = study_of(name)
        if study is not None and study_of(module) != study:
            bad.append(f'{name} (a study is imported by nothing but itself)')
        elif their_folder != folder and their_floor >= floor:
            bad.append(f'{name} ({their_folder} is not below {folder})')
    return bad


@pytest.mark.parametrize('module,path', modules(), ids=lambda v: str(v))
def test_module_imports_only_its_own_folder_and_the_floors_below(module, path):
    """No import of a module points up, sideways, or into a study of another."""
    bad = violations(module, package_imports(path))
    assert not bad, f'{module} imports ' + '; '.join(bad)


def test_every_folder_says_what_lives_there_and_what_it_may_import():
    """Each package's __init__ has a docstring that names what it may import."""
    missing = []
    for init in sorted(list((ROOT / 'puma_osc').rglob('__init__.py'))
                       + list((ROOT / 'sim_bridge').rglob('__init__.py'))):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ''
        if 'import' not in doc:
            missing.append(str(init.relative_to(ROOT)))
    assert not missing, f'no docstring saying what the folder may import: {missing}'


def test_the_rule_sees_an_upward_import_and_a_study_imported_from_outside():
    """The checker itself: an import of a higher floor, of a sibling folder on the same floor
    and of a study from outside are each reported; downward imports are not."""
    assert violations('puma_osc.core.goals', {'puma_osc.control.gains'})
    assert violations('puma_osc.control.bounds', {'sim_bridge.core.plant'})
    assert violations('puma_osc.experiment.bringup', {'puma_osc.studies.rates'})
    assert violations('puma_osc.studies.rates', {'puma_osc.studies.robustness.run'})
    assert not violations('puma_osc.studies.robustness.run',
                          {'puma_osc.studies.robustness.report', 'puma_osc.experiment.bringup',
                           'puma_osc.core.robot'})
    assert not violations('sim_bridge.sim_node', {'sim_bridge.core.plant', 'puma_osc.ros.qos'})

"""Where the package's files are, in every layout it runs from.

Three layouts:

* **colcon install** (``colcon build``, what ``ros2 run`` runs): the modules in
  ``<prefix>/lib/pythonX.Y/site-packages``, the executables in ``<prefix>/lib/puma_osc``, the
  shared files in ``<prefix>/share/puma_osc`` (``<prefix>`` is in ``AMENT_PREFIX_PATH``).
* **pip / venv** (``make install``): the modules in ``<venv>/lib/pythonX.Y/site-packages``, the
  executables in ``<venv>/bin``, the shared files in ``<venv>/share/puma_osc``.
* **source** (a checkout, nothing installed): no executables; each runs as this interpreter
  with ``-c`` code that puts the checkout first on ``sys.path`` and calls the module's
  ``main()`` (what the console script does), so a child runs the same code as its parent
  whatever its working directory; the shared files are the checkout's.

``executable(name)`` and ``share_dir()`` look first where THIS copy of the package is installed
(the prefix its modules live in), so that an install space runs its own siblings and its own
YAMLs even when another copy (a venv, another workspace) is on PATH or in the ament index. A
checkout uses its own YAMLs, and an installed executable when there is one (``make install``
puts them in the venv), else runs its modules from the checkout.
"""

import os
from pathlib import Path
import shutil
import sys
from typing import List, Mapping, Optional

PACKAGE = 'puma_osc'

EXECUTABLES = {
    'sim': 'sim_bridge.sim_node',
    'parameter': 'puma_osc.nodes.parameter',
    'servo': 'puma_osc.nodes.servo',
    'goal': 'puma_osc.nodes.goal',
    'record': 'puma_osc.nodes.record',
    'analyze': 'puma_osc.analysis.analyze',
    'model': 'puma_osc.experiment.model_cli',
    'bringup': 'puma_osc.experiment.bringup',
    'bounds': 'puma_osc.studies.robustness.bounds_cli',
}
"""Executable name -> module whose ``main()`` it runs (setup.py's console_scripts; a test
checks that the two agree)."""

_THIS = Path(__file__)


class ExecutableNotFound(FileNotFoundError):
    """No layout holds the executable; the message lists where it was looked for."""


def install_prefix(module_file: Path = _THIS) -> Optional[Path]:
    """The install prefix of this package's modules, or None when they are not installed.

    ``<prefix>/lib/pythonX.Y/site-packages/puma_osc/ros/paths.py`` -> ``<prefix>``
    (``dist-packages`` too); a source checkout gives None.
    """
    p = Path(module_file)
    site = p.parents[2]
    if site.name not in ('site-packages', 'dist-packages') or len(p.parents) < 6:
        return None
    return p.parents[5]


def source_root(module_file: Path = _THIS) -> Optional[Path]:
    """The checkout this module is in (it holds setup.py and package.xml), else None."""
    root = Path(module_file).parents[2]
    if (root / 'setup.py').is_file() and (root / 'package.xml').is_file():
        return root
    return None


def _ament_prefixes(environ: Mapping[str, str]) -> List[Path]:
    """The prefixes of AMENT_PREFIX_PATH that register this package in the ament index."""
    out = []
    for entry in environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if entry and (Path(entry) / 'share' / 'ament_index' / 'resource_index' / 'packages'
                      / PACKAGE).is_file():
            out.append(Path(entry))
    return out


def source_command(name: str, root: Path, python: str) -> List[str]:
    """``[python, '-c', code]`` that runs ``name``'s ``main()`` from the checkout ``root``."""
    module = EXECUTABLES[name]
    code = (f'import sys; sys.path.insert(0, {str(root)!r}); sys.argv[0] = {name!r}; '
            f'from {module} import main; sys.exit(main())')
    return [python, '-c', code]


def resolve_executable(name: str, *, module_file: Path, python: str,
                       environ: Mapping[str, str]) -> List[str]:
    """The command line (argv) that runs the executable ``name`` of this package.

    Looked for in this order, the first that exists wins:

    1. the install prefix of this package's modules (``install_prefix``):
       ``<prefix>/lib/puma_osc/<name>`` (colcon), then ``<prefix>/bin/<name>`` (pip): an
       installed copy runs its own siblings;
    2. the ament index: ``<prefix>/lib/puma_osc/<name>`` for each prefix of AMENT_PREFIX_PATH
       that registers the package (what ``ros2 run`` finds);
    3. beside the interpreter: ``<dir of python>/<name>`` (a venv used without activating it);
    4. ``PATH``;
    5. a source checkout (``source_root``) with nothing installed: ``source_command``.

    Raises ExecutableNotFound (with every place looked at) when none has it.
    """
    if name not in EXECUTABLES:
        raise ExecutableNotFound(f'{name!r} is not an executable of {PACKAGE}: expected one '
                                 f'of {sorted(EXECUTABLES)}')
    looked = []

    def found(path: Path) -> bool:
        looked.append(str(path))
        return path.is_file() and os.access(path, os.X_OK)

    prefix = install_prefix(module_file)
    candidates = [] if prefix is None else [prefix / 'lib' / PACKAGE / name,
                                            prefix / 'bin' / name]
    candidates += [ament / 'lib' / PACKAGE / name for ament in _ament_prefixes(environ)]
    candidates.append(Path(python).parent / name)
    for candidate in candidates:
        if found(candidate):
            return [str(candidate)]
    on_path = shutil.which(name, path=environ.get('PATH', ''))
    if on_path:
        return [on_path]
    looked.append('PATH')
    root = source_root(module_file)
    if root is not None:
        return source_command(name, root, python)
    raise ExecutableNotFound(f'executable {name!r} of {PACKAGE} not found; looked at: '
                             + ', '.join(looked) + f' and for a source checkout around '
                             f'{module_file} (install the package: make install, or colcon '
                             'build and source install/setup.bash)')


def executable(name: str) -> List[str]:
    """The argv that runs this package's executable ``name`` (``resolve_executable`` for the
    running interpreter, this module's location and the environment)."""
    return resolve_executable(name, module_file=_THIS, python=sys.executable,
                              environ=os.environ)


def share_dir(module_file: Optional[Path] = None, environ: Optional[Mapping[str, str]] = None,
              prefix_of_python: Optional[str] = None) -> Path:
    """share/puma_osc of this copy of the package, or its source checkout.

    Order: $PUMA_OSC_SHARE; ``<install prefix of the modules>/share/puma_osc``; the source
    checkout this module is in; the ament index (a colcon install on a ROS machine);
    ``<sys.prefix>/share/puma_osc``. (The arguments default to this module, os.environ and
    sys.prefix; tests give others.)
    """
    module_file = _THIS if module_file is None else Path(module_file)
    environ = os.environ if environ is None else environ
    env = environ.get('PUMA_OSC_SHARE')
    if env:
        return Path(env)
    prefix = install_prefix(module_file)
    if prefix is not None and (prefix / 'share' / PACKAGE / 'config').is_dir():
        return prefix / 'share' / PACKAGE
    root = source_root(module_file)
    if root is not None:
        return root
    for ament in _ament_prefixes(environ):
        if (ament / 'share' / PACKAGE / 'config').is_dir():
            return ament / 'share' / PACKAGE
    return Path(prefix_of_python or sys.prefix) / 'share' / PACKAGE


def config_path(*parts: str) -> Path:
    """A file under share/puma_osc/config."""
    return share_dir().joinpath('config', *parts)


DDS_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
"""The environment variables Fast DDS reads its XML profiles from (2.14 reads the first)."""


def with_dds_profile(env: dict) -> dict:
    """``env`` with FASTRTPS_DEFAULT_PROFILES_FILE = config/fastdds.xml (the 50 ms heartbeat),
    unless the environment names a Fast DDS profile of its own, which is kept."""
    if not any(env.get(v, '').strip() for v in DDS_PROFILE_VARIABLES):
        env[DDS_PROFILE_VARIABLES[0]] = str(config_path('fastdds.xml'))
    return env

"""Where the package's shared files (config/, urdf/) are: colcon install, pip install or source."""

import os
from pathlib import Path
import sys


def share_dir() -> Path:
    """share/puma_osc of the install, or the source checkout as a last resort.

    Order: $PUMA_OSC_SHARE; the ament index (a colcon install on a ROS machine);
    <sys.prefix>/share/puma_osc (a pip install); the source tree this module lives in.
    """
    env = os.environ.get('PUMA_OSC_SHARE')
    if env:
        return Path(env)
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('puma_osc'))
    except Exception:  # noqa: BLE001 - not found in the index, or no ament_index_python
        pass
    prefix = Path(sys.prefix) / 'share' / 'puma_osc'
    if (prefix / 'config').is_dir():
        return prefix
    return Path(__file__).resolve().parents[1]


def config_path(*parts: str) -> Path:
    """A file under share/puma_osc/config."""
    return share_dir().joinpath('config', *parts)

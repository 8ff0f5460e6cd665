"""Shared fixtures and the tiers. Every DDS graph stays on loopback with a ROS_DOMAIN_ID of its
own.

Tiers (markers registered in pyproject.toml; every module names its tier in ``pytestmark``):
``pure`` (no DDS, no node: seconds, ``pytest -m pure``), ``closed_loop`` (the laws on the model
or the plant, no ROS), ``dds`` (nodes over real DDS), ``e2e`` (the whole experiment, the
install space), ``root`` (network namespaces; skipped without root). ``make test`` runs all.
"""

import os

import pytest

from puma_osc.ros.domains import DomainIds
from puma_osc.ros.paths import with_dds_profile

DOMAIN_IDS = DomainIds(1, 100)
"""The session's domain ids (puma_osc.ros.domains): each graph of a test gets one of its own."""


def next_domain_id() -> int:
    """A domain id in 1..100 not used before in this session (until all 100 were)."""
    return DOMAIN_IDS.next()


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(next_domain_id()))
os.environ.pop('ROS_STATIC_PEERS', None)
with_dds_profile(os.environ)  # the 50 ms heartbeat of config/fastdds.xml, as bringup's


@pytest.fixture
def ros_env():
    """Environment for a graph of subprocesses: loopback only, a fresh domain id."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(next_domain_id())
    env['PYTHONUNBUFFERED'] = '1'
    return env


TIERS = ('pure', 'closed_loop', 'dds', 'e2e', 'root')
MODULE_TIERS = {}
"""The tier of a module that does not name one in its ``pytestmark`` yet."""


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Every test has exactly one tier: its module's pytestmark, else MODULE_TIERS; a test
    without one stops the session (so ``-m pure`` cannot silently leave it out)."""
    missing = set()
    for item in items:
        tiers = {m.name for m in item.iter_markers() if m.name in TIERS}
        if not tiers:
            tier = MODULE_TIERS.get(item.module.__name__)
            if tier is None:
                missing.add(item.module.__name__)
                continue
            item.add_marker(tier)
        elif len(tiers) > 1:
            raise pytest.UsageError(f'{item.nodeid}: more than one tier {sorted(tiers)}')
    if missing:
        raise pytest.UsageError(f'test modules without a tier: {sorted(missing)}; add '
                                f'pytestmark = pytest.mark.<one of {TIERS}>')

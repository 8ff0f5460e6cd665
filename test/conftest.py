"""Shared fixtures. Every DDS graph stays on loopback with a ROS_DOMAIN_ID of its own."""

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

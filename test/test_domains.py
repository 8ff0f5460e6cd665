"""puma_osc.ros.domains: the one source of ROS_DOMAIN_IDs, and every picker uses it."""

from pathlib import Path
import re

import pytest

from puma_osc.core.errors import ConfigError
from puma_osc.ros.domains import MAX_DOMAIN_ID, DomainIds, check_domain_id, domain_id

pytestmark = pytest.mark.pure

ROOT = Path(__file__).resolve().parents[1]


def test_a_domain_id_is_an_integer_fast_dds_accepts():
    """0..232 are taken as integers (a string from the environment too); 233 and above,
    negatives, fractions and words are refused with the allowed range in the message."""
    assert check_domain_id('42') == 42 and check_domain_id(0) == 0
    assert check_domain_id(MAX_DOMAIN_ID) == 232
    for bad in (233, 250, -1, '1.5', 'ten', None, ''):
        with pytest.raises(ConfigError, match=r'0\.\.232'):
            check_domain_id(bad)


def test_a_requested_id_is_checked_and_a_missing_one_drawn_from_the_range():
    """domain_id(requested) checks it; domain_id(None, low, high) stays in low..high; a range
    beyond 232 or upside down is an error."""
    assert domain_id(7) == 7
    with pytest.raises(ConfigError):
        domain_id(240)
    assert all(150 <= domain_id(None, 150, 200) <= 200 for _ in range(200))
    assert {domain_id(None, 5, 5) for _ in range(10)} == {5}
    for low, high in ((150, 240), (10, 9), (-1, 5)):
        with pytest.raises(ConfigError, match='domain id range'):
            domain_id(None, low, high)


def test_fresh_ids_repeat_only_after_the_range_is_used_up():
    """DomainIds(1, 100) gives 100 different ids in 1..100, then starts over in the same
    order."""
    ids = DomainIds(1, 100)
    first = [ids.next() for _ in range(100)]
    assert sorted(first) == list(range(1, 101))
    assert [ids.next() for _ in range(100)] == first


def test_bringup_takes_the_environments_id_checked_or_a_fresh_one():
    """ros_env keeps an explicit id, takes a valid one from the environment, refuses an invalid
    one (instead of passing it to Fast DDS) and draws one in 1..100 when none is set."""
    from puma_osc.experiment.bringup import ros_env
    assert ros_env(12, environ={})['ROS_DOMAIN_ID'] == '12'
    assert ros_env(environ={'ROS_DOMAIN_ID': '99'})['ROS_DOMAIN_ID'] == '99'
    with pytest.raises(ConfigError):
        ros_env(environ={'ROS_DOMAIN_ID': '300'})
    assert 1 <= int(ros_env(environ={})['ROS_DOMAIN_ID']) <= 100


def test_no_module_draws_a_domain_id_of_its_own():
    """No module of the package or test of the suite draws a random domain id itself: they all
    ask puma_osc.ros.domains (the only module here that uses random numbers for ids)."""
    own = re.compile(r'randrange|SystemRandom')
    offenders = [f'{path.relative_to(ROOT)}:{n}: {line.strip()}'
                 for path in sorted([*(ROOT / 'puma_osc').rglob('*.py'),
                                     *(ROOT / 'test').glob('*.py')])
                 if path.name not in ('domains.py', 'test_domains.py')
                 for n, line in enumerate(path.read_text().splitlines(), 1)
                 if own.search(line)]
    assert not offenders, offenders

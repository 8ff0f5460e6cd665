"""The one source of ROS_DOMAIN_IDs for runs, studies, benchmarks and tests.

Fast DDS refuses domain ids above ``MAX_DOMAIN_ID`` (232: the port formula of the RTPS
standard with its default gains leaves no port above it). A study or a test that starts a
graph of its own takes a fresh id here, so that two graphs on one machine never meet.
"""

import random

from puma_osc.core.errors import ConfigError

MAX_DOMAIN_ID = 232
"""The largest domain id Fast DDS accepts."""

_RANDOM = random.SystemRandom()


def check_domain_id(value) -> int:
    """``value`` as a domain id, or ConfigError saying what is allowed."""
    try:
        n = int(value)
    except (TypeError, ValueError):
        raise ConfigError(f'ROS_DOMAIN_ID {value!r}: expected an integer in '
                          f'0..{MAX_DOMAIN_ID}') from None
    if not 0 <= n <= MAX_DOMAIN_ID or str(value).strip() not in (str(n), f'+{n}'):
        raise ConfigError(f'ROS_DOMAIN_ID {value!r}: expected an integer in 0..{MAX_DOMAIN_ID} '
                          f'(Fast DDS refuses larger ones)')
    return n


def domain_id(requested=None, low: int = 1, high: int = 100) -> int:
    """The domain id asked for (checked), else a random one in ``low..high``."""
    if requested is not None:
        return check_domain_id(requested)
    if not 0 <= low <= high <= MAX_DOMAIN_ID:
        raise ConfigError(f'domain id range {low}..{high}: expected 0 <= low <= high <= '
                          f'{MAX_DOMAIN_ID}')
    return _RANDOM.randint(low, high)


class DomainIds:
    """Fresh domain ids in ``low..high``, none given twice until the range is used up (a test
    session's graphs, each on its own domain)."""

    def __init__(self, low: int = 1, high: int = 100):
        domain_id(None, low, high)  # checks the range
        self._low, self._span = low, high - low + 1
        self._next = _RANDOM.randrange(self._span)

    def next(self) -> int:
        """The next id of the range (cycling from a random start)."""
        self._next = (self._next + 1) % self._span
        return self._low + self._next

"""Hosts on one machine: the plan of the network namespaces, links and addresses (no ROS here).

The paper's system ran on two computers: ESPRIT (the programming environment, a VAX 11/780)
and DAPROC (the real-time controller, a PDP 11-44 driving the PUMA). Here each host is a Linux
network namespace with its own loopback and one Ethernet link ``eth0`` (a veth pair) to a
switch: a bridge ``br0`` in a namespace of its own, like a lab's LAN. Addresses come from the
documentation range 198.51.100.0/24 (RFC 5737, TEST-NET-2), and no host has a route beyond
that subnet, so nothing a host sends can leave the switch. Taking a host's switch port down
cuts its link (the host keeps its address and routes; its frames go nowhere), as pulling the
cable at the switch would. Neighbours are found by ARP as on any LAN; ``neighbour_commands``
pins them instead (permanent entries), which takes the kernel's ARP retry (up to its 1 s
retransmission time) out of the recovery after a cut.

Layouts (which node runs on which host):

* ``single``: everything on one host ``one``, for comparison under the same settings;
* ``paper``: the paper's split: ``daproc`` runs sim, parameter and servo (the real-time
  controller beside the arm), ``esprit`` what the user drives: the goals (bringup), the
  recorder and the analysis;
* ``model``: the two-level architecture cut: ``model`` runs the parameter level alone beside
  ``daproc`` (sim and servo); ``esprit`` as above.

DDS discovery crosses the links only (``discovery_env``): ``subnet`` lets Fast DDS multicast on
the host's interfaces (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET); ``static`` keeps multicast off
and names the hosts' addresses as unicast peers (LOCALHOST with ROS_STATIC_PEERS). Both use
UDPv4 only (FASTDDS_BUILTIN_TRANSPORTS=UDPv4): Fast DDS's shared-memory transport goes through
/dev/shm, which network namespaces do not separate, so nothing but the links may carry a sample.

The functions below return ``ip`` command lines (iproute2) as argv lists; ``netns``
runs them.
"""

from dataclasses import dataclass
import re

SUBNET = '198.51.100.0/24'
PREFIX_LENGTH = 24
ADDRESSES = {'esprit': '198.51.100.1', 'daproc': '198.51.100.2', 'model': '198.51.100.3',
             'one': '198.51.100.2'}
"""Each host's address on the switch (``one``, the single host, takes daproc's)."""
MACS = {'esprit': '02:00:00:00:00:01', 'daproc': '02:00:00:00:00:02',
        'model': '02:00:00:00:00:03', 'one': '02:00:00:00:00:02'}
"""Each host's link-layer address (locally administered), so that neighbours can be pinned."""

BRIDGE = 'br0'
HOST_LINK = 'eth0'
SWITCH = 'lan'
"""The name of the switch's namespace (after the prefix)."""

NODES = ('sim', 'parameter', 'servo', 'record', 'bringup')
"""What is placed: the three nodes, the recorder, and bringup (the goals and the analysis)."""

LAYOUTS = {
    'single': {'one': ('sim', 'parameter', 'servo', 'record', 'bringup')},
    'paper': {'esprit': ('record', 'bringup'), 'daproc': ('sim', 'parameter', 'servo')},
    'model': {'esprit': ('record', 'bringup'), 'daproc': ('sim', 'servo'),
              'model': ('parameter',)},
}
"""Layout -> {host: the nodes it runs}."""

DISCOVERY = ('subnet', 'static')
NAME_PREFIX = 'osc'
"""Namespaces are named ``<NAME_PREFIX><pid>-<host>``, unique per process that makes them."""

_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9]{0,11}$')


class PlanError(ValueError):
    """A plan asked for something that does not exist (a layout, a host, a name)."""


def placement(layout: str) -> dict:
    """``{node: host}`` of a layout; every node of NODES once."""
    if layout not in LAYOUTS:
        raise PlanError(f'layout: expected one of {sorted(LAYOUTS)}, got {layout!r}')
    out = {node: host for host, nodes in LAYOUTS[layout].items() for node in nodes}
    assert sorted(out) == sorted(NODES), out
    return out


@dataclass(frozen=True)
class NetPlan:
    """The namespaces of one set of hosts, named ``<prefix>-<host>``, and their switch."""

    prefix: str
    hosts: tuple

    def __post_init__(self):
        if not _NAME.match(self.prefix):
            raise PlanError(f'prefix: expected a letter then up to 11 letters or digits, got '
                            f'{self.prefix!r}')
        for h in self.hosts:
            if h not in ADDRESSES:
                raise PlanError(f'host: expected one of {sorted(ADDRESSES)}, got {h!r}')
        if len({ADDRESSES[h] for h in self.hosts}) != len(self.hosts):
            raise PlanError(f'hosts {self.hosts} share an address')

    @classmethod
    def for_layout(cls, layout: str, prefix: str) -> 'NetPlan':
        placement(layout)  # an unknown layout is a PlanError
        return cls(prefix, tuple(LAYOUTS[layout]))

    def namespace(self, host: str) -> str:
        """The network namespace of ``host`` (or of the switch, ``SWITCH``)."""
        if host != SWITCH and host not in self.hosts:
            raise PlanError(f'host: expected one of {list(self.hosts)}, got {host!r}')
        return f'{self.prefix}-{host}'

    @property
    def namespaces(self) -> list:
        """Every namespace of the plan, the switch last."""
        return [self.namespace(h) for h in self.hosts] + [self.namespace(SWITCH)]

    def address(self, host: str) -> str:
        self.namespace(host)
        return ADDRESSES[host]

    def setup_commands(self) -> list:
        """The ``ip`` command lines that make the switch and the hosts, in order."""
        lan = self.namespace(SWITCH)
        cmds = [['ip', 'netns', 'add', lan],
                ['ip', '-n', lan, 'link', 'set', 'lo', 'up'],
                ['ip', '-n', lan, 'link', 'add', BRIDGE, 'type', 'bridge'],
                ['ip', '-n', lan, 'link', 'set', BRIDGE, 'type', 'bridge', 'mcast_snooping',
                 '0'],
                ['ip', '-n', lan, 'link', 'set', BRIDGE, 'up']]
        for h in self.hosts:
            ns = self.namespace(h)
            cmds += [['ip', 'netns', 'add', ns],
                     ['ip', '-n', ns, 'link', 'set', 'lo', 'up'],
                     ['ip', '-n', lan, 'link', 'add', 'name', h, 'type', 'veth', 'peer', 'name',
                      HOST_LINK, 'netns', ns],
                     ['ip', '-n', lan, 'link', 'set', h, 'master', BRIDGE],
                     ['ip', '-n', lan, 'link', 'set', h, 'up'],
                     ['ip', '-n', ns, 'link', 'set', HOST_LINK, 'address', MACS[h]],
                     ['ip', '-n', ns, 'addr', 'add', f'{ADDRESSES[h]}/{PREFIX_LENGTH}', 'dev',
                      HOST_LINK],
                     ['ip', '-n', ns, 'link', 'set', HOST_LINK, 'up']]
        return cmds

    def neighbour_commands(self) -> list:
        """Pin every host's neighbours (permanent ARP entries), as static ARP tables do: after
        a cut the first frames need not wait for a new ARP resolution."""
        return [['ip', '-n', self.namespace(a), 'neigh', 'replace', ADDRESSES[b], 'lladdr',
                 MACS[b], 'dev', HOST_LINK, 'nud', 'permanent']
                for a in self.hosts for b in self.hosts if a != b]

    def teardown_commands(self) -> list:
        """The ``ip`` command lines that remove every namespace (the links go with them)."""
        return [['ip', 'netns', 'delete', ns] for ns in self.namespaces]

    def link_command(self, host: str, up: bool) -> list:
        """Take ``host``'s switch port down (cut its link) or up again."""
        self.namespace(host)
        return ['ip', '-n', self.namespace(SWITCH), 'link', 'set', host,
                'up' if up else 'down']

    def exec_prefix(self, host: str) -> list:
        """The argv prefix that runs a command on ``host``."""
        return ['ip', 'netns', 'exec', self.namespace(host)]


def discovery_env(discovery: str, hosts) -> dict:
    """Environment variables of every process on the hosts (None: unset the variable)."""
    if discovery == 'subnet':
        env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': None}
    elif discovery == 'static':
        env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
               'ROS_STATIC_PEERS': ';'.join(ADDRESSES[h] for h in hosts)}
    else:
        raise PlanError(f'discovery: expected one of {DISCOVERY}, got {discovery!r}')
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    env['ROS_LOCALHOST_ONLY'] = None  # the old variable would override the range
    return env


_LISTED = re.compile(rf'^({NAME_PREFIX}(\d+)-[A-Za-z0-9]+)(\s|$)')


def stale_namespaces(listing: str, alive) -> list:
    """The namespaces of ``ip netns list`` output that a process of this package made
    (``<NAME_PREFIX><pid>-<host>``) and whose process is gone (``alive(pid)`` false)."""
    out = []
    for line in listing.splitlines():
        m = _LISTED.match(line.strip())
        if m and not alive(int(m.group(2))):
            out.append(m.group(1))
    return out

"""The emulated hosts' plan and the capture's classifier, without namespaces (no root needed)."""

import ipaddress
import struct

import pytest

from puma_osc.studies.two_hosts import netplan
from puma_osc.studies.two_hosts.netplan import NetPlan, PlanError, discovery_env, placement
from puma_osc.studies.two_hosts.packets import Tally, classify

pytestmark = pytest.mark.pure


def test_each_layout_places_every_node_once_and_the_paper_split_is_the_papers():
    """sim, parameter and servo on daproc and the user's side on esprit (paper); the parameter
    level alone on model (model); everything on one host (single)."""
    assert placement('paper') == {'sim': 'daproc', 'parameter': 'daproc', 'servo': 'daproc',
                                  'record': 'esprit', 'bringup': 'esprit'}
    assert placement('model')['parameter'] == 'model'
    assert placement('model')['sim'] == placement('model')['servo'] == 'daproc'
    assert set(placement('single').values()) == {'one'}
    with pytest.raises(PlanError, match='layout'):
        placement('three')


def test_addresses_are_in_the_documentation_range_and_distinct_per_plan():
    """198.51.100.0/24 (RFC 5737) only, one address per host of a plan."""
    net = ipaddress.ip_network(netplan.SUBNET)
    for layout in netplan.LAYOUTS:
        plan = NetPlan.for_layout(layout, 'osc1')
        addresses = [plan.address(h) for h in plan.hosts]
        assert len(set(addresses)) == len(addresses)
        assert all(ipaddress.ip_address(a) in net for a in addresses)


def test_setup_makes_a_switch_and_one_link_per_host_with_no_route_beyond_the_subnet():
    """A bridge in the switch's namespace; per host: its own namespace, loopback up, one veth
    to the switch with a /24 address; no 'route' command at all (only the connected subnet)."""
    plan = NetPlan.for_layout('model', 'osc42')
    cmds = plan.setup_commands()
    assert cmds[0] == ['ip', 'netns', 'add', 'osc42-lan']
    for host in ('esprit', 'daproc', 'model'):
        ns = f'osc42-{host}'
        assert ['ip', 'netns', 'add', ns] in cmds
        assert ['ip', '-n', ns, 'link', 'set', 'lo', 'up'] in cmds
        assert ['ip', '-n', 'osc42-lan', 'link', 'add', 'name', host, 'type', 'veth', 'peer',
                'name', 'eth0', 'netns', ns] in cmds
        assert ['ip', '-n', ns, 'addr', 'add', f'{netplan.ADDRESSES[host]}/24', 'dev',
                'eth0'] in cmds
    assert not any('route' in c for c in cmds)
    assert all(c[0] == 'ip' for c in cmds)
    assert plan.teardown_commands()[-1] == ['ip', 'netns', 'delete', 'osc42-lan']
    assert plan.link_command('model', up=False) == ['ip', '-n', 'osc42-lan', 'link', 'set',
                                                    'model', 'down']
    assert plan.exec_prefix('daproc') == ['ip', 'netns', 'exec', 'osc42-daproc']


def test_names_are_checked():
    """A prefix that is not a short alphanumeric name, or an unknown host, is refused."""
    with pytest.raises(PlanError, match='prefix'):
        NetPlan('osc-1', ('esprit',))
    with pytest.raises(PlanError, match='host'):
        NetPlan('osc1', ('vax',))
    with pytest.raises(PlanError, match='host'):
        NetPlan.for_layout('paper', 'osc1').namespace('model')


def test_discovery_crosses_the_links_by_multicast_or_by_named_peers_over_udp_only():
    """subnet: SUBNET range, no static peers; static: LOCALHOST plus every host's address as a
    peer; both UDPv4 only (no shared memory through /dev/shm)."""
    sub = discovery_env('subnet', ('esprit', 'daproc'))
    assert sub['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET' and sub['ROS_STATIC_PEERS'] is None
    static = discovery_env('static', ('esprit', 'daproc', 'model'))
    assert static['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert static['ROS_STATIC_PEERS'] == '198.51.100.1;198.51.100.2;198.51.100.3'
    assert sub['FASTDDS_BUILTIN_TRANSPORTS'] == static['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4'
    with pytest.raises(PlanError, match='discovery'):
        discovery_env('multicast', ())


def test_only_namespaces_of_gone_runs_are_stale():
    """Our prefix with a dead pid: stale; a live pid or somebody else's name: left alone."""
    listing = 'osc12-esprit (id: 3)\nosc12-lan\nosc77-daproc (id: 1)\nblue\nosc-x\n'
    assert netplan.stale_namespaces(listing, alive=lambda pid: pid == 77) == \
        ['osc12-esprit', 'osc12-lan']


def _frame(src: str, dst: str, payload: bytes, vlan: bool = False, fragment: int = 0) -> bytes:
    udp = struct.pack('!HHHH', 7412, 7413, 8 + len(payload), 0) + payload
    ip = struct.pack('!BBHHHBBH4s4s', 0x45, 0, 20 + len(udp), 1, fragment, 64, 17, 0,
                     ipaddress.IPv4Address(src).packed, ipaddress.IPv4Address(dst).packed)
    eth = b'\x02' * 12 + (b'\x81\x00\x00\x05' if vlan else b'') + b'\x08\x00'
    return eth + ip + (udp if fragment == 0 else udp[8:])


def test_the_classifier_finds_rtps_and_the_documentation_range():
    """An RTPS datagram (payload 'RTPS...') is RTPS wherever it goes; a frame from or to
    198.51.100.0/24 is counted whatever it carries, a VLAN tag or a later fragment too."""
    f = classify(_frame('10.0.0.1', '10.0.0.2', b'RTPS\x02\x03'))
    assert f.rtps and not f.doc_range and f.sport == 7412 and f.dport == 7413
    f = classify(_frame('198.51.100.2', '239.255.0.1', b'RTPS', vlan=True))
    assert f.rtps and f.doc_range
    f = classify(_frame('198.51.100.1', '10.0.0.9', b'RTPS', fragment=185))
    assert f.doc_range and not f.rtps  # no UDP header in a later fragment
    f = classify(_frame('10.0.0.1', '10.0.0.2', b'HTTP/1.1'))
    assert not f.rtps and not f.doc_range
    assert classify(b'\x00' * 10).ip_version is None
    t = Tally()
    for frame in (_frame('10.0.0.1', '10.0.0.2', b'RTPS'), _frame('10.0.0.1', '10.0.0.2', b'x'),
                  b'\x00' * 60):
        t.add('eth0', classify(frame))
    s = t.summary()
    assert s['frames'] == 3 and s['ip'] == 2 and s['udp'] == 2 and s['rtps'] == 1
    assert s['examples'][0]['rtps'] is True

"""What a captured Ethernet frame is, for the check that no DDS traffic leaves the hosts (no ROS).

``classify`` reads a frame's Ethernet (and 802.1Q) header, IPv4 or IPv6, and UDP: an RTPS
message (DDS's wire protocol) is a UDP datagram whose payload starts with the four bytes
``RTPS`` (protocol id of the RTPS header, spec 9.4.4). A frame from or to the documentation
range 198.51.100.0/24 (the emulated hosts' addresses) counts too, whatever it carries, and
so does a later IPv4 fragment (no UDP header to look at) of such a frame. ``Tally`` adds the
frames up per interface and keeps a few examples of each finding.
"""

from dataclasses import dataclass, field
import ipaddress
import struct

RTPS_MAGIC = b'RTPS'
DOC_RANGE = ipaddress.ip_network('198.51.100.0/24')
ETH_IPV4, ETH_IPV6, ETH_VLAN = 0x0800, 0x86DD, 0x8100
UDP = 17
EXAMPLES_KEPT = 5


@dataclass(frozen=True)
class Frame:
    """What ``classify`` found in a frame (None where the frame has no such layer)."""

    ethertype: int
    ip_version: 'int | None' = None
    src: 'str | None' = None
    dst: 'str | None' = None
    protocol: 'int | None' = None
    sport: 'int | None' = None
    dport: 'int | None' = None
    rtps: bool = False
    doc_range: bool = False


def _in_doc_range(address: str) -> bool:
    try:
        return ipaddress.ip_address(address) in DOC_RANGE
    except ValueError:
        return False


def classify(frame: bytes) -> Frame:
    """The layers of one Ethernet frame (as an AF_PACKET socket gives it)."""
    if len(frame) < 14:
        return Frame(ethertype=-1)
    ethertype = struct.unpack_from('!H', frame, 12)[0]
    offset = 14
    while ethertype == ETH_VLAN and len(frame) >= offset + 4:
        ethertype = struct.unpack_from('!H', frame, offset + 2)[0]
        offset += 4
    if ethertype == ETH_IPV4 and len(frame) >= offset + 20:
        ihl = (frame[offset] & 0x0F) * 4
        protocol = frame[offset + 9]
        fragment_offset = struct.unpack_from('!H', frame, offset + 6)[0] & 0x1FFF
        src = str(ipaddress.IPv4Address(frame[offset + 12:offset + 16]))
        dst = str(ipaddress.IPv4Address(frame[offset + 16:offset + 20]))
        payload = offset + ihl if fragment_offset == 0 else None
        version = 4
    elif ethertype == ETH_IPV6 and len(frame) >= offset + 40:
        protocol = frame[offset + 6]  # extension headers are not followed
        src = str(ipaddress.IPv6Address(frame[offset + 8:offset + 24]))
        dst = str(ipaddress.IPv6Address(frame[offset + 24:offset + 40]))
        payload = offset + 40
        version = 6
    else:
        return Frame(ethertype=ethertype)
    doc = _in_doc_range(src) or _in_doc_range(dst)
    if protocol != UDP or payload is None or len(frame) < payload + 8:
        return Frame(ethertype, version, src, dst, protocol, doc_range=doc)
    sport, dport = struct.unpack_from('!HH', frame, payload)
    rtps = frame[payload + 8:payload + 12] == RTPS_MAGIC
    return Frame(ethertype, version, src, dst, protocol, sport, dport, rtps, doc)


@dataclass
class Tally:
    """Frames counted per interface: all of them, IP, UDP, RTPS, from or to the documentation
    range; ``examples`` keeps the first few RTPS and documentation-range ones."""

    frames: dict = field(default_factory=dict)
    ip: int = 0
    udp: int = 0
    rtps: int = 0
    doc_range: int = 0
    examples: list = field(default_factory=list)

    def add(self, interface: str, frame: Frame):
        self.frames[interface] = self.frames.get(interface, 0) + 1
        if frame.ip_version is None:
            return
        self.ip += 1
        self.udp += frame.protocol == UDP
        self.rtps += frame.rtps
        self.doc_range += frame.doc_range
        if (frame.rtps or frame.doc_range) and len(self.examples) < EXAMPLES_KEPT:
            self.examples.append({'interface': interface, 'src': frame.src, 'dst': frame.dst,
                                  'sport': frame.sport, 'dport': frame.dport,
                                  'rtps': frame.rtps})

    @property
    def total(self) -> int:
        return sum(self.frames.values())

    def summary(self) -> dict:
        return {'frames': self.total, 'frames_by_interface': dict(sorted(self.frames.items())),
                'ip': self.ip, 'udp': self.udp, 'rtps': self.rtps,
                'doc_range': self.doc_range, 'examples': list(self.examples)}

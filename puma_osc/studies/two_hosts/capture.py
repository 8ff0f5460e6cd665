"""``capture``: count the frames on this network namespace's interfaces, and the DDS among them.

    python -m puma_osc.studies.two_hosts.capture --out FILE.json [--skip lo] [--duration S]

Opens one raw AF_PACKET socket (root) that receives every frame of every interface of the
namespace it runs in, both directions, and classifies each (``packets``: RTPS,
from or to 198.51.100.0/24). Until SIGINT / SIGTERM (or ``--duration`` wall seconds) it
counts; then it writes FILE.json: the interfaces seen, the counts, the first examples of RTPS
or documentation-range frames, and the kernel's own counters for the socket (frames it saw and
frames it had to drop because this reader fell behind: a non-zero ``kernel_drops`` means the
counts are a lower bound), and each interface's packets sent and received meanwhile (sysfs
statistics: a second witness that does not depend on this reader). It prints
``capture: listening on ...`` once the socket is open.

Why not tcpdump: nothing to install (it is not in every image; the check runs where the
namespaces are made, as root, anyway), and the same classifier is tested on crafted frames.
"""

import argparse
import json
import os
import select
import signal
import socket
import struct
import sys
import time

from puma_osc.studies.two_hosts.packets import Tally, classify

ETH_P_ALL = 0x0003
SOL_PACKET = 263
PACKET_STATISTICS = 6
RECEIVE_BUFFER = 8 * 1024 * 1024  # [bytes] socket buffer (SO_RCVBUF; the kernel may cap it)
POLL_S = 0.2  # [s] longest wait before a stop request is noticed


def interfaces() -> list:
    """The names of this namespace's interfaces."""
    return sorted(name for _, name in socket.if_nameindex())


def interface_counters() -> dict:
    """``{interface: {'tx_packets': n, 'rx_packets': n}}`` of this namespace, from sysfs."""
    out = {}
    for name in interfaces():
        stats = {}
        for key in ('tx_packets', 'rx_packets'):
            try:
                with open(f'/sys/class/net/{name}/statistics/{key}') as f:
                    stats[key] = int(f.read())
            except (OSError, ValueError):
                stats[key] = None
        out[name] = stats
    return out


def _counter_delta(before: dict, after: dict) -> dict:
    out = {}
    for name, stats in after.items():
        b = before.get(name, {})
        out[name] = {k: (None if v is None or b.get(k) is None else v - b[k])
                     for k, v in stats.items()}
    return out


def _kernel_stats(sock) -> tuple:
    """(frames, drops) since the last call (PACKET_STATISTICS resets them)."""
    packets, drops = struct.unpack('II', sock.getsockopt(SOL_PACKET, PACKET_STATISTICS, 8))
    return packets, drops


def run(out_path: str, skip=(), duration=None, say=print) -> dict:
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.append(True))
    tally = Tally()
    kernel_frames = kernel_drops = 0
    skipped = 0
    names = interfaces()
    counters = interface_counters()
    start = time.time_ns()
    say(f'capture: listening on {", ".join(n for n in names if n not in skip)} '
        f'(skipping {", ".join(skip) or "none"}), pid {os.getpid()}', flush=True)
    end = None if duration is None else time.monotonic() + duration
    while not stop and (end is None or time.monotonic() < end):
        ready, _, _ = select.select([sock], [], [], POLL_S)
        if not ready:
            continue
        while True:
            try:
                data, address = sock.recvfrom(65535, socket.MSG_DONTWAIT)
            except BlockingIOError:
                break
            except InterruptedError:
                continue
            if address[0] in skip:
                skipped += 1
                continue
            tally.add(address[0], classify(data))
        frames, drops = _kernel_stats(sock)
        kernel_frames += frames
        kernel_drops += drops
    frames, drops = _kernel_stats(sock)
    sock.close()
    result = {'namespace_interfaces': names, 'skipped_interfaces': list(skip),
              'skipped_frames': skipped, 'start_ns': start, 'end_ns': time.time_ns(),
              'kernel_frames': kernel_frames + frames, 'kernel_drops': kernel_drops + drops,
              'interface_packets': _counter_delta(counters, interface_counters()),
              **tally.summary()}
    with open(out_path, 'w') as f:
        json.dump(result, f, indent=1)
    say(f'capture: {result["frames"]} frames, {result["rtps"]} RTPS, {result["doc_range"]} '
        f'from or to 198.51.100.0/24, kernel drops {result["kernel_drops"]} -> {out_path}',
        flush=True)
    return result


def main(args=None) -> int:
    ap = argparse.ArgumentParser(prog='capture', description=__doc__.split('\n')[0])
    ap.add_argument('--out', required=True, help='JSON file to write at the stop')
    ap.add_argument('--skip', nargs='*', default=[], help='interfaces not to count, e.g. lo')
    ap.add_argument('--duration', type=float, help='stop after this many wall seconds [s]')
    ns = ap.parse_args(args)
    if os.geteuid() != 0:
        print('capture: error: a raw AF_PACKET socket needs root', file=sys.stderr)
        return 2
    run(ns.out, tuple(ns.skip), ns.duration)
    return 0


if __name__ == '__main__':
    sys.exit(main())

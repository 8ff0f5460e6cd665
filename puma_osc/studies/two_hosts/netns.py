"""Make the hosts of a ``netplan.NetPlan`` with iproute2, and take them down.

    with Hosts(NetPlan.for_layout('paper', f'osc{os.getpid()}')) as hosts:
        subprocess.run(hosts.plan.exec_prefix('daproc') + ['sim'])
        hosts.cut('daproc')   # its switch port down ...
        hosts.restore('daproc')

Needs root (CAP_SYS_ADMIN and CAP_NET_ADMIN) and ``ip``; ``unavailable()`` says why not.
Tear-down happens on leaving the ``with`` block whatever happened (an exception, Ctrl-C, a
SIGTERM turned into SystemExit by ``terminate_on_signals``): processes still inside a
namespace are ours (started there by this run), they are killed by pid, then every namespace is
deleted. On entry, namespaces that an earlier run of this package left behind (its process is
gone, e.g. killed with SIGKILL) are deleted first.
"""

import os
import shutil
import signal
import subprocess
import time

from puma_osc.studies.two_hosts.netplan import NAME_PREFIX, NetPlan, stale_namespaces

IP_TIMEOUT_S = 10.0  # [s] longest an ip command may take


class NetnsError(RuntimeError):
    """An ip command failed; the message has the command and its output."""


def ip(argv: list, check: bool = True) -> subprocess.CompletedProcess:
    """Run one ip command line; NetnsError with its output when it fails and ``check``."""
    r = subprocess.run(argv, capture_output=True, text=True, timeout=IP_TIMEOUT_S)
    if check and r.returncode != 0:
        raise NetnsError(f'{" ".join(argv)} failed ({r.returncode}): '
                         f'{(r.stderr or r.stdout).strip()}')
    return r


def unavailable() -> 'str | None':
    """Why network namespaces cannot be made here, or None when they can (a probe namespace
    is made and deleted)."""
    if shutil.which('ip') is None:
        return 'no ip command (iproute2 is not installed)'
    if os.geteuid() != 0:
        return 'not root: network namespaces need CAP_SYS_ADMIN and CAP_NET_ADMIN'
    probe = f'{NAME_PREFIX}{os.getpid()}-probe'
    r = ip(['ip', 'netns', 'add', probe], check=False)
    if r.returncode != 0:
        return f'ip netns add failed: {(r.stderr or r.stdout).strip()}'
    ip(['ip', 'netns', 'delete', probe], check=False)
    return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale() -> list:
    """Delete the namespaces an earlier run left behind (its process is gone); their names."""
    listing = ip(['ip', 'netns', 'list'], check=False).stdout
    stale = stale_namespaces(listing, _alive)
    for ns in stale:
        _kill_inside(ns)
        ip(['ip', 'netns', 'delete', ns], check=False)
    return stale


def _kill_inside(ns: str) -> list:
    """SIGKILL the processes in namespace ``ns`` (ours: this package made it); their pids."""
    r = ip(['ip', 'netns', 'pids', ns], check=False)
    pids = [int(p) for p in r.stdout.split() if p.isdigit() and int(p) != os.getpid()]
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return pids


def existing() -> set:
    """The names of the network namespaces that exist now."""
    return {line.split()[0] for line in ip(['ip', 'netns', 'list'], check=False)
            .stdout.splitlines() if line.strip()}


class Hosts:
    """The namespaces of ``plan`` while the ``with`` block runs (module docstring)."""

    def __init__(self, plan: NetPlan, say=print):
        self.plan = plan
        self.say = say
        self.made = []
        self.cuts = []  # (host, 'down' | 'up', time.time_ns() when done)

    def __enter__(self) -> 'Hosts':
        why = unavailable()
        if why:
            raise NetnsError(f'cannot make network namespaces: {why}')
        stale = remove_stale()
        if stale:
            self.say(f'netns: removed {len(stale)} namespace(s) left by an earlier run: '
                     f'{", ".join(stale)}')
        taken = existing() & set(self.plan.namespaces)
        if taken:
            raise NetnsError(f'namespaces {sorted(taken)} exist already')
        try:
            for argv in self.plan.setup_commands():
                if argv[:3] == ['ip', 'netns', 'add']:
                    self.made.append(argv[3])
                ip(argv)
        except BaseException:
            self.close()
            raise
        addresses = ', '.join(self.plan.address(h) for h in self.plan.hosts)
        self.say(f'netns: hosts {", ".join(self.plan.namespaces[:-1])} ({addresses}) on switch '
                 f'{self.plan.namespaces[-1]}')
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """Kill what still runs inside, delete every namespace made (idempotent)."""
        for ns in reversed(self.made):
            killed = _kill_inside(ns)
            if killed:
                self.say(f'netns: killed {len(killed)} process(es) still in {ns}: {killed}')
        if any(_kill_inside(ns) for ns in self.made):
            time.sleep(0.1)
        for ns in reversed(self.made):
            ip(['ip', 'netns', 'delete', ns], check=False)
        left = existing() & set(self.made)
        self.made = []
        if left:
            raise NetnsError(f'namespaces {sorted(left)} could not be deleted')

    def pin_neighbours(self):
        """Permanent ARP entries between the hosts (``NetPlan.neighbour_commands``)."""
        for argv in self.plan.neighbour_commands():
            ip(argv)

    def cut(self, host: str) -> int:
        """Take ``host``'s switch port down; returns time.time_ns() when it is down."""
        ip(self.plan.link_command(host, up=False))
        t = time.time_ns()
        self.cuts.append((host, 'down', t))
        return t

    def restore(self, host: str) -> int:
        """Bring ``host``'s switch port up again; returns time.time_ns() when it is up."""
        ip(self.plan.link_command(host, up=True))
        t = time.time_ns()
        self.cuts.append((host, 'up', t))
        return t


def terminate_on_signals():
    """Turn SIGTERM and SIGHUP into SystemExit, so that ``with Hosts(...)`` tears down."""
    def handler(signum, frame):
        raise SystemExit(128 + signum)
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, handler)

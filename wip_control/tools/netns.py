"""Two hosts on one machine: two network namespaces joined by a veth pair (Linux, root).

Pure Python around ``ip`` and ``tc`` (iproute2); no rclpy. Used by the two-host test and the
fleet benchmark:

    with VethLink() as link:              # creates both namespaces, the pair, addresses, up
        link.a.command([...])              # ['ip', 'netns', 'exec', <ns a>, ...]
        link.set_down(); link.set_up()     # the link drops / comes back
        link.set_loss(100.0); link.clear_loss()
    # both namespaces (and with them the veth pair) are gone, also after an exception

Each namespace holds only ``lo`` (up) and its end of the pair with one address of a private
/30, so every packet between the two "hosts" crosses the pair and nothing else is reachable:
no default route, no other interface. Each side has a route for multicast (``224.0.0.0/4``) on
its end of the pair, as a LAN host has through its default route: without one a datagram to a
multicast group is unroutable (``ENETUNREACH``) and DDS multicast discovery sees nothing across
the pair (two bare rclpy nodes, one per side, never discovered each other in 12 s; with the
route, in 0.1 s). Names carry the process id and a counter (two test runs
on one machine never collide); the addresses only exist inside the namespaces, so they need not
be unique across runs.
"""

from __future__ import annotations

from collections.abc import Sequence
import itertools
import os
from pathlib import Path
import shutil
import subprocess
from typing import NamedTuple, Self

_counter = itertools.count(1)
MULTICAST = '224.0.0.0/4'  # the multicast route of each side (module docstring)


class NetnsError(RuntimeError):
    """An ``ip``/``tc`` command failed; the message has the command and its stderr."""


def _run(cmd: Sequence[str], check: bool = True) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(list(cmd), capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise NetnsError(f'{" ".join(cmd)}: status {done.returncode}: '
                         f'{(done.stderr or done.stdout).strip()}')
    return done


def unavailable() -> str | None:
    """Why two network namespaces cannot be made here (``None``: they can).

    Needs root (``CAP_SYS_ADMIN`` and ``CAP_NET_ADMIN``), ``ip`` and ``tc`` from iproute2, and a
    kernel with network namespaces and veth; the last two are probed by creating and deleting a
    namespace.
    """
    if os.geteuid() != 0:
        return 'needs root: network namespaces and veth pairs (run as root, as CI does)'
    for tool in ('ip', 'tc'):
        if shutil.which(tool) is None:
            return f'no {tool!r} command (iproute2) on PATH'
    probe = f'wipprobe{os.getpid()}_{next(_counter)}'
    done = _run(['ip', 'netns', 'add', probe], check=False)
    if done.returncode != 0:
        return f'ip netns add fails here: {(done.stderr or done.stdout).strip()}'
    _run(['ip', 'netns', 'del', probe], check=False)
    return None


class Host(NamedTuple):
    """One side of the link: a network namespace, its veth end and its address."""

    netns: str
    device: str
    address: str  # IPv4, without the prefix length

    def command(self, cmd: Sequence[str]) -> list[str]:
        """``cmd`` run inside this namespace (``ip netns exec`` execs it: the same PID)."""
        return ['ip', 'netns', 'exec', self.netns, *cmd]

    def ip(self, *args: str) -> str:
        """``ip -n <netns> <args>``; returns stdout."""
        return _run(['ip', '-n', self.netns, *args]).stdout

    def counters(self) -> dict[str, int]:
        """Bytes and packets through this end (``/sys/class/net`` seen inside the netns)."""
        names = ('rx_bytes', 'tx_bytes', 'rx_packets', 'tx_packets')
        script = '; '.join(f'cat /sys/class/net/{self.device}/statistics/{n}' for n in names)
        out = _run(self.command(['sh', '-c', script])).stdout.split()
        return dict(zip(names, (int(x) for x in out), strict=True))


class VethLink:
    """Two network namespaces joined by a veth pair (see the module docstring).

    Parameters
    ----------
    subnet : str
        The /30's network address; the hosts get ``.1`` and ``.2`` of it.
    tag : str
        Part of the names (default: ``wip<pid>x<n>``), at most 9 characters so that the device
        names stay within the kernel's 15.
    """

    def __init__(self, subnet: str = '10.231.0.0', tag: str | None = None) -> None:
        tag = tag or f'w{os.getpid() % 100000}x{next(_counter)}'
        if len(tag) > 9:
            raise ValueError(f'tag {tag!r} longer than 9 characters')
        base = subnet.rsplit('.', 1)
        if len(base) != 2 or int(base[1]) % 4:
            raise ValueError(f'subnet {subnet!r} is not the network address of a /30')
        first = int(base[1])
        self.a = Host(f'{tag}a', f'{tag}va', f'{base[0]}.{first + 1}')
        self.b = Host(f'{tag}b', f'{tag}vb', f'{base[0]}.{first + 2}')
        self.created: list[str] = []

    def up(self) -> Self:
        """Create both namespaces, the pair, the addresses; bring every interface up."""
        try:
            for host in (self.a, self.b):
                _run(['ip', 'netns', 'add', host.netns])
                self.created.append(host.netns)
            _run(['ip', 'link', 'add', self.a.device, 'netns', self.a.netns, 'type', 'veth',
                  'peer', 'name', self.b.device, 'netns', self.b.netns])
            for host in (self.a, self.b):
                host.ip('addr', 'add', f'{host.address}/30', 'dev', host.device)
                host.ip('link', 'set', host.device, 'up')
                host.ip('link', 'set', 'lo', 'up')  # processes on one host talk over lo
                host.ip('route', 'add', MULTICAST, 'dev', host.device)
        except BaseException:
            self.close()
            raise
        return self

    def set_down(self) -> None:
        """The link drops: host a's end goes down (the peer loses its carrier too)."""
        self.a.ip('link', 'set', self.a.device, 'down')

    def set_up(self) -> None:
        """The link is back (with its multicast route: taking a device down drops its routes)."""
        self.a.ip('link', 'set', self.a.device, 'up')
        for host in (self.a, self.b):
            host.ip('route', 'replace', MULTICAST, 'dev', host.device)

    def set_loss(self, percent: float) -> None:
        """``tc netem loss`` on both ends' egress (``percent`` of the packets each way)."""
        for host in (self.a, self.b):
            _run(host.command(['tc', 'qdisc', 'replace', 'dev', host.device, 'root', 'netem',
                               'loss', f'{percent:g}%']))

    def clear_loss(self) -> None:
        for host in (self.a, self.b):
            _run(host.command(['tc', 'qdisc', 'del', 'dev', host.device, 'root']), check=False)

    def close(self) -> None:
        """Delete both namespaces (the pair goes with them); idempotent, never raises."""
        while self.created:
            _run(['ip', 'netns', 'del', self.created.pop()], check=False)

    def exists(self) -> list[str]:
        """The names of this link's namespaces that still exist."""
        return [h.netns for h in (self.a, self.b) if Path('/run/netns', h.netns).exists()]

    def __enter__(self) -> Self:
        return self.up()

    def __exit__(self, *exc: object) -> None:
        self.close()

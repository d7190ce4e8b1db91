"""Loopback ports to bind without the race: UDP for a vehicle or a ground station, TCP
for a server (a Dask scheduler, the live Foxglove view).

Binding port 0, reading the port and closing the socket hands the port back to the
kernel's ephemeral pool: any socket bound to port 0 before ours is (another test's SITL,
the fault relay, a MAVSDK server, anything on the host) may be given it, and our bind
then fails with EADDRINUSE; a signed end-to-end flight failed so in CI. Here a port comes
from a band outside the kernel's ephemeral range, which a bind to port 0 never hands
out, and is claimed by an exclusive ``flock`` on a lock file of its own (one directory
per user, shared by every process) that this process holds while it may still be bound:
two of our processes (xdist workers, ``make test``'s runs, campaign workers, another
checkout's tests) never get the same port. A port that someone outside this scheme holds
is skipped (a probe bind). The kernel drops a lock when its process dies, so no lock
outlives its owner. UDP and TCP ports are claimed apart (each its own lock directory and
cursor): they are separate name spaces of the kernel, so the same number may be both.
"""

from __future__ import annotations

import fcntl
import os
import random
import socket
import tempfile
import threading
from collections import OrderedDict
from pathlib import Path
from typing import IO, Literal

# Searched in this order, the kernel's ephemeral range left out.
BAND = (20000, 65535)
# IANA's ephemeral range (macOS, the BSDs), when /proc does not say (not Linux).
_IANA_EPHEMERAL = (49152, 65535)
# Claims held at once by one process; the oldest is let go beyond (bound long ago, or
# given up: a still-bound port fails the probe and is skipped anyway).
MAX_HELD = 64

Transport = Literal["udp", "tcp"]
# The socket type of each transport a port is claimed for.
_SOCKET_TYPES: dict[Transport, int] = {"udp": socket.SOCK_DGRAM, "tcp": socket.SOCK_STREAM}

_lock = threading.Lock()
_held: OrderedDict[tuple[Transport, int], IO[bytes]] = OrderedDict()  # (protocol, port): claim
_next: dict[Transport, int] = {}  # this process's cursor into the candidates


class NoFreePort(OSError):
    """Every port of the band is claimed or bound."""


def ephemeral_range() -> tuple[int, int]:
    """The kernel's range for binds to port 0 (Linux: ip_local_port_range)."""
    try:
        lo, hi = Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()
        return int(lo), int(hi)
    except (OSError, ValueError):
        return _IANA_EPHEMERAL


def candidates() -> list[int]:
    """The band's ports outside the ephemeral range, in search order."""
    lo, hi = ephemeral_range()
    return [p for p in range(BAND[0], BAND[1] + 1) if not lo <= p <= hi]


def _lock_dir(protocol: Transport) -> Path:
    path = Path(tempfile.gettempdir()) / f"mintraj-{protocol}-ports-{os.getuid()}"
    path.mkdir(mode=0o700, exist_ok=True)
    return path


def _claim(port: int, lock_dir: Path) -> IO[bytes] | None:
    handle = open(lock_dir / f"{port}.lock", "ab")  # noqa: SIM115 (held past this call)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        return None
    return handle


def _bindable(protocol: Transport, host: str, port: int) -> bool:
    # No SO_REUSEADDR: a TCP port with a connection in TIME_WAIT is skipped too.
    with socket.socket(socket.AF_INET, _SOCKET_TYPES[protocol]) as probe:
        try:
            probe.bind((host, port))
        except OSError:
            return False
    return True


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port on ``host`` that is free now and that no bind to port 0 and no other
    caller of this function (in any process of this user) will be handed while this
    process holds it: for its next ``MAX_HELD`` claims, or until it exits."""
    return _free_port("udp", host)


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` to listen on (a server this process starts, or a child
    process of it), with ``free_udp_port``'s promise."""
    return _free_port("tcp", host)


def _free_port(protocol: Transport, host: str) -> int:
    ports = candidates()
    lock_dir = _lock_dir(protocol)
    with _lock:
        if protocol not in _next:
            _next[protocol] = random.SystemRandom().randrange(len(ports))
        for step in range(len(ports)):
            index = (_next[protocol] + step) % len(ports)
            port = ports[index]
            if (protocol, port) in _held:
                continue
            handle = _claim(port, lock_dir)
            if handle is None:
                continue
            if not _bindable(protocol, host, port):
                handle.close()
                continue
            _next[protocol] = index + 1
            _held[(protocol, port)] = handle
            while len(_held) > MAX_HELD:
                _held.popitem(last=False)[1].close()
            return port
    raise NoFreePort(f"no free {protocol.upper()} port on {host} in {BAND[0]}-{BAND[1]} "
                     f"outside the ephemeral range {ephemeral_range()}")

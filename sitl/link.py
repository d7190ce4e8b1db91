"""The vehicle's UDP socket: sends to its configured peer and answers whoever talks to it.

``udpout://HOST:PORT``: bind an ephemeral port on loopback (or all interfaces when HOST is
not loopback) and send to HOST:PORT, like PX4 SITL to a ground station on 14540.
``udpin://HOST:PORT``: listen there; send to everyone who has sent to us recently.
In both cases every address that sent a datagram within ``PEER_TIMEOUT_S`` (wall clock)
also gets our traffic, so a second client (a pymavlink script, a router) can join. At
most ``MAX_PEERS`` are kept, the one heard from longest ago forgotten first, so a flood
from many source ports cannot make the vehicle send all its telemetry to each of them
(the configured ``udpout`` destination is never forgotten).
"""

from __future__ import annotations

import errno
import socket
import time

from mavio.connection import ConnectionSpec, parse_connection

PEER_TIMEOUT_S = 10.0
MAX_PEERS = 8
MAX_DATAGRAM = 65535


class LinkError(OSError):
    """The socket could not be opened (address in use, bad host)."""

    exit_code = 2


class UdpLink:
    def __init__(self, spec: ConnectionSpec | str) -> None:
        if isinstance(spec, str):
            spec = parse_connection(spec)
        if spec.scheme not in ("udpin", "udpout"):
            raise LinkError(f"the SITL speaks UDP only: expected udpin:// or udpout://, "
                            f"got {spec}")
        self.spec = spec
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            if spec.scheme == "udpin":
                self.sock.bind((spec.host, spec.port))
                self.destination: tuple[str, int] | None = None
            else:
                local = "127.0.0.1" if spec.host.startswith("127.") or \
                    spec.host == "localhost" else "0.0.0.0"
                self.sock.bind((local, 0))
                self.destination = (socket.gethostbyname(spec.host), spec.port)
        except OSError as err:
            self.sock.close()
            raise LinkError(f"cannot open {spec}: {err.strerror or err}") from None
        self.sock.setblocking(False)
        # address -> wall time last heard, least recently heard first
        self.peers: dict[tuple[str, int], float] = {}
        self.datagrams_in = 0
        self.send_errors = 0
        self.peers_forgotten = 0

    @property
    def local_port(self) -> int:
        return int(self.sock.getsockname()[1])

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self, limit: int = 512) -> list[bytes]:
        """Every datagram waiting (up to ``limit``), without blocking."""
        out = []
        now = time.monotonic()
        for _ in range(limit):
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as err:
                if err.errno in (errno.ECONNREFUSED, errno.ECONNRESET):
                    continue  # an ICMP "port unreachable" from an earlier send
                break
            peers = self.peers
            if peers.pop(addr, None) is None and len(peers) >= MAX_PEERS:
                del peers[next(iter(peers))]  # the one heard from longest ago
                self.peers_forgotten += 1
            peers[addr] = now
            out.append(data)
        self.datagrams_in += len(out)
        return out

    def targets(self) -> list[tuple[str, int]]:
        now = time.monotonic()
        stale = [a for a, t in self.peers.items() if now - t > PEER_TIMEOUT_S]
        for a in stale:
            del self.peers[a]
        out = list(self.peers)
        if self.destination is not None and self.destination not in self.peers:
            out.append(self.destination)
        return out

    def send(self, data: bytes) -> None:
        for addr in self.targets():
            try:
                self.sock.sendto(data, addr)
            except OSError:
                self.send_errors += 1  # nobody listening yet, or buffer full: UDP drops

    def close(self) -> None:
        self.sock.close()

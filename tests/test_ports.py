"""mintraj.ports: the one free_udp_port, and why it does not race (its docstring)."""

from __future__ import annotations

import fcntl
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from mintraj import ports

pytestmark = pytest.mark.offline


@pytest.fixture
def fresh(monkeypatch: pytest.MonkeyPatch):
    """This process's claims and cursor as if nothing had been claimed yet."""
    monkeypatch.setattr(ports, "_held", ports.OrderedDict())
    monkeypatch.setattr(ports, "_next", [])
    yield
    for handle in ports._held.values():
        handle.close()


def test_ports_are_outside_the_ephemeral_range_and_distinct(fresh):
    lo, hi = ports.ephemeral_range()
    got = [ports.free_udp_port() for _ in range(20)]
    assert len(set(got)) == 20
    assert all(not lo <= p <= hi and ports.BAND[0] <= p <= ports.BAND[1] for p in got)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # free to bind
        s.bind(("127.0.0.1", got[-1]))


def test_a_bind_to_port_0_is_never_handed_a_port_of_the_band():
    # the race it removes: a socket bound to 0 meanwhile took the port (EADDRINUSE later)
    band = set(ports.candidates())
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(200)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        assert not band & {s.getsockname()[1] for s in socks}
    finally:
        for s in socks:
            s.close()


def _two_candidates(monkeypatch: pytest.MonkeyPatch) -> tuple[int, int]:
    free = []
    for p in ports.candidates()[1000:]:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", p))
            except OSError:
                continue
        free.append(p)
        if len(free) == 2:
            break
    monkeypatch.setattr(ports, "candidates", lambda: list(free))
    return free[0], free[1]


def test_a_port_another_process_claimed_is_not_handed_out(fresh, monkeypatch):
    first, second = _two_candidates(monkeypatch)
    lock = ports._lock_dir() / f"{first}.lock"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, sys\n"
         f"f = open({str(lock)!r}, 'ab'); fcntl.flock(f, fcntl.LOCK_EX)\n"
         "print('held', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        assert ports.free_udp_port() == second
        with pytest.raises(ports.NoFreePort):
            ports.free_udp_port()  # first: the other's, second: ours
    finally:
        holder.communicate("")
    # once the other process has gone, the kernel has dropped its lock
    ports._next[:] = [0]
    assert ports.free_udp_port() == first


def test_a_port_bound_outside_the_scheme_is_skipped(fresh, monkeypatch):
    first, second = _two_candidates(monkeypatch)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as squatter:
        squatter.bind(("127.0.0.1", first))
        assert ports.free_udp_port() == second
    # and its lock was let go: not held by us for nothing
    with open(ports._lock_dir() / f"{first}.lock", "ab") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)


def test_a_process_holds_at_most_max_held_claims(fresh, monkeypatch):
    monkeypatch.setattr(ports, "MAX_HELD", 3)
    got = [ports.free_udp_port() for _ in range(5)]
    assert list(ports._held) == got[-3:]


def test_free_udp_port_is_written_once():
    root = Path(__file__).resolve().parent.parent
    where = [p.relative_to(root).as_posix()
             for top in ("planner", "gcs", "sitl", "logs", "mavio", "mintraj", "campaign",
                         "tests", "bench", "scripts")
             for p in sorted((root / top).rglob("*.py"))
             if re.search(r"^\s*def free_udp_port\b", p.read_text(), re.M)]
    assert where == ["mintraj/ports.py"]

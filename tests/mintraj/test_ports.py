"""mintraj.ports: the one free_udp_port and free_tcp_port, and why they do not race (its
docstring); and no port picked elsewhere by binding port 0 and closing the socket."""

from __future__ import annotations

import ast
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
    monkeypatch.setattr(ports, "_next", {})
    yield
    for handle in ports._held.values():
        handle.close()


ROOT = Path(__file__).resolve().parents[2]
FREE = {"udp": ports.free_udp_port, "tcp": ports.free_tcp_port}
KIND = {"udp": socket.SOCK_DGRAM, "tcp": socket.SOCK_STREAM}


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_ports_are_outside_the_ephemeral_range_and_distinct(fresh, transport):
    lo, hi = ports.ephemeral_range()
    got = [FREE[transport]() for _ in range(20)]
    assert len(set(got)) == 20
    assert all(not lo <= p <= hi and ports.BAND[0] <= p <= ports.BAND[1] for p in got)
    with socket.socket(socket.AF_INET, KIND[transport]) as s:  # free to bind
        s.bind(("127.0.0.1", got[-1]))
        if transport == "tcp":
            s.listen()


def test_udp_and_tcp_claims_are_apart(fresh, tmp_path, monkeypatch):
    # each transport its own lock files: a TCP claim leaves the same UDP number free.
    # Lock directories of this test's own: in make test the real-time tests hold UDP
    # claims meanwhile, one of them on this number (the clean-clone CI, 2026-12-22)
    monkeypatch.setattr(ports.tempfile, "gettempdir", lambda: str(tmp_path))
    tcp = ports.free_tcp_port()
    assert ("tcp", tcp) in ports._held and ("udp", tcp) not in ports._held
    with open(ports._lock_dir("udp") / f"{tcp}.lock", "ab") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    with pytest.raises(BlockingIOError), open(ports._lock_dir("tcp") / f"{tcp}.lock",
                                               "ab") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)  # flock: per open file, even ours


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


def _bindable(port: int) -> bool:
    for kind in KIND.values():
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


def _two_candidates(monkeypatch: pytest.MonkeyPatch) -> tuple[int, int]:
    free = []
    for p in ports.candidates()[1000:]:
        if not _bindable(p):
            continue
        free.append(p)
        if len(free) == 2:
            break
    monkeypatch.setattr(ports, "candidates", lambda: list(free))
    return free[0], free[1]


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_a_port_another_process_claimed_is_not_handed_out(fresh, monkeypatch, transport):
    first, second = _two_candidates(monkeypatch)
    free = FREE[transport]
    lock = ports._lock_dir(transport) / f"{first}.lock"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, sys\n"
         f"f = open({str(lock)!r}, 'ab'); fcntl.flock(f, fcntl.LOCK_EX)\n"
         "print('held', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        assert free() == second
        with pytest.raises(ports.NoFreePort):
            free()  # first: the other's, second: ours
    finally:
        holder.communicate("")
    # once the other process has gone, the kernel has dropped its lock
    ports._next[transport] = 0
    assert free() == first


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_a_port_bound_outside_the_scheme_is_skipped(fresh, monkeypatch, transport):
    first, second = _two_candidates(monkeypatch)
    with socket.socket(socket.AF_INET, KIND[transport]) as squatter:
        squatter.bind(("127.0.0.1", first))
        if transport == "tcp":
            squatter.listen()
        assert FREE[transport]() == second
    # and its lock was let go: not held by us for nothing
    with open(ports._lock_dir(transport) / f"{first}.lock", "ab") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)


def test_a_tcp_port_in_time_wait_is_skipped(fresh, monkeypatch):
    # a server closed a connection first: its port is in TIME_WAIT, which a plain bind
    # refuses (a server's own bind without SO_REUSEADDR would fail there)
    first, second = _two_candidates(monkeypatch)
    with socket.socket() as server:
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", first))
        server.listen()
        with socket.create_connection(("127.0.0.1", first)) as client:
            accepted, _ = server.accept()
            accepted.close()
            client.recv(1)  # the server's FIN arrived: the server side is closed first
    assert ports.free_tcp_port() == second


def test_a_process_holds_at_most_max_held_claims(fresh, monkeypatch):
    monkeypatch.setattr(ports, "MAX_HELD", 3)
    got = [ports.free_udp_port(), ports.free_tcp_port(), ports.free_udp_port(),
           ports.free_tcp_port(), ports.free_udp_port()]
    assert list(ports._held) == [("udp", got[2]), ("tcp", got[3]), ("udp", got[4])]


TOPS = ("planner", "gcs", "sitl", "logs", "mavio", "mintraj", "campaign", "tests", "bench",
        "scripts")


def _sources() -> list[Path]:
    return [p for top in TOPS for p in sorted((ROOT / top).rglob("*.py"))]


@pytest.mark.parametrize("name", ["free_udp_port", "free_tcp_port"])
def test_each_port_function_is_written_once(name):
    where = [p.relative_to(ROOT).as_posix() for p in _sources()
             if re.search(rf"^\s*def {name}\b", p.read_text(), re.M)]
    assert where == ["mintraj/ports.py"]


def port_pickers(source: str) -> list[int]:
    """Lines of ``with socket.socket(...) as s:`` blocks that bind ``s`` to port 0 and
    read its port: the port outlives the socket, and any bind to 0 may be handed it."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.With):
            continue
        names = {item.optional_vars.id for item in node.items
                 if isinstance(item.optional_vars, ast.Name)
                 and "socket" in ast.unparse(item.context_expr)}
        calls = [c for stmt in node.body for c in ast.walk(stmt) if isinstance(c, ast.Call)
                 and isinstance(c.func, ast.Attribute) and isinstance(c.func.value, ast.Name)
                 and c.func.value.id in names]
        binds_0 = any(c.func.attr == "bind" and c.args and isinstance(c.args[0], ast.Tuple)
                      and ast.unparse(c.args[0].elts[-1]) == "0" for c in calls)
        if binds_0 and any(c.func.attr == "getsockname" for c in calls):
            out.append(node.lineno)
    return out


def test_the_picker_scan_sees_a_picker():
    picker = ("import socket\nwith socket.socket() as s:\n    s.bind(('127.0.0.1', 0))\n"
              "    port = s.getsockname()[1]\n")
    kept = ("import socket\ns = socket.socket()\ns.bind(('127.0.0.1', 0))\n"
            "port = s.getsockname()[1]\n")  # bound and kept open: no race
    assert port_pickers(picker) == [2]
    assert port_pickers(kept) == []


def test_no_port_is_picked_by_binding_0_and_closing():
    found = [f"{p.relative_to(ROOT).as_posix()}:{line}" for p in _sources()
             for line in port_pickers(p.read_text())]
    assert not found, "use mintraj.ports.free_udp_port or free_tcp_port:\n" + "\n".join(found)

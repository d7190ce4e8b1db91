"""Shared pieces of the SITL tests: a SITL in a thread or a process, a
pymavlink ground station. Everything over real loopback UDP sockets."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from mavio.connection import open_connection
from mavio.protocol import MavCmd, MavComponent, MavResult, set_mode_params
from mintraj.ports import free_udp_port
from sitl import Sitl, SitlConfig

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@contextmanager
def sitl_thread(**config: Any) -> Iterator[tuple[Sitl, Any]]:
    """A SITL in this process sending to a pymavlink GCS on a fresh port: (sim, gcs)."""
    port = free_udp_port()
    gcs = open_connection(f"udpin://127.0.0.1:{port}", source_system=255,
                          source_component=190)
    sim = Sitl(SitlConfig(mavlink=f"udpout://127.0.0.1:{port}", **config))
    sim.start()
    try:
        wait_for(gcs, "HEARTBEAT", 10.0)
        gcs.target_system, gcs.target_component = 1, 1
        yield sim, gcs
    finally:
        sim.stop()
        gcs.close()


@contextmanager
def sitl_process(*args: str, port: int | None = None) -> Iterator[tuple[subprocess.Popen[str],
                                                                        int]]:
    """``python -m sitl --mavlink udpout://127.0.0.1:PORT ARGS``; yields (process, PORT)."""
    port = port or free_udp_port()
    env = dict(os.environ, MAVLINK20="1", OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--mavlink",
                             f"udpout://127.0.0.1:{port}", *args],
                            stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()
        assert line.startswith("sitl: ready"), f"expected the ready line, got {line!r}"
        yield proc, port
    finally:
        if proc.poll() is None:
            proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        if proc.stderr is not None:
            proc.stderr.close()


def wait_for(conn: Any, kind: str | list[str], timeout_s: float,
             condition: Callable[[Any], bool] | None = None) -> Any:
    """The next message of ``kind`` (meeting ``condition``), or fail naming what we waited for."""
    end = time.monotonic() + timeout_s
    while True:
        left = end - time.monotonic()
        if left <= 0:
            raise AssertionError(f"no {kind} {'meeting the condition ' if condition else ''}"
                                 f"within {timeout_s} s")
        msg = conn.recv_match(type=kind, blocking=True, timeout=min(left, 0.5))
        if msg is not None and (condition is None or condition(msg)):
            return msg


def command(conn: Any, cmd: int, *params: float, timeout_s: float = 5.0) -> MavResult:
    """COMMAND_LONG and its COMMAND_ACK's result."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(1, MavComponent.AUTOPILOT1, cmd, 0, *p)
    ack = wait_for(conn, "COMMAND_ACK", timeout_s, lambda m: m.command == cmd)
    return MavResult(ack.result)


def set_mode(conn: Any, mode: int, ardupilot: bool = False, timeout_s: float = 5.0
             ) -> MavResult:
    """MAV_CMD_DO_SET_MODE to a PX4 (or ArduCopter) custom mode, and its result."""
    return command(conn, MavCmd.DO_SET_MODE, *set_mode_params(ardupilot, mode),
                   timeout_s=timeout_s)


def heartbeat_mode(conn: Any, timeout_s: float,
                   condition: Callable[[Any], bool]) -> Any:
    return wait_for(conn, "HEARTBEAT", timeout_s,
                    lambda m: m.get_srcComponent() == MavComponent.AUTOPILOT1
                    and condition(m))




def latest(conn: Any, kind: str, timeout_s: float = 5.0) -> Any:
    """The newest ``kind`` message: everything queued is read first, older ones dropped."""
    newest = None
    while (msg := conn.recv_match(type=kind, blocking=False)) is not None:
        newest = msg
    fresh = conn.recv_match(type=kind, blocking=True, timeout=0.3)
    if fresh is not None:
        return fresh
    return newest if newest is not None else wait_for(conn, kind, timeout_s)


def vehicle_ms(conn: Any) -> int:
    """The vehicle clock now, as far as the newest telemetry tells (ms)."""
    return int(latest(conn, "ATTITUDE").time_boot_ms)


def stream_for(conn: Any, vehicle_s: float, send: Callable[[], None], speed: float,
               rate_hz: float = 20.0) -> None:
    """Call ``send`` at ``rate_hz`` (vehicle time) for ``vehicle_s`` seconds of the
    *vehicle's* clock, so that a loaded machine (a SITL behind its speed) changes nothing."""
    end_ms = vehicle_ms(conn) + vehicle_s * 1000.0
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        send()
        time.sleep(1.0 / rate_hz / speed)
        newest = None
        while (m := conn.recv_match(type="ATTITUDE", blocking=False)) is not None:
            newest = m
        if newest is not None and newest.time_boot_ms >= end_ms:
            return
    raise AssertionError(f"the vehicle clock did not advance {vehicle_s} s within 60 s")

"""Test rig: the real SITL process, and a tap that timestamps traffic at the vehicle.

``SitlProcess`` runs ``python -m sitl`` (its own interpreter, as a real vehicle would be
its own machine), sending to a port the test chooses, and reads its ready line. ``Tap``
sits between the vehicle and the ground station like a wire: it forwards every datagram
both ways unchanged and records, for each datagram going *to the vehicle*, its arrival
time and MAVLink message id; that is "measured at the vehicle".
"""

from __future__ import annotations

import os
import re
import selectors
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from mavio.protocol import message_id

ROOT = Path(__file__).resolve().parents[2]


class SitlProcess:
    def __init__(self, gcs_port: int, clock_factor: float = 1.0, autopilot: str = "px4",
                 vehicle: str = "quadrotor", extra: tuple[str, ...] = ()) -> None:
        self.args = [sys.executable, "-m", "sitl", "--vehicle", vehicle, "--autopilot",
                     autopilot, "--speed", str(clock_factor), "--mavlink",
                     f"udpout://127.0.0.1:{gcs_port}", *extra]
        self.proc: subprocess.Popen[str] | None = None
        self.port = 0
        self.stderr_lines: list[str] = []

    def __enter__(self) -> SitlProcess:
        env = dict(os.environ, MAVLINK20="1", OMP_NUM_THREADS="1")
        self.proc = subprocess.Popen(self.args, cwd=ROOT, env=env, stderr=subprocess.PIPE,
                                     stdout=subprocess.DEVNULL, text=True)
        assert self.proc.stderr is not None
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            line = self.proc.stderr.readline()
            if not line:
                raise RuntimeError(f"SITL exited before its ready line: {self.stderr_lines}")
            self.stderr_lines.append(line)
            m = re.search(r"ready .* on udp [\d.]+:(\d+)", line)
            if m:
                self.port = int(m.group(1))
                threading.Thread(target=self._drain, daemon=True).start()
                return self
        raise RuntimeError("no ready line from the SITL within 30 s")

    def _drain(self) -> None:
        assert self.proc is not None and self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr_lines.append(line)

    def __exit__(self, *exc: object) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


def _msgid(data: bytes) -> int:
    if len(data) >= 10 and data[0] == 0xFD:
        return int.from_bytes(data[7:10], "little")
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return -1


class Tap:
    """vehicle --udpout--> tap.port ... tap --> ground station at ``gcs_port``."""

    def __init__(self, gcs_port: int) -> None:
        self.gcs = ("127.0.0.1", gcs_port)
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs_side.bind(("127.0.0.1", 0))
        self.vehicle_addr: tuple[str, int] | None = None
        self.to_vehicle: list[tuple[float, int, bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @property
    def port(self) -> int:
        return int(self.vehicle_side.getsockname()[1])

    def __enter__(self) -> Tap:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2)
        self.vehicle_side.close()
        self.gcs_side.close()

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.vehicle_side, selectors.EVENT_READ)
        sel.register(self.gcs_side, selectors.EVENT_READ)
        while not self._stop.is_set():
            for key, _ in sel.select(0.05):
                sock = key.fileobj
                try:
                    data, addr = sock.recvfrom(65535)  # type: ignore[union-attr]
                except OSError:
                    continue
                if sock is self.vehicle_side:
                    self.vehicle_addr = addr
                    self.gcs_side.sendto(data, self.gcs)
                elif self.vehicle_addr is not None:
                    self.to_vehicle.append((time.monotonic(), _msgid(data), data))
                    self.vehicle_side.sendto(data, self.vehicle_addr)

    def arrivals(self, message: str) -> list[tuple[float, bytes]]:
        """(arrival s, datagram) of every ``message`` ("COMMAND_LONG") sent to the vehicle."""
        msgid = message_id(message)
        return [(t, d) for t, m, d in list(self.to_vehicle) if m == msgid]

    def to_vehicle_commands(self, command: int) -> list[tuple[float, bytes]]:
        """COMMAND_LONG datagrams for ``command`` that went to the vehicle."""
        out = []
        for t, data in self.arrivals("COMMAND_LONG"):
            # MAVLink 2 COMMAND_LONG payload: 7 floats, then command (uint16) at byte 28
            payload = data[10:10 + data[1]]
            payload = payload + bytes(33 - len(payload))  # trailing zeros are truncated
            if int.from_bytes(payload[28:30], "little") == command:
                out.append((t, data))
        return out

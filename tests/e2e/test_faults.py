"""The chain under faults, on loopback: loss and jitter, a link cut, a killed ground station.

Every figure here is measured outside the part under test: the relay's wiretap sees the
datagrams before any fault is applied and decodes them with pymavlink; the vehicle's
clock is read off its own LOCAL_POSITION_NED stamps.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from mavio.protocol import (
    ARM_DISARM_FORCE,
    MASK_POSITION_YAW,
    MavCmd,
    MavComponent,
    MavFrame,
    MavModeFlag,
    PositionTargetIgnore,
    Px4Mode,
    set_mode_params,
)
from mavio.relay import Faults
from mintraj.flight_test import FlightTestConfig, LinkFaults, run_flight_test, summary
from mintraj.ports import free_udp_port
from mintraj.supervise import Child, python_module_argv, supervised
from tests.e2e.conftest import ENV, mintraj

pytestmark = pytest.mark.realtime

COM_OF_LOSS_T_S = 1.0  # the SITL's default, as PX4's


class Wiretap:
    """Decodes every datagram the relay sees, stamped with its monotonic arrival time."""

    def __init__(self) -> None:
        self._parsers = {d: mavlink2.MAVLink(None) for d in ("to_target", "to_source")}
        for p in self._parsers.values():
            p.robust_parsing = True
        self.messages: list[tuple[str, float, object]] = []
        self.lock = threading.Lock()

    def __call__(self, direction: str, data: bytes, now: float) -> None:
        try:
            msgs = self._parsers[direction].parse_buffer(data) or []
        except mavlink2.MAVError:
            return
        with self.lock:
            self.messages += [(direction, now, m) for m in msgs]

    def of(self, direction: str, kind: str) -> list[tuple[float, object]]:
        with self.lock:
            return [(t, m) for d, t, m in self.messages if d == direction and m.get_type() == kind]

    def vehicle_clock(self) -> np.ndarray:
        """Least-squares fit wall(monotonic) -> vehicle time from LOCAL_POSITION_NED stamps."""
        pairs = np.array([(t, m.time_boot_ms / 1000.0)  # type: ignore[attr-defined]
                          for t, m in self.of("to_target", "LOCAL_POSITION_NED")])
        return np.polyfit(pairs[:, 0], pairs[:, 1], 1)


def _flight(tmp: Path, plan_path: Path, faults: LinkFaults | None, seed: int,
            clock_factor: float = 4.0, **kw) -> tuple:
    tap = Wiretap()
    marks: dict[str, float] = {}

    def progress(p) -> None:
        if faults and faults.cut_at_s is not None and "cut" not in marks \
                and p.t_s >= faults.cut_at_s:
            marks["cut"] = time.monotonic()  # called right after the relay's cut()

    cfg = FlightTestConfig(plan_path=plan_path, out_dir=tmp, seed=seed, clock_factor=clock_factor,
                           link_faults=faults, quiet=True, **kw)
    return run_flight_test(cfg, on_progress=progress, relay_tap=tap), tap, marks


def test_twenty_percent_loss_with_jitter_still_flies_within_1_5x_of_clean(tmp_path,
                                                                            paper2_plan_path):
    # x2, not the default x4: at x4 a machine busy with other work let the SITL fall
    # behind the stream's clock, which aborted the lossy flight on tracking error.
    clean, _, _ = _flight(tmp_path / "clean", paper2_plan_path, None, seed=3, clock_factor=2.0)
    lossy = LinkFaults(to_vehicle=Faults(loss=0.2, jitter_s=0.05),
                       to_gcs=Faults(loss=0.2, jitter_s=0.05), seed=3)
    faulty, tap, _ = _flight(tmp_path / "lossy", paper2_plan_path, lossy, seed=3, clock_factor=2.0)
    assert clean.passed and faulty.passed, (clean.reason, faulty.reason)
    # The ground station measured the uplink's mean delay (jitter uniform in [0, 50) ms:
    # 25 ms) by TIMESYNC and sent each setpoint that much early; without it the lossy
    # flight lagged 9 cm behind the plan along track, 1.56x the clean RMS. Over the clean
    # link's own lead (loopback and the processes, a few ms of wall time times the speed),
    # which is what the relay added: 35.1 ms in all was read on a slow host on 2026-12-16.
    assert clean.lead_s < 0.005, clean.lead_s
    assert 0.015 <= faulty.lead_s - clean.lead_s <= 0.035, (faulty.lead_s, clean.lead_s)
    assert faulty.rms_position_error_m <= 1.5 * clean.rms_position_error_m, (
        faulty.rms_position_error_m, clean.rms_position_error_m)
    assert len(tap.of("to_source", "SET_POSITION_TARGET_LOCAL_NED")) > 900


def test_a_three_second_cut_sends_the_vehicle_to_its_failsafe_and_the_gcs_stops(
        tmp_path, paper2_plan_path):
    cut = LinkFaults(cut_at_s=6.0, cut_duration_s=3.0)
    res, tap, marks = _flight(tmp_path, paper2_plan_path, cut, seed=0, clock_factor=2.0,
                              gust_m_s=0.0)
    assert "cut" in marks, "the stream never reached the cut"
    clock = tap.vehicle_clock()

    def vehicle_s(t: float) -> float:
        return float(np.polyval(clock, t))

    setpoints = [t for t, _ in tap.of("to_source", "SET_POSITION_TARGET_LOCAL_NED")
                 if t < marks["cut"]]
    last_setpoint_v = vehicle_s(max(setpoints))
    beats = [(t, m) for t, m in tap.of("to_target", "HEARTBEAT")
             if m.get_srcComponent() == 1 and t > marks["cut"]]  # type: ignore[attr-defined]
    failsafe = next(t for t, m in beats if m.custom_mode != Px4Mode.OFFBOARD)  # type: ignore
    delay_s = vehicle_s(failsafe) - last_setpoint_v
    assert 0.9 <= delay_s <= COM_OF_LOSS_T_S + 0.1, delay_s
    assert all(m.custom_mode != Px4Mode.OFFBOARD  # type: ignore[attr-defined]
               for t, m in beats if t >= failsafe), "the vehicle went back to OFFBOARD"
    # The ground station noticed and did not resume: it aborted, asked for nothing but
    # hold after the cut, and says so.
    assert res.aborted and not res.passed
    cut_end = marks["cut"] + 3.0 / 2.0
    for _, m in tap.of("to_source", "COMMAND_LONG"):
        if m.command == MavCmd.DO_SET_MODE:  # type: ignore[attr-defined]
            assert int(m.param2) != 6 or _ < marks["cut"], "OFFBOARD asked again after the cut"
    late_setpoints = [m for t, m in tap.of("to_source", "SET_POSITION_TARGET_LOCAL_NED")
                      if t > cut_end + 0.5]
    text = summary(res)
    assert "ABORTED" in text and res.reason in text
    assert not late_setpoints or all(
        np.hypot(m.vx, m.vy) < 1e-6 for m in late_setpoints)  # type: ignore[attr-defined]


def test_killing_the_ground_station_leaves_the_vehicle_holding_and_the_log_replayable(
        tmp_path, paper2_plan_path):
    port = free_udp_port()
    speed = 2.0
    log = tmp_path / "flight.mcap"
    sitl = Child("sitl", python_module_argv("sitl", "--mavlink", f"udpout://127.0.0.1:{port}",
                                            "--speed", str(speed)), env=ENV)
    with supervised(sitl):
        sitl.wait_ready("sitl: ready", timeout_s=60)
        gcs = subprocess.Popen(
            [sys.executable, "-m", "mintraj", "upload", str(paper2_plan_path), "--connect",
             f"udpin://127.0.0.1:{port}", "--speed", str(speed), "--log", str(log)],
            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        streaming = threading.Event()

        def read() -> None:
            assert gcs.stderr is not None
            for line in gcs.stderr:  # "stream   t   5.02 / 18.87 s   tracking error ..."
                words = line.split()
                if words[:2] == ["stream", "t"] and float(words[2]) >= 5.0:
                    streaming.set()

        threading.Thread(target=read, daemon=True).start()
        try:
            assert streaming.wait(120), "the ground station never streamed 5 s of the plan"
            gcs.send_signal(signal.SIGKILL)
            gcs.wait(10)
        finally:
            if gcs.poll() is None:
                gcs.kill()
        killed_at = time.monotonic()
        # The vehicle keeps sending to the ground station's port: listen there ourselves.
        watch = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254)
        try:
            positions, modes = [], []
            end = time.monotonic() + (COM_OF_LOSS_T_S + 6.0) / speed + 1.0
            while time.monotonic() < end:
                m = watch.recv_match(type=["HEARTBEAT", "LOCAL_POSITION_NED"], blocking=True,
                                     timeout=0.5)
                if m is None:
                    continue
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    modes.append((time.monotonic(), m.custom_mode))
                elif m.get_type() == "LOCAL_POSITION_NED":
                    positions.append((m.time_boot_ms / 1000.0, m.x, m.y, m.z))
        finally:
            watch.close()
    assert modes and modes[-1][1] == Px4Mode.HOLD, modes[-3:]
    first_hold = next(t for t, mode in modes if mode == Px4Mode.HOLD)
    assert (first_hold - killed_at) * speed <= COM_OF_LOSS_T_S + 0.5
    pos = np.array(positions)
    held = pos[pos[:, 0] >= pos[-1, 0] - 5.0]  # the last 5 s of vehicle time
    assert pos[-1, 0] - pos[0, 0] >= 5.0
    assert np.max(np.linalg.norm(held[:, 1:] - held[0, 1:], axis=1)) <= 0.5
    replayed = mintraj("replay", str(log), "--plan", str(paper2_plan_path), "--out",
                       str(tmp_path / "replay"), "--no-plots")
    assert replayed.returncode == 0, replayed.stderr
    metrics = json.loads((tmp_path / "replay" / "metrics.json").read_text())
    assert metrics["compared_duration_s"] >= 3.0


@pytest.mark.parametrize("vehicle", ["quadrotor"])
def test_flight_test_runs_the_mavsdk_backend_too(tmp_path, paper2_plan_path, vehicle):
    # x2, not the default x4: the MAVSDK path (mavsdk_server, gRPC, the asyncio client)
    # and the SITL need most of both cores at x4. Beside `make test`'s idle-priority solves,
    # 2 of 4 flights at x4 fell 1.0-1.3 s behind and aborted; at x2, 4 of 4 flew with the
    # clock within 42 ms and 0.057 m RMS, as at x4 alone (2026-12-16).
    res, _, _ = _flight(tmp_path, paper2_plan_path, None, seed=2, backend="mavsdk",
                        vehicle=vehicle, clock_factor=2.0)
    assert res.passed, res.reason
    assert res.rms_position_error_m is not None and res.rms_position_error_m < 0.3


def _attack(port: int, replay: list[bytes], stop: threading.Event) -> int:
    """Unsigned, wrong-key and replayed commands and setpoints at the vehicle's own port."""
    import socket

    from mavio.signing import enable_signing, key_from_passphrase

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plain = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                       source_component=MavComponent.MISSIONPLANNER)
    forged = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                        source_component=MavComponent.MISSIONPLANNER)
    enable_signing(forged, key_from_passphrase("not the key"))
    sent = 0
    try:
        while not stop.is_set():
            for conn in (plain, forged):
                mav = conn.mav
                mav.command_long_send(1, 1, MavCmd.COMPONENT_ARM_DISARM, 0, 0, ARM_DISARM_FORCE,
                                      0, 0, 0, 0, 0)  # force disarm
                mav.command_long_send(1, 1, MavCmd.DO_SET_MODE, 0,
                                      *set_mode_params(False, Px4Mode.LAND), 0, 0, 0, 0)
                mav.set_position_target_local_ned_send(
                    0, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW | PositionTargetIgnore.YAW,
                    -40.0, 0.0, -1.0, 0, 0, 0, 0, 0, 0, 0, 0)
                sent += 3
            for data in replay:
                sock.sendto(data, ("127.0.0.1", port))
                sent += 1
            time.sleep(0.02)
    finally:
        plain.close()
        forged.close()
        sock.close()
    return sent


def test_signed_flight_flies_and_an_attacker_on_the_port_achieves_nothing(tmp_path,
                                                                         paper2_plan_path):
    key_file = tmp_path / "key.txt"
    key_file.write_text("mintraj e2e signing passphrase\n")
    captured: list[bytes] = []
    tap = Wiretap()

    def capture(direction: str, data: bytes, now: float) -> None:
        if direction == "to_source" and len(captured) < 200:
            captured.append(bytes(data))  # the ground station's signed traffic, first 200
        tap(direction, data, now)

    stop = threading.Event()
    attacks: list[int] = []
    attack_window: list[float] = []

    def progress(p) -> None:
        if p.t_s >= 4.0 and not attack_window:
            attack_window.append(time.monotonic())
            text = (tmp_path / "sitl.log").read_text()
            port = int(text.split("on udp 127.0.0.1:", 1)[1].split(",", 1)[0])
            threading.Thread(target=lambda: attacks.append(_attack(port, captured, stop)),
                             daemon=True).start()
        if p.t_s >= 10.0 and len(attack_window) == 1:
            attack_window.append(time.monotonic())
            stop.set()

    cfg = FlightTestConfig(plan_path=paper2_plan_path, out_dir=tmp_path, clock_factor=2.0,
                           gust_m_s=0.0, signing_key_path=key_file, link_faults=LinkFaults(),
                           quiet=True)
    res = run_flight_test(cfg, on_progress=progress, relay_tap=capture)
    stop.set()
    assert res.passed, res.reason
    assert attacks and attacks[0] > 500, "the attacker sent too little to prove anything"
    # Had one forged setpoint (40 m south, 1 m up) been taken, the error would show it.
    assert res.max_position_error_m is not None and res.max_position_error_m < 1.0
    start, end = attack_window
    beats = [m for t, m in tap.of("to_target", "HEARTBEAT")
             if start <= t <= end + 0.5 and m.get_srcComponent() == 1]  # type: ignore
    armed = MavModeFlag.SAFETY_ARMED
    assert beats and all(m.custom_mode == Px4Mode.OFFBOARD and m.base_mode & armed  # type: ignore
                         for m in beats)
    sitl_log = (tmp_path / "sitl.log").read_text()
    assert "signed" in sitl_log
    # The vehicle's own account (its stop line): every attack datagram turned away, and
    # the clock kept. Before the signature gate ahead of the parser, 9000 such datagrams a
    # second put it 0.2-0.5 s behind real time in 3 runs of 9 (and 1.1-2 m off the plan).
    tail = sitl_log.rsplit("sitl: stopped", 1)[1]
    rejected = int(tail.split(" datagrams in (", 1)[1].split(" bad", 1)[0])
    lag_s = float(tail.split("largest lag ", 1)[1].split(" s", 1)[0])
    assert rejected >= 0.9 * attacks[0], tail  # the kernel may drop a few under load
    # 5-8 ms after the fix; 0.105 s once, serial, on a host stealing ~18 % of the CPU
    assert lag_s < 0.2, tail

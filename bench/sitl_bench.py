"""SITL speed: real-time factor in lockstep (no link) and through UDP MAVLink, CPU per
simulated second. Peers measured in the same run: the same step function called through
CasADi's ordinary call interface (instead of its buffer interface), and the requested
speed factor (for the UDP runs)."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mavio.protocol import (
    MASK_POSITION_YAW,
    MavCmd,
    MavComponent,
    MavFrame,
    PositionTargetIgnore,
    Px4Mode,
    set_mode_params,
)
from mintraj.ports import free_udp_port

os.environ.setdefault("MAVLINK20", "1")
ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "tests" / "data" / "paper2-12x5.json"  # the stored paper-2 plan (tests/data)


def _cpu_s(pid: int | None = None) -> float:
    if pid is None:
        t = os.times()
        return t.user + t.system
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def lockstep(name: str) -> dict[str, float]:
    from planner.kinematics import straight_line_plan
    from planner.plan import load_plan
    from sitl.helion_vehicle import make_helion
    from sitl.tracking import track_plan
    from sitl.vehicles import make_quadrotor

    if name == "helion":
        vehicle, plan = make_helion(), load_plan(PLAN)
    else:
        vehicle = make_quadrotor()
        plan = straight_line_plan([0, 0, -5], [50, 0, -5], 3.8, 0.8, 0.85)
    cpu0 = _cpu_s()
    result = track_plan(vehicle, plan)
    cpu = _cpu_s() - cpu0
    # Peer: the very same generated step, called the ordinary way (DM in, DM out).
    f = vehicle._function
    args = [vehicle.state, vehicle.memory, vehicle.ref, vehicle.uff, vehicle.xff,
            vehicle.ff_on, vehicle.noise, vehicle.wind, vehicle.armed, [vehicle.spec.dt_s]]
    n = 2000
    t0 = time.perf_counter()
    for _ in range(n):
        f(*args)
    plain_step_s = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for _ in range(n):
        vehicle._eval()
    buffer_step_s = (time.perf_counter() - t0) / n
    return {"factor": result.realtime_factor, "cpu_per_sim_s": cpu / result.simulated_s,
            "rms_m": result.rms_m, "dt_s": vehicle.spec.dt_s,
            "plain_us": plain_step_s * 1e6, "buffer_us": buffer_step_s * 1e6}


def through_udp(vehicle: str, speed: float, wall_s: float = 6.0) -> dict[str, float]:
    """A SITL process at ``--speed``; a pymavlink GCS streams position setpoints at 50 Hz of
    vehicle time and reads all telemetry. Achieved factor from time_boot_ms."""
    from mavio.connection import open_connection

    port = free_udp_port()
    env = dict(os.environ, MAVLINK20="1", OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--mavlink",
                             f"udpout://127.0.0.1:{port}", "--speed", str(speed)],
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    gcs = open_connection(f"udpin://127.0.0.1:{port}", 255, 190)
    try:
        assert proc.stderr is not None
        proc.stderr.readline()
        gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
        gcs.mav.command_long_send(1, 1, MavCmd.COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        first = None
        cpu0 = _cpu_s(proc.pid)
        t0 = time.monotonic()
        sent = received = 0
        period = 1.0 / 50.0 / speed
        next_send = t0
        last = None
        while time.monotonic() - t0 < wall_s:
            now = time.monotonic()
            if now >= next_send:
                gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED,
                                                           MASK_POSITION_YAW, 0, 0, -5, 0, 0,
                                                           0, 0, 0, 0, 0, 0)
                sent += 1
                next_send += period
                if sent == 20:
                    gcs.mav.command_long_send(1, 1, MavCmd.DO_SET_MODE, 0,
                                          *set_mode_params(False, Px4Mode.OFFBOARD), 0, 0, 0, 0)
            m = gcs.recv_match(blocking=True, timeout=max(0.0, min(next_send - now, 0.01)))
            if m is not None:
                received += 1
                if m.get_type() == "ATTITUDE":
                    last = (time.monotonic(), m.time_boot_ms)
                    if first is None:
                        first = last
        cpu = _cpu_s(proc.pid) - cpu0
    finally:
        proc.terminate()
        proc.wait(10)
        gcs.close()
    if first is None or last is None or last[0] <= first[0]:
        return {"factor": math.nan, "cpu_per_sim_s": math.nan, "msgs_per_s": 0.0}
    sim_s = (last[1] - first[1]) / 1000.0
    return {"factor": sim_s / (last[0] - first[0]), "cpu_per_sim_s": cpu / sim_s,
            "msgs_per_s": received / wall_s, "sent_per_s": sent / wall_s}


def lockstep_udp(vehicle_name: str) -> dict[str, float]:
    """--speed 0 over UDP: a pymavlink GCS stamps each 50 Hz setpoint of paper-2 with the
    vehicle clock and sends the next when ATTITUDE shows the vehicle got there."""
    from mavio.connection import open_connection
    from planner.kinematics import straight_line_plan
    from planner.plan import load_plan
    from sitl import Sitl, SitlConfig
    from sitl.tracking import plan_reference

    port = free_udp_port()
    gcs = open_connection(f"udpin://127.0.0.1:{port}", 255, 190)
    sim = Sitl(SitlConfig(vehicle=vehicle_name, mavlink=f"udpout://127.0.0.1:{port}",
                          clock_factor=0.0))
    plan = load_plan(PLAN) if vehicle_name == "helion" else \
        straight_line_plan([0, 0, -5], [50, 0, -5], 3.8, 0.8, 0.85)
    sim.start()
    try:
        def clock() -> int:
            m = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=5)
            assert m is not None
            return int(m.time_boot_ms)

        def step_to(stamp: int) -> None:
            while True:
                m = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=5)
                assert m is not None, "lockstep stalled"
                if m.time_boot_ms >= stamp - 1:
                    return

        def send(stamp: int, p, v, a) -> None:  # type: ignore[no-untyped-def]
            gcs.mav.set_position_target_local_ned_send(stamp, 1, 1, MavFrame.LOCAL_NED,
                                                       PositionTargetIgnore.YAW_RATE, *p, *v, *a, 0,
                                                       0)

        gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        gcs.mav.command_long_send(1, 1, MavCmd.COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        start = plan.position_ned_m(0.0)[0]
        zero = (0.0, 0.0, 0.0)
        send(clock() + 20, start, zero, zero)
        gcs.mav.command_long_send(1, 1, MavCmd.DO_SET_MODE, 0,
                                          *set_mode_params(False, Px4Mode.OFFBOARD), 0, 0, 0, 0)
        time.sleep(1.5)
        while gcs.recv_match(blocking=False) is not None:
            pass
        t = clock() + 20
        for _ in range(500):
            send(t, start, zero, zero)
            step_to(t)
            t += 20
        pos, vel, acc, _, _ = plan_reference(plan, sim.vehicle.model,
                                             np.arange(0.0, plan.tf_s, 0.02))
        cpu0 = _cpu_s()
        wall0 = time.perf_counter()
        for k in range(len(pos)):
            send(t, pos[k], vel[k], acc[k])
            step_to(t)
            t += 20
        wall = time.perf_counter() - wall0
        cpu = _cpu_s() - cpu0
    finally:
        sim.stop()
        gcs.close()
    sim_s = len(pos) * 0.02
    return {"factor": sim_s / wall, "cpu_per_sim_s": cpu / sim_s}


def _bad_datagrams(key: bytes) -> dict[str, bytes]:
    """What an attacker on a signed vehicle's port sends: a setpoint 40 m away, unsigned,
    signed with the wrong key, and a genuine one replayed."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from mavio.signing import enable_signing_mav, key_from_passphrase

    def setpoint(signing_key: bytes | None) -> bytes:
        mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=MavComponent.MISSIONPLANNER)
        if signing_key is not None:
            enable_signing_mav(mav, signing_key)
        return bytes(mav.set_position_target_local_ned_encode(
            0, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW | PositionTargetIgnore.YAW, -40.0, 0,
            -1.0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav))

    return {"unsigned": setpoint(None), "wrong key": setpoint(key_from_passphrase("wrong")),
            "replayed": setpoint(key)}


def rejection_cost(repeats: int = 5000) -> list[dict[str, float | str]]:
    """Per bad datagram on a signed vehicle: Autopilot.handle_datagram (signature gate
    first) against pymavlink parsing the same bytes (the peer: what the vehicle did before
    the gate, and still does for what passes it)."""
    from mavio.signing import key_from_passphrase
    from sitl import Sitl, SitlConfig

    key = key_from_passphrase("bench key")
    port = free_udp_port()
    sim = Sitl(SitlConfig(mavlink=f"udpin://127.0.0.1:{port}", signing_key=key))
    ap = sim.autopilot
    rows: list[dict[str, float | str]] = []
    try:
        bad = _bad_datagrams(key)
        ap.handle_datagram(bad["replayed"])  # taken once: from now on a replay
        for kind, data in bad.items():
            t = time.perf_counter()
            for _ in range(repeats):
                ap.handle_datagram(data)
            gate_us = (time.perf_counter() - t) / repeats * 1e6
            mav = ap.mav
            t = time.perf_counter()
            for _ in range(repeats):
                mav.buf, mav.buf_index = bytearray(), 0
                mav.parse_buffer(data)
            parse_us = (time.perf_counter() - t) / repeats * 1e6
            rows.append({"kind": kind, "gate_us": gate_us, "parse_us": parse_us})
    finally:
        sim.close()
    return rows


def _flood(port: int, datagrams: list[bytes], wall_s: float, burst: int) -> None:
    end = time.monotonic() + wall_s
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        while time.monotonic() < end:
            for _ in range(burst):
                for data in datagrams:
                    s.sendto(data, ("127.0.0.1", port))
            time.sleep(0.005)


def flooded(rate_burst: int, wall_s: float = 4.0) -> dict[str, float]:
    """A signed SITL process at --speed 2 (udpin), flooded from another process with the
    three bad datagrams in bursts every 5 ms; the vehicle's own stop line gives how many
    it took in and turned away and how far its clock fell behind real time."""
    import multiprocessing

    from mavio.signing import key_from_passphrase

    port = free_udp_port()
    key_file = ROOT / "bench" / "results" / "flood-key.tmp"  # ignored by git
    key_file.parent.mkdir(parents=True, exist_ok=True)
    key_file.write_text("bench key\n")
    env = dict(os.environ, MAVLINK20="1", OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--mavlink",
                             f"udpin://127.0.0.1:{port}", "--speed", "2", "--signing-key",
                             str(key_file)], stderr=subprocess.PIPE, text=True, env=env,
                            cwd=ROOT)
    try:
        assert proc.stderr is not None
        proc.stderr.readline()  # sitl: ready
        time.sleep(1.0)
        datagrams = list(_bad_datagrams(key_from_passphrase("bench key")).values())
        cpu0 = _cpu_s(proc.pid)
        attacker = multiprocessing.get_context("spawn").Process(
            target=_flood, args=(port, datagrams, wall_s, rate_burst))
        attacker.start()
        attacker.join(wall_s + 30)
        cpu = _cpu_s(proc.pid) - cpu0
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    tail = err.rsplit("sitl: stopped", 1)[1]
    taken = int(tail.split("; ", 1)[1].split(" datagrams in", 1)[0])
    rejected = int(tail.split(" datagrams in (", 1)[1].split(" bad", 1)[0])
    lag_s = float(tail.split("largest lag ", 1)[1].split(" s", 1)[0])
    return {"taken_per_s": taken / wall_s, "rejected": rejected, "taken": taken,
            "lag_s": lag_s, "cpu_share": cpu / wall_s}


def run() -> str:
    lines = ["## SITL (bench/sitl_bench.py)", ""]
    lines += ["Lockstep, no link: the paper-2 plan flown from 50 Hz setpoints in-process "
              "(sitl/tracking.py), controller and physics in one generated CasADi step.", "",
              "| vehicle | step | real-time factor | CPU per simulated s | tracking RMS | "
              "step via buffer | step via plain call (peer) | ratio |",
              "|---|---|---|---|---|---|---|---|"]
    for name in ("helion", "quadrotor"):
        r = lockstep(name)
        lines.append(f"| {name} | {r['dt_s'] * 1000:.0f} ms | {r['factor']:.0f}x | "
                     f"{r['cpu_per_sim_s'] * 1000:.1f} ms | {r['rms_m'] * 100:.1f} cm | "
                     f"{r['buffer_us']:.1f} us | {r['plain_us']:.1f} us | "
                     f"{r['plain_us'] / r['buffer_us']:.0f}x |")
    lines += ["", "Through UDP MAVLink: a SITL process at `--speed F`, a pymavlink ground "
              "station streaming setpoints at 50 Hz of vehicle time and reading all "
              "telemetry (ATTITUDE and LOCAL_POSITION_NED at 50 Hz of vehicle time, ...). "
              "Achieved factor from the vehicle's time_boot_ms against the wall clock; the "
              "peer is the factor asked for.", "",
              "| vehicle | asked | achieved | achieved/asked | SITL CPU per simulated s | "
              "messages received per wall s |", "|---|---|---|---|---|---|"]
    for vehicle, speed in (("helion", 20.0), ("helion", 50.0), ("quadrotor", 20.0),
                           ("quadrotor", 50.0)):
        r = through_udp(vehicle, speed)
        lines.append(f"| {vehicle} | {speed:.0f}x | {r['factor']:.1f}x | "
                     f"{r['factor'] / speed:.2f} | {r['cpu_per_sim_s'] * 1000:.1f} ms | "
                     f"{r['msgs_per_s']:.0f} |")
    lines += ["", "Lockstep through UDP (`--speed 0`, SITL thread and pymavlink GCS in one "
              "process, so the CPU figure is both ends): the ground station stamps each "
              "50 Hz setpoint with the vehicle clock and sends the next when ATTITUDE shows "
              "the vehicle got there.", "",
              "| vehicle | real-time factor | CPU per simulated s (both ends) |",
              "|---|---|---|"]
    for vehicle in ("helion", "quadrotor"):
        r = lockstep_udp(vehicle)
        lines.append(f"| {vehicle} | {r['factor']:.0f}x | {r['cpu_per_sim_s'] * 1000:.1f} ms |")
    lines += ["", "A signed vehicle turning bad datagrams away (a setpoint 40 m off: "
              "unsigned, wrong key, a genuine one replayed). Per datagram: the vehicle's "
              "handler, whose signature gate runs before pymavlink's parser, against that "
              "parser on the same bytes (the peer).", "",
              "| datagram | vehicle (gate first) | pymavlink parse (peer) | ratio |",
              "|---|---|---|---|"]
    for r in rejection_cost():
        lines.append(f"| {r['kind']} | {r['gate_us']:.1f} us | {r['parse_us']:.1f} us | "
                     f"{float(r['parse_us']) / float(r['gate_us']):.0f}x |")
    lines += ["", "Flooded: a signed SITL process at `--speed 2` and another process "
              "sending those three datagrams in bursts every 5 ms for 4 s; the figures "
              "are the vehicle's own stop line (`sitl: stopped ...`). The peer is the "
              "same vehicle with a light flood. (The replayed setpoint is genuine the "
              "first time the vehicle sees it: one datagram is taken.)", "",
              "| flood | datagrams taken in per s | turned away | largest clock lag | "
              "SITL CPU share |", "|---|---|---|---|---|"]
    for label, burst in (("light (1 burst of 3)", 1), ("heavy (20 bursts of 3)", 20)):
        r = flooded(burst)
        lines.append(f"| {label} | {r['taken_per_s']:.0f} | {r['rejected']:.0f} of "
                     f"{r['taken']:.0f} | {r['lag_s'] * 1000:.1f} ms | "
                     f"{r['cpu_share'] * 100:.0f} % |")
    lines += ["", "Two cores shared with the rest of the machine's work: figures vary by "
              "run; the ratios within a run are the comparison."]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())

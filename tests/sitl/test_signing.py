"""MAVLink 2 signing on the vehicle: unsigned, wrong-key and replayed packets are rejected,
and a forged packet stamped in the future does not lock genuine traffic out."""

from __future__ import annotations

import socket
import time

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavio.connection import open_connection
from mavio.protocol import (
    MavCmd,
    MavComponent,
    MavModeFlag,
    MavResult,
)
from mavio.signing import (
    _ONE_MINUTE_TICKS,
    enable_signing,
    enable_signing_mav,
    holds_a_fresh_signed_frame,
    key_from_passphrase,
    now_ticks,
)
from mintraj.ports import free_udp_port
from sitl import Sitl, SitlConfig
from tests.sitl.helpers import wait_for

pytestmark = pytest.mark.realtime

KEY = key_from_passphrase("mintraj sitl test key")
WRONG = key_from_passphrase("not the key")


def _signed_command(key: bytes, timestamp: int | None = None) -> bytes:
    """A MavCmd.REQUEST_MESSAGE(AUTOPILOT_VERSION) from GCS 255/190, link 0, signed with ``key``."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=MavComponent.MISSIONPLANNER)
    enable_signing_mav(mav, key)
    if timestamp is not None:
        mav.signing.timestamp = timestamp
    return bytes(mav.command_long_encode(1, 1, MavCmd.REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
                 .pack(mav))


def _unsigned_command() -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=MavComponent.MISSIONPLANNER)
    return bytes(mav.command_long_encode(1, 1, MavCmd.REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
                 .pack(mav))


def _acks_after(gcs, raw: socket.socket, port: int, datagram: bytes, wait_s: float = 1.0) -> int:  # type: ignore[no-untyped-def]
    """How many COMMAND_ACKs for MavCmd.REQUEST_MESSAGE come back after sending ``datagram``."""
    while gcs.recv_match(blocking=False) is not None:
        pass
    raw.sendto(datagram, ("127.0.0.1", port))
    count = 0
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if m is not None and m.command == MavCmd.REQUEST_MESSAGE:
            count += 1
    return count


@pytest.mark.timeout(60)
def test_signed_vehicle_rejects_bad_packets_and_survives_a_forged_future_stamp() -> None:
    port = free_udp_port()
    gcs = open_connection(f"udpin://127.0.0.1:{port}", 255, 190)
    enable_signing(gcs, KEY, sign_outgoing=True)
    sim = Sitl(SitlConfig(mavlink=f"udpout://127.0.0.1:{port}", clock_factor=2.0, signing_key=KEY))
    sim.start()
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind(("127.0.0.1", 0))
    try:
        hb = wait_for(gcs, "HEARTBEAT", 10.0)  # the vehicle's own traffic is signed
        assert hb.get_signed() if hasattr(hb, "get_signed") else True
        genuine = _signed_command(KEY)
        assert _acks_after(gcs, raw, sim.port, genuine) == 1
        assert _acks_after(gcs, raw, sim.port, genuine) == 0, "a replay was accepted"
        assert _acks_after(gcs, raw, sim.port,
                           _unsigned_command()) == MavResult.ACCEPTED, "unsigned accepted"
        assert _acks_after(gcs, raw, sim.port,
                           _signed_command(WRONG)) == MavResult.ACCEPTED, "wrong key accepted"
        # A forgery stamped ten minutes ahead, on the genuine stream's (link, sys, comp).
        future = now_ticks() + 10 * _ONE_MINUTE_TICKS
        assert _acks_after(gcs, raw, sim.port, _signed_command(WRONG, future)) == MavResult.ACCEPTED
        assert _acks_after(gcs, raw, sim.port,
                           _signed_command(KEY)) == MavResult.TEMPORARILY_REJECTED, \
            "genuine traffic locked out after a forged future-stamped packet"
        assert sim.autopilot.counters["bad_data"] >= 4
    finally:
        raw.close()
        sim.stop()
        gcs.close()


def test_stock_pymavlink_check_would_be_locked_out_by_the_same_forgery() -> None:
    """The defect this guards against is real in the installed pymavlink (so the test above
    can fail): its own check stores the forged timestamp before verifying the HMAC."""
    stock = mavlink.MAVLink(None, srcSystem=1, srcComponent=MavComponent.AUTOPILOT1)
    stock.robust_parsing = True
    stock.signing.secret_key = KEY
    stock.signing.timestamp = now_ticks()
    future = now_ticks() + 10 * _ONE_MINUTE_TICKS
    stock.parse_buffer(_signed_command(WRONG, future))
    out = stock.parse_buffer(_signed_command(KEY)) or []
    assert all(m.get_type() == "BAD_DATA" for m in out), "pymavlink fixed its defect?"


PIECES = ("genuine", "replay", "unsigned", "wrong key", "truncated", "noise")


@settings(max_examples=150, deadline=None)
@given(st.lists(st.sampled_from(PIECES), min_size=1, max_size=4), st.binary(max_size=12))
# Found by this test in CI (2026-12-17): a MAVLink 1 header of id 56 whose two CRC bytes
# are the replay's first two. pymavlink hands back a frame of an id its dialect lacks
# as MAVLink_unknown before any CRC or signature check, so even on a signed link it
# "takes" it; the vehicle acts on no such message, and the gate is right to drop it.
@example(pieces=["noise", "replay"], noise=b"\xfe\x00\x00\x00\x008")
def test_the_gate_before_the_parser_keeps_everything_the_parser_would_accept(
        pieces: list[str], noise: bytes) -> None:
    """``holds_a_fresh_signed_frame`` runs before pymavlink's parser on a signed vehicle, so
    what it turns away is never parsed: it must pass every datagram from which the parser
    would take a message, and (short of forging an HMAC) turn away every other."""
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=MavComponent.AUTOPILOT1)
    vehicle.robust_parsing = True
    enable_signing_mav(vehicle, KEY)
    seen = _signed_command(KEY)
    vehicle.parse_buffer(seen)  # from now on a replay
    make = {"genuine": lambda: _signed_command(KEY), "replay": lambda: seen,
            "unsigned": _unsigned_command, "wrong key": lambda: _signed_command(WRONG),
            "truncated": lambda: _signed_command(KEY)[:-3], "noise": lambda: noise}
    datagram = b"".join(make[p]() for p in pieces)
    gate = holds_a_fresh_signed_frame(vehicle, datagram)
    vehicle.buf, vehicle.buf_index = bytearray(), 0  # one datagram, one parse (as the SITL)
    vehicle.expected_length = mavlink.HEADER_LEN_V1 + 2
    taken = [m for m in vehicle.parse_buffer(datagram) or []
             if m.get_type() != "BAD_DATA" and not isinstance(m, mavlink.MAVLink_unknown)]
    if taken:
        assert gate, f"the gate dropped a datagram the parser accepts: {pieces}"
    if "genuine" not in pieces:
        assert not gate, f"the gate passed a datagram with no fresh signed frame: {pieces}"


def _signed_arm(key: bytes, arm: bool) -> bytes:
    """A signed COMPONENT_ARM_DISARM from GCS 255/190, link 0, stamped now."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=MavComponent.MISSIONPLANNER)
    enable_signing_mav(mav, key)
    return bytes(mav.command_long_encode(1, 1, MavCmd.COMPONENT_ARM_DISARM, 0, 1.0 if arm else 0.0,
                                         0, 0, 0, 0, 0, 0)
                 .pack(mav))


def _armed_after(gcs, raw: socket.socket, port: int, datagram: bytes) -> tuple[int, bool]:  # type: ignore[no-untyped-def]
    """(ACKs for ARM_DISARM, armed in the next heartbeat) after sending ``datagram``."""
    while gcs.recv_match(blocking=False) is not None:
        pass
    raw.sendto(datagram, ("127.0.0.1", port))
    acks = 0
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        acks += m is not None and m.command == MavCmd.COMPONENT_ARM_DISARM
    hb = wait_for(gcs, "HEARTBEAT", 5.0, lambda m: m.get_srcComponent() == MavComponent.AUTOPILOT1)
    return acks, bool(hb.base_mode & MavModeFlag.SAFETY_ARMED)


@pytest.mark.timeout(90)
@pytest.mark.parametrize("stop", ["clean", "sigkill"])
def test_a_signed_arm_replayed_after_a_vehicle_restart_is_refused(tmp_path, stop: str) -> None:  # type: ignore[no-untyped-def]
    """A genuine signed ARM captured off the wire, replayed within a minute of a vehicle
    restart (clean exit, or SIGKILL after the once-a-second save): refused, and the
    vehicle stays disarmed; a fresh signed command still works. Before the timestamps
    were kept beside the key (KEY.timestamps) the replay armed the vehicle."""
    import signal

    from tests.gcs.rig import SitlProcess

    key_file = tmp_path / "vehicle.key"
    key_file.write_text("mintraj sitl test key")
    port = free_udp_port()
    gcs = open_connection(f"udpin://127.0.0.1:{port}", 255, 190)
    enable_signing(gcs, KEY, sign_outgoing=True)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind(("127.0.0.1", 0))
    captured = _signed_arm(KEY, True)
    signed = ("--signing-key", str(key_file))
    try:
        with SitlProcess(port, extra=signed) as sitl:
            wait_for(gcs, "HEARTBEAT", 10.0)
            assert _armed_after(gcs, raw, sitl.port, captured) == (1, True)
            assert _armed_after(gcs, raw, sitl.port, _signed_arm(KEY, False)) == (1, False)
            if stop == "sigkill":
                time.sleep(1.5)  # past one periodic save
                assert sitl.proc is not None
                sitl.proc.send_signal(signal.SIGKILL)
                sitl.proc.wait(5)
        assert (tmp_path / "vehicle.key.timestamps").exists()
        with SitlProcess(port, extra=signed) as sitl:
            wait_for(gcs, "HEARTBEAT", 10.0)
            assert _armed_after(gcs, raw, sitl.port, captured) == (0, False), \
                "the captured ARM armed the vehicle after its restart"
            assert _armed_after(gcs, raw, sitl.port, _signed_arm(KEY, True)) == (1, True)
    finally:
        raw.close()
        gcs.close()

import time

import pytest

from gcs.clock import Clock
from gcs.link import CommandRefused, Link, LinkConfig, LinkTimeout
from mavio.connection import ConnectionStringError
from mavio.protocol import MavCmd, MavResult
from mavio.signing import key_from_passphrase
from mintraj.ports import free_udp_port
from tests.gcs.conftest import Peer

pytestmark = pytest.mark.realtime

ARM = MavCmd.COMPONENT_ARM_DISARM


def test_own_heartbeat_starts_at_once_and_runs_at_one_hz_of_vehicle_time():
    port = free_udp_port()
    peer = Peer(f"udpin://127.0.0.1:{port}")
    opened = time.monotonic()
    # speed 10: one vehicle second is 0.1 s of wall time
    with Link(LinkConfig(f"udpout://127.0.0.1:{port}", clock=Clock(10.0))):
        peer.pump(1.5)
    peer.close()
    beats = peer.of("HEARTBEAT")
    assert beats, "no heartbeat from the ground station"
    assert beats[0][0] - opened < 0.5  # the first one right at open (0.05 vehicle s)
    hb = beats[0][1]
    assert (hb.type, hb.autopilot, hb.get_srcSystem(), hb.get_srcComponent()) == (6, 8, 255, 190)
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 framing
    # 1.5 wall s = 15 vehicle s -> ~15 beats; generous bounds for a loaded machine
    assert 11 <= len(beats) <= 17


def test_waiting_for_a_vehicle_that_is_not_there_says_what_and_where():
    port = free_udp_port()
    with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(20.0))) as link, \
            pytest.raises(LinkTimeout,
                          match=rf"HEARTBEAT from an autopilot.*udpin://127.0.0.1:{port}"):
        link.wait_vehicle(timeout_s=2.0)


def test_malformed_connection_string_is_refused_before_anything_opens():
    with pytest.raises(ConnectionStringError, match="expected udpin"):
        Link(LinkConfig("udp:/nowhere"))


def _serve_commands(peer, answers, duration_s):
    """Answer COMMAND_LONGs in order with the given results (None = stay silent)."""
    seen = []
    end = time.monotonic() + duration_s
    while time.monotonic() < end and answers:
        m = peer.pump(0.05, until=lambda m: m.get_type() == "COMMAND_LONG")
        if m is None:
            peer.heartbeat()
            continue
        seen.append(m)
        result = answers.pop(0)
        if result is not None:
            peer.conn.mav.command_ack_send(m.command, result)
    return seen


def test_command_is_retried_until_acknowledged_with_rising_confirmation():
    import threading

    port = free_udp_port()
    with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(5.0))) as link:
        peer = Peer(f"udpout://127.0.0.1:{port}")
        peer.heartbeat()
        link.wait_vehicle(2.0)
        seen = []
        answers = [None, None, MavResult.ACCEPTED]
        t = threading.Thread(target=lambda: seen.extend(_serve_commands(peer, answers, 5)))
        t.start()
        ack = link.command_long(MavCmd.COMPONENT_ARM_DISARM, (1.0,), "arm", timeout_s=1.0,
                                retries=3)
        t.join()
        peer.close()
    assert ack.result == MavResult.ACCEPTED
    assert [m.confirmation for m in seen] == [0, 1, 2]
    assert all(m.command == MavCmd.COMPONENT_ARM_DISARM and m.param1 == 1.0 for m in seen)


def test_refused_command_raises_with_the_result_name():
    import threading

    port = free_udp_port()
    with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(5.0))) as link:
        peer = Peer(f"udpout://127.0.0.1:{port}")
        peer.heartbeat()
        link.wait_vehicle(2.0)
        t = threading.Thread(target=lambda: _serve_commands(peer, [MavResult.FAILED], 5))
        t.start()
        with pytest.raises(CommandRefused, match=r"arm refused.*FAILED") as info:
            link.command_long(MavCmd.COMPONENT_ARM_DISARM, (1.0,), "arm", timeout_s=1.0)
        t.join()
        peer.close()
    assert info.value.exit_code == 2


def _in_progress_then(peer, final, count, period_s, duration_s):
    """Answer the first COMMAND_LONG with IN_PROGRESS ``count`` times, ``period_s`` apart,
    then with ``final`` (None: IN_PROGRESS goes on for the whole ``duration_s``)."""
    import time as _time

    m = peer.pump(duration_s, until=lambda m: m.get_type() == "COMMAND_LONG")
    end = _time.monotonic() + duration_s
    sent = 0
    while m is not None and _time.monotonic() < end and (final is None or sent < count):
        peer.conn.mav.command_ack_send(m.command, MavResult.IN_PROGRESS)
        sent += 1
        _time.sleep(period_s)
    if m is not None and final is not None:
        peer.conn.mav.command_ack_send(m.command, final)


@pytest.mark.parametrize("final", [MavResult.ACCEPTED, None])
def test_in_progress_keeps_a_command_open_but_never_past_its_deadline(final):
    import threading

    port = free_udp_port()
    with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(5.0))) as link:
        peer = Peer(f"udpout://127.0.0.1:{port}")
        peer.heartbeat()
        link.wait_vehicle(2.0)
        # 12 IN_PROGRESS 0.1 wall s apart: 6 vehicle s, past 4 tries of 1 s but inside 8
        t = threading.Thread(target=_in_progress_then, args=(peer, final, 12, 0.1, 4.0))
        t.start()
        start = link.clock.now_s()
        if final == MavResult.ACCEPTED:
            ack = link.command_long(ARM, (1.0,), "arm", timeout_s=1.0, deadline_s=8.0)
            assert ack.result == MavResult.ACCEPTED and link.clock.now_s() - start > 4.0
        else:
            with pytest.raises(LinkTimeout, match=r"no final COMMAND_ACK for arm .* within "
                               r"its 8 s deadline: the vehicle answered IN_PROGRESS"):
                link.command_long(ARM, (1.0,), "arm", timeout_s=1.0, deadline_s=8.0)
            assert 8.0 <= link.clock.now_s() - start < 9.5
        t.join()
        peer.close()


def test_signed_link_rejects_unsigned_and_wrong_key_vehicles():
    key = key_from_passphrase("mintraj test")
    for peer_key, accepted in ((key, True), (None, False),
                               (key_from_passphrase("other"), False)):
        port = free_udp_port()
        with Link(LinkConfig(f"udpin://127.0.0.1:{port}", signing_key=key,
                             clock=Clock(10.0))) as link:
            peer = Peer(f"udpout://127.0.0.1:{port}", key=peer_key)
            for _ in range(3):
                peer.heartbeat()
            if accepted:
                link.wait_vehicle(2.0)
                peer.pump(0.5)  # the GCS answers, signed
                beats = peer.of("HEARTBEAT")
                assert beats and all(m.get_signed() for _, m in beats)
            else:
                with pytest.raises(LinkTimeout):
                    link.wait_vehicle(2.0)
            peer.close()

"""The fault relay through real loopback sockets."""

import socket
import time

import pytest

from mavio.relay import FaultRelay, Faults

pytestmark = pytest.mark.realtime


def _pair():
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    target.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
    target.settimeout(0.5)
    source = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    source.bind(("127.0.0.1", 0))
    source.settimeout(0.5)
    return source, target


def _drain(sock, want, deadline_s=3.0):
    got = []
    end = time.monotonic() + deadline_s
    while len(got) < want and time.monotonic() < end:
        try:
            got.append(sock.recvfrom(65535)[0])
        except TimeoutError:
            break
    return got


def test_clean_relay_forwards_both_ways_in_order():
    source, target = _pair()
    with FaultRelay(target.getsockname()) as relay:
        for i in range(50):
            source.sendto(b"up%03d" % i, ("127.0.0.1", relay.port))
        got = _drain(target, 50)
        assert got == [b"up%03d" % i for i in range(50)]
        source.sendto(b"x", ("127.0.0.1", relay.port))
        _, relay_addr = target.recvfrom(100)
        target.sendto(b"down", relay_addr)
        assert source.recvfrom(100)[0] == b"down"


def test_loss_rate_is_close_to_the_setting_and_seeded():
    counts = []
    for _ in range(2):
        source, target = _pair()
        with FaultRelay(target.getsockname(), to_target=Faults(loss=0.2), seed=7) as relay:
            for i in range(1000):
                source.sendto(b"%d" % i, ("127.0.0.1", relay.port))
                if i % 20 == 0:
                    time.sleep(0.002)  # stay inside the receiver's socket buffer
            got = _drain(target, 1000, deadline_s=2.0)
        counts.append(len(got))
        assert relay.stats.to_target.dropped == 1000 - len(got)
    assert counts[0] == counts[1]
    assert 740 <= counts[0] <= 860


def test_duplication_and_reordering_happen():
    source, target = _pair()
    faults = Faults(duplicate=0.3, reorder=0.3, reorder_hold_s=0.02)
    with FaultRelay(target.getsockname(), to_target=faults, seed=1) as relay:
        for i in range(200):
            source.sendto(b"%04d" % i, ("127.0.0.1", relay.port))
            time.sleep(0.001)
        got = _drain(target, 400, deadline_s=1.5)
    assert len(got) > 200 and relay.stats.to_target.duplicated == len(got) - 200
    assert got != sorted(got)


def test_a_cut_drops_everything_for_its_duration():
    source, target = _pair()
    with FaultRelay(target.getsockname()) as relay:
        relay.cut(0.3)
        source.sendto(b"lost", ("127.0.0.1", relay.port))
        assert _drain(target, 1, deadline_s=0.2) == []
        time.sleep(0.2)
        source.sendto(b"back", ("127.0.0.1", relay.port))
        assert _drain(target, 1) == [b"back"]
        assert relay.stats.to_target.cut == 1


def test_bad_faults_are_refused():
    with pytest.raises(ValueError, match="probability"):
        Faults(loss=1.5)

"""mavio.connection: the connection-string grammar (MAVSDK's, serial); mavio.signing: the
signing state file."""

from __future__ import annotations

import pytest

from mavio.connection import ConnectionStringError, parse_connection
from mavio.protocol import (
    MavComponent,
)

pytestmark = pytest.mark.offline


@pytest.mark.parametrize("text, scheme, host, port", [
    ("udpin://0.0.0.0:14540", "udpin", "0.0.0.0", 14540),
    ("udpin://:14540", "udpin", "0.0.0.0", 14540),
    ("udpout://127.0.0.1:14550", "udpout", "127.0.0.1", 14550),
    ("tcpout://localhost:5760", "tcpout", "localhost", 5760),
    ("udpin:127.0.0.1:14551", "udpin", "127.0.0.1", 14551),
])
def test_mavsdk_grammar_parses(text, scheme, host, port):
    spec = parse_connection(text)
    assert (spec.scheme, spec.host, spec.port) == (scheme, host, port)


def test_serial_parses_device_and_baud():
    spec = parse_connection("serial:///dev/ttyUSB0:57600")
    assert (spec.device, spec.baud) == ("/dev/ttyUSB0", 57600)
    assert str(spec) == "serial:///dev/ttyUSB0:57600"


@pytest.mark.parametrize("text", ["udp://1.2.3.4:5", "udpin://host", "udpout://0.0.0.0:1",
                                  "nonsense", "udpin://h:99999", "serial://ttyS0"])
def test_malformed_connection_strings_name_the_grammar(text):
    with pytest.raises(ConnectionStringError, match=r"udpin|range|destination|serial"):
        parse_connection(text)


def test_signing_state_round_trips_and_refuses_a_damaged_file(tmp_path):
    from pymavlink.dialects.v20 import common as mavlink

    from mavio.signing import (
        SigningKeyError,
        SigningState,
        enable_signing_mav,
        key_from_passphrase,
        now_ticks,
        signing_state_path,
    )

    key = key_from_passphrase("state")
    path = signing_state_path(tmp_path / "vehicle.key")
    assert path.name == "vehicle.key.timestamps"
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=MavComponent.AUTOPILOT1)
    enable_signing_mav(mav, key)
    ahead = now_ticks() + 10 * 6_000_000  # a stream ten minutes ahead of the clock
    mav.signing.stream_timestamps[(0, 255, 190)] = ahead
    SigningState(mav, path).save()
    fresh = mavlink.MAVLink(None, srcSystem=1, srcComponent=MavComponent.AUTOPILOT1)
    enable_signing_mav(fresh, key)
    assert SigningState(fresh, path).load() == 1
    assert fresh.signing.stream_timestamps[(0, 255, 190)] == ahead
    assert fresh.signing.timestamp >= mav.signing.timestamp
    assert SigningState(fresh, tmp_path / "none.timestamps").load() == 0  # a first start
    path.write_text('{"format": "mintraj-signing-timestamps/1", "timestamp": ')
    with pytest.raises(SigningKeyError, match="unreadable") as err:
        SigningState(fresh, path).load()
    assert err.value.exit_code == 2 and "\n" not in str(err.value)

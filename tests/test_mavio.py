import pytest

from mavio.connection import ConnectionStringError, parse_connection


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

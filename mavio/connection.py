"""Connection strings in MAVSDK's grammar, opened with pymavlink.

    udpin://HOST:PORT     listen on HOST:PORT; answer whoever sent last (a GCS waiting
                          for a vehicle; 0.0.0.0 for every interface)
    udpout://HOST:PORT    send to HOST:PORT from an ephemeral port (a vehicle reaching a
                          GCS, as PX4 SITL does to 14540)
    tcpout://HOST:PORT    connect to a TCP server
    serial:///dev/ttyX:BAUD   a serial device (a telemetry radio)

The grammar is MAVSDK's (docs: "Connecting to systems"); pymavlink's own strings
(``udpin:host:port``) are accepted too, but everything we print uses this form.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import mavio  # noqa: F401  (sets MAVLINK20 before pymavlink loads)

SCHEMES = ("udpin", "udpout", "tcpout", "serial")
_HOST_PORT = re.compile(r"^(?P<host>[^:/\s]*):(?P<port>\d{1,5})$")


class ConnectionStringError(ValueError):
    """A connection string that does not follow the grammar."""

    exit_code = 2


@dataclass(frozen=True)
class ConnectionSpec:
    """A parsed connection string.

    ``host``/``port`` for UDP and TCP, ``device``/``baud`` for serial.
    """

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.scheme == "serial":
            return f"serial://{self.device}:{self.baud}"
        return f"{self.scheme}://{self.host}:{self.port}"

    @property
    def pymavlink_device(self) -> str:
        if self.scheme == "serial":
            return self.device
        return {"udpin": "udpin", "udpout": "udpout", "tcpout": "tcp"}[self.scheme] + \
            f":{self.host}:{self.port}"


def parse_connection(text: str) -> ConnectionSpec:
    """Parse ``text`` or raise ConnectionStringError saying what the grammar expects."""
    expected = ("expected udpin://HOST:PORT, udpout://HOST:PORT, tcpout://HOST:PORT "
                "or serial:///dev/ttyX:BAUD")
    raw = text.strip()
    if "://" in raw:
        scheme, rest = raw.split("://", 1)
    elif re.match(r"^(udpin|udpout|tcp):", raw):  # pymavlink's spelling
        scheme, rest = raw.split(":", 1)
        scheme = "tcpout" if scheme == "tcp" else scheme
    else:
        raise ConnectionStringError(f"malformed connection string {text!r}: {expected}")
    if scheme not in SCHEMES:
        raise ConnectionStringError(f"unknown scheme {scheme!r} in {text!r}: {expected}")
    if scheme == "serial":
        device, sep, baud = rest.rpartition(":")
        if not sep or not device.startswith("/") or not baud.isdigit():
            raise ConnectionStringError(f"malformed serial connection {text!r}: {expected}")
        return ConnectionSpec(scheme, device=device, baud=int(baud))
    m = _HOST_PORT.match(rest)
    if not m:
        raise ConnectionStringError(f"malformed address in {text!r}: {expected}")
    port = int(m["port"])
    if not 0 < port < 65536:
        raise ConnectionStringError(f"port {port} out of range 1-65535 in {text!r}")
    host = m["host"] or ("0.0.0.0" if scheme == "udpin" else "127.0.0.1")
    if scheme != "udpin" and host == "0.0.0.0":
        raise ConnectionStringError(f"{scheme} needs a destination host, not 0.0.0.0: {text!r}")
    return ConnectionSpec(scheme, host=host, port=port)


def open_connection(spec: ConnectionSpec | str, source_system: int, source_component: int,
                    **kwargs: Any) -> Any:
    """Open a pymavlink connection (``mavutil.mavfile``) speaking MAVLink 2."""
    from pymavlink import mavutil

    if isinstance(spec, str):
        spec = parse_connection(spec)
    options: dict[str, Any] = {"source_system": source_system,
                               "source_component": source_component,
                               "autoreconnect": False, **kwargs}
    if spec.scheme == "serial":
        options["baud"] = spec.baud
    if spec.scheme == "udpin":
        options.setdefault("input", True)
    elif spec.scheme == "udpout":
        options.setdefault("input", False)
    conn = mavutil.mavlink_connection(spec.pymavlink_device, **options)
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    return conn

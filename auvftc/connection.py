"""MAVLink connection strings (``link.connection``), as pymavlink spells them: parsed and
checked here, where the config's validation and the link (``service/io/mavlink_link.py``) both
find them.

``udpout:HOST:PORT``  send to HOST:PORT, receive its replies (the SITL plant is a server)
``udpin:HOST:PORT``   bind HOST:PORT, reply to whoever sent last (``udp:`` is the same)
``tcp:HOST:PORT``     TCP client
``/dev/ttyX[,BAUD]``  serial port (default 115200 Bd), also ``serial:/dev/ttyX[:BAUD]``
"""

from __future__ import annotations

from dataclasses import dataclass

from auvftc.errors import CommandError

FORMS = "udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT or /dev/ttyX[,BAUD]"
# the rates termios knows on Linux (B50 ... B4000000)
BAUD_RATES = frozenset((50, 75, 110, 134, 150, 200, 300, 600, 1200, 1800, 2400, 4800, 9600, 19200, 38400,
                        57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000, 1500000,
                        2000000, 2500000, 3000000, 3500000, 4000000))


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string."""

    kind: str  # "udpout" | "udpin" | "tcp" | "serial"
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 115200


def _parse(url: str) -> tuple[Endpoint | None, str | None]:
    if url.startswith("/dev/") or url.startswith("serial:"):
        rest = url.removeprefix("serial:")
        sep = "," if "," in rest else (":" if rest.count(":") == 1 else None)
        device, baud = rest.split(sep) if sep else (rest, "115200")
        if not device.startswith("/dev/") or not baud.isdigit() or int(baud) not in BAUD_RATES:
            return None, (f"expected /dev/ttyX[,BAUD] with a standard baud rate (e.g. 57600, 115200, "
                          f"921600), got {url!r}")
        return Endpoint("serial", device=device, baud=int(baud)), None
    kind, _, addr = url.partition(":")
    kind = {"udp": "udpin"}.get(kind, kind)
    host, _, port = addr.rpartition(":")
    if kind not in ("udpout", "udpin", "tcp") or not host or not port.isdigit():
        return None, f"expected {FORMS}, got {url!r}"
    if not 0 <= int(port) <= 65535 or (kind != "udpin" and int(port) == 0):
        return None, f"expected a port 1-65535 (0 only for udpin: any free port), got {url!r}"
    return Endpoint(kind, host=host, port=int(port)), None


def connection_problem(url: str) -> str | None:
    """What is wrong with a connection string ("expected ..., got ..."); None if nothing."""
    return _parse(url)[1]


def parse_connection(url: str) -> Endpoint:
    """Parse a pymavlink-style connection string; CommandError saying what is wrong."""
    endpoint, problem = _parse(url)
    if endpoint is None:
        raise CommandError(f"link.connection: {problem}")
    return endpoint

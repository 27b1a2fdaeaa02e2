"""Connection URLs: the pymavlink and MAVSDK spellings, parsed into one Endpoint.

Accepted (reference §6, docs/mavlink-reference.md; PYM `mavlink_connection`, MAVSDK `cli_arg.cpp`):

    pymavlink style            MAVSDK style              meaning
    udpin:HOST:PORT            udpin://HOST:PORT         bind HOST:PORT, reply to every peer heard
    udp:HOST:PORT  (= udpin, as in pymavlink)
    udpout:HOST:PORT           udpout://HOST:PORT        send to HOST:PORT from an ephemeral port
    tcp:HOST:PORT              tcpout://HOST:PORT        TCP client
    tcpin:HOST:PORT            tcpin://HOST:PORT         TCP server

MAVSDK's deprecated `udp://` and `tcp://` are refused: MAVSDK's `udp://127.0.0.1:P` *sends* while pymavlink's
`udp:` *binds* (reference §6, "URL traps"), so the spelling is ambiguous; say udpin/udpout instead.
An empty host on a listening kind (`udpin://:14540`) means all interfaces, as in MAVSDK.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

KINDS = ("udpin", "udpout", "tcp", "tcpin")
LISTENING = ("udpin", "tcpin")


class LinkError(ValueError):
    """A link cannot be set up (bad URL, port in use, peer unreachable). The message is one line."""


class LinkUnreachable(LinkError):
    """The peer does not answer (a refused or timed-out TCP connection): `quadlink fly` exits 1, no vehicle."""


_PYM = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcp": "tcp", "tcpin": "tcpin"}
_MAVSDK = {"udpin": "udpin", "udpout": "udpout", "tcpout": "tcp", "tcpin": "tcpin"}
_HOST_RE = re.compile(r"^[A-Za-z0-9.\-_]*$")


@dataclass(frozen=True)
class Endpoint:
    """One end of a MAVLink link. kind in KINDS; host a name or IPv4 address; port 0..65535."""

    kind: str
    host: str
    port: int

    @property
    def listening(self) -> bool:
        return self.kind in LISTENING

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def parse_endpoint(url: str) -> Endpoint:
    """Parse a connection URL (see the module docstring); raise LinkError naming the bad value."""
    if not isinstance(url, str) or not url.strip():
        raise LinkError(f"bad connection URL {url!r}: expected e.g. udpin:127.0.0.1:14540 or udpout://127.0.0.1:14550")
    text = url.strip()
    if text.startswith(("/dev/", "serial:", "COM")) or text.lower().startswith("serial://"):
        raise LinkError(f"connection URL {url!r}: 'serial' devices are not supported; bridge the serial port to UDP "
                        f"with mavlink-router (mavlink-routerd -e 127.0.0.1:14540 /dev/ttyACM0:57600) or MAVProxy "
                        f"(mavproxy.py --master=/dev/ttyACM0 --baudrate 57600 --out=udp:127.0.0.1:14540), then use "
                        f"udpin:0.0.0.0:14540")
    if "://" in text:
        scheme, rest = text.split("://", 1)
        scheme = scheme.lower()
        if scheme in ("udp", "tcp"):
            alt = "udpin:// or udpout://" if scheme == "udp" else "tcpout:// or tcpin://"
            raise LinkError(f"bad connection URL {url!r}: MAVSDK's deprecated {scheme}:// is ambiguous, use {alt}")
        kind = _MAVSDK.get(scheme)
    else:
        scheme, _, rest = text.partition(":")
        scheme = scheme.lower()
        kind = _PYM.get(scheme)
    if kind is None:
        raise LinkError(f"bad connection URL {url!r}: unknown scheme {scheme!r} "
                        f"(use udpin, udpout, udp, tcp, tcpin, or udpin://, udpout://, tcpout://, tcpin://)")
    host, sep, port_s = rest.rpartition(":")
    if not sep and rest.strip().isdigit():
        raise LinkError(f"bad connection URL {url!r}: the host is missing ({scheme}:HOST:PORT); to listen on every "
                        f"interface use {scheme}:0.0.0.0:{rest.strip()}" if kind in LISTENING else
                        f"bad connection URL {url!r}: the host is missing ({scheme}:HOST:PORT, e.g. "
                        f"{scheme}:127.0.0.1:{rest.strip()})")
    if not sep:
        raise LinkError(f"bad connection URL {url!r}: missing ':PORT'")
    if not (port_s.isascii() and port_s.isdigit()) or not 0 <= int(port_s) <= 65535:   # isdigit admits '²'
        raise LinkError(f"bad connection URL {url!r}: port {port_s!r} is not an integer in 0..65535")
    port = int(port_s)
    if not _HOST_RE.match(host) or ":" in host:
        raise LinkError(f"bad connection URL {url!r}: bad host {host!r}")
    if not host:
        if kind not in LISTENING:
            raise LinkError(f"bad connection URL {url!r}: a {kind} link needs a host to send to")
        host = "0.0.0.0"
    if kind not in LISTENING:
        if port == 0:
            raise LinkError(f"bad connection URL {url!r}: a {kind} link needs a non-zero port")
        if host == "0.0.0.0":
            raise LinkError(f"bad connection URL {url!r}: cannot send to 0.0.0.0, name a host")
    return Endpoint(kind, host, port)

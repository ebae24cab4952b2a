"""MAVSDK-style connection URLs, parsed once into a typed endpoint.

Canonical forms (MAVSDK >= v3, ``core/cli_arg.cpp``)::

    udpin://0.0.0.0:14540        bind and listen; reply to whoever talks to us, then only to
                                 the vehicle once its first valid HEARTBEAT arrived (lock-on)
    udpout://127.0.0.1:14550     send to host:port from an ephemeral local port
    tcpin://0.0.0.0:5760         listen and accept one client
    tcpout://127.0.0.1:5760      connect to a TCP server
    serial:///dev/ttyACM0:921600 serial device with a mandatory baud rate

Lock-on (:class:`~mavlink_bridge.vehicle_link.VehicleLink`, as MAVSDK's ``udpin`` learns its one
remote): after the expected vehicle's first valid HEARTBEAT, datagrams from any other address are
dropped and counted and never answered.

``udp://`` (deprecated in MAVSDK) is read as ``udpin://``. :func:`to_pymavlink` translates to
pymavlink's ``mavlink_connection`` form; its serial syntax has no scheme and takes the baud as a
keyword, and ``"/dev/ttyACM0:921600"`` passed as one string is silently parsed as a UDP host —
the gotcha this module exists to avoid.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from enum import Enum

from mavlink_bridge.errors import UrlError


class Scheme(Enum):
    """Transport of a connection URL."""

    UDPIN = "udpin"
    UDPOUT = "udpout"
    TCPIN = "tcpin"
    TCPOUT = "tcpout"
    SERIAL = "serial"


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A parsed connection URL: host/port for sockets, device/baud for serial."""

    scheme: Scheme
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def url(self) -> str:
        """Canonical MAVSDK-form URL."""
        if self.scheme is Scheme.SERIAL:
            return f"serial://{self.device}:{self.baud}"
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.scheme.value}://{host}:{self.port}"


_SCHEMES = {s.value: s for s in Scheme} | {"udp": Scheme.UDPIN}


def parse_url(url: str) -> Endpoint:
    """Parse a MAVSDK-style URL; raises UrlError naming the URL and what is wrong."""
    if not isinstance(url, str) or "://" not in url:
        raise UrlError(f"connection URL {url!r} has no scheme; expected e.g. 'udpin://0.0.0.0:14540'")
    scheme_text, rest = url.split("://", 1)
    scheme = _SCHEMES.get(scheme_text.lower())
    if scheme is None:
        raise UrlError(f"connection URL {url!r}: unknown scheme {scheme_text!r} (use one of {sorted(_SCHEMES)})")
    if scheme is Scheme.SERIAL:
        return _parse_serial(url, rest)
    host, port = _split_host_port(url, rest)
    if scheme is Scheme.UDPIN and host == "":
        host = "0.0.0.0"
    if host == "":
        raise UrlError(f"connection URL {url!r}: {scheme.value} needs a host")
    return Endpoint(scheme=scheme, host=host, port=port)


def _split_host_port(url: str, rest: str) -> tuple[str, int]:
    if rest.startswith("["):
        host, sep, tail = rest[1:].partition("]")
        if not sep or not tail.startswith(":"):
            raise UrlError(f"connection URL {url!r}: bad IPv6 address, expected '[addr]:port'")
        port_text = tail[1:]
    else:
        host, sep, port_text = rest.rpartition(":")
        if not sep:
            raise UrlError(f"connection URL {url!r}: missing ':port'")
    if not (port_text.isascii() and port_text.isdigit()) or not 0 < int(port_text) < 65536:
        raise UrlError(f"connection URL {url!r}: port {port_text!r} is not a number in 1..65535")
    if host and not _valid_host(host):
        raise UrlError(f"connection URL {url!r}: {host!r} is not a valid host name or address")
    return host, int(port_text)


def _valid_host(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        pass
    labels = host.split(".")
    return all(label and len(label) <= 63 and label.replace("-", "").isalnum() for label in labels)


def _parse_serial(url: str, rest: str) -> Endpoint:
    device, sep, baud_text = rest.rpartition(":")
    if not sep or not device:
        raise UrlError(f"connection URL {url!r}: serial needs 'serial:///dev/ttyX:BAUD' (baud is mandatory)")
    if not (baud_text.isascii() and baud_text.isdigit()) or int(baud_text) <= 0:
        raise UrlError(f"connection URL {url!r}: baud rate {baud_text!r} is not a positive number")
    if not device.startswith("/"):
        raise UrlError(f"connection URL {url!r}: serial device {device!r} must be an absolute path")
    return Endpoint(scheme=Scheme.SERIAL, device=device, baud=int(baud_text))


def to_pymavlink(endpoint: Endpoint) -> tuple[str, dict[str, int]]:
    """(device string, keyword arguments) for pymavlink's ``mavutil.mavlink_connection``."""
    if endpoint.scheme is Scheme.SERIAL:
        return endpoint.device, {"baud": endpoint.baud}
    if ":" in endpoint.host:
        # mavutil splits "host:port" on every ':' and opens AF_INET sockets only.
        raise UrlError(f"connection URL {endpoint.url!r}: pymavlink does not support IPv6 hosts")
    prefix = {Scheme.UDPIN: "udpin", Scheme.UDPOUT: "udpout", Scheme.TCPIN: "tcpin", Scheme.TCPOUT: "tcp"}
    return f"{prefix[endpoint.scheme]}:{endpoint.host}:{endpoint.port}", {}


__all__ = ["Endpoint", "Scheme", "parse_url", "to_pymavlink"]

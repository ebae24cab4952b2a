"""MAVSDK-style connection URLs and their pymavlink translation (ecosystem_reliability §A.3)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.errors import UrlError
from mavlink_bridge.url import Endpoint, Scheme, parse_url, to_pymavlink


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("udpin://0.0.0.0:14540", Endpoint(Scheme.UDPIN, host="0.0.0.0", port=14540)),
        ("udpout://127.0.0.1:14550", Endpoint(Scheme.UDPOUT, host="127.0.0.1", port=14550)),
        ("tcpin://0.0.0.0:5760", Endpoint(Scheme.TCPIN, host="0.0.0.0", port=5760)),
        ("tcpout://127.0.0.1:5760", Endpoint(Scheme.TCPOUT, host="127.0.0.1", port=5760)),
        ("serial:///dev/ttyACM0:921600", Endpoint(Scheme.SERIAL, device="/dev/ttyACM0", baud=921600)),
        (
            "serial:///dev/serial/by-id/usb-PX4_FMU-if00:57600",
            Endpoint(Scheme.SERIAL, device="/dev/serial/by-id/usb-PX4_FMU-if00", baud=57600),
        ),
        ("udpout://localhost:14550", Endpoint(Scheme.UDPOUT, host="localhost", port=14550)),
        ("tcpout://my-vehicle.local:5760", Endpoint(Scheme.TCPOUT, host="my-vehicle.local", port=5760)),
        ("UDPIN://0.0.0.0:14540", Endpoint(Scheme.UDPIN, host="0.0.0.0", port=14540)),
    ],
)
def test_canonical_forms(url: str, expected: Endpoint) -> None:
    assert parse_url(url) == expected


@pytest.mark.parametrize("url", ["udp://:14540", "udp://0.0.0.0:14540", "udpin://:14540"])
def test_legacy_udp_and_empty_host_mean_udpin_on_all_interfaces(url: str) -> None:
    assert parse_url(url) == Endpoint(Scheme.UDPIN, host="0.0.0.0", port=14540)


@pytest.mark.parametrize(
    ("url", "host"),
    [("udpin://[::]:14540", "::"), ("udpout://[::1]:14550", "::1"), ("tcpout://[fe80::1]:5760", "fe80::1")],
)
def test_ipv6_in_brackets(url: str, host: str) -> None:
    endpoint = parse_url(url)
    assert endpoint.host == host
    assert endpoint.url == url  # brackets come back in the canonical form


@pytest.mark.parametrize(
    ("url", "fragment"),
    [
        ("0.0.0.0:14540", "no scheme"),
        ("/dev/ttyACM0:921600", "no scheme"),  # the pymavlink-style serial string
        ("", "no scheme"),
        ("http://127.0.0.1:80", "unknown scheme"),
        ("udpbcast://0.0.0.0:14550", "unknown scheme"),
        ("udpin://0.0.0.0", "missing ':port'"),
        ("udpin://0.0.0.0:", "port"),
        ("udpin://0.0.0.0:0", "port"),
        ("udpin://0.0.0.0:65536", "port"),
        ("udpin://0.0.0.0:-1", "port"),
        ("udpin://0.0.0.0:+1", "port"),
        ("udpin://0.0.0.0:port", "port"),
        ("udpin://0.0.0.0:14540/", "port"),
        ("udpin://0.0.0.0:\u00b2", "port"),  # superscript two: str.isdigit() says yes, int() says no
        ("udpin://0.0.0.0:\u0661\u0662", "port"),  # Arabic-Indic digits
        ("udpout://:14550", "needs a host"),
        ("tcpout://:5760", "needs a host"),
        ("udpout://bad_host:14550", "not a valid host"),
        ("udpout://[::1]14550", "IPv6"),
        ("udpout://[::1:14550", "IPv6"),
        ("serial:///dev/ttyACM0", "baud is mandatory"),
        ("serial:///dev/ttyACM0:", "baud"),
        ("serial:///dev/ttyACM0:0", "baud"),
        ("serial:///dev/ttyACM0:fast", "baud"),
        ("serial:///dev/ttyACM0:\u00b9\u00b2", "baud"),
        ("serial://dev/ttyACM0:921600", "absolute path"),  # relative device path (two slashes)
        ("serial://:921600", "serial needs"),
    ],
)
def test_malformed_urls_raise_url_error_naming_the_url(url: str, fragment: str) -> None:
    with pytest.raises(UrlError) as info:
        parse_url(url)
    message = str(info.value)
    assert repr(url) in message
    assert fragment in message


def test_non_string_raises_url_error() -> None:
    with pytest.raises(UrlError, match="None"):
        parse_url(None)  # type: ignore[arg-type]


def test_url_error_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        parse_url("nope")


@pytest.mark.parametrize(
    ("url", "device", "kwargs"),
    [
        ("udpin://0.0.0.0:14540", "udpin:0.0.0.0:14540", {}),
        ("udp://:14540", "udpin:0.0.0.0:14540", {}),
        ("udpout://127.0.0.1:14550", "udpout:127.0.0.1:14550", {}),
        ("tcpin://0.0.0.0:5760", "tcpin:0.0.0.0:5760", {}),
        ("tcpout://127.0.0.1:5760", "tcp:127.0.0.1:5760", {}),
    ],
)
def test_to_pymavlink_sockets(url: str, device: str, kwargs: dict[str, int]) -> None:
    assert to_pymavlink(parse_url(url)) == (device, kwargs)


def test_to_pymavlink_serial_colon_gotcha() -> None:
    # pymavlink parses "/dev/ttyACM0:921600" as a UDP host; the baud must be a keyword.
    device, kwargs = to_pymavlink(parse_url("serial:///dev/ttyACM0:921600"))
    assert (device, kwargs) == ("/dev/ttyACM0", {"baud": 921600})
    assert ":" not in device


def test_to_pymavlink_refuses_ipv6() -> None:
    # mavutil splits on every ':' and opens AF_INET sockets only; a translated string would not work.
    with pytest.raises(UrlError, match="IPv6"):
        to_pymavlink(parse_url("udpout://[::1]:14550"))


hosts = st.one_of(
    st.sampled_from(["0.0.0.0", "127.0.0.1", "localhost", "vehicle-1.local", "::1", "::", "fe80::2"]),
    st.ip_addresses(v=4).map(str),
    st.ip_addresses(v=6).map(str),
)


@given(st.sampled_from([Scheme.UDPIN, Scheme.UDPOUT, Scheme.TCPIN, Scheme.TCPOUT]), hosts, st.integers(1, 65535))
def test_socket_endpoint_url_round_trip(scheme: Scheme, host: str, port: int) -> None:
    endpoint = Endpoint(scheme, host=host, port=port)
    assert parse_url(endpoint.url) == endpoint


@given(
    st.lists(
        st.text("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.", min_size=1, max_size=12),
        min_size=1,
        max_size=4,
    ),
    st.sampled_from([9600, 57600, 115200, 460800, 921600, 1500000]),
)
def test_serial_endpoint_url_round_trip(parts: list[str], baud: int) -> None:
    endpoint = Endpoint(Scheme.SERIAL, device="/" + "/".join(parts), baud=baud)
    assert parse_url(endpoint.url) == endpoint
    assert to_pymavlink(endpoint) == (endpoint.device, {"baud": baud})


@given(st.text(max_size=40))
def test_arbitrary_text_parses_or_raises_url_error(text: str) -> None:
    try:
        parse_url(text)
    except UrlError as exc:
        assert repr(text) in str(exc)


@given(st.sampled_from(["udpin://", "udpout://", "tcpin://", "tcpout://", "serial://", "udp://"]), st.text(max_size=30))
def test_arbitrary_text_after_a_scheme_parses_or_raises_url_error(prefix: str, tail: str) -> None:
    url = prefix + tail
    try:
        endpoint = parse_url(url)
    except UrlError as exc:
        assert repr(url) in str(exc)
        return
    # Whatever parsed must survive its own canonical form.
    assert parse_url(endpoint.url) == endpoint

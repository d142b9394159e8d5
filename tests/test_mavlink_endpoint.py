"""imuflow.io.mavlink.endpoint: link strings as pymavlink's mavutil and MAVProxy spell them."""

from __future__ import annotations

import pytest

from imuflow.io.mavlink.endpoint import Endpoint, LinkError, host_port, parse_endpoint


@pytest.mark.parametrize("spec, expect", [
    ("udpin:0.0.0.0:14550", Endpoint("udpin", "0.0.0.0", 14550)),
    ("udpout:127.0.0.1:14550", Endpoint("udpout", "127.0.0.1", 14550)),
    ("tcp:localhost:5760", Endpoint("tcp", "localhost", 5760)),
    ("tcpin:127.0.0.1:0", Endpoint("tcpin", "127.0.0.1", 0)),
    ("udpin:[::1]:14550", Endpoint("udpin", "[::1]", 14550)),
    ("/dev/ttyACM0", Endpoint("serial", path="/dev/ttyACM0")),
    ("/dev/serial/by-id/usb-ArduPilot:x,115200",
     Endpoint("serial", path="/dev/serial/by-id/usb-ArduPilot:x")),
    ("COM3", Endpoint("serial", path="COM3")),
])
def test_link_strings_parse(spec, expect):
    assert parse_endpoint(spec) == expect


@pytest.mark.parametrize("spec", ["udpin:14550", "tcp:host:", "udpout:host:99999", "tcpin::5760",
                                  "tcp:host:port"])
def test_malformed_host_port_names_the_expected_form(spec):
    scheme = spec.split(":")[0]
    with pytest.raises(LinkError, match=f"expected {scheme}:HOST:PORT; accepted: udpin:"):
        parse_endpoint(spec)


@pytest.mark.parametrize("spec", ["udp:127.0.0.1:14550", "mcast:", "ws:x:1", "foo:bar"])
def test_other_schemes_are_refused_with_what_is_accepted(spec):
    with pytest.raises(LinkError, match="unsupported MAVLink link .*accepted: udpin:HOST:PORT"):
        parse_endpoint(spec)


def test_host_port_with_a_default_host():
    assert host_port("5760", "127.0.0.1") == ("127.0.0.1", 5760)
    assert host_port("10.0.0.2:5760", "127.0.0.1") == ("10.0.0.2", 5760)
    assert host_port("5760") is None
    assert host_port("host:65536") is None

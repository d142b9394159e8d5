"""Zenoh configuration of imuflow's sessions (imuflow/runtime/transport.py)."""

import json

import pytest

from imuflow.runtime import transport


@pytest.mark.parametrize("endpoint, local", [
    ("unixsock-stream//run/user/0/imuflow/run-x/router.sock", True),
    ("tcp/127.0.0.1:0", True),
    ("tcp/127.0.0.1:7447#iface=lo", True),
    ("tcp/[::1]:7447", True),
    ("tcp/localhost:7447", True),
    ("tcp/0.0.0.0:7447", False),
    ("tls/10.0.0.2:7447", False),
    ("udp/192.168.1.2:7447?iface=eth0", False),
    ("tcp/[fe80::1]:7447", False),
])
def test_an_endpoint_is_local_only_on_a_unix_socket_or_loopback(endpoint, local):
    assert transport.is_local_endpoint(endpoint) is local


def _lease_ms(cfg) -> int:
    return json.loads(cfg.get_json("transport/link/tx/lease"))


def test_only_sessions_whose_links_stay_on_the_machine_announce_the_long_lease():
    # Zenoh's own default, which a remote link keeps (a radio link's loss is found by it)
    remote = transport.make_config("router", ["tls/10.0.0.2:7447"], ["unixsock-stream//tmp/r.sock"])
    assert _lease_ms(remote) == 10_000
    node = transport.make_config("peer", ["unixsock-stream//tmp/r.sock"], ["tcp/127.0.0.1:0"])
    assert _lease_ms(node) == int(transport.LOCAL_LEASE_S * 1e3)
    # longer than any stall the watchdog leaves running for a while, e.g. its restart delay
    assert transport.LOCAL_LEASE_S >= 60

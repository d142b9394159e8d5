"""Zenoh sessions and key names of imuflow.

Keys (every one built here; ARCHITECTURE.md):

- data:       ``imuflow/<pipeline>/<node>/<output>``
- liveliness: ``imuflow/@lv/<pipeline>/<node>``
- control:    ``imuflow/@ctl/<pipeline>/<node>/status`` and ``.../params`` (queryables)
- status:     ``imuflow/@status/<pipeline>/<node>`` (published each second and at exit)

Zenoh is configured explicitly: multicast scouting off, the runner's router listening on a
loopback port, nodes connecting to it. Pointing ``connect`` at a remote router (or running a
node with ``--only`` on another host) is how one graph spans machines.
"""

from __future__ import annotations

import json
import socket

BLOCK_WAIT_BEFORE_CLOSE_S = 600.0
"""How long a BLOCK publisher waits on a full link before Zenoh closes it. Zenoh's default
(5 s) turns a stage stalled for 5 s into silent loss: the link to it closes and what was queued
on it is gone. Here a stalled stage is backpressure; the runner's watchdog reports it (and
restarts it by its policy), which closes the link the ordinary way."""


def data_key(pipeline: str, node: str, output: str) -> str:
    return f"{pipeline_prefix(pipeline)}{node}/{output}"


def pipeline_prefix(pipeline: str) -> str:
    """The prefix of a pipeline's data keys, ``imuflow/<pipeline>/``."""
    return f"imuflow/{pipeline}/"


def liveliness_key(pipeline: str, node: str = "*") -> str:
    return f"imuflow/@lv/{pipeline}/{node}"


def control_key(pipeline: str, node: str, what: str) -> str:
    return f"imuflow/@ctl/{pipeline}/{node}/{what}"


def status_key(pipeline: str, node: str = "*") -> str:
    return f"imuflow/@status/{pipeline}/{node}"


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that nobody listens on right now (the OS's choice)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def make_config(mode: str = "client", connect: list[str] | None = None,
                listen: list[str] | None = None, extra: dict | None = None):
    """A Zenoh config with multicast scouting off and explicit endpoints.

    Parameters
    ----------
    mode : "router", "peer" or "client"
    connect, listen : endpoint lists such as ``["tcp/127.0.0.1:7447"]``
    extra : more entries, config path -> value (TLS, authentication, access control:
        :mod:`imuflow.runtime.deploy`)
    """
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    if mode == "client":
        c.insert_json5("scouting/gossip/enabled", "false")
    c.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                   str(int(BLOCK_WAIT_BEFORE_CLOSE_S * 1e6)))
    if connect:
        c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen is not None:
        c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    for path, value in (extra or {}).items():
        c.insert_json5(path, json.dumps(value))
    return c


def open_session(mode: str = "client", connect: list[str] | None = None,
                 listen: list[str] | None = None, extra: dict | None = None):
    import zenoh

    return zenoh.open(make_config(mode, connect, listen, extra))

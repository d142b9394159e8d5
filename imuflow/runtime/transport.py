"""Zenoh sessions and key names of imuflow.

Keys (every one built here; ARCHITECTURE.md):

- data:       ``imuflow/<pipeline>/<node>/<output>``
- liveliness: ``imuflow/@lv/<pipeline>/<node>``
- control:    ``imuflow/@ctl/<pipeline>/<node>/status`` and ``.../params`` (queryables)
- status:     ``imuflow/@status/<pipeline>/<node>`` (published each second and at exit)

Zenoh is configured explicitly: multicast scouting off, the runner's router and its nodes
listening on Unix sockets in a directory only the run's user can enter
(:func:`private_socket_dir`), so no other user of the machine can read, inject or end a
stream: the directory's permissions are the run's credential. Pointing ``connect`` at a remote
router (or running a node with ``--only`` on another host) is how one graph spans machines.
"""

from __future__ import annotations

import json
import os
import socket
import stat
import tempfile
from pathlib import Path

BLOCK_WAIT_BEFORE_CLOSE_S = 600.0
"""How long a BLOCK publisher waits on a full link before Zenoh closes it. Zenoh's default
(5 s) turns a stage stalled for 5 s into silent loss: the link to it closes and what was queued
on it is gone. Here a stalled stage is backpressure; the runner's watchdog reports it (and
restarts it by its policy), which closes the link the ordinary way."""

LOCAL_LEASE_S = BLOCK_WAIT_BEFORE_CLOSE_S
"""The lease a session announces when all its links stay on this machine (Unix sockets,
loopback). Zenoh closes a link when nothing came over it for the other side's lease (10 s by
default): a stage stopped or starved of CPU that long lost its links, and with them what was
queued to it, its liveliness token (so a finished upstream stopped lingering for it and exited),
and the end-of-stream; it came back and waited for ever. On one machine a dead process closes
its sockets at once, so the lease detects nothing the kernel does not; a stall is the
watchdog's to report. Links that leave the machine keep Zenoh's lease (a radio link's loss is
detected by it)."""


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


def private_socket_dir() -> Path:
    """A new directory for one run's Unix sockets that only this user can enter (mode 0700).

    It is made in ``$XDG_RUNTIME_DIR`` when that is this user's, else in
    ``/tmp/imuflow-<uid>`` (made 0700 if absent; refused if another user owns it or others may
    enter it, since whoever controls it could stand in for the run's router). The path is kept
    short: a Unix socket's path is limited to 107 bytes.
    """
    uid = os.getuid()
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime and os.path.isdir(runtime) and os.stat(runtime).st_uid == uid:
        base = Path(runtime) / "imuflow"
    else:
        base = Path(tempfile.gettempdir()) / f"imuflow-{uid}"
    try:
        base.mkdir(mode=0o700, exist_ok=True)
    except OSError as e:
        raise RuntimeError(f"cannot make the run's socket directory {base}: {e}") from None
    st = os.lstat(base)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid or st.st_mode & 0o077:
        raise RuntimeError(
            f"{base} is not a directory that only this user (uid {uid}) can enter "
            f"(owner uid {st.st_uid}, mode {stat.filemode(st.st_mode)}): remove it, or set "
            "XDG_RUNTIME_DIR to a private directory")
    _remove_stale(base)
    return Path(tempfile.mkdtemp(prefix="run-", dir=base))


def _remove_stale(base: Path, min_age_s: float = 60.0) -> None:
    """Remove the socket directories of runs that are gone (a runner killed with SIGKILL has
    no chance to): older than ``min_age_s`` and nobody accepting on their router socket."""
    import shutil
    import time

    for d in base.glob("run-*"):
        try:
            if time.time() - d.stat().st_mtime < min_age_s:
                continue
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                s.settimeout(1.0)
                s.connect(str(d / "router.sock"))
        except (ConnectionRefusedError, FileNotFoundError):
            shutil.rmtree(d, ignore_errors=True)
        except OSError:
            continue


def unix_endpoint(path: Path | str) -> str:
    """The Zenoh endpoint of a Unix stream socket at ``path``."""
    return f"unixsock-stream/{path}"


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
    if all(is_local_endpoint(e) for e in [*(connect or ()), *(listen or ())]):
        c.insert_json5("transport/link/tx/lease", str(int(LOCAL_LEASE_S * 1e3)))
    for path, value in (extra or {}).items():
        c.insert_json5(path, json.dumps(value))
    return c


def is_local_endpoint(endpoint: str) -> bool:
    """True for a Unix socket, pipe or shared memory, or a loopback address
    (``tcp/127.0.0.1:7447``, ``[::1]``, ``localhost``; metadata after ``?`` or ``#`` aside):
    a link through it cannot leave this machine."""
    proto, _, addr = endpoint.partition("/")
    if proto in ("unixsock-stream", "unixpipe", "shm"):
        return True
    host = addr.split("?")[0].split("#")[0].rsplit(":", 1)[0].strip("[]")
    return host == "localhost" or host == "::1" or host.startswith("127.")


def open_session(mode: str = "client", connect: list[str] | None = None,
                 listen: list[str] | None = None, extra: dict | None = None):
    import zenoh

    return zenoh.open(make_config(mode, connect, listen, extra))

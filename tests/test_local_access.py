"""Who can reach a run on one machine (issue 17, "safe by default on one machine"): a default
run listens on no TCP or UDP port at all; its router and its nodes talk over Unix sockets in a
directory only the run's user can enter, which the run removes at its end; a process of another
user cannot connect to any of them (so can neither read nor inject nor end a stream), while
the run's own user connects to each and reads the data through Zenoh (so the refusal is the
permissions, not a broken probe)."""

import json
import os
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, wait_for
from test_runtime import chain

PROBE = Path(__file__).with_name("zenoh_probe.py")


def _sockets_of(pids):
    """Inodes of the sockets the processes ``pids`` hold."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                try:
                    target = os.readlink(f"/proc/{pid}/fd/{fd}")
                except OSError:
                    continue
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    return inodes


def _inet_bound(inodes):
    """(protocol, local address hex) of the TCP listeners and UDP sockets among ``inodes``."""
    found = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        try:
            lines = open(f"/proc/net/{proto}").read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            local, state, inode = f[1], f[3], f[9]
            if inode in inodes and (proto.startswith("udp") or state == "0A"):
                found.append((proto, local))
    return found


def _unix_paths(inodes):
    """Paths of the bound Unix sockets among ``inodes`` (/proc/net/unix)."""
    paths = set()
    for line in open("/proc/net/unix").read().splitlines()[1:]:
        f = line.split()
        if len(f) >= 8 and f[6] in inodes and f[7].startswith("/"):
            paths.add(f[7])
    return paths


def _pids_of(run):
    pids = [run.proc.pid] + [n["pid"] for n in run.nodes().values() if n["pid"]]
    children = []
    for pid in list(pids):
        try:
            children += [int(c) for c in open(f"/proc/{pid}/task/{pid}/children").read().split()]
        except OSError:
            pass
    return set(pids + children)


def _probe(endpoint, tmp_path, name):
    """Run tests/zenoh_probe.py (a Zenoh client subscribing to the run's IMU) as this user;
    its JSON."""
    ready, stop = tmp_path / f"{name}.ready", tmp_path / f"{name}.stop"
    spec = {"connect": [endpoint], "subscribe": ["imuflow/t/synth/imu"],
            "ready": str(ready), "stop": str(stop), "timeout_s": 60}
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, str(PROBE), json.dumps(spec)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: ready.exists() or proc.poll() is not None, 60, f"the {name} probe")
        if ready.exists():
            time.sleep(1.0)   # a connected probe receives about 20 batches meanwhile
        stop.write_text("stop")
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    return json.loads(out.strip().splitlines()[-1]), err


def _connect_as(uid, gid, paths):
    """Try to connect to each Unix socket of ``paths`` from a forked child running as
    ``uid``/``gid``: {path: "connected" or the error}. (A fork, not a new interpreter: the
    venv's Python may sit where that user cannot read.)"""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            os.close(r)
            os.setgroups([])
            os.setgid(gid)
            os.setuid(uid)
            res = {}
            for p in paths:
                try:
                    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                        s.settimeout(5)
                        s.connect(p)
                    res[p] = "connected"
                except OSError as e:
                    res[p] = f"{type(e).__name__}: {e.strerror}"
            os.write(w, json.dumps(res).encode())
        finally:
            os._exit(0)
    os.close(w)
    data = b""
    while chunk := os.read(r, 65536):
        data += chunk
    os.close(r)
    os.waitpid(pid, 0)
    return json.loads(data)


@pytest.mark.skipif(not os.path.exists("/proc/net/unix"), reason="needs Linux /proc/net")
def test_a_default_run_listens_only_on_private_unix_sockets(pipeline_run):
    run = pipeline_run(chain(duration_s=0.0, rate=200, batch=10, realtime=True, hops=1))
    with run:
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 100, what="data at the sink")
        inodes = _sockets_of(_pids_of(run))
        inet, unix = _inet_bound(inodes), _unix_paths(inodes)
        # every Unix socket in a directory only this user can enter (Zenoh's, and the
        # multiprocessing fork server's, which also asks an authentication key)
        private = {p: os.stat(Path(p).parent) for p in unix}
        endpoint = json.loads((run.run_dir / "router.json").read_text())["endpoint"]
        run.proc.send_signal(signal.SIGINT)
        code, out = run.wait()
    assert code == 0, out
    assert not inet, f"a default run listens on IP sockets: {inet}"
    socket_dir = Path(endpoint.removeprefix("unixsock-stream/")).parent
    assert endpoint.startswith("unixsock-stream/"), endpoint
    # the router and every node's peer socket (synth, hop1, sink, the recorder)
    zenoh_sockets = {p for p in unix if Path(p).parent == socket_dir}
    assert len(zenoh_sockets) >= 5, (socket_dir, unix)
    for p, st in private.items():
        assert st.st_uid == os.getuid() and stat.S_IMODE(st.st_mode) == 0o700, (p, oct(st.st_mode))
    assert not socket_dir.exists(), "the run's socket directory outlived the run"
    base = socket_dir.parent
    st = os.stat(base)
    assert st.st_uid == os.getuid() and stat.S_IMODE(st.st_mode) == 0o700, oct(st.st_mode)


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to try the sockets as user nobody")
def test_another_user_cannot_connect_but_the_runs_own_user_reads(pipeline_run, tmp_path):
    import pwd

    nobody = pwd.getpwnam("nobody")
    run = pipeline_run(chain(duration_s=0.0, rate=200, batch=10, realtime=True, hops=1))
    with run:
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 100, what="data at the sink")
        endpoint = json.loads((run.run_dir / "router.json").read_text())["endpoint"]
        socket_dir = Path(endpoint.removeprefix("unixsock-stream/")).parent
        sockets = sorted(str(p) for p in socket_dir.glob("*.sock"))
        as_nobody = _connect_as(nobody.pw_uid, nobody.pw_gid, sockets)
        as_owner = _connect_as(os.getuid(), os.getgid(), sockets)
        own, _ = _probe(endpoint, tmp_path, "own")
        before = run.latest["sink"].counters["samples_in"]
        run.wait_status("sink", lambda st: st.counters["samples_in"] > before + 100,
                        what="the sink going on after the probes")
        run.proc.send_signal(signal.SIGINT)
        code, out = run.wait()
    assert code == 0, out
    assert len(sockets) >= 5, sockets           # the router, synth, hop1, sink, the recorder
    assert all(v.startswith("PermissionError") for v in as_nobody.values()), as_nobody
    assert all(v == "connected" for v in as_owner.values()), as_owner
    assert own["opened"] and own["received"].get("imuflow/t/synth/imu", 0) > 0, own
    sink = run.summary()["nodes"]["sink"]["counters"]
    assert sink["decode_errors"] == 0 and sink["gaps"] == 0, sink


def test_socket_directories_of_gone_runs_are_removed_and_live_ones_kept(tmp_path):
    from imuflow.runtime.transport import _remove_stale

    old = time.time() - 3600
    dirs = {}
    for name in ("gone", "live", "young", "empty"):
        d = tmp_path / f"run-{name}"
        d.mkdir()
        dirs[name] = d
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(str(dirs["live"] / "router.sock"))
    listener.listen()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as gone:
        gone.bind(str(dirs["gone"] / "router.sock"))     # bound, nobody accepting: a dead run
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as young:
        young.bind(str(dirs["young"] / "router.sock"))
    for name in ("gone", "live", "empty"):
        os.utime(dirs[name], (old, old))
    try:
        _remove_stale(tmp_path)
    finally:
        listener.close()
    assert not dirs["gone"].exists() and not dirs["empty"].exists()
    assert dirs["live"].exists() and dirs["young"].exists()

"""The runner: ``imuflow run pipeline.yaml``.

It checks the graph, hosts the Zenoh router on loopback (multicast scouting off), starts every
node as its own process (non-sources first, sources once every other node's liveliness token is
seen, so no message is put before its route exists), supervises them (restart policy with
backoff, a synthetic end-of-stream for a node that failed for good so that the rest drains),
ends a finite run when every node has finished, and on SIGINT/SIGTERM stops the sources first,
lets the rest drain, then closes recorders and Rerun sinks, so every file is complete.

Python services run in processes forked from a fork server that has imported the heavy modules
once (``numpy``, ``zenoh``, ``rerun``, ``scipy.signal``, ``pywt``): that is what lets six nodes be
ready in a few seconds on two cores. Command services (any language) run as subprocesses and
get their configuration as JSON in ``IMUFLOW_NODE_CONFIG``.
"""

from __future__ import annotations

import json
import multiprocessing
import multiprocessing.connection
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path

from imuflow.errors import EXIT_USER_ERROR
from imuflow.runtime import deploy, transport
from imuflow.runtime.graph import NodeSpec, Pipeline
from imuflow.manifest import redact, resolve
from imuflow.runtime.eos import eos_tag, new_run_key
from imuflow.runtime.node import NodeConfig
from imuflow.runtime.watchdog import Watchdog

PRELOAD = ["numpy", "zenoh", "yaml", "imuflow.runtime.node", "imuflow.msg.codec"]
"""What the fork server imports for every pipeline; :func:`preload_for` adds the rest."""
READY_TIMEOUT_S = 120.0   # generous: a busy 2-core machine
DRAIN_TIMEOUT_S = 30.0
TERM_GRACE_S = 5.0

_CTX = None
# many single-threaded processes on few cores: BLAS threads would only fight each other
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


def preload_for(pipe: Pipeline, rerun: bool) -> list[str]:
    """The modules the fork server imports once, before it forks this pipeline's nodes.

    :data:`PRELOAD`, rerun-sdk when the nodes log to Rerun, and the library module of each
    stage in the pipeline (its manifest's ``stage``: scipy.signal, PyWavelets, numba come with
    the stages that use them). A node then starts with them imported, its pages shared with
    the fork server; a module no node uses is not imported at all (rerun-sdk 1.3 CPU s,
    scipy.signal and PyWavelets about 1.8 s: most of a small pipeline's start).
    ``IMUFLOW_PRELOAD=mod1,mod2`` replaces the list.
    """
    env = os.environ.get("IMUFLOW_PRELOAD")
    if env is not None:
        return [m for m in env.split(",") if m]
    mods = list(PRELOAD) + (["rerun"] if rerun else [])
    for spec in pipe.nodes.values():
        stage = spec.manifest.stage
        module = stage.partition(":")[0] if isinstance(stage, str) else ""
        if module and module not in mods:
            mods.append(module)
    return mods


def _context(preload: list[str] | None = None):
    """The forkserver context; the first call starts it with ``preload`` imported."""
    global _CTX
    if _CTX is None:
        _CTX = multiprocessing.get_context("forkserver")
        # first: the fork server ends with the runner, whatever else it loads
        _CTX.set_forkserver_preload(["imuflow.runtime.forkserver_init", *(preload or PRELOAD)])
    return _CTX


@dataclass
class NodeProc:
    spec: NodeSpec
    config: NodeConfig
    log_path: Path
    proc: object = None           # multiprocessing.Process or subprocess.Popen
    incarnation: int = 0
    state: str = "pending"        # pending, running, finished, failed, stopped
    restart_at: float | None = None
    exit_codes: list = field(default_factory=list)
    pid: int | None = None
    ended_at: float | None = None  # time.monotonic() when its last process was seen gone
    watchdog: list = field(default_factory=list)  # what the watchdog saw: {t_s, reason, action}

    @property
    def alive(self) -> bool:
        if self.proc is None:
            return False
        if isinstance(self.proc, subprocess.Popen):
            return self.proc.poll() is None
        return self.proc.is_alive()

    def exitcode(self):
        if isinstance(self.proc, subprocess.Popen):
            return self.proc.poll()
        return self.proc.exitcode

    def signal(self, sig) -> None:
        if self.alive and self.pid:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass


def new_run_id(name: str) -> str:
    return f"{datetime.now().strftime('%Y%m%d-%H%M%S')}-{name}-{os.getpid() % 10000:04d}"


class Runner:
    """Runs one pipeline to its end. See the module docstring.

    Parameters
    ----------
    pipe : the checked pipeline
    out_dir : template of the run folder (``{run}`` is replaced by the run id)
    rerun_mode : "save" (default), "spawn" (start a viewer), "connect", or "off"
    rerun_url : the viewer's gRPC URL for "connect"
    console : print node log lines prefixed with the node id
    """

    def __init__(self, pipe: Pipeline, out_dir: str | None = None, rerun_mode: str | None = None,
                 rerun_url: str | None = None, console: bool = True, run_id: str | None = None,
                 drain_timeout_s: float = DRAIN_TIMEOUT_S, quiet: bool = False,
                 timeout_s: float | None = None):
        self.pipe = pipe
        self.run_id = run_id or new_run_id(pipe.name)
        rr_cfg = pipe.rerun or {}
        save = rr_cfg.get("save", "recordings/runs/{run}/pipeline.rrd")
        template = out_dir or str(Path(save).parent)
        self.run_dir = Path(template.replace("{run}", self.run_id)).resolve()
        self.rrd_path = self.run_dir / Path(save).name if out_dir else \
            Path(save.replace("{run}", self.run_id)).resolve()
        if rerun_mode is None:
            if rr_cfg.get("enabled") is False:
                rerun_mode = "off"
            elif rr_cfg.get("connect"):
                rerun_mode, rerun_url = "connect", rr_cfg["connect"]
            elif rr_cfg.get("spawn"):
                rerun_mode = "spawn"
            else:
                rerun_mode = "save"
        self.rerun_mode = rerun_mode
        self.rerun_url = rerun_url or "rerun+http://127.0.0.1:9876/proxy"
        self.console = console
        self.out_dir = out_dir
        self.quiet = quiet
        self.drain_timeout_s = drain_timeout_s
        self.procs: dict[str, NodeProc] = {}
        self.eos_key = new_run_key()   # signs every end-of-stream of this run (runtime/eos.py)
        self.run_statuses: dict[str, dict] = {}      # node -> incarnation -> its last status
        self.stop_requested = 0
        self.t_stop: float | None = None   # time.monotonic() of the first stop request
        self.failed: list[str] = []
        self._lock = threading.Lock()
        self._tails: dict[str, int] = {}
        self.router_endpoint = None
        self.socket_dir: Path | None = None   # the run's private Unix sockets (transport.py)
        self._sockets = 0
        self.node_extra: dict = {}          # Zenoh config the nodes add (the host's auth)
        self.alive: set[str] = set()
        self._eos_sent: set = set()
        self.session = None
        self.record_path: Path | None = None
        self.t_start = time.monotonic()
        self.t_ready: float | None = None
        self.summary: dict | None = None   # what summary.json holds, once the run has ended
        self.timeout_s = timeout_s if timeout_s is not None else pipe.timeout_s
        self.timed_out = False
        self.watchdog = Watchdog()
        self._hung: dict[str, float] = {}   # node -> monotonic time the watchdog first said so
        self._killed: dict[str, int] = {}   # node -> the incarnation the watchdog killed last
        self._next_watch = 0.0
        self.file_errors: dict[str, str] = {}   # run-folder file -> why it could not be written

    # -- set-up ---------------------------------------------------------------------------
    def _zenoh(self):
        z = self.pipe.zenoh or {}
        host = self.pipe.hosts.get(self.pipe.host) if self.pipe.host else None
        # the nodes present the host's user and password to its router, and, being peers
        # that link to each other, check each other's against the same dictionary
        self.node_extra = {k: v for k, v in deploy.security_config(host, router=True).items()
                           if "/auth/" in k or k == deploy.DROP_WAIT_KEY} if host else {}
        # the run's private Unix sockets: the router's (unless zenoh.listen names endpoints)
        # and each peer node's, in a directory only this user can enter
        self.socket_dir = transport.private_socket_dir()
        private = [transport.unix_endpoint(self.socket_dir / "router.sock")]
        if host is not None:
            # the nodes join on the private socket; the host's own endpoints are for the others
            listen = [*(z.get("listen") or private), *host.listen]
            connect = [*(z.get("connect") or []), *host.connect]
            for w in deploy.warnings(self.pipe, host.name):
                self._say("runner", "warning: " + w)
            self.session = transport.open_session("router", connect, listen,
                                                  deploy.router_config(self.pipe, host.name))
            self.node_connect = listen[:1]
        elif z.get("router", True):
            listen = z.get("listen") or private
            self.session = transport.open_session("router", z.get("connect"), listen)
            local = [e for e in listen if "0.0.0.0" not in e] or \
                [e.replace("0.0.0.0", "127.0.0.1") for e in listen]
            # the nodes join this router only; it links to the others (zenoh.connect). A
            # node linked to two routers that are linked to each other got a split run's
            # messages twice (two paths through the network)
            self.node_connect = local[:1]
        else:
            self.node_connect = list(z.get("connect") or [])
            if not self.node_connect:
                raise ValueError("zenoh.router is false: give zenoh.connect endpoints to join")
            self.session = transport.open_session("client", self.node_connect)
        self.node_mode = z.get("mode", os.environ.get("IMUFLOW_NODE_MODE", "peer"))
        if host is not None and host.auth and "mode" not in z:
            # peers with user/password sometimes failed to link to each other (a node then
            # got nothing, seen with the recorder): clients all go through the router
            self.node_mode = "client"
        self._write_run_file("router.json", json.dumps({"endpoint": self.node_connect[0]}))
        if host is None:
            self._status_subs = [self.session.declare_subscriber(
                transport.status_key(self.pipe.name, "*"), self._on_status)]
        else:
            # a part of a split pipeline subscribes to its own nodes' statuses only: all of
            # them would cross the links (a fleet's ground sent every vehicle the statuses of
            # every other vehicle's nodes)
            self._status_subs = [self.session.declare_subscriber(
                transport.status_key(self.pipe.name, nid), self._on_status)
                for nid in self.pipe.nodes]
        import zenoh

        prefix = transport.liveliness_key(self.pipe.name, "")

        def on_token(sample):
            name = str(sample.key_expr)[len(prefix):]
            with self._lock:
                if sample.kind == zenoh.SampleKind.PUT:
                    self.alive.add(name)
                else:
                    self.alive.discard(name)

        self._live_sub = self.session.liveliness().declare_subscriber(prefix + "*", on_token,
                                                                      history=True)

    def _on_status(self, sample) -> None:
        from imuflow.v1 import status_pb2

        try:
            st = status_pb2.NodeStatus.FromString(sample.payload.to_bytes())
        except Exception:
            return
        with self._lock:
            self.run_statuses.setdefault(st.node, {})[st.header.incarnation] = st
        self.watchdog.observe(st)

    def latest_status(self, nid: str):
        """The last status of the node's latest run, or None."""
        with self._lock:
            runs = self.run_statuses.get(nid)
            return runs[max(runs)] if runs else None

    def _add_recorder(self) -> None:
        rec = self.pipe.record
        if not rec:
            return
        import fnmatch

        from imuflow.runtime.graph import NodeSpec

        manifest = resolve("recorder")
        patterns = rec.get("topics") or ["**"]
        inputs = {}
        for n in self.pipe.nodes.values():
            for out in n.manifest.outputs:
                topic = f"{n.id}/{out}"
                if any(p == "**" or fnmatch.fnmatch(topic, p) for p in patterns):
                    inputs[f"{n.id}.{out}"] = (n.id, out)
        path = rec.get("path", "recordings/runs/{run}/topics.mcap").replace("{run}", self.run_id)
        # --out moves the whole run, the recording included
        self.record_path = (self.run_dir / Path(path).name) if self.out_dir else Path(path).resolve()
        params = manifest.defaults()
        params.update({"path": str(self.record_path)})
        for k in ("rotate_mb", "rotate_s", "foxglove"):
            if k in rec:
                params[k] = rec[k]
        rid = self.recorder_id()
        # restarted, it records into a new file beside the first (services/recorder)
        self.pipe.nodes[rid] = NodeSpec(rid, "recorder", manifest, params, inputs)

    def recorder_id(self) -> str:
        """The node id of the run's recorder: ``record``, unless the pipeline has a node of
        that name or this run is part of a split one (``--only``: another part's recorder runs
        on the same network, and two nodes of one id would mix their statuses and liveliness)."""
        if self.pipe.only is None and "record" not in self.pipe.nodes:
            return "record"
        return f"record-{os.getpid()}"

    def _config(self, spec: NodeSpec, incarnation: int) -> NodeConfig:
        pipe = self.pipe
        inputs = {}
        for name, (src, out) in spec.inputs.items():
            schema = (spec.manifest.inputs[name].schema if name in spec.manifest.inputs
                      else spec.input_schemas.get(name) or pipe.nodes[src].manifest.outputs[out].schema)
            publisher = pipe.nodes.get(src)
            # only a publisher this runner starts shares its end-of-stream key
            verify = publisher is not None and not publisher.manifest.is_command and \
                not spec.manifest.is_command
            here = pipe.host is None or pipe.host_of(src) in (pipe.host, None)
            key = pipe.key(src, out) if here else \
                deploy.link_key(pipe.name, pipe.host, src, out)   # from another host
            inputs[name] = {"key": key, "schema": schema, "verify_eos": verify,
                            "from": f"{src}/{out}", "link": not here}
            if not here:
                # the ground watches its vehicle: the publisher's liveliness and status
                inputs[name]["remote"] = {
                    "host": pipe.host_of(src), "node": src, "output": out,
                    "token": transport.liveliness_key(pipe.name, src),
                    "status": transport.status_key(pipe.name, src),
                    "timeout_s": pipe.hosts[pipe.host].link_timeout_s}
        outputs = {out: {"key": pipe.key(spec.id, out), "schema": port.schema,
                         "consumers": len(pipe.consumers(spec.id, out)),
                         "consumer_nodes": sorted({n for n, _ in pipe.consumers(spec.id, out)}),
                         **self._qos(spec.id, out)}
                   for out, port in spec.manifest.outputs.items()}
        if self.rerun_mode == "save":
            rerun = {"mode": "save", "path": str(self.run_dir / "rerun" / f"{spec.id}.{incarnation}.rrd")}
        elif self.rerun_mode in ("spawn", "connect"):
            rerun = {"mode": "connect", "url": self.rerun_url}
        else:
            rerun = {"mode": "off"}
        entry = spec.manifest.entry
        if isinstance(entry, str) and spec.manifest.folder is not None:
            file_part, _, attr = entry.partition(":")
            entry = f"{spec.manifest.folder / file_part}:{attr}"
        return NodeConfig(pipeline=pipe.name, node=spec.id, service=spec.service,
                          service_name=spec.manifest.name, params=spec.params, inputs=inputs,
                          outputs=outputs, run_id=self.run_id, run_dir=str(self.run_dir),
                          zenoh_mode=self.node_mode, zenoh_connect=self.node_connect,
                          zenoh_listen=self._node_listen(), rerun=rerun,
                          incarnation=incarnation, source=spec.is_source,
                          entry=entry, secrets=spec.manifest.secrets, eos_key=self.eos_key,
                          zenoh_extra=self.node_extra, deployed=pipe.host is not None,
                          host=(pipe.host_of(spec.id) or "") if pipe.hosts else "")

    def _node_listen(self) -> list | None:
        """Where a peer node listens for the other peers: a socket of its own in the run's
        private directory (a new one per incarnation)."""
        if self.node_mode != "peer" or self.socket_dir is None:
            return None
        self._sockets += 1
        return [transport.unix_endpoint(self.socket_dir / f"{self._sockets}.sock")]

    def _qos(self, nid: str, out: str) -> dict:
        """An output's publisher QoS (of its edges on this host) and its links to the other
        hosts that consume it, each with that host's QoS (runtime/deploy.py)."""
        pipe = self.pipe
        deployed = pipe.host is not None
        local = [(n, i) for n, i in pipe.consumers(nid, out)]
        qos = pipe.edge_qos(*local[0], deployed=deployed) if local else \
            (pipe.qos_defaults.get("local") or deploy.DEFAULT_QOS["local"])
        links = []
        if deployed:
            remote: dict[str, list] = {}
            for n in pipe.graph.values():
                for i, src in n.inputs.items():
                    h = pipe.host_of(n.id)
                    if src == (nid, out) and h != pipe.host:
                        remote.setdefault(h, []).append((n.id, i))
            links = [{"host": h, "key": deploy.link_key(pipe.name, h, nid, out),
                      "qos": asdict(pipe.edge_qos(*edges[0])),
                      # the publishing host's setting, as the pipelines write it (a vehicle
                      # says how long it waits for its ground); it took the consumers' host's
                      "wait_s": pipe.hosts[pipe.host].link_wait_s,
                      "consumer_nodes": sorted({n for n, _ in edges})}
                     for h, edges in sorted(remote.items())]
        return {"qos": asdict(qos), "links": links}

    def _spawn(self, np_: NodeProc) -> None:
        np_.config = self._config(np_.spec, np_.incarnation)
        cfg = np_.config.to_json()
        if np_.spec.manifest.is_command:
            cmd = list(np_.spec.manifest.entry["command"])
            folder = np_.spec.manifest.folder
            if folder is not None and cmd and not os.path.isabs(cmd[0]) and (folder / cmd[0]).exists():
                cmd[0] = str(folder / cmd[0])
            env = dict(os.environ, IMUFLOW_NODE_CONFIG=cfg)
            log = open(np_.log_path, "ab")
            # through the lifeline: the command ends with the runner, as the forked nodes do
            cmd = [sys.executable, "-P", "-m", "imuflow.runtime.lifeline", *cmd]
            np_.proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                        stdin=subprocess.DEVNULL, cwd=folder or None,
                                        start_new_session=True)
            log.close()
        else:
            from imuflow.runtime.node import child_main

            ctx = _context(preload_for(self.pipe, self.rerun_mode != "off"))
            np_.proc = ctx.Process(target=child_main, args=(cfg, str(np_.log_path)),
                                          name=f"imuflow-{np_.spec.id}", daemon=False)
            np_.proc.start()
        np_.pid = np_.proc.pid
        np_.state = "running"
        self._write_pids()

    def _write_pids(self) -> None:
        data = {nid: {"pid": p.pid, "incarnation": p.incarnation, "state": p.state}
                for nid, p in self.procs.items()}
        self._write_run_file("nodes.json", json.dumps(data, indent=1))

    def _write_run_file(self, name: str, text: str) -> bool:
        """Write one of the run folder's own files whole (through a temporary file and a
        rename); on a full disk say so once per file and go on: the nodes matter more."""
        tmp = self.run_dir / f"{name}.tmp"
        try:
            tmp.write_text(text)
            tmp.replace(self.run_dir / name)
            return True
        except OSError as e:
            if name not in self.file_errors:
                self.file_errors[name] = str(e)
                self._say("runner", f"cannot write {self.run_dir / name}: {e.strerror or e}; "
                                    "the run goes on")
            try:
                tmp.unlink(missing_ok=True)
            except OSError:
                pass
            return False

    def _wait_live(self, ids: list[str], timeout: float) -> None:
        """Block until every node in ``ids`` has declared its liveliness token."""
        if not ids:
            return             # e.g. a pipeline of one source: nobody to wait for
        want = set(ids)
        seen: set[str] = set()
        ev = threading.Event()
        prefix = transport.liveliness_key(self.pipe.name, "")
        import zenoh

        def on_token(sample):
            if sample.kind == zenoh.SampleKind.PUT:
                seen.add(str(sample.key_expr)[len(prefix):])
                if want <= seen:
                    ev.set()

        sub = self.session.liveliness().declare_subscriber(prefix + "*", on_token, history=True)
        deadline = time.monotonic() + timeout
        try:
            while not ev.wait(0.05):
                self._supervise_once(starting=True)
                dead = [i for i in ids if self.procs[i].state == "failed"]
                if dead:
                    raise RuntimeError(f"node(s) {', '.join(dead)} failed during start-up")
                if self.stop_requested:
                    return
                if time.monotonic() > deadline:
                    missing = sorted(want - seen)
                    raise RuntimeError(f"node(s) {', '.join(missing)} not ready after {timeout:.0f} s")
        finally:
            sub.undeclare()

    # -- supervision ----------------------------------------------------------------------
    def _supervise_once(self, starting: bool = False) -> None:
        now = time.monotonic()
        for nid, p in self.procs.items():
            if p.state == "running" and not p.alive:
                code = p.exitcode()
                p.exit_codes.append(code)
                p.ended_at = now
                policy = p.spec.restart
                if code == 0 and not (policy == "always" and not self.stop_requested):
                    p.state = "finished"
                    # it may have come back and finished between two of the watchdog's
                    # rounds (a stopped stage resumed drains what waited for it in a moment)
                    self._recovered(nid, now, ", and finished")
                elif self.stop_requested or policy == "never" or code == EXIT_USER_ERROR or \
                        (policy in ("on-failure", "always") and p.incarnation >= p.spec.max_restarts):
                    p.state = "failed" if code != 0 else "finished"
                    if code != 0:
                        self._gave_up(p, code)
                else:
                    delay = p.spec.backoff_s * (2 ** p.incarnation)
                    self._say(nid, f"exited with code {code}; restarting in {delay:.1f} s "
                                   f"({p.incarnation + 1}/{p.spec.max_restarts})")
                    p.state = "restarting"
                    p.restart_at = now + delay
                self._write_pids()
            elif p.state == "restarting" and now >= (p.restart_at or 0):
                p.incarnation += 1
                self._spawn(p)

    def _eos_for_restarted(self) -> None:
        """A consumer restarted after an upstream node finished would wait forever for the
        end-of-stream it missed: once it is live again, send it on the upstream's behalf."""
        for p in self.procs.values():
            if p.state != "running" or p.incarnation == 0:
                continue
            with self._lock:
                live = p.spec.id in self.alive
            if not live:
                continue
            for src, out in p.spec.inputs.values():
                u = self.procs.get(src)
                if u is None or u.state not in ("finished", "failed") or \
                        (src, out, p.spec.id, p.incarnation) in self._eos_sent:
                    continue
                self._eos_sent.add((src, out, p.spec.id, p.incarnation))
                self._put_eos(u, out, f"{src} ended before {p.spec.id} restarted")

    def _put_eos(self, p: NodeProc, out: str, reason: str) -> None:
        from imuflow.msg.codec import SCHEMA_VERSION, Header, codec
        from imuflow.runtime.node import RUNNER_EOS_SEQ

        spec = p.config.outputs[out]
        h = Header(schema_version=SCHEMA_VERSION, node=p.spec.id, incarnation=p.incarnation,
                   seq=RUNNER_EOS_SEQ, publish_time_ns=time.time_ns())
        tag = eos_tag(self.eos_key, spec["key"], p.incarnation)
        payload = codec(spec["schema"]).encode_eos(h, reason, 0, 0, tag=tag)
        for key in [spec["key"], *(link["key"] for link in spec.get("links", ()))]:
            self.session.put(key, payload)

    def _gave_up(self, p: NodeProc, code) -> None:
        self.failed.append(p.spec.id)
        with self._lock:
            st = self.run_statuses.get(p.spec.id, {}).get(p.incarnation)
        error = st.last_error if st is not None else ""
        self._say(p.spec.id, f"failed for good (exit code {code})" +
                  (f": {error}" if error else "") + "; last log lines:")
        for line in _tail(p.log_path, 15) or ["(the log is empty)"]:
            self._say(p.spec.id, "  " + line)
        # downstream must not wait forever for this node's end-of-stream
        for out in p.config.outputs:
            self._put_eos(p, out, f"error: node {p.spec.id} failed")

    # -- console --------------------------------------------------------------------------
    def _say(self, nid: str, line: str) -> None:
        if not self.quiet:
            print(f"[{nid:>8}] {line}", flush=True)

    def _tail_logs(self) -> None:
        for nid, p in list(self.procs.items()):
            try:
                with open(p.log_path, "rb") as f:
                    f.seek(self._tails.get(nid, 0))
                    data = f.read()
                    if not data:
                        continue
                    cut = data.rfind(b"\n") + 1
                    self._tails[nid] = self._tails.get(nid, 0) + cut
                    for line in data[:cut].decode(errors="replace").splitlines():
                        self._say(nid, line)
            except FileNotFoundError:
                pass

    def _console_loop(self) -> None:
        while not self._done:
            if self.console:
                self._tail_logs()
            time.sleep(0.2)
        if self.console:
            self._tail_logs()

    # -- main -----------------------------------------------------------------------------
    def run(self) -> int:
        """Run to the end; return the exit status (0 ok, 1 a node failed for good)."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "logs").mkdir(exist_ok=True)
        self._add_recorder()
        self._write_run_file("pipeline.json", json.dumps(
            {"name": self.pipe.name, "file": str(self.pipe.path), "run_id": self.run_id,
             "nodes": {n.id: {"service": n.service,
                              "params": redact(n.params, n.manifest.secrets),
                              "inputs": {k: "/".join(v) for k, v in n.inputs.items()}}
                       for n in self.pipe.nodes.values()}}, indent=1, default=str))
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self._done = False
        console = threading.Thread(target=self._console_loop, daemon=True)
        console.start()
        viewer = None
        try:
            if self.rerun_mode == "spawn":
                viewer = self._spawn_viewer()
            self._zenoh()
            for spec in self.pipe.nodes.values():
                self.procs[spec.id] = NodeProc(spec, None, self.run_dir / "logs" / f"{spec.id}.log")
            others = [nid for nid, p in self.procs.items() if not p.spec.is_source]
            sources = [nid for nid, p in self.procs.items() if p.spec.is_source]
            for nid in others:
                self._spawn(self.procs[nid])
            self._wait_live(others, READY_TIMEOUT_S)
            for nid in sources:
                self._spawn(self.procs[nid])
            self._wait_live(sources, READY_TIMEOUT_S)
            self.t_ready = time.monotonic()
            self._say("runner", f"{len(self.procs)} nodes ready in {self.t_ready - self.t_start:.2f} s "
                                f"(run {self.run_id})")
            self._loop()
        except RuntimeError as e:
            self._say("runner", f"error: {e}")
            self.failed.append("runner")
            self._stop_all()
        finally:
            self._done = True
            console.join(timeout=2)
            for s, h in old.items():
                signal.signal(s, h)
            self._finish_files()
            if self.session is not None:
                self.session.close()
            if self.socket_dir is not None:
                shutil.rmtree(self.socket_dir, ignore_errors=True)
            if viewer is not None:
                self._say("runner", "the viewer stays open; close it when done")
        return 1 if self.failed else 0

    def _loop(self) -> None:
        sentinel_timeout = 0.05
        drain_deadline = None
        while True:
            self._supervise_once()
            self._eos_for_restarted()
            self._watch()
            if all(p.state in ("finished", "failed") for p in self.procs.values()):
                if self.t_stop is not None:
                    last = max(self.procs.values(), key=lambda p: p.ended_at or 0.0)
                    self._say("runner", f"drained in {time.monotonic() - self.t_stop:.2f} s "
                                        f"(last to end: {last.spec.id})")
                return
            if self.stop_requested:
                if drain_deadline is None:
                    drain_deadline = time.monotonic() + self.drain_timeout_s
                    for p in self.procs.values():
                        # roots of the running graph: sources, and nodes fed only from
                        # elsewhere on the network (--only, imuflow record)
                        if not any(src in self.procs for src, _ in p.spec.inputs.values()):
                            p.signal(signal.SIGTERM)
                        if p.state == "restarting":
                            p.state = "stopped"
                elif time.monotonic() > drain_deadline or self.stop_requested > 1:
                    self._say("runner", "drain timed out; stopping every node")
                    self._stop_all()
                    return
            sentinels = [p.proc.sentinel for p in self.procs.values()
                         if p.alive and hasattr(p.proc, "sentinel")]
            if sentinels:
                multiprocessing.connection.wait(sentinels, timeout=sentinel_timeout)
            else:
                time.sleep(sentinel_timeout)

    def _watch(self) -> None:
        """The watchdog's round (four times a second) and the run's timeout: a node that is
        silent or stuck (:mod:`imuflow.runtime.watchdog`) is reported once per episode and,
        once the finding is confirmed (stopped, or so for long enough) and where its restart
        policy allows, killed so that the supervision restarts it."""
        now = time.monotonic()
        if now < self._next_watch:
            return
        self._next_watch = now + 0.25
        if self.timeout_s and not self.stop_requested and now - self.t_start > self.timeout_s:
            self._say("runner", f"the run's timeout of {self.timeout_s:g} s is reached: stopping "
                                "(sources first, then the rest drains)")
            self.timed_out = True
            self.failed.append("timeout")
            self._on_signal(signal.SIGTERM, None)
        if self.t_ready is None:
            return
        for nid, p in self.procs.items():
            finding = self.watchdog.verdict(nid, p.incarnation, p.spec.watchdog_s, p.pid) \
                if p.state == "running" else None
            if finding is None:
                # the episode ends; only a running node is said to respond again (not one
                # killed and restarting, nor one that ended)
                self._recovered(nid, now, say=p.state == "running")
                continue
            first = nid not in self._hung
            if first:
                self._hung[nid] = now
            restart = finding.restart_due() and not self.stop_requested and \
                p.spec.restart != "never" and p.incarnation < p.spec.max_restarts
            if restart and self._killed.get(nid) == p.incarnation:
                continue    # killed already; a loaded machine may take a while to reap it
            if not (first or restart):
                continue
            if restart:
                action = f"killed, to be restarted by its policy (restart: {p.spec.restart})"
            elif finding.restart_due():
                action = "left running (" + ("the run is stopping" if self.stop_requested else
                                             "restart: never" if p.spec.restart == "never"
                                             else "no restarts left") + ")"
            else:
                action = (f"left running; restarted if it stays so for {finding.confirm_s:.0f} s "
                          "(of CPU, or of wall time on a machine that is not overloaded)")
            p.watchdog.append({"t_s": round(now - self.t_start, 3), "incarnation": p.incarnation,
                               "kind": finding.kind, "reason": finding.text, "action": action})
            self._say(nid, f"watchdog: {finding.text}; {action}")
            if restart:
                self._killed[nid] = p.incarnation
                p.signal(signal.SIGKILL)

    def _recovered(self, nid: str, now: float, then: str = "", say: bool = True) -> None:
        """End ``nid``'s watchdog episode, if it has one, and say that it responds again."""
        since = self._hung.pop(nid, None)
        if since is not None and say:
            self._say(nid, f"watchdog: responding again after {now - since:.1f} s{then}")

    def _stop_all(self) -> None:
        # sources first, then the rest in graph order, recorder last
        order = self.pipe.order()
        for nid in order:
            p = self.procs.get(nid)
            if p is not None:
                p.signal(signal.SIGTERM)
        deadline = time.monotonic() + TERM_GRACE_S
        while any(p.alive for p in self.procs.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        for p in self.procs.values():
            if p.alive:
                p.signal(signal.SIGKILL)
        for p in self.procs.values():
            if p.proc is not None:
                (p.proc.wait(5) if isinstance(p.proc, subprocess.Popen) else p.proc.join(5))
                if p.state in ("running", "restarting", "pending"):
                    p.state = "stopped"

    def _on_signal(self, signum, frame) -> None:
        self.stop_requested += 1
        if self.stop_requested == 1:
            self.t_stop = time.monotonic()
            self._say("runner", "stopping: sources first, then draining (Ctrl-C again to force)")

    def _spawn_viewer(self):
        exe = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
        try:
            return subprocess.Popen([exe, "--port", "9876"], stdin=subprocess.DEVNULL,
                                    start_new_session=True)
        except OSError as e:
            self._say("runner", f"cannot start the Rerun viewer ({e}); saving instead")
            self.rerun_mode = "save"
            return None

    # -- end ------------------------------------------------------------------------------
    def _finish_files(self) -> None:
        for p in self.procs.values():
            if p.proc is not None and not isinstance(p.proc, subprocess.Popen):
                p.proc.join(timeout=5)
        self._write_pids()
        # a last look for final statuses that are still in flight
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            if all(getattr(self.latest_status(n), "final", False) for n in self.procs):
                break
            time.sleep(0.02)
        if self.rerun_mode == "save":
            from imuflow.runtime import rerun_sink

            parts = sorted((self.run_dir / "rerun").glob("*.rrd"))
            blueprint = self.run_dir / "rerun" / "_blueprint.rrd"
            try:
                rerun_sink.write_blueprint(blueprint, self.pipe, self.run_id)
                parts.append(blueprint)
            except Exception as e:  # a blueprint is a convenience, the data matter
                self._say("runner", f"no blueprint: {e}")
            if parts:
                ok, message = rerun_sink.merge(parts, self.rrd_path)
                if not ok:
                    self._say("runner", f"Rerun merge failed: {message}")
                    self.failed.append("rerun")
        with self._lock:
            runs = {nid: dict(r) for nid, r in self.run_statuses.items()}
        statuses = {nid: r[max(r)] for nid, r in runs.items() if r}
        summary = {nid: {"state": p.state, "restarts": p.incarnation, "exit_codes": p.exit_codes,
                         "counters": _counters_over_runs(runs.get(nid, {})),
                         "runs": [{"incarnation": inc, "counters": dict(st.counters)}
                                  for inc, st in sorted(runs.get(nid, {}).items())]
                         if len(runs.get(nid, {})) > 1 else [],
                         "info": dict(statuses[nid].info) if nid in statuses else {},
                         "warnings": list(statuses[nid].warnings) if nid in statuses else [],
                         "last_error": statuses[nid].last_error if nid in statuses else "",
                         "watchdog": p.watchdog}
                   for nid, p in self.procs.items()}
        self.summary = (
            {"run_id": self.run_id, "pipeline": self.pipe.name,
             "ready_s": (self.t_ready - self.t_start) if self.t_ready else None,
             "wall_s": time.monotonic() - self.t_start, "failed": self.failed,
             "timeout_s": self.timeout_s, "timed_out": self.timed_out,
             "stop": None if self.t_stop is None else {
                 "files_s": time.monotonic() - self.t_stop,
                 "ended_s": {nid: round(p.ended_at - self.t_stop, 3) for nid, p in self.procs.items()
                             if p.ended_at is not None}},
             "rrd": str(self.rrd_path) if self.rerun_mode == "save" else None,
             "mcap": str(self.record_path) if self.record_path else None,
             "nodes": summary})
        self._write_run_file("summary.json", json.dumps(self.summary, indent=1))
        self.summary["file_errors"] = self.file_errors
        if not self.quiet:
            print(format_summary(self, summary), flush=True)


_GAUGES = ("restarts", "inputs_pending")   # counters that are a state, not a count


def _counters_over_runs(runs: dict) -> dict:
    """A node's counters over all its runs (incarnation -> last status): counts add up, a
    restarted node's earlier runs included (each run's last status, so a run that was killed
    lacks what it counted in its last status period); gauges are the last run's."""
    total: dict[str, int] = {}
    for inc in sorted(runs):
        for k, v in runs[inc].counters.items():
            total[k] = int(v) if k in _GAUGES else total.get(k, 0) + int(v)
    return total


def _tail(path: Path, n: int) -> list[str]:
    try:
        return path.read_text(errors="replace").splitlines()[-n:]
    except FileNotFoundError:
        return ["(no log)"]


def link_note(c: dict) -> str:
    """What a node fed from another host got across the link, and what it counted missing."""
    missing = {k: c.get(k, 0) for k in ("gap_messages", "missed_before_join", "lost_at_end")}
    text = (f"across the link: received {c.get('messages_in', 0)} message(s), counted "
            f"{sum(missing.values())} missing")
    if any(missing.values()):
        text += " (" + ", ".join(f"{k} {v}" for k, v in missing.items() if v) + ")"
    if c.get("link_losses"):
        text += (f"; link lost {c['link_losses']} time(s), back {c.get('link_recoveries', 0)} "
                 "time(s)")
    if c.get("link_timeouts"):
        text += ("; ended by link_timeout_s without the other host's end-of-stream (what it "
                 "sent after its last status that came across is unknown)")
    return text


def format_summary(runner: Runner, summary: dict) -> str:
    cols = ("messages_in", "messages_out", "samples_in", "samples_out", "gaps", "gap_samples",
            "drops", "decode_errors")
    head = f"{'node':<10} {'state':<9} {'restarts':>8} " + " ".join(f"{c:>13}" for c in cols)
    lines = ["", f"run {runner.run_id}: {runner.pipe.name}, "
                 f"{time.monotonic() - runner.t_start:.1f} s", head, "-" * len(head)]
    notes = []
    for nid, s in summary.items():
        c = s["counters"]
        lines.append(f"{nid:<10} {s['state']:<9} {s['restarts']:>8} " +
                     " ".join(f"{c.get(k, 0):>13}" for k in cols))
        for k, v in sorted(s["info"].items()):
            if k.startswith("summary"):
                notes.append(f"  {nid}: {v}")
        if any(k.startswith("link_") for k in s["info"]):
            notes.append(f"  {nid}: {link_note(c)}")
        for event in s.get("watchdog", []):
            notes.append(f"  {nid}: watchdog at {event['t_s']:.1f} s: {event['reason']}; "
                         f"{event['action']}")
    if notes:
        lines += ["", "results:"] + notes
    lines.append("")
    if runner.rerun_mode == "save":
        lines.append(f"Rerun recording: {runner.rrd_path}   (open: rerun {runner.rrd_path})")
    if runner.record_path:
        lines.append(f"MCAP recording:  {runner.record_path}")
    lines.append(f"logs:            {runner.run_dir / 'logs'}")
    for name, why in runner.file_errors.items():
        lines.append(f"not written:     {runner.run_dir / name} ({why})")
    if runner.failed:
        lines.append(f"FAILED: {', '.join(runner.failed)}")
    return "\n".join(lines)

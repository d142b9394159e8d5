"""A vehicle and a ground station in two network namespaces with a radio link between them,
healthy, shaped or lossy (issue 14): shared by tests/test_link.py and benchmarks/bench_link.py.

``radio_run(tmp, link=...)`` builds the hosts (tests/netns.py), the link (a veth pair, shaped
with ``tc ... tbf`` for a narrow one, or tests/link_relay.py for loss and delay), runs both
parts of :func:`radio_pipeline` (``imuflow run --host``) and returns what each part's summary
says, the relay's counters and the CPU time each namespace's processes used.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from netns import Lab

PORT = 7447
RELAY = Path(__file__).with_name("link_relay.py")
RADIO_ZENOH = {"transport/link/tcp/so_sndbuf": 4096, "transport/link/tx/batch_size": 4096}
"""The narrow-link settings of docs/DEPLOY.md for a raw IMU stream (1.35 kB messages): a small
kernel send buffer and small batches, so that what the link cannot carry waits in Zenoh's
queue (where DROP edges drop it) and not for seconds in the kernel's. Batches smaller than the
messages (1200 bytes: each message in two fragments) stalled the vehicle's own pipeline
(batch latency p50 1.1 s against 38 ms on a healthy link at the same time)."""
TELEMETRY_ZENOH = {"transport/link/tcp/so_sndbuf": 4096, "transport/link/tx/batch_size": 1200}
"""For decimated telemetry (125-byte messages), as pipelines/radio-57k6.yaml: a batch in one
packet. 4 kB batches (three packets at once) overflowed the radio's small queue and TCP's
recovery made the telemetry 4.6 s late (p50) against 0.57 s with 1400-byte batches."""


def radio_pipeline(vehicle_addr: str, duration_s: float = 10.0, link_timeout_s: float = 30.0,
                   zenoh_config: dict | None = None, lease_ms: int | None = None,
                   ground_input: str = "synth/imu", extra_vehicle: list | None = None,
                   latency_dir: Path | None = None) -> dict:
    """synth (200 Hz, 20 a batch, real time) -> hop1 -> sink on the vehicle; ``ground_input``
    -> hop2 -> gsink on the ground. The vehicle's sink measures the vehicle's own latency, the
    ground's across the link (one machine: one clock)."""
    zc = dict(zenoh_config or {})
    if lease_ms:
        zc["transport/link/tx/lease"] = lease_ms
    ep = f"tcp/{vehicle_addr}:{PORT}"
    extra_vehicle = extra_vehicle or []
    return {
        "name": "radio", "record": {"path": "topics.mcap", "topics": ["**"]},
        "hosts": {"vehicle": {"nodes": ["synth", "hop1", "sink", *(n["id"] for n in extra_vehicle)],
                              "listen": [ep], "insecure": True, "link_wait_s": 60,
                              **({"zenoh_config": zc} if zc else {})},
                  "ground": {"nodes": ["hop2", "gsink"], "connect": [ep], "insecure": True,
                             "link_timeout_s": link_timeout_s,
                             **({"zenoh_config": zc} if zc else {})}},
        "nodes": [{"id": "synth", "service": "source_synth",
                   "params": {"rate_hz": 200, "batch": 20, "duration_s": duration_s,
                              "realtime": True, "seed": 7}},
                  {"id": "hop1", "service": "passthrough", "inputs": {"imu": "synth/imu"}},
                  {"id": "sink", "service": "sink", "inputs": {"imu": "hop1/imu"},
                   **({"params": {"latency_file": str(latency_dir / "vehicle.npy")}}
                      if latency_dir else {})},
                  *extra_vehicle,
                  {"id": "hop2", "service": "passthrough", "inputs": {"imu": ground_input}},
                  {"id": "gsink", "service": "sink", "inputs": {"imu": "hop2/imu"},
                   **({"params": {"latency_file": str(latency_dir / "ground.npy")}}
                      if latency_dir else {})}]}


class Part:
    """One host's ``imuflow run pipeline.yaml --host H`` in its namespace."""

    def __init__(self, lab: Lab, host: str, folder: Path, doc: dict):
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "pipeline.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
        self.log = open(folder / "out.txt", "w")
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        self.proc = subprocess.Popen(
            [*lab.prefix(host), sys.executable, "-m", "imuflow", "run",
             str(folder / "pipeline.yaml"), "--host", host, "--no-rerun",
             "--out", str(folder / "run")],
            stdout=self.log, stderr=subprocess.STDOUT, cwd=folder, env=env)

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
            return -999

    def wait_running(self, node: str = "sink", timeout: float = 60) -> None:
        """Until ``node``'s log file has its first line (the part's nodes are up)."""
        log = self.folder / "run" / "logs" / f"{node}.log"
        t_end = time.monotonic() + timeout
        while not (log.exists() and log.stat().st_size) and time.monotonic() < t_end:
            time.sleep(0.05)
        assert log.exists() and log.stat().st_size, self.output()[-3000:]

    def output(self) -> str:
        self.log.flush()
        return (self.folder / "out.txt").read_text()

    def summary(self) -> dict:
        return json.loads((self.folder / "run" / "summary.json").read_text())

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.log.close()


class Relay:
    """tests/link_relay.py between two namespaces of a Lab: ``cut()``, ``restore()``,
    ``stats()``."""

    def __init__(self, lab: Lab, a: str, b: str, folder: Path, **link):
        folder.mkdir(parents=True, exist_ok=True)
        self.stats_path, ready = folder / "relay.json", folder / "relay.ready"
        self.addr = {a: "10.98.1.1", b: "10.98.1.2"}
        spec = {"a": [lab.ns[a], self.addr[a]], "b": [lab.ns[b], self.addr[b]],
                "stats": str(self.stats_path), "ready": str(ready), **link}
        self.proc = subprocess.Popen([sys.executable, str(RELAY), json.dumps(spec)],
                                     stdout=subprocess.DEVNULL, stderr=open(folder / "relay.err", "w"))
        t_end = time.monotonic() + 30
        while not ready.exists():
            if self.proc.poll() is not None or time.monotonic() > t_end:
                raise RuntimeError("the relay did not start: " + (folder / "relay.err").read_text())
            time.sleep(0.05)

    def cut(self):
        self.proc.send_signal(signal.SIGUSR1)

    def restore(self):
        self.proc.send_signal(signal.SIGUSR2)

    def stats(self) -> dict:
        return json.loads(self.stats_path.read_text())

    def close(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)


class CpuMeter:
    """CPU seconds (user + system) of the processes in each namespace, sampled while they run:
    a process's last sample is what it used (those shorter than a sample period are missed)."""

    def __init__(self, lab: Lab):
        self.lab = lab
        self.last: dict[str, dict[int, float]] = {h: {} for h in lab.ns}
        self.tick = os.sysconf("SC_CLK_TCK")

    def sample(self):
        for host, ns in self.lab.ns.items():
            pids = subprocess.run(["ip", "netns", "pids", ns], capture_output=True,
                                  text=True).stdout.split()
            for pid in pids:
                try:
                    with open(f"/proc/{pid}/stat") as f:
                        fields = f.read().rsplit(")", 1)[1].split()
                    self.last[host][int(pid)] = (int(fields[11]) + int(fields[12])) / self.tick
                except (OSError, IndexError, ValueError):
                    pass

    def seconds(self) -> dict[str, float]:
        return {h: round(sum(p.values()), 2) for h, p in self.last.items()}


_MAKING = threading.Lock()


class _Lab(Lab):
    """A Lab whose making is one at a time in this process (its probe namespace is named
    after the process)."""

    def __enter__(self):
        with _MAKING:
            return super().__enter__()


def veth_tx_bytes(lab: Lab, host: str, peer: str) -> int:
    """Bytes ``host`` has sent on its veth to ``peer`` (IP packets, headers included)."""
    r = lab.run(host, "ip", "-s", "-j", "link", "show", "dev", lab.dev[(host, peer)], timeout=30)
    return int(json.loads(r.stdout)[0]["stats64"]["tx"]["bytes"])


def shape(lab: Lab, host: str, peer: str, rate_bit: int) -> None:
    """``tc tbf`` on ``host``'s side of its veth to ``peer``: what ``host`` sends is limited to
    ``rate_bit`` bit/s (a 1600-byte bucket, 100 ms of queue: a telemetry radio's modem)."""
    r = lab.run(host, "tc", "qdisc", "add", "dev", lab.dev[(host, peer)], "root", "tbf", "rate",
                f"{rate_bit}bit", "burst", "1600", "latency", "100ms", timeout=30)
    if r.returncode != 0:
        raise RuntimeError(f"tc tbf: {r.stderr.strip()}")


def radio_run(tmp: Path, link: str = "healthy", duration_s: float = 10.0, timeout_s: float = 100,
              during=None, tag: str | None = None, **pipeline_kw) -> dict:
    """Run vehicle and ground over ``link``: "healthy" (a veth), "57k6" (the veth shaped to
    57.6 kbit/s from the vehicle), "lossy" (the relay: 10 % loss each way, 200 ms delay),
    "relay" (the relay as ``relay={loss, delay_s, rate_bps}`` says: a link to cut). The
    ground starts first; ``during(lab, relay, vehicle, ground)`` runs while both do; ``tag``
    names the namespaces apart from another run of this process.
    Returns {vehicle, ground: summary or None, codes, outputs, relay, cpu_s, wall_s}."""
    hosts = ["vehicle", "ground"]
    relayed = link in ("lossy", "relay")
    relay_spec = {"loss": 0.10, "delay_s": 0.2} if link == "lossy" else {}
    relay_spec.update(pipeline_kw.pop("relay", None) or {})
    lab = _Lab(hosts, [] if relayed else [("vehicle", "ground")])
    if tag:   # two runs side by side in one process: their own namespace names
        lab.ns = {h: f"{ns}{tag}"[:30] for h, ns in lab.ns.items()}
    with lab:
        relay = None
        if relayed:
            relay = Relay(lab, "vehicle", "ground", tmp / "relay", **relay_spec)
            v_addr = relay.addr["vehicle"]
        else:
            v_addr = lab.addr("vehicle", "ground")
            if link == "57k6":
                shape(lab, "vehicle", "ground", 57_600)
        zc = pipeline_kw.pop("zenoh_config", RADIO_ZENOH if link != "healthy" else None)
        tmp.mkdir(parents=True, exist_ok=True)
        doc = radio_pipeline(v_addr, duration_s, zenoh_config=zc, latency_dir=tmp, **pipeline_kw)
        cpu = CpuMeter(lab)
        t0 = time.monotonic()
        ground = Part(lab, "ground", tmp / "ground", doc)
        vehicle = Part(lab, "vehicle", tmp / "vehicle", doc)
        try:
            if during is not None:
                during(lab, relay, vehicle, ground)
            t_end = t0 + timeout_s
            while time.monotonic() < t_end and (vehicle.proc.poll() is None or
                                                ground.proc.poll() is None):
                cpu.sample()
                time.sleep(0.25)
            codes = {"vehicle": vehicle.wait(max(1.0, t_end - time.monotonic())),
                     "ground": ground.wait(max(1.0, t_end - time.monotonic()))}
            wall = time.monotonic() - t0
            if relay is not None:
                st = relay.stats()
                sent_bytes = {"vehicle->ground": st["a->b"]["bytes"],
                              "ground->vehicle": st["b->a"]["bytes"]}
            else:
                sent_bytes = {f"{a}->{b}": veth_tx_bytes(lab, a, b)
                              for a, b in (("vehicle", "ground"), ("ground", "vehicle"))}
            out = {"codes": codes, "wall_s": wall, "cpu_s": cpu.seconds(), "doc": doc,
                   "link_bytes": sent_bytes,
                   "latency_ms": {h: (np.load(tmp / f"{h}.npy") / 1e6 if
                                      (tmp / f"{h}.npy").exists() else None)
                                  for h in ("vehicle", "ground")},
                   "outputs": {"vehicle": vehicle.output(), "ground": ground.output()},
                   "relay": relay.stats() if relay else None}
            for name, part in (("vehicle", vehicle), ("ground", ground)):
                try:
                    out[name] = part.summary()
                except (OSError, ValueError):
                    out[name] = None
            return out
        finally:
            vehicle.close()
            ground.close()
            if relay is not None:
                relay.close()


def side_by_side(tmp: Path, link: str, **kw) -> tuple[dict, dict]:
    """``link`` and a healthy link, run at the same time (the same load on a shared machine):
    (the run over ``link``, the healthy run)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as pool:
        a = pool.submit(radio_run, tmp / link, link, tag="a", **kw)
        b = pool.submit(radio_run, tmp / "healthy", "healthy", tag="b", **kw)
        return a.result(), b.result()

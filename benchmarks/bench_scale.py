"""Eight simulated IMUs at 1 kHz through prefilter, de-noising and Allan on one machine (issue 17).

    .venv/bin/python benchmarks/bench_scale.py [--imus 8] [--duration-s 3600] [--rate-hz 1000]
                                               [--speed 0] [--batch 100]

One pipeline of ``--imus`` independent chains, each ``source_sim`` (the paper's IMU and
scenario, its own seed) -> ``prefilter`` (10/20 Hz, 60 dB) -> ``wavelet_denoise`` (db5 level
4) -> ``sink`` (end-to-end latency per batch, from the source's arrival time of the batch's
last sample to its arrival at the sink), with an ``allan_monitor`` on each raw IMU: 5 nodes
per IMU, no recorder (the point is the stages; the recorder has its own benchmark). The IMU
stages log one batch in 600 to Rerun.

``--speed 0`` runs as fast as the machine takes it (1 h of sensor time, how long it takes:
``--batch 1000``, the full-graph benchmark's batches; at batches of 100 the 40 processes'
per-message work alone keeps 2 cores busy for tens of minutes); ``--speed 1`` paces every
simulator in real time (10 min: ``--duration-s 600 --speed 1``; batches of 100, 0.1 s, so the
latency is that of a telemetry-like stream).
Reported: wall time, samples in and out of every node with gaps, drops and decode errors
summed over the chains, RSS per kind of node at 10 % and 90 % of its life (the growth
between), CPU seconds per kind of node and in all (user + system, from /proc/PID/stat,
sampled every second), and the sinks' latency p50 / p99.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_full_graph import IMUFLOW, REPO, MemorySampler, read_mem  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")


def scale_graph(imus: int, duration_s: float, rate_hz: float, speed: float, batch: int) -> dict:
    rare = 600
    nodes = []
    for k in range(imus):
        nodes += [
            {"id": f"sim{k}", "service": "source_sim",
             "params": {"scenario": "paper", "duration_s": duration_s, "rate_hz": rate_hz,
                        "batch": batch, "truth_decimation": 1000, "log_every": rare,
                        "seed": 100 + k, "speed": speed}},
            {"id": f"lpf{k}", "service": "prefilter", "inputs": {"imu": f"sim{k}/imu"},
             "params": {"passband_hz": 10, "stopband_hz": 20, "attenuation_db": 60,
                        "log_every": rare}},
            {"id": f"wden{k}", "service": "wavelet_denoise", "inputs": {"imu": f"lpf{k}/imu"},
             "params": {"wavelet": "db5", "level": 4, "threshold": "universal", "mode": "soft",
                        "log_every": rare}},
            {"id": f"allan{k}", "service": "allan_monitor", "inputs": {"imu": f"sim{k}/imu"},
             "params": {"update_interval_s": 60.0, "max_fit_share": 0.25}},
            {"id": f"sink{k}", "service": "sink", "inputs": {"imu": f"wden{k}/imu"}},
        ]
    return {"name": "scale", "rerun": {"save": "{run}/pipeline.rrd"}, "nodes": nodes}


class CpuAndMemory(MemorySampler):
    """The memory sampler, with every process's CPU seconds (user + system) at its last sample."""

    def __init__(self, run_dir: Path, runner_pid: int):
        super().__init__(run_dir, runner_pid, period_s=1.0)
        self.cpu_s: dict[str, float] = {}

    def run(self):
        nodes_json = self.run_dir / "nodes.json"
        pids = {"runner": self.runner_pid}
        while not self.stop.is_set():
            try:
                pids.update({nid: info["pid"] for nid, info in json.loads(nodes_json.read_text()).items()})
            except (FileNotFoundError, json.JSONDecodeError, KeyError):
                pass
            t = time.monotonic() - self.t0
            for nid, pid in pids.items():
                m = read_mem(pid)
                try:
                    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                except (FileNotFoundError, ProcessLookupError, PermissionError):
                    continue
                self.cpu_s[nid] = (int(fields[11]) + int(fields[12])) / TICK
                if m is not None:
                    self.samples.setdefault(nid, []).append((t, *m))
            self.stop.wait(self.period_s)


def kind(nid: str) -> str:
    return nid.rstrip("0123456789") or nid


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--imus", type=int, default=8)
    ap.add_argument("--duration-s", type=float, default=3600.0)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--speed", type=float, default=0.0, help="0 as fast as it runs, 1 real time")
    ap.add_argument("--batch", type=int, default=100, help="IMU samples per message")
    ap.add_argument("--keep", help="folder for the run (default: a temporary one)")
    a = ap.parse_args(argv)

    work = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="bench_scale_"))
    work.mkdir(parents=True, exist_ok=True)
    run_dir = work / "run"
    pipe = scale_graph(a.imus, a.duration_s, a.rate_hz, a.speed, a.batch)
    path = work / "scale.yaml"
    path.write_text(yaml.safe_dump(pipe, sort_keys=False).replace("{run}", str(run_dir)))
    print(f"Python {sys.version.split()[0]}, {os.cpu_count()} cores, load average "
          + " ".join(f"{x:.1f}" for x in os.getloadavg()), flush=True)
    print(f"{a.imus} IMUs x {a.duration_s:g} s at {a.rate_hz:g} Hz, batches of {a.batch}, speed "
          f"{a.speed:g}: {5 * a.imus} nodes; run folder {run_dir}", flush=True)
    t0 = time.monotonic()
    proc = subprocess.Popen([*IMUFLOW, "run", str(path), "--out", str(run_dir), "--quiet"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sampler = CpuAndMemory(run_dir, proc.pid)
    sampler.t0 = t0
    sampler.start()
    out, _ = proc.communicate(timeout=7200 + (a.duration_s / a.speed if a.speed else 0.0))
    wall = time.monotonic() - t0
    sampler.stop.set()
    sampler.join()
    load_end = " ".join(f"{x:.1f}" for x in os.getloadavg())
    if proc.returncode != 0:
        print(out[-4000:])
        raise SystemExit(f"run failed with exit status {proc.returncode}")
    s = json.loads((run_dir / "summary.json").read_text())
    n_imu = int(round(a.duration_s * a.rate_hz)) + 1
    print(f"\nwall time {wall:.1f} s (runner ready {s.get('ready_s', float('nan')):.1f} s); "
          f"{a.imus * n_imu / wall / 1e3:.0f} k IMU samples/s over all chains; load average at "
          f"the end {load_end}")

    kinds: dict[str, dict] = {}
    for nid, n in s["nodes"].items():
        c = n["counters"]
        k = kinds.setdefault(kind(nid), {"nodes": 0, "samples_in_min": None, "samples_out_min": None,
                                         "lost": 0, "states": set()})
        k["nodes"] += 1
        k["states"].add(n["state"])
        for f in ("samples_in", "samples_out"):
            v = c.get(f, 0)
            k[f + "_min"] = v if k[f + "_min"] is None else min(k[f + "_min"], v)
        k["lost"] += sum(c.get(f, 0) for f in ("gaps", "gap_samples", "time_gaps", "drops",
                                                "decode_errors", "publisher_restarts"))
    print(f"expected {n_imu:,} samples per chain")
    print(f"{'kind':7s} {'nodes':>5s} {'states':>10s} {'min in':>11s} {'min out':>11s} "
          f"{'gaps+drops+errors':>18s}")
    for name, k in kinds.items():
        print(f"{name:7s} {k['nodes']:5d} {','.join(sorted(k['states'])):>10s} "
              f"{k['samples_in_min'] or 0:>11,} {k['samples_out_min'] or 0:>11,} {k['lost']:>18,}")

    print("\nper kind of node: RSS (MB) at 10 % and 90 % of each process's life, mean and max over "
          "the chains; CPU seconds (user + system) mean per node and summed")
    print(f"{'kind':7s} {'RSS 10%':>8s} {'RSS 90%':>8s} {'growth':>7s} {'max':>6s} {'CPU/node':>9s} {'CPU sum':>8s}")
    for name in list(kinds) + ["runner"]:
        ids = [nid for nid in sampler.samples if kind(nid) == name]
        r10, r90 = [], []
        for nid in ids:
            pts = sampler.samples[nid]
            if len(pts) < 4:
                continue
            t = [p[0] for p in pts]
            span = t[-1] - t[0]
            at = lambda f: min(pts, key=lambda p: abs(p[0] - (t[0] + f * span)))[1] / 1e6  # noqa: E731
            r10.append(at(0.1))
            r90.append(at(0.9))
        cpu = [sampler.cpu_s.get(nid, 0.0) for nid in ids]
        if not r10:
            continue
        mean = lambda x: sum(x) / len(x)  # noqa: E731
        print(f"{name:7s} {mean(r10):8.0f} {mean(r90):8.0f} {mean(r90) - mean(r10):+7.1f} "
              f"{max(r90):6.0f} {mean(cpu):9.1f} {sum(cpu):8.1f}")
    total_cpu = sum(sampler.cpu_s.values())
    print(f"CPU in all {total_cpu:.0f} s over {wall:.0f} s wall: {total_cpu / wall:.2f} of the "
          f"{os.cpu_count()} cores")
    lat = [(float(n["info"]["latency_p50_ms"]), float(n["info"]["latency_p99_ms"]))
           for nid, n in s["nodes"].items() if kind(nid) == "sink" and "latency_p50_ms" in n.get("info", {})]
    if lat:
        print(f"latency source -> prefilter -> de-noise -> sink (3 hops), per batch: p50 "
              f"{min(p for p, _ in lat):.1f}-{max(p for p, _ in lat):.1f} ms, p99 "
              f"{min(q for _, q in lat):.1f}-{max(q for _, q in lat):.1f} ms over the {len(lat)} chains")


if __name__ == "__main__":
    main()

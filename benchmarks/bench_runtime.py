"""Runtime benchmarks (issue 2): throughput, live latency, start-up, shutdown, memory, idle CPU.

Runs real `imuflow run` processes on generated pipelines (source_synth -> 3 passthrough ->
sink) and reads each run's summary.json; then, in the same run, a raw Zenoh chain of the same
shape and transport (benchmarks/raw_zenoh_chain.py: Python processes on the same private Unix
sockets forwarding the same bytes, no imuflow)
and prints imuflow's figures as ratios to it. Not a test: figures depend on the machine's load.

    .venv/bin/python benchmarks/bench_runtime.py [--quick]
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from raw_zenoh_chain import run_chain as raw_chain  # noqa: E402


def chain(rate, batch, duration, realtime, hops=3, latency_file=""):
    nodes = [{"id": "src", "service": "source_synth",
              "params": {"rate_hz": rate, "batch": batch, "duration_s": duration, "realtime": realtime}}]
    prev = "src"
    for i in range(hops):
        nodes.append({"id": f"hop{i + 1}", "service": "passthrough", "inputs": {"imu": f"{prev}/imu"},
                      "params": {"log_every": 0}})
        prev = f"hop{i + 1}"
    nodes.append({"id": "sink", "service": "sink", "inputs": {"imu": f"{prev}/imu"},
                  "params": {"latency_file": latency_file}})
    return {"name": "bench", "rerun": {"enabled": False}, "nodes": nodes}


def run(pipe, tmp, *extra, until=None):
    path = Path(tmp) / "p.yaml"
    path.write_text(yaml.safe_dump(pipe))
    out = Path(tmp) / "run"
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "imuflow", "run", str(path), "--out", str(out),
                             "--quiet", *extra], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if until:
        until(proc, out)
    text, _ = proc.communicate(timeout=600)
    wall = time.monotonic() - t0
    return json.loads((out / "summary.json").read_text()), wall, text


def proc_mem(pid):
    fields = {}
    with open(f"/proc/{pid}/smaps_rollup") as f:
        for line in f:
            parts = line.split()
            if parts[0] in ("Rss:", "Pss:"):
                fields[parts[0][:-1]] = int(parts[1]) / 1024
    return fields


def cpu_s(pid):
    with open(f"/proc/{pid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        # 1. throughput: batches of 1000, as fast as the chain takes them
        n = 2_000_000 if args.quick else 10_000_000
        s, wall, _ = run(chain(100_000, 1000, n / 100_000, False), tmp)
        sink = s["nodes"]["sink"]
        c = sink["counters"]
        info = sink["info"]
        lost = n - c["samples_in"]
        res["throughput"] = info["summary"]
        print(f"throughput: {info['summary']}; lost {lost}, gaps {c['gaps']}, wall {wall:.1f} s")
        ours = float(info["summary"].split(" (")[1].split(" samples/s")[0].replace(",", ""))
        raw = raw_chain(1000, n // 1000, 0.0)
        print(f"  raw Zenoh, same shape and bytes: {raw['samples_per_s']:,.0f} samples/s, lost "
              f"{raw['lost']}; imuflow / raw = {ours / raw['samples_per_s']:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        # 2. live latency at 1 kHz, batches of 1 and 10
        import numpy as np

        for batch in (1, 10):
            lat = Path(tmp) / f"lat{batch}.npy"
            s, wall, _ = run(chain(1000, batch, 10 if args.quick else 30, True, latency_file=str(lat)), tmp)
            l = np.load(lat) / 1e6
            p50, p99, mx = np.percentile(l, 50), np.percentile(l, 99), l.max()
            res[f"latency_b{batch}"] = (p50, p99, mx)
            print(f"latency 1 kHz batch {batch}: p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {mx:.1f} ms "
                  f"over {l.size} batches (source -> 3 hops -> sink)")
            seconds = 10 if args.quick else 30
            raw = raw_chain(batch, int(seconds * 1000 / batch), 1000 / batch)
            print(f"  raw Zenoh: p50 {raw['p50_ms']:.3f} ms, p99 {raw['p99_ms']:.3f} ms, max "
                  f"{raw['max_ms']:.1f} ms, lost {raw['lost']}; imuflow / raw: p50 "
                  f"{p50 / raw['p50_ms']:.1f}x, p99 {p99 / raw['p99_ms']:.1f}x")
    with tempfile.TemporaryDirectory() as tmp:
        # 3. a 6-node pipeline: ready time, memory, idle CPU, shutdown after SIGINT
        pipe = chain(1, 1, 0, True, hops=4)
        facts = {}

        def probe(proc, out):
            nodes_json = out / "nodes.json"
            summary_seen = time.monotonic() + 120
            while time.monotonic() < summary_seen:
                if nodes_json.exists():
                    nodes = json.loads(nodes_json.read_text())
                    if len(nodes) == 6 and all(v["pid"] for v in nodes.values()):
                        break
                time.sleep(0.05)
            time.sleep(3.0)  # let start-up work finish before measuring idle
            pids = {k: v["pid"] for k, v in json.loads(nodes_json.read_text()).items()}
            facts["mem"] = {k: proc_mem(p) for k, p in pids.items()}
            c0 = {k: cpu_s(p) for k, p in pids.items()}
            time.sleep(5.0)
            facts["idle_cpu_pct"] = {k: 100 * (cpu_s(p) - c0[k]) / 5.0 for k, p in pids.items()}
            facts["t_sigint"] = time.monotonic()
            proc.send_signal(signal.SIGINT)

        s, wall, text = run(pipe, tmp, until=probe)
        shutdown = time.monotonic() - facts["t_sigint"]
        print(f"6 nodes ready in {s['ready_s']:.2f} s after `run`; shutdown {shutdown:.2f} s after SIGINT "
              f"(states: {sorted(set(n['state'] for n in s['nodes'].values()))})")
        for k, m in facts["mem"].items():
            print(f"  {k:<6} RSS {m['Rss']:.0f} MB, PSS {m['Pss']:.0f} MB, idle CPU {facts['idle_cpu_pct'][k]:.2f} %")


if __name__ == "__main__":
    main()

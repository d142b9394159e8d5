"""The full graph at 1 kHz for an hour, and the default pipeline's wall time (issue 7).

    .venv/bin/python benchmarks/bench_full_graph.py [--duration-s 3600] [--rate-hz 1000]
                                                    [--default-runs 3] [--skip-full] [--speed 1]

With ``--speed 1`` the simulator paces the flight in real time: a soak (an hour of wall time
for ``--duration-s 3600``), with every process's RSS printed at each ``--soak-marks-min``.

1. A 1 h paper-like flight (the paper's scenario lengthened to ``--duration-s``, level at
   300 m/s due north, GNSS lost 120-150 s) at 1 kHz (3.6 M IMU samples, batches of 1000)
   through simulator -> prefilter -> wavelet de-noising -> Allan monitor -> GNSS fusion ->
   evaluation, every topic recorded to MCAP and every node logging to Rerun (one batch in 60
   to Rerun for the three IMU stages, to keep the .rrd in proportion). Reported: wall time from
   `imuflow run` to its exit, samples in/out of every node, gaps / sensor-time gaps / drops /
   decode errors, and the memory of every node process sampled every 0.5 s from
   /proc/PID/smaps_rollup (RSS and PSS), start (first sample once data flows) and end (last
   sample before the node exits), with the growth over the run's second half.
2. The default pipeline (`imuflow run`, pipeline.yaml) from the command to its exit, start-up
   included, ``--default-runs`` times.

Target: (1) within 120 s, zero samples lost, memory of every node flat; (2) within 60 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
IMUFLOW = [sys.executable, "-m", "imuflow"]


def full_graph(duration_s: float, rate_hz: float, speed: float = 0.0) -> dict:
    rare = 60   # log one batch (1 s at 1 kHz) in 60 to Rerun from the IMU stages
    return {
        "name": "full-graph-1khz",
        "rerun": {"save": "{run}/pipeline.rrd"},
        "record": {"path": "{run}/topics.mcap", "topics": ["**"]},
        "nodes": [
            {"id": "sim", "service": "source_sim",
             "params": {"scenario": "paper", "duration_s": duration_s, "rate_hz": rate_hz,
                        "batch": 1000, "truth_decimation": 100, "log_every": rare, "seed": 1,
                        "speed": speed}},
            {"id": "lpf", "service": "prefilter", "inputs": {"imu": "sim/imu"},
             "params": {"passband_hz": 10, "stopband_hz": 20, "attenuation_db": 60,
                        "log_every": rare}},
            {"id": "wden", "service": "wavelet_denoise", "inputs": {"imu": "lpf/imu"},
             "params": {"wavelet": "db5", "level": 4, "threshold": "universal", "mode": "soft",
                        "log_every": rare}},
            {"id": "allan", "service": "allan_monitor", "inputs": {"imu": "sim/imu"},
             "params": {"update_interval_s": 60.0}},
            {"id": "ins", "service": "gnss_fusion",
             "inputs": {"imu": "wden/imu", "gnss": "sim/gnss", "noise": "allan/model"},
             "params": {"track_period_s": 60.0}},
            {"id": "eval", "service": "nav_eval", "inputs": {"nav": "ins/nav", "truth": "sim/truth"}},
        ],
    }


def read_mem(pid: int):
    """(RSS, PSS) of a process in bytes from /proc/PID/smaps_rollup, or None once it is gone."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    out = {}
    for line in text.splitlines():
        k, _, v = line.partition(":")
        if k in ("Rss", "Pss"):
            out[k] = int(v.split()[0]) * 1024
    return (out.get("Rss"), out.get("Pss")) if out else None


class MemorySampler(threading.Thread):
    """Samples every node's memory (pids from the run folder's nodes.json) every period_s."""

    def __init__(self, run_dir: Path, runner_pid: int, period_s: float = 0.5):
        super().__init__(daemon=True)
        self.run_dir, self.runner_pid, self.period_s = run_dir, runner_pid, period_s
        self.samples: dict[str, list] = {}     # node -> [(t_s, rss, pss)]
        self.stop = threading.Event()
        self.t0 = time.monotonic()

    def run(self):
        nodes_json = self.run_dir / "nodes.json"
        while not self.stop.is_set():
            t = time.monotonic() - self.t0
            pids = {"runner": self.runner_pid}
            try:
                for nid, info in json.loads(nodes_json.read_text()).items():
                    pids[nid] = info["pid"]
            except (FileNotFoundError, json.JSONDecodeError, KeyError):
                pass
            for nid, pid in pids.items():
                m = read_mem(pid)
                if m is not None:
                    self.samples.setdefault(nid, []).append((t, *m))
            self.stop.wait(self.period_s)


def mb(x):
    return f"{x / 1e6:.0f}"


def run_full(duration_s: float, rate_hz: float, keep: Path | None, extra=(), speed: float = 0.0) -> dict:
    work = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="bench_full_graph_"))
    work.mkdir(parents=True, exist_ok=True)
    run_dir = work / "run"
    pipe = full_graph(duration_s, rate_hz, speed)
    text = yaml.safe_dump(pipe, sort_keys=False).replace("{run}", str(run_dir))
    path = work / "full-graph.yaml"
    path.write_text(text)
    t0 = time.monotonic()
    proc = subprocess.Popen([*IMUFLOW, "run", str(path), "--out", str(run_dir), "--quiet", *extra],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sampler = MemorySampler(run_dir, proc.pid)
    sampler.t0 = t0
    sampler.start()
    out, _ = proc.communicate(timeout=1800 + (duration_s / speed if speed else 0.0))
    wall = time.monotonic() - t0
    sampler.stop.set()
    sampler.join()
    if proc.returncode != 0:
        print(out[-4000:])
        raise SystemExit(f"full graph run failed with exit status {proc.returncode}")
    summary = json.loads((run_dir / "summary.json").read_text())
    nav = json.loads((run_dir / "nav_eval.json").read_text())
    files = {p.name: p.stat().st_size for p in run_dir.iterdir() if p.is_file()}
    nav = nav or {}
    (work / "memory.json").write_text(json.dumps(sampler.samples))
    return {"wall_s": wall, "summary": summary, "nav": nav, "mem": sampler.samples,
            "files": files, "run_dir": str(run_dir)}


def report_full(r: dict, duration_s: float, rate_hz: float, marks_min=()) -> None:
    s = r["summary"]
    n_imu = int(round(duration_s * rate_hz)) + 1
    print(f"\n== full graph: {duration_s:g} s at {rate_hz:g} Hz ({n_imu:,} IMU samples) ==")
    print(f"wall time {r['wall_s']:.1f} s (runner: ready {s.get('ready_s', float('nan')):.1f} s, "
          f"run {s.get('wall_s', float('nan')):.1f} s); {n_imu / r['wall_s'] / 1e3:.0f} k IMU samples/s "
          f"end to end; run folder {r['run_dir']}")
    print("files: " + ", ".join(f"{k} {v / 1e6:.0f} MB" for k, v in sorted(r["files"].items())
                                if v > 1e5))
    cols = ("samples_in", "samples_out", "gaps", "gap_samples", "time_gaps", "drops", "decode_errors",
            "publisher_restarts")
    print(f"{'node':8s} {'state':9s} " + " ".join(f"{c:>12s}" for c in cols))
    for nid, n in s["nodes"].items():
        c = n["counters"]
        print(f"{nid:8s} {n['state']:9s} " + " ".join(f"{c.get(k, 0):>12,}" for k in cols))
    fracs = (0.1, 0.25, 0.5, 0.75, 0.9, 1.0)
    print("\nresident memory (RSS) per process, MB, at fractions of its sampled life (1.0 = the "
          "last sample before exit); PSS the same; growth = 90 % - 25 % (steady state)")
    print(f"{'process':8s} " + " ".join(f"{'RSS ' + format(f, 'g'):>8s}" for f in fracs)
          + f" {'RSS max':>8s} {'growth':>7s} | " + " ".join(f"{'PSS ' + format(f, 'g'):>8s}" for f in fracs)
          + f" {'growth':>7s}")
    for nid, pts in r["mem"].items():
        if len(pts) < 4:
            continue
        t = [p[0] for p in pts]
        span = t[-1] - t[0]

        def at(frac):
            target = t[0] + frac * span
            return min(pts, key=lambda p: abs(p[0] - target))

        rows = [at(f) for f in fracs]
        g_rss = (at(0.9)[1] - at(0.25)[1]) / 1e6
        g_pss = (at(0.9)[2] - at(0.25)[2]) / 1e6
        print(f"{nid:8s} " + " ".join(f"{mb(p[1]):>8s}" for p in rows)
              + f" {mb(max(p[1] for p in pts)):>8s} {g_rss:>+7.1f} | "
              + " ".join(f"{mb(p[2]):>8s}" for p in rows) + f" {g_pss:>+7.1f}")
    print("\nRSS (MB) at each tenth of every process's sampled life:")
    for nid, pts in r["mem"].items():
        t = [p[0] for p in pts]
        row = [min(pts, key=lambda p: abs(p[0] - (t[0] + k / 10 * (t[-1] - t[0]))))[1] for k in range(11)]
        print(f"{nid:8s} {t[0]:5.1f}-{t[-1]:5.1f} s  " + " ".join(f"{x / 1e6:4.0f}" for x in row))
    if marks_min:
        print("\nRSS (MB) at minutes " + ", ".join(f"{m:g}" for m in marks_min)
              + " of the run (the sample nearest each mark; '-' before a process starts or after it ends):")
        for nid, pts in r["mem"].items():
            def near(m):
                p = min(pts, key=lambda p: abs(p[0] - 60.0 * m))
                return f"{p[1] / 1e6:6.0f}" if abs(p[0] - 60.0 * m) < 30.0 else f"{'-':>6s}"
            print(f"{nid:8s} " + " ".join(near(m) for m in marks_min))
    nav = r["nav"]
    print(f"\nnav_eval: RMS while GNSS valid horizontal {nav['rms_horizontal_gnss_m']:.2f} m, "
          f"max {nav['max_horizontal_m']:.1f} m, outages "
          + "; ".join(f"{o['start_s']:.1f}-{o['end_s']:.1f} s ({o['horizontal_m']:.1f} m at the end)"
                      for o in nav["outages"]))
    for nid in ("sim", "lpf", "wden", "allan", "ins", "eval", "record"):
        info = s["nodes"].get(nid, {}).get("info", {})
        if info:
            print(f"  {nid}: {info.get('summary', '')} [proc p50 {info.get('proc_ms_p50', '-')} ms, "
                  f"p99 {info.get('proc_ms_p99', '-')} ms, max {info.get('proc_ms_max', '-')} ms]")


def run_default(runs: int) -> list[float]:
    walls = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="bench_default_") as tmp:
            t0 = time.monotonic()
            p = subprocess.run([*IMUFLOW, "run", "pipeline.yaml", "--out", str(Path(tmp) / "run"),
                                "--quiet"], cwd=REPO, capture_output=True, text=True, timeout=600)
            walls.append(time.monotonic() - t0)
            if p.returncode != 0:
                print(p.stdout[-3000:], p.stderr[-3000:])
                raise SystemExit("default pipeline failed")
            s = json.loads((Path(tmp) / "run" / "summary.json").read_text())
            print(f"default pipeline: {walls[-1]:.1f} s from the command to its exit "
                  f"(runner: ready {s['ready_s']:.1f} s, run {s['wall_s']:.1f} s)")
    return walls


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration-s", type=float, default=3600.0)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--default-runs", type=int, default=3)
    ap.add_argument("--skip-full", action="store_true")
    ap.add_argument("--keep", help="folder for the full graph's run (default: a temporary one)")
    ap.add_argument("--no-rerun", action="store_true", help="run the full graph without Rerun logging "
                    "(to tell the viewer's share of time and memory)")
    ap.add_argument("--speed", type=float, default=0.0,
                    help="simulator pacing of the full graph: 0 as fast as it runs, 1 real time (a soak)")
    ap.add_argument("--soak-marks-min", type=float, nargs="*", default=[0.5, 30, 60],
                    help="minutes at which every process's RSS is printed (default 0.5 30 60)")
    a = ap.parse_args(argv)
    print(f"Python {sys.version.split()[0]}, {os.cpu_count()} cores, load average "
          + " ".join(f"{x:.1f}" for x in os.getloadavg()))
    if a.default_runs:
        walls = run_default(a.default_runs)
        print(f"default pipeline: min {min(walls):.1f} s, max {max(walls):.1f} s over {len(walls)} runs")
    if not a.skip_full:
        r = run_full(a.duration_s, a.rate_hz, a.keep, ["--no-rerun"] if a.no_rerun else [], a.speed)
        report_full(r, a.duration_s, a.rate_hz, a.soak_marks_min)
    print("load average at the end " + " ".join(f"{x:.1f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()

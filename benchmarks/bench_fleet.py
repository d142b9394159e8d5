"""A fleet (issue 14): four simulated vehicles at 200 Hz, each in its own network namespace,
into one ground station; bytes per second of each vehicle's stream into the ground and CPU per
process while they send.

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_fleet.py [--duration-s 30] [--batch 20]

Needs root (ip netns). The pipeline is tests/test_fleet.py's: per vehicle source_synth ->
(link) -> prefilter -> sink, the source and a recorder on the vehicle, the rest on the ground.
CPU is sampled from /proc over the middle of the run (after every source has sent for 5 s).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from conftest import PipelineRun, wait_for  # noqa: E402
from netns import Lab  # noqa: E402
from test_fleet import VEHICLES, fleet_hosts, survey  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")


def link_bytes(lab, v: str) -> tuple[int, int]:
    """(received, sent) bytes of the ground's end of its veth to vehicle ``v``: on the wire,
    with TCP/IP, Zenoh framing, statuses and liveliness."""
    r = subprocess.run(["ip", "-n", lab.ns["ground"], "-s", "-j", "link", "show", "dev",
                        lab.dev[("ground", v)]], capture_output=True, text=True, check=True)
    st = json.loads(r.stdout)[0]["stats64"]
    return st["rx"]["bytes"], st["tx"]["bytes"]


def cpu_s(pid: int) -> float | None:
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / TICK
    except (OSError, IndexError):
        return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration-s", type=float, default=30.0)
    ap.add_argument("--batch", type=int, default=20)
    ap.add_argument("--out", default="/tmp/bench_fleet")
    a = ap.parse_args(argv)
    out = Path(a.out)
    with Lab([*VEHICLES, "ground"], [(v, "ground") for v in VEHICLES]) as lab:
        doc = survey(VEHICLES, fleet_hosts(lab), duration_s=a.duration_s, realtime=True)
        for n in doc["nodes"]:
            if n["id"] == "imu":
                n["params"]["batch"] = a.batch
        runs = {}
        for h in [*VEHICLES, "ground"]:
            runs[h] = PipelineRun(out / h, doc, "--host", h, "--no-rerun", "--quiet")
            runs[h].args = [*lab.prefix(h), *runs[h].args]
        for r in runs.values():
            r.__enter__()
        try:
            def sending():
                for v in VEHICLES:
                    f = out / v / "run" / "nodes.json"
                    if not f.exists() or json.loads(f.read_text()).get(f"{v}.imu", {}).get(
                            "state") != "running":
                        return False
                return True

            wait_for(sending, timeout=300, what="every vehicle's source")
            time.sleep(5.0)
            window = min(15.0, a.duration_s / 2)
            pids = {}
            for h, r in runs.items():
                nodes = json.loads((out / h / "run" / "nodes.json").read_text())
                names = {v["pid"]: n for n, v in nodes.items()}
                names[r.proc.pid] = "runner (router)"
                for p in subprocess.run(["ip", "netns", "pids", lab.ns[h]], capture_output=True,
                                        text=True).stdout.split():
                    pids[int(p)] = (h, names.get(int(p), "other (fork server)"))
            t0, c0 = time.monotonic(), {p: cpu_s(p) for p in pids}
            w0 = {v: link_bytes(lab, v) for v in VEHICLES}
            time.sleep(window)
            t1, c1 = time.monotonic(), {p: cpu_s(p) for p in pids}
            w1 = {v: link_bytes(lab, v) for v in VEHICLES}
            codes = {h: r.wait(600)[0] for h, r in runs.items()}
        finally:
            for r in runs.values():
                r.__exit__(None, None, None)
    print(f"exit codes: {codes}")
    dt = t1 - t0
    rows: dict = {}
    for p, (h, name) in pids.items():
        if c0.get(p) is not None and c1.get(p) is not None:
            kind = name.split(".", 1)[1] if "." in name else name
            kind = "recorder" if kind.startswith("record") else kind
            rows.setdefault(("vehicle" if h != "ground" else "ground", kind), []).append(
                (c1[p] - c0[p]) / dt)
    print(f"\nCPU over {dt:.1f} s of streaming (fraction of one core), per process:")
    print(f"{'host':<8} {'process':<22} {'n':>3} {'mean':>7} {'max':>7}")
    total = 0.0
    for (h, kind), v in sorted(rows.items()):
        total += sum(v)
        print(f"{h:<8} {kind:<22} {len(v):>3} {sum(v) / len(v):>7.3f} {max(v):>7.3f}")
    print(f"all {sum(len(v) for v in rows.values())} processes: {total:.2f} cores")
    g = json.loads((out / "ground" / "run" / "summary.json").read_text())["nodes"]
    print(f"\nper vehicle stream into the ground ({a.duration_s:g} s of sensor time, "
          f"200 Hz, batches of {a.batch}):")
    for v in VEHICLES:
        c = g[f"{v}.lpf"]["counters"]
        print(f"  {v}: {c['messages_in']} msgs, {c['samples_in']} samples, "
              f"{c['bytes_in'] / a.duration_s / 1e3:.2f} kB/s ({c['bytes_in'] / c['messages_in']:.0f} "
              f"B/msg), gaps {c.get('gaps', 0)}, lost {c.get('gap_messages', 0)}; on the wire "
              f"{(w1[v][0] - w0[v][0]) / dt / 1e3:.2f} kB/s in, "
              f"{(w1[v][1] - w0[v][1]) / dt / 1e3:.2f} kB/s out")
    return 0 if all(c == 0 for c in codes.values()) else 1


if __name__ == "__main__":
    sys.exit(main())

"""Deployment across a link (issue 14): a vehicle and a ground station in two network
namespaces, the link healthy, shaped to 57.6 kbit/s (tc tbf), or lossy (10 % loss each way,
200 ms delay: tests/link_relay.py), and the 57.6 kbit/s link carrying decimated telemetry.

Per case: the bytes per second of each stream (its payloads, from the vehicle's recording)
and the bytes on the link (IP packets, both directions, the whole run: start, TCP, Zenoh,
statuses and liveliness included; also per second of the 10 s stream), the CPU seconds each host's processes used
(per network namespace: runner, router, fork server, nodes), the vehicle's own batch latency
and the latency across the link (one machine, one clock), and what the ground received and
counted as missing.

Run (root, network namespaces): ``python benchmarks/bench_link.py [--duration S] [case ...]``
with cases ``healthy 57k6 lossy 57k6-decimated`` (default: all four, 10 s of stream each, about
2 minutes). A p99 of the vehicle's latency over 10 s is its largest of 100 batches; for a p99
to compare between links, stream longer (``--duration 60``: 600 batches).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from link_lab import TELEMETRY_ZENOH, radio_run  # noqa: E402

from imuflow.io.mcap_io import iter_messages  # noqa: E402

DURATION_S = 10.0
TEL = {"id": "tel", "service": "decimate", "inputs": {"imu": "synth/imu"},
       "params": {"rate_hz": 10, "passband_hz": 2, "stopband_hz": 5, "fs_hz": 200}}
CASES = {"healthy": ("healthy", {}),
         "57k6": ("57k6", {}),
         "lossy": ("lossy", {}),
         "57k6-decimated": ("57k6", {"extra_vehicle": [TEL], "ground_input": "tel/imu",
                                     "zenoh_config": TELEMETRY_ZENOH})}


def stream_bytes(mcap: str, topic: str) -> tuple[int, int]:
    """(messages, payload bytes) recorded on ``topic``."""
    n = b = 0
    for t, _, _, data, *_ in iter_messages(mcap):
        if t == topic:
            n += 1
            b += len(data)
    return n, b


def case(name: str, tmp: Path, duration_s: float = DURATION_S) -> dict:
    link, kw = CASES[name]
    r = radio_run(tmp / name, link, duration_s=duration_s, timeout_s=100 + duration_s, **kw)
    v, g = r["vehicle"], r["ground"]
    topic = f"imuflow/radio/{kw.get('ground_input', 'synth/imu')}"
    n, b = stream_bytes(v["mcap"], topic)
    hop = g["nodes"]["hop2"]["counters"]
    lat_v, lat_g = r["latency_ms"]["vehicle"], r["latency_ms"]["ground"]
    return {"case": name, "codes": r["codes"], "stream": topic.split("/", 2)[2],
            "stream_Bps": b / duration_s, "msg_bytes": b / max(n, 1), "sent": n,
            "link_Bps": {k: v_ / duration_s for k, v_ in r["link_bytes"].items()},
            "link_bytes": r["link_bytes"], "wall_s": r["wall_s"], "cpu_s": r["cpu_s"],
            "vehicle_ms": np.percentile(lat_v, [50, 99]), "ground_ms": np.percentile(lat_g, [50, 99]),
            "received": hop["messages_in"],
            "counted": hop.get("gap_messages", 0) + hop.get("missed_before_join", 0) +
            hop.get("lost_at_end", 0),
            "vehicle_batches": len(lat_v),
            "vehicle_lost": round(duration_s * 10) - r["vehicle"]["nodes"]["sink"]["counters"]["messages_in"]}


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cases", nargs="*", choices=[[]] + list(CASES), metavar="case",
                    help=f"any of {', '.join(CASES)} (default: all)")
    ap.add_argument("--duration", type=float, default=DURATION_S,
                    help="seconds of stream per case, 10 batches a second (default %(default)g)")
    args = ap.parse_args(argv)
    names = args.cases or list(CASES)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for name in names:
            row = case(name, Path(d), args.duration)
            rows.append(row)
            print(row, flush=True)
    print()
    print(f"load average at the end: {os.getloadavg()[0]:.1f} (2 cores); "
          f"{args.duration:g} s of stream per case")
    print("| case | stream | stream B/s (msg B) | link bytes veh->gnd / gnd->veh, per stream s | CPU s "
          "vehicle / ground (wall s) | vehicle latency p50 / p99 ms | across the link p50 / p99 ms "
          "| ground received + counted = sent |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        lb = r["link_bytes"]
        print(f"| {r['case']} | {r['stream']} | {r['stream_Bps']:,.0f} ({r['msg_bytes']:.0f}) | "
              f"{lb['vehicle->ground']:,} / {lb['ground->vehicle']:,}, "
              f"{r['link_Bps']['vehicle->ground']:,.0f} / {r['link_Bps']['ground->vehicle']:,.0f} | "
              f"{r['cpu_s']['vehicle']:.1f} / {r['cpu_s']['ground']:.1f} ({r['wall_s']:.0f}) | "
              f"{r['vehicle_ms'][0]:.1f} / {r['vehicle_ms'][1]:.1f} | "
              f"{r['ground_ms'][0]:,.0f} / {r['ground_ms'][1]:,.0f} | "
              f"{r['received']} + {r['counted']} = {r['sent']} |")


if __name__ == "__main__":
    main(sys.argv[1:])

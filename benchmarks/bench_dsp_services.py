"""DSP services (issue 4): what the prefilter, wavelet_denoise and spectrum services add per
batch at a 1 kHz live rate, beyond their algorithmic delay.

Target: "Each service adds at most 1 ms per batch at a 1 kHz live rate, beyond its
algorithmic delay."

Three measurements:

0. the stages alone, in this process (no Zenoh, no Rerun): from a decoded message to the
   encoded output (the message to ``ImuSamples``, the stage's ``process``, the output's
   encoding) per batch of 10 at 1 kHz through :class:`imuflow.stages.harness.StageRun` --
   the compute floor;
1. inside each service: the time ``on_message`` takes per batch (decode done, up to and
   including its ``send``/``forward`` and its Rerun logging), as the node records it
   (``node.processing_time`` -> status info ``proc_ms_p50/p99/max`` over the last 1000-1999
   batches of the run);
2. end to end through live pipelines (real ``imuflow run`` processes, source_synth realtime at
   1 kHz in batches of 10), into a latency probe (a ``module:Class`` sink written here) that
   keeps every batch's receive time and every sample's ``arrival_time_ns`` (stamped by the
   source just before ``put``, carried through prefilter and wavelet_denoise with their
   samples):

   - A: synth -> probe                       (the transport alone)
   - B: synth -> prefilter -> probe
   - C: synth -> prefilter -> wavelet_denoise -> probe
   - D: synth -> spectrum (+ synth -> probe) (the spectrum is an observer: processing time only)

   Latency beyond the algorithmic delay, per received batch = receive time - arrival of the
   sample whose arrival let the last stage emit that batch: for the source and the FIR (which
   emits every sample as it arrives; its (N-1)/2 content delay is compensated in the
   timestamps, not waited for) that is the batch's last sample -- what the sink service
   reports; for the de-noiser it is the sample that completed the block (index
   ``m H + B - 1`` for output batch m), so the E (+ up to one input batch) samples a block
   waits for beyond its last emitted sample are the algorithmic delay and are not counted.
   What a stage adds = that figure with the stage minus without it (medians; p99 likewise).

Not a test: figures depend on the machine's load.

    .venv/bin/python benchmarks/bench_dsp_services.py [--duration 20] [--rerun off|save|all]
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

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]

PROBE = '''
import time
import numpy as np


class Probe:
    MANIFEST = {"name": "latency_probe", "summary": "keeps receive times and arrival stamps",
                "inputs": {"imu": {"schema": "ImuBatch"}},
                "params": {"out": {"type": "str", "default": "probe.npz"}}}

    def __init__(self, node):
        self.node = node
        self.now, self.n, self.arrival, self.t = [], [], [], []

    def on_message(self, name, msg):
        now = time.time_ns()
        self.now.append(now)
        self.n.append(len(msg))
        self.arrival.append(msg["arrival_time_ns"].copy())
        self.t.append(msg["sensor_time_ns"].copy())

    def on_end(self):
        cat = lambda a: np.concatenate(a) if a else np.empty(0, np.int64)
        np.savez(self.node.params["out"], now=np.array(self.now, np.int64),
                 n=np.array(self.n, np.int64), arrival=cat(self.arrival), t=cat(self.t))
'''


def pipelines(rate, batch, duration, log_every=1):
    src = {"id": "synth", "service": "source_synth",
           "params": {"rate_hz": rate, "batch": batch, "duration_s": duration, "realtime": True}}
    probe = lambda inp: {"id": "probe", "service": "bench_dsp_probe:Probe", "inputs": {"imu": inp},
                         "params": {"out": ""}}
    lpf = {"id": "lpf", "service": "prefilter", "inputs": {"imu": "synth/imu"},
           "params": {"log_every": log_every}}
    wden = {"id": "wden", "service": "wavelet_denoise", "inputs": {"imu": "lpf/imu"},
            "params": {"log_every": log_every}}
    spec = {"id": "spec", "service": "spectrum", "inputs": {"imu": "synth/imu"},
            "params": {"nperseg": 1024, "report_s": 1.0}}
    return {"A": [src, probe("synth/imu")],
            "B": [src, lpf, probe("lpf/imu")],
            "C": [src, lpf, wden, probe("wden/imu")],
            "D": [src, spec, probe("synth/imu")]}


def run(nodes, tmp, rerun):
    tmp.mkdir(parents=True, exist_ok=True)
    pipe = {"name": "benchdsp", "nodes": nodes,
            "rerun": {"save": str(tmp / "run" / "pipeline.rrd")} if rerun else {"enabled": False}}
    path = tmp / "p.yaml"
    path.write_text(yaml.safe_dump(pipe, sort_keys=False))
    env = dict(os.environ, PYTHONPATH=f"{tmp.parent}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    r = subprocess.run([sys.executable, "-m", "imuflow", "run", str(path), "--out", str(tmp / "run"),
                        "--quiet"], cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        raise SystemExit(f"run failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    return json.loads((tmp / "run" / "summary.json").read_text())


def beyond_algorithm(probe, plan=None, warmup_s=2.0, rate=1000.0):
    """Per received batch: receive time - arrival of the sample that let it be emitted, ms."""
    now, n, arrival = probe["now"], probe["n"], probe["arrival"]
    assert arrival.size == n.sum(), "arrival_time_ns not carried through every stage"
    ends = np.cumsum(n) - 1
    if plan is None:
        trig = ends
        keep = np.ones(n.size, bool)
    else:
        E, H, B = plan
        m = np.arange(n.size)
        assert n[0] == E + H and np.all(n[1:-1] == H), (n[:3], E, H)
        trig = np.where(m == 0, B - 1, m * H + B - 1)
        keep = m < n.size - 1          # the last batch is the end-of-stream flush
        trig = np.minimum(trig, arrival.size - 1)
    keep &= probe["t"][ends] - probe["t"][0] > warmup_s * 1e9
    lat = (now - arrival[trig])[keep] / 1e6
    last = (now - arrival[ends])[keep] / 1e6
    return lat, last


def offline_compute(rate, batch, n=20_000):
    """Per-batch time of each stage without transport, from the decoded message to the
    encoded output (ms: p50, p99, max, first)."""
    from imuflow.msg import imu as imu_msg
    from imuflow.msg.codec import Header, codec
    from imuflow.stages import Denoise, Prefilter, Spectrum
    from imuflow.stages.harness import StageRun

    rng = np.random.default_rng(0)
    c = codec("ImuBatch")
    msgs = []
    for k in range(0, n, batch):
        t = (np.arange(k, k + batch) * 1e9 / rate).astype(np.int64)
        msgs.append(c.decode(c.encode(Header(seq=k // batch, node="s"), {"nominal_rate_hz": rate},
                                      imu_msg.imu_arrays(t, rng.normal(0, 1e-3, (batch, 3)),
                                                         rng.normal(0, 1e-2, (batch, 3)),
                                                         arrival_time_ns=np.full(batch, 1, np.int64)))))
    out = {}
    for svc, stage, params in (("prefilter", Prefilter, {}), ("wavelet_denoise", Denoise, {}),
                               ("spectrum", Spectrum, {"nperseg": 1024, "report_s": 1.0})):
        run = StageRun(stage, params)
        ts = []
        for msg in msgs:
            t0 = time.perf_counter()
            y = run.feed("imu", imu_msg.samples_from_message(msg))
            if getattr(y, "t_ns", None) is not None and len(y):
                fields, arrays = imu_msg.message_parts(y)
                c.encode(Header(), fields, arrays)
            ts.append(time.perf_counter() - t0)
        a = np.array(ts[100:]) * 1e3
        out[svc] = (*np.percentile(a, [50, 99]), a.max(), ts[0] * 1e3)
    return out


def pct(a):
    return np.percentile(a, 50), np.percentile(a, 99), a.max()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="s of 1 kHz per pipeline")
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--batch", type=int, default=10)
    ap.add_argument("--rerun", choices=["off", "save", "all"], default="all",
                    help="off; save (log_every 1 and 10); all: off and both saves")
    args = ap.parse_args()
    modes = {"off": [(False, 1)], "save": [(True, 1), (True, 10)],
             "all": [(False, 1), (True, 1), (True, 10)]}[args.rerun]
    from imuflow.stages import Denoise

    den = Denoise.from_params().denoiser
    plan = (den.edge, den.hop, den.block)
    print(f"1 kHz, batches of {args.batch}, {args.duration:g} s per pipeline; de-noiser db5 level 4: "
          f"E {den.edge}, H {den.hop}, B {den.block} samples (steady latency "
          f"{den.steady_latency_samples} samples = {den.steady_latency_samples / args.rate * 1e3:.0f} ms)")
    print("\n== stages alone (no Zenoh, no Rerun; message to encoded output), ms per batch ==")
    for svc, (a, b, c, first) in offline_compute(args.rate, args.batch).items():
        print(f"  {svc:<16} p50 {a:.3f}  p99 {b:.3f}  max {c:.3f}  (first batch {first:.0f}: "
              f"{'the filter design' if svc == 'prefilter' else 'set-up'})")
    with tempfile.TemporaryDirectory() as d:
        base = Path(d)
        (base / "bench_dsp_probe.py").write_text(PROBE)
        for rerun, every in modes:
            print(f"\n== Rerun {f'saving (prefilter, wavelet_denoise log_every {every})' if rerun else 'off'} ==")
            lat, proc = {}, {}
            for name, nodes in pipelines(args.rate, args.batch, args.duration, every).items():
                tmp = base / f"{name}{int(rerun)}{every}"
                for nd in nodes:
                    if nd["id"] == "probe":
                        nd["params"]["out"] = str(tmp / "probe.npz")
                t0 = time.monotonic()
                s = run(nodes, tmp, rerun)
                probe = dict(np.load(tmp / "probe.npz"))
                l, last = beyond_algorithm(probe, plan if name == "C" else None, rate=args.rate)
                lat[name] = l
                for nid, node in s["nodes"].items():
                    if "proc_ms_p50" in node["info"]:
                        proc[nid] = (node["info"]["proc_ms_p50"], node["info"]["proc_ms_p99"],
                                     node["info"]["proc_ms_max"], node["counters"]["messages_in"])
                p50, p99, mx = pct(l)
                q50, q99, _ = pct(last)
                print(f"  {name}: {' -> '.join(nd['id'] for nd in nodes)}: {l.size} batches; beyond "
                      f"the algorithm p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {mx:.2f} ms; "
                      f"last-sample latency (sink's figure) p50 {q50:.3f}, p99 {q99:.3f} ms "
                      f"[{time.monotonic() - t0:.0f} s]")
            print("  processing time per batch inside the service (ms, p50 / p99 / max, batches):")
            for nid, (a, b, c, k) in proc.items():
                print(f"    {nid:<6} {a} / {b} / {c}  ({k} batches in)")
            a50, a99 = np.percentile(lat["A"], [50, 99])
            b50, b99 = np.percentile(lat["B"], [50, 99])
            c50, c99 = np.percentile(lat["C"], [50, 99])
            print(f"  added by prefilter (B - A): p50 {b50 - a50:+.3f} ms, p99 {b99 - a99:+.3f} ms")
            print(f"  added by wavelet_denoise (C - B, beyond its block wait): p50 {c50 - b50:+.3f} ms, "
                  f"p99 {c99 - b99:+.3f} ms")


if __name__ == "__main__":
    main()

"""gnss_fusion's memory over a long flight, in-process, without Zenoh (issue 17: the node grew
about 29 MB an hour in the 1 kHz soak of benchmarks/RESULTS.md).

    nice -n 10 .venv/bin/python benchmarks/bench_fusion_memory.py [--minutes 20] [--rate-hz 1000]
        [--rerun save|off] [--sink parts|single|no-footer] [--no-views] [--no-plots]
        [--model-period-s 60] [--track-period-s 60] [--marks-min 2 5 10 20] [--stream-sim]
        [--tracemalloc] [--top 12] [--keep DIR]

The service's own object (services/gnss_fusion/node.py ``GnssFusion``: the stage and its Rerun
views) is driven as the node drives it, by a stand-in for the runtime's node that has the
node's Rerun calls (``plot``, ``entity``, the status log and the status document, borrowed from
:class:`imuflow.runtime.node.Node`) and a real Rerun file sink in a temporary directory, opened
as the node opens it (``--sink parts``: :class:`imuflow.runtime.rerun_sink.PartedSave`), or as
one file (``single``: the node before issue 17's fix; ``no-footer``: one file without Rerun's
footer). Fed with the paper's flight lengthened to ``--minutes`` of sensor time at
``--rate-hz`` (batches of 1 s, fixes with the watermark; simulated before the run, so the
simulator's memory does not move the RSS, unless ``--stream-sim``) and, with
``--model-period-s`` above 0, an Allan model at each multiple of it (the soak's
``allan_monitor`` updates every 60 s; the simulated IMU's terms with a little jitter, so each
replaces the last). Only the decoding and encoding of messages is left out (stateless).

At each mark (minutes of sensor time) it prints the wall time, the RSS (VmRSS of
/proc/self/status), the memory tracemalloc traces (``--tracemalloc``), what pyarrow's pool
holds, the size of the .rrd parts written, and the sizes of what the stage and the views keep.
At the end: the growth between the second mark and the last, extrapolated to MB per hour of
sensor time, and with ``--tracemalloc`` the allocations that grew most over that span, grouped
by traceback (tracemalloc sees Python's and NumPy's allocations, not the Rerun SDK's Rust heap:
growth in RSS that tracemalloc does not see is outside Python). Tracing starts at the first
mark (it slows the run several times over).
"""

from __future__ import annotations

import argparse
import gc
import importlib
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from bench_allan import rss_mb      # this process's VmRSS, MB

REPO = Path(__file__).resolve().parents[1]


def arrow_mb() -> float:
    """What pyarrow's default memory pool holds, MB (the Rerun SDK builds its arrays there)."""
    import pyarrow

    return pyarrow.total_allocated_bytes() / 2 ** 20


def allan_model(rng, n_samples: int) -> dict:
    """An Allan model in the ``AllanResult.to_dict()`` form: N, B and K of every axis as the
    simulated IMU has them (the paper's, :meth:`imuflow.sim.imu_params.ImuErrorParams.paper`),
    jittered by 5 % so each model differs from the last."""
    from imuflow.sim.imu_params import ImuErrorParams

    p = ImuErrorParams.paper()
    axes = []
    for sensor, e in (("gyro", p.gyro), ("accel", p.accel)):
        for i, a in enumerate("xyz"):
            values = [float(np.ravel(v)[i] if np.size(v) > 1 else v)
                      for v in (e.white_noise, e.bias_instability, e.random_walk)]
            terms = {t: {"value": v * (1 + 0.05 * rng.standard_normal()), "valid": v > 0}
                     for t, v in zip("NBK", values)}
            axes.append({"axis": f"{sensor}_{a}", "terms": terms})
    return {"n_samples": n_samples, "axes": axes}


class BenchNode:
    """What the service uses of its node, without Zenoh: params, the inputs' completeness
    (:class:`imuflow.stages.harness.Streams`), counters, facts, warnings and notes, and the
    node's own Rerun calls on a real recording (``rr`` None: Rerun off)."""

    from imuflow.runtime.node import Node as _Node

    plot = _Node.plot
    entity = _Node.entity
    count = _Node.count
    warn = _Node.warn
    note = _Node.note
    _text_log = _Node._text_log
    status_markdown = _Node.status_markdown
    _status_document = _Node._status_document
    processing_time = _Node.processing_time
    del _Node

    def __init__(self, params: dict, rr, streams):
        import logging

        self.id = "ins"
        self.params = params
        self.rr = rr
        self.streams = streams
        self.log = logging.getLogger("bench.ins")
        self.config = SimpleNamespace(service_name="gnss_fusion")
        self.counters: dict = {}
        self.info: dict = {}
        self.warnings: list = []
        self.state, self.waiting_for, self.last_error = "running", "", ""
        self._named: set = set()
        self._status_text = None
        self._proc_s: list = []
        self.newest_t_ns: int | None = None
        self._rrd = None
        self.sent = 0

    def wired(self, name):
        return self.streams.wired(name)

    def watermark(self, name):
        return self.streams.watermark(name)

    def input_ended(self, name):
        return self.streams.input_ended(name)

    def _newest_t_ns(self):
        return self.newest_t_ns

    def send(self, output, arrays, fields=None):
        self.sent += 1


def kept(svc) -> dict:
    """Sizes of what the stage and its views keep (entries of each table)."""
    fus, e, v = svc.stage, svc.stage.ekf, svc.views
    return {"fixes": len(fus._fixes), "held": len(fus._held), "innovations": len(e.innovations),
            "checkpoints": len(e._checkpoints), "imu_buf": len(e._imu_buf),
            "events": len(e.events), "track_pts": sum(len(c) for c in v.track),
            "fix_pts": sum(len(c) for c in v.fix_pts), "warnings": len(svc.node.warnings)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=20.0, help="sensor time of the flight, min")
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--rerun", choices=["save", "off"], default="save")
    ap.add_argument("--sink", choices=["parts", "single", "no-footer"], default="parts",
                    help="Rerun file sink: in parts as the node saves (rerun_sink.PartedSave), "
                         "one file (the node before the fix), or one without a footer")
    ap.add_argument("--no-views", action="store_true", help="the stage alone, no views")
    ap.add_argument("--model-period-s", type=float, default=60.0,
                    help="an Allan model every this much sensor time (0: no noise input)")
    ap.add_argument("--track-period-s", type=float, default=60.0,
                    help="the views' map period (the soak's 60 s; the service default 10 s)")
    ap.add_argument("--marks-min", type=float, nargs="+", default=None,
                    help="minutes of sensor time to report at (default: 5 marks over the run)")
    ap.add_argument("--no-plots", action="store_true",
                    help="no time series (Node.plot): the views' map and track figures only")
    ap.add_argument("--stream-sim", action="store_true",
                    help="simulate batch by batch during the run (default: the whole flight "
                         "before it, so the simulator's memory does not move the RSS)")
    ap.add_argument("--tracemalloc", action="store_true", help="trace Python allocations")
    ap.add_argument("--frames", type=int, default=8, help="tracemalloc traceback depth")
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--keep", type=Path, default=None, help="a folder to keep the .rrd parts in")
    a = ap.parse_args(argv)

    from imuflow.manifest import builtin_manifest
    from imuflow.runtime.rerun_sink import PartedSave
    from imuflow.stages.harness import Streams
    from imuflow.stages.source_sim import SimSource

    sys.path.insert(0, str(REPO / "services"))
    service = importlib.import_module("gnss_fusion.node")

    marks = sorted(a.marks_min or [a.minutes * f for f in (0.1, 0.25, 0.5, 0.75, 1.0)])
    tmp = tempfile.TemporaryDirectory(prefix="bench_fusion_memory_")
    rr, rrd, sink = None, None, None
    if a.rerun == "save":
        import rerun as rr

        rr.init("imuflow-bench-fusion-memory", spawn=False, send_properties=False)
        (a.keep or Path(tmp.name)).mkdir(parents=True, exist_ok=True)
        rrd = (a.keep or Path(tmp.name)) / "ins.0.rrd"
        if a.sink == "parts":
            sink = PartedSave(rr, rrd)          # as the node saves (imuflow/runtime/node.py)
        else:     # before issue 17's fix: one file, its manifest kept to the end; or no footer
            rr.save(str(rrd), write_footer=a.sink == "single")
    wired = {"imu", "gnss"} | ({"noise"} if a.model_period_s > 0 else set())
    streams = Streams(wired)
    params = {**builtin_manifest("gnss_fusion").defaults(), "track_period_s": a.track_period_s}
    node = BenchNode(params, rr, streams)
    node._rrd = sink
    if a.no_plots:
        node.plot = lambda *args, **kw: None
    svc = service.GnssFusion(node)
    if a.no_views:
        svc.views.draw = lambda out: None
        svc.views.fixes = lambda fixes: None
        svc.views.finish = lambda: None
    src = SimSource.from_params({"scenario": "paper", "duration_s": a.minutes * 60.0,
                                 "rate_hz": a.rate_hz, "batch": int(a.rate_hz),
                                 "truth_decimation": 100, "seed": 1})
    rng = np.random.default_rng(1)
    period_ns = int(a.model_period_s * 1e9)
    next_model = period_ns
    print(f"gnss_fusion in-process: {a.minutes:g} min at {a.rate_hz:g} Hz, Rerun {a.rerun}, "
          f"views {'off' if a.no_views else 'on'}, model every {a.model_period_s:g} s, map every "
          f"{a.track_period_s:g} s, tracemalloc {'on' if a.tracemalloc else 'off'}", flush=True)
    print(f"{'min':>6} {'wall s':>7} {'RSS MB':>7} {'traced MB':>9} {'arrow MB':>8} {'rrd MB':>6}  kept",
          flush=True)
    batches = src.batches()
    if not a.stream_sim:
        # the whole flight first: the simulator's blocks (131,072 trajectory rows each) come
        # and go in RSS by tens of MB, which would hide the growth measured here
        batches = [SimpleNamespace(outputs={"imu": b.outputs["imu"], "gnss": b.outputs["gnss"]},
                                   watermark_ns=b.watermark_ns) for b in batches]
        gc.collect()
        print(f"flight simulated: {len(batches)} batches, RSS {rss_mb():.1f} MB", flush=True)
    rows, snaps, k, t0 = [], [], 0, time.perf_counter()
    last_status = 0
    for b in batches:
        o = b.outputs
        imu = o["imu"]
        t_end = int(imu.t_ns[-1])
        node.newest_t_ns = t_end
        streams.advance("gnss", b.watermark_ns)
        if len(o["gnss"]["t_ns"]):
            svc.send(svc.stage.process(o["gnss"], "gnss"))
            svc.views.fixes(o["gnss"])
        if period_ns and t_end >= next_model:
            svc.send(svc.stage.process(allan_model(rng, int(t_end * a.rate_hz / 1e9)), "noise"))
            next_model += period_ns
        t = time.perf_counter()
        svc.send(svc.stage.process(imu, "imu"))
        node.processing_time(time.perf_counter() - t)
        if t_end - last_status >= 1_000_000_000:     # the node's status, once a second
            last_status = t_end
            node._status_document()
        while k < len(marks) and t_end >= marks[k] * 60e9 - 1e6:
            if a.tracemalloc and k == 0:
                # from the first mark on (tracing the filter's every allocation from the start
                # would slow the run tenfold): what is alive at a later mark and was not at
                # an earlier one grew in between
                tracemalloc.start(a.frames)
            traced = tracemalloc.get_traced_memory()[0] / 2 ** 20 if a.tracemalloc else float("nan")
            r = (marks[k], time.perf_counter() - t0, rss_mb(), traced)
            rows.append(r)
            if a.tracemalloc:
                snaps.append(tracemalloc.take_snapshot().filter_traces(
                    [tracemalloc.Filter(False, tracemalloc.__file__)]))
            size = sum(p.stat().st_size for p in rrd.parent.glob("*.rrd")) / 2 ** 20 if rrd else 0.0
            print(f"{r[0]:6.1f} {r[1]:7.0f} {r[2]:7.1f} {r[3]:9.1f} {arrow_mb():8.1f} {size:6.1f}  "
                  f"{kept(svc)}", flush=True)
            k += 1
    streams.end("gnss")
    svc.on_end()
    if rr is not None:
        rr.disconnect()
    if len(rows) >= 3:
        (m0, _, r0, tr0), (m1, _, r1, tr1) = rows[1], rows[-1]
        per_h = 60.0 / (m1 - m0)
        print(f"\ngrowth {m0:g} -> {m1:g} min of sensor time: RSS {r1 - r0:+.1f} MB "
              f"({(r1 - r0) * per_h:+.1f} MB per hour, extrapolated)"
              + (f", traced {tr1 - tr0:+.1f} MB ({(tr1 - tr0) * per_h:+.1f} MB per hour)"
                 if a.tracemalloc else ""))
    if len(snaps) >= 3:
        print(f"\ntop {a.top} allocations grown {rows[1][0]:g} -> {rows[-1][0]:g} min, by traceback:")
        for st in snaps[-1].compare_to(snaps[1], "traceback")[:a.top]:
            print(f"\n{st.size_diff / 2 ** 20:+.2f} MB ({st.count_diff:+d} blocks), now "
                  f"{st.size / 2 ** 20:.2f} MB")
            for line in st.traceback.format():
                print("   ", line)
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())

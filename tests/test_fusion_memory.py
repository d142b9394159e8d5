"""Flat memory of the fusion over a long flight (issue 17: gnss_fusion grew about 29 MB an hour
in a 1 kHz soak): what its views keep for the map (services/gnss_fusion/views.py) stays
bounded over 20 min of 10 Hz rows (more than it keeps) while the map still spans the whole flight, the
stage's own tables (imuflow/stages/fusion.py, imuflow/ins/ekf.py) do not grow with the flight's
length, and the node's Rerun file is written in parts of a bounded number of chunks
(imuflow/runtime/rerun_sink.py PartedSave: Rerun's sink keeps a manifest row of every chunk of
an open file) that merge into every row logged. Sizes of structures, not RSS (which a busy
machine makes noisy); benchmarks/bench_fusion_memory.py measures the RSS."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from imuflow.runtime.node import Node
from imuflow.runtime.rerun_sink import PartedSave, merge, verify
from imuflow.stages.base import Report
from imuflow.stages.fusion import Fusion
from imuflow.stages.harness import Streams
from imuflow.stages.source_sim import SimSource

REPO = Path(__file__).resolve().parents[1]


def fusion_views():
    spec = importlib.util.spec_from_file_location(
        "gnss_fusion_views", REPO / "services" / "gnss_fusion" / "views.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class ViewsNode:
    """What the views use of a node: its id, params, entity paths, ``plot`` (the Node's own)
    and a real Rerun recording saved to a file."""

    id = "ins"
    plot = Node.plot
    entity = Node.entity

    def __init__(self, path, part_chunks=None):
        import rerun as rr

        rr.init("test-fusion-views", spawn=False)
        self._rrd = None
        if part_chunks is None:
            rr.save(str(path))
        else:       # as the node saves (Node._init_rerun)
            self._rrd = PartedSave(rr, path, part_chunks)
        self.rr, self._named, self.params = rr, set(), {"track_period_s": 10.0}


def rows(t0_s, n, rate_hz=10.0):
    """``n`` navigation rows at ``rate_hz`` from ``t0_s``: a circle of 2 km at 47 N."""
    t = t0_s + np.arange(n) / rate_hz
    ang = 2 * np.pi * t / 600.0
    sol = SimpleNamespace(t_ns=(t * 1e9).astype(np.int64),
                          lat_rad=np.radians(47.0 + 0.018 * np.sin(ang)),
                          lon_rad=np.radians(8.0 + 0.026 * np.cos(ang)),
                          gyro_bias=np.zeros((n, 3)), accel_bias=np.zeros((n, 3)))
    return SimpleNamespace(solution=sol, std=np.ones((n, 15)), flags=np.zeros(n, np.uint32),
                           innovation_t_ns=sol.t_ns[:1], innovation_nis=np.ones(1))


def test_the_map_track_and_fixes_stay_bounded_over_a_long_flight_and_span_it(tmp_path):
    views_mod = fusion_views()
    views = views_mod.FusionViews(ViewsNode(tmp_path / "ins.rrd"))
    bound = 2 * views_mod.MAX_MAP_POINTS
    first_ll = None
    for k in range(120):                             # 20 min of 10 Hz rows, 10 s a batch
        out = rows(10.0 * k, 100)
        if first_ll is None:
            first_ll = (np.degrees(out.solution.lat_rad[0]), np.degrees(out.solution.lon_rad[0]))
        t = out.solution.t_ns[::10]                  # a fix a second
        views.fixes({"t_ns": t, "lat_deg": np.degrees(out.solution.lat_rad[::10]),
                     "lon_deg": np.degrees(out.solution.lon_rad[::10])})
        views.draw(out)
        kept = sum(len(c) for c in views.track)
        assert len(views.track) <= 2 and kept <= bound + 100, (k, len(views.track), kept)
        assert sum(len(c) for c in views.fix_pts) <= bound + 10
    views.finish()
    (track,) = views.track
    # 12,000 rows seen, at most 2 x MAX_MAP_POINTS kept, from the first row to the last
    assert views_mod.MAX_MAP_POINTS <= len(track) <= bound
    np.testing.assert_allclose(track[0], first_ll, atol=1e-12)
    last = rows(1190.0, 100).solution
    np.testing.assert_allclose(track[-1], (np.degrees(last.lat_rad[-1]), np.degrees(last.lon_rad[-1])),
                               atol=1e-3)   # the newest rows kept at full density, within 1e-3 deg


def log_flight(node, batches):
    """``batches`` of 10 s of 10 Hz rows through the views into ``node``'s recording."""
    views = fusion_views().FusionViews(node)
    for k in range(batches):
        out = rows(10.0 * k, 100)
        views.fixes({"t_ns": out.solution.t_ns[::10], "lat_deg": np.degrees(out.solution.lat_rad[::10]),
                     "lon_deg": np.degrees(out.solution.lon_rad[::10])})
        views.draw(out)
        if node._rrd is not None:
            assert node._rrd.chunks < node._rrd.part_chunks   # what the open part's manifest holds
    views.finish()
    node.rr.disconnect()


def entity_rows(path) -> dict:
    """Rows of each time-varying entity of a recording file."""
    from rerun.chunk import RrdReader

    n: dict = {}
    for c in RrdReader(str(path)).stream().to_chunks():
        if not c.is_static:
            n[c.entity_path] = n.get(c.entity_path, 0) + c.num_rows
    return n


def test_the_rerun_file_is_written_in_bounded_parts_that_merge_into_every_row(tmp_path):
    # Rerun's file sink keeps a row of its footer's manifest for every chunk of the open file
    # (about 2.9 kB a chunk with the fusion's figures: 60 MB per hour of sensor time at a batch a
    # second, in one file); the node opens a new part every part_chunks chunks
    whole = ViewsNode(tmp_path / "whole.rrd")        # one file, as before the parts
    log_flight(whole, 18)                            # 3 min of rows
    folder = tmp_path / "rerun"
    folder.mkdir()
    node = ViewsNode(folder / "ins.0.rrd", part_chunks=30)
    log_flight(node, 18)
    parts = sorted(folder.glob("*.rrd"))
    # six series a batch (innovation, std, biases, outage, aligned): 108 chunks, four parts
    assert len(parts) == 4 and node._rrd.part == 3, parts
    for p in parts:                                   # each closed with its footer
        ok, msg = verify(p)
        assert ok, (p, msg)
    ok, msg = merge(parts, tmp_path / "pipeline.rrd")
    assert ok, msg
    # the merged parts hold what the one file holds: every row of every series, every map and
    # track figure
    n, expected = entity_rows(tmp_path / "pipeline.rrd"), entity_rows(tmp_path / "whole.rrd")
    assert n == expected
    assert n["/ins/std"] == 1800 and n["/ins/innovation"] == 18 and n["/ins/map/track"] >= 18


def sizes(fus):
    e = fus.ekf
    return {"fixes": len(fus._fixes), "fix_times": fus._fix_times.size, "held": len(fus._held),
            "checkpoints": len(e._checkpoints), "imu_buf": len(e._imu_buf),
            "applied": len(e._applied), "pending": len(e._pending), "unseen": len(e._unseen),
            "unseen_q": len(e._unseen_q), "events": len(e.events)}


def test_the_stage_tables_do_not_grow_with_the_flight():
    # 40 min of the paper's flight at 200 Hz, fed as a node feeds it (fixes with the watermark)
    src = SimSource.from_params({"scenario": "paper", "duration_s": 2400.0, "rate_hz": 200.0,
                                 "batch": 200, "truth_decimation": 1000})
    streams = Streams({"imu", "gnss"})
    fus = Fusion.from_params(report=Report(), streams=streams)
    first_half: dict = {}
    for b in src.batches():
        o = b.outputs
        streams.advance("gnss", b.watermark_ns)
        if len(o["gnss"]["t_ns"]):
            fus.process(o["gnss"], "gnss")
        fus.process(o["imu"], "imu")
        t_s = (int(o["imu"].t_ns[-1]) - 0) / 1e9
        now = sizes(fus)
        if t_s <= 1200.0:
            first_half = {k: max(v, first_half.get(k, 0)) for k, v in now.items()}
        else:
            # twice the flight, not twice the tables: nothing exceeds what the first half
            # needed, but for the pruning's step of 64 fixes
            for k, v in now.items():
                assert v <= first_half[k] + (64 if k in ("fixes", "fix_times") else 2), \
                    (t_s, k, v, first_half[k])
    streams.end("gnss")
    fus.finish()
    assert len(fus.ekf.innovations) >= 2300          # a fix a second, read as they come
    assert fus.ekf.innovations.maxlen == 10_000      # and capped (about 0.7 kB each)

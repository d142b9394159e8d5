"""Flat memory of the fusion over a long flight (issue 17: gnss_fusion grew about 29 MB an hour
in a 1 kHz soak): what its views keep for the map (services/gnss_fusion/views.py) stays
bounded over 20 min of 10 Hz rows (more than it keeps) while the map still spans the whole flight, and the
stage's own tables (imuflow/stages/fusion.py, imuflow/ins/ekf.py) do not grow with the flight's
length. Sizes of structures, not RSS (which a busy machine makes noisy)."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from imuflow.runtime.node import Node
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

    def __init__(self, path):
        import rerun as rr

        rr.init("test-fusion-views", spawn=False)
        rr.save(str(path))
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

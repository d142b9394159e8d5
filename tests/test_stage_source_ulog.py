"""The ULog source stage in-process (imuflow/stages/source_ulog.py): every sample of the log
sent once, in time order, each batch under its watermark; the fusion fed the batches aligns
and navigates; pacing, stop, a cut log, bad params by field."""

import time

import numpy as np
import pytest
from pyulog import ULog

from conftest import SHARED_DATA
from imuflow.errors import UserInputError
from imuflow.stages import harness
from imuflow.stages.base import ParamError
from imuflow.stages.fusion import Fusion
from imuflow.stages.source_ulog import UlogSource

SITL = SHARED_DATA / "px4" / "sample_logging_tagged_and_default_params.ulg"
SMALL = SHARED_DATA / "px4" / "sample_log_small.ulg"
pytestmark = pytest.mark.skipif(not SITL.exists() or not SMALL.exists(),
                                reason="the shared PX4 logs are not in ../shared/data/px4")


def times(value):
    return value["t_ns"] if isinstance(value, dict) else value.t_ns


def pyulog_times(path, topic, field="timestamp"):
    return ULog(str(path), [topic]).get_dataset(topic).data[field].astype(np.int64) * 1000


@pytest.mark.parametrize("path", [SITL, SMALL], ids=["sitl", "cubeorange"])
def test_every_sample_is_sent_once_in_time_order_under_its_batch_watermark(path):
    run = harness.run_source(UlogSource, {"path": str(path), "batch_s": 0.25})
    want = {"imu": pyulog_times(path, "sensor_combined"),
            "gnss": pyulog_times(path, "vehicle_gps_position"),
            "mag": pyulog_times(path, "vehicle_magnetometer", "timestamp_sample"
                                if path == SITL else "timestamp"),
            "reference": pyulog_times(path, "vehicle_local_position", "timestamp_sample"
                                      if path == SITL else "timestamp")}
    for name, t in want.items():
        got = np.concatenate([times(v) for v in run.outputs[name]])
        np.testing.assert_array_equal(got, t)
    marks = np.array(run.watermarks)
    assert np.all(np.diff(marks) > 0)
    # every batch holds exactly the samples after the previous watermark up to its own
    batches = list(UlogSource.from_params({"path": str(path), "batch_s": 0.25}).batches())
    prev = -1
    for b in batches:
        for name, value in b.outputs.items():
            t = times(value)
            assert np.all((t > prev) & (t <= b.watermark_ns)), name
        assert "gnss" in b.outputs                    # its watermark reaches the fusion
        assert b.watermark_ns - prev <= 250_000_000 or prev == -1
        prev = b.watermark_ns
    assert run.outputs["imu1"] == [] and run.outputs["imu2"] == []


def test_the_summary_and_the_log_description_reach_the_report():
    run = harness.run_source(UlogSource, {"path": str(SITL)})
    rep = run.report
    assert "imu 2028 from sensor_combined[0]" in rep.info["summary"]
    assert "truth 109 from vehicle_global_position_groundtruth[0]" in rep.info["summary"]
    assert rep.counters["sent_gnss"] == 190 and rep.counters["ulog_gnss_no_fix"] == 146
    assert "PX4_SITL" in rep.info["log"] and rep.info["source_mag"] == "vehicle_magnetometer[0]"
    assert any("altitude 0 in every row" in w.message for w in rep.warnings)
    assert any("tagged message test" in n.message for n in rep.notes)


def test_the_fusion_fed_the_batches_aligns_on_the_first_3d_fix_and_navigates():
    streams = harness.Streams(("imu", "gnss"))
    fusion = Fusion.from_params({"align": "static"}, streams=streams)
    rows = []
    for b in UlogSource.from_params({"path": str(SITL)}).batches():
        if "imu" in b.outputs:
            rows.append(fusion.process(b.outputs["imu"], "imu"))
        streams.advance("gnss", b.watermark_ns)
        rows.append(fusion.process(b.outputs["gnss"], "gnss"))
    streams.end("imu")
    streams.end("gnss")
    rows.append(fusion.finish())
    sol = [r.solution for r in rows if r is not None]
    t = np.concatenate([s.t_ns for s in sol])
    lat = np.concatenate([s.lat_rad for s in sol])
    gps = ULog(str(SITL), ["vehicle_gps_position"]).get_dataset("vehicle_gps_position").data
    first_3d = gps["timestamp"][gps["fix_type"] >= 3][0] * 1000
    aligned = np.isfinite(lat)
    assert aligned.any() and t[aligned][0] >= first_3d
    assert np.isnan(lat[t < first_3d]).all()
    for s in sol:
        ok = np.isfinite(s.lat_rad)
        assert np.isfinite(s.vel_ned[ok]).all() and np.isfinite(s.quat[ok]).all()
    assert fusion.report.counters["ekf_fixes_used"] > 20


def test_speed_one_is_real_time_and_zero_as_fast_as_taken():
    t0 = time.monotonic()
    n = sum(1 for _ in UlogSource.from_params({"path": str(SITL), "speed": 20.0}).batches())
    paced = time.monotonic() - t0
    span = 10.85   # s of sensor time in the log
    assert n and paced >= (span - 0.2) / 20 - 0.05
    t0 = time.monotonic()
    sum(1 for _ in UlogSource.from_params({"path": str(SITL), "speed": 0.0}).batches())
    assert time.monotonic() - t0 < paced


def test_stop_ends_the_batches_at_the_next_step():
    src = UlogSource.from_params({"path": str(SITL)})
    it = src.batches()
    next(it)
    src.stop()
    assert list(it) == []


def test_a_cut_log_is_sent_as_far_as_it_goes_with_a_warning(tmp_path):
    raw = SITL.read_bytes()
    short = tmp_path / "cut.ulg"
    short.write_bytes(raw[:len(raw) // 2])
    run = harness.run_source(UlogSource, {"path": str(short)})
    assert run.report.counters["truncated_files"] == 1
    assert any("cut short" in w.message and str(short) in w.message for w in run.report.warnings)
    assert "cut short at byte" in run.report.info["summary"]
    n = sum(len(v) for v in run.outputs["imu"])
    assert 0 < n < 2028


def test_a_log_with_nothing_readable_is_a_user_error(tmp_path):
    short = tmp_path / "cut.ulg"
    short.write_bytes(SITL.read_bytes()[:3000])
    with pytest.raises(UserInputError, match="nothing to send"):
        UlogSource.from_params({"path": str(short)})


def test_a_file_that_is_not_a_ulog_is_refused_by_field(tmp_path):
    bad = tmp_path / "flight.ulg"
    bad.write_text("not a log")
    with pytest.raises(ParamError) as e:
        UlogSource.from_params({"path": str(bad)})
    assert e.value.field == "path" and str(bad) in str(e.value)
    assert [f for f, _ in UlogSource.check({"path": str(bad)})] == ["path"]
    assert list(UlogSource.check({"path": str(SITL)})) == []


def test_an_imu_topic_the_log_lacks_is_refused_by_field(tmp_path):
    u = ULog(str(SMALL), ["sensor_combined", "vehicle_gps_position"])
    only = tmp_path / "only_combined.ulg"
    u.write_ulog(str(only))
    with pytest.raises(ParamError) as e:
        UlogSource.from_params({"path": str(only), "imu_topic": "vehicle_imu"})
    assert e.value.field == "imu_topic" and "sensor_combined" in e.value.message


def test_the_imu_instances_of_vehicle_imu_are_three_outputs():
    run = harness.run_source(UlogSource, {"path": str(SMALL), "imu_topic": "vehicle_imu"})
    for out in ("imu", "imu1", "imu2"):
        assert sum(len(v) for v in run.outputs[out]) == 12
        assert run.outputs[out][0].sensor_id.startswith("ulog:vehicle_imu:")


def test_imu_arrival_is_when_the_replay_sends_it_not_the_log_clock():
    before = time.time_ns()
    run = harness.run_source(UlogSource, {"path": str(SMALL)})
    after = time.time_ns()
    arrival = np.concatenate([b.arrival_ns for b in run.outputs["imu"]])
    assert arrival.size == len(pyulog_times(SMALL, "sensor_combined"))
    assert before <= arrival.min() and arrival.max() <= after

"""Exports of any file (imuflow/io/export.py), read back by rosbags, numpy and imuflow's own
codec: values, frames, covariances from the data, times that never go negative, and no
partial file after a failure."""

import numpy as np
import pytest

from imuflow.errors import UserInputError
from imuflow.imu import ImuSamples
from imuflow.io import export
from imuflow.io.mcap_io import McapRecorder, ValueWriter, iter_messages
from imuflow.io.readers import open_log
from imuflow.msg.codec import codec

from bag_helpers import write_bag


def recording(path, t0_ns=-150_000_000, n=300, noise=True):
    """An imuflow recording whose IMU starts before 0 (an old prefilter's), with GNSS, an
    Allan model and navigation rows with their 1-sigma."""
    from imuflow.ins.strapdown import NavSolution
    from imuflow.io.readers import NavBatch

    rng = np.random.default_rng(3)
    t = t0_ns + np.arange(n) * 10_000_000
    rec = McapRecorder(path)
    vw = ValueWriter(rec, "sim")
    if noise:
        axes = [{"axis": f"{s}_{a}", "tau_s": [], "adev": [], "adev_lo": [], "adev_hi": [],
                 "terms": {k: {"value": (1e-3 if s == "gyro" else 2e-3) if k == "N" else 0.0,
                               "lo": None, "hi": None, "valid": True}
                           for k in "QNBKR"}} for s in ("gyro", "accel") for a in "xyz"]
        vw.write("imuflow/p/allan/noise", "noise", {"axes": axes, "sensor_time_ns": 0})
    vw.write("imuflow/p/sim/imu", "imu", ImuSamples(t, rng.normal(size=(n, 3)),
                                                    rng.normal(size=(n, 3)), 100.0, "sim"))
    vw.write("imuflow/p/sim/gnss", "gnss", {"t_ns": np.array([0, 1_000_000_000]),
                                            "lat_deg": np.array([40.0, 40.0001]),
                                            "lon_deg": np.array([120.0, 120.0]),
                                            "alt_m": np.array([5.0, 5.0]),
                                            "h_acc_m": np.array([1.5, 1.5]),
                                            "v_acc_m": np.array([2.5, 2.5]), "sensor_id": "sim"})
    k = 3
    sol = NavSolution(np.array([0, 100_000_000, 200_000_000]), np.radians(np.full(k, 40.0)),
                      np.radians(np.full(k, 120.0)), np.full(k, 5.0), np.zeros((k, 3)),
                      np.tile([1.0, 0, 0, 0], (k, 1)))
    vw.write("imuflow/p/ins/nav", "nav", NavBatch(sol, np.full((k, 15), 0.5), "estimate"))
    rec.close()
    return path, t


def read_bag(path):
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([path]) as r:
        for c, stamp, data in r.messages():
            out.setdefault(c.topic, []).append((stamp, r.deserialize(data, c.msgtype)))
    return out


def test_ros2_bag_of_a_recording_with_times_before_zero(tmp_path):
    src, t = recording(tmp_path / "in.mcap")
    rep = export.export_ros2(open_log(src), tmp_path / "bag")
    msgs = read_bag(tmp_path / "bag")
    imu = msgs["/sim/imu"]
    kept = t[t >= 0]
    assert [s for s, _ in imu] == kept.tolist()                      # bag time = sensor time
    assert rep.dropped == {"/sim/imu: time before 0 or after 2^31 s (a ROS 2 stamp cannot "
                           "hold it)": int((t < 0).sum())}
    m = imu[0][1]
    # the noise model's N at 100 Hz: N^2 f per sample
    np.testing.assert_allclose(np.diag(m.angular_velocity_covariance.reshape(3, 3)), 1e-6 * 100)
    np.testing.assert_allclose(np.diag(m.linear_acceleration_covariance.reshape(3, 3)), 4e-6 * 100)
    fix = msgs["/sim/gnss"][0][1]
    assert fix.position_covariance_type == 2
    np.testing.assert_allclose(fix.position_covariance[[0, 4, 8]], [2.25, 2.25, 6.25])
    odom = msgs["/ins/nav"]
    assert len(odom) == 3 and odom[0][1].pose.pose.position.x == pytest.approx(0, abs=1e-9)
    np.testing.assert_allclose(np.diag(odom[0][1].pose.covariance.reshape(6, 6))[:3], 0.25)
    assert len(msgs["/ins/nav/fix"]) == 3


def test_without_a_noise_model_imu_covariance_is_unknown_and_said(tmp_path):
    src, _ = recording(tmp_path / "in.mcap", t0_ns=0, noise=False)
    rep = export.export_ros2(open_log(src), tmp_path / "one.mcap")
    assert any("no noise model known" in n for n in rep.notes)
    m = read_bag(tmp_path / "one.mcap")["/sim/imu"][0][1]
    assert not m.angular_velocity_covariance.any()


def test_a_bag_folder_exports_back_to_the_same_values(tmp_path):
    path, t, gyro, accel, _ = write_bag(tmp_path / "in")
    export.export_ros2(open_log(path), tmp_path / "out")
    got = read_bag(tmp_path / "out")["/imu/data"]
    assert [s for s, _ in got] == t.tolist()
    np.testing.assert_allclose([m.angular_velocity.y for _, m in got], gyro[:, 1])


def test_csv_export_round_trips_exactly(tmp_path):
    path, t, gyro, accel, _ = write_bag(tmp_path / "in")
    export.export_csv(open_log(path), tmp_path / "x.csv")
    text = (tmp_path / "x.csv").read_text()
    assert text.startswith("# imuflow export csv of") and "gyro rad/s" in text
    a = np.loadtxt(tmp_path / "x.csv", delimiter=",", skiprows=3, dtype=np.float64)
    np.testing.assert_array_equal(a[:, 1:4], gyro * [1, -1, -1])
    back = open_log(tmp_path / "x.csv")
    parts = list(back.imu())
    np.testing.assert_array_equal(np.concatenate([p.t_ns for p in parts]), t)
    np.testing.assert_array_equal(np.concatenate([p.accel for p in parts]), accel * [1, -1, -1])


def test_mcap_export_holds_imuflow_messages(tmp_path):
    path, t, gyro, _, fixes = write_bag(tmp_path / "in")
    export.export_mcap(open_log(path), tmp_path / "x.mcap")
    by = {}
    for topic, schema, enc, data, _, _ in iter_messages(tmp_path / "x.mcap"):
        m = codec(schema).decode(data)
        by.setdefault(topic, []).append(m)
    imu = np.concatenate([m["sensor_time_ns"] for m in by["imuflow/in/imu/data"]])
    np.testing.assert_array_equal(imu, t)
    assert sum(len(m) for m in by["imuflow/in/log/fix"]) == len(fixes)


def test_a_failed_export_leaves_no_file(tmp_path, monkeypatch):
    path, *_ = write_bag(tmp_path / "in")
    reader = open_log(path)
    real = reader.values

    def broken(names=None):          # the disk fills after the first chunk
        yield next(iter(real(names)))
        raise RuntimeError("disk full")

    monkeypatch.setattr(reader, "values", broken)
    for fn, out in ((export.export_ros2, "bag"), (export.export_ros2, "b.mcap"),
                    (export.export_csv, "x.csv"), (export.export_mcap, "x.mcap")):
        with pytest.raises(RuntimeError):
            fn(reader, tmp_path / out)
        assert not (tmp_path / out).exists() and not (tmp_path / f"{out}.part").exists()


def test_an_absent_stream_is_refused_before_anything_is_written(tmp_path):
    path, *_ = write_bag(tmp_path / "in")
    with pytest.raises(UserInputError, match="no stream '/nope'; streams: /imu/data"):
        export.export_ros2(open_log(path), tmp_path / "bag", ["/nope"])
    assert not (tmp_path / "bag").exists()

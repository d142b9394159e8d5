"""Recordings: record, replay, record again (bit for bit); ROS 2 bags; truncated files."""

import os
import signal

import numpy as np
import pytest

from conftest import wait_for
from imuflow.io.mcap_io import ReadReport, iter_messages
from imuflow.msg.codec import codec


def samples_by_topic(path):
    out = {}
    for topic, schema, enc, data, _, _ in iter_messages(path):
        if enc == "protobuf":
            m = codec(schema).decode(data)
            if len(m):
                out.setdefault(topic, []).append({k: v.copy() for k, v in m.arrays.items() if v.size})
    return {t: {k: np.concatenate([b[k] for b in bs]) for k in bs[0]} for t, bs in out.items()}


def test_record_replay_record_gives_the_same_samples_bit_for_bit(pipeline_run):
    first = pipeline_run({"name": "a", "rerun": {"enabled": False},
                          "record": {"path": "run/topics.mcap"},
                          "nodes": [{"id": "synth", "service": "source_synth",
                                     "params": {"rate_hz": 400, "batch": 37, "duration_s": 2, "realtime": False}}]})
    with first:
        assert first.wait()[0] == 0
    rec1 = first.tmp / "run" / "topics.mcap"
    second = pipeline_run({"name": "b", "rerun": {"enabled": False},
                           "record": {"path": "run/topics.mcap"},
                           "nodes": [{"id": "replay", "service": "source_mcap",
                                      "params": {"path": str(rec1), "speed": 0.0}},
                                     {"id": "hop", "service": "passthrough", "inputs": {"imu": "replay/imu"}}]})
    with second:
        code, out = second.wait()
    assert code == 0, out
    a = samples_by_topic(rec1)["imuflow/a/synth/imu"]
    b = samples_by_topic(second.tmp / "run" / "topics.mcap")
    for topic in ("imuflow/b/replay/imu", "imuflow/b/hop/imu"):
        assert set(b[topic]) == set(a)
        for k in a:
            if k != "arrival_time_ns":
                assert a[k].tobytes() == b[topic][k].tobytes(), (topic, k)
        # arrival: when the replay sent the sample (for latency), after the first recording
        assert b[topic]["arrival_time_ns"].min() > a["arrival_time_ns"].max()
    assert a["sensor_time_ns"].size == 800


def test_ros2_bag_replays_with_values_converted_to_frd(pipeline_run, tmp_path):
    from mcap_ros2.writer import Writer

    from imuflow.io import ros2

    n = 250
    t = 1_700_000_000_000_000_000 + np.arange(n) * 5_000_000   # 200 Hz
    gyro_flu = np.column_stack([np.full(n, 0.1), np.full(n, 0.2), np.full(n, 0.3)])
    accel_flu = np.column_stack([np.zeros(n), np.zeros(n), np.full(n, 9.81)])   # at rest, z up
    bag = tmp_path / "bag.mcap"
    with open(bag, "wb") as f:
        w = Writer(f)
        s_imu = w.register_msgdef(ros2.IMU_TYPE, ros2.IMU_MSGDEF)
        s_fix = w.register_msgdef(ros2.NAVSATFIX_TYPE, ros2.NAVSATFIX_MSGDEF)
        s_vel = w.register_msgdef(ros2.TWIST_COV_TYPE, ros2.TWIST_COV_MSGDEF)
        for i in range(n):
            w.write_message("/imu/data", s_imu, {
                "header": {"stamp": {"sec": int(t[i] // 10**9), "nanosec": int(t[i] % 10**9)}, "frame_id": "imu"},
                "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}, "orientation_covariance": [0.0] * 9,
                "angular_velocity": dict(zip("xyz", gyro_flu[i])), "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": dict(zip("xyz", accel_flu[i])), "linear_acceleration_covariance": [0.0] * 9},
                log_time=int(t[i]), publish_time=int(t[i]))
            if i % 200 == 0:
                w.write_message("/fix", s_fix, {
                    "header": {"stamp": {"sec": int(t[i] // 10**9), "nanosec": int(t[i] % 10**9)}, "frame_id": "gps"},
                    "status": {"status": 0, "service": 1}, "latitude": 40.0, "longitude": 120.0, "altitude": 5000.0,
                    "position_covariance": [4.0, 0, 0, 0, 4.0, 0, 0, 0, 9.0], "position_covariance_type": 2},
                    log_time=int(t[i]), publish_time=int(t[i]))
                # the receiver's velocity, ENU (REP 103): east 1, north 2, up 0.5 m/s
                w.write_message("/fix_velocity", s_vel, {
                    "header": {"stamp": {"sec": int(t[i] // 10**9), "nanosec": int(t[i] % 10**9)}, "frame_id": "gps"},
                    "twist": {"twist": {"linear": {"x": 1.0, "y": 2.0, "z": 0.5}, "angular": {"x": 0, "y": 0, "z": 0}},
                              "covariance": [0.0] * 36}}, log_time=int(t[i]), publish_time=int(t[i]))
        w.finish()
    run = pipeline_run({"name": "r", "rerun": {"enabled": False}, "record": {"path": "run/topics.mcap"},
                        "nodes": [{"id": "replay", "service": "source_mcap",
                                   "params": {"path": str(bag), "batch": 100}}]})
    with run:
        code, out = run.wait()
    assert code == 0, out
    got = samples_by_topic(run.tmp / "run" / "topics.mcap")
    imu = got["imuflow/r/replay/imu"]
    assert np.array_equal(imu["sensor_time_ns"], t)
    assert np.allclose(imu["gyro_y"], -0.2) and np.allclose(imu["gyro_z"], -0.3)
    assert np.allclose(imu["accel_z"], -9.81)      # FRD: at rest the specific force points up = -z
    fix = got["imuflow/r/replay/gnss"]
    assert fix["lat_deg"].tolist() == [40.0, 40.0] and np.allclose(fix["h_acc_m"], 2.0)
    assert np.allclose(fix["v_acc_m"], 3.0) and fix["fix_type"].tolist() == [3, 3]
    # the fix_velocity of the same stamps, in NED
    assert fix["vel_n"].tolist() == [2.0, 2.0] and fix["vel_e"].tolist() == [1.0, 1.0]
    assert fix["vel_d"].tolist() == [-0.5, -0.5]


def test_ros2_magnetic_field_replays_in_tesla_frd(pipeline_run, tmp_path):
    from mcap_ros2.writer import Writer

    from imuflow.io import ros2

    n = 30
    t = 1_700_000_000_000_000_000 + np.arange(n) * 20_000_000   # 50 Hz
    field_flu = np.array([20e-6, 5e-6, -40e-6])                   # T, z up: a downward field
    bag = tmp_path / "mag.mcap"
    with open(bag, "wb") as f:
        w = Writer(f)
        s_imu = w.register_msgdef(ros2.IMU_TYPE, ros2.IMU_MSGDEF)
        s_mag = w.register_msgdef(ros2.MAGNETIC_FIELD_TYPE, ros2.MAGNETIC_FIELD_MSGDEF)
        for i in range(n):
            stamp = {"sec": int(t[i] // 10**9), "nanosec": int(t[i] % 10**9)}
            w.write_message("/imu/data", s_imu, {
                "header": {"stamp": stamp, "frame_id": "imu"},
                "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}, "orientation_covariance": [0.0] * 9,
                "angular_velocity": {"x": 0, "y": 0, "z": 0}, "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": {"x": 0, "y": 0, "z": 9.81},
                "linear_acceleration_covariance": [0.0] * 9}, log_time=int(t[i]), publish_time=int(t[i]))
            w.write_message("/imu/mag", s_mag, {
                "header": {"stamp": stamp, "frame_id": "imu"},
                "magnetic_field": dict(zip("xyz", field_flu)), "magnetic_field_covariance": [0.0] * 9},
                log_time=int(t[i]), publish_time=int(t[i]))
        w.finish()
    run = pipeline_run({"name": "r", "rerun": {"enabled": False}, "record": {"path": "run/topics.mcap"},
                        "nodes": [{"id": "replay", "service": "source_mcap",
                                   "params": {"path": str(bag), "batch": 8}}]})
    with run:
        code, out = run.wait()
    assert code == 0, out
    mag = samples_by_topic(run.tmp / "run" / "topics.mcap")["imuflow/r/replay/mag"]
    assert np.array_equal(mag["sensor_time_ns"], t)
    # FLU -> FRD: y and z change sign; tesla as sent
    assert np.allclose(mag["mag_x"], 20e-6) and np.allclose(mag["mag_y"], -5e-6)
    assert np.allclose(mag["mag_z"], 40e-6)


def test_truncated_recording_replays_what_is_readable_and_says_where(pipeline_run, tmp_path):
    from imuflow.io.mcap_io import McapRecorder
    from imuflow.msg.codec import Header
    from imuflow.msg.imu import imu_arrays

    path = tmp_path / "full.mcap"
    rec = McapRecorder(path, chunk_bytes=20_000)
    for i in range(100):
        t = np.arange(i * 50, (i + 1) * 50) * 10_000_000
        rec.write("imuflow/x/sim/imu", "ImuBatch", codec("ImuBatch").encode(
            Header(seq=i, node="sim"), {"nominal_rate_hz": 100.0}, imu_arrays(t, np.zeros((50, 3)), np.zeros((50, 3)))),
            log_time_ns=int(t[0]))
    rec.close()
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2 + 123])       # inside a chunk, no summary
    report = ReadReport()
    n = sum(1 for _ in iter_messages(cut, report=report))
    assert 0 < n < 100 and not report.complete and "stopped after" in report.error
    run = pipeline_run({"name": "t", "rerun": {"enabled": False},
                        "nodes": [{"id": "replay", "service": "source_mcap", "params": {"path": str(cut)}},
                                  {"id": "sink", "service": "sink", "inputs": {"imu": "replay/imu"}}]})
    with run:
        code, out = run.wait()
    assert code == 0, out
    s = run.summary()
    assert s["nodes"]["sink"]["counters"]["samples_in"] == n * 50
    assert s["nodes"]["replay"]["counters"]["truncated_files"] >= 1
    assert "replay stopped early" in out
    # the sink's latency is the pipeline's, from the replay's arrival stamps (not decades
    # since the recording's sensor clock)
    assert 0 < float(s["nodes"]["sink"]["info"]["latency_p50_ms"]) < 60_000


def test_not_an_mcap_file_is_refused_clearly(pipeline_run, tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"hello, not mcap")
    run = pipeline_run({"name": "t", "rerun": {"enabled": False},
                        "nodes": [{"id": "replay", "service": "source_mcap", "params": {"path": str(bad)}},
                                  {"id": "sink", "service": "sink", "inputs": {"imu": "replay/imu"}}]})
    with run:
        code, out = run.wait()
    assert code == 1
    assert "not an MCAP file" in out and "Traceback" not in out


def test_recorder_killed_mid_run_leaves_a_readable_file(pipeline_run):
    run = pipeline_run({"name": "k", "rerun": {"enabled": False},
                        "record": {"path": "run/topics.mcap"},
                        "nodes": [{"id": "synth", "service": "source_synth",
                                   "params": {"rate_hz": 2000, "batch": 100, "duration_s": 0, "realtime": True}}]})
    with run:
        run.wait_status("record", lambda st: st.counters["messages_in"] >= 300, what="recorded messages")
        os.kill(run.nodes()["record"]["pid"], signal.SIGKILL)
        wait_for(lambda: run.nodes()["record"]["state"] != "running", what="recorder death noticed")
        run.proc.send_signal(signal.SIGINT)
        run.wait()
    report = ReadReport()
    n = sum(1 for _ in iter_messages(run.tmp / "run" / "topics.mcap", report=report))
    assert n >= 100, (n, report)          # every complete chunk is there
    assert not report.complete             # no summary: the writer was killed

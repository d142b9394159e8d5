"""The sources as stages in-process (imuflow/stages/source_*.py): the simulator's batches
against its offline run, a real ArduPilot SITL log, a ROS 2 bag read with mcap-ros2 in the
test, a ROS 2 bag with a receiver's fix_velocity written with mcap-ros2 here, the synthetic
source's noise, the pacing, and the MAVLink source refusing a PX4 ULog."""

import time

import numpy as np
import pytest

from conftest import REPO, SHARED_DATA
from imuflow.stages import McapReplay, MavlinkSource, SimSource, SynthSource, harness
from imuflow.stages.source import Pacer

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"
ROS_BAG = REPO / "recordings" / "paper-flight-ros2" / "imu_gnss_60s.mcap"


def test_the_simulator_sends_its_offline_run_batch_by_batch_with_watermarks():
    from imuflow.sim.scenario import Simulator

    cfg = {"scenario": "paper", "seed": 4, "duration_s": 12.0}
    run = harness.run_source(SimSource, {**{k: v for k, v in cfg.items() if k != "scenario"},
                                         "scenario": "paper", "batch": 250})
    ref = Simulator({**cfg, "truth_decimation": 1}).run()
    imu = run.outputs["imu"]
    assert {len(b) for b in imu[:-1]} == {250}
    np.testing.assert_array_equal(np.concatenate([b.t_ns for b in imu]), ref["imu"]["t_ns"])
    np.testing.assert_array_equal(np.concatenate([b.gyro for b in imu]), ref["imu"]["gyro"])
    fixes = np.concatenate([g["t_ns"] for g in run.outputs["gnss"]])
    np.testing.assert_array_equal(fixes, ref["gnss"]["t_ns"])
    w = np.array(run.watermarks)
    assert np.all(np.diff(w) > 0) and all(b.t_ns[-1] <= m for b, m in zip(imu, w))
    truth = run.outputs["truth"]
    np.testing.assert_array_equal(np.concatenate([s.lat_rad for s in truth]), ref["truth"]["lat_rad"])
    assert f"simulated {len(ref['imu']['t_ns'])} samples" in run.report.info["summary"]


@pytest.mark.skipif(not TLOG.exists(), reason="needs ../shared/data (the SITL tlog)")
def test_a_real_sitl_tlog_gives_imu_gnss_the_simulator_truth_and_the_autopilot_estimate():
    before = time.time_ns()
    run = harness.run_source(MavlinkSource, {"url": str(TLOG)})
    after = time.time_ns()
    imu = [b for b in run.outputs["imu"] if len(b)]
    assert imu and imu[0].rate_hz > 0
    n = sum(len(b) for b in imu)
    t = np.concatenate([b.t_ns for b in imu])
    assert n > 500 and np.all(np.diff(t) > 0)      # telemetry-rate IMU over the log
    a = np.concatenate([b.accel for b in imu])
    # a vehicle on the ground or hovering: specific force about g, up (FRD: -z)
    assert np.median(np.linalg.norm(a, axis=1)) == pytest.approx(9.8, abs=0.5)
    assert sum(len(g["t_ns"]) for g in run.outputs["gnss"]) > 10
    # the simulator's truth (SIMSTATE) and the autopilot's position estimate (GLOBAL_POSITION_INT)
    assert sum(len(b["t_ns"]) for b in run.outputs["truth"]) > 800
    ref = run.outputs["reference"]
    assert sum(len(b["t_ns"]) for b in ref) == 807 and np.isfinite(ref[0]["lat_deg"]).all()
    assert MavlinkSource.NAV_KINDS == {"truth": "truth", "reference": "reference",
                                       "attitude": "reference"}
    assert run.report.counters["mav_decoded"] > 1000
    # a file's IMU arrives when the replay sends it, not at the tlog's (2017) time stamps
    arrival = np.concatenate([b.arrival_ns for b in imu])
    assert before <= arrival.min() and arrival.max() <= after


def test_a_ros2_bag_is_batched_and_turned_from_flu_to_frd():
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    run = harness.run_source(McapReplay, {"path": str(ROS_BAG), "batch": 100})
    imu = run.outputs["imu"]
    gyro = np.concatenate([b.gyro for b in imu])
    # the reference: the bag read here with mcap-ros2 (FLU), rotated to FRD (y and z negated)
    with open(ROS_BAG, "rb") as f:
        ref = np.array([[m.angular_velocity.x, -m.angular_velocity.y, -m.angular_velocity.z]
                        for _, _, _, m in make_reader(f, decoder_factories=[DecoderFactory()])
                        .iter_decoded_messages(topics=[imu[0].sensor_id.split(":", 1)[1]])])
    np.testing.assert_array_equal(gyro, ref)
    assert imu[0].rate_hz == pytest.approx(100.0, rel=0.01)
    assert len(run.outputs["gnss"]) > 10


def ublox_bag(path, n_fix=10, missing=(6,), frame_id="gps"):
    """A ROS 2 bag as ublox_gps records one: /imu/data at 100 Hz, /ublox/fix and
    /ublox/fix_velocity (ENU) at 5 Hz with the same stamps, the velocity written before its
    fix for even fixes and after it for odd ones, none for the fixes in ``missing``. Returns
    the fix stamps and the velocities written (ENU x, y, z)."""
    from mcap_ros2.writer import Writer

    from imuflow.io import ros2

    t0 = 1_700_000_000_000_000_000
    t_fix = t0 + np.arange(n_fix) * 200_000_000
    enu = np.column_stack([np.arange(n_fix) + 0.5, -np.arange(n_fix) * 0.25, np.full(n_fix, 0.1)])

    def stamp(t):
        return {"sec": int(t // 10**9), "nanosec": int(t % 10**9)}

    with open(path, "wb") as f:
        w = Writer(f)
        s_imu = w.register_msgdef(ros2.IMU_TYPE, ros2.IMU_MSGDEF)
        s_fix = w.register_msgdef(ros2.NAVSATFIX_TYPE, ros2.NAVSATFIX_MSGDEF)
        s_vel = w.register_msgdef(ros2.TWIST_COV_TYPE, ros2.TWIST_COV_MSGDEF)
        for k, t in enumerate(t0 + np.arange(n_fix * 20) * 10_000_000):
            w.write_message("/imu/data", s_imu, next(ros2.imu_messages([t], [[0, 0, 0]], [[0, 0, -9.8]])),
                            log_time=int(t), publish_time=int(t))
            if k % 20:
                continue
            i = k // 20
            cov = [0.0] * 36
            cov[0] = cov[7] = 0.04
            vel = {"header": {"stamp": stamp(t), "frame_id": frame_id},
                   "twist": {"twist": {"linear": dict(zip("xyz", enu[i])),
                                       "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}, "covariance": cov}}
            fix = {"header": {"stamp": stamp(t), "frame_id": "gps"}, "status": {"status": 0, "service": 1},
                   "latitude": 40.0, "longitude": 120.0, "altitude": 50.0,
                   "position_covariance": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 4.0], "position_covariance_type": 2}
            order = [("/ublox/fix_velocity", s_vel, vel), ("/ublox/fix", s_fix, fix)]
            for topic, sch, msg in (order if i % 2 == 0 else order[::-1]):
                if topic.endswith("velocity") and i in missing:
                    continue
                w.write_message(topic, sch, msg, log_time=int(t), publish_time=int(t))
        w.finish()
    return t_fix, enu


def test_a_ros2_bag_with_fix_velocity_attaches_it_to_its_fixes_in_ned(tmp_path):
    t_fix, enu = ublox_bag(tmp_path / "ublox.mcap")
    run = harness.run_source(McapReplay, {"path": str(tmp_path / "ublox.mcap")})
    fixes = run.outputs["gnss"]
    assert [int(f["t_ns"][0]) for f in fixes] == t_fix.tolist()       # every fix, in order
    with_vel = [i for i, f in enumerate(fixes) if "vel_ned" in f]
    assert with_vel == [i for i in range(len(t_fix)) if i != 6]
    # ENU (x east, y north, z up; REP 103) is NED (north, east, down) = (y, x, -z)
    got = np.concatenate([fixes[i]["vel_ned"] for i in with_vel])
    np.testing.assert_array_equal(got, enu[with_vel][:, [1, 0, 2]] * [1, 1, -1])
    np.testing.assert_allclose(np.concatenate([fixes[i]["s_acc_mps"] for i in with_vel]), 0.2)
    c = run.report.counters
    assert c["fixes_with_velocity"] == 9 and c["fixes_without_velocity"] == 1
    (w,) = run.report.warnings
    assert "1 of 10 fixes had no velocity on /ublox/fix_velocity" in w.message
    assert run.report.info["gnss_velocity"].startswith("/ublox/fix_velocity (ENU)")


def test_a_fix_velocity_in_a_frame_named_ned_is_taken_as_ned(tmp_path):
    t_fix, enu = ublox_bag(tmp_path / "ned.mcap", missing=(), frame_id="gps_ned")
    run = harness.run_source(McapReplay, {"path": str(tmp_path / "ned.mcap")})
    got = np.concatenate([f["vel_ned"] for f in run.outputs["gnss"]])
    np.testing.assert_array_equal(got, enu)
    forced = harness.run_source(McapReplay, {"path": str(tmp_path / "ned.mcap"), "velocity_frame": "enu"})
    np.testing.assert_array_equal(np.concatenate([f["vel_ned"] for f in forced.outputs["gnss"]]),
                                  enu[:, [1, 0, 2]] * [1, 1, -1])


def test_an_imuflow_recording_is_passed_on_as_recorded():
    rec = REPO / "recordings" / "paper-flight" / "topics.mcap"
    run = harness.run_source(McapReplay, {"path": str(rec)})
    msgs = run.outputs["imu"]
    assert msgs and all(m.schema == "ImuBatch" for m in msgs)


def test_synthetic_noise_has_the_stated_deviation():
    run = harness.run_source(SynthSource, {"duration_s": 20.0, "batch": 100, "realtime": False,
                                           "gyro_noise": 0.002})
    g = np.concatenate([b.gyro for b in run.outputs["imu"]])
    assert len(g) == 2000 and np.std(g) == pytest.approx(0.002, rel=0.05)


def test_the_pacer_keeps_sensor_time_to_the_wall_clock():
    now = [0.0]
    slept = []

    def sleep(s):
        slept.append(s)
        now[0] += s

    p = Pacer(2.0, clock=lambda: now[0], sleep=sleep)
    p.wait_until(10_000_000_000, start_ns=9_000_000_000)     # 1 s of sensor time at 2x: 0.5 s
    p.wait_until(11_000_000_000)
    assert slept == pytest.approx([0.5, 0.5])                  # due at 0.5 s, then at 1.0 s


def test_the_mavlink_source_points_a_ulog_to_source_ulog(tmp_path):
    from imuflow.runtime.graph import PipelineError, load
    from imuflow.stages.base import ParamError

    for url in ("flight.ulg", "logs/FLIGHT.ULG"):
        with pytest.raises(ParamError) as e:
            MavlinkSource.from_params({"url": url})
        assert e.value.field == "url" and "source_ulog" in e.value.message
        assert [f for f, _ in MavlinkSource.check({"url": url})] == ["url"]
    assert list(MavlinkSource.check({"url": "udpin:0.0.0.0:14550"})) == []
    # `imuflow check` names the node and the field, before anything opens the file
    p = tmp_path / "p.yaml"
    p.write_text("name: t\nnodes:\n  - id: mav\n    service: source_mavlink\n"
                 "    params: {url: flight.ulg}\n")
    with pytest.raises(PipelineError) as e:
        load(p)
    text = "\n".join(str(x) for x in e.value.errors)
    assert "node 'mav'" in text and "field 'params.url'" in text and "source_ulog" in text


def test_the_simulator_publishes_the_rotor_speed_and_reports_clipping():
    rotor = {"speed_hz": [[0, 100], [2, 150]], "accel": {"amplitude_g": 6}}
    run = harness.run_source(SimSource, {"scenario": "static", "duration_s": 2.0, "rate_hz": 2000.0,
                                         "overrides": {"rotor": rotor, "gnss": None}})
    rotor_out = run.outputs["rotor"]
    t = np.concatenate([r.t_ns for r in rotor_out])
    f = np.concatenate([r.f_hz for r in rotor_out])
    assert np.array_equal(t, np.concatenate([b.t_ns for b in run.outputs["imu"]]))
    np.testing.assert_allclose(f, np.interp(t / 1e9, [0, 2], [100, 150]))
    # 6 g of vibration on the paper IMU's +-5 g accelerometer: clipped, counted, warned
    assert "accel" in run.report.info["clipped"]
    assert any("range limit" in w.message for w in run.report.warnings)

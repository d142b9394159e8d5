"""pipelines/ulog-highrate.yaml end to end (real `imuflow run` processes over Zenoh), as it
stands, on the shared CubeOrange ULog (sensor_combined at 204.6 Hz: no shared log has a
sensor FIFO) and, with only its path changed, on a log written here with a 2 kHz sensor FIFO
and esc_status: the same file runs both, at their own rates. The vibration metrics in the
spectrum's status are checked against the library's recursion on the recorded IMU, and the
notch against the ESC telemetry computed here."""

import json

import numpy as np
import pytest
import yaml

from conftest import REPO, SHARED_DATA, recorded_topics, rrd_rows
from imuflow.dsp.vibration import vibration_levels
from imuflow.msg import imu as imu_msg
from ulog_helpers import highrate_log

SMALL = SHARED_DATA / "px4" / "sample_log_small.ulg"
pytestmark = pytest.mark.skipif(not SMALL.exists(), reason=f"reference log {SMALL} not present "
                                "(it lives in ../shared/data beside the checkout)")


def run_pipeline(pipeline_run, log, rerun=False):
    pipe = yaml.safe_load((REPO / "pipelines" / "ulog-highrate.yaml").read_text())
    pipe["record"] = {"path": "run/topics.mcap", "topics": ["**"]}
    pipe.pop("rerun")
    pipe["nodes"][0]["params"]["path"] = str(log)
    run = pipeline_run(pipe, *([] if rerun else ["--no-rerun"]))
    with run:
        code, out = run.wait(timeout=400)
    assert code == 0, out
    return run, run.summary()["nodes"]


def imu_of(msgs):
    parts = [imu_msg.samples_from_message(m) for m in msgs]
    return (np.concatenate([p.t_ns for p in parts]), np.concatenate([p.accel for p in parts]),
            parts[0].rate_hz)


def check_vibration(info, t, accel):
    got = json.loads(info["vibration_m_s2"])
    want = vibration_levels(t, accel)[0][-1]
    np.testing.assert_allclose([got[a] for a in "xyz"], want, rtol=1e-4)


def test_the_shared_ulog_runs_at_its_highest_rate_with_the_vibration_metrics(pipeline_run):
    run, nodes = run_pipeline(pipeline_run, SMALL, rerun=True)
    px4, spec, lpf = nodes["px4"], nodes["spec"], nodes["lpf"]
    assert px4["info"]["source_imu"] == "sensor_combined[0]"
    assert px4["info"]["imu_topic_rates_hz"] == ("sensor_combined 204.6, vehicle_imu 2.0, "
                                                 "sensor_accel+sensor_gyro 1.0")
    assert px4["counters"]["sent_imu"] == 1298 and "sent_rotor" not in px4["counters"]
    got = recorded_topics(run.run_dir / "topics.mcap")
    t, accel, rate = imu_of(got["px4/imu"])
    assert rate == pytest.approx(204.6, abs=0.1)
    check_vibration(spec["info"], t, accel)
    assert spec["counters"]["accel_clipping"] == 0
    assert set(json.loads(spec["info"]["dominant_lines"])) == {"gyro", "accel"}
    # decimated by round(204.6 / 100) = 2, then the prefilter on the spectrum's peaks
    assert "by 2 to 102.291 Hz" in nodes["dec"]["info"]["design"]
    _, _, rate_dec = imu_of(got["dec/imu"])
    assert rate_dec == pytest.approx(102.29, abs=0.01)
    assert lpf["counters"]["peaks_reports"] >= 1 and "rotor_samples" not in lpf["counters"]
    t2, accel2, _ = imu_of(got["lpf/imu"])
    check_vibration(nodes["spec_lpf"]["info"], t2, accel2)
    # in Rerun: a level per IMU batch, a dominant line per report
    rows = rrd_rows(run.run_dir / "pipeline.rrd")
    assert rows["/spec/vibration"] == len(got["px4/imu"])
    assert rows["/spec/dominant_hz"] == spec["counters"]["messages_out"]    # a peaks message each


def test_a_log_with_a_sensor_fifo_and_esc_status_runs_the_same_file_at_2_khz(pipeline_run, tmp_path):
    """A heavy-lift rotor at 30 -> 35 Hz (1800-2100 rpm): within the decimated band, where
    the prefilter's notch follows esc_status."""
    log = tmp_path / "fifo.ulg"
    truth = highrate_log(SMALL, log, rotor_hz=(30.0, 35.0))
    run, nodes = run_pipeline(pipeline_run, log)
    px4, spec, lpf = nodes["px4"], nodes["spec"], nodes["lpf"]
    assert px4["info"]["source_imu"] == "sensor_accel_fifo[0]+sensor_gyro_fifo[0]"
    assert px4["counters"]["sent_imu"] == len(truth["gyro_t_ns"])
    assert px4["counters"]["sent_rotor"] == lpf["counters"]["rotor_samples"] == len(truth["esc_t_ns"])
    got = recorded_topics(run.run_dir / "topics.mcap")
    t, accel, rate = imu_of(got["px4/imu"])
    assert rate == pytest.approx(2000.0)
    check_vibration(spec["info"], t, accel)
    # the rotor line (2 m/s^2 on accel z, 0.05 rad/s on gyro x) dominates each sensor
    dom = json.loads(spec["info"]["dominant_lines"])
    res = float(spec["info"]["resolution_hz"])
    assert dom["gyro"]["channel"] == "gyro_x" and dom["accel"]["channel"] == "accel_z"
    assert 30.0 - res <= dom["gyro"]["f_hz"] <= 35.0 + res
    assert "by 20 to 100 Hz" in nodes["dec"]["info"]["design"]
    # the notch sits at the ESCs' speed at the end of the log
    assert float(lpf["info"]["notch_hz"].split()[0]) == pytest.approx(truth["rotor_hz"][-1], abs=0.5)
    # what is left of the line after the decimator and the notched prefilter
    vib_in = json.loads(spec["info"]["vibration_m_s2"])
    vib_out = json.loads(nodes["spec_lpf"]["info"]["vibration_m_s2"])
    assert vib_out["z"] < 0.01 * vib_in["z"]

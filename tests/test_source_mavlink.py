"""source_mavlink in a pipeline: the real SITL log from a file, and live over real UDP from the
emulator process; counts equal what pymavlink reads from the file directly."""

import os
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest

from conftest import SHARED_DATA
from imuflow.io.mcap_io import iter_messages
from imuflow.msg.codec import codec

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"
pytestmark = pytest.mark.skipif(not TLOG.exists(), reason=f"reference log {TLOG} not present "
                                "(it lives in ../shared/data beside the checkout)")


def direct_counts():
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(TLOG), dialect="ardupilotmega")
    counts = {}
    while (msg := m.recv_match()) is not None:
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    return counts


def recorded(path):
    out = {}
    for topic, schema, _, data, _, _ in iter_messages(path):
        msg = codec(schema).decode(data)
        out.setdefault(topic.rsplit("/", 1)[1], []).append(msg)
    return out


def mav_pipeline(url):
    return {"name": "m", "rerun": {"enabled": False}, "record": {"path": "run/topics.mcap"},
            "nodes": [{"id": "mav", "service": "source_mavlink",
                       "params": {"url": url, "reorder_window_s": 5.0}}]}


def check_counts(got, want):
    n = lambda k: sum(len(m) for m in got.get(k, []))  # noqa: E731
    assert n("imu") == want["RAW_IMU"]
    assert n("imu1") == want["SCALED_IMU2"]
    assert n("gnss") == want["GPS_RAW_INT"]
    assert n("reference") == want["SIMSTATE"]
    assert n("attitude") == want["ATTITUDE"]
    accel = np.concatenate([m.stack("accel_x", "accel_y", "accel_z") for m in got["imu"]])
    g = np.linalg.norm(accel[:20], axis=1)          # at rest before take-off
    assert np.all(np.abs(g - 9.8) < 0.3), g
    fix = got["gnss"][0]
    assert abs(fix["lat_deg"][0] + 35.363) < 0.01 and abs(fix["lon_deg"][0] - 149.165) < 0.01


def test_tlog_file_through_the_pipeline(pipeline_run):
    run = pipeline_run(mav_pipeline(str(TLOG)))
    with run:
        code, out = run.wait()
    assert code == 0, out
    check_counts(recorded(run.tmp / "run" / "topics.mcap"), direct_counts())


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_emulator_replaying_the_log_over_udp_to_the_live_source(pipeline_run):
    port = free_udp_port()
    run = pipeline_run(mav_pipeline(f"udpin:127.0.0.1:{port}"))
    with run:
        run.wait_status("mav", lambda st: st.state == "running", what="the MAVLink source")
        emu = subprocess.run([sys.executable, "-m", "imuflow", "mavlink-emulate", "--udp-out",
                              f"127.0.0.1:{port}", "--tlog", str(TLOG), "--speed", "20"],
                             capture_output=True, text=True, timeout=300)
        assert emu.returncode == 0, emu.stderr
        run.wait_status("mav", lambda st: st.counters.get("mav_decoded", 0) >= 20000,
                        what="the replay decoded")
        run.proc.send_signal(signal.SIGINT)
        code, out = run.wait()
    assert code == 0, out
    check_counts(recorded(run.tmp / "run" / "topics.mcap"), direct_counts())

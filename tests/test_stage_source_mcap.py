"""The replay stage (imuflow/stages/source_mcap.py) as ros2 bag play: topics, remaps, a paused
start with steps and resume, a clock; ROS 2 bag folders; IMU arrival at replay time."""

import threading
import time

import numpy as np
import pytest

from conftest import REPO
from imuflow.stages import McapReplay, ParamError, harness

from bag_helpers import write_bag

FLIGHT = REPO / "recordings" / "paper-flight" / "topics.mcap"
IMU, GNSS = "imuflow/sim/sim/imu", "imuflow/sim/sim/gnss"


def test_imu_arrival_is_the_replay_time_not_the_recordings():
    before = time.time_ns()
    run = harness.run_source(McapReplay, {"path": str(FLIGHT)})
    after = time.time_ns()
    arrival = np.concatenate([m["arrival_time_ns"] for m in run.outputs["imu"]])
    assert arrival.size == 30001 and before <= arrival.min() and arrival.max() <= after


def test_topics_and_remaps_choose_what_is_replayed_and_where(tmp_path):
    run = harness.run_source(McapReplay, {"path": str(FLIGHT), "topics": [IMU],
                                          "republish": True, "remap": [f"{IMU}:=other/imu"]})
    keys = {k for k, _ in run.outputs["republish"]}
    assert keys == {"other/imu"} and not run.outputs["gnss"] and run.outputs["imu"]
    with pytest.raises(ParamError) as e:
        McapReplay.from_params({"path": str(FLIGHT), "topics": ["nope"]})
    assert e.value.field == "topics" and "no topic 'nope'; topics: " in e.value.message
    with pytest.raises(ParamError) as e:
        McapReplay.from_params({"path": str(FLIGHT), "remap": ["a=b"]})
    assert e.value.field == "remap" and "accepted FROM:=TO" in e.value.message
    assert [f for f, _ in McapReplay.check({"path": str(FLIGHT), "remap": ["x"]})] == ["remap"]


def test_a_paused_start_sends_nothing_until_a_step_then_resumes():
    stage = McapReplay.from_params({"path": str(FLIGHT), "topics": [IMU], "start_paused": True,
                                    "clock_hz": 50.0})
    got, clocks = [], []

    def consume():
        for b in stage.batches():
            if "imu" in b.outputs:
                got.append(b.outputs["imu"])
            if "clock" in b.outputs:
                clocks.append(b.outputs["clock"])

    th = threading.Thread(target=consume)
    th.start()
    time.sleep(0.5)
    assert got == [] and stage.state()["paused"]
    stage.step(2)
    deadline = time.monotonic() + 10
    while len(got) < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    assert len(got) == 2 and stage.state() == {"paused": True, "pending_steps": 0, "messages": 2,
                                               "clock_ns": int(got[1]["sensor_time_ns"][0])}
    assert clocks and all(paused for _, paused in clocks[-3:])   # the clock frozen, paused
    stage.resume()
    th.join(30)
    assert not th.is_alive() and len(got) == 301
    assert clocks[-1] == (int(got[-1]["sensor_time_ns"][0]), False)


def test_a_ros2_bag_folder_replays(tmp_path):
    path, t, gyro, _, fixes = write_bag(tmp_path / "bag", "sqlite3")
    run = harness.run_source(McapReplay, {"path": str(path), "batch": 64})
    imu = run.outputs["imu"]
    np.testing.assert_array_equal(np.concatenate([b.t_ns for b in imu]), t)
    np.testing.assert_allclose(np.concatenate([b.gyro for b in imu]), gyro * [1, -1, -1])
    assert all(b.arrival_ns is not None for b in imu)
    assert [g["t_ns"][0] for g in run.outputs["gnss"]] == fixes


def test_a_flight_log_is_pointed_to_its_source(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("t,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,0\n")
    with pytest.raises(ParamError) as e:
        McapReplay.from_params({"path": str(p)})
    assert e.value.field == "path" and "imuflow export mcap" in e.value.message

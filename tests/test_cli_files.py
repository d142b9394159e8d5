"""Files on the command line end to end (issue 12): a prefiltered, fused pipeline run exported
to ROS 2 and read back with rosbags and mcap-ros2-support; `imuflow info` on every format;
`imuflow replay` controlled from another shell; every user mistake one message, exit 2."""

import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import REPO, SHARED_DATA
from imuflow.cli import main

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"
FLIGHT = REPO / "recordings" / "paper-flight" / "topics.mcap"
PRIOR = REPO / "recordings" / "paper-static" / "allan_model.json"


@pytest.fixture(scope="module")
def prefiltered_run(tmp_path_factory):
    """The default graph on a 40 s paper flight, recorded: sim -> lpf -> wden -> ins, allan."""
    from conftest import PipelineRun

    tmp = tmp_path_factory.mktemp("e2e")
    pipe = {"name": "e2e", "rerun": {"enabled": False}, "record": {"path": "run/topics.mcap"},
            "nodes": [{"id": "sim", "service": "source_sim",
                       "params": {"scenario": "paper", "seed": 1, "duration_s": 40}},
                      {"id": "lpf", "service": "prefilter", "inputs": {"imu": "sim/imu"},
                       "params": {"passband_hz": 10, "stopband_hz": 20, "attenuation_db": 60}},
                      {"id": "wden", "service": "wavelet_denoise", "inputs": {"imu": "lpf/imu"}},
                      {"id": "allan", "service": "allan_monitor", "inputs": {"imu": "sim/imu"},
                       "params": {"prior": str(PRIOR)}},
                      {"id": "ins", "service": "gnss_fusion",
                       "inputs": {"imu": "wden/imu", "gnss": "sim/gnss", "noise": "allan/model"}}]}
    run = PipelineRun(tmp, pipe)
    with run:
        code, out = run.wait(600)
    assert code == 0, out
    return tmp / "run" / "topics.mcap"


def test_a_prefiltered_run_exports_to_ros2_and_reads_back(prefiltered_run, tmp_path, capsys):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    assert main(["export", "ros2", str(prefiltered_run), str(bag)]) == 0
    printed = capsys.readouterr().out
    assert "time before 0" not in printed      # the prefilter times nothing before 0 any more
    stamps, msgs = {}, {}
    with AnyReader([bag]) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        for c, t, data in r.messages():
            m = r.deserialize(data, c.msgtype)
            stamps.setdefault(c.topic, []).append(t)
            msgs.setdefault(c.topic, []).append(m)
    assert types["/lpf/imu"] == "sensor_msgs/msg/Imu" and types["/sim/gnss"] == "sensor_msgs/msg/NavSatFix"
    assert types["/ins/nav"] == "nav_msgs/msg/Odometry" and types["/ins/nav/fix"] == "sensor_msgs/msg/NavSatFix"
    for topic, t in stamps.items():
        m = msgs[topic]
        # bag time = header stamp = the sensor time, none negative
        assert min(t) >= 0, topic
        hdr = [x.header.stamp.sec * 10**9 + x.header.stamp.nanosec for x in m]
        assert hdr == t, topic
    assert stamps["/lpf/imu"][0] == stamps["/sim/imu"][0] == 0
    # IMU covariance from the recorded noise model (the allan node's), GNSS from its accuracy,
    # navigation from the filter's 1-sigma
    assert msgs["/lpf/imu"][-1].angular_velocity_covariance[0] > 0
    fix = msgs["/sim/gnss"][0]
    assert fix.position_covariance_type == 2 and fix.position_covariance[0] > 0
    odom = msgs["/ins/nav"][-1]
    assert np.all(np.diag(odom.pose.covariance.reshape(6, 6))[:3] > 0)
    # the filter after 40 s of flight due north at 300 m/s: about 12 km north of its start
    assert 5_000 < odom.pose.pose.position.y < 15_000
    with open(next(bag.glob("*.mcap")), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        n = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            n[channel.topic] = n.get(channel.topic, 0) + 1
            assert message.log_time == decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
    assert n == {t: len(v) for t, v in stamps.items()}


@pytest.mark.parametrize("path", [FLIGHT, REPO / "recordings" / "paper-flight-ros2" / "imu_gnss_60s.mcap",
                                  TLOG, SHARED_DATA / "ardupilot" / "test.BIN",
                                  SHARED_DATA / "px4" / "sample_log_small.ulg",
                                  SHARED_DATA / "px4" / "sample_logging_tagged_and_default_params.ulg"],
                         ids=lambda p: p.name)
def test_info_on_every_file(path, capsys):
    if not path.exists():
        pytest.skip(f"absent: {path}")
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Streams:" in out and "rate Hz" in out and "Units:" in out and " imu " in out


def test_replay_starts_paused_and_steps_from_another_shell(tmp_path):
    cmd = [sys.executable, "-m", "imuflow", "replay", str(FLIGHT), "--start-paused", "--speed",
           "0", "--no-keys", "--out", str(tmp_path / "run"), "--clock", "20"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        router = tmp_path / "run" / "router.json"
        deadline = time.monotonic() + 120
        while not router.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        endpoint = __import__("json").loads(router.read_text())["endpoint"]

        def send(*words, check=True):
            r = subprocess.run([sys.executable, "-m", "imuflow", "replay", "--send", *words,
                                "--connect", endpoint], capture_output=True, text=True, timeout=60)
            if not check and r.returncode == 2 and "no replay answers" in r.stderr:
                return None                      # the node is not up yet
            assert r.returncode == 0, r.stderr
            return __import__("json").loads(r.stdout)

        state = send("state", check=False)
        while state is None and time.monotonic() < deadline:
            time.sleep(0.3)
            state = send("state", check=False)
        assert state["paused"] and state["messages"] == 0
        time.sleep(1.0)
        assert send("state")["messages"] == 0          # paused: nothing sent
        send("step", "5")
        deadline = time.monotonic() + 30
        while send("state")["messages"] < 5 and time.monotonic() < deadline:
            time.sleep(0.2)
        state = send("state")
        assert state["messages"] == 5 and state["paused"]
        send("resume")
        out, _ = proc.communicate(timeout=120)
        assert proc.returncode == 0, out
        assert "replayed" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_replay_of_a_file_with_only_its_source_node_replays_at_once(tmp_path):
    """Issue 17, item 5: `imuflow replay FILE` is a pipeline of one source; the runner has no
    other node to wait for (it waited 120 s for none, then failed) and replays everything."""
    import json

    if not FLIGHT.exists():
        pytest.skip(f"absent: {FLIGHT}")
    r = subprocess.run([sys.executable, "-m", "imuflow", "replay", str(FLIGHT), "--speed", "0",
                        "--no-keys", "--out", str(tmp_path / "run")], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    # the wait for nodes that do not exist was READY_TIMEOUT_S (120 s); one node starts in a few
    from imuflow.io.mcap_io import iter_messages
    from imuflow.runtime.runner import READY_TIMEOUT_S

    assert summary["ready_s"] < READY_TIMEOUT_S / 2, summary["ready_s"]
    sent = summary["nodes"]["replay"]["counters"]["messages_out"]
    recorded = sum(1 for _ in iter_messages(FLIGHT))
    assert sent == recorded > 0 and f"replayed {recorded} messages" in r.stdout


def imuflow(*args, cwd):
    return subprocess.run([sys.executable, "-m", "imuflow", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def test_user_mistakes_with_files_exit_2_with_one_message(tmp_path, monkeypatch, capsys):
    from imuflow.cli import main

    (tmp_path / "notes.doc").write_text("hello")
    (tmp_path / "fake.mcap").write_text("hello")
    (tmp_path / "taken").mkdir()
    (tmp_path / "nobag").mkdir()
    (tmp_path / "x.csv").write_text("gx,gy,gz,ax,ay,az\n1,2,3,4,5,6\n")
    from mavlink_helpers import gps_only_tlog

    gps_only_tlog(tmp_path / "gps.tlog")
    cases = [
        (["allan", "gps.tlog"], "gps.tlog: no IMU stream; streams: gnss0 (gnss: GPS_RAW_INT"),
        (["spectrum", "gps.tlog", "--topic", "imu2"], "no stream 'imu2'; streams: gnss0"),
        (["info", "nothing.ulg"], "nothing.ulg: no such file or folder"),
        (["info", "nobag"], "nobag: a folder without metadata.yaml, not a ROS 2 bag"),
        (["allan", "x.csv"], "no time column"),
        (["allan", "x.csv", "--rate", "100", "--topic", "imu2"], "no stream 'imu2'; streams: imu"),
        (["export", "ros2", "notes.doc", "o.mcap"], "notes.doc: unknown format; accepted"),
        (["export", "mcap", "fake.mcap", "o.mcap"], "fake.mcap: not an MCAP file (bad magic bytes)"),
        (["export", "ros2", str(FLIGHT), "taken"], "taken: exists; a ROS 2 bag folder is written new"),
        (["export", "ros2", str(FLIGHT), "o.mcap", "--noise", "none.json"], "none.json: no such Allan model"),
        (["export", "csv", str(FLIGHT), "o.csv", "--topic", "imuflow/sim/sim/truth"], "is nav; CSV export"),
        (["replay", "x.csv"], "replay reads MCAP recordings and ROS 2 bags"),
        (["replay", str(FLIGHT), "--remap", "a=b"], "accepted FROM:=TO"),
        (["replay", str(FLIGHT), "--topics", "nope"], "no topic 'nope'"),
        (["replay", "--send", "jump"], "--send jump: accepted pause, resume, toggle, step, state"),
        (["replay", "--send", "step", "--connect", "tcp/127.0.0.1:1"], "no pipeline running"),
        (["filter", "x.csv", "o.mcap", "--rate", "100", "--topic", "imu9"], "no stream 'imu9'"),
    ]
    if TLOG.exists():
        cases.append((["allan", str(TLOG), "--topic", "imu2"], "no stream 'imu2'; streams: imu0 (imu: RAW_IMU"))
    # the first through `python -m imuflow` (the real entry point and exit code), the rest in
    # this process through the same main() (a start of Python and the imports each, otherwise)
    monkeypatch.chdir(tmp_path)
    for k, (argv, expected) in enumerate(cases):
        if k == 0:
            r = imuflow(*argv, cwd=tmp_path)
            code, err = r.returncode, r.stderr
        else:
            capsys.readouterr()
            code, err = main(list(map(str, argv))), capsys.readouterr().err
        assert code == 2, (argv, err)
        assert expected in err and "Traceback" not in err, (argv, err)
        assert err.strip().count("\n") == 0, (argv, err)      # one line
        name = next((a for a in argv[1:] if (tmp_path / a).exists() or a == "nothing.ulg"), None)
        if name and name in err:
            assert err.count(f"{name}:") == 1, (argv, err)    # the file named once
        assert not (tmp_path / "o.mcap").exists() and not (tmp_path / "o.mcap.part").exists()
        assert not (tmp_path / "o.csv").exists()


def test_check_takes_a_bag_folder_as_a_replay_path(tmp_path):
    from bag_helpers import write_bag

    write_bag(tmp_path / "data" / "bag")
    p = tmp_path / "p.yaml"
    p.write_text("name: b\nnodes:\n  - id: rep\n    service: source_mcap\n"
                 "    params: {path: data/bag, topics: [/imu/data], remap: ['/imu/data:=/x']}\n")
    assert main(["check", str(p)]) == 0

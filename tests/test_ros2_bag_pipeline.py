"""pipelines/replay-mcap.yaml on the paper flight's ROS 2 bag (sensor_msgs Imu and NavSatFix:
positions only, no velocity) end to end: the fusion aligns by itself (the course from the
position change) and tracks the simulator's truth nearly as well as the same flight replayed
from imuflow's own recording, whose fixes carry velocity (that run: the same stages
in-process)."""

import math

import yaml

from conftest import REPO
from imuflow.io.mcap_io import iter_messages
from imuflow.msg import nav as nav_msg
from imuflow.msg.codec import codec

BAG = REPO / "recordings" / "paper-flight-ros2" / "imu_gnss_60s.mcap"
NATIVE = REPO / "recordings" / "paper-flight" / "topics.mcap"


def navstates(path, suffix, rows=False):
    """The NavState messages of the topics ending in ``suffix``: solutions, or NavRows."""
    from imuflow.ins.rows import NavRows

    out = []
    for topic, schema, _, data, _, _ in iter_messages(path):
        if topic.endswith(suffix) and schema == "NavState":
            m = codec(schema).decode(data)
            if len(m):
                sol = nav_msg.solution_from_arrays(m.arrays)
                out.append(NavRows(sol, nav_msg.std_from_arrays(m.arrays, len(sol)),
                                   nav_msg.flags_from_arrays(m.arrays, len(sol))) if rows else sol)
    return out


def evaluated(rows, truth):
    """nav_eval's summary of the rows against the truth (the stage in-process)."""
    from imuflow.stages import harness
    from imuflow.stages.nav_eval import NavEval

    ev = harness.run(NavEval, [("truth", t) for t in truth] + [("nav", r) for r in rows])
    return ev.final


def native_rows(nodes):
    """The replay-mcap graph's stages in-process on the native recording."""
    from imuflow.msg import gnss as gnss_msg
    from imuflow.msg import imu as imu_msg
    from imuflow.stages import harness
    from imuflow.stages.denoise import Denoise
    from imuflow.stages.fusion import Fusion
    from imuflow.stages.prefilter import Prefilter

    lpf = harness.StageRun(Prefilter, nodes["lpf"].get("params"))
    wden = harness.StageRun(Denoise, nodes["wden"].get("params"))
    ins = harness.StageRun(Fusion, nodes["ins"].get("params"), wired=["imu", "gnss"])
    rows = []       # NavRows

    def imu(batch):
        for stage in (lpf, wden):
            if batch is None or not len(batch):
                return
            batch = stage.feed("imu", batch)
        if batch is not None and len(batch) and (out := ins.feed("imu", batch)) is not None:
            rows.append(out)

    for topic, schema, _, data, _, _ in iter_messages(NATIVE):
        m = codec(schema).decode(data)
        if not len(m):
            continue
        if topic.endswith("/imu"):
            imu(imu_msg.samples_from_message(m))
        elif topic.endswith("/gnss") and (out := ins.feed("gnss", gnss_msg.fixes_from_message(m))):
            rows.append(out)
    tail = lpf.finish()
    if tail is not None and len(tail):
        tail = wden.feed("imu", tail)
    for batch in (tail, wden.finish()):
        if batch is not None and len(batch) and (out := ins.feed("imu", batch)) is not None:
            rows.append(out)
    ins.end("imu")
    ins.end("gnss")
    if (out := ins.finish()) is not None:
        rows.append(out)
    return rows


def test_ros2_bag_aligns_and_tracks_within_1_5_times_the_native_run(pipeline_run):
    pipe = yaml.safe_load((REPO / "pipelines" / "replay-mcap.yaml").read_text())
    pipe["rerun"] = {"enabled": False}
    pipe["record"] = {"path": "run/topics.mcap", "topics": ["**"]}
    nodes = {n["id"]: n for n in pipe["nodes"]}
    nodes["replay"]["params"]["path"] = str(BAG)
    run = pipeline_run(pipe)
    with run:
        code, out = run.wait(timeout=300)
    assert code == 0, out
    ins = run.summary()["nodes"]["ins"]
    info, c = ins["info"], ins["counters"]
    assert info["alignment"].startswith("aligned (gnss_velocity chosen by auto)"), info
    assert "position change" in info["alignment"]
    assert c["fix_without_velocity"] == c["ekf_fixes_received"] and c["ekf_fixes_used"] >= 55, c

    truth = navstates(NATIVE, "/truth")
    bag = evaluated(navstates(run.run_dir / "topics.mcap", "ins/nav", rows=True), truth)
    native = evaluated(native_rows(nodes), truth)
    # nav_eval's RMS while GNSS is valid, after the first 10 s: the bag is the first 60 s of
    # the 300 s flight; the native run is the whole flight (its outage left out)
    rms_bag, rms_native = bag["rms_horizontal_gnss_m"], native["rms_horizontal_gnss_m"]
    print(f"\nROS 2 bag: {info['summary']}; horizontal RMS while GNSS valid {rms_bag:.2f} m, "
          f"native run {rms_native:.2f} m")
    assert math.isfinite(rms_bag) and rms_bag <= 1.5 * rms_native, (rms_bag, rms_native)

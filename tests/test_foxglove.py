"""The Foxglove bridge and the recorder's Foxglove channels (imuflow/io/foxglove_out.py,
services/foxglove): a real pipeline run watched by a WebSocket client, the schemas and
encodings checked against foxglove-sdk's own schema classes, the payloads decoded by the
protobuf library from the advertised descriptors and compared with what the recorder stored;
a recording's LocationFix read back with the generic mcap reader."""

from __future__ import annotations

import base64
import time

import numpy as np
import pytest
from foxglove.messages import FrameTransform, LocationFix, Log, PoseInFrame

from conftest import concat, recorded_topics, wait_for
from foxglove_helpers import FoxgloveClient, protobuf_class
from imuflow.io.foxglove_out import StatusLog, imu_sample_bytes
from imuflow.runtime.transport import free_tcp_port
from imuflow.v1 import status_pb2

SIM = {"id": "sim", "service": "source_sim", "params": {"scenario": "paper", "duration_s": 20}}
INS = {"id": "ins", "service": "gnss_fusion", "inputs": {"imu": "sim/imu", "gnss": "sim/gnss"}}


def _imuflow_topics(path) -> dict:
    """The imuflow (protobuf batch) channels of a recording, as conftest.recorded_topics."""
    from imuflow.io.mcap_io import iter_messages
    from imuflow.msg.codec import codec

    out: dict = {}
    for topic, schema, _, data, _, _ in iter_messages(path):
        if topic.startswith("imuflow/") and len(msg := codec(schema).decode(data)):
            out.setdefault("/".join(topic.split("/")[-2:]), []).append(msg)
    return out


def _connect(port: int) -> FoxgloveClient:
    def attempt():
        try:
            return FoxgloveClient("127.0.0.1", port)
        except (ConnectionRefusedError, ConnectionResetError):
            return None
    return wait_for(attempt, what=f"the Foxglove server on port {port}", poll=0.2)


def test_imu_sample_encoding_is_what_protobuf_parses():
    """The numpy-built ImuSample records parse, field by field, with the protobuf library
    from the schema's own descriptor set (NaN and extreme values included)."""
    from imuflow.io.foxglove_out import _imu_sample_schema

    rng = np.random.default_rng(3)
    t = np.array([0, 1, -5, 2**62], dtype=np.int64)
    gyro, accel = rng.normal(size=(4, 3)), rng.normal(size=(4, 3)) * 1e3
    accel[1, 2] = np.nan
    s = _imu_sample_schema()
    cls = protobuf_class(s.name, s.data)
    for i, data in enumerate(imu_sample_bytes(t, gyro, accel)):
        m = cls.FromString(data)
        assert m.sensor_time_ns == t[i]
        np.testing.assert_array_equal([m.gyro.x, m.gyro.y, m.gyro.z], gyro[i])
        np.testing.assert_array_equal([m.accel.x, m.accel.y, m.accel.z], accel[i])


def test_status_log_gives_state_changes_and_each_new_warning_once():
    log = StatusLog()

    def st(state, warnings, final=False, **info):
        s = status_pb2.NodeStatus(node="lpf", state=state, warnings=warnings, final=final)
        s.info.update(info)
        return s

    assert log.update(st("running", [])) == [("Info", "lpf", "running")]
    assert log.update(st("running", ["a"])) == [("Warning", "lpf", "a")]
    assert log.update(st("running", ["a"])) == []
    assert log.update(st("running", ["a", "b", "c"])) == [("Warning", "lpf", "b"),
                                                           ("Warning", "lpf", "c")]
    assert log.update(st("failed", ["b", "c"], True, summary="done")) == [
        ("Error", "lpf", "failed: no error given"), ("Info", "lpf", "done")]


def test_bridge_serves_every_sample_fix_pose_and_log_of_a_pipeline_run(pipeline_run):
    port = free_tcp_port()
    fox = {"id": "fox", "service": "foxglove",
           "inputs": {"imu": "sim/imu", "gnss": "sim/gnss", "nav": "ins/nav"},
           "params": {"port": port, "wait_for_client_s": 120, "linger_s": 5}}
    pipe = {"name": "fx", "rerun": {"enabled": False}, "record": {"path": "run/topics.mcap"},
            "nodes": [SIM, INS, fox]}
    run = pipeline_run(pipe)
    expected = {"/sim/imu": "imuflow.foxglove.ImuSample", "/sim/gnss": LocationFix,
                "/ins/nav/fix": LocationFix, "/ins/nav/pose": PoseInFrame,
                "/ins/nav/tf": FrameTransform, "/log": Log}
    got: dict[str, list] = {t: [] for t in expected}
    with run:
        client = _connect(port)
        assert client.subprotocol == "foxglove.sdk.v1"
        channels = client.wait_channels(expected)
        client.subscribe([channels[t]["id"] for t in expected])
        by_id = {channels[t]["id"]: t for t in expected}
        try:
            while True:
                kind, value = client.recv()
                if kind == "data":
                    cid, log_time, data = value
                    got[by_id[cid]].append((log_time, data))
        except (ConnectionError, TimeoutError, OSError):
            pass                          # the bridge closed at the end of the run
        client.close()
        rc, out = run.wait()
    assert rc == 0, out
    for topic, kind in expected.items():
        ch = channels[topic]
        assert ch["encoding"] == "protobuf" and ch["schemaEncoding"] == "protobuf"
        if isinstance(kind, str):          # imuflow's per-sample IMU (Foxglove has none)
            assert ch["schemaName"] == kind
            continue
        schema = kind.get_schema()           # foxglove-sdk's own schema class
        assert ch["schemaName"] == schema.name
        assert base64.b64decode(ch["schema"]) == bytes(schema.data)
    decoded = {t: [protobuf_class(channels[t]["schemaName"],
                                  base64.b64decode(channels[t]["schema"])).FromString(d)
                   for _, d in got[t]] for t in expected}
    rec = recorded_topics(run.run_dir / "topics.mcap")

    # every IMU sample, once, in order, each its own message at its own time
    t, gx, az = concat(rec["sim/imu"], "sensor_time_ns", "gyro_x", "accel_z")
    imu = decoded["/sim/imu"]
    assert len(imu) == len(t) > 1000
    np.testing.assert_array_equal([m.sensor_time_ns for m in imu], t)
    np.testing.assert_array_equal([m.gyro.x for m in imu], gx)
    np.testing.assert_array_equal([m.accel.z for m in imu], az)
    log_times = np.array([lt for lt, _ in got["/sim/imu"]])
    np.testing.assert_array_equal(np.diff(log_times), np.diff(t))   # spread at sensor time

    lat, lon = concat(rec["sim/gnss"], "lat_deg", "lon_deg")
    fixes = decoded["/sim/gnss"]
    np.testing.assert_array_equal([f.latitude for f in fixes], lat)
    np.testing.assert_array_equal([f.longitude for f in fixes], lon)

    nlat, nlon, qw, qz = concat(rec["ins/nav"], "lat_deg", "lon_deg", "quat_w", "quat_z")
    ok = np.isfinite(nlat) & np.isfinite(qw)
    np.testing.assert_allclose([f.latitude for f in decoded["/ins/nav/fix"]],
                               nlat[np.isfinite(nlat)], rtol=0, atol=1e-12)
    poses = decoded["/ins/nav/pose"]
    assert len(poses) == ok.sum() > 0
    np.testing.assert_allclose([p.pose.orientation.w for p in poses], qw[ok], atol=1e-12)
    np.testing.assert_allclose([p.pose.orientation.z for p in poses], qz[ok], atol=1e-12)
    assert {tf.parent_frame_id for tf in decoded["/ins/nav/tf"]} == {"ned"}

    logs = {(m.name, m.message) for m in decoded["/log"]}
    # a live client sees the statuses from its subscription on (no history): on a busy
    # machine the first "running" can come before it, the later states always after
    assert {"sim", "ins"} <= {name for name, _ in logs}, logs
    assert any(name == "sim" and msg in ("running", "finished") for name, msg in logs), logs


def test_recorder_writes_foxglove_channels_that_a_generic_mcap_reader_reads(pipeline_run):
    from mcap.reader import make_reader

    pipe = {"name": "fr", "rerun": {"enabled": False},
            "record": {"path": "run/topics.mcap", "foxglove": True}, "nodes": [SIM, INS]}
    run = pipeline_run(pipe)
    with run:
        rc, out = run.wait()
    assert rc == 0, out
    path = run.run_dir / "topics.mcap"
    fix_cls = protobuf_class(LocationFix.get_schema().name, bytes(LocationFix.get_schema().data))
    found: dict[str, list] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(
                topics=["/sim/gnss", "/ins/nav/fix"]):
            assert schema.name == LocationFix.get_schema().name
            assert schema.encoding == channel.message_encoding == "protobuf"
            assert schema.data == bytes(LocationFix.get_schema().data)
            found.setdefault(channel.topic, []).append(fix_cls.FromString(message.data))
    rec = _imuflow_topics(path)                 # the protobuf batch channels are still there
    lat, lon = concat(rec["sim/gnss"], "lat_deg", "lon_deg")
    np.testing.assert_array_equal([m.latitude for m in found["/sim/gnss"]], lat)
    np.testing.assert_array_equal([m.longitude for m in found["/sim/gnss"]], lon)
    nlat = concat(rec["ins/nav"], "lat_deg")[0]
    np.testing.assert_allclose([m.latitude for m in found["/ins/nav/fix"]],
                               nlat[np.isfinite(nlat)], rtol=0, atol=1e-12)


def test_layout_opens_on_topics_the_bridge_serves_for_the_default_pipeline():
    """docs/foxglove-layout.json: Plot of the raw gyro and accel, Map of the fixes and the
    fused track, Log of every node; each path names a topic the bridge (or the recorder's
    Foxglove channels) gives for pipeline.yaml's outputs, with a schema that panel shows."""
    import json

    from conftest import REPO
    from imuflow.io.foxglove_out import IMU_SAMPLE, FoxgloveTopics
    from imuflow.runtime import graph

    pipe = graph.load(REPO / "pipeline.yaml")
    topics = FoxgloveTopics({f"{n.id}.{o}": (pipe.key(n.id, o), port.schema)
                             for n in pipe.nodes.values()
                             for o, port in n.manifest.outputs.items()}).topics()
    layout = json.loads((REPO / "docs" / "foxglove-layout.json").read_text())
    panels = layout["configById"]

    def leaves(tree):
        return [tree] if isinstance(tree, str) else leaves(tree["first"]) + leaves(tree["second"])
    assert sorted(leaves(layout["layout"])) == sorted(panels)
    kinds = {pid.split("!")[0] for pid in panels}
    assert kinds == {"Plot", "map", "RosOut"}
    fields = {f"{v}.{a}" for v in ("gyro", "accel") for a in "xyz"}
    plotted = set()
    for pid, cfg in panels.items():
        if pid.startswith("Plot!"):
            for p in cfg["paths"]:
                topic, _, field = p["value"].partition(".")
                assert topics[topic].name == IMU_SAMPLE and field in fields, p["value"]
                plotted.add(field)
        elif pid.startswith("map!"):
            shown = set(cfg["topicColors"]) | {cfg["followTopic"]}
            assert shown == {"/sim/gnss", "/ins/nav/fix"}
            assert {topics[t].name for t in shown} == {LocationFix.get_schema().name}
        else:
            assert topics[cfg["topicToRender"]].name == Log.get_schema().name
    assert plotted == fields

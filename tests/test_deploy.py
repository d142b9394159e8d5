"""Deployment across hosts (issue 14): per-edge QoS, ``hosts:``, and a vehicle and a ground
station in two Linux network namespaces joined by a veth pair."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from conftest import PipelineRun
from imuflow.io.mcap_io import iter_messages
from imuflow.msg.codec import codec
from imuflow.runtime import deploy
from imuflow.runtime.graph import PipelineError, load
from netns import Lab

PORT = 7447   # each host has its own network namespace: the port is free there


def pipeline(hosts: dict | None = None, duration_s: float = 3.0, **top) -> dict:
    return {"name": "fleet", "record": {"path": "topics.mcap", "topics": ["**"]},
            **({"hosts": hosts} if hosts else {}), **top,
            "nodes": [{"id": "synth", "service": "source_synth",
                       "params": {"rate_hz": 200, "batch": 20, "duration_s": duration_s,
                                  "realtime": True, "seed": 7}},
                      {"id": "hop1", "service": "passthrough", "inputs": {"imu": "synth/imu"}},
                      {"id": "sink", "service": "sink", "inputs": {"imu": "hop1/imu"}}]}


def write(tmp_path, doc: dict):
    path = tmp_path / "pipeline.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def problems(tmp_path, doc: dict, **kw) -> list[str]:
    with pytest.raises(PipelineError) as e:
        load(write(tmp_path, doc), **kw)
    return [f"{x.field}: {x.message}" for x in e.value.errors]


# -- per-edge QoS ----------------------------------------------------------------------------
def test_qos_maps_to_the_zenoh_enums_by_name():
    import zenoh

    q = deploy.Qos("best-effort", "drop", "interactive-high", False).zenoh_args()
    assert q == {"reliability": zenoh.Reliability.BEST_EFFORT,
                 "congestion_control": zenoh.CongestionControl.DROP,
                 "priority": zenoh.Priority.INTERACTIVE_HIGH, "express": False}
    assert deploy.Qos().zenoh_args()["congestion_control"] == zenoh.CongestionControl.BLOCK
    # every priority name is one of Zenoh's classes, each once
    assert len({int(getattr(zenoh.Priority, v)) for v in deploy.PRIORITIES.values()}) == 7


def test_local_edges_block_and_edges_across_hosts_drop_by_default(tmp_path):
    hosts = {"vehicle": {"nodes": ["synth", "hop1"]}, "ground": {"nodes": ["sink"]}}
    pipe = load(write(tmp_path, pipeline(hosts)))
    assert pipe.edge_qos("hop1", "imu").congestion == "block"
    assert pipe.edge_qos("sink", "imu").congestion == "drop"
    assert pipe.edge_qos("sink", "imu", deployed=False).congestion == "block"  # one machine
    doc = pipeline(hosts, qos={"remote": {"priority": "data-low", "congestion": "block"}})
    doc["nodes"][1]["qos"] = {"imu": {"reliability": "best-effort", "express": False}}
    pipe = load(write(tmp_path, doc))
    assert pipe.edge_qos("sink", "imu") == deploy.Qos("reliable", "block", "data-low", False)
    assert pipe.edge_qos("hop1", "imu") == deploy.Qos("best-effort", "block", "data", False)


def test_bad_qos_and_hosts_are_reported_by_field(tmp_path):
    doc = pipeline({"vehicle": {"nodes": ["synth", "hop1", "nobody"],
                                "listen": ["tcp/192.168.1.10:7447"]},
                    "ground": {"nodes": ["hop1"], "connect": ["tls/192.168.1.10:7447"]}},
                   qos={"remote": {"priority": "urgent"}, "radio": {}})
    doc["nodes"][2]["qos"] = {"imu": {"congestion": "maybe", "express": 1}, "gyro": {}}
    got = problems(tmp_path, doc)
    want = ["qos.imu.congestion: got 'maybe'; accepted: block | drop",
            "qos.imu.express: got 1; accepted: true | false",
            "qos.gyro: names no wired input; inputs: imu",
            "hosts.vehicle.nodes: names no node 'nobody'",
            "hosts.vehicle.listen: plain-text remote endpoint(s) tcp/192.168.1.10:7447",
            "hosts.ground.nodes: node 'hop1' is already on host 'vehicle'",
            "hosts.ground.tls: a tls/ endpoint needs tls: {ca, cert, key}",
            "hosts: node(s) sink on no host",
            "qos.remote.priority: got 'urgent'; accepted: real-time",
            "qos.radio: unknown edge kind; accepted: local, remote"]
    for w in want:
        assert any(g.startswith(w) for g in got), (w, got)
    assert len(got) == len(want), got
    assert problems(tmp_path, pipeline({"v": {"nodes": ["synth", "hop1", "sink"]}}),
                    host="ground")[0].startswith("--host: --host names no host of the pipeline")


def test_edges_of_an_output_to_one_host_must_share_a_qos(tmp_path):
    doc = pipeline({"vehicle": {"nodes": ["synth"]}, "ground": {"nodes": ["hop1", "sink"]}})
    doc["nodes"][2]["inputs"] = {"imu": "synth/imu"}
    doc["nodes"][2]["qos"] = {"imu": {"congestion": "block"}}
    got = problems(tmp_path, doc)
    assert len(got) == 1 and "synth/imu reaches hop1.imu (reliable, drop" in got[0] and \
        "sink.imu (reliable, block" in got[0] and "on host ground" in got[0], got


def test_check_shows_hosts_and_the_qos_of_edges_across_them(tmp_path):
    import subprocess
    import sys

    path = write(tmp_path, pipeline({"vehicle": {"nodes": ["synth", "hop1"],
                                                 "listen": ["tcp/10.0.0.1:7447"], "insecure": True},
                                     "ground": {"nodes": ["sink"]}}))
    r = subprocess.run([sys.executable, "-m", "imuflow", "check", str(path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "imu: reliable, drop, priority data" in r.stdout, r.stdout
    assert "host vehicle: synth, hop1; listen tcp/10.0.0.1:7447" in r.stdout
    assert "warning: host vehicle: plain-text remote link(s) tcp/10.0.0.1:7447" in r.stdout


# -- two hosts in network namespaces ---------------------------------------------------------
def imu_arrays(path, topic: str) -> dict[str, np.ndarray]:
    """The concatenated arrays of every ImuBatch recorded on ``topic`` (headers left out)."""
    parts: dict[str, list] = {}
    for t, _, _, data, *_ in iter_messages(path):
        if t == topic:
            msg = codec("ImuBatch").decode(data)
            if not msg.is_eos:
                for k, v in msg.arrays.items():
                    parts.setdefault(k, []).append(np.asarray(v))
    return {k: np.concatenate(v) for k, v in parts.items()}


def in_netns(lab: Lab, host: str, tmp_path, doc: dict, *extra) -> PipelineRun:
    run = PipelineRun(tmp_path / host, doc, "--host", host, "--no-rerun", *extra)
    run.args = [*lab.prefix(host), *run.args]
    return run


def split_hosts(lab: Lab, security: dict | None = None) -> dict:
    v = lab.addr("vehicle", "ground")
    sec = security or {}
    proto = "tls" if sec else "tcp"
    return {"vehicle": {"nodes": ["synth"], "listen": [f"{proto}/{v}:{PORT}"],
                        "insecure": not sec, "link_wait_s": 120, **sec.get("vehicle", {})},
            "ground": {"nodes": ["hop1", "sink"], "connect": [f"{proto}/{v}:{PORT}"],
                       "insecure": not sec, **sec.get("ground", {})}}


def test_vehicle_and_ground_in_two_namespaces_every_sample_arrives(tmp_path, pipeline_run):
    with Lab(["vehicle", "ground"], [("vehicle", "ground")]) as lab:
        doc = pipeline(split_hosts(lab))
        ground = in_netns(lab, "ground", tmp_path, doc)
        vehicle = in_netns(lab, "vehicle", tmp_path, doc)
        with ground:
            with vehicle:     # waits for the ground's subscriber (link_wait_s), then sends
                v_code, v_out = vehicle.wait()
            g_code, g_out = ground.wait()
    assert v_code == 0, v_out
    assert g_code == 0, g_out
    v, g = vehicle.summary(), ground.summary()
    sent = v["nodes"]["synth"]["counters"]
    assert sent["samples_out"] == 600
    hop, sink = g["nodes"]["hop1"]["counters"], g["nodes"]["sink"]["counters"]
    # counted end to end: every message and sample the vehicle sent, none missing or repeated
    assert hop["messages_in"] == sent["messages_out"] == 30, hop
    assert hop["samples_in"] == sink["samples_in"] == 600, (hop, sink)
    assert hop.get("gaps", 0) == hop.get("gap_messages", 0) == hop.get("out_of_order", 0) == 0
    v_rec = next(n for n in v["nodes"] if n.startswith("record"))
    assert v["nodes"][v_rec]["counters"]["messages_in"] == 30   # recorded on the vehicle too
    # and the result equals the single-host run of the same pipeline
    with pipeline_run(pipeline(split_hosts(lab)), "--no-rerun") as one:
        code, out = one.wait()
    assert code == 0, out
    single = imu_arrays(one.summary()["mcap"], "imuflow/fleet/hop1/imu")
    split = imu_arrays(g["mcap"], "imuflow/fleet/hop1/imu")
    assert set(split) == set(single) and len(single["sensor_time_ns"]) == 600
    for k in set(single) - {"arrival_time_ns"}:     # the wall clock of the samples' arrival
        np.testing.assert_array_equal(split[k], single[k], err_msg=k)

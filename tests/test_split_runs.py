"""The run's recorder beside the graph's nodes. A pipeline split between two `imuflow run --only`
processes (a vehicle and a ground station)
on one Zenoh network: each part's recorder records the outputs of its own nodes, under an id of
its own, and each part's summary reports its own recorder."""

import pytest

from conftest import wait_for
from imuflow.io.mcap_io import iter_messages
from imuflow.runtime.transport import free_tcp_port


def split_pipeline(zenoh: dict) -> dict:
    return {"name": "split", "zenoh": zenoh, "record": {"path": "topics.mcap", "topics": ["**"]},
            "nodes": [{"id": "synth", "service": "source_synth",
                       "params": {"rate_hz": 200, "batch": 20, "duration_s": 3.0, "realtime": True}},
                      {"id": "hop1", "service": "passthrough", "inputs": {"imu": "synth/imu"}},
                      {"id": "sink", "service": "sink", "inputs": {"imu": "hop1/imu"}}]}


def recorded(path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for topic, *_ in iter_messages(path):
        counts[topic] = counts.get(topic, 0) + 1
    return counts


@pytest.mark.parametrize("own_router", [True, False], ids=["vehicle-router", "ground-router-only"])
def test_each_part_of_a_split_run_records_its_own_nodes(pipeline_run, own_router):
    """The vehicle joins the ground's router through its own (linked to it: every message
    once, not once per path) or directly (``router: false``, as the README shows)."""
    port = free_tcp_port()
    ground = pipeline_run(split_pipeline({"listen": [f"tcp/127.0.0.1:{port}"]}),
                          "--only", "hop1,sink", "--no-rerun")
    join = {"connect": [f"tcp/127.0.0.1:{port}"]} if own_router else \
        {"router": False, "connect": [f"tcp/127.0.0.1:{port}"]}
    vehicle = pipeline_run(split_pipeline(join), "--only", "synth", "--no-rerun")
    with ground:
        # the ground's consumers are subscribed before the vehicle's source starts
        ground.wait_status("hop1", lambda st: True, what="the ground station's hop1")
        wait_for(lambda: len(ground.nodes()) == 3, what="the ground's recorder")
        with vehicle:
            v_code, v_out = vehicle.wait()
        g_code, g_out = ground.wait()
    assert v_code == 0, v_out
    assert g_code == 0, g_out
    v, g = vehicle.summary(), ground.summary()
    v_rec = [n for n in v["nodes"] if n.startswith("record")]
    g_rec = [n for n in g["nodes"] if n.startswith("record")]
    assert len(v_rec) == len(g_rec) == 1 and v_rec != g_rec, (v["nodes"].keys(), g["nodes"].keys())
    assert set(v["nodes"]) == {"synth", *v_rec} and set(g["nodes"]) == {"hop1", "sink", *g_rec}
    # each file holds its own part's outputs, as many messages as its recorder counted
    v_file, g_file = recorded(v["mcap"]), recorded(g["mcap"])
    assert v["mcap"] != g["mcap"]
    sent = v["nodes"]["synth"]["counters"]["messages_out"]
    assert v_file == {"imuflow/split/synth/imu": sent}, v_file
    assert g_file == {"imuflow/split/hop1/imu": sent}, g_file
    assert v["nodes"][v_rec[0]]["counters"]["messages_in"] == sent
    assert g["nodes"][g_rec[0]]["counters"]["messages_in"] == sent
    assert g["nodes"]["sink"]["counters"]["samples_in"] == 600
    assert f"recorded {sent} messages to {g['mcap']}" in g_out, g_out
    assert f"recorded {sent} messages to {v['mcap']}" in v_out, v_out


def test_a_node_named_record_keeps_its_place_beside_the_recorder(pipeline_run):
    pipe = split_pipeline({})
    pipe["nodes"][2]["id"] = "record"          # the user's sink, named as the recorder would be
    pipe["nodes"][2]["params"] = {}
    with pipeline_run(pipe, "--no-rerun") as run:
        code, out = run.wait()
    assert code == 0, out
    nodes = run.summary()["nodes"]
    assert nodes["record"]["counters"]["samples_in"] == 600, nodes   # the user's sink
    recorder = [n for n in nodes if n.startswith("record-")]
    assert len(recorder) == 1 and nodes[recorder[0]]["counters"]["messages_in"] == 60, nodes

"""A fleet (issue 14): several vehicles and one ground station from one pipeline file, keys and
Rerun trees by vehicle, ``imuflow list``, and four simulated vehicles in their own network
namespaces into one ground station."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import PipelineRun, rrd_rows, wait_for
from test_deploy import imu_arrays, problems, write
from imuflow.runtime import fleet
from imuflow.runtime.graph import PipelineError, load

VEHICLES = ["uav1", "uav2", "uav3", "uav4"]
PORT = 7447


def survey(vehicles=VEHICLES, hosts: dict | None = None, duration_s: float = 2.0,
           realtime: bool = False, **top) -> dict:
    """A fleet: per vehicle a synthetic IMU (its own seed), a low-pass and a sink."""
    return {"name": "survey", "record": {"path": "topics.mcap", "topics": ["**"]},
            "fleet": {"vehicles": {v: {"params": {"imu": {"seed": 10 + i}}}
                                   for i, v in enumerate(vehicles)}},
            **({"hosts": hosts} if hosts else {}), **top,
            "nodes": [{"id": "imu", "service": "source_synth",
                       "params": {"rate_hz": 200, "batch": 20, "duration_s": duration_s,
                                  "realtime": realtime}},
                      {"id": "lpf", "service": "prefilter", "inputs": {"imu": "imu/imu"},
                       "params": {"passband_hz": 20.0, "stopband_hz": 40.0, "fs_hz": 200.0}},
                      {"id": "sink", "service": "sink", "inputs": {"imu": "lpf/imu"}}]}


def solo(seed: int, duration_s: float) -> dict:
    """One vehicle's pipeline on its own, without a fleet (today's keys)."""
    doc = survey(["x"], duration_s=duration_s)
    doc.pop("fleet")
    doc["name"] = "solo"
    doc["nodes"][0]["params"]["seed"] = seed
    return doc


# -- the graph -------------------------------------------------------------------------------
def test_a_fleet_instantiates_its_nodes_once_per_vehicle_with_the_vehicle_in_every_key(tmp_path):
    doc = survey(["uav1", "uav2"])
    doc["fleet"]["nodes"] = ["imu", "lpf"]       # the sink is one node, not per vehicle...
    doc["nodes"][2]["inputs"] = {"imu": "clock/imu"}    # ...fed by a node of its own
    doc["nodes"].append({"id": "clock", "service": "source_synth"})
    pipe = load(write(tmp_path, doc))
    assert list(pipe.nodes) == ["uav1.imu", "uav2.imu", "uav1.lpf", "uav2.lpf", "sink", "clock"]
    assert pipe.nodes["uav2.lpf"].inputs == {"imu": ("uav2.imu", "imu")}
    assert pipe.nodes["sink"].inputs == {"imu": ("clock", "imu")}
    # each vehicle's own params over the node's
    assert [pipe.nodes[f"{v}.imu"].params["seed"] for v in ("uav1", "uav2")] == [10, 11]
    assert pipe.nodes["uav1.imu"].params["rate_hz"] == 200.0
    assert pipe.key("uav2.lpf", "imu") == "imuflow/survey/uav2/lpf/imu"
    assert pipe.key("clock", "imu") == "imuflow/survey/clock/imu"
    assert pipe.fleet.vehicles == ["uav1", "uav2"] and pipe.fleet.per_vehicle == ["imu", "lpf"]
    assert fleet.node_path("uav2.lpf") == "uav2/lpf" and fleet.vehicle_of("clock") is None
    # --set: one vehicle's param, or every vehicle's
    pipe = load(write(tmp_path, survey(["uav1", "uav2"])),
                overrides={"uav2": {"imu.batch": 5}, "imu": {"rate_hz": 100}})
    assert [pipe.nodes[f"{v}.imu"].params["batch"] for v in ("uav1", "uav2")] == [20, 5]
    assert [pipe.nodes[f"{v}.imu"].params["rate_hz"] for v in ("uav1", "uav2")] == [100.0] * 2
    # a list of names is a fleet without per-vehicle params
    doc = survey(["a", "b"])
    doc["fleet"]["vehicles"] = ["a", "b", "c"]
    assert len(load(write(tmp_path, doc)).nodes) == 9


def test_a_pipeline_without_a_fleet_keeps_its_keys(tmp_path):
    pipe = load(write(tmp_path, solo(1, 1.0)))
    assert pipe.fleet is None and list(pipe.nodes) == ["imu", "lpf", "sink"]
    assert pipe.key("lpf", "imu") == "imuflow/solo/lpf/imu"
    assert fleet.node_path("lpf") == "lpf"


def test_hosts_of_a_fleet_name_the_nodes_once_a_vehicle_host_gets_its_own(tmp_path):
    hosts = {"uav1": {"nodes": ["imu"]},                           # named after the vehicle
             "companion": {"vehicle": "uav2", "nodes": ["imu"]},   # or says which it is
             "ground": {"nodes": ["lpf", "sink"]}}                 # every vehicle's
    pipe = load(write(tmp_path, survey(["uav1", "uav2"], hosts)), host="ground")
    assert pipe.hosts["uav1"].nodes == ["uav1.imu"]
    assert pipe.hosts["companion"].nodes == ["uav2.imu"]
    assert pipe.hosts["ground"].nodes == ["uav1.lpf", "uav2.lpf", "uav1.sink", "uav2.sink"]
    assert list(pipe.nodes) == ["uav1.lpf", "uav2.lpf", "uav1.sink", "uav2.sink"]
    assert pipe.host_of("uav2.imu") == "companion"
    assert pipe.fleet.host_vehicle == {"uav1": "uav1", "companion": "uav2"}
    # the edges vehicle -> ground cross hosts: drop by default; the ground's own block
    assert pipe.edge_qos("uav2.lpf", "imu").congestion == "drop"
    assert pipe.edge_qos("uav2.sink", "imu").congestion == "block"
    # one vehicle's stage elsewhere, by its instance id
    hosts = {"uav1": {"nodes": ["imu", "uav1.lpf"]}, "uav2": {"nodes": ["imu"]},
             "ground": {"nodes": ["uav2.lpf", "sink"]}}
    pipe = load(write(tmp_path, survey(["uav1", "uav2"], hosts)))
    assert pipe.host_of("uav1.lpf") == "uav1" and pipe.host_of("uav2.lpf") == "ground"


def test_bad_fleet_sections_are_reported_by_field(tmp_path):
    doc = survey(["uav1", "2x", "lpf"])
    doc["fleet"]["nodes"] = ["imu", "lpf", "nobody"]
    doc["fleet"]["vehicles"]["uav1"] = {"params": {"sink": {"x": 1}, "imu": {"rate_hz": -1}},
                                        "color": "red"}
    doc["fleet"]["size"] = 4
    doc["hosts"] = {"uav1": {"nodes": ["imu"]}, "g": {"vehicle": "uav9", "nodes": ["lpf"]}}
    got = problems(tmp_path, doc, overrides={"uav1": {"gps.rate": 1}})
    want = ["fleet.size: unknown key; accepted: vehicles, nodes",
            "fleet.vehicles: vehicle name '2x': starts with a letter",
            "fleet.vehicles: vehicle name 'lpf' is also a node id",
            "fleet.vehicles.uav1.color: unknown key; accepted: params",
            "fleet.nodes: names no node 'nobody'",
            "fleet.vehicles.uav1.params.sink: names no per-vehicle node 'sink'",
            "inputs.imu: node 'sink' is not per vehicle but takes lpf/imu of the per-vehicle "
            "node 'lpf': list 'sink' in fleet.nodes too",
            "--set: --set uav1.gps: names no per-vehicle node 'gps'",
            "params.rate_hz: got -1",
            "hosts.g.vehicle: names no vehicle 'uav9'; vehicles: uav1",
            "hosts: node(s) sink on no host"]
    for w in want:
        assert any(g.startswith(w) for g in got), (w, got)
    assert len(got) == len(want), got
    # the param error names the vehicle's instance and the line of the vehicle's params
    with pytest.raises(PipelineError) as e:
        load(write(tmp_path, survey(["uav1"]) | {"fleet": {"vehicles": {
            "uav1": {"params": {"imu": {"rate_hz": -1}}}}}}))
    (err,) = e.value.errors
    line = (tmp_path / "pipeline.yaml").read_text().splitlines()[err.line - 1]
    assert err.node == "uav1.imu" and err.field == "params.rate_hz" and "rate_hz: -1" in line, err
    assert problems(tmp_path, {**solo(1, 1.0), "hosts": {"v": {"vehicle": "v", "nodes": [
        "imu", "lpf", "sink"]}}}) == ["hosts.v.vehicle: vehicle: names a vehicle of the fleet: "
                                      "the pipeline has no fleet: section"]
    assert problems(tmp_path, {**solo(1, 1.0), "fleet": {"vehicles": []}}) == [
        "fleet.vehicles: a non-empty list of vehicle names, or a mapping {name: {params: {...}}}"]


def test_check_and_the_schema_know_the_fleet(tmp_path):
    import jsonschema

    from imuflow.runtime.pipeline_schema import pipeline_schema

    doc = survey(["uav1", "uav2"], {"uav1": {"nodes": ["imu"]},
                                    "c2": {"vehicle": "uav2", "nodes": ["imu"]},
                                    "ground": {"nodes": ["lpf", "sink"]}})
    schema = pipeline_schema()
    jsonschema.validate(doc, schema)
    for bad in ({"vehicles": {"uav1": {"colour": 1}}}, {"vehicles": ["9a"]}, {"size": 2}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate({**doc, "fleet": bad}, schema)
    r = subprocess.run([sys.executable, "-m", "imuflow", "check", str(write(tmp_path, doc))],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "fleet survey: 2 vehicle(s) uav1, uav2; per vehicle: imu, lpf, sink" in r.stdout
    assert "host c2: uav2.imu" in r.stdout and \
        "host ground: uav1.lpf, uav2.lpf, uav1.sink, uav2.sink" in r.stdout, r.stdout


# -- one machine: imuflow list and the Rerun trees -------------------------------------------
def imuflow(*args, prefix=(), timeout=120):
    return subprocess.run([*prefix, sys.executable, "-m", "imuflow", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_list_shows_the_vehicles_and_rerun_holds_a_tree_per_vehicle(tmp_path):
    doc = survey(["uav1", "uav2"], duration_s=0.0, realtime=True)     # until stopped
    with PipelineRun(tmp_path, doc) as run:
        for v in ("uav1", "uav2"):
            run.wait_status(f"{v}.sink", lambda st: st.counters["samples_in"] >= 200,
                            what=f"{v}'s data at its sink")
        endpoint = json.loads((run.run_dir / "router.json").read_text())["endpoint"]
        r = imuflow("list", "--connect", endpoint)
        run.proc.send_signal(signal.SIGINT)
        code, out = run.wait()
    assert code == 0, out
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert "fleet survey: 2 vehicle(s): uav1, uav2" in lines, r.stdout
    assert "  vehicle uav1: 3 node(s)" in lines and "    on this machine:" in lines, r.stdout
    node = next(ln for ln in lines if ln.split()[0] == "survey/uav2.imu")
    assert "source_synth  running  out " in node, node
    rate = float(node.split("out ")[1].split(" msg/s")[0])
    assert 5 < rate < 15, node                         # 200 Hz in batches of 20: 10 msg/s
    assert "samples/s" in node and "kB/s" in node, node
    assert any(ln.split()[0] == "survey/record" for ln in lines), r.stdout  # not per vehicle
    # one recording, a tree per vehicle: /uav1/lpf/..., /uav2/lpf/...
    rows = rrd_rows(run.run_dir / "pipeline.rrd")
    for v in ("uav1", "uav2"):
        assert rows.get(f"/{v}/lpf/gyro", 0) > 0 and f"/{v}/imu/status" in rows, rows
    assert not any("." in path.split("/")[1] for path in rows), rows


# -- four vehicles into one ground station, each host a network namespace --------------------
def fleet_hosts(lab) -> dict:
    hosts = {v: {"nodes": ["imu"], "listen": [f"tcp/{lab.addr(v, 'ground')}:{PORT}"],
                 "insecure": True, "link_wait_s": 120} for v in VEHICLES}
    hosts["ground"] = {"nodes": ["lpf", "sink"], "insecure": True,
                       "connect": [f"tcp/{lab.addr(v, 'ground')}:{PORT}" for v in VEHICLES]}
    return hosts


def test_four_vehicles_at_200_hz_into_one_ground_station_lose_nothing(tmp_path):
    from netns import Lab

    duration = 30.0    # the window imuflow list has to see them send, on a busy machine
    with Lab([*VEHICLES, "ground"], [(v, "ground") for v in VEHICLES]) as lab:
        doc = survey(VEHICLES, fleet_hosts(lab), duration_s=duration, realtime=True)
        runs, singles = {}, []
        for h in [*VEHICLES, "ground"]:
            runs[h] = PipelineRun(tmp_path / h, doc, "--host", h, "--no-rerun", "--quiet")
            runs[h].args = [*lab.prefix(h), *runs[h].args]
        t0 = time.monotonic()
        for r in runs.values():
            r.__enter__()
        try:
            # imuflow list on the ground station, while the vehicles send
            router = tmp_path / "ground" / "run" / "router.json"
            wait_for(lambda: router.exists() and router.stat().st_size > 0, what="ground router")
            endpoint = json.loads(router.read_text())["endpoint"]

            last = {"out": ""}

            def listed():
                r = imuflow("list", "--connect", endpoint, prefix=lab.prefix("ground"))
                last["out"] = r.stdout + r.stderr
                links = [ln for ln in r.stdout.splitlines() if ln.startswith("    link uav")]
                if len(links) == 4 and " 0.0 msg/s" not in "".join(links) and \
                        all(f"    on host {v}:" in r.stdout for v in VEHICLES):
                    return r.stdout
                # the vehicles send for 20 s: on a very busy machine a listing takes seconds;
                # try while the ground runs (it ends when every vehicle has)
                assert runs["ground"].proc.poll() is None, \
                    f"the ground ended before imuflow list saw four vehicles sending:\n{last['out']}"
                return None

            listing = wait_for(listed, timeout=600, what="imuflow list: four vehicles sending",
                               poll=0.5)
            print(listing)
            t_list = time.monotonic() - t0
            # the reference: each vehicle's pipeline alone on one machine (no fleet, today's
            # keys), started while the fleet streams (their start-up is the slow part)
            singles = [PipelineRun(tmp_path / f"solo-{v}", solo(10 + i, duration), "--no-rerun",
                                   "--quiet") for i, v in enumerate(VEHICLES)]
            for s in singles:
                s.__enter__()
            results = {h: r.wait() for h, r in runs.items()}
            t_fleet = time.monotonic() - t0
            codes = [s.wait() for s in singles]
        finally:
            for r in [*runs.values(), *singles]:
                if r.proc is not None:
                    r.__exit__(None, None, None)
    t_end = time.monotonic() - t0
    for h, (code, out) in results.items():
        assert code == 0, (h, out)
    assert all(c == 0 for c, _ in codes), codes
    print(f"listed at {t_list:.1f} s, fleet ended at {t_fleet:.1f} s, single runs at "
          f"{t_end:.1f} s; ready after (s): " +
          ", ".join(f"{h} {r.summary()['ready_s']:.1f}" for h, r in runs.items()))
    assert "fleet survey: 4 vehicle(s): uav1, uav2, uav3, uav4" in listing, listing
    for v in VEHICLES:
        assert f"    link {v} -> ground: {v}.imu/imu -> lpf.imu: " in listing, listing
        # (its state: running, or draining if it had just sent its last batch)
        assert f"    on host {v}:" in listing and f"survey/{v}.imu  source_synth  " in listing
    ground = runs["ground"].summary()
    n = int(duration * 200)
    for v in VEHICLES:
        sent = runs[v].summary()["nodes"][f"{v}.imu"]["counters"]
        got = ground["nodes"][f"{v}.lpf"]["counters"]
        # counted end to end: every message of every vehicle, none missing or repeated
        assert sent["samples_out"] == n and sent["messages_out"] == n // 20, sent
        assert got["messages_in"] == n // 20 and got["samples_in"] == n, (v, got)
        for k in ("gaps", "gap_messages", "out_of_order", "missed_before_join", "decode_errors"):
            assert got.get(k, 0) == 0, (v, k, got)
        assert got["bytes_in"] == sent["bytes_out"], (v, got, sent)
    # each vehicle's result on the ground equals its pipeline run alone
    firsts = []
    for v, s in zip(VEHICLES, singles):
        alone = imu_arrays(s.summary()["mcap"], "imuflow/solo/lpf/imu")
        fleet_ = imu_arrays(ground["mcap"], f"imuflow/survey/{v}/lpf/imu")
        assert set(fleet_) == set(alone) and len(alone["sensor_time_ns"]) > 0.9 * n, v
        for k in set(alone) - {"arrival_time_ns"}:     # the wall clock of the samples' arrival
            np.testing.assert_array_equal(fleet_[k], alone[k], err_msg=f"{v} {k}")
        firsts.append(fleet_["gyro_x"][:50])
    # and the four are four vehicles, not one stream four times
    assert len({a.tobytes() for a in firsts}) == 4

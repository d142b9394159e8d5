"""The runtime end to end: real `imuflow run` processes over a real Zenoh router, real MCAP
and .rrd files read back."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, process_alive, rrd_rows, wait_for
from imuflow.io.mcap_io import ReadReport, iter_messages
from imuflow.msg.codec import codec
from imuflow.runtime.rerun_sink import verify


def chain(duration_s=2.0, rate=200, batch=20, realtime=False, hops=2, **synth):
    nodes = [{"id": "synth", "service": "source_synth",
              "params": {"rate_hz": rate, "batch": batch, "duration_s": duration_s,
                         "realtime": realtime, **synth}}]
    prev = "synth"
    for i in range(hops):
        nodes.append({"id": f"hop{i + 1}", "service": "passthrough", "inputs": {"imu": f"{prev}/imu"}})
        prev = f"hop{i + 1}"
    nodes.append({"id": "sink", "service": "sink", "inputs": {"imu": f"{prev}/imu"}})
    return {"name": "t", "record": {"path": "run/topics.mcap", "topics": ["**"]}, "nodes": nodes}


def test_chain_delivers_every_sample_and_files_read_back(pipeline_run):
    run = pipeline_run(chain(duration_s=2.0, rate=200, batch=20))
    with run:
        code, out = run.wait()
    assert code == 0, out
    s = run.summary()
    assert s["nodes"]["sink"]["counters"]["samples_in"] == 400
    for nid in ("hop1", "hop2", "sink"):
        c = s["nodes"][nid]["counters"]
        assert c["gaps"] == 0 and c["gap_samples"] == 0 and c["decode_errors"] == 0, (nid, c)
    # Rerun: one merged recording with every logging node's entities, every sample
    rrd = run.run_dir / "pipeline.rrd"
    ok, msg = verify(rrd)
    assert ok, msg
    rows = rrd_rows(rrd)
    for hop in ("hop1", "hop2"):
        assert rows[f"/{hop}/gyro"] == 400 and rows[f"/{hop}/accel"] == 400, rows
    # MCAP: every data message of every topic, decodable
    report = ReadReport()
    per_topic = {}
    samples = {}
    for topic, schema, enc, data, _, _ in iter_messages(run.tmp / "run" / "topics.mcap", report=report):
        assert enc == "protobuf" and schema == "ImuBatch"
        m = codec(schema).decode(data)
        per_topic[topic] = per_topic.get(topic, 0) + 1
        samples[topic] = samples.get(topic, 0) + len(m)
    assert report.complete, report.error
    assert per_topic == {f"imuflow/t/{n}/imu": 20 for n in ("synth", "hop1", "hop2")}
    assert set(samples.values()) == {400}
    assert "received 400 samples" in out


def test_killed_node_is_restarted_and_the_gap_is_reported(pipeline_run):
    run = pipeline_run(chain(duration_s=6.0, rate=200, batch=10, realtime=True, hops=1))
    with run:
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 200, what="data at the sink")
        pid = run.nodes()["hop1"]["pid"]
        os.kill(pid, signal.SIGKILL)
        wait_for(lambda: run.nodes()["hop1"]["incarnation"] == 1, what="the restart of hop1")
        code, out = run.wait()
    assert code == 0, out
    s = run.summary()
    assert s["nodes"]["hop1"]["restarts"] == 1
    sink = s["nodes"]["sink"]["counters"]
    assert sink["publisher_restarts"] >= 1, sink
    assert sink["time_gaps"] >= 1 and sink["gap_samples"] > 0, sink
    assert sink["samples_in"] + sink["gap_samples"] <= 1200
    assert "restarting" in out


def test_a_restarted_source_sends_its_past_again_and_the_consumers_drop_it(pipeline_run):
    run = pipeline_run(chain(duration_s=5.0, rate=200, batch=10, realtime=True, hops=1))
    with run:
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 300, what="data at the sink")
        os.kill(run.nodes()["synth"]["pid"], signal.SIGKILL)
        code, out = run.wait()
    assert code == 0, out
    s = run.summary()
    hop, sink = s["nodes"]["hop1"]["counters"], s["nodes"]["sink"]["counters"]
    # the restarted simulator starts again at t = 0: hop1 drops what it already had, so
    # nothing reaches the sink twice and nothing is missing
    assert hop["replayed_samples"] >= 300 and hop["time_backwards"] == 0, hop
    assert sink["samples_in"] + sink["gap_samples"] == 1000 and sink["time_backwards"] == 0, sink
    assert "sent again" in out
    # the summary counts every run of the restarted source, not only its last
    synth = s["nodes"]["synth"]
    assert synth["restarts"] == 1 and len(synth["runs"]) == 2, synth
    assert synth["counters"]["samples_out"] == sum(r["counters"]["samples_out"]
                                                   for r in synth["runs"]) > 1000


def test_sigint_stops_sources_first_and_every_file_is_complete(pipeline_run):
    run = pipeline_run(chain(duration_s=0.0, rate=500, batch=10, realtime=True, hops=1))
    with run:
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 500, what="data at the sink")
        t0 = time.monotonic()
        run.proc.send_signal(signal.SIGINT)
        code, out = run.wait()
        shutdown_s = time.monotonic() - t0
    assert code == 0, out
    s = run.summary()
    # the drain ended by itself (every node finished), not by the runner's 30 s timeout; the
    # wall-clock bound is loose: a busy 2-core machine stretches process exits
    assert "drain timed out" not in out and "drained in" in out, out
    assert all(n["state"] == "finished" for n in s["nodes"].values()), (s["nodes"], out)
    assert shutdown_s < 120, (shutdown_s, s["stop"], out)
    # every sample the source sent reached the sink: the drain lost nothing
    assert s["nodes"]["sink"]["counters"]["samples_in"] == s["nodes"]["synth"]["counters"]["samples_out"]
    from mcap.reader import make_reader

    with open(run.tmp / "run" / "topics.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count > 0
    ok, msg = verify(run.run_dir / "pipeline.rrd")
    assert ok, msg


PLUGIN = '''
class Exploding:
    MANIFEST = {"name": "exploding", "summary": "fails at its first message",
                "inputs": {"imu": {"schema": "ImuBatch"}}, "outputs": {"imu": {"schema": "ImuBatch"}}}

    def __init__(self, node):
        self.node = node

    def on_message(self, name, msg):
        raise RuntimeError("boom: this stage cannot cope")
'''


def test_node_failing_for_good_fails_the_run_with_its_log_and_the_rest_drains(pipeline_run, tmp_path):
    (tmp_path / "myplugins.py").write_text(PLUGIN)
    pipe = chain(duration_s=1.0, hops=1)
    pipe["nodes"][1]["service"] = "myplugins:Exploding"    # module:Class plugin
    pipe["nodes"][1]["restart"] = "never"
    run = pipeline_run(pipe, env={"PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"})
    with run:
        code, out = run.wait()
    assert code == 1, out
    assert "failed for good" in out and "boom: this stage cannot cope" in out
    s = run.summary()
    assert s["failed"] == ["hop1"] and s["nodes"]["sink"]["state"] == "finished"


COMMAND_NODE = r'''
"""A node that uses no imuflow code: only Zenoh and the protobuf schema (any language could)."""
import json, os, threading, zenoh
from imuflow.v1 import imu_pb2  # generated from schemas/ (protoc would do for another language)

cfg = json.loads(os.environ["IMUFLOW_NODE_CONFIG"])
zc = zenoh.Config()
zc.insert_json5("mode", '"client"')
zc.insert_json5("scouting/multicast/enabled", "false")
zc.insert_json5("connect/endpoints", json.dumps(cfg["zenoh_connect"]))
s = zenoh.open(zc)
pub = s.declare_publisher(cfg["outputs"]["imu"]["key"], congestion_control=zenoh.CongestionControl.BLOCK)
done = threading.Event()
seq = 0
def on(sample):
    global seq
    m = imu_pb2.ImuBatch.FromString(sample.payload.to_bytes())
    m.header.node, m.header.seq = cfg["node"], seq
    m.gyro_x[:] = [2 * g for g in m.gyro_x]          # this node doubles gyro x
    pub.put(m.SerializeToString())
    seq += 1
    if m.header.HasField("eos"):
        done.set()
sub = s.declare_subscriber(cfg["inputs"]["imu"]["key"], on)
tok = s.liveliness().declare_token(f"imuflow/@lv/{cfg['pipeline']}/{cfg['node']}")
done.wait(120)
s.close()
'''


def _doubler(tmp_path):
    """A command service (COMMAND_NODE) in a folder of its own; its path, for ``service:``."""
    folder = tmp_path / "doubler"
    folder.mkdir()
    (folder / "node_main.py").write_text(COMMAND_NODE)
    (folder / "service.yaml").write_text(textwrap.dedent(f"""\
        name: doubler
        summary: doubles gyro x; a command node
        entry: {{command: ["{sys.executable}", "node_main.py"]}}
        inputs: {{imu: {{schema: ImuBatch}}}}
        outputs: {{imu: {{schema: ImuBatch}}}}
    """))
    return str(folder)


def test_command_node_speaking_zenoh_and_the_schemas(pipeline_run, tmp_path):
    pipe = chain(duration_s=1.0, hops=1)
    pipe["nodes"][1]["service"] = _doubler(tmp_path)
    run = pipeline_run(pipe)
    with run:
        code, out = run.wait()
    assert code == 0, out
    assert run.summary()["nodes"]["sink"]["counters"]["samples_in"] == 200
    got = {}
    for topic, schema, _, data, _, _ in iter_messages(run.tmp / "run" / "topics.mcap"):
        m = codec(schema).decode(data)
        if len(m):
            got.setdefault(topic, []).append(m["gyro_x"].copy())
    raw = np.concatenate(got["imuflow/t/synth/imu"])
    doubled = np.concatenate(got["imuflow/t/hop1/imu"])
    assert np.array_equal(doubled, 2 * raw)


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` now (from /proc)."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _proc_line(pid: int) -> str:
    """``pid``'s state, kernel wait channel and command line, for a failure message."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        with open(f"/proc/{pid}/wchan") as f:
            wchan = f.read()
        with open(f"/proc/{pid}/cmdline") as f:
            cmd = f.read().replace("\0", " ")[:160]
    except OSError as e:
        return f"{pid}: {e}"
    return f"{pid} state {state} wchan {wchan}: {cmd}"


def test_a_killed_runner_leaves_no_process_behind(pipeline_run, tmp_path):
    """Issue 17, item 8: SIGKILL of the runner (nothing of it runs) ends its fork server, every
    forked node (the kernel's parent-death signal) and a command service (started through the
    lifeline), instead of orphaning them."""
    pipe = chain(duration_s=0.0, rate=200, batch=10, realtime=True, hops=2)
    pipe["nodes"][2]["service"] = _doubler(tmp_path)     # hop2: a command service
    run = pipeline_run(pipe)
    with run:
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 100, what="data at the sink")
        below = _descendants(run.proc.pid)
        nodes = {n["pid"]: nid for nid, n in run.nodes().items()}
        assert set(nodes) <= below and len(below) > len(nodes)   # the nodes and the fork server
        # each forked node is named after itself in `top` and `ps` (the command service is not)
        for pid, nid in nodes.items():
            if nid != "hop2":
                assert Path(f"/proc/{pid}/comm").read_text().strip() == nid[:15]
        run.proc.kill()
        run.proc.wait(30)
        deadline = time.monotonic() + 60
        while any(process_alive(p) for p in below) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = sorted(p for p in below if process_alive(p))
        logs = {nodes[p]: run.run_dir / "logs" / f"{nodes[p]}.log" for p in left if p in nodes}
        assert not left, "still running 60 s after the runner's SIGKILL:\n" + "\n".join(
            [_proc_line(p) + (f" (node {nodes[p]})" if p in nodes else "") for p in left] +
            [f"--- {nid}.log:\n" + path.read_text()[-3000:] for nid, path in logs.items()
             if path.exists()])


def test_a_forged_end_of_stream_is_counted_and_ends_nothing(pipeline_run):
    """Issue 17 finding 2: one unauthenticated put of an end-of-stream on the source's key
    used to end every stage downstream. Now only the tag made with the run's key ends a
    stream: the forged ones (no tag, a wrong tag, the runner's sequence number) are counted
    and every sample still arrives."""
    from imuflow.msg.codec import SCHEMA_VERSION, Header
    from imuflow.runtime.eos import eos_tag, new_run_key
    from imuflow.runtime.node import RUNNER_EOS_SEQ

    run = pipeline_run(chain(duration_s=6.0, rate=200, batch=20, realtime=True))
    with run:
        session = run.connect()
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 100, what="sink receiving")
        key = "imuflow/t/synth/imu"
        c = codec("ImuBatch")
        forged = [(Header(schema_version=SCHEMA_VERSION, node="synth", seq=5), b""),
                  (Header(schema_version=SCHEMA_VERSION, node="synth", seq=6),
                   eos_tag(new_run_key(), key, 0)),        # the right shape, another run's key
                  (Header(schema_version=SCHEMA_VERSION, node="synth", seq=RUNNER_EOS_SEQ), b"")]
        for h, tag in forged:
            session.put(key, c.encode_eos(h, "finished", 0, 0, tag=tag))
        code, out = run.wait()
    assert code == 0, out
    s = run.summary()["nodes"]
    assert s["sink"]["counters"]["samples_in"] == 1200, s["sink"]["counters"]
    assert s["hop1"]["counters"]["forged_eos"] == 3, s["hop1"]["counters"]
    assert any("without this run's tag was ignored" in w for w in s["hop1"].get("warnings", [])) \
        or "without this run's tag was ignored" in (run.run_dir / "logs" / "hop1.log").read_text()


def test_the_fork_server_preloads_what_the_pipelines_nodes_use(tmp_path, monkeypatch):
    """The fork server imports rerun-sdk only when nodes log to Rerun, and the library module of
    each stage in the pipeline (scipy.signal, PyWavelets with the DSP stages): not every heavy
    module for a chain that uses none of them. Each name it lists imports."""
    import importlib

    import yaml

    from imuflow.runtime.graph import load
    from imuflow.runtime.runner import PRELOAD, preload_for

    monkeypatch.delenv("IMUFLOW_PRELOAD", raising=False)
    p = tmp_path / "chain.yaml"
    p.write_text(yaml.safe_dump(chain()))
    synth = ["imuflow.stages.source_synth"]     # passthrough and sink have no library stage
    assert preload_for(load(p), rerun=False) == PRELOAD + synth
    assert preload_for(load(p), rerun=True) == PRELOAD + ["rerun"] + synth
    full = preload_for(load(REPO / "pipeline.yaml"), rerun=True)
    for module in ("imuflow.stages.prefilter", "imuflow.stages.denoise", "imuflow.stages.fusion",
                   "imuflow.stages.allan_monitor", "imuflow.stages.source_sim"):
        assert module in full, full
    for module in full:
        importlib.import_module(module)
    monkeypatch.setenv("IMUFLOW_PRELOAD", "numpy,zenoh")
    assert preload_for(load(p), rerun=True) == ["numpy", "zenoh"]

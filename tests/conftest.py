"""Shared helpers of the tests: batch cuts for the streaming stages, and, for the
multi-process tests, real `imuflow run` processes over real Zenoh.

Synchronisation is on conditions (a file the runner writes, a node's published status), each
with a generous timeout for a busy 2-core machine; every process is reaped at the end.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
# the shared logs beside the checkout; IMUFLOW_SHARED_DATA names them elsewhere (a worktree)
SHARED_DATA = Path(os.environ.get("IMUFLOW_SHARED_DATA") or REPO.parent / "shared" / "data")
START_TIMEOUT_S = 120.0


def batch_bounds(n, sizes):
    """Cut range(n) into batches of the drawn sizes (0 and 1 included), the rest last: a list
    of (start, stop)."""
    out, i = [], 0
    for s in sizes:
        out.append((i, min(n, i + s)))
        i = min(n, i + s)
    out.append((i, n))
    return out


def process_alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie, ended but not yet reaped, is not running)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_for(predicate, timeout=START_TIMEOUT_S, what="condition", poll=0.02):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(poll)


class PipelineRun:
    """``imuflow run`` of a pipeline written into ``tmp``, as a real process."""

    def __init__(self, tmp: Path, pipeline: dict, *extra: str, env: dict | None = None):
        self.tmp = Path(tmp)
        self.tmp.mkdir(parents=True, exist_ok=True)
        self.path = self.tmp / "pipeline.yaml"
        self.path.write_text(yaml.safe_dump(pipeline, sort_keys=False))
        self.run_dir = self.tmp / "run"
        self.args = [sys.executable, "-m", "imuflow", "run", str(self.path), "--out",
                     str(self.run_dir), *extra]
        self.env = dict(os.environ, **(env or {}))
        self.proc = None
        self.session = None
        self.statuses: queue.Queue = queue.Queue()
        self.latest: dict = {}

    def __enter__(self):
        self.proc = subprocess.Popen(self.args, cwd=self.tmp, env=self.env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        return self

    def __exit__(self, *exc):
        if self.session is not None:
            self.session.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        if self.proc.stdout:
            self.proc.stdout.close()

    def wait(self, timeout=300.0) -> tuple[int, str]:
        out, _ = self.proc.communicate(timeout=timeout)
        self.output = out
        return self.proc.returncode, out

    def connect(self):
        """A Zenoh client on the runner's router, subscribed to every node's status."""
        from imuflow.runtime import transport
        from imuflow.v1 import status_pb2

        router = self.run_dir / "router.json"
        wait_for(lambda: router.exists() and router.stat().st_size > 0, what="router.json")
        endpoint = json.loads(router.read_text())["endpoint"]
        self.session = transport.open_session("client", [endpoint])

        def on_status(sample):
            st = status_pb2.NodeStatus.FromString(sample.payload.to_bytes())
            self.latest[st.node] = st

        self._sub = self.session.declare_subscriber("imuflow/@status/**", on_status)
        return self.session

    def wait_status(self, node: str, predicate, timeout=START_TIMEOUT_S, what=""):
        if self.session is None:
            self.connect()
        return wait_for(lambda: node in self.latest and predicate(self.latest[node]) and
                        self.latest[node], timeout, what or f"status of {node}")

    def nodes(self) -> dict:
        path = self.run_dir / "nodes.json"
        wait_for(path.exists, what="nodes.json")
        return json.loads(path.read_text())

    def summary(self) -> dict:
        return json.loads((self.run_dir / "summary.json").read_text())


@pytest.fixture
def pipeline_run(tmp_path):
    runs = []

    def make(pipeline: dict, *extra, env=None):
        r = PipelineRun(tmp_path / f"p{len(runs)}", pipeline, *extra, env=env)
        runs.append(r)
        return r

    yield make
    for r in runs:
        if r.proc is not None and r.proc.poll() is None:
            r.__exit__(None, None, None)


def recorded_topics(path: Path) -> dict:
    """``{"node/output": [Message, ...]}`` of the non-empty data messages of an MCAP file."""
    from imuflow.io.mcap_io import iter_messages
    from imuflow.msg.codec import codec

    out: dict = {}
    for topic, schema, _, data, _, _ in iter_messages(path):
        msg = codec(schema).decode(data)
        if len(msg):
            out.setdefault("/".join(topic.split("/")[-2:]), []).append(msg)
    return out


def concat(msgs, *names):
    """Each of the array fields ``names`` of the messages ``msgs`` joined in order."""
    import numpy as np

    return [np.concatenate([m[n] for m in msgs]) for n in names]


def rrd_rows(path: Path) -> dict[str, int]:
    """Rows per entity path in a Rerun recording, read back with rerun's own reader."""
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if "sensor_time" in chunk.timeline_names:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


# The test files that take longest (minutes: pipelines paced in real time, rendered screenshots,
# several hosts in network namespaces), measured with --durations on this 2-core machine. They
# are collected first, so that the workers of `make test` (pytest-xdist, a file to a worker,
# `--no-loadscope-reorder`: files in this order, not by their number of tests) start them
# first and end together, rather than one worker finishing a long file alone while the
# others are idle (longest-processing-time-first scheduling). Order only: every test runs.
LONGEST_FIRST = (   # 25 Dec 2026, file wall totals at 4 workers, 339 s down to 37 s
    "test_screenshots.py", "test_link.py", "test_fusion_services.py", "test_packaging.py",
    "test_experiment.py", "test_stage_allan_monitor.py", "test_source_mavlink.py",
    "test_fleet.py", "test_cli_files.py", "test_runtime.py", "test_cli_mistakes.py",
    "test_mavlink_live_pipeline.py", "test_watchdog.py", "test_formats.py",
    "test_mcap_replay.py", "test_allan_streaming.py", "test_offline_cli.py", "test_deploy.py",
    "test_emulator.py", "test_foxglove.py", "test_dsp_services.py", "test_allan_identify.py",
    "test_ekf.py", "test_cli_allan.py", "test_recorder_faults.py", "test_fusion_memory.py",
    "test_split_runs.py", "test_ulog_highrate_pipeline.py", "test_px4_pipeline.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    order = {id(item): k for k, item in enumerate(items)}
    items.sort(key=lambda it: (rank.get(it.path.name, len(rank)), order[id(it)]))

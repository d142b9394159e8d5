"""A user's mistakes on the command line get one clear message and exit status 2 (issue 12):
unknown nodes in --set, missing files, devices and recorded topics, unknown scenarios, introspection
with nothing running;
files named in a pipeline are relative to the pipeline file, files given with --set to
the current folder; a pipeline of one source ends at
once; --viewer without a display saves instead; a failed node's message reaches --quiet."""

import os
import subprocess
import sys
import time

import pytest

from conftest import REPO

SIM = ("  - id: sim\n    service: source_sim\n    params: {scenario: paper, duration_s: 3}\n")


def imuflow(*args, cwd, env=None, timeout=180):
    return subprocess.run([sys.executable, "-m", "imuflow", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env=env)


def write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_set_on_a_node_that_does_not_exist_names_the_nodes(tmp_path):
    r = imuflow("check", str(REPO / "pipeline.yaml"), "--set", "ghost.x=1", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--set names no node 'ghost'" in r.stderr and "sim, lpf, wden" in r.stderr


def test_files_in_a_pipeline_are_relative_to_it_and_must_exist(tmp_path):
    rec = REPO / "recordings" / "paper-flight" / "topics.mcap"
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "flight.mcap").write_bytes(rec.read_bytes())
    p = write(tmp_path / "pipes" / "replay.yaml", "name: r\nnodes:\n  - id: rep\n    service: source_mcap\n"
                                                   "    params: {path: ../data/flight.mcap}\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    assert imuflow("check", str(p), cwd=elsewhere).returncode == 0
    (tmp_path / "data" / "flight.mcap").unlink()
    r = imuflow("check", str(p), cwd=elsewhere)
    assert r.returncode == 2 and "field 'params.path'" in r.stderr
    assert "no such file: ../data/flight.mcap" in r.stderr and str(tmp_path / "data") in r.stderr



def test_a_file_given_with_set_is_relative_to_the_current_folder(tmp_path):
    """A path typed on the command line means what it means in the shell."""
    rec = REPO / "recordings" / "paper-flight" / "topics.mcap"
    p = write(tmp_path / "pipes" / "replay.yaml", "name: r\nnodes:\n  - id: rep\n    service: source_mcap\n"
                                                   "    params: {path: ../data/flight.mcap}\n")
    here = tmp_path / "here"
    here.mkdir()
    (here / "mine.mcap").write_bytes(rec.read_bytes())
    assert imuflow("check", str(p), "--set", "rep.path=mine.mcap", cwd=here).returncode == 0
    r = imuflow("check", str(p), "--set", "rep.path=other.mcap", cwd=here)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"no such file: other.mcap (relative to the current folder: {here / 'other.mcap'})" in r.stderr

def test_an_unknown_scenario_is_refused_before_the_run(tmp_path):
    p = write(tmp_path / "p.yaml", "name: s\nnodes:\n  - id: sim\n    service: source_sim\n"
                                   "    params: {scenario: moon}\n")
    r = imuflow("run", str(p), "--no-rerun", cwd=tmp_path)
    assert r.returncode == 2 and "unknown scenario 'moon'" in r.stderr and "paper, static" in r.stderr


@pytest.mark.parametrize("argv", [["status"], ["list"], ["topic", "echo", "sim/imu"],
                                  ["topic", "hz", "imuflow/x/sim/imu"],
                                  ["record", str(REPO / "pipeline.yaml"), "-o", "x.mcap"]])
def test_introspection_with_nothing_running_says_so(tmp_path, argv):
    r = imuflow(*argv, cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "no pipeline running" in r.stderr


def test_a_dead_router_is_no_pipeline_running(tmp_path):
    from imuflow.runtime.transport import free_tcp_port

    r = imuflow("status", "--connect", f"tcp/127.0.0.1:{free_tcp_port()}", cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and "nothing answers at tcp/127.0.0.1:" in r.stderr


def test_a_pipeline_of_one_source_ends_when_the_source_does(tmp_path):
    p = write(tmp_path / "p.yaml", "name: one\nnodes:\n" + SIM)
    t0 = time.monotonic()
    r = imuflow("run", str(p), "--no-rerun", "--quiet", "--out", "run", cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert time.monotonic() - t0 < 60        # it waited 120 s for nodes that do not exist


def test_viewer_without_a_display_saves_the_recording_and_says_so(tmp_path):
    p = write(tmp_path / "p.yaml", "name: v\nnodes:\n" + SIM)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = imuflow("run", str(p), "--viewer", "--quiet", "--out", "run", cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "needs a display" in r.stderr and (tmp_path / "run" / "pipeline.rrd").is_file()


def test_quiet_shows_why_a_node_failed(tmp_path):
    write(tmp_path / "notes.mcap", "not an mcap file")
    p = write(tmp_path / "p.yaml", "name: f\nnodes:\n  - id: rep\n    service: source_mcap\n"
                                   "    params: {path: notes.mcap}\n")
    r = imuflow("run", str(p), "--no-rerun", "--quiet", "--out", "run", cwd=tmp_path)
    assert r.returncode == 1
    assert "rep failed:" in r.stdout and "notes.mcap" in r.stdout, r.stdout


def test_check_verifies_the_topics_named_for_a_recording(tmp_path):
    r = imuflow("check", str(REPO / "pipelines" / "replay-mcap.yaml"), "--set",
                "replay.imu_topic=/nope", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "field 'params.imu_topic'" in r.stderr and "no topic '/nope' for output 'imu'" in r.stderr
    assert "imuflow/sim/sim/imu" in r.stderr        # the topics the recording has
    r = imuflow("check", str(REPO / "pipelines" / "replay-mcap.yaml"), "--set",
                "replay.topics=[/none]", cwd=tmp_path)
    assert r.returncode == 2 and "field 'params.topics'" in r.stderr and "'/none'" in r.stderr


def test_check_verifies_a_serial_device_is_there(tmp_path):
    r = imuflow("check", str(REPO / "pipelines" / "mavlink-live.yaml"), "--set",
                "mav.url=/dev/ttyIMUFLOW9", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "field 'params.url'" in r.stderr and "no such serial device: /dev/ttyIMUFLOW9" in r.stderr

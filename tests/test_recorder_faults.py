"""The recorder under faults: a full disk (a real tmpfs that fills up), a recorder killed
mid-run, a recorder restarted; the MCAP read back with the generic chunk reader."""

import os
import signal
import subprocess
import time

import pytest

from conftest import wait_for
from imuflow.io.mcap_io import FLUSH_S, McapRecorder, ReadReport, iter_messages
from test_runtime import chain


def test_a_write_to_a_full_device_ends_the_recording_without_raising(tmp_path):
    if not os.path.exists("/dev/full"):
        pytest.skip("needs /dev/full")
    rec = McapRecorder("/dev/full")
    for i in range(5000):
        assert rec.write("t", "ImuBatch", os.urandom(2000)) is (rec.error is None)
    rec.close()
    assert rec.error is not None and rec.error.errno == 28
    assert rec.messages + rec.lost == 5000 and rec.lost > 0


def test_a_chunk_is_written_each_second_so_a_killed_writer_keeps_all_but_the_last(tmp_path):
    path = tmp_path / "r.mcap"
    rec = McapRecorder(path)
    t_end = time.monotonic() + 2.5 * FLUSH_S
    n = 0
    while time.monotonic() < t_end:
        rec.write("t", "ImuBatch", b"\x08\x01" * 50)
        n += 1
        time.sleep(0.005)
    # not closed: as if the process were killed now
    report = ReadReport()
    got = sum(1 for _ in iter_messages(path, report=report))
    assert not report.complete
    # at least two chunks of one second each are in the file: all but the last second
    assert got >= n * (2.0 / 2.5) * 0.8, (got, n)
    rec.close()


def _tmpfs(path, size):
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                       capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()})")


def test_a_full_disk_is_a_clear_error_the_rest_goes_on_and_the_file_reads(pipeline_run, tmp_path):
    disk = tmp_path / "disk"
    _tmpfs(disk, "3m")
    try:
        pipe = chain(duration_s=300.0, rate=1000, batch=50, realtime=False, hops=1)
        pipe["record"] = {"path": "topics.mcap", "topics": ["**"]}  # into the run folder
        run = pipeline_run(pipe, "--no-rerun")
        run.run_dir = disk / "run"
        run.args[run.args.index("--out") + 1] = str(run.run_dir)
        with run:
            code, out = run.wait()
        assert code == 1, out
        assert "Traceback" not in out, out
        # the recorder says what happened (its log is on the full disk too: the runner shows
        # the error from the recorder's final status), the runner goes on without its files
        assert "failed (No space left on device)" in out and "messages recorded" in out, out
        assert "not written:" in out and "summary.json" in out, out
        # every sample still went through the pipeline
        assert "sink: received 300000 samples" in out, out
        # the file reads up to its last complete chunk, and says where it stopped
        report = ReadReport()
        got = sum(1 for _ in iter_messages(run.run_dir / "topics.mcap", report=report))
        assert got > 100 and not report.complete, report
    finally:
        subprocess.run(["umount", "-l", str(disk)])


def test_a_killed_recorder_keeps_all_but_its_last_second_and_its_restart_keeps_the_file(pipeline_run):
    run = pipeline_run(chain(duration_s=8.0, rate=200, batch=10, realtime=True, hops=0))
    with run:
        run.wait_status("record", lambda st: st.counters["messages_in"] >= 60,
                        what="3 s recorded (one topic: 20 messages/s)")
        taken = run.latest["record"].counters["messages_in"]
        os.kill(run.nodes()["record"]["pid"], signal.SIGKILL)
        wait_for(lambda: run.nodes()["record"]["incarnation"] == 1, what="the recorder's restart")
        code, out = run.wait()
    assert code == 0, out
    first = run.tmp / "run" / "topics.mcap"
    report = ReadReport()
    kept = sum(1 for _ in iter_messages(first, report=report))
    # the status said `taken` (it is at most a status period old when the kill came): all
    # but about the last second (20 messages/s: 200 Hz in batches of 10, one topic)
    assert kept >= taken - 20 * (FLUSH_S + 1.0), (kept, taken, report)
    again = run.tmp / "run" / "topics.restart1.mcap"
    report = ReadReport()
    assert sum(1 for _ in iter_messages(again, report=report)) > 0 and report.complete, report
    assert "the earlier file is kept" in out

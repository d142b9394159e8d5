"""The runner's watchdog and the run timeout: verdicts from statuses (a fake clock, a fake
process state and machine load), the process state read from /proc of a real stopped child,
then real `imuflow run` processes with a node stopped by SIGSTOP, a node stuck in its own code,
and a run that outlives its timeout. What a run listens on: tests/test_local_access.py."""

import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import wait_for
from imuflow.runtime.watchdog import (OVERLOAD_PER_CPU, SILENT_CONFIRM, STALL_RESTART_S,
                                      Watchdog, process_cpu_s, process_state)
from imuflow.v1 import status_pb2
from test_runtime import chain


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def status(node="n", incarnation=0, taken=0, pending=0, waiting_for="", final=False):
    st = status_pb2.NodeStatus(node=node, final=final)
    st.header.incarnation = incarnation
    st.counters["messages_in"] = taken
    st.counters["inputs_pending"] = pending
    if waiting_for:
        st.info["waiting_for"] = waiting_for
    return st


class Machine:
    """The process states, CPU seconds and load the watchdog sees (set by a test)."""

    def __init__(self, state="S", load=0.5):
        self.states, self.cpu_s, self.load_per_cpu = {}, {}, load
        self.default = state

    def state(self, pid):
        return self.states.get(pid, self.default)

    def cpu(self, pid):
        return self.cpu_s.get(pid, 0.0)

    def load(self):
        return self.load_per_cpu


def dog_on(machine, clock):
    return Watchdog(clock, state=machine.state, cpu=machine.cpu, load=machine.load)


def test_a_stopped_node_is_reported_after_the_limit_and_killed_at_once():
    clock, machine = Clock(), Machine(state="T", load=10 * OVERLOAD_PER_CPU)
    dog = dog_on(machine, clock)
    assert dog.verdict("n", 0, 4.0, pid=7) is None   # no status yet: not judged
    dog.observe(status(taken=5))
    clock.t += 3.9
    assert dog.verdict("n", 0, 4.0, pid=7) is None
    clock.t += 0.2
    finding = dog.verdict("n", 0, 4.0, pid=7)
    assert finding.kind == "silent" and "no status for 4.1 s (the process is stopped)" \
        in finding.text
    assert finding.restart_due()                     # stopped: confirmed, whatever the load
    assert dog.verdict("n", 1, 4.0, pid=7) is None   # a new incarnation starts afresh
    assert dog.verdict("n", 0, 0.0, pid=7) is None   # watchdog_s: 0 is off


def test_a_silent_running_node_is_killed_only_once_confirmed_by_wall_time_or_cpu():
    clock, machine = Clock(), Machine(state="R", load=0.5)
    dog = dog_on(machine, clock)
    dog.observe(status(taken=5))
    clock.t += 4.1
    finding = dog.verdict("n", 0, 4.0, pid=7)        # reported within the 5 s of issue 17
    assert finding.kind == "silent" and "hung, or starved of CPU" in finding.text
    assert not finding.restart_due() and finding.confirm_s == SILENT_CONFIRM * 4.0
    clock.t = 100.0 + SILENT_CONFIRM * 4.0 - 0.1
    assert not dog.verdict("n", 0, 4.0, pid=7).restart_due()
    clock.t += 0.2                                   # 20 s silent with CPU to spare: hung
    assert dog.verdict("n", 0, 4.0, pid=7).restart_due()
    # the same silence on an overloaded machine, the process getting little CPU: starved
    machine.load_per_cpu = OVERLOAD_PER_CPU
    machine.cpu_s[7] = 3.0
    clock.t += 100.0
    finding = dog.verdict("n", 0, 4.0, pid=7)
    assert not finding.restart_due(), finding
    assert "3.0 CPU s since reported; the machine is overloaded: load 2.0 per CPU" in finding.text
    machine.cpu_s[7] = SILENT_CONFIRM * 4.0          # it had 20 s of CPU and said nothing: hung
    assert dog.verdict("n", 0, 4.0, pid=7).restart_due()
    # a status ends the episode; the next one counts its CPU afresh
    dog.observe(status(taken=6))
    assert dog.verdict("n", 0, 4.0, pid=7) is None
    clock.t += 4.1
    assert not dog.verdict("n", 0, 4.0, pid=7).restart_due()
    machine.cpu_s[7] += SILENT_CONFIRM * 4.0 - 0.5
    assert not dog.verdict("n", 0, 4.0, pid=7).restart_due()
    machine.states[7] = "T"                          # stopped: killed at once, overloaded or not
    assert dog.verdict("n", 0, 4.0, pid=7).restart_due()


def test_the_state_of_a_real_stopped_process_is_read_from_proc():
    if not os.path.exists(f"/proc/{os.getpid()}/stat"):
        pytest.skip("needs Linux /proc")
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        wait_for(lambda: process_state(child.pid) == "S", timeout=30, what="the child asleep")
        os.kill(child.pid, signal.SIGSTOP)
        wait_for(lambda: process_state(child.pid) == "T", timeout=30, what="the child stopped")
        os.kill(child.pid, signal.SIGCONT)
        wait_for(lambda: process_state(child.pid) != "T", timeout=30, what="the child resumed")
    finally:
        child.kill()
        child.wait(30)
    assert process_state(child.pid) == ""            # reaped: no such process
    assert process_state(None) == "" and process_cpu_s(None) is None


def test_the_cpu_time_of_a_real_busy_process_is_read_from_proc():
    if not os.path.exists(f"/proc/{os.getpid()}/stat"):
        pytest.skip("needs Linux /proc")
    busy = subprocess.Popen([sys.executable, "-c", "import time\nt = time.process_time()\n"
                             "while time.process_time() - t < 1.0: pass\nimport time; time.sleep(60)"])
    try:
        # independent of /proc parsing: the child's own process_time() reached 1.0 s
        wait_for(lambda: (process_cpu_s(busy.pid) or 0.0) >= 1.0, timeout=120,
                 what="the child's CPU second")
        assert process_cpu_s(busy.pid) < 1.0 + 30.0     # and it did not run away
    finally:
        busy.kill()
        busy.wait(30)


def test_a_node_taking_no_input_while_input_waits_is_stuck():
    clock, machine = Clock(), Machine(load=0.5)
    dog = dog_on(machine, clock)
    dog.observe(status(taken=10, pending=3))
    for _ in range(5):                               # statuses flow, nothing is taken
        clock.t += 1.0
        dog.observe(status(taken=10, pending=40))
    finding = dog.verdict("n", 0, 4.0)
    assert finding.kind == "stuck" and "40 input message(s) waiting and none taken for 5.0 s" \
        in finding.text
    # a stage may rightly be busy for a while (a JIT compile): restarted only much later
    assert not finding.restart_due()
    clock.t += STALL_RESTART_S
    dog.observe(status(taken=10, pending=40))
    assert dog.verdict("n", 0, 4.0).restart_due()
    # on an overloaded machine a slow stage is killed only once it had 60 s of CPU for it
    machine.load_per_cpu = 3 * OVERLOAD_PER_CPU
    clock.t += 100.0
    dog.observe(status(taken=10, pending=40))
    finding = dog.verdict("n", 0, 4.0, pid=3)
    assert not finding.restart_due() and "overloaded" in finding.text
    machine.cpu_s[3] = STALL_RESTART_S
    assert dog.verdict("n", 0, 4.0, pid=3).restart_due()


def test_progress_an_empty_queue_or_backpressure_is_not_a_stall():
    clock = Clock()
    dog = Watchdog(clock)
    for i in range(6):                               # takes messages: progress
        clock.t += 1.0
        dog.observe(status(taken=10 + i, pending=50))
    assert dog.verdict("n", 0, 4.0) is None
    for _ in range(6):                               # idle: nothing waits
        clock.t += 1.0
        dog.observe(status(taken=20, pending=0))
    assert dog.verdict("n", 0, 4.0) is None
    for _ in range(6):                               # held by a slow consumer
        clock.t += 1.0
        dog.observe(status(taken=20, pending=200, waiting_for="consumers of output 'imu'"))
    assert dog.verdict("n", 0, 4.0) is None
    clock.t += 10.0
    dog.observe(status(taken=20, final=True))        # has ended: never hung
    clock.t += 10.0
    assert dog.verdict("n", 0, 4.0) is None


def test_a_late_status_of_an_earlier_incarnation_is_ignored():
    clock = Clock()
    dog = Watchdog(clock)
    dog.observe(status(incarnation=1, taken=0))
    clock.t += 5.0
    dog.observe(status(incarnation=0, taken=99))
    assert "no status" in dog.verdict("n", 1, 4.0).text


# -- real runs ------------------------------------------------------------------------------

def test_a_stopped_node_is_reported_killed_and_restarted_and_the_loss_counted(pipeline_run):
    pipe = chain(duration_s=10.0, rate=200, batch=10, realtime=True, hops=1)
    run = pipeline_run(pipe)
    with run:
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 200, what="data at the sink")
        pid = run.nodes()["hop1"]["pid"]
        t_stop = time.monotonic()
        os.kill(pid, signal.SIGSTOP)
        try:
            wait_for(lambda: run.nodes()["hop1"]["incarnation"] == 1, timeout=60,
                     what="the watchdog's restart of the stopped hop1")
            detected_s = time.monotonic() - t_stop
        finally:
            try:
                os.kill(pid, signal.SIGCONT)   # harmless if it is gone; reaped by the runner
            except ProcessLookupError:
                pass
        code, out = run.wait()
    assert code == 0, out
    s = run.summary()
    events = s["nodes"]["hop1"]["watchdog"]
    assert len(events) == 1 and "no status for" in events[0]["reason"], events
    assert events[0]["action"].startswith("killed"), events
    assert s["nodes"]["hop1"]["restarts"] == 1
    # what the stopped incarnation held is not silently lost: the sink counts the gap
    sink = s["nodes"]["sink"]["counters"]
    assert sink["publisher_restarts"] >= 1 and sink["time_gaps"] >= 1, out
    assert sink["samples_in"] + sink["gap_samples"] >= 2000 - 10, sink
    assert "watchdog: no status for" in out
    # limit 4 s after the last status (1 s period) plus the restart's back-off (0.5 s) and
    # spawn; loose for a busy machine, the measured figure is in the assertion message
    assert detected_s < 30, detected_s


def test_a_stopped_node_under_restart_never_is_backpressure_and_loses_nothing(pipeline_run):
    pipe = chain(duration_s=6.0, rate=200, batch=10, realtime=True, hops=1)
    pipe["nodes"][1]["restart"] = "never"
    run = pipeline_run(pipe)
    with run:
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 200, what="data at the sink")
        pid = run.nodes()["hop1"]["pid"]
        os.kill(pid, signal.SIGSTOP)
        # longer than the watchdog's limit, than Zenoh's default 5 s before a blocked link is
        # closed and than its default 10 s lease (either closed the link to hop1 and lost what
        # was queued on it; after the lease synth also saw hop1's token go, ended, and hop1
        # waited for its end-of-stream for ever)
        time.sleep(12.0)
        os.kill(pid, signal.SIGCONT)
        code, out = run.wait()
    assert code == 0, out
    s = run.summary()
    events = s["nodes"]["hop1"]["watchdog"]
    assert len(events) == 1 and events[0]["action"] == "left running (restart: never)", events
    assert "watchdog: responding again" in out, out
    sink = s["nodes"]["sink"]["counters"]
    assert sink["samples_in"] == 1200 and sink["gaps"] == 0 and sink["time_gaps"] == 0, sink


STUCK = '''
import time


class Stuck:
    MANIFEST = {"name": "stuck", "summary": "passes batches on; it is busy 8 s at the 20th",
                "inputs": {"imu": {"schema": "ImuBatch"}}, "outputs": {"imu": {"schema": "ImuBatch"}}}

    def __init__(self, node):
        self.node = node
        self.n = 0

    def on_message(self, name, msg):
        self.n += 1
        if self.n == 20:
            time.sleep(8.0)
        self.node.forward("imu", msg)
'''


def plugin_run(pipeline_run, tmp_path, name, code, cls, **node):
    """A paced 5 s chain synth -> ``name`` (the plugin class ``cls`` of ``code``) -> sink."""
    (tmp_path / f"{name}_plugin.py").write_text(code)
    pipe = chain(duration_s=5.0, rate=200, batch=10, realtime=True, hops=0)
    pipe["nodes"].insert(1, {"id": name, "service": f"{name}_plugin:{cls}", **node,
                             "inputs": {"imu": "synth/imu"}})
    pipe["nodes"][-1]["inputs"] = {"imu": f"{name}/imu"}
    return pipeline_run(pipe, env={"PYTHONPATH": f"{tmp_path}{os.pathsep}"
                                                 f"{os.environ.get('PYTHONPATH', '')}"})


def test_a_node_busy_in_its_own_code_is_reported_and_left_to_finish(pipeline_run, tmp_path):
    run = plugin_run(pipeline_run, tmp_path, "stuck", STUCK, "Stuck")
    with run:
        code, out = run.wait()
    assert code == 0, out
    s = run.summary()
    events = s["nodes"]["stuck"]["watchdog"]
    assert len(events) == 1 and events[0]["kind"] == "stuck", (events, out)
    assert "none taken" in events[0]["reason"] and "left running" in events[0]["action"]
    # not restarted (that waits for STALL_RESTART_S): nothing lost
    assert s["nodes"]["stuck"]["restarts"] == 0
    sink = s["nodes"]["sink"]["counters"]
    assert sink["samples_in"] == 1000 and sink["gaps"] == 0 and sink["time_gaps"] == 0, sink


HANG = '''
import re


class Hang:
    MANIFEST = {"name": "hang", "summary": "passes batches on; its first run hangs for good in a "
                "C call that holds the GIL (so its status thread stops too) at the 20th",
                "inputs": {"imu": {"schema": "ImuBatch"}}, "outputs": {"imu": {"schema": "ImuBatch"}}}

    def __init__(self, node):
        self.node = node
        self.n = 0

    def on_message(self, name, msg):
        self.n += 1
        if self.n == 20 and self.node.config.incarnation == 0:
            re.match(r"(a+)+$", "a" * 60 + "b")    # catastrophic backtracking: 2**60 steps
        self.node.forward("imu", msg)
'''


def test_a_node_hung_holding_the_gil_is_reported_then_killed_once_confirmed(pipeline_run, tmp_path):
    run = plugin_run(pipeline_run, tmp_path, "hang", HANG, "Hang", watchdog_s=1)
    with run:
        # confirmed after 5 x 1 s of silence, or 5 s of CPU on an overloaded machine
        code, out = run.wait(timeout=400)
    assert code == 0, out
    s = run.summary()
    # the hung incarnation's two (reported, then killed); at watchdog_s 1 on a loaded machine
    # the restarted one may be reported silent for a second too (left running: restarts 1)
    events = [e for e in s["nodes"]["hang"]["watchdog"] if e["incarnation"] == 0]
    assert len(events) == 2 and all(e["kind"] == "silent" for e in events), (events, out)
    assert "hung, or starved of CPU" in events[0]["reason"], events
    assert events[0]["action"].startswith("left running; restarted if it stays so for"), events
    assert events[1]["action"].startswith("killed"), events
    assert events[1]["t_s"] - events[0]["t_s"] >= (SILENT_CONFIRM - 1) * 1.0 - 0.5, events
    # killed for the CPU it burnt, or for the time on a machine that was not overloaded
    cpu = float(events[1]["reason"].split("; ")[1].split(" CPU s")[0])
    assert cpu >= SILENT_CONFIRM * 1.0 or "overloaded" not in events[1]["reason"], events
    assert s["nodes"]["hang"]["restarts"] == 1
    # the sink saw the restart and the end of stream (the run drained: exit 0 above)
    assert s["nodes"]["sink"]["counters"]["publisher_restarts"] >= 1, s["nodes"]["sink"]


def test_a_run_past_its_timeout_stops_cleanly_and_fails(pipeline_run):
    pipe = chain(duration_s=0.0, rate=200, batch=10, realtime=True, hops=1)  # endless
    pipe["timeout_s"] = 12
    run = pipeline_run(pipe)
    with run:
        code, out = run.wait()
    assert code == 1, out
    s = run.summary()
    assert s["timed_out"] and "timeout" in s["failed"], s
    assert all(n["state"] == "finished" for n in s["nodes"].values()), s["nodes"]
    assert "timeout of 12 s is reached" in out and "FAILED: timeout" in out
    assert s["nodes"]["sink"]["counters"]["samples_in"] == \
        s["nodes"]["synth"]["counters"]["samples_out"] > 0

"""Processes that end with their parent (imuflow/runtime/lifeline.py), tested on real processes:
a parent is SIGKILLed and its child is watched from /proc."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from conftest import process_alive, wait_for

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux's")

CHILD = textwrap.dedent("""\
    import signal, time
    from imuflow.runtime.lifeline import end_after_orphaned, end_with_parent
    signal.signal(signal.SIGTERM, signal.SIG_IGN)   # a stop that never comes
    end_with_parent()
    end_after_orphaned(grace_s=2.0, poll_s=0.05)
    print("ready", flush=True)
    while True:
        time.sleep(0.1)
""")

PARENT = textwrap.dedent("""\
    import subprocess, sys, time
    child = subprocess.Popen([sys.executable, "-c", sys.argv[1]])
    print(child.pid, flush=True)
    time.sleep(3600)
""")


def test_an_orphan_that_ignores_sigterm_is_ended_after_the_grace_time():
    parent = subprocess.Popen([sys.executable, "-c", PARENT, CHILD], stdout=subprocess.PIPE,
                              text=True)
    try:
        child = int(parent.stdout.readline())
        assert parent.stdout.readline().strip() == "ready"
        parent.kill()
        parent.wait(30)
        t_dead = time.monotonic()
        # the parent-death SIGTERM is ignored: the child outlives its parent ...
        time.sleep(0.5)
        assert process_alive(child), "ended at once: the grace time was not given"
        # ... until the kernel's alarm ends it (grace 2 s after its watcher saw the parent go)
        wait_for(lambda: not process_alive(child), timeout=60, what="the orphan to be ended")
        assert time.monotonic() - t_dead >= 1.5
    finally:
        parent.kill()
        parent.wait(30)
        try:
            os.kill(child, signal.SIGKILL)
        except (ProcessLookupError, NameError):
            pass


def test_the_command_wrapper_says_what_it_cannot_run():
    r = subprocess.run([sys.executable, "-m", "imuflow.runtime.lifeline", "no-such-command-xyz"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 127
    assert "cannot run the command 'no-such-command-xyz'" in r.stderr


def test_the_command_wrapper_becomes_the_command():
    """The command replaces the wrapper (execve): the runner's pid is the command's."""
    p = subprocess.Popen([sys.executable, "-m", "imuflow.runtime.lifeline", sys.executable, "-c",
                          "import os; print(os.getpid())"], stdout=subprocess.PIPE, text=True)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0
    assert int(out) == p.pid

"""Processes that end with the one that started them: Linux's parent-death signal.

A node is a child of the runner's fork server, which is a child of the runner. If the runner is
killed (SIGKILL, an OOM kill) nothing of it runs to stop them, and they would keep their ports
and devices (issue 17: a live source kept its UDP port 70 s after its runner died). With
``prctl(PR_SET_PDEATHSIG, SIGTERM)`` the kernel sends SIGTERM to a process when its parent
exits: the fork server then stops, and each node stops as on Ctrl-C (it finishes its streams).
A command service (any language) is started through :func:`exec_ending_with_parent`, which sets
the signal and then replaces itself by the command (the setting survives ``execve``). See prctl(2). Elsewhere than Linux this does nothing.

The signal asks; it cannot make a process stop. A node whose stop waits on something the dead
runner was part of, or whose main thread is held in a blocking call (where no Python signal
handler runs), would still outlive its runner. :func:`end_after_orphaned` bounds that: once the
parent is gone, a kernel timer (``alarm(2)``, default action: terminate) ends the process after a
grace time, whatever its threads are doing.
"""

from __future__ import annotations

import ctypes
import math
import os
import signal
import sys
import threading
import time

__all__ = ["end_with_parent", "end_after_orphaned", "exec_ending_with_parent", "name_process",
           "ORPHAN_GRACE_S"]

ORPHAN_GRACE_S = 20.0   # how long a process may take to stop after its parent is gone, s

_PR_SET_PDEATHSIG = 1
_PR_SET_NAME = 15
_NAME_MAX = 15          # bytes of a thread name, the terminating NUL not counted (prctl(2))


def end_with_parent(sig: int = signal.SIGTERM) -> bool:
    """Have the kernel send ``sig`` to this process when its parent exits; True if it will.

    If the parent is already gone (it died between the fork and this call: the process was
    adopted), the signal is sent at once.
    """
    if not sys.platform.startswith("linux"):
        return False
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if os.getppid() != parent or parent == 1:
        os.kill(os.getpid(), sig)
    return True


def name_process(name: str) -> bool:
    """Name this process ``name`` in ``top``, ``ps`` and ``/proc/PID/comm`` (its main thread's
    name, at most 15 bytes: longer names are cut); True if it was named.

    Every node is a ``python`` process with the fork server's command line; named after its
    node, ``top`` shows which stage takes the CPU. The command line is left as it is.
    """
    if not sys.platform.startswith("linux"):
        return False
    raw = name.encode("utf-8", "replace")[:_NAME_MAX]
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_NAME, ctypes.c_char_p(raw), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def end_after_orphaned(grace_s: float = ORPHAN_GRACE_S, poll_s: float = 0.25) -> threading.Thread:
    """Watch this process's parent; once it is gone, end this process ``grace_s`` later.

    A daemon thread compares ``getppid()`` with the parent at the call every ``poll_s``; when it
    changes (the process was adopted), it writes one line to stderr and arms ``alarm(2)`` with
    SIGALRM at its default action, so the kernel terminates the process at the deadline even if
    no Python code runs then. A process that stops within the grace time never sees the alarm.
    Call from the main thread (it resets SIGALRM's handler); returns the thread.
    """
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        signal.alarm(max(1, math.ceil(grace_s)))
        try:
            os.write(2, f"parent process {parent} is gone: this process ends within "
                        f"{grace_s:g} s\n".encode())
        except OSError:
            pass

    thread = threading.Thread(target=watch, name="lifeline", daemon=True)
    thread.start()
    return thread


def exec_ending_with_parent(argv: list[str]) -> None:
    """Become the command ``argv`` (searched on PATH), ended by SIGTERM when the parent exits.

    ``python -m imuflow.runtime.lifeline CMD ARG...``: how the runner starts command services,
    which have no imuflow code to set the signal themselves. Exits 127 with a message on stderr
    if the command cannot be run.
    """
    if not argv:
        sys.exit("usage: python -m imuflow.runtime.lifeline COMMAND [ARG...]")
    end_with_parent()
    try:
        os.execvp(argv[0], argv)
    except OSError as e:
        print(f"cannot run the command {argv[0]!r}: {e.strerror or e}", file=sys.stderr)
        sys.exit(127)


if __name__ == "__main__":
    exec_ending_with_parent(sys.argv[1:])

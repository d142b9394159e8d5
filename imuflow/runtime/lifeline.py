"""Processes that end with the one that started them: Linux's parent-death signal.

A node is a child of the runner's fork server, which is a child of the runner. If the runner is
killed (SIGKILL, an OOM kill) nothing of it runs to stop them, and they would keep their ports
and devices (issue 17: a live source kept its UDP port 70 s after its runner died). With
``prctl(PR_SET_PDEATHSIG, SIGTERM)`` the kernel sends SIGTERM to a process when its parent
exits: the fork server then stops, and each node stops as on Ctrl-C (it finishes its streams).
See prctl(2). Elsewhere than Linux this does nothing.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

__all__ = ["end_with_parent"]

_PR_SET_PDEATHSIG = 1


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

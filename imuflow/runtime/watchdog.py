"""The runner's watchdog: a node that stops answering, or stops taking its inputs.

Every node publishes its status each second (:data:`imuflow.runtime.node.STATUS_PERIOD_S`)
with the counters ``messages_in`` and ``inputs_pending`` (messages in its input queue) and,
while the runtime itself holds the node's main thread, ``info["waiting_for"]``. A running node
is

- **silent** when no status of its current incarnation has arrived for ``limit_s``: the
  process is stopped (SIGSTOP, a debugger) or hung so hard that its status thread cannot run;
- **stuck** when messages wait in its input queue, it has taken none for ``limit_s``, and it
  is not the runtime that holds it: it is inside its service's own code.

A node held up by a neighbour (waiting for a subscriber, or in a put that a slow consumer
blocks) is neither: that is backpressure, and the node downstream that causes it is the one
reported. A silent node is reported at most ``limit_s`` after its last status; a stuck one at
most ``limit_s`` plus one status period after it took its last message.

A silent node is restarted (by its policy) as soon as it is reported. A stuck one only after
:data:`STALL_RESTART_S`: a stage may rightly spend many seconds on one batch (numba compiling
the filter's kernels on a fresh install, a long Allan computation), and killing it would lose
more than waiting.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

WATCHDOG_S = 4.0
"""Default limit of a node's silence or stall, s (``watchdog_s`` in a pipeline file; 0: off)."""
STALL_RESTART_S = 60.0
"""A stuck node (statuses flowing, input waiting, none taken) is restarted after this long, s."""


@dataclass(frozen=True)
class Finding:
    """What the watchdog sees in one node: ``kind`` "silent" or "stuck", for ``seconds``."""

    kind: str
    seconds: float
    text: str

    def restart_due(self) -> bool:
        """Whether the node should now be restarted (by its policy)."""
        return self.kind == "silent" or self.seconds >= STALL_RESTART_S


@dataclass
class _Seen:
    """What the last status of one node said, and when things last moved (monotonic s)."""

    incarnation: int
    status_at: float
    messages_in: int
    pending: int
    progress_at: float
    waiting_for: str
    final: bool


class Watchdog:
    """Verdicts on the nodes from their published statuses (see the module docstring).

    Parameters
    ----------
    clock : the monotonic clock, s (a parameter for the tests)
    """

    def __init__(self, clock=time.monotonic):
        self.clock = clock
        self._seen: dict[str, _Seen] = {}
        self._lock = threading.Lock()

    def observe(self, status) -> None:
        """Take one ``NodeStatus`` (called from the Zenoh thread)."""
        now = self.clock()
        node, inc = status.node, status.header.incarnation
        taken = int(status.counters.get("messages_in", 0))
        pending = int(status.counters.get("inputs_pending", 0))
        with self._lock:
            prev = self._seen.get(node)
            if prev is not None and prev.incarnation > inc:
                return      # a late status of an earlier incarnation
            moved = prev is None or prev.incarnation != inc or taken != prev.messages_in or \
                pending == 0
            self._seen[node] = _Seen(inc, now, taken, pending,
                                     now if moved else prev.progress_at,
                                     status.info.get("waiting_for", ""), status.final)

    def verdict(self, node: str, incarnation: int, limit_s: float) -> Finding | None:
        """Why ``node`` (in ``incarnation``) looks hung, or None. A node is judged only after
        its first status of that incarnation, and not after its final one."""
        if limit_s <= 0:
            return None
        now = self.clock()
        with self._lock:
            s = self._seen.get(node)
        if s is None or s.incarnation != incarnation or s.final:
            return None
        silent = now - s.status_at
        if silent > limit_s:
            return Finding("silent", silent,
                           f"no status for {silent:.1f} s (the process is stopped or hung)")
        stalled = now - s.progress_at
        if stalled > limit_s and not s.waiting_for:
            return Finding("stuck", stalled,
                           f"{s.pending} input message(s) waiting and none taken for "
                           f"{stalled:.1f} s (busy or stuck in its service's code)")
        return None

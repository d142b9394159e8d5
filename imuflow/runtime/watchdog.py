"""The runner's watchdog: a node that stops answering, or stops taking its inputs.

Every node publishes its status each second (:data:`imuflow.runtime.node.STATUS_PERIOD_S`)
with the counters ``messages_in`` and ``inputs_pending`` (messages in its input queue) and,
while the runtime itself holds the node's main thread, ``info["waiting_for"]``. A running node
is

- **silent** when no status of its current incarnation has arrived for ``limit_s``: the
  process is stopped (SIGSTOP, a debugger), hung so hard that its status thread cannot run
  (a C call holding the GIL), or merely starved of CPU on an overloaded machine;
- **stuck** when messages wait in its input queue, it has taken none for ``limit_s``, and it
  is not the runtime that holds it: it is inside its service's own code.

A node held up by a neighbour (waiting for a subscriber, or in a put that a slow consumer
blocks) is neither: that is backpressure, and the node downstream that causes it is the one
reported. A silent node is reported at most ``limit_s`` after its last status; a stuck one at
most ``limit_s`` plus one status period after it took its last message.

Reporting and killing are separate, because killing a node loses what it holds (its input
queue, its filters' state) while a node that is only slow would have caught up. The report
comes at ``limit_s`` (``watchdog_s``, 4 s by default, within the 5 s issue 17 asks); the kill,
which lets the node's restart policy restart it, only once the finding is confirmed:

- a **stopped** process (state ``T`` in ``/proc/PID/stat``: it will not resume by itself) is
  killed as soon as it is reported;
- any other **silent** node after :data:`SILENT_CONFIRM` x ``limit_s`` (20 s by default) of
  silence: a status thread that gets no CPU for 4 s is not a hung node, one that gets none
  for 20 s on a machine with CPU to spare is;
- a **stuck** node after :data:`STALL_RESTART_S`: a stage may rightly spend many seconds on
  one batch (numba compiling the filter's kernels on a fresh install, a long Allan fit);
- while the machine is **overloaded** (1-minute load average at least
  :data:`OVERLOAD_PER_CPU` runnable tasks per CPU: every process waits for a core, so silence
  and slowness say little), no running process is killed before :data:`OVERLOAD_RESTART_S`.

So a node stopped by SIGSTOP is restarted within seconds on any machine, one looping forever
(in Python: stuck; in C holding the GIL: silent) within a minute, or two minutes on an
overloaded machine, and an overloaded machine's slow nodes are reported but left to finish.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

WATCHDOG_S = 4.0
"""Default limit of a node's silence or stall, s (``watchdog_s`` in a pipeline file; 0: off)."""
SILENT_CONFIRM = 5.0
"""A silent node that is not stopped is killed after this many times its limit of silence."""
STALL_RESTART_S = 60.0
"""A stuck node (statuses flowing, input waiting, none taken) is restarted after this long, s."""
OVERLOAD_PER_CPU = 2.0
"""Load average per CPU at and above which the machine counts as overloaded."""
OVERLOAD_RESTART_S = 120.0
"""On an overloaded machine no running (not stopped) node is killed before this long, s."""


def process_state(pid: int | None) -> str:
    """The state letter of process ``pid`` from ``/proc/PID/stat`` (``R`` running, ``S``
    sleeping, ``T`` stopped, ``t`` stopped by a tracer, ...), or "" when it cannot be read
    (no such process, no /proc)."""
    if not pid:
        return ""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return ""
    # the command name, in parentheses, may itself hold spaces and parentheses
    rest = stat[stat.rfind(b")") + 2:]
    return rest[:1].decode("ascii", "replace")


def load_per_cpu() -> float:
    """The 1-minute load average over the CPUs this process may run on (0 where unknown)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    try:
        return os.getloadavg()[0] / max(1, cpus)
    except OSError:
        return 0.0


@dataclass(frozen=True)
class Finding:
    """What the watchdog sees in one node: ``kind`` "silent" or "stuck", for ``seconds``;
    ``restart_after_s``: how long it must last before the node is killed (module docstring)."""

    kind: str
    seconds: float
    text: str
    restart_after_s: float = 0.0

    def restart_due(self) -> bool:
        """Whether the node should now be restarted (by its policy)."""
        return self.seconds >= self.restart_after_s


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
    clock : the monotonic clock, s
    state : pid -> the process's state letter (:func:`process_state`)
    load : () -> the load average per CPU (:func:`load_per_cpu`)

    (the three are parameters for the tests)
    """

    def __init__(self, clock=time.monotonic, state=process_state, load=load_per_cpu):
        self.clock = clock
        self.state = state
        self.load = load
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

    def verdict(self, node: str, incarnation: int, limit_s: float,
                pid: int | None = None) -> Finding | None:
        """Why ``node`` (in ``incarnation``, process ``pid``) looks hung, or None. A node is
        judged only after its first status of that incarnation, and not after its final one."""
        if limit_s <= 0:
            return None
        now = self.clock()
        with self._lock:
            s = self._seen.get(node)
        if s is None or s.incarnation != incarnation or s.final:
            return None
        silent = now - s.status_at
        if silent > limit_s:
            state = self.state(pid)
            if state in ("T", "t"):
                return Finding("silent", silent, f"no status for {silent:.1f} s (the process "
                               "is stopped)", limit_s)
            after, why = self._confirm(SILENT_CONFIRM * limit_s)
            return Finding("silent", silent, f"no status for {silent:.1f} s (the process is "
                           f"hung, or starved of CPU{why})", after)
        stalled = now - s.progress_at
        if stalled > limit_s and not s.waiting_for:
            after, why = self._confirm(STALL_RESTART_S)
            return Finding("stuck", stalled,
                           f"{s.pending} input message(s) waiting and none taken for "
                           f"{stalled:.1f} s (busy or stuck in its service's code{why})", after)
        return None

    def _confirm(self, after_s: float) -> tuple[float, str]:
        """How long a finding on a running process must last before a kill, and what the
        machine's load adds to the report."""
        load = self.load()
        if load >= OVERLOAD_PER_CPU:
            return max(after_s, OVERLOAD_RESTART_S), f"; the machine is overloaded: load {load:.1f} per CPU"
        return after_s, ""

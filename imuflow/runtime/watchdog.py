"""The runner's watchdog: a node that stops answering, or stops taking its inputs.

Every node publishes its status each second (:data:`imuflow.runtime.node.STATUS_PERIOD_S`)
with the counters ``messages_in`` and ``inputs_pending`` (messages in its input queue) and,
while the runtime itself holds the node's main thread, ``info["waiting_for"]``. A running node
is

- **silent** when no status of its current incarnation has arrived for ``limit_s``: the
  process is stopped (SIGSTOP, a debugger), hung so hard that its status thread cannot run
  (a C call holding the GIL, a deadlock), or merely starved of CPU on an overloaded machine;
- **stuck** when messages wait in its input queue, it has taken none for ``limit_s``, and it
  is not the runtime that holds it: it is inside its service's own code.

A node held up by a neighbour (waiting for a subscriber, or in a put that a slow consumer
blocks) is neither: that is backpressure, and the node downstream that causes it is the one
reported. A silent node is reported at most ``limit_s`` after its last status; a stuck one at
most ``limit_s`` plus one status period after it took its last message.

Reporting and killing are separate, because killing a node loses what it holds (its input
queue, its filters' state) while a node that is only slow would have caught up. The report
comes at ``limit_s`` (``watchdog_s``, 4 s by default, within the 5 s issue 17 asks); the kill,
which lets the node's restart policy restart it, only once the finding is confirmed, over a
confirmation time C (:data:`SILENT_CONFIRM` x ``limit_s``, 20 s, for a silent node;
:data:`STALL_RESTART_S`, 60 s, for a stuck one: a stage may rightly spend seconds on one batch,
numba compiling the filter's kernels on a fresh install, a long Allan fit):

- a **stopped** process (state ``T`` in ``/proc/PID/stat``: it will not resume by itself) is
  killed as soon as it is reported;
- any other is killed once, since it was reported, it has used C seconds of **CPU** (user +
  system, ``/proc/PID/stat``) without a sign of life: it had the CPU to make progress and
  made none (a loop, in Python or in C);
- or once C seconds of **wall time** have passed while the machine is not **overloaded**
  (1-minute load average under :data:`OVERLOAD_PER_CPU` runnable tasks per CPU): a deadlocked
  process uses no CPU, and with CPU to spare its silence is not starvation.

So a node stopped by SIGSTOP is restarted within seconds on any machine, one looping forever
once it has burnt C CPU-seconds, and on an overloaded machine (every process waits for a core,
so silence and slowness say little) a starved node is reported but left to catch up.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

WATCHDOG_S = 4.0
"""Default limit of a node's silence or stall, s (``watchdog_s`` in a pipeline file; 0: off)."""
SILENT_CONFIRM = 5.0
"""A silent node that is not stopped is confirmed hung after this many times its limit."""
STALL_RESTART_S = 60.0
"""A stuck node (statuses flowing, input waiting, none taken) is confirmed after this long, s."""
OVERLOAD_PER_CPU = 2.0
"""Load average per CPU at and above which the machine counts as overloaded."""

_TICK_S = 1.0 / os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 0.01


def _stat_fields(pid: int | None) -> list[bytes] | None:
    """The fields of ``/proc/PID/stat`` after the command name, or None."""
    if not pid:
        return None
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return None
    # the command name, in parentheses, may itself hold spaces and parentheses
    return stat[stat.rfind(b")") + 2:].split()


def process_state(pid: int | None) -> str:
    """The state letter of process ``pid`` from ``/proc/PID/stat`` (``R`` running, ``S``
    sleeping, ``T`` stopped, ``t`` stopped by a tracer, ...), or "" when it cannot be read
    (no such process, no /proc)."""
    f = _stat_fields(pid)
    return f[0].decode("ascii", "replace") if f else ""


def process_cpu_s(pid: int | None) -> float | None:
    """CPU seconds (user + system, all threads) process ``pid`` has used, or None."""
    f = _stat_fields(pid)
    if not f or len(f) < 13:
        return None
    return (int(f[11]) + int(f[12])) * _TICK_S     # utime, stime: fields 14 and 15 of stat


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
    ``due``: confirmed, the node should now be killed (and restarted by its policy);
    ``confirm_s``: the confirmation time of this kind (module docstring)."""

    kind: str
    seconds: float
    text: str
    due: bool = True
    confirm_s: float = 0.0

    def restart_due(self) -> bool:
        """Whether the node should now be restarted (by its policy)."""
        return self.due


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
    cpu : pid -> the process's CPU seconds (:func:`process_cpu_s`)
    load : () -> the load average per CPU (:func:`load_per_cpu`)

    (the four are parameters for the tests)
    """

    def __init__(self, clock=time.monotonic, state=process_state, cpu=process_cpu_s,
                 load=load_per_cpu):
        self.clock = clock
        self.state = state
        self.cpu = cpu
        self.load = load
        self._seen: dict[str, _Seen] = {}
        self._episode: dict[str, tuple] = {}   # node -> (incarnation, kind, CPU s at report)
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
        judged only after its first status of that incarnation, and not after its final one.
        Called for a node at each round of the runner: the CPU a node uses is counted from the
        first round that reports it."""
        finding = self._judge(node, incarnation, limit_s, pid)
        if finding is None:
            self._episode.pop(node, None)
        return finding

    def _judge(self, node, incarnation, limit_s, pid):
        if limit_s <= 0:
            return None
        now = self.clock()
        with self._lock:
            s = self._seen.get(node)
        if s is None or s.incarnation != incarnation or s.final:
            return None
        silent = now - s.status_at
        if silent > limit_s:
            if self.state(pid) in ("T", "t"):
                return Finding("silent", silent, f"no status for {silent:.1f} s (the process "
                               "is stopped)", True, limit_s)
            return self._confirmed(node, incarnation, pid, "silent", silent,
                                   SILENT_CONFIRM * limit_s,
                                   f"no status for {silent:.1f} s (the process is hung, or "
                                   "starved of CPU")
        stalled = now - s.progress_at
        if stalled > limit_s and not s.waiting_for:
            return self._confirmed(node, incarnation, pid, "stuck", stalled, STALL_RESTART_S,
                                   f"{s.pending} input message(s) waiting and none taken for "
                                   f"{stalled:.1f} s (busy or stuck in its service's code")
        return None

    def _confirmed(self, node, incarnation, pid, kind, seconds, confirm_s, text) -> Finding:
        """The finding on a running process, due once it has used ``confirm_s`` of CPU since
        it was reported, or lasted ``confirm_s`` on a machine that is not overloaded."""
        cpu = self.cpu(pid)
        ep = self._episode.get(node)
        first = ep is None or ep[:2] != (incarnation, kind)
        if first:
            ep = self._episode[node] = (incarnation, kind, cpu)
        used = cpu - ep[2] if cpu is not None and ep[2] is not None else 0.0
        load = self.load()
        overloaded = load >= OVERLOAD_PER_CPU
        due = used >= confirm_s or (seconds >= confirm_s and not overloaded)
        if not first:     # at the first report the count starts: "0.0 CPU s" would say nothing
            text += f"; {used:.1f} CPU s since reported"
        if overloaded:
            text += f"; the machine is overloaded: load {load:.1f} per CPU"
        return Finding(kind, seconds, text + ")", due, confirm_s)

"""Where a command's CPU goes, by kind of process: the test suite's, or a pipeline run's.

    .venv/bin/python benchmarks/bench_suite_cpu.py                      # make test
    .venv/bin/python benchmarks/bench_suite_cpu.py --burners 2          # on a busy machine
    .venv/bin/python benchmarks/bench_suite_cpu.py -- .venv/bin/imuflow run pipeline.yaml

The command runs with this process as its child subreaper (prctl PR_SET_CHILD_SUBREAPER), so
every process below it stays in its tree even when its parent ends first (a runner's fork
server and the nodes it forked are not waited for by anyone `time` reports on: `time make
test` missed about a third of the suite's CPU). /proc is read every ``--interval`` s; each
process's CPU (user + system) is its last reading, so a process that lives shorter than one
interval is missed. ``--burners N`` starts N CPU-bound processes beside the command (a busy
2-core machine: issue 17's `make test` under 15 minutes) and reports the CPU they got.

Kinds: the pytest workers (in-process tests), runners (`imuflow run`), other `imuflow`
verbs, fork servers (`imuflow-fork`), the nodes (named after themselves: `lpf`, `ins`, ...),
the headless Rerun viewer and the rerun CLI, pip (the venv's set-up), other.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import json
import os
import subprocess
import sys
import time

PR_SET_CHILD_SUBREAPER = 36
TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


def read_procs() -> dict[int, tuple]:
    """``{pid: (ppid, comm, cpu_s, start_ticks)}`` of every process now."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                st = f.read()
        except OSError:
            continue
        comm = st[st.index("(") + 1:st.rindex(")")]
        fields = st.rsplit(")", 1)[1].split()
        out[int(d)] = (int(fields[1]), comm, (int(fields[11]) + int(fields[12])) * TICK_S,
                       fields[19])
    return out


def cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return ""


def kind_of(comm: str, cmd: str, parent_comm: str) -> str:
    words = cmd.split()
    if "exec(eval(sys.stdin" in cmd or "execnet" in cmd:
        return "pytest worker (in-process tests)"
    forkserver_cmd = "multiprocessing.forkserver" in cmd
    if comm == "imuflow-fork" or (forkserver_cmd and parent_comm != "imuflow-fork"):
        return "fork server"
    if parent_comm == "imuflow-fork":
        return "node " + comm
    if "pip" in words[:3] or " -m pip " in cmd:
        return "pip"
    if comm == "rerun" or "rerun_cli" in cmd:
        return "rerun viewer" if "--headless" in cmd else "rerun CLI (rrd merge, verify)"
    if "multiprocessing.resource_tracker" in cmd:
        return "multiprocessing resource tracker"
    for i, w in enumerate(words):
        if w == "imuflow" or w.endswith("/imuflow"):
            verb = words[i + 1] if i + 1 < len(words) else "?"
            return "runner (imuflow run)" if verb == "run" else f"imuflow {verb}"
    if "pytest" in words[:4] or "-m pytest" in cmd:
        return "pytest (controller)"
    return "other: " + comm


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--burners", type=int, default=0, help="CPU-bound processes beside it")
    ap.add_argument("--interval", type=float, default=0.2, help="/proc sampling period, s")
    ap.add_argument("--json", help="write every process (kind, comm, CPU s) here")
    ap.add_argument("command", nargs="*", default=["make", "test"],
                    help="the command (after --; default: make test)")
    args = ap.parse_args(argv)
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
        print("cannot become the child subreaper: orphans will be missed", file=sys.stderr)
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
               for _ in range(args.burners)]
    me = os.getpid()
    seen: dict[tuple, list] = {}
    t0 = time.monotonic()
    proc = subprocess.Popen(args.command)
    mine = {proc.pid} | {b.pid for b in burners}
    try:
        while True:
            procs = read_procs()
            kids = collections.defaultdict(list)
            for pid, (ppid, *_rest) in procs.items():
                kids[ppid].append(pid)
            orphans = [p for p in kids[me] if p not in mine]   # adopted: we are the subreaper
            todo = [proc.pid] + orphans
            while todo:
                pid = todo.pop()
                if pid not in procs:
                    continue
                ppid, comm, cpu, start = procs[pid]
                key = (pid, start)
                if key not in seen:
                    parent = procs.get(ppid, (0, "", 0, ""))[1]
                    seen[key] = [kind_of(comm, cmdline(pid), parent), comm, cpu]
                else:
                    seen[key][1:] = [comm, cpu]
                    if not seen[key][0].startswith("node ") and ppid in procs and \
                            procs[ppid][1] == "imuflow-fork":
                        seen[key][0] = "node " + comm    # renamed itself after the fork
                todo += kids.get(pid, [])
            for pid in orphans:             # read above; an ended orphan is ours to reap
                try:
                    os.waitpid(pid, os.WNOHANG)
                except ChildProcessError:
                    pass
            if proc.poll() is not None and not orphans:
                break
            time.sleep(args.interval)
    finally:
        code = proc.wait()
        burner_cpu = []
        for b in burners:
            st = read_procs().get(b.pid)
            burner_cpu.append(st[2] if st else float("nan"))
            b.kill()
            b.wait()
    wall = time.monotonic() - t0
    by_kind: dict[str, list] = collections.defaultdict(lambda: [0, 0.0])
    for kind, comm, cpu in seen.values():
        group = "nodes" if kind.startswith("node ") else kind
        by_kind[group][0] += 1
        by_kind[group][1] += cpu
    total = sum(v[1] for v in by_kind.values())
    print(f"\n{' '.join(args.command)}: exit {code}, {wall:.0f} s wall, "
          f"{total:.0f} CPU s in {len(seen)} processes ({total / wall:.2f} cores)")
    for kind, (n, cpu) in sorted(by_kind.items(), key=lambda kv: -kv[1][1]):
        print(f"  {cpu:8.1f} s  {n:5d}  {kind}")
    nodes = collections.defaultdict(float)
    for kind, comm, cpu in seen.values():
        if kind.startswith("node "):
            nodes[comm] += cpu
    if nodes:
        print("  nodes by name: " + ", ".join(f"{k} {v:.0f}" for k, v in
                                               sorted(nodes.items(), key=lambda kv: -kv[1])[:12]))
    for i, c in enumerate(burner_cpu):
        print(f"  burner {i}: {c:.0f} CPU s ({c / wall:.0%} of a core)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump([{"pid": p, "kind": k, "comm": c, "cpu_s": u}
                       for (p, _), (k, c, u) in seen.items()], f)
    return code


if __name__ == "__main__":
    sys.exit(main())

"""``imuflow list``: the vehicles on the Zenoh network, their nodes, links and streams.

Built on what every node already offers: its liveliness token (who is there) and its status
queryable (service, state, counters, host, inputs that come from another host), asked twice
``--interval`` apart for the rates.
"""

from __future__ import annotations

import time

from imuflow.cli import UserError

HELP = """\
Joins the Zenoh network of running pipelines (the router of the newest run folder, or
--connect) and lists what is there: each pipeline's nodes, and for a fleet (a pipeline with
fleet:, docs/DEPLOY.md) each vehicle with

  - its nodes, grouped by the host they run on (the vehicle's own computer, the ground);
  - its links: every stream that crosses from one host to another (vehicle -> ground), with
    messages, samples and bytes per second as the receiving node counts them, and what was
    lost on the way (messages missing from the sequence numbers; missed before the ground
    joined).

Rates are the change of each node's counters over --interval seconds (0: counts only).
A node is listed while its liveliness token is there: a vehicle that is gone (powered off,
out of radio range) is not listed. Run it on the ground station to see the fleet.

Each node line starts with PIPELINE/NODE (a fleet's nodes are VEHICLE.NODE).
"""


def register(sub):
    import argparse

    p = sub.add_parser("list", help="show the vehicles of a fleet, their links and streams "
                                    "(and every running node)",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", default=None, metavar="ENDPOINT",
                   help="Zenoh endpoint of a runner's router, e.g. tcp/127.0.0.1:7447 "
                        "(default: read from the newest run folder, recordings/runs/*/router.json)")
    p.add_argument("--pipeline", default="*", help="pipeline (fleet) name (default: all)")
    p.add_argument("--timeout", type=float, default=3.0,
                   help="seconds to wait for answers (default 3)")
    p.add_argument("--interval", type=float, default=1.0, metavar="S",
                   help="seconds between the two status queries the rates come from "
                        "(default 1; 0: counts only)")
    p.set_defaults(func=main)


def _statuses(session, live, timeout: float) -> dict:
    """(pipeline, node) -> NodeStatus of the nodes that answered (queries sent at once)."""
    from imuflow.runtime import transport
    from imuflow.v1 import status_pb2

    pending = [(pn, session.get(transport.control_key(*pn, "status"), timeout=timeout))
               for pn in live]
    out = {}
    for pn, replies in pending:
        for reply in replies:
            if reply.ok:
                try:
                    out[pn] = status_pb2.NodeStatus.FromString(reply.ok.payload.to_bytes())
                except Exception:
                    pass
    return out


def _rate(a, b, key: str) -> float | None:
    """Counter ``key`` per second of sensor-free wall time between two statuses of a node."""
    if a is None or b is None or a.header.incarnation != b.header.incarnation:
        return None
    dt = (b.uptime_ns - a.uptime_ns) / 1e9
    if dt <= 0:
        return None
    return (b.counters.get(key, 0) - a.counters.get(key, 0)) / dt


def _bytes(v: float) -> str:
    for unit, k in (("MB/s", 1e6), ("kB/s", 1e3)):
        if v >= k:
            return f"{v / k:.1f} {unit}"
    return f"{v:.0f} B/s"


def _flow(first, last, prefix: str) -> str:
    """'10.0 msg/s, 2000 samples/s, 13.1 kB/s' for the node's ``prefix`` (in/out) counters."""
    c = last.counters
    rates = [_rate(first, last, f"{k}_{prefix}") for k in ("messages", "samples", "bytes")]
    if rates[0] is None:
        return (f"{c.get(f'messages_{prefix}', 0)} msgs, {c.get(f'samples_{prefix}', 0)} "
                f"samples, {c.get(f'bytes_{prefix}', 0)} bytes")
    return f"{rates[0]:.1f} msg/s, {rates[1]:.0f} samples/s, {_bytes(rates[2])}"


def report(live: list, first: dict, last: dict) -> list[str]:
    """The lines ``imuflow list`` prints, from the live (pipeline, node) pairs and two rounds
    of their statuses (``first`` may be empty: counts only)."""
    from imuflow.runtime.fleet import template_of, vehicle_of

    lines = []
    pipelines = sorted({p for p, _ in live})
    for pipe in pipelines:
        nodes = [n for p, n in live if p == pipe]
        vehicles = sorted({vehicle_of(n) for n in nodes if vehicle_of(n)})
        shared = [n for n in nodes if not vehicle_of(n)]

        def node_line(n, indent="  "):
            st = last.get((pipe, n))
            if st is None:
                return f"{indent}{pipe}/{n}  (no status answer)"
            text = f"{indent}{pipe}/{n}  {st.service}  {st.state}"
            if st.counters.get("messages_out", 0) or (pipe, n) in first and \
                    _rate(first.get((pipe, n)), st, "messages_out"):
                text += f"  out {_flow(first.get((pipe, n)), st, 'out')}"
            return text

        if not vehicles:
            lines.append(f"pipeline {pipe}: {len(nodes)} node(s)")
            lines += [node_line(n) for n in nodes]
            continue
        lines.append(f"fleet {pipe}: {len(vehicles)} vehicle(s): {', '.join(vehicles)}")
        for v in vehicles:
            mine = [n for n in nodes if vehicle_of(n) == v]
            lines.append(f"  vehicle {v}: {len(mine)} node(s)")
            by_host: dict[str, list] = {}
            for n in mine:
                st = last.get((pipe, n))
                by_host.setdefault(st.info.get("host", "") if st else "", []).append(n)
            for host in sorted(by_host, key=lambda h: (h != v, h)):
                lines.append(f"    on {'host ' + host if host else 'this machine'}:")
                lines += [node_line(n, "      ") for n in by_host[host]]
            links = []
            for n in mine:
                st = last.get((pipe, n))
                if st is None or not st.info.get("link_inputs"):
                    continue
                c = st.counters
                for edge in st.info["link_inputs"].split(", "):
                    inp, _, src = edge.partition("<-")
                    src_st = last.get((pipe, src.split("/")[0]))
                    src_host = src_st.info.get("host", "?") if src_st else "?"
                    links.append(
                        f"    link {src_host} -> {st.info.get('host', '?')}: {src} -> "
                        f"{template_of(n)}.{inp}: {_flow(first.get((pipe, n)), st, 'in')}; "
                        f"lost {c.get('gap_messages', 0)} msg(s) in {c.get('gaps', 0)} gap(s), "
                        f"{c.get('missed_before_join', 0)} before joining")
            lines += links or ["    links: none (every node of the vehicle on one host)"]
        if shared:
            lines.append(f"  not per vehicle: {len(shared)} node(s)")
            lines += [node_line(n, "    ") for n in shared]
    return lines


def main(args):
    from imuflow.cli.status import join, live_nodes

    if not (args.interval >= 0 and args.interval < 3600):
        raise UserError(f"--interval takes seconds >= 0, got {args.interval:g}")
    session = join(args)
    try:
        live = live_nodes(session, args.pipeline, args.timeout)
        if not live:
            raise UserError("no pipeline running: no live node answered"
                            + (f" in pipeline {args.pipeline!r}" if args.pipeline != "*" else ""))
        # the statuses every node publishes each second too: an answer lost to a busy link
        # or machine is filled in from them
        from imuflow.runtime import transport
        from imuflow.v1 import status_pb2

        published: dict = {}

        def on_status(sample):
            try:
                st = status_pb2.NodeStatus.FromString(sample.payload.to_bytes())
                published[(st.pipeline, st.node)] = st
            except Exception:
                pass

        sub = session.declare_subscriber(transport.status_key(args.pipeline, "*"), on_status)
        first = {}
        if args.interval > 0:
            first = _statuses(session, live, args.timeout)
            time.sleep(args.interval)
        last = _statuses(session, live, args.timeout)
        missing = [pn for pn in live if pn not in last]
        deadline = time.monotonic() + (1.5 if missing else 0)    # a status period and more
        while missing and time.monotonic() < deadline:
            time.sleep(0.05)
            missing = [pn for pn in missing if pn not in published]
        last = {**{pn: published[pn] for pn in live if pn in published}, **last}
        sub.undeclare()
        for line in report(live, first, last):
            print(line)
    finally:
        session.close()
    return 0

"""``imuflow status``: the running nodes, from liveliness and their status (``imuflow list``,
the vehicles of a fleet and their links: ``cli/fleet.py``)."""

from imuflow.cli import UserError


def register(sub):
    for verb in ("status",):
        p = sub.add_parser(verb, help="show running nodes (liveliness) with their counters",
                           description="Joins the Zenoh network of a running pipeline and asks "
                                       "every live node for its status.")
        p.add_argument("--connect", default=None, metavar="ENDPOINT",
                       help="Zenoh endpoint of the runner's router, e.g. tcp/127.0.0.1:7447 "
                            "(default: read from the newest run folder)")
        p.add_argument("--pipeline", default="*", help="pipeline name (default: all)")
        p.add_argument("--timeout", type=float, default=3.0, help="seconds to wait for answers")
        p.set_defaults(func=main, brief=False)


def newest_endpoint() -> tuple[str | None, str]:
    """The router endpoint of the newest run folder under recordings/runs, and where it was
    read (for messages)."""
    import json
    from pathlib import Path

    runs = sorted(Path("recordings/runs").glob("*/router.json"), key=lambda p: p.stat().st_mtime)
    if runs:
        return json.loads(runs[-1].read_text())["endpoint"], str(runs[-1])
    return None, "recordings/runs/*/router.json"


def join(args):
    """A Zenoh client session on a running pipeline's router (``--connect`` or the newest run
    folder's); UserError "no pipeline running" naming what was looked at."""
    from imuflow.runtime import transport

    endpoint, where = (args.connect, "--connect") if args.connect else newest_endpoint()
    if not endpoint:
        raise UserError(f"no pipeline running: no run folder with a router ({where}); start one "
                        "with `imuflow run`, or give --connect ENDPOINT")
    try:
        return transport.open_session("client", [endpoint])
    except Exception:
        raise UserError(f"no pipeline running: nothing answers at {endpoint} (from {where})") from None


def live_nodes(session, pipeline: str = "*", timeout: float = 3.0) -> list[tuple[str, str]]:
    """(pipeline, node) of every live node (liveliness tokens)."""
    from imuflow.runtime import transport

    out = []
    for reply in session.liveliness().get(transport.liveliness_key(pipeline), timeout=timeout):
        if reply.ok:
            _, _, pipe, node = str(reply.ok.key_expr).split("/", 3)
            out.append((pipe, node))
    return sorted(out)


def main(args):
    from imuflow.runtime import transport
    from imuflow.v1 import status_pb2

    session = join(args)
    try:
        live = live_nodes(session, args.pipeline, args.timeout)
        if not live:
            raise UserError("no pipeline running: no live node answered"
                            + (f" in pipeline {args.pipeline!r}" if args.pipeline != "*" else ""))
        for pipeline, node in live:
            line = f"{pipeline}/{node}"
            if not args.brief:
                for reply in session.get(transport.control_key(pipeline, node, "status"),
                                         timeout=args.timeout):
                    if reply.ok:
                        st = status_pb2.NodeStatus.FromString(reply.ok.payload.to_bytes())
                        c = st.counters
                        line += (f"  {st.service}  {st.state}  up {st.uptime_ns / 1e9:.1f} s  "
                                 f"in {c.get('messages_in', 0)}  out {c.get('messages_out', 0)}  "
                                 f"samples {c.get('samples_out', 0)}  gaps {c.get('gaps', 0)}  "
                                 f"drops {c.get('drops', 0)}  decode_errors {c.get('decode_errors', 0)}")
                        if st.warnings:
                            line += f"\n      last warning: {st.warnings[-1]}"
            print(line)
    finally:
        session.close()
    return 0

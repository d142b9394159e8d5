"""``imuflow status`` / ``imuflow list``: the running nodes, from liveliness and their status."""

from imuflow.cli import UserError


def register(sub):
    for verb in ("status", "list"):
        p = sub.add_parser(verb, help="show running nodes (liveliness) with their counters",
                           description="Joins the Zenoh network of a running pipeline and asks "
                                       "every live node for its status.")
        p.add_argument("--connect", default=None, metavar="ENDPOINT",
                       help="Zenoh endpoint of the runner's router, e.g. tcp/127.0.0.1:7447 "
                            "(default: read from the newest run folder)")
        p.add_argument("--pipeline", default="*", help="pipeline name (default: all)")
        p.add_argument("--timeout", type=float, default=3.0, help="seconds to wait for answers")
        p.set_defaults(func=main, brief=(verb == "list"))


def newest_endpoint() -> str | None:
    import json
    from pathlib import Path

    runs = sorted(Path("recordings/runs").glob("*/router.json"), key=lambda p: p.stat().st_mtime)
    if runs:
        return json.loads(runs[-1].read_text())["endpoint"]
    return None


def main(args):
    from imuflow.runtime import transport
    from imuflow.v1 import status_pb2

    endpoint = args.connect or newest_endpoint()
    if not endpoint:
        raise UserError("no --connect endpoint given and no run folder with router.json found")
    session = transport.open_session("client", [endpoint])
    try:
        live = []
        for reply in session.liveliness().get(transport.liveliness_key(args.pipeline), timeout=args.timeout):
            if reply.ok:
                live.append(str(reply.ok.key_expr))
        if not live:
            print("no live nodes")
            return 0
        for key in sorted(live):
            _, _, pipeline, node = key.split("/", 3)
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

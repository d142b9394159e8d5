"""``imuflow topic echo KEY`` and ``imuflow topic hz KEY``."""

import time

from imuflow.cli import UserError
from imuflow.cli.status import join, live_nodes


def register(sub):
    p = sub.add_parser("topic", help="echo a topic or measure its rate")
    tsub = p.add_subparsers(dest="action", metavar="ACTION")
    for action, text in (("echo", "print each message (decoded)"),
                         ("hz", "message and sample rates each second")):
        q = tsub.add_parser(action, help=text)
        q.add_argument("key", help="Zenoh key or pipeline-relative node/output, e.g. sim/imu "
                                   "with --pipeline, or imuflow/paper-flight/sim/imu")
        q.add_argument("--pipeline", help="pipeline name for a relative key (default: the only "
                                          "running pipeline)")
        q.add_argument("--schema", default=None, help="schema (default: guessed from the output "
                                                      "name: imu, gnss, nav/truth, model)")
        q.add_argument("--connect", help="Zenoh endpoint of the router")
        q.add_argument("--count", type=int, default=0, help="stop after N messages")
        q.add_argument("--duration", type=float, default=0.0, help="stop after S seconds")
        q.set_defaults(func=main)


def _only_pipeline(session) -> str:
    """The one running pipeline, for a relative key without --pipeline."""
    names = sorted({p for p, _ in live_nodes(session)})
    if not names:
        raise UserError("no pipeline running: no live node answered")
    if len(names) > 1:
        raise UserError(f"several pipelines are running ({', '.join(names)}): give --pipeline NAME "
                        "or the whole key imuflow/<pipeline>/<node>/<output>")
    return names[0]


GUESS = {"imu": "ImuBatch", "gnss": "GnssFix", "nav": "NavState", "truth": "NavState",
         "reference": "NavState", "attitude": "NavState", "model": "AllanModel", "mag": "MagBatch"}


def main(args):
    import queue

    from imuflow.runtime import transport
    from imuflow.msg.codec import CodecError, codec

    schema = args.schema or GUESS.get(args.key.rsplit("/", 1)[-1].rstrip("0123456789"))
    if schema is None:
        raise UserError(f"cannot guess the schema of {args.key}; give --schema "
                        f"({', '.join(sorted(set(GUESS.values())))})")
    session = join(args)
    try:
        key = args.key if args.key.startswith("imuflow/") else \
            transport.pipeline_prefix(args.pipeline or _only_pipeline(session)) + args.key
    except UserError:
        session.close()
        raise
    q = queue.Queue()
    sub = session.declare_subscriber(key, lambda s: q.put((str(s.key_expr), s.payload.to_bytes())))
    c = codec(schema)
    seen = samples = 0
    t0 = tick = time.monotonic()
    last = (0, 0)
    try:
        while (not args.count or seen < args.count) and \
                (not args.duration or time.monotonic() - t0 < args.duration):
            try:
                k, data = q.get(timeout=0.2)
            except queue.Empty:
                k = None
            if k is not None:
                try:
                    msg = c.decode(data)
                except CodecError as e:
                    print(f"{k}: {e}")
                    continue
                seen += 1
                samples += len(msg)
                if args.action == "echo":
                    print(f"{k}: {msg!r}")
                    for name, arr in msg.arrays.items():
                        if arr.size:
                            print(f"    {name}: {arr[:4]}{' ...' if arr.size > 4 else ''}")
            now = time.monotonic()
            if args.action == "hz" and now - tick >= 1.0:
                dm, ds = seen - last[0], samples - last[1]
                print(f"{key}: {dm / (now - tick):.1f} msg/s, {ds / (now - tick):.1f} samples/s")
                tick, last = now, (seen, samples)
    except KeyboardInterrupt:
        pass
    finally:
        sub.undeclare()
        session.close()
    return 0

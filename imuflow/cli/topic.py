"""``imuflow topic echo KEY`` and ``imuflow topic hz KEY``."""

import time

from imuflow.cli import UserError
from imuflow.cli.status import newest_endpoint


def register(sub):
    p = sub.add_parser("topic", help="echo a topic or measure its rate")
    tsub = p.add_subparsers(dest="action", metavar="ACTION")
    for action, text in (("echo", "print each message (decoded)"),
                         ("hz", "message and sample rates each second")):
        q = tsub.add_parser(action, help=text)
        q.add_argument("key", help="Zenoh key or pipeline-relative node/output, e.g. sim/imu "
                                   "with --pipeline, or imuflow/paper-flight/sim/imu")
        q.add_argument("--pipeline", help="pipeline name for a relative key")
        q.add_argument("--schema", default=None, help="schema (default: guessed from the output "
                                                      "name: imu, gnss, nav/truth, model)")
        q.add_argument("--connect", help="Zenoh endpoint of the router")
        q.add_argument("--count", type=int, default=0, help="stop after N messages")
        q.add_argument("--duration", type=float, default=0.0, help="stop after S seconds")
        q.set_defaults(func=main)


GUESS = {"imu": "ImuBatch", "gnss": "GnssFix", "nav": "NavState", "truth": "NavState",
         "reference": "NavState", "model": "AllanModel"}


def main(args):
    import queue

    from imuflow.runtime import transport
    from imuflow.msg.codec import CodecError, codec

    key = args.key if args.key.startswith("imuflow/") or not args.pipeline else \
        transport.pipeline_prefix(args.pipeline) + args.key
    schema = args.schema or GUESS.get(key.rsplit("/", 1)[-1].rstrip("0123456789"))
    if schema is None:
        raise UserError(f"cannot guess the schema of {key}; give --schema")
    endpoint = args.connect or newest_endpoint()
    if not endpoint:
        raise UserError("no --connect endpoint given and no run folder with router.json found")
    q = queue.Queue()
    session = transport.open_session("client", [endpoint])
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

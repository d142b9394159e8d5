"""The limit imuflow's runtime is measured against: a raw Zenoh chain of the same shape.

A source, three forwarding hops and a sink, each its own Python process and Zenoh peer on a
router, linked as an imuflow run links its nodes (Unix sockets in a private directory, or
with ``--transport tcp`` loopback TCP; multicast scouting off, reliable, congestion control
BLOCK, express), forwarding the very bytes of an ImuBatch of ``batch`` samples with no imuflow
code in the path: each hop puts what it receives from inside its subscriber callback. The
source prefixes each payload with its send time (8 bytes, ns) for the latency.

    .venv/bin/python benchmarks/raw_zenoh_chain.py --batch 1000 --messages 10000
    .venv/bin/python benchmarks/raw_zenoh_chain.py --batch 1 --rate 1000 --seconds 30
    .venv/bin/python benchmarks/raw_zenoh_chain.py --batch 1000 --handoff channel

Prints one JSON line: samples/s at the sink (first to last message), messages lost, and the
latency percentiles (ms). Used by bench_runtime.py, which runs it beside the imuflow chain.
"""

from __future__ import annotations

import argparse
import json
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

HOPS = 3
PREFIX = "rawbench"
POLL_S = 0.0002   # --handoff poll: the sleep when the channel is empty


def _config(mode, connect=None, listen=None):
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    if connect:
        c.insert_json5("connect/endpoints", json.dumps(connect))
    if listen:
        c.insert_json5("listen/endpoints", json.dumps(listen))
    return c


def _publisher(session, key):
    import zenoh

    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     reliability=zenoh.Reliability.RELIABLE, express=True)


def _payload(batch: int) -> bytes:
    """The bytes of a real ImuBatch of ``batch`` samples (built once, outside the timed path)."""
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1]))
    from imuflow.msg.codec import SCHEMA_VERSION, Header, codec

    t = np.arange(batch, dtype=np.int64) * 1_000_000
    arrays = {"sensor_time_ns": t, "arrival_time_ns": t}
    for k in ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"):
        arrays[k] = np.random.default_rng(0).normal(size=batch)
    return codec("ImuBatch").encode(Header(schema_version=SCHEMA_VERSION, node="src"),
                                    {"nominal_rate_hz": 1000.0}, arrays)


def role_hop(args):
    """Forward every message: from inside the subscriber callback (``--handoff callback``,
    the limit), or from the process's main thread, as an imuflow node does, handed over by a
    ``queue.Queue`` filled in the callback (``queue``: imuflow's shape), by a Zenoh
    ``FifoChannel`` the main thread blocks on (``channel``: no Python on Zenoh's thread), or
    by that channel polled with ``try_recv()`` and a 0.2 ms sleep when empty (``poll``: a
    loop that can also wake for other work)."""
    import queue

    import zenoh

    s = zenoh.open(_config("peer", [args.router], [_listen(args.router, f"hop{args.index}")]))
    pub = _publisher(s, f"{PREFIX}/{args.index + 1}")
    done = threading.Event()
    key = f"{PREFIX}/{args.index}"

    def forward(data):
        pub.put(data)
        if len(data) == 8:          # end marker
            done.set()

    if args.handoff == "callback":
        s.declare_subscriber(key, lambda sample: forward(sample.payload.to_bytes()))
        take = None
    elif args.handoff == "queue":
        q: queue.Queue = queue.Queue(maxsize=256)
        s.declare_subscriber(key, lambda sample: q.put(sample.payload.to_bytes()))
        take = q.get
    else:
        sub = s.declare_subscriber(key, zenoh.handlers.FifoChannel(256))

        def take():
            if args.handoff == "channel":
                return sub.recv().payload.to_bytes()
            while (got := sub.try_recv()) is None:
                time.sleep(POLL_S)
            return got.payload.to_bytes()

    tok = s.liveliness().declare_token(f"{PREFIX}/@lv/{args.index}")
    if take is None:
        done.wait(600)
    else:
        while not done.is_set():
            forward(take())
    time.sleep(0.5)
    tok.undeclare()
    s.close()


def role_sink(args):
    import zenoh

    s = zenoh.open(_config("peer", [args.router], [_listen(args.router, "sink")]))
    recv = []
    done = threading.Event()

    def on(sample):
        now = time.time_ns()
        data = sample.payload.to_bytes()
        if len(data) == 8:
            done.set()
            return
        recv.append((struct.unpack_from("<q", data)[0], now))

    s.declare_subscriber(f"{PREFIX}/{HOPS + 1}", on)
    tok = s.liveliness().declare_token(f"{PREFIX}/@lv/sink")
    done.wait(600)
    a = np.array(recv, dtype=np.int64).reshape(-1, 2)
    out = {"messages": int(len(a))}
    if len(a) > 1:
        span = (a[-1, 1] - a[0, 1]) / 1e9
        out["samples_per_s"] = (len(a) - 1) * args.batch / span if span > 0 else None
        lat = (a[:, 1] - a[:, 0]) / 1e6
        out.update(p50_ms=float(np.percentile(lat, 50)), p99_ms=float(np.percentile(lat, 99)),
                   max_ms=float(lat.max()))
    print(json.dumps(out), flush=True)
    tok.undeclare()
    s.close()


def _listen(router_ep: str, role: str) -> str:
    """A peer's own endpoint, of the router's kind: a socket beside the router's, or a free
    loopback port."""
    if router_ep.startswith("unixsock-stream/"):
        return f"{router_ep.rsplit('/', 1)[0]}/{role}.sock"
    return "tcp/127.0.0.1:0"


def run_chain(batch: int, messages: int, rate_hz: float, transport: str = "unix",
              handoff: str = "callback") -> dict:
    """Run the whole chain; ``rate_hz`` 0: as fast as it takes them; ``transport`` "unix"
    (imuflow's default on one machine) or "tcp"; ``handoff``: where the hops forward (see
    :func:`role_hop`). Returns the sink's figures with ``sent`` and ``lost``."""
    import zenoh

    if transport == "unix":
        router_ep = f"unixsock-stream/{tempfile.mkdtemp(prefix='rawbench-')}/router.sock"
    else:
        with socket.socket() as so:
            so.bind(("127.0.0.1", 0))
            port = so.getsockname()[1]
        router_ep = f"tcp/127.0.0.1:{port}"
    router = zenoh.open(_config("router", None, [router_ep]))
    base = [sys.executable, __file__, "--router", router_ep, "--batch", str(batch),
            "--handoff", handoff]
    procs = [subprocess.Popen(base + ["--role", "sink"], stdout=subprocess.PIPE, text=True)]
    procs += [subprocess.Popen(base + ["--role", "hop", "--index", str(i)]) for i in range(1, HOPS + 1)]
    want = {str(i) for i in range(1, HOPS + 1)} | {"sink"}
    seen: set = set()
    deadline = time.monotonic() + 120
    while not want <= seen:
        if time.monotonic() > deadline:
            raise RuntimeError(f"raw chain not ready: {sorted(want - seen)} missing")
        seen = {str(r.ok.key_expr).rsplit("/", 1)[1]
                for r in router.liveliness().get(f"{PREFIX}/@lv/*", timeout=1.0) if r.ok}
        time.sleep(0.05)
    s = zenoh.open(_config("peer", [router_ep], [_listen(router_ep, "source")]))
    pub = _publisher(s, f"{PREFIX}/1")
    while not pub.matching_status.matching:
        time.sleep(0.01)
    time.sleep(0.5)       # routes of the later hops settle too
    body = _payload(batch)
    period = 1.0 / rate_hz if rate_hz else 0.0
    t0 = time.monotonic()
    for k in range(messages):
        if period:
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        pub.put(struct.pack("<q", time.time_ns()) + body)
    pub.put(b"\0" * 8)
    out = json.loads(procs[0].communicate(timeout=600)[0].strip().splitlines()[-1])
    for p in procs[1:]:
        p.wait(60)
    s.close()
    router.close()
    if transport == "unix":
        shutil.rmtree(router_ep.removeprefix("unixsock-stream/").rsplit("/", 1)[0], ignore_errors=True)
    out["sent"] = messages
    out["lost"] = messages - out["messages"]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--role", choices=("chain", "hop", "sink"), default="chain")
    ap.add_argument("--router")
    ap.add_argument("--index", type=int, default=1)
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--messages", type=int, default=10000)
    ap.add_argument("--rate", type=float, default=0.0, help="messages/s of samples (0: flat out)")
    ap.add_argument("--seconds", type=float, default=0.0, help="with --rate: run this long")
    ap.add_argument("--transport", choices=("unix", "tcp"), default="unix",
                    help="how the processes link (imuflow's default on one machine: unix)")
    ap.add_argument("--handoff", choices=("callback", "queue", "channel", "poll"), default="callback",
                    help="where each hop forwards: in the subscriber callback (the limit), or "
                         "from its main thread through a queue.Queue (imuflow's shape) or a "
                         "Zenoh FifoChannel")
    args = ap.parse_args()
    if args.role == "hop":
        return role_hop(args)
    if args.role == "sink":
        return role_sink(args)
    msg_rate = args.rate / args.batch if args.rate else 0.0
    n = int(args.seconds * msg_rate) if args.seconds and msg_rate else args.messages
    print(json.dumps(run_chain(args.batch, n, msg_rate, args.transport, args.handoff)))


if __name__ == "__main__":
    main()

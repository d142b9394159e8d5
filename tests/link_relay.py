"""A lossy, slow radio link between two network namespaces, in user space (issue 14).

The kernel here has ``tbf`` (bandwidth) but not ``netem`` (loss, delay), so this process is
the link: it makes one TUN device in each namespace (``ip tuntap`` semantics, opened with
``setns``), gives them a point-to-point address pair, and copies IP packets between them,
dropping a fraction ``loss`` of them at random (each direction, ACKs too), delaying each by
``delay_s`` and, with ``rate_bps``, serialising them at that rate behind a queue of
``queue_s`` (what does not fit is dropped at the tail, as a radio modem's buffer does).

Why packets and not a TCP or UDP proxy: Zenoh's links are TCP (or TLS on TCP); a proxy that
terminates TCP receives a byte stream the kernel has already repaired, so it cannot lose a
packet, only stall. Here the kernel's TCP on both hosts sees real loss and retransmits, as it
would over a lossy IP radio link: loss shows as delay and lower throughput of the TCP
stream, and the sender's queue fills, which is where Zenoh's congestion control drops (DROP
edges) and counts (the receiver's sequence numbers). Zenoh's UDP transport would show loss as
lost messages directly, but it also carries the declarations (subscribers, liveliness) that a
lost datagram would lose for good; a radio link for a pipeline is TCP.

Run (root)::

    python tests/link_relay.py '{"a": ["ns1", "10.98.1.1"], "b": ["ns2", "10.98.1.2"],
                                 "loss": 0.1, "delay_s": 0.2, "stats": "relay.json",
                                 "ready": "relay.ready"}'

``SIGUSR1`` cuts the link (every packet dropped), ``SIGUSR2`` restores it, ``SIGTERM`` ends
it (the TUN devices go with the process). ``stats`` is rewritten twice a second: packets,
bytes and drops per direction.
"""

from __future__ import annotations

import collections
import ctypes
import fcntl
import json
import os
import random
import signal
import struct
import subprocess
import sys
import threading
import time

CLONE_NEWNET = 0x40000000
TUNSETIFF = 0x400454CA
IFF_TUN, IFF_NO_PI = 0x0001, 0x1000


def open_tun(netns: str, name: str) -> int:
    """A TUN device ``name`` made inside network namespace ``netns``; its file descriptor."""
    libc = ctypes.CDLL(None, use_errno=True)
    here = os.open("/proc/self/ns/net", os.O_RDONLY)
    there = os.open(f"/run/netns/{netns}", os.O_RDONLY)
    try:
        if libc.setns(there, CLONE_NEWNET) != 0:
            raise OSError(ctypes.get_errno(), f"setns into {netns}")
        fd = os.open("/dev/net/tun", os.O_RDWR)
        fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
    finally:
        libc.setns(here, CLONE_NEWNET)
        os.close(here)
        os.close(there)
    return fd


class Direction:
    def __init__(self, name, src, dst, link):
        self.name, self.src, self.dst, self.link = name, src, dst, link
        self.q: collections.deque = collections.deque()
        self.cv = threading.Condition()
        self.t_free = 0.0
        self.stats = {"packets": 0, "bytes": 0, "delivered": 0, "delivered_bytes": 0,
                      "lost": 0, "queue_drops": 0, "cut": 0}

    def reader(self):
        link, st = self.link, self.stats
        while True:
            try:
                pkt = os.read(self.src, 65536)
            except OSError:
                return
            now = time.monotonic()
            st["packets"] += 1
            st["bytes"] += len(pkt)
            if link.cut:
                st["cut"] += 1
                continue
            if link.rng.random() < link.loss:
                st["lost"] += 1
                continue
            t = now
            if link.rate_bps:
                start = max(now, self.t_free)
                if start - now > link.queue_s:
                    st["queue_drops"] += 1
                    continue
                self.t_free = start + len(pkt) * 8 / link.rate_bps
                t = self.t_free
            with self.cv:
                self.q.append((t + link.delay_s, pkt))
                self.cv.notify()

    def writer(self):
        st = self.stats
        while True:
            with self.cv:
                while not self.q:
                    self.cv.wait()
                due, pkt = self.q[0]
                wait = due - time.monotonic()
                if wait > 0:
                    self.cv.wait(wait)
                    continue
                self.q.popleft()
            try:
                os.write(self.dst, pkt)
            except OSError:
                continue
            st["delivered"] += 1
            st["delivered_bytes"] += len(pkt)


class Link:
    def __init__(self, spec: dict):
        self.loss = float(spec.get("loss", 0.0))
        self.delay_s = float(spec.get("delay_s", 0.0))
        self.rate_bps = float(spec.get("rate_bps", 0.0))
        self.queue_s = float(spec.get("queue_s", 1.0))
        self.rng = random.Random(spec.get("seed", 1))
        self.cut = False


def main(spec: dict) -> None:
    (ns_a, ip_a), (ns_b, ip_b) = spec["a"], spec["b"]
    dev_a, dev_b = spec.get("devs", ("radio0", "radio0"))
    fa, fb = open_tun(ns_a, dev_a), open_tun(ns_b, dev_b)
    for ns, dev, me, peer in ((ns_a, dev_a, ip_a, ip_b), (ns_b, dev_b, ip_b, ip_a)):
        # IPv4 only: with IPv6 the kernel sends its own neighbour and multicast-listener
        # packets over the link as it comes up, and their loss was counted beside the data's
        subprocess.run(["ip", "netns", "exec", ns, "sysctl", "-q", "-w",
                        f"net.ipv6.conf.{dev}.disable_ipv6=1"], check=False)
        subprocess.run(["ip", "-n", ns, "addr", "add", me, "peer", peer, "dev", dev], check=True)
        subprocess.run(["ip", "-n", ns, "link", "set", dev, "mtu", str(spec.get("mtu", 1400)),
                        "up"], check=True)
    link = Link(spec)
    dirs = [Direction("a->b", fa, fb, link), Direction("b->a", fb, fa, link)]
    for d in dirs:
        for f in (d.reader, d.writer):
            threading.Thread(target=f, daemon=True).start()
    done = threading.Event()
    signal.signal(signal.SIGUSR1, lambda *_: setattr(link, "cut", True))
    signal.signal(signal.SIGUSR2, lambda *_: setattr(link, "cut", False))
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())

    def dump():
        if spec.get("stats"):
            tmp = spec["stats"] + ".tmp"
            with open(tmp, "w") as f:
                json.dump({"cut": link.cut, **{d.name: d.stats for d in dirs}}, f)
            os.replace(tmp, spec["stats"])

    dump()
    if spec.get("ready"):
        with open(spec["ready"], "w") as f:
            f.write(str(os.getpid()))
    while not done.wait(0.5):
        dump()
    dump()


if __name__ == "__main__":
    main(json.loads(sys.argv[1]))

"""Hosts for the tests as Linux network namespaces, joined by veth pairs (issue 14).

``Lab(["vehicle", "ground"], links=[("vehicle", "ground")])`` makes one namespace per host and
one veth pair per link, each link its own /24 (``10.99.<i>.1`` on the first host, ``.2`` on
the second); ``lab.addr(a, b)`` is ``a``'s address on its link to ``b``. Everything is created
inside the namespaces (nothing in the machine's own), named after this process's id, and
removed on exit whatever happened: processes left inside are killed by their ids (``ip netns
pids``), then the namespaces are deleted, which deletes the veths.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time

import pytest


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=30)


def skip_unless_netns() -> None:
    """Skip the test, with the reason, where network namespaces cannot be made."""
    if shutil.which("ip") is None:
        pytest.skip("network namespaces: the ip command (iproute2) is not installed")
    if os.geteuid() != 0:
        pytest.skip("network namespaces: needs root (ip netns add)")
    probe = f"imfprobe{os.getpid()}"
    r = _ip("netns", "add", probe, check=False)
    if r.returncode != 0:
        pytest.skip(f"network namespaces not permitted here: {r.stderr.strip()}")
    _ip("netns", "del", probe, check=False)


class Lab:
    def __init__(self, hosts: list[str], links: list[tuple[str, str]]):
        self.hosts = hosts
        self.links = links
        tag = f"imf{os.getpid() % 100000}"
        self.ns = {h: f"{tag}-{h}"[:30] for h in hosts}
        self._addr: dict[tuple[str, str], str] = {}
        self.dev: dict[tuple[str, str], str] = {}
        self.made: list[str] = []

    def __enter__(self):
        skip_unless_netns()
        try:
            for h in self.hosts:
                _ip("netns", "add", self.ns[h])
                self.made.append(self.ns[h])
                _ip("-n", self.ns[h], "link", "set", "lo", "up")
            for i, (a, b) in enumerate(self.links, start=1):
                da, db = f"l{i}{a[:6]}", f"l{i}{b[:6]}"
                _ip("-n", self.ns[a], "link", "add", da, "type", "veth", "peer", "name", db,
                    "netns", self.ns[b])
                for h, d, n in ((a, da, 1), (b, db, 2)):
                    _ip("-n", self.ns[h], "addr", "add", f"10.99.{i}.{n}/24", "dev", d)
                    _ip("-n", self.ns[h], "link", "set", d, "up")
                self._addr[(a, b)], self._addr[(b, a)] = f"10.99.{i}.1", f"10.99.{i}.2"
                self.dev[(a, b)], self.dev[(b, a)] = da, db
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def addr(self, host: str, peer: str) -> str:
        return self._addr[(host, peer)]

    def prefix(self, host: str) -> list[str]:
        """The command prefix that runs a process on ``host``."""
        return ["ip", "netns", "exec", self.ns[host]]

    def run(self, host: str, *cmd, **kw) -> subprocess.CompletedProcess:
        return subprocess.run([*self.prefix(host), *cmd], capture_output=True, text=True, **kw)

    def __exit__(self, *exc):
        for ns in reversed(self.made):
            for _ in range(3):
                pids = _ip("netns", "pids", ns, check=False).stdout.split()
                if not pids:
                    break
                for pid in pids:
                    try:
                        os.kill(int(pid), signal.SIGKILL)
                    except (ProcessLookupError, ValueError):
                        pass
                time.sleep(0.2)
            _ip("netns", "del", ns, check=False)
        self.made.clear()

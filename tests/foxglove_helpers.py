"""A minimal Foxglove WebSocket client (RFC 6455 over the standard library's socket, the
``foxglove.sdk.v1`` subprotocol) for the tests of the live bridge, and a protobuf decoder
built from a channel's advertised descriptor set. foxglove-sdk's server accepts only
``foxglove.sdk.v1``, the same protocol as ``foxglove.websocket.v1`` under a new name (the
Foxglove app offers both).

Reference: https://github.com/foxglove/ws-protocol/blob/main/docs/spec.md
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import time

SUBPROTOCOL = "foxglove.sdk.v1"


class FoxgloveClient:
    def __init__(self, host: str, port: int, timeout: float = 30.0):
        self.sock = socket.create_connection((host, port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                           f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {SUBPROTOCOL}"
                           f"\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(1)
            if not chunk:
                raise ConnectionError("the server closed the connection during the handshake")
            head += chunk
        lines = head.decode().split("\r\n")
        assert lines[0].split()[1] == "101", lines[0]
        headers = {k.lower(): v.strip() for k, _, v in (h.partition(":") for h in lines[1:] if h)}
        self.subprotocol = headers.get("sec-websocket-protocol")
        self.channels: dict[int, dict] = {}
        self.server_info: dict | None = None
        self._sub_of: dict[int, int] = {}

    def _recv_exact(self, n: int) -> bytes:
        out = b""
        while len(out) < n:
            chunk = self.sock.recv(n - len(out))
            if not chunk:
                raise ConnectionError("connection closed")
            out += chunk
        return out

    def _frame(self) -> tuple[int, bool, bytes]:
        b0, b1 = self._recv_exact(2)
        n = b1 & 0x7F
        if n == 126:
            (n,) = struct.unpack(">H", self._recv_exact(2))
        elif n == 127:
            (n,) = struct.unpack(">Q", self._recv_exact(8))
        return b0 & 0x0F, bool(b0 & 0x80), self._recv_exact(n)

    def _send(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | opcode])
        head += bytes([0x80 | n]) if n < 126 else (bytes([0x80 | 126]) + struct.pack(">H", n)
                                                   if n < 65536 else
                                                   bytes([0x80 | 127]) + struct.pack(">Q", n))
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + masked)

    def recv(self):
        """The next message: ``("json", dict)`` or ``("data", (channel id, log time, bytes))``
        or ``("binary", bytes)`` for other binary ops."""
        while True:
            opcode, fin, data = self._frame()
            while not fin:
                _, fin, more = self._frame()
                data += more
            if opcode == 0x9:                       # ping
                self._send(0xA, data)
                continue
            if opcode == 0x8:
                raise ConnectionError("the server closed the connection")
            if opcode == 0x1:
                msg = json.loads(data)
                if msg.get("op") == "serverInfo":
                    self.server_info = msg
                elif msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        self.channels[ch["id"]] = ch
                return "json", msg
            if opcode == 0x2:
                if data[0] == 0x01:                 # message data
                    sub, t = struct.unpack_from("<IQ", data, 1)
                    return "data", (self._sub_of[sub], t, data[13:])
                return "binary", data

    def subscribe(self, channel_ids) -> None:
        subs = []
        for cid in channel_ids:
            sid = len(self._sub_of) + 1
            self._sub_of[sid] = cid
            subs.append({"id": sid, "channelId": cid})
        self._send(0x1, json.dumps({"op": "subscribe", "subscriptions": subs}).encode())

    def wait_channels(self, topics, timeout: float = 60.0) -> dict[str, dict]:
        """Read until every topic of ``topics`` is advertised; {topic: channel}."""
        deadline = time.monotonic() + timeout
        while not set(topics) <= {c["topic"] for c in self.channels.values()}:
            if time.monotonic() > deadline:
                raise AssertionError(f"not advertised: {set(topics) - {c['topic'] for c in self.channels.values()}}")
            self.recv()
        return {c["topic"]: c for c in self.channels.values()}

    def close(self) -> None:
        try:
            self._send(0x8, b"")
        except OSError:
            pass
        self.sock.close()


def protobuf_class(schema_name: str, descriptor_set: bytes):
    """The message class of ``schema_name`` from a serialized FileDescriptorSet, built by the
    protobuf library (an independent decoder of what the bridge sent)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))

"""A live MAVLink link to one vehicle: open, poll, stream requests, link loss, signing.

:class:`MavlinkLink` opens a link string (:mod:`~imuflow.io.mavlink.endpoint`: UDP, TCP or a
serial device) with pymavlink's ``mavutil``, feeds what arrives to a
:class:`~imuflow.io.mavlink.decoder.MavlinkDecoder`, sends a ground-station HEARTBEAT at 1 Hz,
requests the streams (MAV_CMD_SET_MESSAGE_INTERVAL, falling back to REQUEST_DATA_STREAM when
the vehicle does not acknowledge it), reports link loss and recovery, reconnects a TCP link
the vehicle closed, and optionally signs and verifies MAVLink 2 packets
(:mod:`~imuflow.io.mavlink.signing`: the signature before the timestamp). It asks for streams
only from the vehicle the decoder follows, and records the IMU and GNSS messages any other
system sends (:attr:`MavlinkLink.other_sources`).

Faults it survives, each counted and recorded in :attr:`MavlinkLink.events`: silence (no
packet for ``link_timeout_s``: link lost, recovered at the next packet, streams requested
again), a TCP server that closes (link lost at once; one connection attempt a second, each
bounded by ``connect_timeout_s``, until it listens again: ``reconnects``; recovered, and the
streams requested again, at the first packet), an autopilot reboot (the decoder sees its
boot time go back; streams requested again, since an autopilot forgets SET_MESSAGE_INTERVAL
when it reboots), and packets with a forged signature (refused, ``bad_signatures``; the
genuine ones still accepted).

References: MAV_CMD_SET_MESSAGE_INTERVAL, COMMAND_ACK and REQUEST_DATA_STREAM in the MAVLink
common message set (mavlink.io/en/messages/common.html), MAVLink 2 packet signing
(mavlink.io/en/guide/message_signing.html), ArduPilot's GCS_MAVLink stream groups for
REQUEST_DATA_STREAM.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import time
from collections import deque
from pathlib import Path
from typing import Iterable

import numpy as np

from imuflow.io.mavlink.decoder import MavlinkDecoder
from imuflow.io.mavlink.dialect import DIALECT, is_vehicle_heartbeat, mavlink2, message_id
from imuflow.io.mavlink.endpoint import ACCEPTED_DEVICES, LinkError, parse_endpoint
from imuflow.io.mavlink.signing import setup_signing

IMU_MESSAGES = ("HIGHRES_IMU", "RAW_IMU", "SCALED_IMU2", "SCALED_IMU3")
GNSS_MESSAGES = ("GPS_RAW_INT", "GPS2_RAW")
REFERENCE_MESSAGES = ("ATTITUDE", "AHRS2", "SIMSTATE", "GLOBAL_POSITION_INT")
DEFAULT_MESSAGES = IMU_MESSAGES + GNSS_MESSAGES + REFERENCE_MESSAGES
# what another system than the one followed must not send unnoticed (see other_sources)
_SENSOR_MESSAGES = frozenset(IMU_MESSAGES + ("SCALED_IMU",) + GNSS_MESSAGES)

# how the link reads each network scheme (udpin and udpout are the same socket kind)
_KIND = {"udpin": "udp", "udpout": "udp", "tcp": "tcp", "tcpin": "tcpin"}

# REQUEST_DATA_STREAM groups (ArduPilot GCS_MAVLink): which group carries what imuflow reads
_DATA_STREAMS = (
    (mavlink2.MAV_DATA_STREAM_RAW_SENSORS, "imu"),      # RAW_IMU, SCALED_IMU2/3
    (mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS, "gnss"),  # GPS_RAW_INT, GPS2_RAW
    (mavlink2.MAV_DATA_STREAM_POSITION, "reference"),    # GLOBAL_POSITION_INT
    (mavlink2.MAV_DATA_STREAM_EXTRA1, "reference"),      # ATTITUDE, SIMSTATE, AHRS2
    (mavlink2.MAV_DATA_STREAM_EXTRA3, "reference"),      # AHRS, SYSTEM_TIME, VIBRATION
)


class MavlinkLink:
    """A live MAVLink link to one vehicle, decoding into a :class:`MavlinkDecoder`.

    Single-threaded: call :meth:`poll` in a loop; it reads what arrived, sends the 1 Hz
    ground-station HEARTBEAT, runs the stream-request handshake and watches for link loss.

    Parameters
    ----------
    device : ``udpin:HOST:PORT`` (listen; port 0 picks a free one, see :attr:`address`),
        ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` or a serial device path
    baud : serial baud rate, bit/s
    decoder : decoder to feed; default a new one with ``reorder_window_s`` 0.25 s
    messages : message types to request (SET_MESSAGE_INTERVAL, one COMMAND_LONG each)
    rate_hz, gnss_rate_hz, reference_rate_hz : requested rates of the IMU, GNSS and reference
        messages, Hz; also the REQUEST_DATA_STREAM group rates of the fallback
    request_streams : run the stream-request handshake after the first vehicle HEARTBEAT
        (and again after every link recovery)
    heartbeat_hz : ground-station HEARTBEAT rate, Hz (0: none)
    link_timeout_s : no packet for this long means "link lost", s
    connect_timeout_s : a TCP reconnection attempt gives up after this long, s
    ack_timeout_s, ack_retries : COMMAND_ACK wait per request, s, and resends; a first request
        that is never acknowledged means SET_MESSAGE_INTERVAL is not supported: fall back
    signing_key : MAVLink 2 signing key (32 bytes, 64 hex digits or passphrase): outgoing
        packets are signed, incoming signed packets verified, unsigned ones refused (except
        ``allow_unsigned`` types, RADIO_STATUS by default, which a local radio injects)
    source_system, source_component : our MAVLink ids (255/190: a ground station)
    rcvbuf_bytes : UDP socket receive buffer to ask for, bytes

    Attributes
    ----------
    target : (system, component) the streams are requested from: the first vehicle
        HEARTBEAT of the system the decoder follows (:attr:`followed`), never another's
    other_sources : (system, component) -> {message type: count} of the IMU and GNSS messages
        that systems other than the followed one sent (the decoder counts them
        ``other_source`` and uses none)
    """

    def __init__(self, device: str, baud: int = 57600, *, decoder: MavlinkDecoder | None = None,
                 messages: Iterable[str] = DEFAULT_MESSAGES, rate_hz: float = 50.0,
                 gnss_rate_hz: float = 5.0, reference_rate_hz: float = 10.0,
                 request_streams: bool = True, heartbeat_hz: float = 1.0,
                 link_timeout_s: float = 5.0, connect_timeout_s: float = 1.0,
                 ack_timeout_s: float = 1.0, ack_retries: int = 2,
                 signing_key: bytes | str | None = None,
                 allow_unsigned: Iterable[str] = ("RADIO_STATUS",),
                 source_system: int = 255, source_component: int = 190,
                 rcvbuf_bytes: int = 4 << 20):
        if not isinstance(device, str) or not device:
            raise LinkError(f"no MAVLink link given; accepted: {ACCEPTED_DEVICES}")
        for name, v in (("rate_hz", rate_hz), ("gnss_rate_hz", gnss_rate_hz),
                        ("reference_rate_hz", reference_rate_hz), ("link_timeout_s", link_timeout_s),
                        ("ack_timeout_s", ack_timeout_s), ("connect_timeout_s", connect_timeout_s)):
            if not v > 0:
                raise ValueError(f"{name} must be > 0, got {v!r}")
        self.device = device
        self.messages = tuple(messages)
        self._ids = [(message_id(m), m) for m in self.messages]
        self.rates = {"imu": float(rate_hz), "gnss": float(gnss_rate_hz),
                      "reference": float(reference_rate_hz)}
        self.decoder = decoder or MavlinkDecoder(reorder_window_s=0.25)
        self.request_streams = request_streams
        self.heartbeat_period = 1.0 / heartbeat_hz if heartbeat_hz > 0 else None
        self.link_timeout = float(link_timeout_s)
        self.connect_timeout = float(connect_timeout_s)
        self.ack_timeout = float(ack_timeout_s)
        self.ack_retries = int(ack_retries)
        self._kind = None
        self.conn = self._open(device, baud, source_system, source_component)
        self.mav = self.conn.mav
        self.mav.robust_parsing = True
        if self._kind == "udp" and rcvbuf_bytes:
            try:
                self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(rcvbuf_bytes))
            except OSError:
                pass
        self.signing = signing_key is not None
        self._signature = setup_signing(self.conn, signing_key, allow_unsigned) \
            if self.signing else None
        self.target: tuple[int, int] | None = None
        self.other_sources: dict[tuple[int, int], dict[str, int]] = {}
        self.link_up = False
        self.ever_up = False
        self.lost_count = 0
        self.recovered_count = 0
        self.reconnect_count = 0    # TCP connections made again after the vehicle closed one
        self._reboots_seen = 0
        self.events: deque = deque(maxlen=100)
        self.packets = 0
        self._last_packet = None
        self._next_hb = time.monotonic()
        self._req = {"state": "waiting_heartbeat" if request_streams else "off", "method": None,
                     "accepted": [], "rejected": {}, "unanswered": [], "rounds": 0}
        self._pending = None        # (index, msg_id, name, sent_at, attempts)
        self._any_ack = False
        self._fallback_sends = 0
        self._next_fallback = 0.0
        self._tcp_closed = False
        self._next_reconnect = 0.0
        self._closed = False

    # ---------------------------------------------------------------- opening
    def _open(self, device, baud, sysid, compid):
        from pymavlink import mavutil

        ep = parse_endpoint(device)
        kw = dict(source_system=sysid, source_component=compid, dialect=DIALECT)
        try:
            if ep.scheme == "serial":
                self._kind = "serial"
                dev = ep.path
                if not os.path.exists(dev):
                    raise LinkError(f"serial device {dev!r} does not exist (is the vehicle plugged "
                                    f"in? see `ls /dev/serial/by-id/`); accepted: {ACCEPTED_DEVICES}")
                if Path(dev).suffix.lower() in (".tlog", ".bin", ".log") or os.path.isfile(dev):
                    raise LinkError(f"{dev!r} is a file, not a live link: read it with read_tlog() "
                                    f"or read_dataflash()")
                try:
                    import serial  # noqa: F401  (pyserial, needed by mavutil for serial ports)
                except ImportError:
                    raise LinkError(f"serial device {dev!r}: serial links need the 'pyserial' "
                                    f"package, which is not installed") from None
                return mavutil.mavlink_connection(dev, baud=int(baud), **kw)
            self._kind = _KIND[ep.scheme]
            if ep.scheme == "tcp":
                return mavutil.mavlink_connection(device, retries=0, **kw)
            return mavutil.mavlink_connection(device, **kw)
        except LinkError:
            raise
        except (OSError, ValueError) as e:
            raise LinkError(f"cannot open MAVLink link {device!r}: {e}; accepted: "
                            f"{ACCEPTED_DEVICES}") from None
        except Exception as e:  # serial.SerialException and friends
            raise LinkError(f"cannot open MAVLink link {device!r}: {type(e).__name__}: {e}") from None

    @property
    def address(self) -> tuple[str, int] | None:
        """(host, port) the link's socket is bound to (udpin/tcpin with port 0: the chosen one)."""
        sock = getattr(self.conn, "listen", None) if self._kind == "tcpin" else \
            getattr(self.conn, "port", None)
        if isinstance(sock, socket.socket):
            try:
                return sock.getsockname()[:2]
            except OSError:
                return None
        return None

    # ---------------------------------------------------------------- running
    def poll(self, timeout_s: float = 0.1) -> int:
        """Read and decode what arrives for up to ``timeout_s`` seconds; return messages read.

        Returns as soon as something was read and nothing more is waiting, or at the timeout.
        """
        deadline = time.monotonic() + max(0.0, timeout_s)
        total = 0
        while True:
            # read before judging the link: after a stall of this process the packets that
            # arrived meanwhile are waiting, and the link was not silent
            got = self._read_available()
            self._service()
            total += got
            now = time.monotonic()
            if got:
                if now >= deadline:
                    break
                continue
            if total or now >= deadline:
                break
            self._wait(min(deadline - now, self._next_deadline(now)))
        return total

    def drain(self, final: bool = False) -> dict[str, dict[str, np.ndarray]]:
        """The decoder's batches (see :meth:`MavlinkDecoder.drain`)."""
        return self.decoder.drain(final)

    @property
    def counters(self) -> dict[str, int]:
        """Decoder counters plus the parser's ``total_receive_errors`` and signing counts:
        ``bad_signatures`` (forged: the signature does not match the key),
        ``replayed_signatures`` (a genuine signature with a timestamp already seen) and
        ``unsigned_rejected`` (see :mod:`~imuflow.io.mavlink.signing`)."""
        c = self.decoder.counters
        c["receive_errors"] = self.mav.total_receive_errors
        sg = self.mav.signing
        check = self._signature
        c["good_signatures"] = sg.goodsig_count
        c["bad_signatures"] = check.forged if check else 0
        c["replayed_signatures"] = check.replayed if check else 0
        c["unsigned_rejected"] = max(sg.reject_count - sg.badsig_count, 0)
        return c

    @property
    def followed(self) -> tuple[int, int] | None:
        """(system, component) the decoder follows (the configured system, or the first to
        send); None before it has locked onto one."""
        v = self.decoder.vehicle
        return None if v["system_id"] is None else (v["system_id"], v["component_id"])

    @property
    def last_forged_source(self) -> tuple[int, int] | None:
        """(system, component) the latest packet with a forged signature named; None if none."""
        return self._signature.last_forged_source if self._signature else None

    def status(self) -> dict:
        """Link health for a service's status: up/lost, counts, stream-request outcome."""
        now = time.monotonic()
        return {
            "device": self.device,
            "link_up": self.link_up,
            "state": "up" if self.link_up else ("lost" if self.ever_up else "waiting"),
            "lost_count": self.lost_count,
            "recovered_count": self.recovered_count,
            "reconnect_count": self.reconnect_count,
            "reboots": self.decoder.reboots,
            "last_packet_age_s": None if self._last_packet is None else now - self._last_packet,
            "packets": self.packets,
            "target": self.target,
            "followed": self.followed,
            "other_sources": {f"{s}:{c}": dict(n) for (s, c), n in self.other_sources.items()},
            "autopilot": self.decoder.autopilot,
            "stream_request": {k: (list(v) if isinstance(v, list) else
                                   dict(v) if isinstance(v, dict) else v)
                               for k, v in self._req.items()},
            "signing": self.signing,
            "events": list(self.events),
            "counters": self.counters,
        }

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self.conn.close()
            except Exception:
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---------------------------------------------------------------- internals
    def _event(self, what: str) -> None:
        self.events.append((time.time_ns(), what))

    def _fd(self):
        if self._kind == "tcpin":
            port = getattr(self.conn, "port", None)
            return port if port is not None else self.conn.listen
        if self._kind in ("udp", "tcp"):
            return self.conn.port
        return self.conn.fd

    def _wait(self, timeout: float) -> None:
        fd = self._fd()
        if timeout <= 0:
            return
        if fd is None or (self._kind == "tcp" and self._tcp_closed):
            # nothing to wait on (a closed peer socket is always "readable"): idle until the
            # next reconnect attempt or the caller's deadline
            time.sleep(min(timeout, max(self._next_reconnect - time.monotonic(), 0.001)))
            return
        try:
            select.select([fd], [], [], timeout)
        except (OSError, ValueError):
            pass

    def _next_deadline(self, now: float) -> float:
        t = 0.5
        if self.heartbeat_period:
            t = min(t, max(self._next_hb - now, 0.0))
        if self._pending is not None:
            t = min(t, max(self._pending[3] + self.ack_timeout - now, 0.0))
        if self.link_up and self._last_packet is not None:
            t = min(t, max(self._last_packet + self.link_timeout - now, 0.0))
        return max(t, 0.001)

    def _recv_chunk(self) -> bytes:
        k = self._kind
        try:
            if k == "udp":
                return self.conn.recv()
            if k == "tcp":
                if self._tcp_closed:
                    self._tcp_reconnect()
                    return b""
                try:
                    data = self.conn.port.recv(65536)
                except BlockingIOError:
                    return b""
                if not data:
                    self._tcp_lost("tcp connection closed by the vehicle")
                return data
            if k == "tcpin":
                port = self.conn.port
                if port is None:
                    self.conn.recv(0)            # accepts a waiting connection, if any
                    if self.conn.port is not None:
                        self._event("tcp client connected")
                    return b""
                try:
                    data = port.recv(65536)
                except BlockingIOError:
                    return b""
                if not data:                     # the vehicle hung up: listen again
                    port.close()
                    self.conn.port = None
                    self.conn.fd = self.conn.listen.fileno()
                    self._event("tcp client disconnected")
                return data
            return self.conn.recv(4096)
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED, errno.EINTR):
                return b""
            if k == "tcp":
                self._tcp_lost(f"tcp error: {e}")
                return b""
            raise

    def _tcp_lost(self, why: str) -> None:
        """The vehicle's TCP connection is gone: the link is lost at once (no timeout to wait
        for), the socket dropped (a write then does nothing) and a reconnection due in 1 s."""
        try:
            self.conn.port.close()
        except (AttributeError, OSError):
            pass
        self.conn.port = None
        self._tcp_closed = True
        self._next_reconnect = time.monotonic() + 1.0
        self._event(why)
        if self.link_up:
            self.link_up = False
            self.lost_count += 1
            self._event("link lost: tcp connection closed")

    def _tcp_reconnect(self) -> None:
        """One connection attempt (at most ``connect_timeout_s``), a second apart."""
        now = time.monotonic()
        if now < self._next_reconnect:
            return
        self._next_reconnect = now + 1.0
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.settimeout(self.connect_timeout)
        try:
            sock.connect(self.conn.destination_addr)
        except OSError:
            sock.close()
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.conn.port = sock
        self.conn.fd = sock.fileno()
        self._tcp_closed = False
        self.reconnect_count += 1
        self._event("tcp reconnected")   # the first packet then recovers the link (and requests)

    def _read_available(self, budget: int = 2000) -> int:
        n = 0
        mav = self.mav
        for _ in range(budget):
            data = self._recv_chunk()
            if not data:
                break
            if isinstance(data, str):
                data = data.encode("latin-1")
            arr = time.time_ns()
            msgs = mav.parse_buffer(data)
            if mav.buf_index > (1 << 20):  # pymavlink only frees its buffer when it empties
                mav.buf = mav.buf[mav.buf_index:]
                mav.buf_index = 0
            if not msgs:
                continue
            for m in msgs:
                self._on_message(m, arr)
            n += len(msgs)
        return n

    def _on_message(self, m, arr: int) -> None:
        self.decoder.feed(m, arr)
        mtype = m._type
        if mtype == "BAD_DATA":
            return
        if self.decoder.reboots != self._reboots_seen:
            self._reboots_seen = self.decoder.reboots
            self._event("vehicle rebooted: its boot time went back")
            # a round already running (begun when the rebooted vehicle's packets came back)
            # requests everything; restarting it would pair its late ACKs with new requests
            if self.request_streams and self._req["state"] != "set_message_interval":
                self._restart_requests()
        now = time.monotonic()
        self.packets += 1
        self._last_packet = now
        if not self.link_up:
            self.link_up = True
            if self.ever_up:
                self.recovered_count += 1
                self._event("link recovered")
                if self.request_streams:
                    self._restart_requests()
            else:
                self._event("link up")
            self.ever_up = True
            self._next_hb = now  # greet at once: a udpin link only now knows where to send
        src = (m.get_srcSystem(), m.get_srcComponent())
        followed = self.followed
        if mtype in _SENSOR_MESSAGES and src != followed:
            seen = self.other_sources.get(src)
            if seen is None:
                seen = self.other_sources[src] = {}
                self._event(f"system {src[0]}:{src[1]} sends {mtype}, not used: the link follows "
                            + (f"{followed[0]}:{followed[1]}" if followed else "another system"))
            seen[mtype] = seen.get(mtype, 0) + 1
        if mtype == "HEARTBEAT":
            # the vehicle asked for streams is the one the decoder follows, never another
            if self.target is None and src == followed and is_vehicle_heartbeat(m):
                self.target = src
                self._event(f"vehicle {self.target[0]}:{self.target[1]} autopilot {m.autopilot}")
                if self._req["state"] == "waiting_heartbeat":
                    self._start_requests()
        elif mtype == "COMMAND_ACK" and m.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._on_ack(m)

    def _service(self) -> None:
        now = time.monotonic()
        if self.heartbeat_period and now >= self._next_hb:
            self._next_hb = now + self.heartbeat_period
            self._send(lambda: self.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS,
                                                       mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                                       mavlink2.MAV_STATE_ACTIVE))
        if self.link_up and self._last_packet is not None and \
                now - self._last_packet > self.link_timeout:
            self.link_up = False
            self.lost_count += 1
            self._event(f"link lost: no packet for {self.link_timeout:g} s")
        if self._pending is not None and now - self._pending[3] > self.ack_timeout:
            i, mid, name, _, attempts = self._pending
            if attempts <= self.ack_retries:
                self._send_interval(i, attempts + 1)
            elif not self._any_ack:
                self._req["unanswered"].append(name)
                self._pending = None
                self._fallback("no COMMAND_ACK to SET_MESSAGE_INTERVAL")
            else:
                self._req["unanswered"].append(name)
                self._next_interval(i + 1)
        if self._req["state"] == "fallback" and now >= self._next_fallback:
            self._send_data_streams()

    def _send(self, fn) -> None:
        try:
            fn()
        except OSError:
            pass

    def _interval_us(self, name: str) -> float:
        kind = "imu" if name in IMU_MESSAGES or name == "SCALED_IMU" else \
            "gnss" if name in GNSS_MESSAGES else "reference"
        return 1e6 / self.rates[kind]

    def _start_requests(self) -> None:
        self._req.update(state="set_message_interval", method=None, accepted=[], rejected={},
                         unanswered=[])
        self._req["rounds"] += 1
        self._any_ack = False
        self._next_interval(0)

    def _restart_requests(self) -> None:
        if self.target is None:
            self._req["state"] = "waiting_heartbeat"
        else:
            self._start_requests()

    def _next_interval(self, i: int) -> None:
        if i >= len(self._ids):
            self._pending = None
            if self._req["accepted"]:
                self._req.update(state="done", method="SET_MESSAGE_INTERVAL")
                self._event(f"streams requested with SET_MESSAGE_INTERVAL: "
                            f"{','.join(self._req['accepted'])}")
            else:
                self._fallback("SET_MESSAGE_INTERVAL accepted for no message")
            return
        self._send_interval(i, 1)

    def _send_interval(self, i: int, attempts: int) -> None:
        mid, name = self._ids[i]
        ts, tc = self.target
        self._pending = (i, mid, name, time.monotonic(), attempts)
        self._send(lambda: self.mav.command_long_send(
            ts, tc, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, attempts - 1, float(mid),
            self._interval_us(name), 0, 0, 0, 0, 0))

    def _on_ack(self, m) -> None:
        if self._pending is None or self.target is None or \
                m.get_srcSystem() != self.target[0]:
            return
        self._any_ack = True
        i, mid, name, _, _ = self._pending
        if m.result == mavlink2.MAV_RESULT_ACCEPTED:
            self._req["accepted"].append(name)
        elif m.result == mavlink2.MAV_RESULT_IN_PROGRESS:
            return
        else:
            self._req["rejected"][name] = int(m.result)
        if m.result == mavlink2.MAV_RESULT_UNSUPPORTED and not self._req["accepted"] and i == 0:
            self._pending = None
            self._fallback("SET_MESSAGE_INTERVAL unsupported")
            return
        self._next_interval(i + 1)

    def _fallback(self, why: str) -> None:
        self._req.update(state="fallback", method="REQUEST_DATA_STREAM")
        self._event(f"falling back to REQUEST_DATA_STREAM: {why}")
        self._fallback_sends = 0
        self._next_fallback = 0.0
        self._send_data_streams()

    def _send_data_streams(self) -> None:
        # no ACK exists for REQUEST_DATA_STREAM: send it three times, a second apart
        ts, tc = self.target
        for stream_id, kind in _DATA_STREAMS:
            rate = max(1, int(round(self.rates[kind])))
            self._send(lambda: self.mav.request_data_stream_send(ts, tc, stream_id, rate, 1))
        self._fallback_sends += 1
        self._next_fallback = time.monotonic() + 1.0
        if self._fallback_sends >= 3:
            self._req["state"] = "done"

"""The MAVLink decoder core: source locking, the vehicle clock, streams, reordering, counters.

:class:`MavlinkDecoder` takes pymavlink message objects, raw bytes, tlog frames or DataFlash
column blocks and gives SI numpy batches per stream at :meth:`~MavlinkDecoder.drain`. This
module holds what every message shares: which source is followed, the boot clock
(:class:`_Clock`: ``time_boot_ms`` unwrapping, reboots, the inferred time of untimed
messages), the per-stream accumulation, the reorder window, the release of batches in time
order, and the fault counters. What a message *means* is in one module per family, each
giving its handlers (message type -> function of the decoder, the message and its arrival
time) and, for MAVLink rows, its converter to SI:

- :mod:`~imuflow.io.mavlink.imu`: HIGHRES_IMU, SCALED_IMU/2/3, RAW_IMU;
- :mod:`~imuflow.io.mavlink.gnss`: GPS_RAW_INT, GPS2_RAW, GLOBAL_POSITION_INT;
- :mod:`~imuflow.io.mavlink.reference`: ATTITUDE, ATTITUDE_QUATERNION, AHRS2, SIMSTATE;
- :mod:`~imuflow.io.mavlink.dataflash`: DataFlash IMU, GPS, GPA, ATT, AHR2 columns.

Those modules, and the file readers of :mod:`~imuflow.io.mavlink.files`, are part of the
decoder: they use its package-internal helpers (``_accept``, ``_time_us``, ``_clock``,
``_stream``, ``_push``, ``_drop``, the counters ``_c``). The batch keys, units, time rules
and counters are documented in the package docstring (:mod:`imuflow.io.mavlink`).
"""

from __future__ import annotations

import time

import numpy as np

from imuflow import units
from imuflow.io.mavlink import dataflash, gnss, imu, reference
from imuflow.io.mavlink.dialect import AUTOPILOTS, is_vehicle_heartbeat, mavlink2
from imuflow.io.mavlink.streams import (COUNTER_NAMES, FLAG_AFTER_GAP, FLAG_REBOOT, Stream,
                                        StreamInfo)

_UNIX_US = 10**15            # time_usec above this is Unix-epoch time (31.7 years of uptime)
_MAX_US = 7_258_118_400 * 10**6   # 2200-01-01 as Unix time: any later time_usec is not a time


class _BadTime(ValueError):
    """A time field no vehicle clock can hold (e.g. time_usec = 2^64 - 1)."""
_M32 = (1 << 32) - 1
_H31 = 1 << 31
_NS_PER_MS = units.MS
_NS_PER_US = units.US
_NS_PER_S = units.S


class _Clock:
    """The vehicle clock of one source: unwrap, reboots, and the latest times (ns)."""

    __slots__ = ("backstep", "last", "offset", "max_out", "last_arr", "recent_out", "recent_arr",
                 "epoch", "reboots", "wraps", "last_reboot")

    def __init__(self, backstep_ns: int):
        self.backstep = backstep_ns
        self.last = None          # max vehicle time since the current boot, ns (unwrapped)
        self.offset = 0           # added to vehicle time: continues the axis across reboots
        self.max_out = None       # max output time so far, ns
        self.last_arr = 0         # arrival of the last timed message, ns
        self.recent_out = None    # output time of the latest timed non-GNSS message
        self.recent_arr = 0
        self.epoch = 0
        self.reboots = 0
        self.wraps = 0
        self.last_reboot = None   # (vehicle time before, vehicle time after, output time) ns

    def boot_ms(self, ms: int, arr: int, recent: bool = True) -> int:
        last = self.last
        if last is None:
            return self._out(ms * _NS_PER_MS, arr, recent)
        last_ms = last // _NS_PER_MS
        v_ms = last_ms + (((ms - last_ms + _H31) & _M32) - _H31)
        if (v_ms >> 32) > (last_ms >> 32):
            self.wraps += 1
        v = v_ms * _NS_PER_MS
        if v < last - self.backstep:
            return self._reboot(ms * _NS_PER_MS, arr)
        return self._out(v, arr, recent)

    def boot_us(self, us: int, arr: int, recent: bool = True) -> int:
        v = us * _NS_PER_US
        if self.last is not None and v < self.last - self.backstep:
            return self._reboot(v, arr)
        return self._out(v, arr, recent)

    def _out(self, v: int, arr: int, recent: bool) -> int:
        if self.last is None or v > self.last:
            self.last = v
        t = self.offset + v
        if self.max_out is None or t > self.max_out:
            self.max_out = t
        self.last_arr = arr
        if recent:
            self.recent_out = t
            self.recent_arr = arr
        return t

    def _reboot(self, v_raw: int, arr: int) -> int:
        gap = max(arr - self.last_arr, _NS_PER_US)
        before = self.last
        self.offset = self.max_out + gap - v_raw
        self.last = None
        self.epoch += 1
        self.reboots += 1
        t = self._out(v_raw, arr, True)
        self.last_reboot = (before, v_raw, t)
        return t

    def infer(self, arr: int) -> int | None:
        if self.recent_out is None:
            return None
        return self.recent_out + min(max(arr - self.recent_arr, 0), _NS_PER_S)


def _arrival_of(msg) -> int:
    ts = getattr(msg, "_timestamp", None)
    if ts is None:
        return time.time_ns()
    return int(round(ts * 1e6)) * _NS_PER_US


class MavlinkDecoder:
    """Decode MAVLink (and DataFlash) messages into SI batches, one stream per sensor.

    Parameters
    ----------
    autopilot : ``"auto"`` (from HEARTBEAT), ``"ardupilot"``, ``"px4"`` or ``"generic"``;
        decides how RAW_IMU is read (see the package docstring)
    raw_imu_scale : (rad/s per count, m/s^2 per count) to convert RAW_IMU of PX4/generic
        autopilots; None leaves it unconvertible (dropped and counted)
    system_id, component_id : follow only this MAVLink source; None locks onto the first source
        that sends a vehicle HEARTBEAT or a decodable message (others: ``other_source``)
    accel_range_mps2 : accelerometer full scale, m/s^2 (default 16 g, ArduPilot's IMUs)
    gyro_range_rad_s : gyro full scale, rad/s (default 2000 deg/s)
    clip_fraction : a value with ``|x| >= clip_fraction * range`` is flagged clipped
        (default 15.5/16, ArduPilot's accelerometer clipping rule)
    reorder_window_s : samples are held this long (sensor time) to be put in order; 0 emits at
        once and drops late samples (counted ``backwards_time``)
    reboot_backstep_s : a vehicle time step back by more than this is a reboot, s
    gap_s : a sensor-time step larger than this marks the next sample FLAG_AFTER_GAP, s
    gnss_fallback : emit GLOBAL_POSITION_INT as ``gnss_fallback`` while no GPS_RAW_INT /
        GPS2_RAW has been seen from the source
    max_pending_raw : RAW_IMU samples held while the autopilot is unknown
    """

    def __init__(self, *, autopilot: str = "auto", raw_imu_scale: tuple[float, float] | None = None,
                 system_id: int | None = None, component_id: int | None = None,
                 accel_range_mps2: float = 16.0 * units.G,
                 gyro_range_rad_s: float = 2000.0 * units.DEG_PER_S,
                 clip_fraction: float = 15.5 / 16.0, reorder_window_s: float = 0.0,
                 reboot_backstep_s: float = 5.0, gap_s: float = 1.0, gnss_fallback: bool = True,
                 max_pending_raw: int = 2000):
        if autopilot not in ("auto", "ardupilot", "px4", "generic"):
            raise ValueError(f"autopilot must be 'auto', 'ardupilot', 'px4' or 'generic', "
                             f"got {autopilot!r}")
        if raw_imu_scale is not None:
            if len(raw_imu_scale) != 2 or not all(float(s) > 0 for s in raw_imu_scale):
                raise ValueError("raw_imu_scale must be (rad/s per count, m/s^2 per count), "
                                 "both positive")
            raw_imu_scale = (float(raw_imu_scale[0]), float(raw_imu_scale[1]))
        for name, v in (("accel_range_mps2", accel_range_mps2), ("gyro_range_rad_s", gyro_range_rad_s),
                        ("reboot_backstep_s", reboot_backstep_s), ("gap_s", gap_s)):
            if not v > 0:
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if not 0 < clip_fraction <= 1:
            raise ValueError(f"clip_fraction must be in (0, 1], got {clip_fraction!r}")
        if not reorder_window_s >= 0:
            raise ValueError(f"reorder_window_s must be >= 0, got {reorder_window_s!r}")
        self._autopilot_cfg = autopilot
        self.autopilot: str | None = None if autopilot == "auto" else autopilot
        self.raw_imu_scale = raw_imu_scale
        self._want_sys = system_id
        self._want_comp = component_id
        self.accel_clip = clip_fraction * accel_range_mps2
        self.gyro_clip = clip_fraction * gyro_range_rad_s
        self.window_ns = int(round(reorder_window_s * _NS_PER_S))
        self.gap_ns = int(round(gap_s * _NS_PER_S))
        self.gnss_fallback = gnss_fallback
        self.max_pending_raw = int(max_pending_raw)
        self._c = dict.fromkeys(COUNTER_NAMES, 0)
        self.message_counts: dict[str, int] = {}
        self.streams: dict[str, StreamInfo] = {}
        self._streams: dict[str, Stream] = {}
        self._clock = _Clock(int(round(reboot_backstep_s * _NS_PER_S)))
        self._src: tuple[int, int] | None = None
        self._seq: dict[tuple[int, int], int] = {}
        self._imu_by_instance: dict[int, Stream] = {}   # imu: the stream of each instance
        self._gnss_seen = False                         # gnss: a receiver message was seen
        self._gpa: dict[int, list[np.ndarray]] = {}     # dataflash: GPA rows per instance
        self.vehicle: dict = {"system_id": None, "component_id": None, "autopilot": self.autopilot,
                              "mav_type": None, "vibration_clipping": None}
        self._mav = mavlink2.MAVLink(None)   # parser for feed_bytes / feed_frame
        self._mav.robust_parsing = True
        self._boot_ms_types: dict[str, bool] = {"HEARTBEAT": False}

    # ------------------------------------------------------------------ public API
    @property
    def counters(self) -> dict[str, int]:
        """A copy of the fault and sample counters (see the package docstring)."""
        c = dict(self._c)
        c["reboots"] = self._clock.reboots
        c["clock_wraps"] = self._clock.wraps
        return c

    @property
    def reboots(self) -> int:
        """Vehicle reboots seen so far (its boot time went back)."""
        return self._clock.reboots

    @property
    def last_reboot(self) -> tuple[int, int, int] | None:
        """The latest reboot: (vehicle time before it, vehicle time after it, the sensor time
        the axis continues at) ns; None before any."""
        return self._clock.last_reboot

    def feed(self, msg, arrival_ns: int | None = None) -> None:
        """Take one pymavlink message object (MAVLink or BAD_DATA).

        Parameters
        ----------
        msg : a ``MAVLink_message`` from any pymavlink parser or mavutil connection
        arrival_ns : Unix ns when it arrived; default ``msg._timestamp`` (the tlog time or
            mavutil's receive time), else the wall clock now
        """
        if arrival_ns is None:
            arrival_ns = _arrival_of(msg)
        mtype = msg._type
        mc = self.message_counts
        mc[mtype] = mc.get(mtype, 0) + 1
        h = _HANDLERS.get(mtype)
        if mtype != "BAD_DATA":
            self._c["decoded"] += 1
            hdr = getattr(msg, "_header", None)
            if hdr is not None and msg._msgbuf is not None:
                key = (hdr.srcSystem, hdr.srcComponent)
                last = self._seq.get(key)
                if last is not None and hdr.seq != last:
                    self._c["lost_packets"] += (hdr.seq - last - 1) & 255
                self._seq[key] = hdr.seq
        if h is None:
            if mtype.startswith("UNKNOWN_"):
                self._c["unknown_types"] += 1
                return
            self._c["ignored"] += 1
            # other messages stamped with time_boot_ms keep the vehicle clock current (for the
            # untimed AHRS2/SIMSTATE); uint32 time_usec fields (SERVO_OUTPUT_RAW) would wrap
            has = self._boot_ms_types.get(mtype)
            if has is None:
                has = self._boot_ms_types[mtype] = "time_boot_ms" in getattr(msg, "_fieldnames", ())
            if has and self._src is not None and msg._header.srcSystem == self._src[0] and \
                    msg._header.srcComponent == self._src[1]:
                self._clock.boot_ms(msg.time_boot_ms, arrival_ns)
            return
        try:
            h(self, msg, arrival_ns)
        except _BadTime:
            self._c["bad_time"] += 1     # one packet's impossible time: that packet, not the link

    def feed_bytes(self, data: bytes, arrival_ns: int | None = None) -> int:
        """Parse raw MAVLink bytes (any split) and feed the messages; returns how many.

        Garbage between packets, bad CRCs and refused signatures are counted.
        """
        if arrival_ns is None:
            arrival_ns = time.time_ns()
        msgs = self._mav.parse_buffer(data) or ()
        for m in msgs:
            self.feed(m, arrival_ns)
        return len(msgs)

    def feed_frame(self, frame: bytes, arrival_ns: int) -> None:
        """Decode one complete MAVLink frame (as stored in a tlog) and feed it."""
        try:
            m = self._mav.decode(bytearray(frame))
        except mavlink2.MAVError as e:
            m = mavlink2.MAVLink_bad_data(bytearray(frame), e.message)
        self.feed(m, arrival_ns)

    def feed_dataflash(self, name: str, cols: dict[str, np.ndarray]) -> None:
        """Take a block of one DataFlash message type as columns (already multiplied).

        Parameters
        ----------
        name : message name (``IMU``, ``IMU2``, ``GPS``, ``GPA``, ``ATT``, ...)
        cols : column name -> array, as :func:`~imuflow.io.mavlink.files.iter_dataflash`
            yields them
        """
        dataflash.feed(self, name, cols)

    def drain(self, final: bool = False) -> dict[str, dict[str, np.ndarray]]:
        """Return the samples ready so far, per stream, and forget them.

        Parameters
        ----------
        final : flush everything (end of file or of the link): samples held by the reorder
            window are emitted and RAW_IMU still waiting for a HEARTBEAT is dropped and
            counted ``unconvertible``

        Returns
        -------
        ``{stream_name: batch}`` for streams with samples; the batch keys are listed in the
        package docstring. Times within a stream strictly increase, across drains too.
        """
        out = {}
        for name, s in self._streams.items():
            if s.rows:
                if s.has_raw and self.autopilot is None and not final and \
                        len(s.rows) < self.max_pending_raw:
                    continue  # wait for a HEARTBEAT to say how to read RAW_IMU
                self._convert(s)
            b = self._release(s, final)
            if b is not None:
                out[name] = b
        return out

    # ------------------------------------------------------------------ for the family modules
    def _accept(self, msg) -> bool:
        """Whether ``msg`` is from the followed source (locking onto the first one)."""
        hdr = msg._header
        key = (hdr.srcSystem, hdr.srcComponent)
        if key == self._src:
            return True
        if self._src is None:
            if (self._want_sys is not None and hdr.srcSystem != self._want_sys) or \
                    (self._want_comp is not None and hdr.srcComponent != self._want_comp):
                self._c["other_source"] += 1
                return False
            self._src = key
            self.vehicle["system_id"], self.vehicle["component_id"] = key
            return True
        self._c["other_source"] += 1
        return False

    def _time_us(self, us: int, arr: int, recent: bool = True) -> tuple[int, str]:
        """Sensor time ns and clock name of a ``time_usec`` (Unix or since boot);
        :class:`_BadTime` for one past the year 2200 (no clock: the message is dropped and
        counted ``bad_time``)."""
        if us > _MAX_US:
            raise _BadTime(us)
        if us >= _UNIX_US:
            return us * _NS_PER_US, "unix"
        return self._clock.boot_us(us, arr, recent), "boot"

    def _stream(self, name: str, kind: str, source: str, instance: int, **info) -> Stream:
        """The stream ``name``, made with these :class:`StreamInfo` fields if it is new."""
        s = self._streams.get(name)
        if s is None:
            src = self._src or (None, None)
            sid = info.pop("sensor_id", None) or f"mavlink:{src[0]}:{source}"
            si = StreamInfo(name=name, kind=kind, source=source, instance=instance, sensor_id=sid,
                            system_id=src[0], component_id=src[1], **info)
            s = Stream(si)
            s.epoch = self._clock.epoch
            self._streams[name] = s
            self.streams[name] = si
        return s

    def _push(self, s: Stream, t: int, arr: int, flags: int, row: tuple) -> None:
        """Append one message's row to ``s`` (flagged if the vehicle rebooted since the last)."""
        if s.epoch != self._clock.epoch and s.info.clock == "boot":
            s.epoch = self._clock.epoch
            flags |= FLAG_REBOOT | FLAG_AFTER_GAP
        s.t.append(t)
        s.arr.append(arr)
        s.fl.append(flags)
        s.rows.append(row)

    def _drop(self, keep: np.ndarray, bad: np.ndarray, counter: str) -> None:
        """Clear ``keep`` where ``bad``, counting the samples newly dropped in ``counter``."""
        n = int(np.count_nonzero(bad & keep))
        if n:
            self._c[counter] += n
            keep &= ~bad

    # ------------------------------------------------------------------ messages of the core
    def _on_heartbeat(self, m, arr):
        if not is_vehicle_heartbeat(m):
            self._c["ignored"] += 1
            return
        if not self._accept(m):
            return
        if self._autopilot_cfg == "auto":
            self.autopilot = AUTOPILOTS.get(m.autopilot, "generic")
        self.vehicle["autopilot"] = self.autopilot
        self.vehicle["mav_type"] = m.type

    def _on_system_time(self, m, arr):
        if self._accept(m):
            self._clock.boot_ms(m.time_boot_ms, arr)

    def _on_vibration(self, m, arr):
        if self._accept(m):
            self.vehicle["vibration_clipping"] = (m.clipping_0, m.clipping_1, m.clipping_2)

    def _on_bad_data(self, m, arr):
        reason = m.reason or ""
        if reason == "Bad prefix":
            self._c["garbage_bytes"] += len(m.data)
        elif "CRC" in reason:
            self._c["bad_crc"] += 1
        elif "signature" in reason:
            self._c["signature_rejected"] += 1
        else:
            self._c["bad_data"] += 1

    # ------------------------------------------------------------------ batch assembly
    def _convert(self, s: Stream) -> None:
        t = np.array(s.t, np.int64)
        arr = np.array(s.arr, np.int64)
        fl = np.array(s.fl, np.uint32)
        v = np.array(s.rows, np.float64)
        s.t, s.arr, s.fl, s.rows = [], [], [], []
        s.has_raw = False
        keep = np.ones(len(t), bool)
        data = _CONVERTERS[s.kind](self, s, v, keep)
        data["flags"] |= fl
        data["t_ns"] = t
        data["arrival_ns"] = arr
        if not keep.all():
            data = {k: x[keep] for k, x in data.items()}
        if len(data["t_ns"]):
            mx = int(data["t_ns"].max())
            s.max_t = mx if s.max_t is None else max(s.max_t, mx)
            s.chunks.append(data)

    def _release(self, s: Stream, final: bool) -> dict | None:
        parts = ([s.held] if s.held is not None else []) + s.chunks
        s.chunks = []
        s.held = None
        if not parts:
            return None
        cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if len(parts) > 1 \
            else parts[0]
        t = cat["t_ns"]
        if len(t) > 1 and not (t[1:] >= t[:-1]).all():
            order = np.argsort(t, kind="stable")
            cat = {k: x[order] for k, x in cat.items()}
            t = cat["t_ns"]
        # keep the first of equal times (the held/earlier-arrived one: the sort is stable) and
        # only what is newer than the last emitted sample
        keep = np.concatenate([[True], t[1:] != t[:-1]])
        late = 0
        if s.last_t is not None:
            keep &= t > s.last_t
            late = int(np.count_nonzero(t < s.last_t))
        self._c["backwards_time"] += late
        self._c["duplicates"] += int(len(t) - np.count_nonzero(keep)) - late
        if final or self.window_ns == 0:
            rel = keep
            hold = None
        else:
            ref = s.max_t
            if s.info.clock == "boot" and self._clock.max_out is not None:
                ref = max(ref, self._clock.max_out)
            ready = t <= ref - self.window_ns
            rel = keep & ready
            hold = keep & ~ready
        if hold is not None and hold.any():
            s.held = {k: x[hold] for k, x in cat.items()}
        if not rel.any():
            return None
        out = {k: x[rel] for k, x in cat.items()}
        t = out["t_ns"]
        prev = s.last_t
        dt = np.diff(t) if prev is None else np.diff(np.concatenate([[prev], t]))
        gaps = dt > self.gap_ns
        if gaps.any():
            if prev is None:
                out["flags"][1:][gaps] |= FLAG_AFTER_GAP
            else:
                out["flags"][gaps] |= FLAG_AFTER_GAP
            self._c["gaps"] += int(np.count_nonzero(gaps))
        if len(dt):
            s.dts.extend(dt[-64:].tolist())
            med = float(np.median(np.fromiter(s.dts, float)))
            s.info.rate_hz = _NS_PER_S / med if med > 0 else 0.0
        s.last_t = int(t[-1])
        s.info.samples += len(t)
        self._c["samples_" + s.kind] += len(t)
        return out


# message type -> handler(decoder, message, arrival_ns); a type not here is counted "ignored"
_HANDLERS = {**imu.HANDLERS, **gnss.HANDLERS, **reference.HANDLERS,
             "HEARTBEAT": MavlinkDecoder._on_heartbeat,
             "SYSTEM_TIME": MavlinkDecoder._on_system_time,
             "VIBRATION": MavlinkDecoder._on_vibration,
             "BAD_DATA": MavlinkDecoder._on_bad_data}

# stream kind -> converter(decoder, stream, rows, keep) of the rows to SI batch columns
_CONVERTERS = {"imu": imu.convert, "gnss": gnss.convert, "reference": reference.convert}

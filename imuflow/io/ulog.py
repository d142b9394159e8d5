"""PX4 ULog flight logs read into the library's values: IMU, GNSS, magnetometer, the
autopilot's estimate and the simulator's truth, in SI.

ULog is the log format of every PX4 vehicle (PX4 User Guide, "ULog File Format"): a header, a
definitions section (the message formats, info, parameters) and a data section of uORB topic
samples, each stamped in microseconds since boot. pyulog (PX4/pyulog) parses it, appended
data and tagged log messages included; this module reads only the topics it converts
(``message_name_filter_list``) and turns them into

- ``imu`` (``imu1``, ``imu2``): :class:`~imuflow.imu.ImuSamples` per instance of the chosen
  IMU topic: ``sensor_combined`` (``gyro_rad``, ``accelerometer_m_s2``: the means over
  ``gyro_integral_dt``, at ``timestamp``), ``vehicle_imu`` (``delta_angle`` /
  ``delta_angle_dt``, ``delta_velocity`` / ``delta_velocity_dt``, at ``timestamp_sample``) or
  ``sensor_accel`` + ``sensor_gyro`` (the raw samples, accelerometer interpolated linearly to
  the gyro's times) or ``sensor_gyro_fifo`` + ``sensor_accel_fifo`` (the sensor's FIFO at its
  own rate, 1-8 kHz: up to 32 samples a message, ``x[i] * scale`` at ``timestamp_sample -
  (samples - 1 - i) * dt``, the last sample at ``timestamp_sample`` as PX4's drivers stamp
  it; a raw value at the int16 limit is clipped; accelerometer interpolated to the gyro's
  times); ``imu_topic: fastest`` takes the one with the highest sample rate; clipping bits from ``accelerometer_clipping`` / ``gyro_clipping`` /
  ``delta_velocity_clipping`` / ``delta_angle_clipping`` / ``clip_counter`` as
  ``SampleFlag.CLIPPED``, the first sample after a break of the sample clock
  (:func:`imuflow.dsp.timing.find_breaks`) as ``SampleFlag.AFTER_GAP``; the nominal rate is
  the median interval;
- ``gnss``: a fix table (:mod:`imuflow.msg.gnss`) of ``vehicle_gps_position`` (the receiver
  EKF2 uses), else ``sensor_gps``: ``alt_m`` the height above the ellipsoid (``alt_ellipsoid``
  where the log has it, else MSL, counted), accuracies ``eph``/``epv``/``s_variance_m_s``
  (PX4 states them as 1-sigma m and m/s despite the name of the last), no position without a
  fix (``fix_type`` < 2), extra columns ``alt_msl_m``, ``alt_ellipsoid_m``;
- ``rotor``: :class:`~imuflow.imu.RotorSpeed` of ``esc_status``: the mean of
  ``|esc[i].esc_rpm|`` / 60 over the ESCs reporting (``esc_count``, those online where
  ``esc_online_flags`` says), rev/s: the fundamental a dynamic notch follows;
- ``mag``: :class:`~imuflow.imu.MagSamples` of ``vehicle_magnetometer`` (what EKF2 uses),
  else ``sensor_mag``, gauss to tesla;
- ``reference``: EKF2's outputs as a :class:`~imuflow.ins.strapdown.NavSolution`;
  ``truth``: the SITL ground truth (the same topics with ``_groundtruth``). One row per sample
  of the position topic (``vehicle_global_position``, else ``vehicle_local_position`` whose
  x/y are turned into latitude/longitude about ``ref_lat``/``ref_lon`` with PX4's own
  azimuthal equidistant projection, ``lib/geo`` ``MapProjection::reproject``); the attitude
  (``q``, w first, body FRD to NED) is interpolated onto those times by slerp and, with the
  global position, the local velocity linearly. Altitudes PX4 gives above mean sea level
  (``alt``, ``ref_alt - z``) become ellipsoidal heights with the geoid undulation the GNSS
  receiver states (median of ``alt_ellipsoid - alt``), or NaN without one. What is undefined
  (no origin yet: ``xy_global`` / ``z_global`` false) is NaN; what PX4 marks not valid
  (``xy_valid`` ...) is kept and counted. An altitude that is exactly 0 in every row is a
  field nobody filled (PX4's SITL bridge with a simulator that sends none) and becomes NaN.

Field types are read from the log's own format section: latitude/longitude are 1e-7 degree
integers in older PX4 and double degrees in newer, altitudes integer mm or float m, and the
newer ``sensor_gps`` names (``latitude_deg``, ``altitude_msl_m``, ...) are understood. The time
of validity is ``timestamp_sample`` where a topic has it (and it is set), else ``timestamp``.
PX4 body axes are FRD and its local frame NED already: nothing is rotated.

A truncated file gives what it holds, and :class:`UlogRead` says at which byte it stopped;
pyulog's corruption recovery is reported; a file that is not a ULog is a :class:`UlogError`.
Memory: pyulog reads the whole file and keeps the selected topics as numpy arrays (about the
size of their share of the file); that is acceptable for the logs PX4 writes (tens to a few
hundred MB).
"""

from __future__ import annotations

import contextlib
import io
import os
import struct
from dataclasses import dataclass, field

import numpy as np

from imuflow import units
from imuflow.dsp.timing import find_breaks
from imuflow.errors import UserInputError
from imuflow.imu import ImuSamples, MagSamples, RotorSpeed
from imuflow.ins.strapdown import NavSolution
from imuflow.msg.flags import SampleFlag

__all__ = ["UlogError", "UlogRead", "TopicInfo", "read_ulog", "check_ulog_file", "IMU_TOPICS",
           "IMU_OUTPUTS", "px4_reproject"]

MAGIC = b"ULog\x01\x12\x35"
"""The first 7 bytes of every ULog file (then the version byte and the start time)."""
HEADER_SIZE = 16

IMU_TOPICS = ("sensor_combined", "vehicle_imu", "sensor_accel+sensor_gyro",
              "sensor_gyro_fifo+sensor_accel_fifo")
"""The IMU topics ``imu_topic`` may name (besides ``auto`` and ``fastest``)."""
AUTO_TOPICS = IMU_TOPICS[:3]
"""What ``auto`` chooses among (the FIFO only when asked: ``fastest`` or by name)."""
FIFO_INT16_LIMIT = 32767
"""A FIFO sample whose raw value reaches the int16 range is at the sensor's range: clipped."""
ESC_TOPIC = "esc_status"
IMU_OUTPUTS = ("imu", "imu1", "imu2")
GNSS_TOPICS = ("vehicle_gps_position", "sensor_gps")
MAG_TOPICS = ("vehicle_magnetometer", "sensor_mag")
NAV_TOPICS = ("vehicle_attitude", "vehicle_global_position", "vehicle_local_position")
TRUTH_SUFFIX = "_groundtruth"

RELATIVE_TIMESTAMP_INVALID = 0x7FFFFFFF
"""``sensor_combined.accelerometer_timestamp_relative`` of invalid accelerometer data (PX4)."""
EARTH_RADIUS_M = 6371000.0
"""PX4's ``CONSTANTS_RADIUS_OF_EARTH``, m: the sphere of its local projection."""
_CLIPPED = np.uint32(SampleFlag.CLIPPED)
_AFTER_GAP = np.uint32(SampleFlag.AFTER_GAP)


class UlogError(UserInputError):
    """A file that is not a ULog, or that pyulog cannot read at all."""


@dataclass
class TopicInfo:
    """One topic instance read from the log: samples and the sensor-time span, ns."""

    name: str
    multi_id: int
    count: int
    t_first_ns: int
    t_last_ns: int

    @property
    def label(self) -> str:
        return f"{self.name}[{self.multi_id}]"


@dataclass
class UlogRead:
    """What :func:`read_ulog` read (module docstring for the conversions).

    Attributes
    ----------
    path : str
    file_size : int
        Bytes.
    imu : dict[str, ImuSamples]
        ``imu``, ``imu1``, ``imu2`` (those the log has).
    gnss : dict or None
        Fix table with ``sensor_id``.
    mag : MagSamples or None
    rotor : RotorSpeed or None
        ``esc_status`` as rotor speed, rev/s.
    rates_hz : dict[str, float]
        The sample rate of each IMU topic the log has (instance 0, FIFO samples counted one by
        one), Hz: what ``fastest`` chose from.
    reference, truth : NavSolution or None
    source_of : dict[str, str]
        Output -> the topics it came from (``"sensor_combined[0]"``).
    topics : list[TopicInfo]
        Every topic instance read (only those this module converts are read).
    unused : list[str]
        Topics read but not published (another IMU topic, a second receiver, ...).
    messages : list[tuple[int, str]]
        PX4's own log messages (plain and tagged): sensor time ns, ``"[LEVEL] text"``.
    counters : dict[str, int]
        What was marked or converted with an assumption (``imu_clipped``, ``gnss_no_fix``, ...).
    warnings : list[str]
        What a user should know about the data (sentences).
    complete : bool
        False when the file ends inside a message (cut short).
    stopped_at_byte : int or None
        Where the incomplete last message starts (``complete`` False).
    corrupt : bool
        pyulog found corrupt data and resynchronised.
    system : str
        ``"PX4 v1.13.0 (development) on PX4_SITL"`` from the info section.
    appended, tagged : bool
        The log has appended data / tagged log messages.
    dropouts : tuple[int, int]
        The logger's own dropouts: count and total ms.
    """

    path: str
    file_size: int
    imu: dict = field(default_factory=dict)
    gnss: dict | None = None
    mag: MagSamples | None = None
    rotor: RotorSpeed | None = None
    reference: NavSolution | None = None
    truth: NavSolution | None = None
    source_of: dict = field(default_factory=dict)
    topics: list = field(default_factory=list)
    unused: list = field(default_factory=list)
    messages: list = field(default_factory=list)
    counters: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    complete: bool = True
    stopped_at_byte: int | None = None
    corrupt: bool = False
    system: str = "PX4"
    appended: bool = False
    tagged: bool = False
    dropouts: tuple = (0, 0)
    rates_hz: dict = field(default_factory=dict)

    def outputs(self) -> dict:
        """Output name -> value, for the outputs the log has."""
        out = dict(self.imu)
        for name in ("gnss", "mag", "rotor", "reference", "truth"):
            value = getattr(self, name)
            if value is not None and len(_times(value)):
                out[name] = value
        return out

    @property
    def span_ns(self) -> tuple[int, int] | None:
        """First and last sensor time of the outputs, ns (None when there is nothing)."""
        ts = [_times(v) for v in self.outputs().values()]
        ts = [t for t in ts if len(t)]
        if not ts:
            return None
        return int(min(t[0] for t in ts)), int(max(t[-1] for t in ts))

    def count(self, name: str, k: int = 1) -> None:
        self.counters[name] = self.counters.get(name, 0) + int(k)

    def describe(self) -> list[str]:
        """What the log holds and what each output gets (the form of ReplayPlan.describe)."""
        span = self.span_ns
        when = (f"{(span[1] - span[0]) / 1e9:.1f} s of sensor time ({span[0] / 1e9:.2f}-"
                f"{span[1] / 1e9:.2f} s since boot)" if span else "no data")
        kinds = [k for k, on in (("appended data", self.appended), ("tagged log messages",
                                                                     self.tagged)) if on]
        state = ("complete" if self.complete else
                 f"cut short: the last message, from byte {self.stopped_at_byte}, is incomplete")
        lines = [f"{self.path}: {self.system}, {self.file_size} bytes, {when}; "
                 + "; ".join(kinds + [state])]
        for out, value in self.outputs().items():
            n = len(_times(value))
            rate = _rate_hz(value["t_ns"]) if out == "gnss" else getattr(value, "rate_hz", 0.0)
            what = {"gnss": "fixes", "reference": "rows", "truth": "rows"}.get(out, "samples")
            lines.append(f"  {out:<9} <- {self.source_of[out]} ({n} {what}"
                         + (f", {rate:.1f} Hz" if rate else "") + ")")
        if self.rates_hz:
            lines.append("  IMU topics: " + ", ".join(f"{t} {hz:.1f} Hz"
                                                      for t, hz in self.rates_hz.items()))
        if self.unused:
            count = {t.label: t.count for t in self.topics}
            lines.append("  not published: " + ", ".join(f"{u} ({count[u]})" if u in count else u
                                                         for u in self.unused))
        lines += [f"  warning: {w}" for w in self.warnings]
        return lines


def check_ulog_file(path: str) -> None:
    """Raise :class:`UlogError` unless ``path`` is a readable file that starts as a ULog."""
    if not os.path.exists(path):
        raise UlogError(f"{path}: no such file (expected a PX4 ULog .ulg)")
    if not os.path.isfile(path):
        raise UlogError(f"{path}: not a file (expected a PX4 ULog .ulg)")
    try:
        with open(path, "rb") as f:
            head = f.read(HEADER_SIZE)
    except OSError as e:
        raise UlogError(f"{path}: cannot read it ({e.strerror})") from None
    if len(head) < HEADER_SIZE or head[:len(MAGIC)] != MAGIC:
        if MAGIC.startswith(head[:len(MAGIC)]) and len(head) < HEADER_SIZE:
            what = f"its {len(head)} bytes are fewer than the 16 of a ULog header"
        else:
            what = f"it starts with {head[:8]!r}, not the ULog magic {MAGIC!r}"
        raise UlogError(f"{path}: not a PX4 ULog file ({what}); expected a .ulg written by "
                        "PX4's logger")


class _Runaway(Exception):
    """pyulog keeps re-reading a damaged file (see :class:`_Tracking`); ``args[0]`` is where."""


class _Tracking:
    """The file as pyulog reads it, noting where a read came up short: pyulog stops quietly
    at a message cut by the end of the file, and this tells a cut file from a complete one.

    pyulog reads each message as a 3-byte header (size, type) then its payload; an empty
    read in place of a header is the end of the file, any other short read a cut."""

    def __init__(self, path):
        self._f = open(path, "rb")   # noqa: SIM115 (closed by pyulog through close())
        self._pos = 0                # kept here: the file's own tell() costs a system call
        self.short_at: int | None = None
        self._payload_of: int | None = None   # offset of the header whose payload is next
        # pyulog resynchronises on damage one byte at a time, re-reading a whole message
        # (up to 64 kB) per step: on a damaged definitions section that is hours; a healthy
        # read reads each byte about once
        self._budget = 8 * os.path.getsize(path) + (1 << 20)

    def read(self, n=-1):
        pos = self._pos
        data = self._f.read(n)
        self._pos += len(data)
        self._budget -= len(data) + 64
        if self._budget < 0:
            raise _Runaway(pos)
        if n is not None and n > 0 and len(data) < n and self.short_at is None:
            if self._payload_of is not None:
                self.short_at = self._payload_of
            elif data:
                self.short_at = pos
        if self._payload_of is None and n == 3 and len(data) == 3:
            self._payload_of = pos
        else:
            self._payload_of = None
        return data

    def seek(self, *args):
        self._payload_of = None
        self._pos = self._f.seek(*args)
        return self._pos

    def tell(self):
        return self._pos

    def close(self):
        self._f.close()


def _topics_to_read(imu_topic: str) -> list[str]:
    if imu_topic in ("auto", "fastest"):
        imu = sorted({n for t in (AUTO_TOPICS if imu_topic == "auto" else IMU_TOPICS)
                      for n in t.split("+")})
    else:
        imu = imu_topic.split("+")
    nav = list(NAV_TOPICS) + [t + TRUTH_SUFFIX for t in NAV_TOPICS]
    return imu + list(GNSS_TOPICS) + list(MAG_TOPICS) + [ESC_TOPIC] + nav


def read_ulog(path: str, imu_topic: str = "auto") -> UlogRead:
    """Read a PX4 ULog into library values (see the module docstring).

    Parameters
    ----------
    path : str
        The ``.ulg`` file.
    imu_topic : {"auto", "fastest", "sensor_combined", "vehicle_imu", "sensor_accel+sensor_gyro", "sensor_gyro_fifo+sensor_accel_fifo"}
        Where the IMU outputs come from; ``auto``: the one of the first three with the most
        samples in instance 0 (``sensor_combined`` before the others on a tie); ``fastest``:
        the one with the highest sample rate in instance 0 (the FIFO's own rate).

    Returns
    -------
    UlogRead

    Raises
    ------
    UlogError
        The file is missing, not a ULog, or pyulog cannot parse even its header.
    """
    from pyulog import ULog
    from pyulog.exceptions import ULogException

    if imu_topic not in ("auto", "fastest") and imu_topic not in IMU_TOPICS:
        raise ValueError(f"imu_topic {imu_topic!r}; accepted: auto, fastest, "
                         f"{', '.join(IMU_TOPICS)}")
    check_ulog_file(path)
    tracked = _Tracking(path)
    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed):   # pyulog prints its corruption notices
            log = ULog(tracked, _topics_to_read(imu_topic))
    except (ULogException, struct.error, ValueError, IndexError, KeyError, OverflowError,
            OSError) as e:   # OSError: pyulog seeks before the start on a damaged header
        raise UlogError(f"{path}: pyulog cannot read this ULog ({type(e).__name__}: {e})") from None
    except _Runaway as e:
        raise UlogError(f"{path}: damaged at about byte {e.args[0]}: pyulog cannot find the next "
                        f"valid message (it re-read the file many times over); the file is not "
                        f"readable as a ULog") from None
    finally:
        tracked.close()
    r = UlogRead(path, os.path.getsize(path))
    r.system = _system(log)
    r.appended = bool(log.has_data_appended)
    r.tagged = bool(log.logged_messages_tagged)
    r.corrupt = bool(log.file_corruption)
    if tracked.short_at is not None:
        r.complete, r.stopped_at_byte = False, int(tracked.short_at)
        read = (f"data read up to sensor time {log.last_timestamp / 1e6:.3f} s" if log.data_list
                else "no data before it")
        r.warnings.append(f"the file is cut short: it ends inside a message at byte "
                          f"{tracked.short_at} of {r.file_size}; {read}")
    if r.corrupt:
        notes = " ".join(line.strip() for line in printed.getvalue().splitlines() if line.strip())
        r.warnings.append("pyulog found corrupt data and skipped to the next valid message"
                          + (f" ({notes})" if notes else ""))
    data = _by_instance(r, log.data_list)
    for (name, mid), d in sorted(data.items()):
        t = d.data.get("timestamp")
        if t is None or not len(t):
            r.warnings.append(f"{name}[{mid}]: no timestamp field (a damaged format "
                              f"definition): topic not read")
            r.count("unreadable_topics")
            del data[(name, mid)]
            continue
        r.topics.append(TopicInfo(name, mid, len(t), int(t[0]) * units.US, int(t[-1]) * units.US))
    _guarded(r, "IMU", _read_imu, r, data, imu_topic)
    _guarded(r, "GNSS", _read_gnss, r, data)
    _guarded(r, "magnetometer", _read_mag, r, data)
    _guarded(r, "rotor", _read_rotor, r, data)
    undulation = _undulation(r.gnss)
    for out, suffix in (("reference", ""), ("truth", TRUTH_SUFFIX)):
        sol, source = _guarded(r, out, _navigation, r, data, suffix, undulation, out) or (None, None)
        if sol is not None:
            setattr(r, out, sol)
            r.source_of[out] = source
    _read_messages(r, log)
    return r


def _guarded(r: UlogRead, what: str, read, *args):
    """``read(*args)``; a field its topic's format lacks (a damaged or unknown definition)
    costs that output, warned and counted, not the file."""
    try:
        return read(*args)
    except KeyError as e:
        r.warnings.append(f"{what}: field {e.args[0]!r} is not in its topic's format (a damaged "
                          f"or unknown definition): not read")
        r.count("unreadable_outputs")
        return None


class _Joined:
    """One topic instance whose samples pyulog returned in several parts (a log with data
    appended after its writer started over: each part subscribes anew)."""

    def __init__(self, parts):
        self.name, self.multi_id = parts[0].name, parts[0].multi_id
        self.field_data = parts[0].field_data
        keys = [k for k in parts[0].data if all(k in p.data for p in parts)]
        self.data = {k: np.concatenate([p.data[k] for p in parts]) for k in keys}


def _by_instance(r: UlogRead, data_list) -> dict:
    """``(name, multi_id) -> dataset``, the parts of an appended log joined in file order
    (pyulog lists them in that order)."""
    parts: dict = {}
    for d in data_list:
        parts.setdefault((d.name, d.multi_id), []).append(d)
    out = {}
    for key, ps in parts.items():
        out[key] = ps[0] if len(ps) == 1 else _Joined(ps)
        if len(ps) > 1:
            r.count("topic_parts_joined", len(ps) - 1)
    return out


# -- fields -------------------------------------------------------------------------------

def _has(d, name: str) -> bool:
    return name in d.data


def _type(d, name: str) -> str:
    t = next((f.type_str for f in d.field_data if f.field_name == name), None)
    if t is None:
        raise KeyError(name)
    return t


def _f(d, name: str) -> np.ndarray:
    return np.array(d.data[name], dtype=np.float64)   # a copy: NaN is written into some


def _vec(d, base: str) -> np.ndarray:
    return np.column_stack([_f(d, f"{base}[{i}]") for i in range(3)])


def _xyz(d) -> np.ndarray:
    return np.column_stack([_f(d, k) for k in "xyz"])


def _is_int(d, name: str) -> bool:
    return not _type(d, name).startswith(("float", "double"))


def _first(d, *names) -> str | None:
    return next((n for n in names if _has(d, n)), None)


def _scaled(d, names, int_unit) -> np.ndarray | None:
    """The first of the fields ``names`` the topic has, in the library's unit: times
    ``int_unit`` when the log stores it as an integer (older PX4), as stored when a float."""
    name = _first(d, *names)
    if name is None:
        return None
    v = _f(d, name)
    return v * int_unit if _is_int(d, name) else v


def _degrees(d, *names) -> np.ndarray | None:
    """Latitude/longitude, deg: 1e-7 degree integers (older PX4) or degrees."""
    return _scaled(d, names, units.DEG_E7_TO_DEG)


def _metres(d, *names) -> np.ndarray | None:
    """Altitude, m: integer mm (older PX4) or float m."""
    return _scaled(d, names, units.MM)


def _time_ns(d) -> np.ndarray:
    """Time of validity, ns: ``timestamp_sample`` where the topic has it and it is set."""
    t = np.asarray(d.data["timestamp"], dtype=np.int64)
    if _has(d, "timestamp_sample"):
        ts = np.asarray(d.data["timestamp_sample"], dtype=np.int64)
        t = np.where(ts > 0, ts, t)
    return t * units.US


def _times(value) -> np.ndarray:
    return value["t_ns"] if isinstance(value, dict) else value.t_ns


def _rate_hz(t_ns: np.ndarray) -> float:
    dt = np.diff(t_ns)
    dt = dt[dt > 0]
    return float(1e9 / np.median(dt)) if dt.size else 0.0


def _in_order(r: UlogRead, label: str, t_ns: np.ndarray) -> np.ndarray:
    """The order that sorts ``t_ns`` (stable); times going backwards are counted and warned
    about (a batch source must cut the stream by time)."""
    back = int(np.count_nonzero(np.diff(t_ns) < 0))
    if not back:
        return np.arange(len(t_ns))
    r.count(f"time_backwards_{label}", back)
    r.warnings.append(f"{label}: sensor time goes backwards {back} times; samples put in time "
                      "order")
    return np.argsort(t_ns, kind="stable")


# -- IMU ----------------------------------------------------------------------------------

def _instances(data: dict, name: str) -> list:
    return [d for (n, _), d in sorted(data.items()) if n == name]


def _fifo_samples(d) -> int:
    return int(np.sum(np.asarray(d.data["samples"], dtype=np.int64))) if _has(d, "samples") else 0


def _topic_rate_hz(d) -> float:
    """Sample rate of one topic instance, Hz: a FIFO's from its sample interval ``dt`` (us),
    any other's from the median interval of its times."""
    if d.name.endswith("_fifo") and _has(d, "dt"):
        dt = np.asarray(d.data["dt"], dtype=np.float64)
        dt = dt[dt > 0]
        return float(1e6 / np.median(dt)) if dt.size else 0.0
    return _rate_hz(np.sort(_time_ns(d)))


def _choose_imu(r: UlogRead, data: dict, imu_topic: str) -> str | None:
    def n(name):
        d = data.get((name, 0))
        if d is None:
            return 0
        return _fifo_samples(d) if name.endswith("_fifo") else len(d.data["timestamp"])

    counts = {t: min(n(part) for part in t.split("+")) for t in IMU_TOPICS}
    for t in IMU_TOPICS:
        if counts[t]:       # a pair is sent at its gyro's times
            gyro = next(part for part in t.split("+") if "accel" not in part)
            r.rates_hz[t] = _topic_rate_hz(data[(gyro, 0)])
    if imu_topic == "fastest":
        have = [t for t in IMU_TOPICS if counts[t] and r.rates_hz.get(t, 0) > 0]
        return max(have, key=lambda k: (r.rates_hz[k], -IMU_TOPICS.index(k))) if have else None
    if imu_topic != "auto":
        return imu_topic if counts[imu_topic] else None
    best = max(AUTO_TOPICS, key=lambda k: (counts[k], -AUTO_TOPICS.index(k)))
    return best if counts[best] else None


def _read_imu(r: UlogRead, data: dict, imu_topic: str) -> None:
    chosen = _choose_imu(r, data, imu_topic)
    if chosen is None:
        which = "no IMU topic" if imu_topic in ("auto", "fastest") else f"no {imu_topic} data"
        r.warnings.append(f"{which} in the log (looked for {', '.join(IMU_TOPICS)})")
        return
    if "+" in chosen:
        gname, aname = sorted(chosen.split("+"), key=lambda k: "gyro" not in k)
        gyros = _instances(data, gname)
        accels = {d.multi_id: d for d in _instances(data, aname)}
        pairs = [(g, accels[g.multi_id]) for g in gyros if g.multi_id in accels]
        made = [(f"{aname}[{a.multi_id}]+{gname}[{g.multi_id}]",
                 f"ulog:{chosen}:{g.multi_id}", g, a) for g, a in pairs]
    else:
        made = [(f"{chosen}[{d.multi_id}]", f"ulog:{chosen}:{d.multi_id}", d, None)
                for d in _instances(data, chosen)]
    for k, (label, sensor_id, d, accel) in enumerate(made):
        if k >= len(IMU_OUTPUTS):
            r.unused.append(label)
            continue
        out = IMU_OUTPUTS[k]
        if chosen == "sensor_combined":
            t, gyro, acc, flags, integ = _sensor_combined(r, d, out)
        elif chosen == "vehicle_imu":
            t, gyro, acc, flags, integ = _vehicle_imu(r, d, out)
        elif chosen == "sensor_accel+sensor_gyro":
            t, gyro, acc, flags, integ = _raw_pair(r, d, accel, out)
        else:
            t, gyro, acc, flags, integ = _fifo_pair(r, d, accel, out)
        order = _in_order(r, label, t)
        t, gyro, acc, flags = t[order], gyro[order], acc[order], flags[order]
        rate = _rate_hz(t)
        brk, _ = find_breaks(t, rate or None)
        flags[brk] |= _AFTER_GAP
        if brk.size:
            r.count(f"{out}_breaks", brk.size)
        if integ is not None:
            _coverage(r, label, t, integ[order])
        clipped = int(np.count_nonzero(flags & _CLIPPED))
        if clipped:
            r.count(f"{out}_clipped", clipped)
            r.warnings.append(f"{label}: {clipped} samples clipped (at the sensor's range)")
        r.imu[out] = ImuSamples(t, gyro, acc, rate, sensor_id, "FRD", flags=flags)
        r.source_of[out] = label
    for name in ("sensor_combined", "vehicle_imu", "sensor_accel", "sensor_gyro",
                 "sensor_gyro_fifo", "sensor_accel_fifo"):
        if name not in chosen.split("+"):
            r.unused += [f"{name}[{d.multi_id}]" for d in _instances(data, name)]


def _clip_bits(d, *names) -> np.ndarray:
    n = len(d.data["timestamp"])
    bits = np.zeros(n, dtype=bool)
    for name in names:
        if _has(d, name):
            bits |= np.asarray(d.data[name]) != 0
    return bits.astype(np.uint32) * _CLIPPED


def _sensor_combined(r, d, out):
    """sensor_combined: the means over the integration interval ending at ``timestamp``."""
    t = np.asarray(d.data["timestamp"], dtype=np.int64) * units.US
    gyro, accel = _vec(d, "gyro_rad"), _vec(d, "accelerometer_m_s2")
    if _has(d, "accelerometer_timestamp_relative"):
        rel = np.asarray(d.data["accelerometer_timestamp_relative"], dtype=np.int64)
        invalid = rel == RELATIVE_TIMESTAMP_INVALID
        if invalid.any():
            accel[invalid] = np.nan
            r.count(f"{out}_accel_invalid", int(invalid.sum()))
            r.warnings.append(f"sensor_combined: accelerometer marked invalid in "
                              f"{int(invalid.sum())} samples (accelerometer_timestamp_relative);"
                              " accel set to NaN")
        off = np.abs(rel[~invalid])
        if off.size and off.max() > 0:
            # PX4 pairs each gyro sample with the latest accelerometer one; the imuflow sample
            # carries the gyro's time
            r.count(f"{out}_accel_time_offset", int(np.count_nonzero(off)))
    flags = _clip_bits(d, "accelerometer_clipping", "gyro_clipping")
    integ = (np.asarray(d.data["gyro_integral_dt"], dtype=np.int64) * units.US
             if _has(d, "gyro_integral_dt") else None)
    return t, gyro, accel, flags, integ


def _per_second(r, delta, dt_us, label, out):
    dt = np.asarray(dt_us, dtype=np.float64) * 1e-6
    bad = dt <= 0
    if bad.any():
        r.count(f"{out}_zero_dt", int(bad.sum()))
        r.warnings.append(f"{label}: {int(bad.sum())} samples with a zero integration "
                          "interval; NaN")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(bad[:, None], np.nan, delta / dt[:, None])


def _vehicle_imu(r, d, out):
    """vehicle_imu: angle and velocity increments over ``delta_*_dt`` (us) ending at
    ``timestamp_sample``, as mean rate and mean specific force."""
    t = _time_ns(d)
    label = f"vehicle_imu[{d.multi_id}]"
    gyro = _per_second(r, _vec(d, "delta_angle"), d.data["delta_angle_dt"], label, out)
    accel = _per_second(r, _vec(d, "delta_velocity"), d.data["delta_velocity_dt"], label, out)
    flags = _clip_bits(d, "delta_velocity_clipping", "delta_angle_clipping")
    integ = np.asarray(d.data["delta_angle_dt"], dtype=np.int64) * units.US
    return t, gyro, accel, flags, integ


def _raw_pair(r, g, a, out):
    """sensor_gyro samples with the sensor_accel of the same instance interpolated linearly to
    their times (NaN outside the accelerometer's span or across a gap of its samples)."""
    t = _time_ns(g)
    ta = _time_ns(a)
    order = np.argsort(ta, kind="stable")
    ta, acc = ta[order], _xyz(a)[order]
    accel = np.column_stack([np.interp(t, ta, acc[:, i]) for i in range(3)])
    j = np.clip(np.searchsorted(ta, t), 1, max(len(ta) - 1, 1))
    span = ta[j] - ta[j - 1] if len(ta) > 1 else np.zeros(len(t), np.int64)
    period = np.median(np.diff(ta)) if len(ta) > 1 else 0
    far = (t < ta[0]) | (t > ta[-1]) | (span > 2 * period)
    accel[far] = np.nan
    if far.any():
        r.count(f"{out}_accel_not_interpolated", int(far.sum()))
    if g.data.get("device_id") is not None and a.data.get("device_id") is not None:
        if not np.array_equal(np.unique(g.data["device_id"]), np.unique(a.data["device_id"])):
            r.warnings.append(f"sensor_gyro[{g.multi_id}] and sensor_accel[{a.multi_id}] are "
                              "different devices (device_id); paired by instance")
    clip = _clip_bits(a, *[f"clip_counter[{i}]" for i in range(3)])
    flags = clip[order][np.clip(np.searchsorted(ta, t), 0, len(ta) - 1)] if len(ta) else \
        np.zeros(len(t), np.uint32)
    return t, _xyz(g), accel, flags.copy(), None


def _fifo_unpack(d):
    """A FIFO topic's samples one by one: times (ns), values (m, 3) in SI and a clipped mask.

    Message k holds ``samples[k]`` samples ``x[i] * scale[k]`` (i < samples), ``dt[k]`` us
    apart, the last at ``timestamp_sample[k]`` (vectorised over (messages, 32))."""
    n = np.asarray(d.data["samples"], dtype=np.int64)
    width = sum(1 for f in d.field_data if f.field_name.startswith("x["))
    i = np.arange(width)
    keep = i[None, :] < n[:, None]
    t_last = _time_ns(d)
    dt_ns = np.asarray(d.data["dt"], dtype=np.float64) * 1e3
    t = t_last[:, None] - np.rint((n[:, None] - 1 - i[None, :]) * dt_ns[:, None]).astype(np.int64)
    raw = np.stack([np.column_stack([np.asarray(d.data[f"{a}[{k}]"], dtype=np.float64)
                                     for k in range(width)]) for a in "xyz"], axis=-1)
    scale = np.asarray(d.data["scale"], dtype=np.float64)
    values = raw * scale[:, None, None]
    clipped = np.any(np.abs(raw) >= FIFO_INT16_LIMIT, axis=-1)
    return t[keep], values[keep], clipped[keep]


def _fifo_pair(r, g, a, out):
    """sensor_gyro_fifo samples with the sensor_accel_fifo samples of the same instance
    interpolated linearly to their times (NaN outside its span or across a gap)."""
    t, gyro, gclip = _fifo_unpack(g)
    ta, acc, aclip = _fifo_unpack(a)
    order = np.argsort(ta, kind="stable")
    ta, acc, aclip = ta[order], acc[order], aclip[order]
    accel = np.column_stack([np.interp(t, ta, acc[:, i]) for i in range(3)])
    if len(ta) > 1:
        j = np.clip(np.searchsorted(ta, t), 1, len(ta) - 1)
        far = (t < ta[0]) | (t > ta[-1]) | (ta[j] - ta[j - 1] > 2 * np.median(np.diff(ta)))
    else:
        far = np.ones(len(t), bool)
    accel[far] = np.nan
    if far.any():
        r.count(f"{out}_accel_not_interpolated", int(far.sum()))
    near = np.clip(np.searchsorted(ta, t), 0, max(len(ta) - 1, 0))
    clip = gclip | (aclip[near] if len(ta) else False)
    return t, gyro, accel, clip.astype(np.uint32) * _CLIPPED, None


def _coverage(r: UlogRead, label: str, t_ns: np.ndarray, integ_ns: np.ndarray) -> None:
    """Count samples whose integration interval covers less than the time since the previous
    sample: samples were dropped before them (the logger's rate limit or a data loss)."""
    dt = np.diff(t_ns)
    short = dt > 1.5 * integ_ns[1:]
    n = int(np.count_nonzero(short))
    if not n:
        return
    r.count(f"intervals_not_covered_{label}", n)
    cover = float(np.sum(np.minimum(integ_ns[1:], dt)) / max(np.sum(dt), 1))
    r.warnings.append(f"{label}: {n} of {len(dt)} intervals are longer than their sample's "
                      f"integration time (samples dropped by the logger); the samples cover "
                      f"{100 * cover:.0f}% of the time, and a mechanization spreads each over "
                      "its whole interval")


# -- GNSS and magnetometer ------------------------------------------------------------------

def _first_instance(r: UlogRead, data: dict, topics) -> tuple:
    """The first instance of the first of ``topics`` the log has, its label and its times
    in order (None when it has none); the other instances are listed as not published."""
    cands = [d for name in topics for d in _instances(data, name)]
    if not cands:
        return None, "", None, None
    d = cands[0]
    label = f"{d.name}[{d.multi_id}]"
    r.unused += [f"{c.name}[{c.multi_id}]" for c in cands[1:]]
    t = _time_ns(d)
    return d, label, t, _in_order(r, label, t)


def _read_gnss(r: UlogRead, data: dict) -> None:
    d, label, t, order = _first_instance(r, data, GNSS_TOPICS)
    if d is None:
        return
    n = len(t)
    lat = _degrees(d, "lat", "latitude_deg")
    lon = _degrees(d, "lon", "longitude_deg")
    msl = _metres(d, "alt", "altitude_msl_m")
    ell = _metres(d, "alt_ellipsoid", "altitude_ellipsoid_m")
    nan = np.full(n, np.nan)
    msl = nan.copy() if msl is None else msl
    ell_known = np.zeros(n, bool) if ell is None else (ell != 0) | (msl == 0)
    ell = np.where(ell_known, ell if ell is not None else nan, np.nan)
    alt = np.where(ell_known, ell, msl)
    if not ell_known.all():
        k = int((~ell_known).sum())
        r.count("gnss_alt_msl", k)
        r.warnings.append(f"{label}: no ellipsoid height in {k} fixes; their alt_m is the MSL "
                          "altitude")
    fix = (np.asarray(d.data["fix_type"], dtype=np.int32) if _has(d, "fix_type")
           else np.full(n, 3, np.int32))
    nofix = fix < 2
    for col in (lat, lon, alt, msl, ell):
        col[nofix] = np.nan
    if nofix.any():
        r.count("gnss_no_fix", int(nofix.sum()))
    table = {"t_ns": t, "lat_deg": lat, "lon_deg": lon, "alt_m": alt, "alt_msl_m": msl,
             "alt_ellipsoid_m": ell, "fix_type": fix}
    if all(_has(d, f"vel_{k}_m_s") for k in "ned"):
        vel = np.column_stack([_f(d, f"vel_{k}_m_s") for k in "ned"])
        if _has(d, "vel_ned_valid"):
            invalid = np.asarray(d.data["vel_ned_valid"]) == 0
            vel[invalid] = np.nan
            if invalid.any():
                r.count("gnss_velocity_not_valid", int(invalid.sum()))
        table["vel_ned"] = vel
    for col, name in (("h_acc_m", "eph"), ("v_acc_m", "epv"), ("s_acc_mps", "s_variance_m_s")):
        if _has(d, name):
            v = _f(d, name)
            table[col] = np.where(v > 0, v, np.nan)   # 0: not stated
    if _has(d, "satellites_used"):
        table["num_sats"] = np.asarray(d.data["satellites_used"], dtype=np.int32)
    table = {k: v[order] for k, v in table.items()}
    table["sensor_id"] = f"ulog:{d.name}:{d.multi_id}"
    r.gnss = table
    r.source_of["gnss"] = label


def _read_mag(r: UlogRead, data: dict) -> None:
    d, label, t, order = _first_instance(r, data, MAG_TOPICS)
    if d is None:
        return
    b = _vec(d, "magnetometer_ga") if d.name == "vehicle_magnetometer" else _xyz(d)
    t = t[order]
    r.mag = MagSamples(t, b[order] * units.GAUSS, _rate_hz(t), f"ulog:{d.name}:{d.multi_id}", "FRD")
    r.source_of["mag"] = label


def _read_rotor(r: UlogRead, data: dict) -> None:
    d = data.get((ESC_TOPIC, 0))
    if d is None:
        return
    label = f"{ESC_TOPIC}[0]"
    k = 0
    while _has(d, f"esc[{k}].esc_rpm"):
        k += 1
    if not k:
        r.warnings.append(f"{label}: no esc[i].esc_rpm field: no rotor speed")
        return
    t = _time_ns(d)
    rpm = np.abs(np.column_stack([_f(d, f"esc[{i}].esc_rpm") for i in range(k)]))
    count = (np.asarray(d.data["esc_count"], dtype=np.int64) if _has(d, "esc_count")
             else np.full(len(t), k))
    use = np.arange(k)[None, :] < count[:, None]
    if _has(d, "esc_online_flags"):
        online = np.asarray(d.data["esc_online_flags"], dtype=np.int64)
        if np.any(online):
            use &= ((online[:, None] >> np.arange(k)[None, :]) & 1) == 1
    n = use.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(n > 0, np.where(use, rpm, 0.0).sum(axis=1) / np.maximum(n, 1) / 60.0, np.nan)
    if (n == 0).any():
        r.count("rotor_no_esc", int((n == 0).sum()))
    order = _in_order(r, label, t)
    r.rotor = RotorSpeed(t[order], f[order], f"ulog:{ESC_TOPIC}:0")
    r.source_of["rotor"] = label


# -- navigation (EKF2's estimate, the simulator's truth) ------------------------------------

def _undulation(gnss: dict | None) -> float | None:
    """Geoid undulation at the site, m: median of the receiver's ellipsoid minus MSL height."""
    if gnss is None:
        return None
    n = gnss["alt_ellipsoid_m"] - gnss["alt_msl_m"]
    n = n[np.isfinite(n)]
    return float(np.median(n)) if n.size else None


def px4_reproject(x_m, y_m, ref_lat_deg, ref_lon_deg):
    """Latitude and longitude (deg) of local north/east offsets (m) about a reference point:
    PX4's azimuthal equidistant projection on a sphere of :data:`EARTH_RADIUS_M`
    (``lib/geo/geo.cpp``, ``MapProjection::reproject``), its local frame's exact inverse."""
    x = np.asarray(x_m, dtype=np.float64) / EARTH_RADIUS_M
    y = np.asarray(y_m, dtype=np.float64) / EARTH_RADIUS_M
    lat0, lon0 = np.radians(ref_lat_deg), np.radians(ref_lon_deg)
    c = np.hypot(x, y)
    sc, cc = np.sin(c), np.cos(c)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(c > 0, sc / c, 1.0)
        lat = np.arcsin(cc * np.sin(lat0) + x * ratio * np.cos(lat0))
        lon = lon0 + np.arctan2(y * sc, c * np.cos(lat0) * cc - x * np.sin(lat0) * sc)
    lon = np.where(c > 0, lon, lon0)
    return np.degrees(lat), np.degrees(lon)


def _flag(d, name, default=True) -> np.ndarray:
    n = len(d.data["timestamp"])
    return np.asarray(d.data[name]) != 0 if _has(d, name) else np.full(n, default)


def _unfilled(alt: np.ndarray) -> bool:
    """An altitude exactly 0 in every row: a field nobody filled, not a height."""
    return bool(alt.size) and bool(np.all(alt == 0))


def _navigation(r: UlogRead, data: dict, suffix: str, undulation, out: str):
    """EKF2's estimate (``suffix`` "") or the SITL truth (``_groundtruth``) as a NavSolution
    at the position topic's times (module docstring); None when the log has neither."""
    att = data.get(("vehicle_attitude" + suffix, 0))
    glob = data.get(("vehicle_global_position" + suffix, 0))
    loc = data.get(("vehicle_local_position" + suffix, 0))
    rows = glob or loc or att
    if rows is None:
        return None, ""
    used = [d for d in (glob, loc, att) if d is not None]
    label = " + ".join(f"{d.name}[{d.multi_id}]" for d in used)
    t = _time_ns(rows)
    n = len(t)
    lat, lon, alt = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    msl = None
    if glob is not None:
        lat, lon = _degrees(glob, "lat"), _degrees(glob, "lon")
        ell = _metres(glob, "alt_ellipsoid")
        if ell is not None and not _unfilled(ell):
            alt = ell
        else:
            msl = _metres(glob, "alt")
    elif loc is not None:
        ref_lat, ref_lon = _f(loc, "ref_lat"), _f(loc, "ref_lon")
        origin = _flag(loc, "xy_global", default=False) if _has(loc, "xy_global") else \
            np.asarray(loc.data["ref_timestamp"]) > 0
        origin &= np.isfinite(ref_lat) & np.isfinite(ref_lon)
        lat, lon = px4_reproject(_f(loc, "x"), _f(loc, "y"), ref_lat, ref_lon)
        lat, lon = np.where(origin, lat, np.nan), np.where(origin, lon, np.nan)
        z_origin = _flag(loc, "z_global", default=False) if _has(loc, "z_global") else origin
        msl = np.where(z_origin, _f(loc, "ref_alt") - _f(loc, "z"), np.nan)
        if not origin.all():
            r.count(f"{out}_without_origin", int((~origin).sum()))
        valid = _flag(loc, "xy_valid")
        if (~valid & origin).any():
            r.count(f"{out}_xy_not_valid", int((~valid & origin).sum()))
    if msl is not None:
        if _unfilled(msl[np.isfinite(msl)]):
            r.warnings.append(f"{out} ({label}): altitude 0 in every row (not filled); no "
                              "altitude")
            alt = np.full(n, np.nan)
        elif undulation is None:
            if np.isfinite(msl).any():
                r.warnings.append(f"{out} ({label}): the altitude is above mean sea level and the "
                                  "GNSS states no ellipsoid height to convert it; no altitude")
            alt = np.full(n, np.nan)
        else:
            alt = msl + undulation
    vel = np.full((n, 3), np.nan)
    if loc is not None:
        v = np.column_stack([_f(loc, k) for k in ("vx", "vy", "vz")])
        vel = v if rows is loc else _interp_rows(t, _time_ns(loc), v)
        for flag, cols in (("v_xy_valid", "vxy"), ("v_z_valid", "vz")):
            bad = ~_flag(loc, flag)
            if bad.any():
                r.count(f"{out}_{cols}_not_valid", int(bad.sum()))
    quat = np.full((n, 4), np.nan)
    if att is not None:
        q = np.column_stack([_f(att, f"q[{i}]") for i in range(4)])
        quat = q if rows is att else _slerp(t, _time_ns(att), q)
    if not suffix:
        _warn_validity(r, out, label)
    order = _in_order(r, out, t)
    sol = NavSolution(t[order], np.radians(lat)[order], np.radians(lon)[order], alt[order],
                      vel[order], quat[order])
    return sol, label


def _warn_validity(r: UlogRead, out: str, label: str) -> None:
    c = r.counters
    parts = [f"{c[k]} rows {what}" for k, what in (
        (f"{out}_without_origin", "before EKF2 had a global origin (position NaN)"),
        (f"{out}_xy_not_valid", "with the horizontal position not valid (xy_valid false: "
                                "EKF2 not aided, the values kept)"),
        (f"{out}_vxy_not_valid", "with the horizontal velocity not valid (v_xy_valid false)"))
        if c.get(k)]
    if parts:
        r.warnings.append(f"{out} ({label}): " + "; ".join(parts))


def _interp_rows(t: np.ndarray, tp: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Columns of ``v`` at ``t`` (linear), NaN outside ``tp``'s span."""
    order = np.argsort(tp, kind="stable")
    tp, v = tp[order], v[order]
    out = np.column_stack([np.interp(t, tp, v[:, i]) for i in range(v.shape[1])])
    out[(t < tp[0]) | (t > tp[-1])] = np.nan
    return out


def _slerp(t: np.ndarray, tp: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Quaternions [w, x, y, z] at ``t`` by spherical linear interpolation between the samples
    ``q`` at ``tp`` (scipy); NaN outside their span and where a sample is not a rotation."""
    from scipy.spatial.transform import Rotation, Slerp

    out = np.full((len(t), 4), np.nan)
    order = np.argsort(tp, kind="stable")
    tp, q = tp[order], q[order]
    good = np.all(np.isfinite(q), axis=1) & (np.linalg.norm(q, axis=1) > 0.5)
    keep = good & np.concatenate([[True], np.diff(tp) > 0])
    tp, q = tp[keep], q[keep]
    if len(tp) < 2:
        return out
    inside = (t >= tp[0]) & (t <= tp[-1])
    s = Slerp(tp.astype(np.float64), Rotation.from_quat(q[:, [1, 2, 3, 0]]))
    xyzw = s(t[inside].astype(np.float64)).as_quat()
    out[inside] = xyzw[:, [3, 0, 1, 2]]
    return out


# -- the log's own messages ------------------------------------------------------------------

def _read_messages(r: UlogRead, log) -> None:
    msgs = list(log.logged_messages)
    for tagged in log.logged_messages_tagged.values():
        msgs += tagged
    r.messages = sorted((int(m.timestamp) * units.US, f"[{m.log_level_str()}] {m.message}")
                        for m in msgs)
    if log.dropouts:
        total = int(sum(d.duration for d in log.dropouts))
        r.dropouts = (len(log.dropouts), total)
        r.count("logger_dropouts", len(log.dropouts))
        r.warnings.append(f"the logger dropped data {len(log.dropouts)} times ({total} ms in "
                          f"all), first at {log.dropouts[0].timestamp / 1e6:.3f} s")


def _system(log) -> str:
    info = log.msg_info_dict
    name = info.get("sys_name", "PX4")
    if not isinstance(name, str):    # a damaged info message: its type is not the string's
        name = "PX4"
    try:
        v = log.get_version_info()
    except TypeError:                # ver_sw_release of another type (a damaged definition)
        v = None
    if v is not None:
        kind = ("development" if v[3] < 64 else "alpha" if v[3] < 128 else "beta" if v[3] < 192
                else "RC" if v[3] < 255 else "release")
        name += f" v{v[0]}.{v[1]}.{v[2]} ({kind})"
    hw = info.get("ver_hw")
    return f"{name} on {hw}" if isinstance(hw, str) and hw else name

"""One reader for every file imuflow reads: its streams, and their samples as library values.

:func:`open_log` recognises the format (by content where it has a signature, else by name)
and returns a :class:`LogReader`; every offline verb (``info``, ``allan``, ``spectrum``,
``filter``, ``denoise``, ``export``) reads through it, and the file sources use the same
readers underneath (:mod:`imuflow.io.mavlink`, :mod:`imuflow.io.ulog`,
:mod:`imuflow.io.mcap_io`, :mod:`imuflow.io.rosbag2`).

========== ================================================ ====================================
format     what                                             streams (the names ``--topic`` takes)
========== ================================================ ====================================
mcap       imuflow's own recordings (protobuf) and ROS 2    the topics
           MCAP bags (CDR ``sensor_msgs/msg/Imu``,
           ``NavSatFix``)
rosbag2    ROS 2 bag folders (``metadata.yaml`` with .db3   the topics
           or .mcap files) and lone .db3, through rosbags
tlog       MAVLink telemetry logs                           imu0, imu1, imu2, gnss0, gnss1,
                                                            gnss_fallback, ref_attitude, ...
dataflash  ArduPilot DataFlash ``.bin``                     the same names
ulog       PX4 ULog ``.ulg``                                imu, imu1, imu2, gnss, mag,
                                                            reference, truth
csv        delimited text (CSV, TSV; :mod:`imuflow.io.csv_imu`)  imu
========== ================================================ ====================================

A stream has a *kind*: ``imu`` (values :class:`~imuflow.imu.ImuSamples`, SI, body FRD),
``gnss`` (a fix table, :mod:`imuflow.msg.gnss`), ``nav`` (:class:`NavBatch`: navigation rows
of an estimate, a truth or a reference), ``mag`` (:class:`~imuflow.imu.MagSamples`),
``noise`` (an Allan noise model in its dict form) or ``other`` (listed, not converted). A
stream asked for that the file does not have is a :class:`~imuflow.errors.UserInputError`
that lists the streams it has. Values come in chunks: memory stays bounded except for ULog
(pyulog reads the whole file) and for what a verb keeps itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imuflow.errors import UserInputError
from imuflow.imu import ImuSamples
from imuflow.ins.strapdown import NavSolution
from imuflow.io.csv_imu import CsvOptions

__all__ = ["Stream", "NavBatch", "LogReader", "open_log", "detect_format", "FORMATS", "KINDS",
           "CsvOptions"]

FORMATS = {
    "mcap": "MCAP: imuflow recording or ROS 2 bag file (.mcap)",
    "rosbag2": "ROS 2 bag folder (metadata.yaml with .db3 or .mcap), or a .db3 file",
    "tlog": "MAVLink telemetry log (.tlog)",
    "dataflash": "ArduPilot DataFlash log (.bin)",
    "ulog": "PX4 ULog (.ulg)",
    "csv": "delimited text: CSV, TSV (.csv, .tsv, .txt)",
}
KINDS = ("imu", "gnss", "nav", "mag", "noise", "other")

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_ULOG_MAGIC = b"ULog\x01\x12\x35"
_DATAFLASH_MAGIC = b"\xa3\x95\x80"
ROS_KINDS = {"sensor_msgs/msg/Imu": "imu", "sensor_msgs/msg/NavSatFix": "gnss"}
IMUFLOW_KINDS = {"ImuBatch": "imu", "GnssFix": "gnss", "NavState": "nav", "MagBatch": "mag",
                 "AllanModel": "noise"}
ROS_IMU_CHUNK = 2000       # per-sample ROS messages batched into ImuSamples of this size
ROS_FIX_CHUNK = 100


@dataclass
class Stream:
    """One stream of a file.

    Attributes
    ----------
    name : str
        What ``--topic`` names (a topic, a MAVLink stream, a ULog output).
    kind : str
        One of :data:`KINDS`.
    source : str
        Where it comes from: message type (``ImuBatch``, ``sensor_msgs/msg/Imu``,
        ``RAW_IMU``, ``DataFlash IMU``) or topic (``sensor_combined[0]``).
    messages : int or None
        Messages in the file (None: known only after reading).
    aliases : tuple of str
        Other names accepted for it.
    """

    name: str
    kind: str
    source: str
    messages: int | None = None
    aliases: tuple = ()

    def label(self) -> str:
        n = "" if self.messages is None else f", {self.messages} messages"
        return f"{self.name} ({self.kind}: {self.source}{n})"


@dataclass
class NavBatch:
    """Navigation rows of one stream: ``solution`` (NavSolution; position NaN where the
    source gives none), ``std`` (n, 15) 1-sigma of the filter's error states or None, and
    ``kind``: ``estimate``, ``truth`` or ``reference``."""

    solution: NavSolution
    std: np.ndarray | None = None
    kind: str = "estimate"

    def __len__(self) -> int:
        return len(self.solution)


class LogReader:
    """Base of the readers (module docstring). ``format`` names the format, ``notes``
    collects what was recognised rather than stated (units, rates), as sentences."""

    format = ""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.notes: list[str] = []
        self.warnings: list[str] = []
        self._streams: list[Stream] | None = None

    # -- what each format provides ---------------------------------------------------------
    def streams(self) -> list[Stream]:
        """Every stream of the file (may read the file once)."""
        if self._streams is None:
            self._streams = self._list_streams()
        return self._streams

    def _list_streams(self) -> list[Stream]:
        raise NotImplementedError

    def values(self, names=None):
        """Yield ``(stream name, kind, value)`` for the streams ``names`` (all if None), in
        the file's order, in chunks."""
        raise NotImplementedError

    # -- shared ----------------------------------------------------------------------------
    def default_stream(self, kind: str) -> str | None:
        """The stream a verb reads when none is named (the first of ``kind``)."""
        return next((s.name for s in self.streams() if s.kind == kind), None)

    def resolve(self, name: str | None, kind: str = "imu") -> str:
        """The stream ``name`` (or the default of ``kind``); UserInputError listing the streams
        when the file has none such."""
        streams = self.streams()
        if name is None:
            found = self.default_stream(kind)
            if found is None:
                raise UserInputError(f"{self.path}: no {kind.upper()} stream; "
                                     f"{self.stream_list(streams)}")
            return found
        for s in streams:
            if name == s.name or name in s.aliases:
                if s.kind != kind:
                    raise UserInputError(f"{self.path}: stream {name!r} is {s.kind}, not "
                                         f"{kind}; {self.stream_list(streams)}")
                return s.name
        raise UserInputError(f"{self.path}: no stream {name!r}; {self.stream_list(streams)}")

    def stream_list(self, streams=None) -> str:
        streams = self.streams() if streams is None else streams
        if not streams:
            return "the file holds no stream imuflow reads"
        return "streams: " + "; ".join(s.label() for s in streams)

    def imu(self, name: str | None = None):
        """Yield the :class:`ImuSamples` chunks of one IMU stream (see :meth:`resolve`)."""
        name = self.resolve(name, "imu")
        for _, _, value in self.values([name]):
            yield value

    def imu_chunks(self, name: str | None = None):
        """The IMU stream as ``(t_ns, gyro, accel)`` tuples (the Allan and PSD readers')."""
        for s in self.imu(name):
            yield s.t_ns, s.gyro, s.accel

    def estimate_samples(self) -> int | None:
        """Samples of the default IMU stream when cheap to know, else None."""
        return None


# ---------------------------------------------------------------------- format detection
def detect_format(path: str | Path) -> str:
    """The format of ``path`` (a key of :data:`FORMATS`), from its content where the format
    has a signature, else from its name; UserInputError otherwise."""
    path = Path(path)
    if not path.exists():
        raise UserInputError(f"{path}: no such file or folder")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag2"
        raise UserInputError(f"{path}: a folder without metadata.yaml, not a ROS 2 bag")
    ext = path.suffix.lower()
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as e:
        raise UserInputError(f"{path}: cannot read it ({e.strerror})") from None
    if head.startswith(_MCAP_MAGIC):
        return "mcap"
    if head.startswith(_ULOG_MAGIC):
        return "ulog"
    if head.startswith(_DATAFLASH_MAGIC):
        return "dataflash"
    if ext == ".db3":
        return "rosbag2"
    if len(head) > 8 and head[8] in (0xFD, 0xFE) and ext != ".csv":
        return "tlog"
    from imuflow.io.csv_imu import SUFFIXES

    if ext in SUFFIXES:
        return "csv"
    names = {".mcap": "an MCAP file (bad magic bytes)", ".ulg": "a PX4 ULog (bad magic bytes)",
             ".bin": "an ArduPilot DataFlash log (it does not start with A3 95 80)",
             ".tlog": "a MAVLink .tlog (no MAVLink packet after the first timestamp)"}
    if not head:
        raise UserInputError(f"{path}: empty file")
    if ext in names:
        raise UserInputError(f"{path}: not {names[ext]}")
    raise UserInputError(f"{path}: unknown format; accepted: "
                         + "; ".join(FORMATS.values()))


def open_log(path: str | Path, csv: CsvOptions | None = None) -> LogReader:
    """The reader of ``path`` (see the module docstring); ``csv`` states the units and rate
    of a text file."""
    fmt = detect_format(path)
    if fmt == "csv":
        return CsvLog(Path(path), csv or CsvOptions())
    return _READERS[fmt](Path(path))


# ---------------------------------------------------------------------- MCAP and ROS 2
class _RosBatcher:
    """Per-sample ROS messages of one topic batched into library values."""

    def __init__(self, topic: str, kind: str):
        self.topic, self.kind = topic, kind
        self.rows: list = []
        self.rate_hz: float | None = None

    def add(self, msg) -> None:
        from imuflow.io import ros2

        self.rows.append(ros2.imu_sample(msg) if self.kind == "imu" else ros2.navsat_sample(msg))

    def full(self) -> bool:
        return len(self.rows) >= (ROS_IMU_CHUNK if self.kind == "imu" else ROS_FIX_CHUNK)

    def take(self):
        rows, self.rows = self.rows, []
        if not rows:
            return None
        if self.kind == "imu":
            t = np.array([r[0] for r in rows], dtype=np.int64)
            if self.rate_hz is None:
                self.rate_hz = _rate(t)
            return ImuSamples(t, np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                              rate_hz=self.rate_hz, sensor_id=f"ros2:{self.topic}", frame="FRD")
        cols = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        fixes = {"t_ns": cols.pop("sensor_time_ns").astype(np.int64), "sensor_id": self.topic}
        fixes.update(cols)
        fixes["fix_type"] = fixes["fix_type"].astype(np.int32)
        return fixes


def _rate(t_ns) -> float:
    from imuflow.allan.guards import estimate_rate

    r = estimate_rate(t_ns)
    return float(r) if math.isfinite(r) else 0.0


def _imuflow_value(schema: str, data: bytes):
    """An imuflow protobuf message as (kind, library value), or None for end of stream."""
    from imuflow.msg import gnss as gnss_msg
    from imuflow.msg import imu as imu_msg
    from imuflow.msg import mag as mag_msg
    from imuflow.msg import nav as nav_msg
    from imuflow.msg.codec import codec

    m = codec(schema).decode(data)
    if m.is_eos:
        return None
    kind = IMUFLOW_KINDS[schema]
    if kind == "noise":
        from imuflow.msg.allan import model_dict

        return kind, model_dict(m.fields)
    if not len(m):
        return None
    if kind == "imu":
        return kind, imu_msg.samples_from_message(m)
    if kind == "gnss":
        return kind, dict(gnss_msg.fixes_from_message(m), sensor_id=m.fields.sensor_id)
    if kind == "mag":
        return kind, mag_msg.samples_from_message(m)
    n = len(m)
    return kind, NavBatch(nav_msg.solution_from_arrays(m.arrays), _std(m.arrays, n),
                          m.fields.kind or "estimate")


def _std(arrays, n):
    from imuflow.msg import nav as nav_msg

    std = nav_msg.std_from_arrays(arrays, n)
    return None if not np.isfinite(std).any() else std


class _RosTopics(LogReader):
    """What MCAP and bag folders share: records with their log times (what a replay paces
    on), ROS messages batched into library values, imuflow messages decoded."""

    def records(self, topics=None, start_ns=None, end_ns=None):
        """Yield ``(topic, schema, encoding, data, log_ns)`` in file order, of ``topics`` (all
        if None) logged in [``start_ns``, ``end_ns``]."""
        raise NotImplementedError

    def decode_ros(self, topic, schema, data):
        """A ROS 2 (CDR) message of ``topic`` decoded (attributes as its fields);
        :class:`imuflow.io.ros2.RosDecodeError` if it cannot be."""
        raise NotImplementedError

    def values(self, names=None):
        from imuflow.io.ros2 import RosDecodeError
        from imuflow.msg.codec import CodecError

        kinds = {s.name: s.kind for s in self.streams()}
        want = None if names is None else list(names)
        batchers: dict[str, _RosBatcher] = {}
        bad: dict[str, int] = {}
        for topic, schema, enc, data, _ in self.records(want):
            kind = kinds.get(topic, "other")
            if kind == "other":
                continue
            try:
                if enc == "protobuf":
                    out = _imuflow_value(schema, data)
                    if out is not None:
                        yield topic, out[0], out[1]
                elif schema in ROS_KINDS:
                    b = batchers.get(topic)
                    if b is None:
                        b = batchers[topic] = _RosBatcher(topic, ROS_KINDS[schema])
                    b.add(self.decode_ros(topic, schema, data))
                    if b.full():
                        yield topic, b.kind, b.take()
            except (CodecError, RosDecodeError) as e:
                if topic not in bad:
                    self.warnings.append(f"{self.path}: topic {topic}: {e}; such messages "
                                         f"skipped")
                bad[topic] = bad.get(topic, 0) + 1
        for topic, b in batchers.items():
            v = b.take()
            if v is not None:
                yield topic, b.kind, v
        for topic, n in bad.items():
            self.warnings.append(f"{self.path}: topic {topic}: {n} message(s) not decoded")


class McapLog(_RosTopics):
    """An MCAP file: imuflow protobuf topics and ROS 2 CDR topics."""

    format = "mcap"

    def __init__(self, path):
        super().__init__(path)
        self.report = None
        self._decoders: dict = {}

    def _list_streams(self):
        from imuflow.io.mcap_io import ReadReport, iter_messages

        report = ReadReport()
        topics: dict = {}
        for topic, schema, enc, _, _, _ in iter_messages(self.path, None, report):
            s, e, n = topics.get(topic, (schema, enc, 0))
            topics[topic] = (s, e, n + 1)
        self.report = report
        if not report.complete:
            if not report.messages:
                raise UserInputError(report.error)
            self.warnings.append(f"{report.error}; what was readable is read")
        out = []
        for topic, (schema, enc, n) in topics.items():
            kind = IMUFLOW_KINDS.get(schema, "other") if enc == "protobuf" else \
                ROS_KINDS.get(schema, "other") if enc == "cdr" else "other"
            out.append(Stream(topic, kind, schema, n))
        return out

    def default_stream(self, kind):
        streams = self.streams()
        if kind == "imu":   # as the replay chooses: an imuflow .../imu, any ImuBatch, ROS Imu
            for ok in (lambda s: s.source == "ImuBatch" and s.name.endswith("/imu"),
                       lambda s: s.source == "ImuBatch", lambda s: s.kind == "imu"):
                found = next((s.name for s in streams if ok(s)), None)
                if found:
                    return found
            return None
        return super().default_stream(kind)

    def estimate_samples(self):
        """Samples of the default IMU stream: its messages times the samples of its first
        (a recording's batches are of one size, the last one aside); ROS 2 Imu: a sample a
        message. None without an IMU stream."""
        name = self.default_stream("imu")
        stream = next((s for s in self.streams() if s.name == name), None)
        if stream is None or not stream.messages:
            return None
        if stream.source != "ImuBatch":
            return stream.messages
        for _, schema, _, data, _ in self.records([name]):
            value = _imuflow_value(schema, data)
            if value is not None:
                return len(value[1]) * stream.messages
        return None

    def records(self, topics=None, start_ns=None, end_ns=None):
        from imuflow.io.mcap_io import ReadReport, iter_messages

        self.report = ReadReport()
        for topic, schema, enc, data, log_ns, _ in iter_messages(self.path, topics, self.report,
                                                                 start_ns, end_ns):
            yield topic, schema, enc, data, log_ns

    def decode_ros(self, topic, schema, data):
        from imuflow.io.ros2 import RosDecodeError

        dec = self._decoders.get(topic)
        if dec is None:
            from mcap_ros2.decoder import DecoderFactory

            try:
                dec = DecoderFactory().decoder_for("cdr", self.report.schemas[topic])
            except Exception as e:  # a damaged message definition in the schema record
                dec = e
            self._decoders[topic] = dec
        if isinstance(dec, Exception):
            raise RosDecodeError(f"cannot read the message definition of {schema}: "
                                 f"{type(dec).__name__}: {dec}")
        try:
            return dec(data)
        except Exception as e:  # a bag with a missing or damaged field
            raise RosDecodeError(f"cannot decode {schema}: {e}") from None


class BagLog(_RosTopics):
    """A ROS 2 bag folder (or a lone .db3), through :class:`imuflow.io.rosbag2.BagReader`."""

    format = "rosbag2"

    def __init__(self, path):
        super().__init__(path)
        from imuflow.io.rosbag2 import BagReader

        self.bag = BagReader(path)

    def _list_streams(self):
        return [Stream(t, ROS_KINDS.get(typ, "other"), typ, n)
                for t, (typ, n) in self.bag.topics.items()]

    def records(self, topics=None, start_ns=None, end_ns=None):
        for topic, typ, data, t in self.bag.messages(topics, start_ns, end_ns):
            yield topic, typ, "cdr", data, t

    def decode_ros(self, topic, schema, data):
        return self.bag.decode(data, schema)


# ---------------------------------------------------------------------- MAVLink files
class MavlinkLog(LogReader):
    """A MAVLink ``.tlog`` or DataFlash ``.bin``, decoded by :mod:`imuflow.io.mavlink`."""

    format = "tlog"

    def _reader(self, decoder):
        from imuflow.io import mavlink

        return mavlink.read_tlog(self.path, decoder=decoder)

    def _list_streams(self):
        for _ in self.values():
            pass
        return self._streams

    def values(self, names=None):
        from imuflow.io import mavlink

        # as the file readers make theirs: a 5 s reorder window (files have no latency to
        # save), DataFlash logs written by ArduPilot
        decoder = mavlink.MavlinkDecoder(
            reorder_window_s=5.0, autopilot="ardupilot" if self.format == "dataflash" else "auto")
        rates: dict[str, float] = {}
        for batches in self._reader(decoder):
            for name, b in batches.items():
                if (names is not None and name not in names) or not len(b["t_ns"]):
                    continue
                info = decoder.streams.get(name)
                value = _mavlink_value(name, info, b, rates)
                if value is not None:
                    yield name, value[0], value[1]
        self._streams = [Stream(name, {"reference": "nav"}.get(i.kind, i.kind), i.source,
                                int(i.samples), ("imu",) if name == "imu0" else ())
                         for name, i in decoder.streams.items()]
        self.counters = dict(decoder.counters)
        if self.counters.get("unconvertible"):
            self.notes.append(f"{self.counters['unconvertible']} RAW_IMU samples not "
                              f"convertible (raw counts of an unknown scale: PX4 or generic "
                              f"autopilot)")

    def imu(self, name=None):
        # one pass: the streams are known only once the file is decoded
        want = name or "imu0"
        seen = False
        for stream, kind, value in self.values():
            if kind == "imu" and (stream == want or (want == "imu" and stream == "imu0")):
                seen = True
                yield value
        if not seen:
            have = self._streams or []
            what = "no IMU stream" if name is None else f"no stream {name!r}"
            kind = next((s.kind for s in have if s.name == want), None)
            if kind is not None and kind != "imu":
                what = f"stream {name!r} is {kind}, not imu"
            note = f" ({'; '.join(self.notes)})" if self.notes else ""
            raise UserInputError(f"{self.path}: {what}{note}; {self.stream_list(have)}")


class DataflashLog(MavlinkLog):
    format = "dataflash"

    def _reader(self, decoder):
        from imuflow.io import mavlink

        return mavlink.read_dataflash(self.path, decoder=decoder)


def _mavlink_value(name, info, b, rates):
    kind = info.kind if info is not None else "other"
    if kind == "imu":
        if name not in rates:
            rates[name] = float(info.rate_hz) or _rate(b["t_ns"])
        return "imu", ImuSamples(b["t_ns"], b["gyro"], b["accel"], rates[name], info.sensor_id,
                                 "FRD", None, b.get("flags"), b.get("temperature_c"))
    if kind == "gnss":
        return "gnss", dict(b, sensor_id=info.sensor_id, fallback=name == "gnss_fallback")
    if kind == "reference":
        n = len(b["t_ns"])
        nan = np.full(n, np.nan)
        lat = b.get("lat_deg", nan)
        sol = NavSolution(b["t_ns"], np.radians(lat), np.radians(b.get("lon_deg", nan)),
                          b.get("alt_m", nan), np.full((n, 3), np.nan), b["quat"])
        return "nav", NavBatch(sol, None, "truth" if info.truth else "reference")
    return None


# ---------------------------------------------------------------------- PX4 ULog
class UlogLog(LogReader):
    """A PX4 ULog, read whole by :func:`imuflow.io.ulog.read_ulog`."""

    format = "ulog"
    CHUNK = 100_000

    def __init__(self, path):
        super().__init__(path)
        from imuflow.io.ulog import read_ulog

        self.log = read_ulog(str(path))
        self.warnings += list(self.log.warnings)

    def _list_streams(self):
        out = []
        for name, value in self.log.outputs().items():
            kind = {"reference": "nav", "truth": "nav"}.get(name, name.rstrip("12"))
            src = self.log.source_of.get(name, "")
            out.append(Stream(name, kind, src, _len(value),
                              tuple(p.strip().split("[")[0] for p in src.split("+") if p.strip())))
        return out

    def values(self, names=None):
        for name, value in self.log.outputs().items():
            if names is not None and name not in names:
                continue
            kind = next(s.kind for s in self.streams() if s.name == name)
            n = _len(value)
            for i0 in range(0, n, self.CHUNK):
                part = _rows(value, i0, min(n, i0 + self.CHUNK))
                if kind == "nav":
                    part = NavBatch(part, None, name if name == "truth" else "reference")
                elif kind == "gnss":
                    part = dict(part, sensor_id=value.get("sensor_id", "ulog"))
                yield name, kind, part

    def resolve(self, name, kind="imu"):
        # a ULog topic name (sensor_combined) names the output it feeds
        for s in self.streams():
            if name is not None and name in s.aliases and s.kind == kind:
                return s.name
        return super().resolve(name, kind)


def _len(value) -> int:
    return len(value["t_ns"]) if isinstance(value, dict) else len(value)


def _rows(value, i0, i1):
    s = slice(i0, i1)
    if not isinstance(value, dict):
        return value.take(s)       # ImuSamples, MagSamples, NavSolution
    n = len(value["t_ns"])
    return {k: (v[s] if isinstance(v, np.ndarray) and len(v) == n else v)
            for k, v in value.items()}


# ---------------------------------------------------------------------- text
class CsvLog(LogReader):
    """A delimited text file (:mod:`imuflow.io.csv_imu`): one stream, ``imu``."""

    format = "csv"

    def __init__(self, path, opts: CsvOptions):
        super().__init__(path)
        from imuflow.io.csv_imu import read_header

        self.opts = opts
        self.columns = read_header(path, opts)

    def _list_streams(self):
        c = self.columns
        units = f"gyro {c.gyro_unit}, accel {c.accel_unit}"
        return [Stream("imu", "imu", f"columns {', '.join(c.names[i] for i in c.gyro + c.accel)}"
                                     f" ({units})", None)]

    def values(self, names=None):
        from imuflow.io.csv_imu import iter_csv

        if names is not None and "imu" not in names:
            return
        rate = self.opts.rate_hz
        for t, g, a in iter_csv(self.path, self.opts, notes=self.notes):
            if rate is None:
                rate = _rate(t)
            yield "imu", "imu", ImuSamples(t, g, a, rate, f"csv:{self.path.name}", "FRD")

    def estimate_samples(self):
        with open(self.path, "rb") as f:
            return max(0, sum(1 for _ in f) - self.columns.header_line)


_READERS = {"mcap": McapLog, "rosbag2": BagLog, "tlog": MavlinkLog, "dataflash": DataflashLog,
            "ulog": UlogLog}

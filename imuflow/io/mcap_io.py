"""MCAP recordings of imuflow topics: writing (with rotation) and robust reading.

imuflow's own recordings hold the very bytes that travelled on Zenoh: one channel per key
(``imuflow/<pipeline>/<node>/<output>``), message encoding ``protobuf``, and as schema the
``FileDescriptorSet`` of the message type, so Foxglove, ``rerun mcap convert`` and any protobuf
reader decode them. Chunks are zstd-compressed; a file whose writer was killed still reads up to
its last complete chunk (:func:`iter_messages` reports where it stopped).

Reference: the MCAP specification, https://mcap.dev/spec.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from imuflow.msg.codec import MESSAGE_TYPES, codec

CHUNK_BYTES = 1 << 20
FLUSH_S = 1.0
"""A chunk is finished and handed to the OS at least this often (s of recording), so a
recorder that is killed loses at most about the last second; compression works per chunk, so
shorter would cost file size."""


class McapRecorder:
    """Append messages to an MCAP file, rotating by size or duration.

    A chunk is written when it is full or :data:`FLUSH_S` old. A write that fails (a full
    disk, a removed drive) ends the recording without raising: ``error`` holds the OSError,
    the file stays readable up to its last complete chunk, and every message from the chunk
    that was lost on is counted in ``lost`` (``messages`` counts those in the file).

    Parameters
    ----------
    path : output file; with rotation the parts are ``name_000.mcap``, ``name_001.mcap``, ...
    rotate_mb : start a new file after this many MB (0: never)
    rotate_s : start a new file after this many seconds of recording (0: never)
    """

    def __init__(self, path: str | Path, rotate_mb: float = 0.0, rotate_s: float = 0.0,
                 chunk_bytes: int = CHUNK_BYTES):
        self.base = Path(path)
        self.rotate_bytes = int(rotate_mb * 1e6)
        self.rotate_s = rotate_s
        self.chunk_bytes = chunk_bytes
        self.part = 0
        self.files: list[Path] = []
        self.messages = 0             # in the file (in a finished chunk, or in the open one)
        self.lost = 0                 # not in the file: the recording had failed
        self.error: OSError | None = None
        self._in_chunk = 0            # messages of the chunk being filled
        try:
            self._open()
        except OSError as e:
            self._fail(e)

    def _path(self) -> Path:
        if not (self.rotate_bytes or self.rotate_s):
            return self.base
        return self.base.with_name(f"{self.base.stem}_{self.part:03d}{self.base.suffix}")

    def _open(self) -> None:
        from mcap.writer import CompressionType, Writer

        path = self._path()
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, "wb")
        self._flushed = 0
        self._writer = Writer(self._file, chunk_size=self.chunk_bytes,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="imuflow")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._opened = self._chunk_started = time.monotonic()
        self.files.append(path)

    def _channel(self, topic: str, schema: str) -> int:
        ch = self._channels.get(topic)
        if ch is None:
            sid = self._schemas.get(schema)
            if sid is None:
                desc = MESSAGE_TYPES[schema].DESCRIPTOR
                sid = self._writer.register_schema(name=desc.full_name, encoding="protobuf",
                                                   data=codec(schema).file_descriptor_set())
                self._schemas[schema] = sid
            ch = self._writer.register_channel(topic=topic, message_encoding="protobuf",
                                               schema_id=sid)
            self._channels[topic] = ch
        return ch

    def write(self, topic: str, schema: str, data: bytes, log_time_ns: int | None = None,
              publish_time_ns: int | None = None, sequence: int = 0) -> bool:
        """Append one message (the protobuf bytes of ``schema``) on channel ``topic``; False
        if the recording has failed (see the class docstring) and the message is not in it."""
        if self.error is not None:
            self.lost += 1
            return False
        now = time.time_ns() if log_time_ns is None else log_time_ns
        self.messages += 1
        self._in_chunk += 1
        try:
            self._writer.add_message(self._channel(topic, schema), log_time=now,
                                     publish_time=publish_time_ns or now, data=data,
                                     sequence=sequence & 0xFFFFFFFF)
            clock = time.monotonic()
            if clock - self._chunk_started >= FLUSH_S:
                self._writer.flush()          # finishes the chunk, writes and flushes
                self._chunk_started = clock
            if self._file.tell() != self._flushed:   # a chunk was completed: to the OS
                self._file.flush()
                self._flushed = self._file.tell()
                self._in_chunk = 0
            if (self.rotate_bytes and self._file.tell() >= self.rotate_bytes) or \
                    (self.rotate_s and clock - self._opened >= self.rotate_s):
                self._close_part()
                self.part += 1
                self._open()
        except OSError as e:
            self._fail(e)
            return False
        return True

    def _fail(self, error: OSError) -> None:
        """The recording ends: the chunk being filled is lost, the file is left as it is."""
        self.error = error
        self.messages -= self._in_chunk
        self.lost += self._in_chunk
        self._in_chunk = 0
        f = getattr(self, "_file", None)
        if f is not None:
            try:
                f.close()
            except OSError:
                pass          # its buffer could not be written either
    def _close_part(self) -> None:
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()

    def close(self) -> None:
        """Write the summary and close (the file is then complete, unless ``error``)."""
        if self.error is None and not self._file.closed:
            try:
                self._close_part()
                self._in_chunk = 0
            except OSError as e:
                self._fail(e)


@dataclass
class ReadReport:
    """What :func:`iter_messages` could read."""

    messages: int = 0
    complete: bool = True         # False: truncated or damaged; ``error`` says where
    error: str = ""
    schemas: dict = None          # topic -> mcap Schema record (for decoders of other schemas)

    def __post_init__(self):
        if self.schemas is None:
            self.schemas = {}


SCHEMA_BY_FULL_NAME = {cls.DESCRIPTOR.full_name: name for name, cls in MESSAGE_TYPES.items()}


def iter_messages(path: str | Path, topics: list[str] | None = None, report: ReadReport | None = None,
                  start_ns: int | None = None, end_ns: int | None = None):
    """Yield ``(topic, schema_name, message_encoding, data, log_time_ns, publish_time_ns)``.

    Reads chunk by chunk without the summary, so a truncated file (writer killed, copy cut
    short) yields every message of its complete chunks; ``report`` then says where it stopped.
    ``schema_name`` is the imuflow schema (``ImuBatch``...) or the MCAP schema name for others
    (``sensor_msgs/msg/Imu``).
    """
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader
    from mcap.records import Channel, Footer, Message, Schema

    report = report if report is not None else ReadReport()
    path = Path(path)
    size = path.stat().st_size
    if size == 0:
        report.complete, report.error = False, f"{path}: empty file, not an MCAP recording"
        return
    with open(path, "rb") as f:
        magic = f.read(8)
        if magic != b"\x89MCAP0\r\n":
            report.complete, report.error = False, f"{path}: not an MCAP file (bad magic bytes)"
            return
        f.seek(0)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        footer = False
        reader = StreamReader(f, skip_magic=False, emit_chunks=False)
        try:
            for record in reader.records:
                if isinstance(record, Footer):
                    footer = True
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    ch = channels.get(record.channel_id)
                    if ch is None or (topics is not None and ch.topic not in topics):
                        continue
                    if start_ns is not None and record.log_time < start_ns:
                        continue
                    if end_ns is not None and record.log_time > end_ns:
                        continue
                    sc = schemas.get(ch.schema_id)
                    sname = sc.name if sc else ""
                    report.schemas.setdefault(ch.topic, sc)
                    sname = SCHEMA_BY_FULL_NAME.get(sname, sname)
                    report.messages += 1
                    yield (ch.topic, sname, ch.message_encoding, record.data, record.log_time,
                           record.publish_time)
        except Exception as e:  # McapError, EOF, zstd and struct errors inside a cut chunk
            if footer:
                return
            report.complete = False
            report.error = (f"{path}: stopped after {report.messages} messages at byte "
                            f"{f.tell()} of {size}: {type(e).__name__}: {e}")


class ValueWriter:
    """Library values written as imuflow messages on an :class:`McapRecorder`: each topic
    numbered from 0, logged at the sensor time of its last sample (0 if before 0: an MCAP
    time is unsigned), under the node name ``node``.

    Kinds and values as :mod:`imuflow.io.readers` gives them: ``imu`` ImuSamples, ``gnss`` a
    fix table, ``nav`` a NavBatch, ``mag`` MagSamples, ``noise`` an Allan model dict.
    """

    SCHEMAS = {"imu": "ImuBatch", "gnss": "GnssFix", "nav": "NavState", "mag": "MagBatch",
               "noise": "AllanModel"}

    def __init__(self, rec: McapRecorder, node: str = "log"):
        self.rec, self.node = rec, node
        self.seq: dict[str, int] = {}
        self.samples: dict[str, int] = {}

    def write(self, topic: str, kind: str, value) -> None:
        from imuflow.msg import gnss as gnss_msg
        from imuflow.msg import imu as imu_msg
        from imuflow.msg import mag as mag_msg
        from imuflow.msg import nav as nav_msg
        from imuflow.msg.allan import model_fields
        from imuflow.msg.codec import SCHEMA_VERSION, Header

        schema = self.SCHEMAS[kind]
        if kind == "imu":
            fields, arrays = imu_msg.message_parts(value)
            t = value.t_ns
        elif kind == "gnss":
            fields, arrays = gnss_msg.message_parts(value)
            t = value["t_ns"]
        elif kind == "nav":
            fields = {"kind": value.kind}
            arrays = nav_msg.nav_arrays(value.solution, value.std)
            t = value.solution.t_ns
        elif kind == "mag":
            fields, arrays = mag_msg.message_parts(value)
            t = value.t_ns
        else:
            fields, arrays = model_fields(value), None
            t = [value.get("sensor_time_ns") or 0]
        if arrays is not None and not len(t):
            return
        seq = self.seq.get(topic, 0)
        header = Header(schema_version=SCHEMA_VERSION, seq=seq, node=self.node)
        log_ns = max(0, int(t[-1]))
        self.rec.write(topic, schema, codec(schema).encode(header, fields, arrays),
                       log_time_ns=log_ns, publish_time_ns=log_ns, sequence=seq)
        self.seq[topic] = seq + 1
        self.samples[topic] = self.samples.get(topic, 0) + len(t)

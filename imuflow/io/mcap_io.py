"""MCAP recordings of imuflow topics: writing (with rotation) and robust reading.

imuflow's own recordings hold the very bytes that travelled on Zenoh: one channel per key
(``imuflow/<pipeline>/<node>/<output>``), message encoding ``protobuf``, and as schema the
``FileDescriptorSet`` of the message type, so Foxglove, ``rerun mcap convert`` and any protobuf
reader decode them. Chunks are zstd-compressed. Reading checks each chunk's CRC, skips a
damaged chunk and goes on at the next intact one; a file whose writer was killed still reads up
to its last complete chunk (:func:`iter_messages` counts and says what it skipped and where).

Reference: the MCAP specification, https://mcap.dev/spec.
"""

from __future__ import annotations

import os
import struct
import time
import zlib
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

    def _foreign_channel(self, topic: str, schema) -> int:
        ch = self._channels.get(topic)
        if ch is None:
            key = ("foreign", schema.name, schema.encoding)
            sid = self._schemas.get(key)
            if sid is None:
                sid = self._writer.register_schema(name=schema.name, encoding=schema.encoding,
                                                   data=schema.data)
                self._schemas[key] = sid
            ch = self._writer.register_channel(topic=topic, message_encoding=schema.encoding,
                                               schema_id=sid)
            self._channels[topic] = ch
        return ch

    def write_foreign(self, topic: str, schema, data: bytes, log_time_ns: int) -> bool:
        """Append one message of another schema than imuflow's (``schema`` with ``name``,
        ``encoding`` and ``data``: the Foxglove channels of
        :mod:`imuflow.io.foxglove_out`), message encoding that of the schema; as :meth:`write`."""
        return self.write(topic, "", data, log_time_ns, log_time_ns, foreign=schema)

    def write(self, topic: str, schema: str, data: bytes, log_time_ns: int | None = None,
              publish_time_ns: int | None = None, sequence: int = 0, foreign=None) -> bool:
        """Append one message (the protobuf bytes of ``schema``) on channel ``topic``; False
        if the recording has failed (see the class docstring) and the message is not in it."""
        if self.error is not None:
            self.lost += 1
            return False
        now = time.time_ns() if log_time_ns is None else log_time_ns
        self.messages += 1
        self._in_chunk += 1
        try:
            channel = self._channel(topic, schema) if foreign is None else \
                self._foreign_channel(topic, foreign)
            self._writer.add_message(channel, log_time=now,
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
    """What :func:`iter_messages` could read.

    ``complete`` is False when anything was not read: a damaged chunk (its CRC, its
    compression or its records do not check out; skipped, the intact chunks after it read),
    damaged bytes between records (skipped to the next chunk that checks out), or a file cut
    short (read up to its last whole record). ``error`` says all of it in one sentence,
    ``problems`` one line per place.
    """

    messages: int = 0
    complete: bool = True         # False: truncated or damaged; ``error`` says where
    error: str = ""
    schemas: dict = None          # topic -> mcap Schema record (for decoders of other schemas)
    damaged_chunks: int = 0       # chunks skipped: CRC mismatch, bad compression, bad records
    skipped_bytes: int = 0        # bytes not read: damaged chunks and the damage between records
    truncated: bool = False       # the file ends inside a record
    stopped_at: int | None = None  # byte where a truncated file's last whole record ends
    problems: list = None         # one line per damaged place

    def __post_init__(self):
        if self.schemas is None:
            self.schemas = {}
        if self.problems is None:
            self.problems = []


SCHEMA_BY_FULL_NAME = {cls.DESCRIPTOR.full_name: name for name, cls in MESSAGE_TYPES.items()}

MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END, _OP_FOOTER = 3, 4, 5, 6, 15, 2
_KNOWN_OPS = frozenset(range(1, 16))
_COMPRESSIONS = (b"", b"zstd", b"lz4")
MAX_CHUNK_BYTES = 1 << 30
"""Largest uncompressed chunk read (a damaged size field must not allocate the machine)."""


class _Damaged(ValueError):
    """A record that does not check out (CRC, compression, layout)."""


def _string(b, pos: int, end: int) -> tuple[str, int]:
    if pos + 4 > end:
        raise _Damaged("record cut inside a string length")
    (n,) = struct.unpack_from("<I", b, pos)
    if pos + 4 + n > end:
        raise _Damaged("string runs past its record")
    try:
        return bytes(b[pos + 4:pos + 4 + n]).decode("utf-8"), pos + 4 + n
    except UnicodeDecodeError:
        raise _Damaged("string is not UTF-8") from None


def _parse_record(op: int, b, pos: int, end: int):
    """A Schema, Channel or Message record whose body is ``b[pos:end]`` (mcap's classes)."""
    from mcap.records import Channel, Message, Schema

    if op == _OP_MESSAGE:
        if end - pos < 22:
            raise _Damaged("message record shorter than its header")
        ch, seq, log_t, pub_t = struct.unpack_from("<HIQQ", b, pos)
        return Message(channel_id=ch, sequence=seq, log_time=log_t, publish_time=pub_t,
                       data=bytes(b[pos + 22:end]))
    if op == _OP_SCHEMA:
        if end - pos < 2:
            raise _Damaged("schema record too short")
        (sid,) = struct.unpack_from("<H", b, pos)
        name, q = _string(b, pos + 2, end)
        enc, q = _string(b, q, end)
        if q + 4 > end:
            raise _Damaged("schema record cut")
        (n,) = struct.unpack_from("<I", b, q)
        if q + 4 + n > end:
            raise _Damaged("schema data runs past its record")
        return Schema(id=sid, name=name, encoding=enc, data=bytes(b[q + 4:q + 4 + n]))
    if end - pos < 4:
        raise _Damaged("channel record too short")
    cid, sid = struct.unpack_from("<HH", b, pos)
    topic, q = _string(b, pos + 4, end)
    enc, q = _string(b, q, end)
    if q + 4 > end:
        raise _Damaged("channel record cut")
    (n,) = struct.unpack_from("<I", b, q)
    meta, q, mend = {}, q + 4, q + 4 + n
    if mend > end:
        raise _Damaged("channel metadata runs past its record")
    while q < mend:
        k, q = _string(b, q, mend)
        v, q = _string(b, q, mend)
        meta[k] = v
    return Channel(id=cid, schema_id=sid, topic=topic, message_encoding=enc, metadata=meta)


def _chunk_layout(b, pos: int, size: int):
    """``(end, start_ns, end_ns, usize, crc, compression, data_start, data_end)`` of a chunk
    record at ``pos`` if its fields are consistent with each other and the file, else None."""
    if pos + 9 + 40 > size or b[pos] != _OP_CHUNK:
        return None
    (ln,) = struct.unpack_from("<Q", b, pos + 1)
    end = pos + 9 + ln
    if end > size or ln < 40:
        return None
    t0, t1, usize, crc, clen = struct.unpack_from("<QQQII", b, pos + 9)
    q = pos + 9 + 32
    comp = bytes(b[q:q + clen]) if clen <= 4 else None
    if comp not in _COMPRESSIONS or q + clen + 8 > end:
        return None
    (dlen,) = struct.unpack_from("<Q", b, q + clen)
    ds = q + clen + 8
    if ds + dlen != end or t1 < t0:
        return None
    return end, t0, t1, usize, crc, comp.decode(), ds, end


def _next_chunk(b, pos: int, size: int) -> int | None:
    """The first offset from ``pos`` where a chunk record with consistent fields starts."""
    while True:
        j = b.find(b"\x06", pos, size)
        if j < 0:
            return None
        if _chunk_layout(b, j, size) is not None:
            return j
        pos = j + 1


def _chunk_records(b, layout):
    """The Schema / Channel / Message records of a chunk, its CRC checked; _Damaged if not."""
    _, _, _, usize, crc, comp, ds, de = layout
    if usize > MAX_CHUNK_BYTES:
        raise _Damaged(f"uncompressed size {usize} bytes is not plausible")
    raw = b[ds:de]
    try:
        if comp == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompress(bytes(raw), max_output_size=usize)
        elif comp == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(bytes(raw))
        else:
            data = bytes(raw)
    except Exception as e:  # zstd / lz4 errors: the compressed bytes are damaged
        raise _Damaged(f"{comp} data do not decompress ({e})") from None
    if len(data) != usize:
        raise _Damaged(f"{len(data)} bytes uncompressed, the chunk says {usize}")
    if crc != 0 and zlib.crc32(data) != crc:
        raise _Damaged(f"CRC mismatch (stored {crc:08x}, computed {zlib.crc32(data):08x})")
    out, pos, n = [], 0, len(data)
    while pos < n:
        if pos + 9 > n:
            raise _Damaged("a record is cut at the end of the chunk")
        op = data[pos]
        (ln,) = struct.unpack_from("<Q", data, pos + 1)
        end = pos + 9 + ln
        if end > n:
            raise _Damaged("a record runs past the end of the chunk")
        if op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
            out.append((op, _parse_record(op, data, pos + 9, end)))
        pos = end
    return out


def _records(b, size: int, report: ReadReport, path: Path):
    """``(opcode, record)`` of the data section, chunks opened; damage skipped and reported."""
    pos = len(MCAP_MAGIC)

    def damaged(at: int, what: str) -> int | None:
        nxt = _next_chunk(b, at + 1, size)
        stop = size if nxt is None else nxt
        report.skipped_bytes += stop - at
        report.problems.append(f"byte {at}: {what}; {stop - at} bytes skipped"
                               + ("" if nxt is None else f" to the next intact chunk at byte {nxt}"))
        return nxt

    while pos is not None and pos < size:
        if pos + 9 > size:
            report.truncated, report.stopped_at = True, pos
            report.problems.append(f"the file ends inside a record header at byte {pos}")
            return
        op = b[pos]
        (ln,) = struct.unpack_from("<Q", b, pos + 1)
        end = pos + 9 + ln
        if op in (_OP_DATA_END, _OP_FOOTER):
            return
        if op not in _KNOWN_OPS:
            pos = damaged(pos, f"not an MCAP record (opcode 0x{op:02x})")
            continue
        if end > size:
            nxt = _next_chunk(b, pos + 1, size)
            if nxt is None:
                report.truncated, report.stopped_at = True, pos
                report.skipped_bytes += size - pos
                report.problems.append(f"the file is cut short: a record of {ln} bytes at byte "
                                       f"{pos} runs past its end")
                return
            pos = damaged(pos, f"a record length ({ln} bytes) runs past the end of the file")
            continue
        if op == _OP_CHUNK:
            layout = _chunk_layout(b, pos, size)
            try:
                if layout is None or layout[0] != end:
                    raise _Damaged("its fields do not fit its length")
                inner = _chunk_records(b, layout)
            except _Damaged as e:
                report.damaged_chunks += 1
                span = f" (messages logged {layout[1] / 1e9:.3f} to {layout[2] / 1e9:.3f} s)" \
                    if layout is not None else ""
                pos = damaged(pos, f"damaged chunk{span}: {e}")
                continue
            yield from inner
        elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
            try:
                rec = _parse_record(op, b, pos + 9, end)
            except _Damaged as e:
                pos = damaged(pos, f"damaged record: {e}")
                continue
            yield op, rec
        pos = end
    if pos is not None:   # no data end record: the writer did not finish (killed, cut at a record)
        report.truncated, report.stopped_at = True, size
        report.problems.append("the file ends without its data end and footer records (its "
                               "writer did not finish)")


def _summarise(report: ReadReport, path: Path, size: int) -> None:
    if not report.problems:
        return
    report.complete = False
    head = (f"stopped after {report.messages} messages at byte {report.stopped_at} of {size}"
            if report.truncated else f"{report.messages} messages read")
    parts = []
    if report.damaged_chunks:
        parts.append(f"{report.damaged_chunks} damaged chunk(s) skipped")
    if report.skipped_bytes:
        parts.append(f"{report.skipped_bytes} of {size} bytes not read")
    report.error = (f"{path}: {head}" + (f", {', '.join(parts)}" if parts else "") + ": "
                    + "; ".join(report.problems[:5])
                    + (f"; and {len(report.problems) - 5} more" if len(report.problems) > 5 else ""))


def iter_messages(path: str | Path, topics: list[str] | None = None, report: ReadReport | None = None,
                  start_ns: int | None = None, end_ns: int | None = None):
    """Yield ``(topic, schema_name, message_encoding, data, log_time_ns, publish_time_ns)``.

    Reads the data section record by record without the summary, each chunk's CRC checked
    (MCAP spec: ``uncompressed_crc``, CRC-32 of the uncompressed records). A damaged chunk is
    skipped and the reading goes on at the next chunk whose fields and CRC check out, so one
    flipped bit costs one chunk, never the chunks after it, and never a silently changed
    sample; a truncated file (writer killed, copy cut short) yields every message of its
    complete chunks. ``report`` counts and says what was skipped (:class:`ReadReport`).
    ``schema_name`` is the imuflow schema (``ImuBatch``...) or the MCAP schema name for others
    (``sensor_msgs/msg/Imu``). The file is memory-mapped: memory stays at about a chunk.
    """
    import mmap

    report = report if report is not None else ReadReport()
    path = Path(path)
    size = path.stat().st_size
    if size == 0:
        report.complete, report.error = False, f"{path}: empty file, not an MCAP recording"
        return
    with open(path, "rb") as f:
        if f.read(8) != MCAP_MAGIC:
            report.complete, report.error = False, f"{path}: not an MCAP file (bad magic bytes)"
            return
        b = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    schemas: dict = {}
    channels: dict = {}
    try:
        for op, record in _records(b, size, report, path):
            if op == _OP_SCHEMA:
                schemas[record.id] = record
            elif op == _OP_CHANNEL:
                channels[record.id] = record
            else:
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
        _summarise(report, path, size)
    finally:
        b.close()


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

"""MAVLink ``.tlog`` and ArduPilot DataFlash ``.bin`` files: framing, readers, batch joining.

:func:`read_tlog` and :func:`read_dataflash` yield the decoder's batches from a file in bounded
memory (the files are read in chunks, never indexed whole); :func:`iter_tlog_frames` and
:func:`iter_dataflash` are the framing underneath (a tlog is a big-endian uint64 of Unix
microseconds before each MAVLink packet, as QGroundControl and MAVProxy write it; a DataFlash
log is ``A3 95 type`` messages laid out by their ``FMT`` message, ArduPilot's
``LogStructure.h``). :func:`concat_batches` joins the batches of several drains.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from imuflow import units
from imuflow.errors import UserInputError
from imuflow.io.mavlink.decoder import MavlinkDecoder


class MissingFileError(UserInputError, FileNotFoundError):
    """A ``.tlog`` or ``.bin`` that does not exist (a user error, and a FileNotFoundError)."""


def _existing(path: str | Path, kind: str, stats: dict | None,
              *counters: str) -> tuple[Path, dict]:
    """The path of a file that must exist, and the caller's ``stats`` with ``counters`` set."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{kind} file not found: {path}")
    if stats is None:
        stats = {}
    for name in counters:
        stats.setdefault(name, 0)
    return path, stats


class _Chunks:
    """A file read ``chunk_bytes`` at a time, each chunk after the bytes not yet consumed.

    Iterating gives the unconsumed rest of the previous chunks plus the next chunk (a last time
    at the end of the file, with :attr:`eof` set); the scanner says with :meth:`consumed` how
    many bytes it used, the rest waits for more. What :attr:`rest` holds after the end was never
    a whole record.
    """

    def __init__(self, f, chunk_bytes: int):
        self.f = f
        self.chunk_bytes = chunk_bytes
        self.rest = b""
        self.eof = False

    def __iter__(self) -> Iterator[bytes]:
        while not self.eof:
            more = self.f.read(self.chunk_bytes)
            self.eof = not more
            self.rest += more
            yield self.rest

    def consumed(self, n: int) -> None:
        self.rest = self.rest[n:]


def concat_batches(batches: Iterable[dict[str, dict[str, np.ndarray]]]) -> dict[str, dict[str, np.ndarray]]:
    """Join the drained batches of several drains into one batch per stream (offline use)."""
    parts: dict[str, list[dict]] = {}
    for b in batches:
        for name, batch in b.items():
            parts.setdefault(name, []).append(batch)
    return {name: {k: np.concatenate([p[k] for p in ps]) for k in ps[0]} for name, ps in parts.items()}


# ---------------------------------------------------------------------- tlog files
def _tlog_record_len(buf: bytes, pos: int, n: int) -> int:
    """Length of the tlog record at ``pos`` (timestamp and packet), 0 if no MAVLink packet
    starts after the timestamp, -1 if ``buf`` ends before its length is known."""
    if pos + 10 > n:
        return -1
    mk = buf[pos + 8]
    if mk == 0xFD:
        if pos + 11 > n:
            return -1
        return 8 + buf[pos + 9] + 12 + (13 if buf[pos + 10] & 1 else 0)
    if mk == 0xFE:
        return 8 + buf[pos + 9] + 8
    return 0


def iter_tlog_frames(path: str | Path, stats: dict | None = None,
                     chunk_bytes: int = 1 << 20) -> Iterator[tuple[int, bytes]]:
    """Yield ``(t_us, frame)`` from a ``.tlog``: a big-endian uint64 of Unix microseconds before
    each MAVLink packet (MAVLink 1 or 2, signed or not).

    A record is plausible if a MAVLink start byte follows its timestamp and the timestamp is
    within 3 days of the previous record's (as pymavlink's reader checks), or, where the
    times break (the first record, a damaged timestamp, a clock set), of the next record's: two
    records that agree re-anchor the clock, so one damaged timestamp costs its own record and
    never the rest of the file. Bytes that do not start a plausible record are skipped one by
    one and counted in ``stats["garbage_bytes"]``; a record cut off by the end of the file too.
    Memory stays at about ``chunk_bytes``.
    """
    path, stats = _existing(path, "tlog", stats, "garbage_bytes")
    unpack_q = struct.Struct(">Q").unpack_from
    max_jump = 3 * 24 * 3600 * 10**6
    last_ts = None
    with open(path, "rb") as f:
        chunks = _Chunks(f, chunk_bytes)
        for buf in chunks:
            pos = 0
            n = len(buf)
            garbage = 0
            while True:
                ln = _tlog_record_len(buf, pos, n)
                if ln < 0:
                    break
                if ln == 0:
                    pos += 1
                    garbage += 1
                    continue
                end = pos + ln
                if end > n:
                    break
                ts = unpack_q(buf, pos)[0]
                if last_ts is None or abs(ts - last_ts) > max_jump:
                    # no clock to compare with: the next record must agree with this one
                    ln2 = _tlog_record_len(buf, end, n)
                    if ln2 < 0 and not chunks.eof:
                        break                      # wait for the next record's bytes
                    if ln2 > 0 and abs(unpack_q(buf, end)[0] - ts) <= max_jump:
                        pass                       # two records agree: the clock is this one
                    elif not (ln2 < 0 and last_ts is None):   # (a lone last record is kept)
                        pos += 1
                        garbage += 1
                        continue
                last_ts = ts
                yield ts, buf[pos + 8:end]
                pos = end
            stats["garbage_bytes"] += garbage
            chunks.consumed(pos)
    stats["garbage_bytes"] += len(chunks.rest)


def read_tlog(path: str | Path, *, decoder: MavlinkDecoder | None = None,
              chunk_messages: int = 20_000, **decoder_kwargs) -> Iterator[dict[str, dict[str, np.ndarray]]]:
    """Yield batches ``{stream: batch}`` decoded from a MAVLink ``.tlog``, in bounded memory.

    Parameters
    ----------
    path : the ``.tlog`` file
    decoder : a decoder to use (to read its counters and streams afterwards); default a new
        :class:`MavlinkDecoder` with a 5 s reorder window (files have no latency to save)
    chunk_messages : messages decoded between two yields
    decoder_kwargs : passed to the new decoder

    The arrival time of each sample is the tlog's timestamp.
    """
    if chunk_messages < 1:
        raise ValueError(f"chunk_messages must be >= 1, got {chunk_messages!r}")
    if decoder is None:
        decoder_kwargs.setdefault("reorder_window_s", 5.0)
        decoder = MavlinkDecoder(**decoder_kwargs)
    elif decoder_kwargs:
        raise ValueError("pass either decoder or decoder keyword arguments, not both")
    stats = {"garbage_bytes": 0}
    feed = decoder.feed_frame
    n = frames = 0
    for ts, frame in iter_tlog_frames(path, stats):
        feed(frame, ts * units.US)
        n += 1
        frames += 1
        if n >= chunk_messages:
            n = 0
            decoder._c["garbage_bytes"] += stats["garbage_bytes"]
            stats["garbage_bytes"] = 0
            out = decoder.drain()
            if out:
                yield out
    decoder._c["garbage_bytes"] += stats["garbage_bytes"]
    out = decoder.drain(final=True)
    if out:
        yield out
    if not decoder.counters.get("decoded"):
        size = Path(path).stat().st_size
        what = "an empty file" if not size else \
            f"{size} bytes with no MAVLink packet after an 8-byte timestamp" if frames == 0 else \
            f"{frames} packet(s), none with a valid checksum (bad_crc {decoder.counters.get('bad_crc', 0)})"
        raise UserInputError(f"{path}: not a MAVLink telemetry log: {what}; a .tlog holds "
                             f"MAVLink packets, each after a big-endian uint64 of microseconds")


# ---------------------------------------------------------------------- DataFlash files
_DF_HEAD = b"\xa3\x95"
_DF_FMT_ID = 0x80
_DF_TYPES = {  # format char -> (numpy dtype, divisor or None), as pymavlink's DFReader reads them
    "a": ("<i2", None, (32,)), "b": ("i1", None), "B": ("u1", None), "g": ("<f2", None),
    "h": ("<i2", None), "H": ("<u2", None), "i": ("<i4", None), "I": ("<u4", None),
    "f": ("<f4", None), "d": ("<f8", None), "n": ("S4", None), "N": ("S16", None),
    "Z": ("S64", None), "c": ("<i2", 100.0), "C": ("<u2", 100.0), "e": ("<i4", 100.0),
    "E": ("<u4", 100.0), "L": ("<i4", 1e7), "M": ("u1", None), "q": ("<i8", None),
    "Q": ("<u8", None),
}
DATAFLASH_TYPES = ("IMU", "IMU2", "IMU3", "GPS", "GPS2", "GPA", "GPA2", "MAG", "MAG2", "MAG3", "ATT",
                   "AHR2")


def _df_dtype(fmt: str, columns: list[str]):
    fields, divs = [], {}
    for ch, col in zip(fmt, columns):
        spec = _DF_TYPES[ch]
        fields.append((col, spec[0], spec[2]) if len(spec) == 3 else (col, spec[0]))
        if spec[1] is not None:
            divs[col] = spec[1]
    return np.dtype(fields), divs


def iter_dataflash(path: str | Path, types: Iterable[str] = DATAFLASH_TYPES, stats: dict | None = None,
                   chunk_bytes: int = 1 << 22) -> Iterator[tuple[str, dict[str, np.ndarray]]]:
    """Yield ``(name, columns)`` blocks of the wanted message types of an ArduPilot ``.bin``.

    The file is read in chunks (bounded memory): each message is ``A3 95 type`` then a body
    laid out by the ``FMT`` message of that type. Columns come as numpy arrays with the format
    multipliers applied (``c C e E`` divided by 100, ``L`` by 1e7), as pymavlink's DFReader
    gives them. Bytes that do not start a known message are skipped and counted in
    ``stats["garbage_bytes"]``.
    """
    path, stats = _existing(path, "DataFlash", stats, "garbage_bytes", "messages", "bad_formats")
    want = set(types)
    lengths = {_DF_FMT_ID: 89}
    fmts: dict[int, tuple[str, np.dtype, dict]] = {}
    seen_fmt: dict[int, tuple] = {}
    fmt_unpack = struct.Struct("<BB4s16s64s").unpack_from
    with open(path, "rb") as f:
        chunks = _Chunks(f, chunk_bytes)
        for buf in chunks:
            n = len(buf)
            pos = 0
            offs: dict[int, list[int]] = {}
            garbage = 0
            count = 0
            while pos + 3 <= n:
                if buf[pos] != 0xA3 or buf[pos + 1] != 0x95:
                    j = buf.find(_DF_HEAD, pos + 1)
                    if j < 0:
                        j = n - 1
                    garbage += j - pos
                    pos = j
                    continue
                typ = buf[pos + 2]
                ln = lengths.get(typ)
                if ln is None:
                    garbage += 1
                    pos += 1
                    continue
                if pos + ln > n:
                    break
                count += 1
                if typ == _DF_FMT_ID:
                    ftype, flen, name, fmt, cols = fmt_unpack(buf, pos + 3)
                    name = name.split(b"\0")[0].decode("ascii", "replace")
                    fmt = fmt.split(b"\0")[0].decode("ascii", "replace")
                    cols = cols.split(b"\0")[0].decode("ascii", "replace").split(",")
                    known = seen_fmt.get(ftype)
                    if known is not None or ftype in lengths:
                        # ArduPilot defines each type once (FMT itself as 89 bytes): another
                        # definition is damage, and taking it would misread that type
                        if known != (name, fmt, cols, flen) and \
                                not (ftype == _DF_FMT_ID and flen == lengths[ftype]):
                            stats["bad_formats"] += 1
                        pos += ln
                        continue
                    lengths[ftype] = flen
                    seen_fmt[ftype] = (name, fmt, cols, flen)
                    if flen < 3:
                        stats["bad_formats"] += 1
                        lengths.pop(ftype)
                    elif name in want:
                        try:
                            dt, divs = _df_dtype(fmt, cols)
                        except (KeyError, ValueError, TypeError):
                            dt = None
                        if dt is None or dt.itemsize != flen - 3:
                            stats["bad_formats"] += 1
                        else:
                            fmts[ftype] = (name, dt, divs)
                elif typ in fmts:
                    offs.setdefault(typ, []).append(pos)
                pos += ln
            stats["garbage_bytes"] += garbage
            stats["messages"] += count
            if offs:
                a = np.frombuffer(buf, np.uint8)
                # GPA blocks first: ArduPilot writes GPA right after the GPS fix it qualifies,
                # with the same TimeUS, and the GPS rows look their GPA up
                for typ, o in sorted(offs.items(),
                                     key=lambda kv: (not fmts[kv[0]][0].startswith("GPA"), kv[1][0])):
                    name, dt, divs = fmts[typ]
                    idx = np.asarray(o, np.int64)[:, None] + np.arange(3, 3 + dt.itemsize)
                    rec = np.ascontiguousarray(a[idx]).view(dt).reshape(-1)
                    cols = {}
                    for col in dt.names:
                        x = rec[col]
                        if col in divs:
                            x = x.astype(np.float64) / divs[col]
                        cols[col] = x
                    yield name, cols
            chunks.consumed(pos)
    stats["garbage_bytes"] += len(chunks.rest)


def read_dataflash(path: str | Path, *, decoder: MavlinkDecoder | None = None,
                   chunk_bytes: int = 1 << 22, **decoder_kwargs) -> Iterator[dict[str, dict[str, np.ndarray]]]:
    """Yield batches ``{stream: batch}`` from an ArduPilot DataFlash ``.bin``, in bounded memory.

    IMU / IMU2 / IMU3 (instance from the ``I`` field of newer logs, else from the name) become
    ``imu<i>``; GPS / GPS2 become ``gnss<i>`` with accuracies from the matching GPA; ATT and
    AHR2 become ``ref_attitude`` / ``ref_ahrs2``. ``arrival_ns`` equals ``t_ns`` (the log is
    written on board). A DataFlash log holds one boot (ArduPilot starts a new file per boot), so
    no reboot detection is applied; times going back are dropped and counted.
    """
    if decoder is None:
        decoder_kwargs.setdefault("reorder_window_s", 5.0)
        decoder_kwargs.setdefault("autopilot", "ardupilot")
        decoder = MavlinkDecoder(**decoder_kwargs)
    elif decoder_kwargs:
        raise ValueError("pass either decoder or decoder keyword arguments, not both")
    stats = {"garbage_bytes": 0, "messages": 0, "bad_formats": 0}
    seen = 0
    for name, cols in iter_dataflash(path, stats=stats, chunk_bytes=chunk_bytes):
        decoder._c["decoded"] += stats["messages"] - seen
        seen = stats["messages"]
        decoder.feed_dataflash(name, cols)
        out = decoder.drain()
        if out:
            yield out
    decoder._c["decoded"] += stats["messages"] - seen
    decoder._c["garbage_bytes"] += stats["garbage_bytes"]
    decoder._c["bad_data"] += stats["bad_formats"]
    out = decoder.drain(final=True)
    if out:
        yield out
    if not stats["messages"]:
        size = Path(path).stat().st_size
        what = "an empty file" if not size else f"{size} bytes without one A3 95 message"
        raise UserInputError(f"{path}: not an ArduPilot DataFlash log: {what}")

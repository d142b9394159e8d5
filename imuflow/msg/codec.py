"""Codecs derived from the Protocol Buffers schemas in ``schemas/imuflow/v1``.

The bytes are ordinary protobuf (what Foxglove, Rerun and any protobuf library read), but the
large parallel arrays of a batch are packed repeated fixed-width fields, and for those this
module goes straight between the wire bytes and numpy (``np.frombuffer`` / ``tobytes``)
instead of through Python lists. Which fields take that path is read from the message
descriptor, so nothing here repeats the schema: a field added to a ``.proto`` file is picked
up when the modules are regenerated (``make schemas``).

Wire format reference: https://protobuf.dev/programming-guides/encoding/ (packed repeated
fields are one LEN record whose payload is the little-endian values back to back; a parser
must also accept the same field split over several records, and unpacked records).
"""

from __future__ import annotations

import operator

import numpy as np
from google.protobuf import descriptor_pb2
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import DecodeError

from imuflow.v1 import (allan_pb2, clock_pb2, common_pb2, gnss_pb2, imu_pb2, mag_pb2, nav_pb2,
                        status_pb2, vibration_pb2)

SCHEMA_VERSION = 1
"""Version of the schemas in this tree; carried in every ``Header.schema_version``."""

MESSAGE_TYPES = {
    "ImuBatch": imu_pb2.ImuBatch,
    "MagBatch": mag_pb2.MagBatch,
    "GnssFix": gnss_pb2.GnssFix,
    "NavState": nav_pb2.NavState,
    "AllanModel": allan_pb2.AllanModel,
    "SpectrumPeaks": vibration_pb2.SpectrumPeaks,
    "RotorSpeed": vibration_pb2.RotorSpeed,
    "NodeStatus": status_pb2.NodeStatus,
    "Clock": clock_pb2.Clock,
}
"""Schema name (as written in manifests) -> generated protobuf class."""

Header = common_pb2.Header
EndOfStream = common_pb2.EndOfStream

_FIXED_DTYPES = {
    FieldDescriptor.TYPE_DOUBLE: np.dtype("<f8"),
    FieldDescriptor.TYPE_FLOAT: np.dtype("<f4"),
    FieldDescriptor.TYPE_FIXED64: np.dtype("<u8"),
    FieldDescriptor.TYPE_SFIXED64: np.dtype("<i8"),
    FieldDescriptor.TYPE_FIXED32: np.dtype("<u4"),
    FieldDescriptor.TYPE_SFIXED32: np.dtype("<i4"),
}
_WIRE_FIXED64, _WIRE_LEN, _WIRE_FIXED32, _WIRE_VARINT = 1, 2, 5, 0


class CodecError(ValueError):
    """Bytes that are not a valid message of the expected schema."""


def _read_varint(buf: bytes, pos: int, end: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= end:
            raise CodecError(f"truncated varint at byte {pos}")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7
        if shift > 63:
            raise CodecError(f"varint longer than 10 bytes at byte {pos}")


_ONE_BYTE = [bytes((i,)) for i in range(0x80)]


def _varint(value: int) -> bytes:
    if value < 0x80:
        return _ONE_BYTE[value]
    if value < 0x4000:
        return bytes(((value & 0x7F) | 0x80, value >> 7))
    out = bytearray()
    while True:
        b = value & 0x7F
        value >>= 7
        if value:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _add(found: dict, num: int, arr: np.ndarray) -> None:
    """Keep ``arr`` for field ``num``; a field seen again (split or unpacked) collects a list."""
    prev = found.get(num)
    if prev is None:
        found[num] = arr
    elif isinstance(prev, list):
        prev.append(arr)
    else:
        found[num] = [prev, arr]


class Message:
    """A decoded message: protobuf fields plus its big arrays as numpy.

    Attributes
    ----------
    schema : str
        Schema name, e.g. ``"ImuBatch"``.
    header : imuflow.v1.Header
        Sequence number, sender, incarnation, end-of-stream marker.
    fields : protobuf message
        Every field that is not a packed array (``fields.sensor_id``, ...).
    arrays : dict of str to numpy.ndarray
        The packed fixed-width repeated fields, read-only views of the received bytes.
    raw : bytes
        The bytes the message was decoded from.
    header_span : (int, int) or None
        Where in ``raw`` its one header field lies (tag to end), so that a stage passing the
        message on can replace the header and send the rest as received
        (:meth:`Codec.with_header`); None if it has none, or more than one.
    decoded : tuple of numpy.ndarray or None
        The arrays as decoded from ``raw`` (None if not decoded): a stage that replaces one
        (``msg.arrays = dict(msg.arrays, ...)``) makes ``raw`` stale, and it is encoded again.
    """

    __slots__ = ("schema", "fields", "arrays", "raw", "header_span", "decoded")

    def __init__(self, schema: str, fields, arrays: dict[str, np.ndarray], raw: bytes = b"",
                 header_span: tuple[int, int] | None = None):
        self.schema = schema
        self.fields = fields
        self.arrays = arrays
        self.raw = raw  # the received bytes (what a recorder stores)
        self.header_span = header_span
        self.decoded = tuple(arrays.values()) if header_span is not None else None

    def arrays_as_received(self) -> bool:
        """True while ``arrays`` are the very arrays decoded from ``raw`` (none replaced)."""
        d = self.decoded
        a = self.arrays
        return d is not None and len(a) == len(d) and all(map(operator.is_, a.values(), d))

    @property
    def header(self):
        return self.fields.header

    @property
    def is_eos(self) -> bool:
        return self.fields.header.HasField("eos")

    def __len__(self) -> int:
        """Number of samples: the length of the first array that is present."""
        for a in self.arrays.values():
            if a.size:
                return a.size
        return 0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def require(self, *names: str) -> int:
        """The number of samples, checking that each array ``names`` has one value per
        sample (an empty array passes the codec's length check but is not a column);
        :class:`CodecError` names those that do not."""
        n = len(self)
        short = [f"{k} ({self.arrays[k].size})" for k in names if self.arrays[k].size != n]
        if short:
            raise CodecError(f"{self.schema} of {n} samples lacks values in "
                             f"{', '.join(short)}")
        return n

    def stack(self, *names: str) -> np.ndarray:
        """Columns ``names`` as one (n, len(names)) float array (e.g. gyro_x, gyro_y, gyro_z)."""
        return np.column_stack([self.arrays[n] for n in names])

    def __repr__(self) -> str:
        h = self.fields.header
        return f"<{self.schema} from {h.node!r} seq={h.seq} n={len(self)}{' EOS' if self.is_eos else ''}>"


class Codec:
    """Encoder/decoder for one schema, derived from its protobuf descriptor.

    Parameters
    ----------
    schema : str
        A key of :data:`MESSAGE_TYPES`.
    """

    def __init__(self, schema: str):
        if schema not in MESSAGE_TYPES:
            raise ValueError(f"unknown schema {schema!r}; known: {', '.join(sorted(MESSAGE_TYPES))}")
        self.schema = schema
        self.cls = MESSAGE_TYPES[schema]
        self.descriptor = self.cls.DESCRIPTOR
        # field number -> (name, dtype) for packed repeated fixed-width fields
        self.array_fields: dict[int, tuple[str, np.dtype]] = {}
        self.array_by_name: dict[str, tuple[int, np.dtype]] = {}
        for f in self.descriptor.fields:
            if f.is_repeated and f.type in _FIXED_DTYPES:
                self.array_fields[f.number] = (f.name, _FIXED_DTYPES[f.type])
                self.array_by_name[f.name] = (f.number, _FIXED_DTYPES[f.type])
        self._tags = {num: _varint((num << 3) | _WIRE_LEN) for num in self.array_fields}
        self._array_info = {num: (name, dtype, dtype.itemsize)
                            for num, (name, dtype) in self.array_fields.items()}
        self._empty = {num: np.empty(0, dtype=dtype) for num, (_, dtype) in self.array_fields.items()}
        for a in self._empty.values():
            a.flags.writeable = False
        self._header_num = self.descriptor.fields_by_name["header"].number
        self._header_tag = _varint((self._header_num << 3) | _WIRE_LEN)

    # -- encoding -------------------------------------------------------------------------
    def encode(self, header, fields: dict | None = None, arrays: dict | None = None) -> bytes:
        """Serialise a message.

        Parameters
        ----------
        header : imuflow.v1.Header
        fields : dict, optional
            Non-array fields (``{"sensor_id": "sim", "nominal_rate_hz": 100.0}``).
        arrays : dict of str to array_like, optional
            Array fields by name; each converted to the field's wire dtype.
        """
        msg = self.cls(**(fields or {}))
        msg.header.CopyFrom(header)
        parts = [msg.SerializeToString()]
        for name, values in (arrays or {}).items():
            try:
                num, dtype = self.array_by_name[name]
            except KeyError:
                raise ValueError(
                    f"{self.schema} has no array field {name!r}; array fields: "
                    f"{', '.join(self.array_by_name)}") from None
            payload = np.ascontiguousarray(values, dtype=dtype).tobytes()
            if payload:
                parts.append(self._tags[num])
                parts.append(_varint(len(payload)))
                parts.append(payload)
        return b"".join(parts)

    def encode_eos(self, header, reason: str, messages: int, samples: int, tag: bytes = b"") -> bytes:
        """The end-of-stream message: arrays empty, ``header.eos`` set (``tag``: see
        :func:`imuflow.runtime.eos.eos_tag`)."""
        h = Header()
        h.CopyFrom(header)
        h.eos.CopyFrom(EndOfStream(messages=messages, samples=samples, reason=reason, tag=tag))
        return self.encode(h)

    def with_header(self, msg: Message, header) -> bytes | None:
        """``msg`` as received with its header replaced by ``header``: the bytes a stage that
        passes a message on unchanged sends, without decoding and encoding its arrays again.
        None if ``msg`` is not one of this schema's with exactly one header field, or if its
        arrays are not those decoded from its bytes any more (a stage replaced one)."""
        if msg.schema != self.schema or msg.header_span is None or not msg.arrays_as_received():
            return None
        start, stop = msg.header_span
        h = header.SerializeToString()
        return b"".join((self._header_tag, _varint(len(h)), h, msg.raw[:start], msg.raw[stop:]))

    # -- decoding -------------------------------------------------------------------------
    def decode(self, data: bytes) -> Message:
        """Parse bytes into a :class:`Message`; raise :class:`CodecError` if they are not one.

        The array fields become read-only numpy views of the bytes (no copy); the other
        fields are parsed by protobuf. This loop is the per-message cost of every stage's
        input (about 1000 messages/s per hop at 1 kHz batch 1), so the common one-byte tags
        and lengths are read inline.
        """
        buf = bytes(data)
        end = len(buf)
        pos = 0
        rest: list[bytes] = []
        found: dict[int, object] = {}          # number -> array, or list of arrays if repeated
        array_fields = self._array_info
        header_num = self._header_num
        header_span = None
        n_headers = 0
        u8 = np.frombuffer(buf, dtype=np.uint8)   # arrays are views of its slices
        try:
            while pos < end:
                start = pos
                key = buf[pos]
                if key < 0x80:
                    pos += 1
                else:
                    key, pos = _read_varint(buf, pos, end)
                num, wire = key >> 3, key & 7
                if num == 0:
                    raise CodecError(f"field number 0 at byte {start}")
                if wire == _WIRE_LEN:
                    if pos + 1 < end and buf[pos] >= 0x80 and buf[pos + 1] < 0x80:
                        length = (buf[pos] & 0x7F) | (buf[pos + 1] << 7)   # 128 B to 16 KiB
                        pos += 2
                    elif pos < end and buf[pos] < 0x80:
                        length = buf[pos]
                        pos += 1
                    else:
                        length, pos = _read_varint(buf, pos, end)
                    if pos + length > end:
                        raise CodecError(
                            f"field {num} at byte {start} claims {length} bytes, {end - pos} remain")
                    info = array_fields.get(num)
                    if info is not None:
                        name, dtype, size = info
                        if length % size:
                            raise CodecError(
                                f"field {name} has {length} bytes, not a multiple of {size}")
                        arr = u8[pos:pos + length].view(dtype)
                        if num in found:
                            _add(found, num, arr)
                        else:
                            found[num] = arr
                    else:
                        if num == header_num:
                            n_headers += 1
                            header_span = (start, pos + length)
                        rest.append(buf[start:pos + length])
                    pos += length
                elif wire == _WIRE_VARINT:
                    _, pos = _read_varint(buf, pos, end)
                    rest.append(buf[start:pos])
                elif wire == _WIRE_FIXED64 or wire == _WIRE_FIXED32:
                    pos += 8 if wire == _WIRE_FIXED64 else 4
                    if pos > end:
                        raise CodecError(f"truncated fixed-width field {num} at byte {start}")
                    info = array_fields.get(num)
                    if info is not None:  # unpacked encoding of an array field
                        _add(found, num, u8[pos - info[2]:pos].view(info[1]))
                    else:
                        rest.append(buf[start:pos])
                else:
                    raise CodecError(f"unsupported wire type {wire} for field {num} at byte {start}")
            fields = self.cls.FromString(b"".join(rest))
        except CodecError as e:
            raise CodecError(f"cannot decode {self.schema} from {end} bytes: {e}") from None
        except (DecodeError, RuntimeError, ValueError) as e:
            raise CodecError(f"cannot decode {self.schema} from {end} bytes: {e}") from None
        arrays = {}
        empty = self._empty
        for num, info in array_fields.items():
            arr = found.get(num)
            if arr is None:
                arr = empty[num]
            elif arr.__class__ is list:
                arr = np.concatenate(arr)
            arrays[info[0]] = arr
        self.check_lengths(arrays)
        return Message(self.schema, fields, arrays, buf,
                       header_span if n_headers == 1 else None)

    def check_lengths(self, arrays: dict[str, np.ndarray]) -> None:
        """Raise :class:`CodecError` unless every non-empty array has the same length.

        ``NavState.std`` is 15 values per sample and is checked against 15 n.
        """
        n = None
        for name, arr in arrays.items():
            if not arr.size:
                continue
            size = arr.size // 15 if name == "std" else arr.size
            if name == "std" and arr.size % 15:
                raise CodecError(f"{self.schema}.std has {arr.size} values, not a multiple of 15")
            if n is None:
                n, first = size, name
            elif size != n:
                raise CodecError(
                    f"{self.schema}.{name} has {size} samples but {first} has {n}: "
                    "array fields of a batch must have the same length (or be empty)")

    def file_descriptor_set(self) -> bytes:
        """The serialized FileDescriptorSet of this schema and its imports (the MCAP schema)."""
        return file_descriptor_set(self.descriptor)


def file_descriptor_set(descriptor) -> bytes:
    """Serialized ``FileDescriptorSet`` holding ``descriptor``'s file and its dependencies."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd):
        if fd.name in seen:
            return
        for dep in fd.dependencies:
            add(dep)
        seen.add(fd.name)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        fds.file.append(proto)

    add(descriptor.file)
    return fds.SerializeToString()


_CODECS: dict[str, Codec] = {}


def codec(schema: str) -> Codec:
    """The shared :class:`Codec` of ``schema``."""
    c = _CODECS.get(schema)
    if c is None:
        c = _CODECS[schema] = Codec(schema)
    return c

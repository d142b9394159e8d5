"""Vectorised CDR encoding of fixed-layout ROS 2 messages: a whole batch in one numpy pass.

ROS 2 serialises messages in OMG CDR (XCDR1, little endian: the 4-byte encapsulation header
``00 01 00 00``, then each primitive aligned to its own size, counted from the end of that
header; a string is a uint32 length including the terminating NUL, then its bytes). A
message whose strings are the same for every sample (a topic's ``frame_id``) has one layout
for all of them, so a batch is one numpy structured array with the fields at their CDR
offsets, and each message one slice of its bytes. That replaces a Python dict per sample and
a per-field encoder (mcap-ros2-support's dynamic writer) in the per-sample export.

Reference: OMG "Common Object Request Broker Architecture (CORBA), Part 2: Interoperability",
section 9.3 (CDR), and the ROS 2 ``rmw`` Fast-CDR serialisation it follows; the tests decode
the bytes with mcap-ros2-support and rosbags.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CdrLayout"]

ENCAPSULATION = b"\x00\x01\x00\x00"   # CDR_LE
_SIZES = {"i1": 1, "u1": 1, "i2": 2, "u2": 2, "i4": 4, "u4": 4, "f4": 4, "f8": 8, "i8": 8}


class CdrLayout:
    """The byte layout of one message type with fixed strings (see the module docstring).

    Parameters
    ----------
    fields : sequence of tuples
        In message order: ``(name, type)`` or ``(name, type, count)`` for a primitive
        (``type`` one of ``i1 u1 i2 u2 i4 u4 f4 f8 i8``; ``count`` for a fixed array, e.g. a
        ``float64[9]`` covariance), or ``(name, "string", text)`` for a string that is the same
        in every message.
    """

    def __init__(self, fields):
        names, formats, offsets = ["_encapsulation"], ["V4"], [0]
        self.constants = {"_encapsulation": np.frombuffer(ENCAPSULATION, "V4")[0]}
        pos = 0                                   # offset after the encapsulation header
        for spec in fields:
            name, kind = spec[0], spec[1]
            if kind == "string":
                raw = str(spec[2]).encode() + b"\0"
                pos = _align(pos, 4)
                names += [f"{name}.len", name]
                formats += ["<u4", f"V{len(raw)}"]
                offsets += [4 + pos, 4 + pos + 4]
                self.constants[f"{name}.len"] = len(raw)
                self.constants[name] = np.frombuffer(raw, f"V{len(raw)}")[0]
                pos += 4 + len(raw)
                continue
            size = _SIZES[kind]
            count = spec[2] if len(spec) > 2 else 1
            pos = _align(pos, size)
            names.append(name)
            formats.append((f"<{kind}", (count,)) if count > 1 else f"<{kind}")
            offsets.append(4 + pos)
            pos += size * count
        self.size = 4 + pos
        self.dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                               "itemsize": self.size})
        self.fields = [n for n in names if n not in self.constants]

    def encode(self, n: int, **columns) -> list[bytes]:
        """``n`` messages: every non-constant field from ``columns`` ((n,) or (n, count) arrays,
        or a value broadcast to all). Returns one ``bytes`` per message."""
        missing = [f for f in self.fields if f not in columns]
        if missing:
            raise KeyError(f"no values for {', '.join(missing)}")
        arr = np.zeros(n, dtype=self.dtype)
        for name, value in self.constants.items():
            arr[name] = value
        for name in self.fields:
            arr[name] = columns[name]
        buf = arr.tobytes()
        s = self.size
        return [buf[i * s:(i + 1) * s] for i in range(n)]


def _align(pos: int, size: int) -> int:
    return (pos + size - 1) // size * size

"""ROS 2 bags without ROS: reading bag folders (``metadata.yaml`` with ``.db3`` or ``.mcap``
files) through the ``rosbags`` package, and writing what rosbag2 writes.

Reading: :class:`BagReader` opens a bag folder, a lone ``.db3`` (SQLite 3 storage) or a
ROS 2 ``.mcap`` with rosbags' ``AnyReader``; message definitions come from the bag, else from
the ROS 2 Humble type store (Humble's SQLite bags carry none). Messages are decoded to
rosbags' dataclasses, whose attributes (``header.stamp.sec``, ``angular_velocity.x``) are
those :mod:`imuflow.io.ros2` reads.

Writing: :class:`BagWriter` writes one ``.mcap`` file as rosbag2's MCAP storage plugin does
(profile ``ros2``, schema encoding ``ros2msg`` with the full definition text, message encoding
``cdr``, each channel's ``offered_qos_profiles``), or a bag folder: that file inside and the
``metadata.yaml`` of rosbag2 version 5 (ROS 2 Humble; later distributions read it), so that
``ros2 bag info`` / ``ros2 bag play`` take it. The offered QoS is what a default rclcpp
publisher offers, as rosbag2 records it: reliable, volatile, automatic liveliness, infinite
deadline and lifespan. Nothing is left behind on failure (:meth:`BagWriter.abort`).

References: rosbag2 ``rosbag2_storage/src/rosbag2_storage/metadata_io.cpp`` (the YAML),
``rosbag2_storage_mcap`` (the MCAP layout), ``rosbag2_transport/qos.cpp`` (the QoS YAML).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import yaml

from imuflow.errors import UserInputError

__all__ = ["BagReader", "BagWriter", "is_bag", "OFFERED_QOS", "BAG_SUFFIXES"]

BAG_SUFFIXES = (".db3",)
"""Lone storage files read as a bag (a ROS 2 ``.mcap`` is read by :mod:`imuflow.io.mcap_io`)."""

OFFERED_QOS = """- history: 3
  depth: 0
  reliability: 1
  durability: 2
  deadline:
    sec: 2147483647
    nsec: 4294967295
  lifespan:
    sec: 2147483647
    nsec: 4294967295
  liveliness: 1
  liveliness_lease_duration:
    sec: 2147483647
    nsec: 4294967295
  avoid_ros_namespace_conventions: false"""
"""``offered_qos_profiles`` as rosbag2 (Humble) records it for a default publisher: history
unknown (3), reliable (1), volatile (2), automatic liveliness (1), infinite durations."""


def is_bag(path: str | Path) -> bool:
    """A bag folder (with ``metadata.yaml``) or a lone SQLite 3 bag file."""
    path = Path(path)
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or \
        (path.is_file() and path.suffix.lower() in BAG_SUFFIXES)


class BagReader:
    """A ROS 2 bag read with rosbags (module docstring).

    Attributes
    ----------
    topics : dict
        topic -> (message type, message count).
    start_ns, end_ns : int
        Receive times of the first and last message, ns.
    """

    def __init__(self, path: str | Path):
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        try:
            self._reader = AnyReader([self.path],
                                     default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            self._reader.open()
        except (AnyReaderError, FileNotFoundError, ValueError, KeyError) as e:
            raise UserInputError(f"{self.path}: not a readable ROS 2 bag: {e}") from None
        r = self._reader
        self.topics = {c.topic: (c.msgtype, int(c.msgcount)) for c in r.connections}
        self.start_ns = int(r.start_time) if r.message_count else 0
        self.end_ns = int(r.end_time) - 1 if r.message_count else 0
        self._error = AnyReaderError

    def messages(self, topics=None, start_ns=None, end_ns=None):
        """Yield ``(topic, msgtype, data, receive time ns)`` in time order."""
        conns = [c for c in self._reader.connections if topics is None or c.topic in topics]
        if topics is not None and not conns:
            return
        stop = None if end_ns is None else end_ns + 1
        for conn, t, data in self._reader.messages(conns, start=start_ns, stop=stop):
            yield conn.topic, conn.msgtype, data, int(t)

    def decode(self, data: bytes, msgtype: str):
        """A message as rosbags' dataclass (attributes as the ROS message's fields)."""
        from imuflow.io.ros2 import RosDecodeError

        try:
            return self._reader.deserialize(data, msgtype)
        except (self._error, Exception) as e:   # a bag with a damaged or foreign message
            raise RosDecodeError(f"cannot decode {msgtype}: {e}") from None

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class BagWriter:
    """Writes ROS 2 messages (CDR bytes) as a ROS 2 ``.mcap`` or a bag folder (module
    docstring), into a ``.part`` name first: :meth:`close` renames it into place,
    :meth:`abort` removes it.

    Parameters
    ----------
    out : path
        ``NAME.mcap``: one file; anything else: a bag folder ``NAME/`` holding
        ``metadata.yaml`` and ``NAME_0.mcap``. An existing folder is refused (as ``ros2 bag
        record`` does); an existing file is replaced.
    """

    def __init__(self, out: str | Path):
        from mcap.writer import CompressionType, Writer

        self.out = Path(out)
        self.folder = self.out.suffix.lower() != ".mcap"
        if self.folder and self.out.exists():
            raise UserInputError(f"{self.out}: exists; a ROS 2 bag folder is written new "
                                 f"(remove it or name another; OUT.mcap writes one file)")
        self.tmp = self.out.with_name(self.out.name + ".part")
        if self.tmp.exists():
            shutil.rmtree(self.tmp) if self.tmp.is_dir() else self.tmp.unlink()
        if self.folder:
            self.tmp.mkdir(parents=True)
            self.file_name = f"{self.out.name}_0.mcap"
            self._file = open(self.tmp / self.file_name, "wb")
        else:
            self.tmp.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.tmp, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="imuflow")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None

    def _channel(self, topic: str, msgtype: str) -> int:
        from imuflow.io.ros2_out import MSGDEFS

        ch = self._channels.get(topic)
        if ch is None:
            sid = self._schemas.get(msgtype)
            if sid is None:
                sid = self._schemas[msgtype] = self._writer.register_schema(
                    msgtype, "ros2msg", MSGDEFS[msgtype].encode())
            ch = self._channels[topic] = self._writer.register_channel(
                topic, "cdr", sid, metadata={"offered_qos_profiles": OFFERED_QOS})
            self.types[topic] = msgtype
            self.counts[topic] = 0
        return ch

    def write(self, topic: str, msgtype: str, messages, t_ns) -> None:
        """Append CDR ``messages`` of ``msgtype`` on ``topic`` at receive times ``t_ns`` (ns)."""
        if not len(messages):
            return
        ch = self._channel(topic, msgtype)
        add = self._writer.add_message
        seq = self.counts[topic]
        for i, data in enumerate(messages):
            t = int(t_ns[i])
            add(ch, log_time=t, data=data, publish_time=t, sequence=(seq + i) & 0xFFFFFFFF)
        self.counts[topic] = seq + len(messages)
        lo, hi = int(min(t_ns)), int(max(t_ns))
        self.first_ns = lo if self.first_ns is None else min(self.first_ns, lo)
        self.last_ns = hi if self.last_ns is None else max(self.last_ns, hi)

    def add_metadata(self, name: str, data: dict) -> None:
        """An MCAP metadata record (string keys and values)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def close(self) -> Path:
        """Finish the file (and the folder's ``metadata.yaml``), move it into place."""
        self._writer.finish()
        self._file.close()
        if self.folder:
            (self.tmp / "metadata.yaml").write_text(yaml.safe_dump(self.metadata(),
                                                                   sort_keys=False))
            os.replace(self.tmp, self.out)
        else:
            os.replace(self.tmp, self.out)
        return self.out

    def abort(self) -> None:
        """Close and remove what was written."""
        try:
            self._file.close()
        finally:
            if self.tmp.is_dir():
                shutil.rmtree(self.tmp, ignore_errors=True)
            else:
                self.tmp.unlink(missing_ok=True)

    def metadata(self) -> dict:
        """The bag folder's ``metadata.yaml`` content (rosbag2 version 5)."""
        total = sum(self.counts.values())
        start = self.first_ns or 0
        duration = (self.last_ns - start) if self.last_ns is not None else 0
        topics = [{"topic_metadata": {"name": t, "type": self.types[t],
                                      "serialization_format": "cdr",
                                      "offered_qos_profiles": OFFERED_QOS},
                   "message_count": n} for t, n in self.counts.items()]
        return {"rosbag2_bagfile_information": {
            "version": 5, "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total, "topics_with_message_count": topics,
            "compression_format": "", "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{"path": self.file_name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": total}]}}

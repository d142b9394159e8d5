"""What a replay of a recording will send: topics, their outputs, span, rates, remapping.

A replay reads imuflow MCAP recordings and ROS 2 bags (a ROS 2 ``.mcap``, a bag folder, a
``.db3``) through :mod:`imuflow.io.readers`. The plan is made by one pass over the
messages' metadata (not decoding the payloads except for a few ROS IMU stamps to estimate the
rate), so a user learns up front which recorded topic feeds which output and where each is
republished, and a file that cannot be replayed (not a recording, empty, a flight log that
another source reads) is refused with a clear message before the pipeline starts sending.

Remapping follows ``ros2 bag play --remap``: ``FROM:=TO`` republishes the recorded topic
``FROM`` on the key ``TO``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from imuflow.errors import UserInputError
from imuflow.io import ros2
from imuflow.msg.codec import MESSAGE_TYPES


class ReplayError(UserInputError):
    """A file that cannot be replayed (not a recording, empty, no usable topic); ``field``
    names the param at fault (``path``, ``topics``, ``remap``, ``imu_topic``...)."""

    def __init__(self, message: str, field: str = "path"):
        super().__init__(message)
        self.field = field


def parse_remaps(remaps) -> dict:
    """``["FROM:=TO", ...]`` as {FROM: TO}; ReplayError naming a malformed one."""
    out = {}
    for r in remaps or ():
        src, sep, dst = str(r).partition(":=")
        if not sep or not src or not dst:
            raise ReplayError(f"remap {r!r}: accepted FROM:=TO (a recorded topic, the key to "
                              f"republish it on)", "remap")
        out[src] = dst
    return out


@dataclass
class ReplayPlan:
    path: str
    topics: dict                       # topic -> (schema, encoding, count)
    topic_of: dict = field(default_factory=dict)   # output -> topic
    output_of: dict = field(default_factory=dict)  # topic -> output
    first_log_ns: int = 0
    span_ns: int = 0
    ros_imu_rate_hz: float = 0.0
    reader: object = None              # the LogReader (records, decode_ros)
    remap: dict = field(default_factory=dict)      # recorded topic -> republished key
    only: list | None = None           # the recorded topics replayed (None: all)
    imuflow_schemas: frozenset = frozenset(MESSAGE_TYPES)

    @classmethod
    def from_file(cls, path: str, imu_topic="auto", gnss_topic="auto", truth_topic="auto",
                  mag_topic="auto", velocity_topic="auto", topics=None, remap=None):
        """The plan of replaying ``path``; ``topics`` limits it to those recorded topics,
        ``remap`` (``FROM:=TO`` strings) renames republished ones."""
        from imuflow.io.readers import FORMATS, detect_format, open_log

        try:
            fmt = detect_format(path)
            if fmt not in ("mcap", "rosbag2"):
                source = {"ulog": "source_ulog", "tlog": "source_mavlink",
                          "dataflash": "source_mavlink"}.get(fmt)
                use = f"read it with {source} in a pipeline, or " if source else ""
                raise ReplayError(f"{path}: a {FORMATS[fmt]}: a replay reads MCAP recordings "
                                  f"and ROS 2 bags; {use}convert it: imuflow export mcap "
                                  f"{path} OUT.mcap")
            reader = open_log(path)
        except ReplayError:
            raise
        except UserInputError as e:
            raise ReplayError(str(e)) from None
        only = list(topics) if topics else None
        if only:
            have = {s.name for s in reader.streams()}
            missing = [t for t in only if t not in have]
            if missing:
                raise ReplayError(f"{path}: no topic {', '.join(map(repr, missing))}; topics: "
                                  f"{', '.join(sorted(have))}", "topics")
        remaps = parse_remaps(remap)
        topics_: dict = {}
        first = last = None
        ros_stamps: dict = {}
        for topic, schema, enc, data, log_ns in reader.records(only):
            s, e, n = topics_.get(topic, (schema, enc, 0))
            topics_[topic] = (s, e, n + 1)
            first = log_ns if first is None else min(first, log_ns)
            last = log_ns if last is None else max(last, log_ns)
            if schema == ros2.IMU_TYPE and len(ros_stamps.setdefault(topic, [])) < 200:
                ros_stamps[topic].append(data)
        if not topics_:
            report = getattr(reader, "report", None)
            raise ReplayError((report.error if report is not None and report.error else "")
                              or f"{path}: no messages")
        unknown = [t for t in remaps if t not in topics_]
        if unknown:
            raise ReplayError(f"{path}: remap of {', '.join(map(repr, unknown))}: no such "
                              f"recorded topic; topics: {', '.join(topics_)}", "remap")
        plan = cls(str(path), topics_, first_log_ns=first, span_ns=last - first + 1,
                   reader=reader, remap=remaps, only=only)
        choose = {
            "imu": (imu_topic, [("ImuBatch", "/imu"), ("ImuBatch", ""), (ros2.IMU_TYPE, "")]),
            "gnss": (gnss_topic, [("GnssFix", ""), (ros2.NAVSATFIX_TYPE, "")]),
            "truth": (truth_topic, [("NavState", "/truth"), ("NavState", "/reference")]),
            "mag": (mag_topic, [("MagBatch", ""), (ros2.MAGNETIC_FIELD_TYPE, "")]),
            # a receiver's velocity beside its NavSatFix (ublox_gps: fix and fix_velocity);
            # attached to the fixes, not an output of its own
            "gnss_velocity": (velocity_topic, [(ros2.TWIST_COV_TYPE, "fix_velocity")]),
        }
        for out, (given, prefs) in choose.items():
            if given not in ("auto", ""):
                if given not in topics_:
                    raise ReplayError(f"{path}: no topic {given!r} for output {out!r}; topics: "
                                      f"{', '.join(topics_)}", f"{out}_topic")
                topic = given
            else:
                topic = next((t for schema, suffix in prefs for t, (s, _, _) in topics_.items()
                              if s == schema and t.endswith(suffix)), None)
            if topic is not None:
                if out == "gnss_velocity" and topics_[topic][0] != ros2.TWIST_COV_TYPE:
                    raise ReplayError(f"{path}: topic {topic!r} is {topics_[topic][0]}; a GNSS "
                                      f"velocity topic must be {ros2.TWIST_COV_TYPE}", "velocity_topic")
                plan.topic_of[out] = topic
                plan.output_of[topic] = out
        if "imu" in plan.topic_of and topics_[plan.topic_of["imu"]][0] == ros2.IMU_TYPE:
            topic = plan.topic_of["imu"]
            t = np.array([ros2.stamp_ns(plan.decode(topic, d).header) for d in ros_stamps[topic]])
            dt = np.diff(t)
            dt = dt[dt > 0]
            plan.ros_imu_rate_hz = float(1e9 / np.median(dt)) if dt.size else 0.0
        return plan

    @property
    def report(self):
        """The MCAP reader's :class:`~imuflow.io.mcap_io.ReadReport` of the last pass (None
        for a bag folder)."""
        return getattr(self.reader, "report", None)

    def records(self, start_ns=None, end_ns=None):
        """The replayed records ``(topic, schema, encoding, data, log_ns)`` in file order."""
        return self.reader.records(self.only, start_ns, end_ns)

    def key_of(self, topic: str) -> str:
        """The key a recorded topic is republished on (remapped, else its own)."""
        return self.remap.get(topic, topic)

    def decode(self, topic: str, data: bytes):
        """Decode a ROS 2 (CDR) message of ``topic``."""
        return self.reader.decode_ros(topic, self.topics[topic][0], data)

    def describe(self) -> list[str]:
        lines = [f"{self.path}: {sum(n for _, _, n in self.topics.values())} messages over "
                 f"{self.span_ns / 1e9:.1f} s in {len(self.topics)} topics"]
        for out, topic in self.topic_of.items():
            schema, _, n = self.topics[topic]
            lines.append(f"  {out:<6} <- {topic} ({schema}, {n} messages)")
        for src, dst in self.remap.items():
            lines.append(f"  {src} republished as {dst}")
        report = self.report
        if report is not None and not report.complete:
            lines.append(f"  warning: {report.error}")
        return lines

"""What a replay of an MCAP file will send: topics, their outputs, span, rates.

The plan is made by one pass over the file's messages' metadata (not decoding the payloads
except for a few ROS IMU stamps to estimate the rate), so a user learns up front which recorded
topic feeds which output, and a file that is not MCAP, empty, or without IMU is refused with a
clear message before the pipeline starts sending.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from imuflow.errors import UserInputError
from imuflow.io import ros2
from imuflow.io.mcap_io import ReadReport, iter_messages
from imuflow.msg.codec import MESSAGE_TYPES


class ReplayError(UserInputError):
    """A file that cannot be replayed (not MCAP, empty, no usable topic)."""


@dataclass
class ReplayPlan:
    path: str
    topics: dict                       # topic -> (schema, encoding, count)
    topic_of: dict = field(default_factory=dict)   # output -> topic
    output_of: dict = field(default_factory=dict)  # topic -> output
    first_log_ns: int = 0
    span_ns: int = 0
    ros_imu_rate_hz: float = 0.0
    report: ReadReport | None = None
    imuflow_schemas: frozenset = frozenset(MESSAGE_TYPES)
    _decoders: dict = field(default_factory=dict)

    @classmethod
    def from_file(cls, path: str, imu_topic="auto", gnss_topic="auto", truth_topic="auto",
                  mag_topic="auto", velocity_topic="auto"):
        import os

        if not os.path.exists(path):
            raise ReplayError(f"{path}: no such file")
        report = ReadReport()
        topics: dict = {}
        first = last = None
        ros_stamps: dict = {}
        for topic, schema, enc, data, log_ns, _ in iter_messages(path, None, report):
            s, e, n = topics.get(topic, (schema, enc, 0))
            topics[topic] = (s, e, n + 1)
            first = log_ns if first is None else min(first, log_ns)
            last = log_ns if last is None else max(last, log_ns)
            if schema == ros2.IMU_TYPE and len(ros_stamps.setdefault(topic, [])) < 200:
                ros_stamps[topic].append(data)
        if not topics:
            raise ReplayError(report.error or f"{path}: no messages")
        plan = cls(path, topics, first_log_ns=first, span_ns=last - first + 1, report=report)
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
                if given not in topics:
                    raise ReplayError(f"{path}: no topic {given!r} for output {out!r}; topics: "
                                      f"{', '.join(topics)}")
                topic = given
            else:
                topic = next((t for schema, suffix in prefs for t, (s, _, _) in topics.items()
                              if s == schema and t.endswith(suffix)), None)
            if topic is not None:
                if out == "gnss_velocity" and topics[topic][0] != ros2.TWIST_COV_TYPE:
                    raise ReplayError(f"{path}: topic {topic!r} is {topics[topic][0]}; a GNSS "
                                      f"velocity topic must be {ros2.TWIST_COV_TYPE}")
                plan.topic_of[out] = topic
                plan.output_of[topic] = out
        if "imu" in plan.topic_of and topics[plan.topic_of["imu"]][0] == ros2.IMU_TYPE:
            topic = plan.topic_of["imu"]
            t = np.array([ros2.stamp_ns(plan.decode(topic, d).header) for d in ros_stamps[topic]])
            dt = np.diff(t)
            dt = dt[dt > 0]
            plan.ros_imu_rate_hz = float(1e9 / np.median(dt)) if dt.size else 0.0
        return plan

    def decode(self, topic: str, data: bytes):
        """Decode a ROS 2 (CDR) message of ``topic``."""
        dec = self._decoders.get(topic)
        if dec is None:
            from mcap_ros2.decoder import DecoderFactory

            schema = self.report.schemas[topic]
            dec = DecoderFactory().decoder_for("cdr", schema)
            if dec is None:
                raise ros2.RosDecodeError(f"no CDR decoder for topic {topic}")
            self._decoders[topic] = dec
        try:
            return dec(data)
        except Exception as e:  # a bag with a missing or damaged field
            raise ros2.RosDecodeError(f"cannot decode {self.topics[topic][0]}: {e}") from None

    def describe(self) -> list[str]:
        lines = [f"{self.path}: {sum(n for _, _, n in self.topics.values())} messages over "
                 f"{self.span_ns / 1e9:.1f} s in {len(self.topics)} topics"]
        for out, topic in self.topic_of.items():
            schema, _, n = self.topics[topic]
            lines.append(f"  {out:<6} <- {topic} ({schema}, {n} messages)")
        if self.report and not self.report.complete:
            lines.append(f"  warning: {self.report.error}")
        return lines

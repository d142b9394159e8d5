"""imuflow's topics as Foxglove messages: what the live bridge (``services/foxglove``) serves
over the foxglove-sdk WebSocket server and what the recorder writes beside its protobuf
channels (``record: {foxglove: true}``).

Per input (a ``node/output`` of the pipeline), by its schema:

- ``ImuBatch`` -> ``/<node>/<output>``: one ``imuflow.foxglove.ImuSample`` per sample
  (protobuf: ``sensor_time_ns``, ``gyro.{x,y,z}`` rad/s, ``accel.{x,y,z}`` m/s^2, body FRD), so
  that Foxglove's Plot shows every sample, not one value per batch. Every field is fixed width,
  so a batch's records are built at once in one numpy structured array;
- ``GnssFix`` -> ``/<node>/<output>``: ``foxglove.LocationFix`` per fix (the Map panel), with
  the diagonal ENU covariance of the stated 1-sigma accuracies;
- ``NavState`` -> ``/<node>/<output>/fix`` (``foxglove.LocationFix``, the fused track),
  ``.../pose`` (``foxglove.PoseInFrame``) and ``.../tf`` (``foxglove.FrameTransform`` of the
  body frame ``<node>_frd`` in ``ned``, one local NED frame at the first position of any
  navigation input;
  rotation the body FRD -> NED attitude);
- any other schema -> ``/<node>/<output>``: imuflow's own protobuf bytes with their descriptor
  set (Foxglove decodes them, as in the recording);
- node statuses (:class:`StatusLog`) -> ``/log``: ``foxglove.Log`` of each node's state
  changes, warnings and error.

Times: every message is logged at its sensor time moved by one offset (:class:`SensorClock`:
the wall clock at the first sample minus that sample's sensor time), so topics of one run
line up, a batch's samples are spread at their own times, and a simulation's t = 0 is not
1970. A status (no sensor time) is logged at the newest sensor time seen.

Reference: Foxglove schemas, https://docs.foxglove.dev/docs/sdk/schemas; protobuf encoding,
https://protobuf.dev/programming-guides/encoding/.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from imuflow.ins.earth import lla_to_ned
from imuflow.msg import gnss as gnss_msg
from imuflow.msg import imu as imu_msg
from imuflow.msg import nav as nav_msg
from imuflow.msg.codec import MESSAGE_TYPES, codec

LOG_TOPIC = "/log"
NED_FRAME = "ned"
IMU_SAMPLE = "imuflow.foxglove.ImuSample"


@dataclass(frozen=True)
class Schema:
    """A channel's schema as MCAP and the Foxglove WebSocket protocol carry it."""

    name: str
    encoding: str            # "protobuf"
    data: bytes              # a serialized FileDescriptorSet


@dataclass(frozen=True)
class Out:
    """One encoded message: its topic, schema, log time (ns) and bytes."""

    topic: str
    schema: Schema
    log_time_ns: int
    data: bytes


def _imu_sample_schema() -> Schema:
    from google.protobuf import descriptor_pb2 as d

    f = d.FileDescriptorProto(name="imuflow/foxglove/imu_sample.proto",
                              package="imuflow.foxglove", syntax="proto3")
    vec = f.message_type.add(name="Vector3")
    for i, axis in enumerate("xyz", 1):
        vec.field.add(name=axis, number=i, type=d.FieldDescriptorProto.TYPE_DOUBLE,
                      label=d.FieldDescriptorProto.LABEL_OPTIONAL)
    m = f.message_type.add(name="ImuSample")
    m.field.add(name="sensor_time_ns", number=1, type=d.FieldDescriptorProto.TYPE_SFIXED64,
                label=d.FieldDescriptorProto.LABEL_OPTIONAL)
    for i, name in ((2, "gyro"), (3, "accel")):
        m.field.add(name=name, number=i, type=d.FieldDescriptorProto.TYPE_MESSAGE,
                    type_name=".imuflow.foxglove.Vector3",
                    label=d.FieldDescriptorProto.LABEL_OPTIONAL)
    return Schema(IMU_SAMPLE, "protobuf", d.FileDescriptorSet(file=[f]).SerializeToString())


# the wire layout of one ImuSample: field 1 as fixed64 (tag 0x09), fields 2 and 3 as
# length-delimited Vector3 of 27 bytes (tags 0x12, 0x1a), each of x, y, z a double (0x09,
# 0x11, 0x19): 67 bytes for every sample
_VEC = [("tx", "u1"), ("x", "<f8"), ("ty", "u1"), ("y", "<f8"), ("tz", "u1"), ("z", "<f8")]
_SAMPLE = np.dtype([("t_tag", "u1"), ("t", "<i8"), ("g_tag", "u1"), ("g_len", "u1"),
                    ("g", _VEC), ("a_tag", "u1"), ("a_len", "u1"), ("a", _VEC)])


def imu_sample_bytes(t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> list[bytes]:
    """The ImuSample encoding of each sample (``t_ns`` (n,), ``gyro``, ``accel`` (n, 3) SI)."""
    n = len(t_ns)
    rec = np.zeros(n, _SAMPLE)
    rec["t_tag"], rec["t"] = 0x09, t_ns
    for part, tag, values in (("g", 0x12, gyro), ("a", 0x1A, accel)):
        rec[f"{part}_tag"], rec[f"{part}_len"] = tag, 27
        for j, axis in enumerate("xyz"):
            rec[part][f"t{axis}"] = (j + 1) << 3 | 1
            rec[part][axis] = values[:, j]
    buf = rec.tobytes()
    k = _SAMPLE.itemsize
    return [buf[i * k:(i + 1) * k] for i in range(n)]


def _fx_schema(cls) -> Schema:
    s = cls.get_schema()
    return Schema(s.name, s.encoding, bytes(s.data))


def _stamp(t_ns: int):
    from foxglove.messages import Timestamp

    return Timestamp(sec=int(t_ns // 1_000_000_000), nsec=int(t_ns % 1_000_000_000))


class SensorClock:
    """Log time of a sensor time: ``t + offset``, the offset fixed at the first sample seen
    (the wall clock then, minus that sample's time); :attr:`latest` the newest log time."""

    def __init__(self):
        self.offset: int | None = None
        self.latest: int | None = None

    def log_times(self, t_ns: np.ndarray) -> np.ndarray:
        t = np.asarray(t_ns, dtype=np.int64)
        if t.size and self.offset is None:
            self.offset = time.time_ns() - int(t[0])
        out = t + (self.offset or 0)
        if out.size:
            self.latest = max(int(out.max()), self.latest or 0)
        return out

    def now(self) -> int:
        """Where an event without a sensor time goes: the newest sample, else the wall clock."""
        return self.latest if self.latest is not None else time.time_ns()


def topic_of(key: str) -> str:
    """The Foxglove topic of a data key ``imuflow/<pipeline>/<node>/<output>``:
    ``/<node>/<output>``."""
    node, output = key.split("/")[-2:]
    return f"/{node}/{output}"


class FoxgloveTopics:
    """The Foxglove messages of a node's inputs (see the module docstring).

    Parameters
    ----------
    inputs : {input name: (data key, imuflow schema name)}
    """

    def __init__(self, inputs: dict[str, tuple[str, str]]):
        from foxglove.messages import FrameTransform, LocationFix, Log, PoseInFrame

        self.clock = SensorClock()
        self._inputs = {name: (topic_of(key), schema) for name, (key, schema) in inputs.items()}
        self._origin: tuple | None = None   # the one local NED frame of every nav topic
        self.fix_schema = _fx_schema(LocationFix)
        self.log_schema = _fx_schema(Log)
        self.pose_schema = _fx_schema(PoseInFrame)
        self.tf_schema = _fx_schema(FrameTransform)
        self.imu_schema = _imu_sample_schema()
        self._topics = self._all_topics()

    def topics(self) -> dict[str, Schema]:
        """Every topic these inputs give, with its schema (for channels declared up front,
        so that a client subscribes before the first message), ``/log`` included."""
        return dict(self._topics)

    def _all_topics(self) -> dict[str, Schema]:
        out = {LOG_TOPIC: self.log_schema}
        for topic, schema in self._inputs.values():
            if schema == "ImuBatch":
                out[topic] = self.imu_schema
            elif schema == "GnssFix":
                out[topic] = self.fix_schema
            elif schema == "NavState":
                out.update({f"{topic}/fix": self.fix_schema, f"{topic}/pose": self.pose_schema,
                            f"{topic}/tf": self.tf_schema})
            else:
                desc = MESSAGE_TYPES[schema].DESCRIPTOR
                out[topic] = Schema(desc.full_name, "protobuf", codec(schema).file_descriptor_set())
        return out

    def convert(self, name: str, msg) -> list[Out]:
        """The Foxglove messages of one decoded message on input ``name``."""
        topic, schema = self._inputs[name]
        if msg.is_eos:
            return []
        if schema == "ImuBatch":
            return self._imu(topic, msg)
        if schema == "GnssFix":
            return self._fixes(topic, msg)
        if schema == "NavState":
            return self._nav(topic, msg)
        t = msg.arrays.get("sensor_time_ns")
        log_time = int(self.clock.log_times(t[-1:])[0]) if t is not None and t.size \
            else self.clock.now()
        return [Out(topic, self._topics[topic], log_time, msg.raw)]

    def _imu(self, topic: str, msg) -> list[Out]:
        s = imu_msg.samples_from_message(msg)
        times = self.clock.log_times(s.t_ns)
        data = imu_sample_bytes(s.t_ns, s.gyro, s.accel)
        return [Out(topic, self.imu_schema, int(t), b) for t, b in zip(times.tolist(), data)]

    def _fixes(self, topic: str, msg) -> list[Out]:
        from foxglove.messages import LocationFix, LocationFixPositionCovarianceType as Cov

        if not len(msg):
            return []
        f = gnss_msg.fixes_from_message(msg)
        n = len(f["t_ns"])
        h = f.get("h_acc_m", np.full(n, np.nan))
        v = f.get("v_acc_m", np.full(n, np.nan))
        times = self.clock.log_times(f["t_ns"])
        out = []
        for i in range(n):
            known = np.isfinite(h[i]) and np.isfinite(v[i])
            cov = [h[i] ** 2, 0, 0, 0, h[i] ** 2, 0, 0, 0, v[i] ** 2] if known else [0.0] * 9
            fix = LocationFix(timestamp=_stamp(times[i]), frame_id=topic.strip("/"),
                              latitude=float(f["lat_deg"][i]), longitude=float(f["lon_deg"][i]),
                              altitude=float(f["alt_m"][i]), position_covariance=cov,
                              position_covariance_type=Cov.DiagonalKnown if known else Cov.Unknown)
            out.append(Out(topic, self.fix_schema, int(times[i]), fix.encode()))
        return out

    def _nav(self, topic: str, msg) -> list[Out]:
        from foxglove.messages import (FrameTransform, LocationFix, Pose, PoseInFrame,
                                       Quaternion, Vector3)

        if not len(msg):
            return []
        sol = nav_msg.solution_from_arrays(msg.arrays, nav_msg.datum_of(msg))
        times = self.clock.log_times(sol.t_ns)
        ok = np.isfinite(sol.lat_rad) & np.isfinite(sol.lon_rad)
        alt = np.where(np.isfinite(sol.alt_m), sol.alt_m, 0.0)
        if self._origin is None and ok.any():
            i0 = int(np.argmax(ok))
            self._origin = (sol.lat_rad[i0], sol.lon_rad[i0], alt[i0])
        ned = lla_to_ned(sol.lat_rad, sol.lon_rad, alt, *self._origin) \
            if self._origin is not None else np.full((len(times), 3), np.nan)
        body = f"{topic.strip('/').split('/')[0]}_frd"
        out = []
        for i, t in enumerate(times.tolist()):
            stamp = _stamp(t)
            if ok[i]:
                fix = LocationFix(timestamp=stamp, frame_id=topic.strip("/"),
                                  latitude=float(np.degrees(sol.lat_rad[i])),
                                  longitude=float(np.degrees(sol.lon_rad[i])),
                                  altitude=float(alt[i]))
                out.append(Out(f"{topic}/fix", self.fix_schema, t, fix.encode()))
            q = sol.quat[i]
            if not (ok[i] and np.all(np.isfinite(q))):
                continue
            pos = Vector3(x=float(ned[i, 0]), y=float(ned[i, 1]), z=float(ned[i, 2]))
            rot = Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))
            pose = PoseInFrame(timestamp=stamp, frame_id=NED_FRAME,
                               pose=Pose(position=pos, orientation=rot))
            tf = FrameTransform(timestamp=stamp, parent_frame_id=NED_FRAME, child_frame_id=body,
                                translation=pos, rotation=rot)
            out.append(Out(f"{topic}/pose", self.pose_schema, t, pose.encode()))
            out.append(Out(f"{topic}/tf", self.tf_schema, t, tf.encode()))
        return out

    def log(self, entries: list[tuple[str, str, str]]) -> list[Out]:
        """``foxglove.Log`` messages of ``(level, node, text)`` entries (:class:`StatusLog`)."""
        from foxglove.messages import Log, LogLevel

        t = self.clock.now()
        return [Out(LOG_TOPIC, self.log_schema, t,
                    Log(timestamp=_stamp(t), level=getattr(LogLevel, level), message=text,
                        name=node).encode())
                for level, node, text in entries]


class StatusLog:
    """What is new in the nodes' statuses, as log entries ``(level, node, text)``: a state
    change (Info; Error for ``failed``, with the error), each warning not seen before (a
    status carries its node's last ten warnings), the final summary."""

    def __init__(self):
        self._seen: dict[tuple, tuple[str, list]] = {}   # (node, incarnation) -> (state, warnings)

    def update(self, status) -> list[tuple[str, str, str]]:
        """The entries of one ``NodeStatus`` (protobuf)."""
        node, key = status.node, (status.node, status.header.incarnation)
        state, seen = self._seen.get(key, ("", []))
        warnings = list(status.warnings)
        out = []
        if status.state != state:
            if status.state == "failed":
                out.append(("Error", node, f"failed: {status.last_error or 'no error given'}"))
            else:
                out.append(("Info", node, status.state))
        k = min(len(seen), len(warnings))
        while k and seen[-k:] != warnings[:k]:       # how far the old list runs into the new
            k -= 1
        out.extend(("Warning", node, w) for w in warnings[k:])
        if status.final and status.info.get("summary"):
            out.append(("Info", node, status.info["summary"]))
        self._seen[key] = (status.state, warnings)
        return out


class LiveServer:
    """A foxglove-sdk WebSocket server with one channel per topic, declared up front.

    Parameters
    ----------
    topics : {topic: :class:`Schema`} (:meth:`FoxgloveTopics.topics`)
    port : TCP port on ``host``; 0: a free one the system picks (:attr:`port` tells which)
    host : the address listened on (loopback by default: a field laptop's link stays private)
    name : the server's name shown by Foxglove
    """

    def __init__(self, topics: dict[str, Schema], port: int = 0, host: str = "127.0.0.1",
                 name: str = "imuflow"):
        import foxglove

        self.context = foxglove.Context()
        self.server = foxglove.start_server(name=name, host=host, port=port,
                                            context=self.context)
        self.host = host
        self.channels = {
            topic: foxglove.Channel(topic, schema=foxglove.Schema(name=s.name, encoding=s.encoding,
                                                                  data=s.data),
                                    message_encoding=s.encoding, context=self.context)
            for topic, s in topics.items()}

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def send(self, messages: list[Out]) -> None:
        for m in messages:
            self.channels[m.topic].log(m.data, log_time=m.log_time_ns)

    def subscribed(self) -> bool:
        """True once a client has subscribed to every channel."""
        return all(ch.has_sinks() for ch in self.channels.values())

    def close(self) -> None:
        self.server.stop()

"""An MCAP recording as a source stage: imuflow's own (messages passed on as recorded) or a
ROS 2 bag (``sensor_msgs/msg/Imu`` and ``MagneticField`` batched, ``NavSatFix`` converted, FLU
to FRD, and the receiver's ``fix_velocity`` attached to the fixes it belongs to:
:class:`imuflow.io.ros2.FixVelocity`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuflow.imu import ImuSamples, MagSamples
from imuflow.stages.base import Report, stage_params
from imuflow.stages.source import Pacer, Source, SourceBatch

__all__ = ["McapReplay", "McapParams"]


@dataclass(frozen=True)
class McapParams:
    """The ``source_mcap`` service's params (services/source_mcap/service.yaml)."""

    path: str
    speed: float
    imu_topic: str
    gnss_topic: str
    truth_topic: str
    mag_topic: str
    velocity_topic: str
    velocity_frame: str
    batch: int
    start_s: float
    end_s: float
    loop: bool
    republish: bool


class McapReplay(Source):
    """An MCAP recording as ``imu``, ``gnss``, ``truth`` and ``mag`` outputs (module
    docstring). A ROS magnetometer batch goes out at the latest with the IMU batch, so that
    a consumer has the field of a time once it has the IMU.

    A recorded imuflow message is yielded as the decoded :class:`~imuflow.msg.codec.Message`
    (its sensor times shifted by whole recording spans when looping), to be passed on as it
    was recorded; with ``republish``, :attr:`SourceBatch.outputs` also carries
    ``("republish", (topic, bytes))`` for every recorded imuflow message.
    """

    OUTPUTS = ("imu", "gnss", "truth", "mag")

    def __init__(self, params: McapParams, report=None):
        from imuflow.io.replay import ReplayPlan

        self.params = p = params
        self.report = report if report is not None else Report()
        self.plan = ReplayPlan.from_file(p.path, p.imu_topic, p.gnss_topic, p.truth_topic,
                                         mag_topic=p.mag_topic, velocity_topic=p.velocity_topic)
        self._ros_imu: list = []
        self._ros_mag: list = []
        self._velocity = None
        if "gnss_velocity" in self.plan.topic_of:
            from imuflow.io.ros2 import FixVelocity

            self._velocity = FixVelocity()
            self._frames: set = set()
        self.messages = self.samples = 0

    @classmethod
    def from_params(cls, params=None, report=None) -> "McapReplay":
        return cls(stage_params(McapParams, "source_mcap", params), report)

    def plan_text(self) -> list[str]:
        """What the replay will send: topics, their outputs, span (ReplayPlan.describe)."""
        return self.plan.describe()

    def batches(self):
        loop = 0
        while not self.stopping:
            yield from self._once(loop * self.plan.span_ns)
            loop += 1
            if not self.params.loop:
                break
        last = self._ros_imu_batch(0)
        if last is not None:
            yield last
        mag = self._ros_mag_batch(0)
        if mag:
            yield SourceBatch(mag)
        if self._velocity is not None:
            yield from self._fix_batches(self._velocity.flush())
            self._velocity_report()

    def _once(self, shift_ns: int):
        from imuflow.io import ros2
        from imuflow.io.mcap_io import ReadReport, iter_messages
        from imuflow.msg.codec import CodecError, codec

        p, plan = self.params, self.plan
        report = ReadReport()
        first = plan.first_log_ns
        start = first + int(p.start_s * 1e9) if p.start_s else None
        end = first + int(p.end_s * 1e9) if p.end_s else None
        pacer = Pacer(p.speed)
        for topic, schema, enc, data, log_ns, _ in iter_messages(p.path, None, report, start, end):
            if self.stopping:
                break
            pacer.wait_until(log_ns, start_ns=start or first)
            out = {}
            if p.republish and enc == "protobuf" and schema in plan.imuflow_schemas:
                out["republish"] = (topic, data)
            name = plan.output_of.get(topic)
            try:
                if name is None:
                    pass
                elif enc == "protobuf":
                    msg = codec(schema).decode(data)
                    if not msg.is_eos:
                        if shift_ns:
                            msg.arrays = dict(msg.arrays, sensor_time_ns=msg.arrays["sensor_time_ns"] + shift_ns)
                        out[name] = msg
                elif schema == ros2.IMU_TYPE:
                    self._ros_imu.append(ros2.imu_sample(plan.decode(topic, data)))
                    if len(self._ros_imu) >= p.batch:
                        out.update(self._ros_mag_batch(shift_ns))
                        batch = self._ros_imu_batch(shift_ns)
                        out.update(batch.outputs)
                elif schema == ros2.MAGNETIC_FIELD_TYPE:
                    self._ros_mag.append(ros2.mag_sample(plan.decode(topic, data)))
                    if len(self._ros_mag) >= p.batch:
                        out.update(self._ros_mag_batch(shift_ns))
                elif schema == ros2.NAVSATFIX_TYPE:
                    fix = _navsat_fixes(ros2.navsat_sample(plan.decode(topic, data)), shift_ns, topic)
                    if self._velocity is None:
                        out["gnss"] = fix
                    else:
                        yield from self._fix_batches(self._velocity.fix(fix))
                elif schema == ros2.TWIST_COV_TYPE:
                    t, vel, s_acc, frame = ros2.velocity_sample(plan.decode(topic, data),
                                                                p.velocity_frame)
                    self._frames.add(frame)
                    yield from self._fix_batches(self._velocity.velocity(t + shift_ns, vel, s_acc))
            except (CodecError, ros2.RosDecodeError) as e:
                self.report.count("decode_errors")
                self.report.warn(f"{p.path}: topic {topic}: {e}; message skipped")
            if out:
                yield SourceBatch(out)
        if not report.complete:
            self.report.count("truncated_files")
            self.report.warn(f"replay stopped early: {report.error}")

    def _fix_batches(self, fixes: list):
        for fix in fixes:
            yield SourceBatch({"gnss": fix})

    def _velocity_report(self) -> None:
        from imuflow.io.ros2 import VELOCITY_MAX_GAP_NS

        v, topic = self._velocity, self.plan.topic_of["gnss_velocity"]
        self.report.counters["fixes_with_velocity"] = v.attached
        self.report.counters["fixes_without_velocity"] = v.without
        frames = "/".join(sorted(f.upper() for f in self._frames)) or "none read"
        self.report.info["gnss_velocity"] = (f"{topic} ({frames}) attached to {v.attached} of "
                                             f"{v.attached + v.without} fixes")
        if v.without:
            self.report.warn(f"{v.without} of {v.attached + v.without} fixes had no velocity on "
                             f"{topic} within {VELOCITY_MAX_GAP_NS / 1e6:g} ms of their stamp: "
                             "sent without one")

    def _ros_imu_batch(self, shift_ns: int) -> SourceBatch | None:
        if not self._ros_imu:
            return None
        t = np.array([s[0] for s in self._ros_imu], dtype=np.int64) + shift_ns
        gyro = np.array([s[1] for s in self._ros_imu])
        accel = np.array([s[2] for s in self._ros_imu])
        self._ros_imu = []
        return SourceBatch({"imu": ImuSamples(t, gyro, accel, rate_hz=self.plan.ros_imu_rate_hz,
                                              sensor_id=f"ros2:{self.plan.topic_of['imu']}",
                                              frame="FRD")})

    def _ros_mag_batch(self, shift_ns: int) -> dict:
        if not self._ros_mag:
            return {}
        t = np.array([s[0] for s in self._ros_mag], dtype=np.int64) + shift_ns
        field = np.array([s[1] for s in self._ros_mag])
        self._ros_mag = []
        return {"mag": MagSamples(t, field, sensor_id=f"ros2:{self.plan.topic_of['mag']}",
                                  frame="FRD")}


def _navsat_fixes(s: dict, shift_ns: int, topic: str) -> dict:
    """A one-row fix table from :func:`imuflow.io.ros2.navsat_sample`'s GnssFix arrays."""
    one = {k: np.array([v]) for k, v in s.items()}
    fixes = {"t_ns": one["sensor_time_ns"] + shift_ns, "sensor_id": topic}
    for k in ("lat_deg", "lon_deg", "alt_m", "h_acc_m", "v_acc_m", "fix_type", "num_sats"):
        if k in one:
            fixes[k] = one[k]
    return fixes


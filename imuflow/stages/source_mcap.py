"""A recording replayed as a source stage, as ``ros2 bag play`` plays a bag: imuflow's own
MCAP (messages passed on as recorded) or a ROS 2 bag (a ``.mcap``, a bag folder, a ``.db3``:
``sensor_msgs/msg/Imu`` and ``MagneticField`` batched, ``NavSatFix`` converted, FLU to FRD,
and the receiver's ``fix_velocity`` attached to the fixes it belongs to:
:class:`imuflow.io.ros2.FixVelocity`), through :mod:`imuflow.io.replay`.

Like ``ros2 bag play``: ``topics`` replays only some recorded topics, ``remap``
(``FROM:=TO``) republishes a recorded topic on another key, ``start_paused`` waits for
:meth:`McapReplay.resume` or :meth:`McapReplay.step` (the service takes them on its
``play`` control key), and ``clock_hz`` yields the replay's clock (the recording's log time
reached, frozen while paused) that often, as ``--clock`` publishes ``/clock``.

Arrival times: every IMU sample sent on ``imu`` is stamped with the wall clock when the
replay sends it (not the recording's), so that a sink's latency measures the pipeline, not
the age of the log; republished bytes stay as recorded.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from imuflow.imu import ImuSamples, MagSamples
from imuflow.stages.base import Checked, ParamError, Report, stage_params
from imuflow.stages.source import Pacer, Source, SourceBatch

__all__ = ["McapReplay", "McapParams"]

PAUSED_POLL_S = 0.05
"""How often a paused replay looks at its controls (and yields its clock), s."""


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
    topics: list
    remap: list
    start_paused: bool
    clock_hz: float


class McapReplay(Checked, Source):
    """A recording as ``imu``, ``gnss``, ``truth``, ``mag`` and ``clock`` outputs (module
    docstring). A ROS magnetometer batch goes out at the latest with the IMU batch, so that
    a consumer has the field of a time once it has the IMU.

    A recorded imuflow message is yielded as the decoded :class:`~imuflow.msg.codec.Message`
    (its sensor times shifted by whole recording spans when looping, its IMU arrival times
    the replay's), to be passed on as it was recorded; with ``republish``,
    :attr:`SourceBatch.outputs` also carries ``("republish", (key, bytes))`` for every
    recorded imuflow message (``key`` remapped); ``clock`` is ``(log time ns, paused)``.
    """

    OUTPUTS = ("imu", "gnss", "truth", "mag", "clock")

    def __init__(self, params: McapParams, report=None):
        from imuflow.io.replay import ReplayError, ReplayPlan

        self.params = p = params
        self.report = report if report is not None else Report()
        try:
            self.plan = ReplayPlan.from_file(p.path, p.imu_topic, p.gnss_topic, p.truth_topic,
                                             mag_topic=p.mag_topic, velocity_topic=p.velocity_topic,
                                             topics=p.topics or None, remap=p.remap or None)
        except ReplayError as e:
            raise ParamError(e.field, str(e)) from None
        self._ros_imu: list = []
        self._ros_mag: list = []
        self._velocity = None
        if "gnss_velocity" in self.plan.topic_of:
            from imuflow.io.ros2 import FixVelocity

            self._velocity = FixVelocity()
            self._frames: set = set()
        self.messages = self.samples = 0
        self._lock = threading.Lock()
        self._paused = bool(p.start_paused)
        self._credits = 0            # messages a step lets through while paused
        self._clock_ns: int | None = None
        self._last_clock = 0.0

    @classmethod
    def from_params(cls, params=None, report=None) -> "McapReplay":
        return cls(stage_params(McapParams, "source_mcap", params), report)

    @classmethod
    def validate(cls, params=None) -> None:
        """What ``imuflow check`` verifies: the remaps' form and, where topics are named
        (``*_topic``, ``topics``, ``remap``), that the recording has them (the file is read
        once then; with every topic ``auto`` it is not)."""
        import os

        from imuflow.io.replay import ReplayError, ReplayPlan, parse_remaps

        p = stage_params(McapParams, "source_mcap", params)
        try:
            parse_remaps(p.remap)
            named = [p.imu_topic, p.gnss_topic, p.truth_topic, p.mag_topic, p.velocity_topic]
            if os.path.exists(p.path) and (p.topics or p.remap or
                                           any(t not in ("auto", "") for t in named)):
                ReplayPlan.from_file(p.path, p.imu_topic, p.gnss_topic, p.truth_topic,
                                     mag_topic=p.mag_topic, velocity_topic=p.velocity_topic,
                                     topics=p.topics or None, remap=p.remap or None)
        except ReplayError as e:
            raise ParamError(e.field, str(e)) from None

    def plan_text(self) -> list[str]:
        """What the replay will send: topics, their outputs, span (ReplayPlan.describe)."""
        return self.plan.describe()

    # -- controls (from any thread) --------------------------------------------------------
    def pause(self) -> None:
        with self._lock:
            self._paused, self._credits = True, 0

    def resume(self) -> None:
        with self._lock:
            self._paused, self._credits = False, 0

    def toggle(self) -> None:
        with self._lock:
            self._paused, self._credits = not self._paused, 0

    def step(self, n: int = 1) -> None:
        """Send the next ``n`` messages now and stay paused (pauses a running replay)."""
        with self._lock:
            self._paused = True
            self._credits += max(1, int(n))

    def state(self) -> dict:
        with self._lock:
            return {"paused": self._paused, "pending_steps": self._credits,
                    "messages": self.messages, "clock_ns": self._clock_ns}

    # -- the replay ------------------------------------------------------------------------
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

    def _clock(self, t_ns, paused, force=False):
        """A clock batch when one is due (``clock_hz``), else None."""
        hz = self.params.clock_hz
        if not hz or t_ns is None:
            return None
        now = time.monotonic()
        if not force and now - self._last_clock < 1.0 / hz:
            return None
        self._last_clock = now
        return SourceBatch({"clock": (int(t_ns), bool(paused))})

    def _gate(self, pacer, log_ns, start):
        """Wait until the message at ``log_ns`` may go: paused, stepping, paced. Meanwhile it
        yields a clock batch when one is due, else an empty batch at least every 0.2 s, so
        that the service around it can look at its stop flag."""
        hz = self.params.clock_hz
        was_paused = False
        while not self.stopping:
            with self._lock:
                paused, credits = self._paused, self._credits
                if paused and credits:
                    self._credits -= 1
            if paused and not credits:
                was_paused = True
                time.sleep(PAUSED_POLL_S)
                yield self._clock(self._clock_ns, True) or SourceBatch()
                continue
            if paused:               # a step: now, unpaced
                return
            if was_paused:           # resumed: this message is due now
                pacer.anchor(log_ns)
                return
            delay = pacer.delay(log_ns, start_ns=start)
            if delay <= 0:
                return
            time.sleep(min(delay, 1.0 / hz if hz else 0.2))
            now = pacer.now_ns()
            yield self._clock(min(now, log_ns) if now is not None else log_ns, False) \
                or SourceBatch()

    def _once(self, shift_ns: int):
        from imuflow.io import ros2
        from imuflow.msg.codec import CodecError, codec

        p, plan = self.params, self.plan
        first = plan.first_log_ns
        start = first + int(p.start_s * 1e9) if p.start_s else None
        end = first + int(p.end_s * 1e9) if p.end_s else None
        pacer = Pacer(p.speed)
        for topic, schema, enc, data, log_ns in plan.records(start, end):
            if self.stopping:
                break
            yield from self._gate(pacer, log_ns, start or first)
            if self.stopping:
                break
            self._clock_ns = log_ns
            self.messages += 1
            out = {}
            if p.republish and enc == "protobuf" and schema in plan.imuflow_schemas:
                out["republish"] = (plan.key_of(topic), data)
            name = plan.output_of.get(topic)
            try:
                if name is None:
                    pass
                elif enc == "protobuf":
                    msg = codec(schema).decode(data)
                    if not msg.is_eos:
                        out[name] = _retimed(msg, shift_ns, name == "imu")
                elif schema == ros2.IMU_TYPE:
                    self._ros_imu.append(ros2.imu_sample(plan.decode(topic, data)))
                    if len(self._ros_imu) >= p.batch:
                        out.update(self._ros_mag_batch(shift_ns))
                        out.update(self._ros_imu_batch(shift_ns).outputs)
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
            c = self._clock(log_ns, self._paused)
            if c is not None:
                out.update(c.outputs)
            if out:
                yield SourceBatch(out)
        c = self._clock(self._clock_ns, self._paused, force=True)
        if c is not None:
            yield c
        report = plan.report
        if report is not None and not report.complete:
            if report.damaged_chunks:
                self.report.count("damaged_chunks", report.damaged_chunks)
            if report.skipped_bytes:
                self.report.count("skipped_bytes", report.skipped_bytes)
            if report.truncated:
                self.report.count("truncated_files")
            self.report.warn(("replay stopped early: " if report.truncated else
                              "replay skipped damaged parts: ") + report.error)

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
                                              frame="FRD",
                                              arrival_ns=np.full(t.size, time.time_ns()))})

    def _ros_mag_batch(self, shift_ns: int) -> dict:
        if not self._ros_mag:
            return {}
        t = np.array([s[0] for s in self._ros_mag], dtype=np.int64) + shift_ns
        field = np.array([s[1] for s in self._ros_mag])
        self._ros_mag = []
        return {"mag": MagSamples(t, field, sensor_id=f"ros2:{self.plan.topic_of['mag']}",
                                  frame="FRD")}

    def finish(self) -> None:
        self.report.info["summary"] = f"replayed {self.messages} recorded messages"


def _retimed(msg, shift_ns: int, imu: bool):
    """A recorded message to pass on: sensor times shifted by ``shift_ns`` (a loop), and an
    IMU batch's arrival times the wall clock now (the replay's, for latency)."""
    arrays = msg.arrays
    n = arrays["sensor_time_ns"].size
    if shift_ns:
        arrays = dict(arrays, sensor_time_ns=arrays["sensor_time_ns"] + shift_ns)
    if imu and n:
        arrays = dict(arrays, arrival_time_ns=np.full(n, time.time_ns(), dtype=np.int64))
    msg.arrays = arrays
    return msg


def _navsat_fixes(s: dict, shift_ns: int, topic: str) -> dict:
    """A one-row fix table from :func:`imuflow.io.ros2.navsat_sample`'s GnssFix arrays."""
    one = {k: np.array([v]) for k, v in s.items()}
    fixes = {"t_ns": one["sensor_time_ns"] + shift_ns, "sensor_id": topic}
    for k in ("lat_deg", "lon_deg", "alt_m", "h_acc_m", "v_acc_m", "fix_type", "num_sats"):
        if k in one:
            fixes[k] = one[k]
    return fixes


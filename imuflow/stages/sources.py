"""The sources as stages: what each produces, in library values, batch by batch.

A source stage's :meth:`batches` yields :class:`SourceBatch` es (outputs by name, and the
sensor time up to which every output is complete where the source knows it); ``finish()``
puts its summary in the report. The service around it only encodes and sends.

- :class:`SimSource`: the flight simulator (:class:`imuflow.sim.scenario.Simulator`);
- :class:`MavlinkSource`: a live MAVLink link or a ``.tlog`` / DataFlash ``.bin`` through the
  decoder of :mod:`imuflow.io.mavlink`;
- :class:`McapReplay`: an MCAP recording, imuflow's own (messages passed on as recorded) or a
  ROS 2 bag (``sensor_msgs/msg/Imu`` batched, ``NavSatFix`` converted, FLU to FRD);
- :class:`SynthSource`: a static IMU with white noise, for exercising the runtime.

Output values: IMU :class:`~imuflow.imu.ImuSamples`; GNSS a fix table
(:mod:`imuflow.msg.gnss`) with ``sensor_id`` and ``fallback`` beside the columns; truth a
:class:`~imuflow.ins.strapdown.NavSolution` (with the true sensor biases); a MAVLink reference
the decoder's batch dict; a recorded imuflow message a :class:`imuflow.msg.codec.Message`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from imuflow.errors import UserInputError
from imuflow.imu import ImuSamples
from imuflow.ins.strapdown import NavSolution
from imuflow.stages.base import ParamError, Report, stage_params
from imuflow.units import STANDARD_GRAVITY

__all__ = ["SourceBatch", "Source", "Pacer", "SimSource", "MavlinkSource", "McapReplay", "SynthSource"]


@dataclass
class SourceBatch:
    """Outputs of a source for one step; ``watermark_ns``: every output is complete up to
    this sensor time (0: the source cannot say)."""

    outputs: dict = field(default_factory=dict)
    watermark_ns: int = 0


class Source:
    """Base of the source stages: :meth:`stop` ends :meth:`batches` at its next step."""

    OUTPUTS: tuple = ()
    stopping = False

    def stop(self) -> None:
        self.stopping = True

    def batches(self):
        raise NotImplementedError

    def finish(self) -> None:
        """End of the run: the summary to the report."""


class Pacer:
    """Paces a replay against the wall clock: ``speed`` 1 is real time, 2 twice as fast, 0 as
    fast as the consumer takes it."""

    def __init__(self, speed: float, clock=time.monotonic, sleep=time.sleep):
        self.speed = float(speed)
        self.clock, self.sleep = clock, sleep
        self._wall0 = clock()
        self._t0: int | None = None

    def wait_until(self, t_ns: int, start_ns: int | None = None) -> None:
        """Sleep until sensor time ``t_ns`` is due. The first call sets the sensor time that
        corresponds to the start: ``start_ns``, or ``t_ns`` itself."""
        if self.speed <= 0:
            return
        if self._t0 is None:
            self._t0 = int(t_ns if start_ns is None else start_ns)
        delay = self._wall0 + (int(t_ns) - self._t0) / 1e9 / self.speed - self.clock()
        if delay > 0:
            self.sleep(delay)


# -- the simulator ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SimParams:
    """The ``source_sim`` service's params (services/source_sim/service.yaml)."""

    scenario: str
    overrides: dict
    seed: int
    rate_hz: float
    duration_s: float
    batch: int
    speed: float
    truth_decimation: int


def scenario_config(p: SimParams) -> dict:
    """The simulator configuration of ``p``: a built-in scenario or a scenario file, with
    the overrides and the seed, rate, duration and truth decimation."""
    name = p.scenario
    if name.endswith((".yaml", ".yml")):
        path = Path(name)
        if not path.exists():
            raise ParamError("scenario", f"no scenario file {name}")
        cfg = yaml.safe_load(path.read_text()) or {}
    else:
        cfg = {"scenario": name}
    cfg.update(p.overrides or {})
    cfg["seed"] = p.seed
    if p.rate_hz:
        cfg["rate_hz"] = p.rate_hz
    if p.duration_s:
        cfg["duration_s"] = p.duration_s
    cfg["truth_decimation"] = p.truth_decimation
    return cfg


def truth_solution(truth: dict) -> NavSolution:
    """The simulator's truth dict as a NavSolution (with the true sensor biases)."""
    n = len(truth["t_ns"])
    bias = {k: np.broadcast_to(truth[k], (n, 3)) for k in ("gyro_bias", "accel_bias") if k in truth}
    return NavSolution(truth["t_ns"], truth["lat_rad"], truth["lon_rad"], truth["alt_m"],
                       truth["vel_ned"], truth["quat"], bias.get("gyro_bias"), bias.get("accel_bias"))


class SimSource(Source):
    """The flight simulator as a source: ``imu``, ``gnss`` and ``truth`` outputs."""

    OUTPUTS = ("imu", "gnss", "truth")

    def __init__(self, params: SimParams, report=None):
        from imuflow.sim.scenario import Simulator

        self.params = params
        self.report = report if report is not None else Report()
        try:
            self.sim = Simulator(scenario_config(params))
        except ValueError as e:
            raise UserInputError(f"scenario: {e}") from None
        self.rate = self.sim.config.rate_hz
        self.report.info["scenario"] = params.scenario
        self.report.info["samples"] = str(self.sim.n_samples)
        self.samples = self.fixes = 0

    @classmethod
    def from_params(cls, params=None, report=None) -> "SimSource":
        return cls(stage_params(SimParams, "source_sim", params), report)

    def batches(self):
        pacer = Pacer(self.params.speed)
        for chunk in self.sim.chunks(self.params.batch / self.rate):
            if self.stopping:
                break
            imu = chunk["imu"]
            pacer.wait_until(int(imu["t_ns"][-1]), start_ns=int(imu["t_ns"][0]))
            out = {"imu": ImuSamples(imu["t_ns"], imu["gyro"], imu["accel"], rate_hz=self.rate,
                                     sensor_id="sim", frame="FRD", flags=imu["flags"]),
                   # an empty fix table between fixes and in outages still advances the watermark
                   "gnss": dict(chunk["gnss"], sensor_id="sim")}
            if len(chunk["truth"]["t_ns"]):
                out["truth"] = truth_solution(chunk["truth"])
            self.samples += len(imu["t_ns"])
            self.fixes += len(chunk["gnss"]["t_ns"])
            yield SourceBatch(out, chunk["t_end_ns"] - 1)

    def finish(self) -> None:
        self.report.info["summary"] = (f"simulated {self.samples} samples ({self.rate:g} Hz), "
                                       f"{self.fixes} GNSS fixes")


# -- MAVLink ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MavlinkParams:
    """The ``source_mavlink`` service's params (services/source_mavlink/service.yaml)."""

    url: str
    baud: int
    rate_hz: float
    request_streams: bool
    link_timeout_s: float
    duration_s: float
    speed: float
    signing_key: str
    reorder_window_s: float
    autopilot: str


IMU_OUTPUTS = {"imu0": "imu", "imu1": "imu1", "imu2": "imu2"}
"""Decoder stream -> output of the IMU instances."""


class MavlinkSource(Source):
    """MAVLink telemetry or a flight log as ``imu``/``imu1``/``imu2``, ``gnss``, ``reference``
    (SIMSTATE) and ``attitude`` (the autopilot's estimate) outputs.

    A file is read as fast as ``speed`` allows; a live link is polled until ``duration_s``
    (0: until :meth:`stop`), reporting link loss and recovery as warnings. GLOBAL_POSITION_INT
    stands in for GNSS (flagged ``fallback``) only while no receiver message has come.
    """

    OUTPUTS = ("imu", "imu1", "imu2", "gnss", "reference", "attitude")

    def __init__(self, params: MavlinkParams, report=None):
        from imuflow.io import mavlink

        self.params = p = params
        self.report = report if report is not None else Report()
        self.is_file = p.url.endswith((".tlog", ".bin", ".BIN"))
        kw = {"autopilot": p.autopilot}
        if self.is_file:
            self.decoder = mavlink.MavlinkDecoder(**kw)
            if p.url.lower().endswith(".bin"):
                self._file = mavlink.read_dataflash(p.url, decoder=self.decoder)
            else:
                self._file = mavlink.read_tlog(p.url, decoder=self.decoder, chunk_messages=2000)
            self.link = None
        else:
            self.decoder = mavlink.MavlinkDecoder(reorder_window_s=p.reorder_window_s, **kw)
            self.link = mavlink.MavlinkLink(
                p.url, p.baud, decoder=self.decoder, rate_hz=p.rate_hz,
                request_streams=p.request_streams, link_timeout_s=p.link_timeout_s,
                signing_key=p.signing_key or None)
        self.gnss_seen = False
        self.link_state = None

    @classmethod
    def from_params(cls, params=None, report=None) -> "MavlinkSource":
        return cls(stage_params(MavlinkParams, "source_mavlink", params), report)

    def batches(self):
        if self.link is None:
            pacer = Pacer(self.params.speed)
            for batches in self._file:
                if self.stopping:
                    break
                ends = [int(b["t_ns"][-1]) for b in batches.values() if len(b["t_ns"])]
                if ends:
                    pacer.wait_until(max(ends), start_ns=min(ends))
                yield self._outputs(batches)
            yield self._outputs(self.decoder.drain(final=True))
        else:
            t_end = time.monotonic() + self.params.duration_s if self.params.duration_s else None
            while not self.stopping and (t_end is None or time.monotonic() < t_end):
                self.link.poll(0.02)
                yield self._outputs(self.link.drain())
                self._watch_link()
            yield self._outputs(self.link.drain(final=True))
        self._counters()

    def _outputs(self, batches: dict) -> SourceBatch:
        streams = self.decoder.streams
        out = {}
        for name, b in batches.items():
            if not len(b["t_ns"]):
                continue
            info = streams.get(name)
            sensor_id = info.sensor_id if info else name
            if name in IMU_OUTPUTS:
                out[IMU_OUTPUTS[name]] = ImuSamples(
                    b["t_ns"], b["gyro"], b["accel"], float(info.rate_hz or 0.0) if info else 0.0,
                    sensor_id, "FRD", b["arrival_ns"], b["flags"], b["temperature_c"])
            elif name == "gnss0" or (name == "gnss_fallback" and not self.gnss_seen):
                self.gnss_seen |= name == "gnss0"
                out["gnss"] = dict(b, sensor_id=sensor_id, fallback=name == "gnss_fallback")
            elif name == "ref_simstate":
                out["reference"] = b
            elif name == "ref_attitude":
                out["attitude"] = b
            else:
                self.report.count(f"unpublished_{name}", len(b["t_ns"]))
        return SourceBatch(out)

    def _watch_link(self) -> None:
        st = self.link.status()
        if st["state"] != self.link_state:
            if st["state"] == "lost":
                self.report.warn(f"link lost: no packets from {self.params.url} for "
                                 f"{self.params.link_timeout_s:g} s")
            elif st["state"] == "up" and self.link_state == "lost":
                self.report.warn("link recovered")
            self.link_state = st["state"]
            self.report.info["link"] = st["state"]
        self._counters()

    def _counters(self) -> None:
        counters = self.link.counters if self.link is not None else self.decoder.counters
        c = self.report.counters
        for k, v in counters.items():
            c[f"mav_{k}"] = int(v)
        self.report.info["summary"] = (
            f"{c.get('mav_decoded', 0)} MAVLink messages decoded, bad CRC {c.get('mav_bad_crc', 0)}, "
            f"garbage bytes {c.get('mav_garbage_bytes', 0)}, clipped {c.get('mav_clipped', 0)}, "
            f"NaN {c.get('mav_nan', 0)}, backwards {c.get('mav_backwards_time', 0)}")

    def finish(self) -> None:
        self._counters()


# -- MCAP replay ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class McapParams:
    """The ``source_mcap`` service's params (services/source_mcap/service.yaml)."""

    path: str
    speed: float
    imu_topic: str
    gnss_topic: str
    truth_topic: str
    batch: int
    start_s: float
    end_s: float
    loop: bool
    republish: bool


class McapReplay(Source):
    """An MCAP recording as ``imu``, ``gnss`` and ``truth`` outputs (module docstring).

    A recorded imuflow message is yielded as the decoded :class:`~imuflow.msg.codec.Message`
    (its sensor times shifted by whole recording spans when looping), to be passed on as it
    was recorded; with ``republish``, :attr:`SourceBatch.outputs` also carries
    ``("republish", (topic, bytes))`` for every recorded imuflow message.
    """

    OUTPUTS = ("imu", "gnss", "truth")

    def __init__(self, params: McapParams, report=None):
        from imuflow.io.replay import ReplayPlan

        self.params = p = params
        self.report = report if report is not None else Report()
        self.plan = ReplayPlan.from_file(p.path, p.imu_topic, p.gnss_topic, p.truth_topic)
        self._ros_imu: list = []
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
                        batch = self._ros_imu_batch(shift_ns)
                        out.update(batch.outputs)
                elif schema == ros2.NAVSATFIX_TYPE:
                    s = ros2.navsat_sample(plan.decode(topic, data))
                    out["gnss"] = _navsat_fixes(s, shift_ns, topic)
            except (CodecError, ros2.RosDecodeError) as e:
                self.report.count("decode_errors")
                self.report.warn(f"{p.path}: topic {topic}: {e}; message skipped")
            if out:
                yield SourceBatch(out)
        if not report.complete:
            self.report.count("truncated_files")
            self.report.warn(f"replay stopped early: {report.error}")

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

def _navsat_fixes(s: dict, shift_ns: int, topic: str) -> dict:
    """A one-row fix table from :func:`imuflow.io.ros2.navsat_sample`'s GnssFix arrays."""
    one = {k: np.array([v]) for k, v in s.items()}
    fixes = {"t_ns": one["sensor_time_ns"] + shift_ns, "sensor_id": topic}
    for k in ("lat_deg", "lon_deg", "alt_m", "h_acc_m", "v_acc_m", "fix_type", "num_sats"):
        if k in one:
            fixes[k] = one[k]
    return fixes


# -- synthetic -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SynthParams:
    """The ``source_synth`` service's params (services/source_synth/service.yaml)."""

    rate_hz: float
    batch: int
    duration_s: float
    seed: int
    gyro_noise: float
    accel_noise: float
    realtime: bool


class SynthSource(Source):
    """A static IMU with white noise (gravity on -z), batch by batch, optionally in real time
    (a batch sent once its last sample exists), every sample stamped with its arrival time."""

    OUTPUTS = ("imu",)

    def __init__(self, params: SynthParams, report=None):
        self.params = params
        self.report = report if report is not None else Report()
        self.total = int(round(params.duration_s * params.rate_hz)) if params.duration_s > 0 else None
        self.rng = np.random.default_rng(params.seed)
        self.sent = 0

    @classmethod
    def from_params(cls, params=None, report=None) -> "SynthSource":
        return cls(stage_params(SynthParams, "source_synth", params), report)

    def batches(self):
        p = self.params
        period_ns = 1e9 / p.rate_hz
        t_wall0 = time.monotonic()
        while not self.stopping and (self.total is None or self.sent < self.total):
            k = self.sent
            n = p.batch if self.total is None else min(p.batch, self.total - k)
            t_ns = np.round(np.arange(k, k + n) * period_ns).astype(np.int64)
            gyro = self.rng.normal(0.0, p.gyro_noise, (n, 3))
            accel = self.rng.normal(0.0, p.accel_noise, (n, 3))
            accel[:, 2] -= STANDARD_GRAVITY
            if p.realtime:
                delay = t_wall0 + (k + n - 1) / p.rate_hz - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            arrival = np.full(n, time.time_ns(), dtype=np.int64)
            self.sent += n
            yield SourceBatch({"imu": ImuSamples(t_ns, gyro, accel, rate_hz=p.rate_hz,
                                                 sensor_id="synth", frame="FRD", arrival_ns=arrival)})

    def finish(self) -> None:
        self.report.info["summary"] = f"sent {self.sent} samples at {self.params.rate_hz:g} Hz"

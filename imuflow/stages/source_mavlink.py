"""MAVLink telemetry or a flight log as a source stage, through the decoder of
:mod:`imuflow.io.mavlink`: ``imu``/``imu1``/``imu2``, ``gnss``, ``reference`` (SIMSTATE) and
``attitude`` (the autopilot's estimate)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from imuflow.imu import ImuSamples
from imuflow.stages.base import Checked, ParamError, Report, stage_params
from imuflow.stages.source import Pacer, Source, SourceBatch

__all__ = ["MavlinkSource", "MavlinkParams", "IMU_OUTPUTS"]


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


def check_url(url: str) -> None:
    """Refuse what this source cannot read but another can (a PX4 ULog), by field."""
    if url.lower().endswith(".ulg"):
        raise ParamError("url", f"{url} is a PX4 ULog flight log, not MAVLink; source_mavlink "
                                "reads links and .tlog / DataFlash .bin files: read it with "
                                "the source_ulog service (service: source_ulog, params: "
                                f"{{path: {url}}})")


class MavlinkSource(Checked, Source):
    """MAVLink telemetry or a flight log as ``imu``/``imu1``/``imu2``, ``gnss``, ``reference``
    (SIMSTATE) and ``attitude`` (the autopilot's estimate) outputs.

    A file is read as fast as ``speed`` allows; a live link is polled until ``duration_s``
    (0: until :meth:`stop`), reporting link loss and recovery as warnings. GLOBAL_POSITION_INT
    stands in for GNSS (flagged ``fallback``) only while no receiver message has come.
    """

    OUTPUTS = ("imu", "imu1", "imu2", "gnss", "reference", "attitude")

    def __init__(self, params: MavlinkParams, report=None):
        from imuflow.io import mavlink

        check_url(params.url)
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

    @classmethod
    def validate(cls, params=None) -> None:
        """What ``imuflow check`` verifies without opening the link or the file."""
        check_url(stage_params(MavlinkParams, "source_mavlink", params).url)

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
                # a file's arrival is when the replay sends it, not the log's (tlog) clock
                arrival = b["arrival_ns"] if self.link is not None else \
                    np.full(len(b["t_ns"]), time.time_ns(), dtype=np.int64)
                out[IMU_OUTPUTS[name]] = ImuSamples(
                    b["t_ns"], b["gyro"], b["accel"], float(info.rate_hz or 0.0) if info else 0.0,
                    sensor_id, "FRD", arrival, b["flags"], b["temperature_c"])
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

"""A static IMU with white noise as a source stage, for exercising the runtime."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from imuflow.imu import ImuSamples
from imuflow.stages.base import Report, stage_params
from imuflow.stages.source import Source, SourceBatch
from imuflow.units import STANDARD_GRAVITY

__all__ = ["SynthSource", "SynthParams"]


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

"""The Allan monitor stage: streaming Allan deviation of an IMU stream on its static periods,
five-term identification, and the noise model the fusion takes.

Ma, Zheng & Wu 2007, section 3: the long-term errors (bias instability, rate random walk)
are identified with Allan variance (IEEE Std 952/1293) and put in the integrated filter.
:class:`imuflow.allan.streaming.AllanMonitor` does the estimation in bounded memory; this stage
decides what to publish: the prior (a model identified beforehand on a static record, from
``imuflow allan --json``) at the start, then its own model once it rests on at least
``min_static_s`` of static data and on more samples than the prior. Each guard warning is
passed on once per code and axis.
"""

from __future__ import annotations

from dataclasses import dataclass

from imuflow.allan.result import AllanResult
from imuflow.allan.streaming import AllanMonitor as _Monitor
from imuflow.imu import ImuSamples
from imuflow.io.allan_model import load_model_json
from imuflow.stages.base import Report, stage_params

__all__ = ["AllanMonitor", "AllanMonitorParams"]


@dataclass(frozen=True)
class AllanMonitorParams:
    """The ``allan_monitor`` service's params (services/allan_monitor/service.yaml)."""

    update_interval_s: float
    assume_static: bool
    prior: str
    min_static_s: float
    baseline_s: float
    recent_s: float
    departure_factor: float
    max_overlap: int


class AllanMonitor:
    """Live Allan analysis of an IMU stream (see the module docstring).

    Outputs are models in the dict form of :meth:`AllanResult.to_dict` with an ``"origin"``
    key, ``"prior"`` or ``"live"``.

    Attributes
    ----------
    result : AllanResult or None
        The newest analysis (published or not), for a display.
    published : int
        Models handed out so far.
    """

    INPUTS = ("imu",)
    OUTPUTS = ("model",)

    def __init__(self, params: AllanMonitorParams, report=None):
        self.params = params
        self.report = report if report is not None else Report()
        self.prior = load_model_json(params.prior) if params.prior else None
        self.prior_samples = int(self.prior.get("n_samples", 0)) if self.prior else 0
        self.monitor: _Monitor | None = None
        self.result: AllanResult | None = None
        self.published = 0
        self._warned: set = set()

    @classmethod
    def from_params(cls, params=None, report=None) -> "AllanMonitor":
        return cls(stage_params(AllanMonitorParams, "allan_monitor", params), report)

    def start(self) -> dict | None:
        """Before any IMU: the prior, so that the fusion can start with it."""
        return self._publish(self.prior, "prior") if self.prior is not None else None

    @property
    def static_s(self) -> float:
        """Static data seen so far, s."""
        return self.monitor.static_samples / self.monitor.fs_hz if self.monitor else 0.0

    def process(self, samples: ImuSamples) -> dict | None:
        """Take one batch; returns a model when an update is due and may be published."""
        if self.monitor is None:
            if not samples.rate_hz:
                self.report.count("batches_without_rate")
                if self.report.counters["batches_without_rate"] == 1:
                    self.report.warn("input has no nominal rate: cannot compute Allan deviations")
                return None
            p = self.params
            self.monitor = _Monitor(samples.rate_hz, update_interval_s=p.update_interval_s,
                                    assume_static=p.assume_static, max_overlap=p.max_overlap,
                                    baseline_s=p.baseline_s, recent_s=p.recent_s,
                                    departure_factor=p.departure_factor)
        res = self.monitor.process(samples.t_ns, samples.gyro, samples.accel)
        return None if res is None else self._take(res)

    def _take(self, res: AllanResult) -> dict | None:
        self.result = res
        self.report.info["static_s"] = f"{self.static_s:.1f}"
        self.report.info["state_bytes"] = str(self.monitor.nbytes)
        for w in res.warnings:
            code = w.get("code", "") if isinstance(w, dict) else str(w)
            key = (code, w.get("axis")) if isinstance(w, dict) else code
            if key not in self._warned and code != "no_static_data":
                self._warned.add(key)
                self.report.warn(w.get("message", str(w)) if isinstance(w, dict) else str(w),
                                 t_ns=res.sensor_time_ns or 0)
        return self._publish(res.to_dict(), "live") if self._ready() else None

    def _ready(self) -> bool:
        """An own model rests on enough static data, and on more than the prior."""
        return (self.static_s >= self.params.min_static_s
                and self.monitor.static_samples > self.prior_samples)

    def _publish(self, model: dict, origin: str) -> dict:
        self.published += 1
        self.report.info["last_model"] = f"{origin}: {model.get('n_samples', 0)} samples"
        return dict(model, origin=origin)

    def finish(self) -> dict | None:
        """End of stream: the model from all the data, if it may be published."""
        if self.monitor is None:
            self.report.info["summary"] = f"{self.published} model(s) published"
            return None
        res = self.monitor.snapshot(self.monitor.last_time_ns)
        self.result = res
        out = self._publish(res.to_dict(), "live") if self._ready() else None
        self.report.info["summary"] = (f"{self.static_s:.0f} s of static data seen; {self.published} "
                                       f"model(s) published; state {self.monitor.nbytes / 1e3:.0f} kB")
        return out

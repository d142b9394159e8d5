"""The Allan monitor stage: streaming Allan deviation of an IMU stream on its static periods,
five-term identification, and the noise model the fusion takes.

Ma, Zheng & Wu 2007, section 3: the long-term errors (bias instability, rate random walk)
are identified with Allan variance (IEEE Std 952/1293) and put in the integrated filter.
:class:`imuflow.allan.streaming.AllanMonitor` does the estimation in bounded memory; this stage
decides what to publish: the prior (a model identified beforehand on a static record, from
``imuflow allan --json``) at the start, then its own model once it rests on at least
``min_static_s`` of static data and on more samples than the prior. Each guard warning is
passed on once per code and axis.

The rate. The streaming estimator assumes even sampling at a known rate. A stream that states
no nominal rate (live MAVLink telemetry: 4-50 Hz, jittered, with gaps) gets it from its data:
the median interval of its first ``rate_samples`` samples, the robust spread of the intervals
(1.4826 MAD / median, the normal-consistent scale of Rousseeuw & Croux 1993) stated in the
status. The analysis is then declared not meaningful, once, with the reason, and nothing is
published (a fusion keeps its configured noise model), when

- the cluster at tau = 1 s, where IEEE Std 952 reads the white noise N (C.1), holds fewer than
  ``min_cluster_samples`` samples (8: three octaves of tau below 1 s to see the -1/2 slope
  apart from quantization's -1), e.g. telemetry at 4 Hz; or
- the spread of the intervals exceeds ``max_jitter`` (0.2: beyond it more than about 0.6 % of
  normal intervals pass the 1.5-period gap rule and the record falls apart into segments).

Falling behind. A fit (deviation, five-term identification) costs about 0.4 s per snapshot on
a quiet core, far more when many processes share the cores; behind a source faster than real
time (a replay, a benchmark at 10x) fits every ``update_interval_s`` of sensor time would take
more wall time than the data, and the monitor would fall behind its input. With
``max_fit_share`` below 1 (the default 1 fits every update, so that a replay gives the same
models on any machine), while it is behind (``behind()``: in a pipeline, messages wait in the
node's input queue) the fits may take at most that share of the wall time: after a fit of F s, an update that falls due sooner
than F / ``max_fit_share`` s after that fit began is skipped (counted in ``updates_skipped``;
the next falls due one interval later). Every sample is still analysed (``samples_analysed``):
the models are fewer, never poorer, and the model at the end rests on all the data.
In-process (the harness, the experiment) nothing is ever behind: every update is fitted, so
the models do not depend on the machine's speed.

Telemetry samples are instantaneous values of a sensor sampled much faster: their white
noise is the sensor's folded into the telemetry band, so a model identified on them describes
the stream the fusion receives, not the sensor's data sheet.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from imuflow.allan.result import AllanResult
from imuflow.allan.streaming import AllanMonitor as _Monitor
from imuflow.imu import ImuSamples
from imuflow.io.allan_model import load_model_json
from imuflow.stages.base import Report, stage_params

__all__ = ["AllanMonitor", "AllanMonitorParams", "fit_summary"]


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
    rate_samples: int
    min_cluster_samples: int
    max_jitter: float
    max_fit_share: float


MAD_TO_SIGMA = 1.4826
"""Scale of the median absolute deviation to a normal standard deviation (1 / Phi^-1(3/4))."""


def fit_summary(res: AllanResult) -> str:
    """The status line of a model: per axis, the terms the data support, each fitted value
    over its IEEE 952 slope read-off (B: the fitted curve's flat level over the measured
    one), and the share of fitted taus where the model lies inside the 95 % band."""
    parts = []
    for ax in res.axes:
        ratios = [f"{t} {ag['ratio']:.3g}" for t, ag in ax.agreement.items()
                  if ag.get("ratio") is not None and math.isfinite(ag["ratio"])]
        sel = ",".join(ax.selection.get("selected", [])) if ax.selection else ""
        inside = ax.band.get("inside_fraction", math.nan) if ax.band else math.nan
        band = f"inside 95 % band {100 * inside:.0f} %" if math.isfinite(inside) else "no model"
        misfit = len(ax.band.get("regions", [])) if ax.band else 0
        parts.append(f"{ax.axis}: [{sel}] fit/slope {' '.join(ratios) or '-'}; {band}"
                     + (f", {misfit} region(s) not fitted" if misfit else ""))
    return "; ".join(parts)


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

    def __init__(self, params: AllanMonitorParams, report=None, clock=time.perf_counter,
                 behind=None):
        self.params = params
        self.clock = clock                   # wall time, s (the fit budget; a test's own)
        self.behind = behind or (lambda: False)   # whether input waits (the node's queue)
        self._fit_began: float | None = None
        self._fit_s = 0.0
        self.fits = 0
        self.report = report if report is not None else Report()
        self.prior = load_model_json(params.prior) if params.prior else None
        self.prior_samples = int(self.prior.get("n_samples", 0)) if self.prior else 0
        self.monitor: _Monitor | None = None
        self.result: AllanResult | None = None
        self.published = 0
        self._warned: set = set()
        self._probe: list[ImuSamples] = []   # batches held while the rate is measured
        self.unusable = ""                   # why the analysis is not meaningful, once known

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
            if self.unusable:
                self.report.count("samples_not_analysed", len(samples))
                return None
            samples = self._start(samples)
            if samples is None:
                return None
        self.report.count("samples_analysed", len(samples))
        skipped = self.monitor.skipped_updates
        t0 = self.clock()
        res = self.monitor.process(samples.t_ns, samples.gyro, samples.accel,
                                   update=self._may_fit(t0))
        if self.monitor.skipped_updates != skipped:
            self.report.count("updates_skipped", self.monitor.skipped_updates - skipped)
        if res is None:
            return None
        self._fit_began, self._fit_s = t0, self.clock() - t0
        self.fits += 1
        return self._take(res)

    def _may_fit(self, now: float) -> bool:
        """Whether a fit falling due now may run: always while the monitor keeps up, within
        ``max_fit_share`` of the wall time while it is behind."""
        share = self.params.max_fit_share
        if self._fit_began is None or share >= 1.0 or not self.behind():
            return True
        return now - self._fit_began >= self._fit_s / share

    def _start(self, samples: ImuSamples | None, final: bool = False) -> ImuSamples | None:
        """The nominal rate, stated or measured (module docstring); builds the monitor when
        the analysis is meaningful at it. Returns the samples to analyse now (those held
        while measuring included), or None."""
        if samples is not None and samples.rate_hz and not self._probe:
            fs = float(samples.rate_hz)
            self.report.info["rate"] = f"{fs:.6g} Hz as the stream states"
            reason = self._cluster_reason(fs)
        else:
            if samples is not None:
                self.report.count("batches_without_rate")
                if len(samples):
                    self._probe.append(samples)
            held = sum(len(b) for b in self._probe)
            if held < self.params.rate_samples and not (final and held > 2):
                return None
            t = np.concatenate([b.t_ns for b in self._probe])
            fs, reason = self._measure(t)
            samples = ImuSamples(t, np.concatenate([b.gyro for b in self._probe]),
                                 np.concatenate([b.accel for b in self._probe]), fs,
                                 self._probe[0].sensor_id, self._probe[0].frame)
            self._probe = []
        if reason:
            self.unusable = reason
            self.report.info["analysis"] = f"not meaningful: {reason}"
            self.report.warn(f"Allan analysis not meaningful: {reason}; no model published "
                             "(a fusion keeps its configured noise model)",
                             t_ns=int(samples.t_ns[0]) if len(samples) else None)
            self.report.count("samples_not_analysed", len(samples))
            return None
        p = self.params
        self.monitor = _Monitor(fs, update_interval_s=p.update_interval_s,
                                assume_static=p.assume_static, max_overlap=p.max_overlap,
                                baseline_s=p.baseline_s, recent_s=p.recent_s,
                                departure_factor=p.departure_factor)
        return samples

    def _measure(self, t_ns: np.ndarray) -> tuple[float, str]:
        """Rate (Hz) from the median sample interval of ``t_ns``, its spread stated in the
        report, and the reason the analysis is not meaningful ("" when it is)."""
        d = np.diff(t_ns)
        d = d[d > 0]
        if not d.size:
            return 0.0, "the time stamps do not advance: no sample interval to take a rate from"
        med = float(np.median(d))
        spread = MAD_TO_SIGMA * float(np.median(np.abs(d - med))) / med
        lo, hi = np.percentile(d, [5, 95]) / 1e6
        fs = 1e9 / med
        self.report.info["rate"] = (
            f"{fs:.4g} Hz from the data (the stream states none): median interval "
            f"{med / 1e6:.4g} ms of {d.size} intervals, spread {100 * spread:.3g} % "
            f"(1.4826 MAD / median), 5-95 % {lo:.4g}-{hi:.4g} ms")
        if spread > self.params.max_jitter:
            return fs, (f"the sample intervals spread {100 * spread:.3g} % (1.4826 MAD / median), "
                        f"above the {100 * self.params.max_jitter:.3g} % bound: Allan variance "
                        "assumes even sampling")
        return fs, self._cluster_reason(fs)

    def _cluster_reason(self, fs_hz: float) -> str:
        """Why the cluster at tau = 1 s is too small at ``fs_hz`` ("" when it is not)."""
        need = self.params.min_cluster_samples
        if fs_hz * 1.0 >= need:
            return ""
        octaves = math.log2(need)
        return (f"at {fs_hz:.3g} Hz the cluster at tau = 1 s holds {fs_hz:.3g} samples; reading "
                f"the white noise N there (IEEE Std 952, C.1) needs at least {need} "
                f"({octaves:.3g} octaves of tau below 1 s)")

    def _take(self, res: AllanResult) -> dict | None:
        self.result = res
        self.report.info["static_s"] = f"{self.static_s:.1f}"
        self.report.info["state_bytes"] = str(self.monitor.nbytes)
        self.report.info["fit_vs_slope"] = fit_summary(res)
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
        if self.monitor is None and self._probe and not self.unusable:
            samples = self._start(None, final=True)    # a stream shorter than rate_samples
            if samples is not None:
                self.report.count("samples_analysed", len(samples))
                self.monitor.process(samples.t_ns, samples.gyro, samples.accel)
        if self.monitor is None:
            why = f"; Allan analysis {self.report.info['analysis']}" if self.unusable else ""
            self.report.info["summary"] = f"{self.published} model(s) published{why}"
            return None
        res = self.monitor.snapshot(self.monitor.last_time_ns)
        self.result = res
        out = self._publish(res.to_dict(), "live") if self._ready() else None
        skipped = (f" ({self.monitor.skipped_updates} update(s) skipped: fits kept to "
                   f"{100 * self.params.max_fit_share:.0f} % of the wall time)"
                   if self.monitor.skipped_updates else "")
        self.report.info["summary"] = (f"{self.static_s:.0f} s of static data seen; {self.published} "
                                       f"model(s) published{skipped}; state "
                                       f"{self.monitor.nbytes / 1e3:.0f} kB")
        return out

"""The decimate stage: a sensor-rate IMU stream down to an output rate, through the paper's
optimal FIR as anti-alias filter (or naively, every M-th sample, for comparison).

Ma, Zheng & Wu 2007, section 3: the optimal low-pass (:func:`imuflow.dsp.lowpass.design_lowpass`)
is here designed at the input rate with its passband ``[0, passband_hz]`` and its stopband from
``stopband_hz`` (at most ``rate_hz - passband_hz``, so that nothing aliases into the passband;
the default is the output Nyquist frequency, so that nothing aliases at all) and applied by
:class:`imuflow.dsp.decimate.StreamingDecimator` (only the kept outputs computed). The factor
is ``M = round(input rate / rate_hz)``; an input rate that is not a multiple of ``rate_hz``
decimates by the nearest integer and says so.

Output ``m`` of a segment is centred on its input sample ``mM``: its sensor time is that
sample's, exactly (the FIR's delay of (N-1)/2 input samples is latency, not a shift), and so
is its arrival time. The filter starts in its steady state (the signal constant at the first
sample before it) and at a segment's end (a gap, a change of rate, the end of the stream) is
flushed with the signal constant at the last sample after it: a segment of n samples gives
``ceil(n / M)`` outputs, ``scipy.signal.resample_poly(x, 1, M, window=h, padtype="edge")``.
``mode: naive`` outputs the same grid unfiltered. A NaN/Inf input is held at the channel's
last finite value (``repaired_samples``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from imuflow.dsp.decimate import NaiveDecimator, StreamingDecimator
from imuflow.dsp.timing import break_reason, find_breaks
from imuflow.imu import ImuSamples
from imuflow.stages.base import Checked, ParamError, Report, stage_params
from imuflow.stages.prefilter import PrefilterParams, design

__all__ = ["Decimate", "DecimateParams"]


@dataclass(frozen=True)
class DecimateParams:
    """The ``decimate`` service's params (units and help: services/decimate/service.yaml)."""

    rate_hz: float
    mode: str
    passband_hz: float
    stopband_hz: float
    ripple_db: float
    attenuation_db: float
    method: str
    max_taps: int
    fs_hz: float


class Decimate(Checked):
    """Decimation of an IMU stream (see the module docstring).

    Attributes
    ----------
    design : FirDesign or None
        The anti-alias filter in use (None in naive mode).
    factor : int or None
        The decimation factor in use.
    """

    INPUTS = ("imu",)
    OUTPUTS = ("imu",)

    def __init__(self, params: DecimateParams, report=None):
        self.report = report if report is not None else Report()
        if params.passband_hz >= params.rate_hz / 2:
            raise ParamError("passband_hz", f"{params.passband_hz:g} Hz must lie below the output "
                                            f"Nyquist frequency ({params.rate_hz / 2:g} Hz)")
        if params.stopband_hz and not params.passband_hz < params.stopband_hz <= \
                params.rate_hz - params.passband_hz:
            raise ParamError("stopband_hz", f"{params.stopband_hz:g} Hz must lie between the "
                                            f"passband edge ({params.passband_hz:g} Hz) and "
                                            f"rate_hz - passband_hz ({params.rate_hz - params.passband_hz:g} Hz), "
                                            "above which it would alias into the passband; 0: "
                                            "the output Nyquist frequency")
        self.params = params
        self.design = None
        self.factor: int | None = None
        self.rate: float | None = None
        self.dec = None
        self._t_last: int | None = None
        self._like: ImuSamples | None = None

    @classmethod
    def from_params(cls, params=None, report=None) -> "Decimate":
        return cls(stage_params(DecimateParams, "decimate", params), report)

    @classmethod
    def validate(cls, params=None) -> None:
        """The params, and the design at ``fs_hz``."""
        stage = cls.from_params(params)
        stage._make(stage.params.fs_hz)

    @classmethod
    def describe(cls, params=None) -> list[str]:
        stage = cls.from_params(params)
        p = stage.params
        stage._make(p.fs_hz)
        if stage.design is None:
            return [f"at {p.fs_hz:g} Hz: 1 sample in {stage.factor} kept, unfiltered (naive)"]
        return [f"at {p.fs_hz:g} Hz: by {stage.factor} to {p.fs_hz / stage.factor:g} Hz through "
                + stage.design.describe()]

    def _make(self, fs_hz: float):
        """The decimator for an input at ``fs_hz``."""
        p = self.params
        m = int(round(fs_hz / p.rate_hz))
        if m < 1:
            raise ParamError("rate_hz", f"{p.rate_hz:g} Hz is above the input rate ({fs_hz:g} Hz)")
        self.factor = m
        if p.mode == "naive":
            self.design = None
            return NaiveDecimator(m, n_channels=6)
        stop = p.stopband_hz or fs_hz / m / 2
        lp = PrefilterParams(passband_hz=p.passband_hz, stopband_hz=stop, ripple_db=p.ripple_db,
                             attenuation_db=p.attenuation_db, method=p.method, phase="linear",
                             max_taps=p.max_taps, fs_hz=fs_hz, notch_hz=[], notch_q=1.0)
        self.design = design(lp, fs_hz)
        return StreamingDecimator(self.design.taps, m, n_channels=6)

    def _start(self, rate: float) -> None:
        self.dec = self._make(rate)
        self.rate = rate
        out = rate / self.factor
        if abs(out - self.params.rate_hz) > 1e-9 * out:
            self.report.warn(f"the input rate {rate:g} Hz is not a multiple of rate_hz "
                             f"{self.params.rate_hz:g} Hz: decimating by {self.factor} to {out:g} Hz")
        self.report.info["design"] = (f"by {self.factor} to {out:g} Hz, " +
                                      ("every M-th sample, unfiltered" if self.design is None
                                       else self.design.describe()))
        self.report.info["latency_ms"] = f"{self.dec.delay_samples / rate * 1e3:.2f}"

    # -- the stream -----------------------------------------------------------------------
    def process(self, samples: ImuSamples) -> ImuSamples | None:
        """Take one batch; returns the output samples now complete (maybe none)."""
        rate = samples.rate_hz or self.params.fs_hz
        head = []
        if self.dec is None or rate != self.rate:
            if self.dec is not None:
                self.report.warn(f"sample rate changed {self.rate:g} -> {rate:g} Hz: flushed and "
                                 "redesigned")
                head.append(self._flush())
                self._t_last = None
            self._start(rate)
        self._like = samples
        t = samples.t_ns
        brk, dts = find_breaks(t, rate, self._t_last)
        if len(t):
            self._t_last = int(t[-1])
        tags = np.column_stack([t, samples.arrival_ns if samples.arrival_ns is not None
                                else np.zeros(len(t), np.int64)])
        edges = np.concatenate([[0], brk, [len(t)]]).astype(int)
        parts = head
        for a, b in zip(edges[:-1], edges[1:]):
            if a in brk:            # no filter window spans a break in sensor time
                dt = int(dts[np.searchsorted(brk, a)])
                self.report.count("decimator_resets")
                self.report.warn(f"decimator restarted at a {break_reason(dt, 1e9 / rate)} in "
                                 f"sensor time (t={int(t[a]) / 1e9:.3f} s)", t_ns=int(t[a]))
                parts.append(self._flush())
            if b > a:
                parts.append(self.dec.process(samples.x[a:b], tags[a:b]))
        return self._emit(parts)

    def _flush(self):
        return self.dec.flush(tags=True)

    def _emit(self, parts) -> ImuSamples:
        parts = [p for p in parts if len(p[0])] or [(np.empty((0, 6)), np.zeros((0, 2), np.int64))]
        y = np.concatenate([p[0] for p in parts])
        tags = np.concatenate([p[1].reshape(-1, 2) for p in parts])
        arrival = tags[:, 1]
        out = self._like.with_samples(tags[:, 0], y, arrival_ns=arrival if arrival.all() and
                                      len(arrival) else None)
        return dataclasses.replace(out, rate_hz=self.rate / self.factor)

    def finish(self) -> ImuSamples | None:
        """End of stream: the outputs still due (the signal held at its last sample)."""
        if self.dec is None:
            self.report.info["summary"] = "no samples"
            return None
        out = self._emit([self._flush()])
        self.report.counters["repaired_samples"] = int(self.dec.n_replaced)
        self.report.info["summary"] = (f"by {self.factor} ({self.rate:g} -> "
                                       f"{self.rate / self.factor:g} Hz), " +
                                       ("naive" if self.design is None else
                                        f"{self.design.numtaps} taps ({self.params.method})"))
        return out

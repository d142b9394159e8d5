"""The spectrum stage: a live Welch PSD and STFT spectrogram of the six IMU channels, with the
motion band's upper edge and the vibration lines estimated from it.

Ma, Zheng & Wu 2007, section 2: the IMU's errors are told apart by their spectrum (motion
below a band edge, vibration and noise above it; the paper's Fig. 4 compares FT, STFT and
wavelet views). Here: segments of ``nperseg`` samples (window ``window``, overlap
``overlap``) from :class:`imuflow.dsp.spectrum.StreamingSpectrum`, never spanning a gap in
sensor time (the segmentation restarts there); every ``report_s`` of sensor time a report:
the Welch average of the last ``n_average`` segments, the band edge per channel
(:func:`~imuflow.dsp.spectrum.motion_band_edge`) and the vibration lines
(:func:`~imuflow.dsp.spectrum.vibration_peaks`). A NaN/Inf sample is held at the channel's
last finite value (``repaired_samples``).

Beside the spectrum, the vibration metrics of the autopilots: ArduPilot's vibration level
per accelerometer axis (:class:`imuflow.dsp.vibration.VibrationLevels`: the RMS above a 5 Hz
floor, what its ``VIBE`` log and MAVLink ``VIBRATION`` show) on every sample, the clipped
samples (``accel_clipping``: the sensor's clip flag or an axis beyond ``clip_limit_m_s2``),
and each report's dominant line per sensor (the strongest of its three axes), in the status
(``vibration_m_s2``, ``dominant_lines``) and in Rerun.

The six estimates of a report are made a channel at a time over the following batches, at
least one per batch and more while the batch has spent less than ``budget_s``, so that no
batch of a live stream waits for all six (about 0.3 ms each for 513 bins).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from imuflow.dsp.repair import hold_nonfinite
from imuflow.dsp.spectrum import (StreamingSpectrum, VibrationLines, motion_band_edge,
                                  vibration_peaks)
from imuflow.dsp.timing import break_reason, find_breaks
from imuflow.dsp.vibration import VibrationLevels
from imuflow.imu import ImuSamples
from imuflow.msg.flags import SampleFlag
from imuflow.stages.base import Checked, ParamError, Report, stage_params

__all__ = ["Spectrum", "SpectrumParams", "SpectrumReport", "SpectrumUpdate", "CHANNELS"]

CHANNELS = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")
UNITS = ("rad/s",) * 3 + ("m/s^2",) * 3


@dataclass(frozen=True)
class SpectrumParams:
    """The ``spectrum`` service's params (services/spectrum/service.yaml)."""

    nperseg: int
    overlap: float
    window: str
    n_average: int
    report_s: float
    fraction: float
    margin: float
    prominence_db: float
    max_peaks: int
    fs_hz: float
    clip_limit_m_s2: float


@dataclass
class SpectrumReport:
    """One estimate: the Welch PSD at sensor time ``t_ns`` and what was read off it.

    Attributes
    ----------
    t_ns : int
    f_hz : ndarray (nf,)
    psd : ndarray (nf, 6)
        One-sided PSD per channel, (rad/s)^2/Hz and (m/s^2)^2/Hz.
    band_edge_hz : ndarray (6,)
        Motion band edge per channel, Hz (NaN: none found).
    peaks : list of Peaks (6)
        Vibration lines per channel, strongest first.
    segments : int
        Segments in the average.
    """

    t_ns: int
    f_hz: np.ndarray
    psd: np.ndarray
    band_edge_hz: np.ndarray = field(default_factory=lambda: np.empty(0))
    peaks: list = field(default_factory=list)
    segments: int = 0
    span_s: float = 0.0

    def lines(self) -> VibrationLines:
        """The vibration lines of every axis as one table (what ``spectrum/peaks`` carries)."""
        axis = np.concatenate([np.full(len(pk.f_hz), i) for i, pk in enumerate(self.peaks)] or [[]])
        f = np.concatenate([pk.f_hz for pk in self.peaks] or [[]])
        a = np.concatenate([pk.amplitude for pk in self.peaks] or [[]])
        df = float(self.f_hz[1] - self.f_hz[0]) if self.f_hz.size > 1 else 0.0
        return VibrationLines(self.t_ns, axis, f, a, df, self.span_s)

    def text(self, with_time: bool = True) -> str:
        """One line for a person: the band edges and the vibration lines with amplitudes."""
        parts = [f"{a} {e:.2f}" if np.isfinite(e) else f"{a} none"
                 for a, e in zip(CHANNELS, self.band_edge_hz)]
        lines = [f"{a}: " + ", ".join(f"{fr:.2f} Hz ({am:.3g} {u})" for fr, am in zip(pk.f_hz, pk.amplitude))
                 for a, u, pk in zip(CHANNELS, UNITS, self.peaks) if len(pk.f_hz)]
        head = f"t={self.t_ns / 1e9:.1f} s: " if with_time else ""
        return (f"{head}motion band edge (Hz) {', '.join(parts)}; vibration "
                "lines: " + ("; ".join(lines) if lines else "none"))

    def dominant(self) -> dict:
        """The strongest line of each sensor: ``{"gyro": (channel, f_hz, amplitude) or None,
        "accel": ...}`` (amplitude in rad/s or m/s^2)."""
        out = {}
        for sensor, first in (("gyro", 0), ("accel", 3)):
            best = None
            for c in range(first, first + 3):
                pk = self.peaks[c] if c < len(self.peaks) else None
                if pk is not None and len(pk.f_hz):
                    i = int(np.argmax(pk.amplitude))
                    if best is None or pk.amplitude[i] > best[2]:
                        best = (CHANNELS[c], float(pk.f_hz[i]), float(pk.amplitude[i]))
            out[sensor] = best
        return out


@dataclass
class SpectrumUpdate:
    """What one batch added: new spectrogram rows, and the reports it completed.

    Attributes
    ----------
    t_mid_ns : ndarray (k,) int64
        Sensor time of the centre of each new segment.
    rows : ndarray (k, nf, 6)
        PSD of each new segment.
    reports : list of SpectrumReport
    vibration_t_ns : int or None
        Sensor time of the batch's last accelerometer sample (None: the batch had none).
    vibration : ndarray (3,)
        ArduPilot's vibration level per accelerometer axis after it, m/s^2.
    """

    t_mid_ns: np.ndarray
    rows: np.ndarray
    reports: list = field(default_factory=list)
    vibration_t_ns: int | None = None
    vibration: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Spectrum(Checked):
    """Live spectrum of an IMU stream (see the module docstring)."""

    INPUTS = ("imu",)
    OUTPUTS = ()

    def __init__(self, params: SpectrumParams, report=None):
        self.params = params
        self.report = report if report is not None else Report()
        try:
            signal.get_window(params.window, params.nperseg)
        except (ValueError, TypeError) as e:
            raise ParamError("window", f"{params.window!r} is not a scipy.signal.get_window window "
                                       f"({e}); accepted e.g. hann, hamming, blackman, boxcar, flattop") from None
        try:
            self._make(params.fs_hz)
        except ValueError as e:
            raise ParamError("overlap" if "noverlap" in str(e) else "nperseg", str(e)) from None
        self.rate: float | None = None
        self.spec: StreamingSpectrum | None = None
        self.last = np.zeros(6)            # last finite value per channel (NaN hold)
        self.t_last: int | None = None
        self.next_report: int | None = None
        self.reported_segments = 0
        self.pending: SpectrumReport | None = None   # being estimated, a channel per batch
        self.latest: SpectrumReport | None = None
        self.n_reports = 0
        if not params.clip_limit_m_s2 >= 0:
            raise ParamError("clip_limit_m_s2", f"{params.clip_limit_m_s2!r}: a magnitude in "
                                                "m/s^2 (0: only the sensor's clip flags)")
        self.vibe = VibrationLevels(params.clip_limit_m_s2)
        self._vibe_t: int | None = None

    @classmethod
    def from_params(cls, params=None, report=None) -> "Spectrum":
        return cls(stage_params(SpectrumParams, "spectrum", params), report)

    @classmethod
    def describe(cls, params=None) -> list[str]:
        p = cls.from_params(params).params
        fs, n = p.fs_hz, p.nperseg
        hop = n - int(p.overlap * n)
        span = (hop * (p.n_average - 1) + n) / fs
        return [f"at {fs:g} Hz: segments of {n} samples ({n / fs:.2f} s, resolution {fs / n:.3g} Hz), "
                f"a new one every {hop} samples; PSD = Welch average of the last "
                f"{p.n_average} ({span:.1f} s), reported every {p.report_s:g} s"]

    def _make(self, fs_hz):
        p = self.params
        return StreamingSpectrum(fs_hz, p.nperseg, noverlap=int(p.overlap * p.nperseg),
                                 window=p.window, n_average=p.n_average)

    def _restart(self, why: str, t_ns=None) -> None:
        self.report.count("spectrum_resets")
        self.report.warn(f"spectrum segmentation restarted: {why}", t_ns=t_ns)
        self.spec.reset()

    # -- the stream -----------------------------------------------------------------------
    def process(self, samples: ImuSamples, budget_s: float | None = 0.25e-3) -> SpectrumUpdate:
        """Take one batch; returns the new spectrogram rows and a report if one completed.

        ``budget_s``: processing time after which this batch estimates no further channel of
        a pending report (None: finish it now).
        """
        t0 = time.perf_counter()
        p = self.params
        t = samples.t_ns
        rows_t, rows = [], []
        if len(t):
            rate = samples.rate_hz or p.fs_hz
            if rate != self.rate:
                if self.rate is not None:
                    self._restart(f"sample rate changed {self.rate:g} -> {rate:g} Hz", int(t[0]))
                self.spec = self._make(rate)
                self.rate = rate
                self.report.info["resolution_hz"] = f"{rate / self.spec.nperseg:.4g}"
            self._vibration(samples)
            x, self.last, nbad = hold_nonfinite(samples.x, self.last)
            if nbad:
                self.report.count("repaired_samples", nbad)
            # a segment must not span a gap: split the batch where the clock breaks
            brk, dts = find_breaks(t, rate, self.t_last)
            self.t_last = int(t[-1])
            edges = np.concatenate([[0], brk, [len(t)]]).astype(int)
            for a, b in zip(edges[:-1], edges[1:]):
                if a == b:
                    continue
                if a in brk:
                    dt = int(dts[np.searchsorted(brk, a)])
                    kind = {"backwards": "time going backwards", "gap": "a gap",
                            "rate": "a rate jump"}[break_reason(dt, 1e9 / rate)]
                    self._restart(f"{kind} of {dt / 1e6:.1f} ms at t={int(t[a]) / 1e9:.3f} s", int(t[a]))
                t_mid, r = self.spec.process(x[a:b], t[a:b])
                if len(r):
                    rows_t.append(t_mid)
                    rows.append(r)
            if self.next_report is None:
                self.next_report = int(t[0]) + int(p.report_s * 1e9)
            if (self.pending is None and self.t_last >= self.next_report
                    and self.spec.n_segments > self.reported_segments):
                self._start_report(self.t_last)
                step = int(p.report_s * 1e9)
                self.next_report = max(self.next_report + step, self.t_last + 1)
        done = self._continue_report(t0, budget_s) if self.pending is not None else None
        return self._update(rows_t, rows, [done] if done else [])

    def _vibration(self, samples: ImuSamples) -> None:
        """ArduPilot's levels and the clip count over the batch's accelerometer samples."""
        flags = samples.flags
        clipped = None if flags is None else (flags & np.uint32(SampleFlag.CLIPPED)) != 0
        before = self.vibe.clipping
        n0 = self.vibe.samples
        self.vibe.process(samples.t_ns, samples.accel, clipped)
        if self.vibe.clipping > before:
            self.report.count("accel_clipping", self.vibe.clipping - before)
        if self.vibe.samples > n0:
            good = np.all(np.isfinite(samples.accel), axis=1)
            self._vibe_t = int(samples.t_ns[np.flatnonzero(good)[-1]])
            self.report.info["vibration_m_s2"] = json.dumps(
                {a: float(f"{v:.5g}") for a, v in zip("xyz", self.vibe.level)})

    def _update(self, rows_t, rows, reports) -> SpectrumUpdate:
        vib = dict(vibration_t_ns=self._vibe_t, vibration=self.vibe.level.copy())
        self._vibe_t = None
        if rows:
            return SpectrumUpdate(np.concatenate(rows_t).astype(np.int64), np.concatenate(rows),
                                  reports, **vib)
        nf = self.spec.f_hz.size if self.spec is not None else 0
        return SpectrumUpdate(np.empty(0, np.int64), np.empty((0, nf, 6)), reports, **vib)

    def _start_report(self, t_ns: int) -> None:
        f, psd = self.spec.psd()
        if psd is None:
            return
        self.reported_segments = self.spec.n_segments
        segments = min(self.reported_segments, self.params.n_average)
        self.pending = SpectrumReport(int(t_ns), f, psd.copy(), segments=segments,
                                      span_s=(self.spec.hop * (segments - 1) + self.spec.nperseg)
                                      / self.rate)

    def _continue_report(self, t0, budget_s) -> SpectrumReport | None:
        """Estimate the next channels of the pending report; return it once all six are."""
        p, r = self.params, self.pending
        edges = list(r.band_edge_hz)
        while len(edges) < len(CHANNELS):
            col = r.psd[:, len(edges)]
            edges.append(motion_band_edge(r.f_hz, col, fraction=p.fraction, margin=p.margin))
            r.peaks.append(vibration_peaks(r.f_hz, col, prominence_db=p.prominence_db,
                                           max_peaks=p.max_peaks))
            if budget_s is not None and time.perf_counter() - t0 > budget_s:
                break
        r.band_edge_hz = np.array(edges, dtype=float)
        if len(edges) < len(CHANNELS):
            return None
        self.pending = None
        self._publish(r)
        return r

    def _publish(self, r: SpectrumReport) -> None:
        self.n_reports += 1
        self.latest = r
        info = self.report.info
        info["band_edge_hz"] = json.dumps({a: (None if not np.isfinite(e) else round(float(e), 4))
                                           for a, e in zip(CHANNELS, r.band_edge_hz)})
        info["peaks"] = json.dumps({a: [[round(float(fr), 4), float(f"{am:.6g}")]
                                        for fr, am in zip(pk.f_hz, pk.amplitude)]
                                    for a, pk in zip(CHANNELS, r.peaks)})
        info["psd_segments"] = str(r.segments)
        info["dominant_lines"] = json.dumps(
            {s: (None if d is None else {"channel": d[0], "f_hz": round(d[1], 4),
                                         "amplitude": float(f"{d[2]:.6g}")})
             for s, d in r.dominant().items()})
        info["report_t_s"] = f"{r.t_ns / 1e9:.3f}"

    def finish(self) -> SpectrumUpdate:
        """End of stream: finish the pending report, and report the segments not yet in one."""
        info = self.report.info
        if self.spec is None:
            info["summary"] = "no samples"
            return self._update([], [], [])
        done = [self._continue_report(None, None)] if self.pending is not None else []
        if self.spec.n_segments > self.reported_segments:
            self._start_report(self.t_last)
            if self.pending is not None:
                done.append(self._continue_report(None, None))
        vibe = (f"; vibration (ArduPilot's, m/s^2) x {self.vibe.level[0]:.4g}, y "
                f"{self.vibe.level[1]:.4g}, z {self.vibe.level[2]:.4g}, {self.vibe.clipping} "
                f"clipped samples")
        self.report.counters.setdefault("accel_clipping", 0)
        if self.latest is None:
            info["summary"] = (f"stream shorter than one segment ({self.spec.nperseg} samples): "
                               "no spectrum" + vibe)
        else:
            info["summary"] = (f"{self.spec.n_segments} segments of {self.spec.nperseg} at "
                               f"{self.rate:g} Hz, {self.n_reports} reports; last: "
                               + self.latest.text(with_time=False) + vibe)
        return self._update([], [], [r for r in done if r is not None])


"""The prefilter stage: an optimal FIR low-pass (and optional notches) on an IMU stream,
its delay compensated in the sample times.

Ma, Zheng & Wu 2007, section 4: short-term errors above the motion band are removed before
the strapdown mechanization by an optimal low-pass filter. The design (Parks-McClellan or
least squares, shortest length that meets the specification) is
:func:`imuflow.dsp.lowpass.design_lowpass`, made at the stream's nominal rate; the filter
starts in its steady state for the first sample (no start-up transient), restarts at a gap,
and holds a NaN/Inf at the channel's last finite value (counted as ``repaired_samples``).
A stream whose whole band lies in the passband (Nyquist frequency at or below
``passband_hz``: telemetry at a few Hz) has nothing to remove: it passes unchanged, warned
once and stated in ``info["design"]``.
With linear phase the output sample times are the input times minus (N-1)/2 samples, so
downstream sees true time; the FIR's last (N-1)/2 samples stay in its state at the end.

Start of a stream, and after each restart: the first (N-1)/2 outputs are *dropped* (counted
as ``dropped_before_start``), not clamped. Their compensated times fall before the segment's
first input sample: at a stream that starts at 0 they are negative (no ROS 2 stamp, no MCAP
log time holds them), after a gap shorter than the delay they claim times the previous
segment's data covered, and their values are the steady-state assumption (the signal
constant before the first sample), not data. Clamping them would stack (N-1)/2 samples on one
time. So each segment's output starts at its first input time (``imuflow export ros2`` of a
prefiltered run needs no repair), and a segment of n samples gives n - (N-1) outputs: the
delay of (N-1)/2 samples lost at each end.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from imuflow.dsp.lowpass import (FirDesign, StreamingFir, StreamingNotch, design_lowpass,
                                 design_notch, herrmann_numtaps)
from imuflow.stages.base import Checked, ParamError, stage_params
from imuflow.stages.imu_stream import RetimedImuStage

__all__ = ["Prefilter", "PrefilterParams"]


@dataclass(frozen=True)
class PrefilterParams:
    """The ``prefilter`` service's params (units and help: services/prefilter/service.yaml)."""

    passband_hz: float
    stopband_hz: float
    ripple_db: float
    attenuation_db: float
    method: str
    phase: str
    max_taps: int
    fs_hz: float
    notch_hz: list
    notch_q: float
    max_gyro_rad_s: float
    max_accel_m_s2: float


def design(p: PrefilterParams, fs_hz: float) -> FirDesign:
    """The low-pass of ``p`` at ``fs_hz``; :class:`ParamError` names the param that makes it
    infeasible."""
    nyquist = fs_hz / 2
    if not 0 < p.passband_hz < p.stopband_hz:
        raise ParamError("stopband_hz", f"{p.stopband_hz:g} Hz must lie above the passband edge "
                                        f"({p.passband_hz:g} Hz), which must be above 0")
    if not p.stopband_hz < nyquist:
        raise ParamError("stopband_hz", f"{p.stopband_hz:g} Hz must lie below the Nyquist "
                                        f"frequency ({nyquist:g} Hz at {fs_hz:g} Hz)")
    if not 0 < p.ripple_db < 20:
        raise ParamError("ripple_db", f"got {p.ripple_db!r}, expected (0, 20) dB peak-to-peak")
    if not 0 < p.attenuation_db <= 300:
        raise ParamError("attenuation_db", f"got {p.attenuation_db!r}, expected (0, 300] dB")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = design_lowpass(fs_hz, p.passband_hz, p.stopband_hz, p.ripple_db, p.attenuation_db,
                           method=p.method, phase=p.phase, max_taps=p.max_taps, on_cap="warn")
    if not d.meets_spec:
        need = herrmann_numtaps(fs_hz, p.passband_hz, p.stopband_hz, p.ripple_db, p.attenuation_db)
        why = caught[-1].message if caught else "the specification is not met"
        raise ParamError("max_taps", f"{why} (Herrmann's estimate for this specification: "
                                     f"{need} taps)")
    return d


class _Chain:
    """FIR then notches, as one filter for TimedStream (their delays add)."""

    def __init__(self, filters):
        self.filters = filters
        self.output_shift_ns = sum(f.delay_ns for f in filters)

    def process(self, x):
        for f in self.filters:
            x = f.process(x)
        return x

    def reset(self):
        for f in self.filters:
            f.reset()

    @property
    def n_replaced(self):
        return self.filters[0].n_replaced


class _PassThrough:
    """The low-pass of a stream that lies wholly in its passband: the identity."""

    output_shift_ns = 0
    n_replaced = 0

    def process(self, x):
        return x

    def reset(self):
        pass


class _Unfiltered(_PassThrough):
    """The identity at a rate the low-pass cannot be designed for; counts what it passes."""

    def __init__(self, report):
        self.report = report

    def process(self, x):
        self.report.count("unfiltered_samples", len(x))
        return x


class Prefilter(Checked, RetimedImuStage):
    """The optimal FIR low-pass of an IMU stream (see the module docstring).

    Attributes
    ----------
    design : FirDesign or None
        The design in use (made at the first batch and at each change of rate).
    """

    INPUTS = ("imu",)
    OUTPUTS = ("imu",)

    DROP_BEFORE_START = True      # see the module docstring: dropped, not clamped
    RESET_COUNTER = "filter_resets"
    RESET_TEXT = "filter state reset"
    RATE_CHANGE_TEXT = "filter redesigned, state reset"

    def __init__(self, params: PrefilterParams, report=None):
        super().__init__(report)
        for f in params.notch_hz:
            if not isinstance(f, (int, float)) or not 0 < f < params.fs_hz / 2:
                raise ParamError("notch_hz", f"{f!r} is not a frequency between 0 and Nyquist "
                                             f"({params.fs_hz / 2:g} Hz)")
        self.params = params
        self.design: FirDesign | None = None

    @classmethod
    def from_params(cls, params=None, report=None) -> "Prefilter":
        return cls(stage_params(PrefilterParams, "prefilter", params), report)

    @classmethod
    def describe(cls, params=None) -> list[str]:
        """What ``imuflow check`` prints: the design at ``fs_hz``."""
        stage = cls.from_params(params)
        p = stage.params
        return [f"design at {p.fs_hz:g} Hz: {design(p, p.fs_hz).describe()}"]

    @classmethod
    def validate(cls, params=None) -> None:
        """The params, and the design at ``fs_hz`` (a stream at another rate redesigns)."""
        p = cls.from_params(params).params
        design(p, p.fs_hz)

    def process(self, samples):
        return super().process(self._screen(samples))

    def _screen(self, samples):
        """Values beyond any IMU's range (``max_gyro_rad_s``, ``max_accel_m_s2``: 1e30 from a
        damaged field) become NaN, held like one and counted (``out_of_range_values``): one
        such value would otherwise ring through the FIR for its whole length."""
        p = self.params
        x = samples.x
        bad = np.abs(x) > np.repeat([p.max_gyro_rad_s, p.max_accel_m_s2], 3)
        if not bad.any():
            return samples
        n = int(bad.sum())
        if not self.report.counters.get("out_of_range_values"):
            i = int(np.argmax(bad.any(axis=1)))
            self.report.warn(f"{n} value(s) beyond the IMU range (|gyro| > {p.max_gyro_rad_s:g} "
                             f"rad/s or |accel| > {p.max_accel_m_s2:g} m/s^2, e.g. "
                             f"{x[bad][0]:.3g} at t={samples.t_ns[i] / 1e9:.3f} s): held at "
                             f"the last good value, as a NaN is", t_ns=int(samples.t_ns[i]))
        self.report.count("out_of_range_values", n)
        return samples.with_samples(samples.t_ns, np.where(bad, np.nan, x), samples.arrival_ns)

    def _stream_rate(self, samples):
        r = samples.rate_hz
        return r if r and np.isfinite(r) and r > 0 else self.params.fs_hz

    def _on_rate_change(self, old, new):
        if self.design is None and self._passes(new):
            return self.flush()          # still wholly in the passband: nothing to redesign
        return super()._on_rate_change(old, new)

    def _passes(self, fs_hz) -> bool:
        return fs_hz is not None and fs_hz / 2 <= self.params.passband_hz

    def _build(self, fs_hz):
        p = self.params
        if self._passes(fs_hz):
            if self.design is not None or "design" not in self.report.info:
                self.report.warn(f"the stream at {fs_hz:.3g} Hz lies wholly in the passband "
                                 f"(Nyquist {fs_hz / 2:.3g} Hz <= {p.passband_hz:g} Hz): passed "
                                 "through unfiltered")
            self.design = None
            self.report.info["design"] = (f"none: the stream's Nyquist frequency "
                                          f"({fs_hz / 2:.3g} Hz) is within the passband")
            self.report.info["delay_ms"] = "0"
            return _PassThrough()
        try:
            d = design(p, fs_hz)
        except ParamError as e:
            if fs_hz == p.fs_hz:
                raise                    # the configured rate: the params are wrong
            # a stream (or a burst of it) at a rate the specification cannot be met at: the
            # node must not die for it; its samples pass unfiltered, warned and counted
            self.report.warn(f"cannot design the low-pass at the stream's {fs_hz:.6g} Hz "
                             f"({e.message}): its samples pass unfiltered (counted as "
                             f"unfiltered_samples) until the rate changes")
            self.design = None
            self.report.info["design"] = f"none at {fs_hz:.6g} Hz: {e.message}"
            return _Unfiltered(self.report)
        filters = [StreamingFir(d, n_channels=6, initial="steady")]
        if p.notch_hz:
            filters.append(StreamingNotch(design_notch(fs_hz, p.notch_hz, p.notch_q), fs_hz,
                                          n_channels=6, initial="steady"))
        self.design = d
        self.report.info["design"] = d.describe()
        self.report.info["delay_ms"] = f"{d.delay_s * 1e3:.2f}"
        chain = _Chain(filters)
        shift = int(np.ceil(chain.output_shift_ns * fs_hz / 1e9 - 1e-9))
        self.report.info["start"] = (f"the first {shift} outputs of each segment (timed before "
                                     f"its first input) are dropped, not clamped")
        return chain

    def finish(self):
        out = super().finish()
        if self.design is not None:
            d, p = self.design, self.params
            self.report.info["summary"] = (
                f"{d.numtaps} taps ({p.method}, {p.phase} phase), delay {d.delay_s * 1e3:.1f} ms "
                f"compensated, {self.report.counters.get('dropped_before_start', 0)} samples "
                f"before the start dropped")
        return out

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

Dynamic notches (``notch_mode: dynamic``): before the low-pass, notches
(:class:`~imuflow.dsp.lowpass.DynamicNotch`) whose centres follow the vibration: the rotor
speed of the ``rotor`` input and its harmonics once it has sent samples, else the strongest
lines of the spectrum's ``peaks`` reports, extrapolated along their drift (:class:`NotchTargets`),
within ``notch_min_hz``-``notch_max_hz`` and at most ``notch_slew_hz_s``, retuned every
``notch_block_s``. What they follow arrives on its own inputs and applies to the IMU samples
processed after it (a rotor speed is interpolated at each sample's time). Their group delay at
DC, a fraction of a sample that changes with the centres, is compensated with the FIR's.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from imuflow.dsp.lowpass import (DynamicNotch, FirDesign, StreamingFir, StreamingNotch,
                                 design_lowpass, design_notch, herrmann_numtaps)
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
    # the dynamic notch's (defaults as the manifest's, for a stage that builds these params
    # for its own low-pass: the decimator)
    notch_mode: str = "fixed"
    notch_count: int = 1
    notch_harmonics: int = 1
    notch_min_hz: float = 20.0
    notch_max_hz: float = 0.0
    notch_slew_hz_s: float = 100.0
    notch_block_s: float = 0.005
    max_gyro_rad_s: float = 1000.0
    max_accel_m_s2: float = 10000.0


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
    """Filters in series, as one filter for TimedStream (their delays add; a dynamic notch's
    changes as it retunes)."""

    def __init__(self, filters):
        self.filters = filters

    @property
    def output_shift_ns(self):
        return sum(f.output_shift_ns for f in self.filters)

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

    INPUTS = ("imu", "peaks", "rotor")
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
        self.tracker = NotchTargets(params, self.report) if params.notch_mode == "dynamic" else None
        self.dynamic: DynamicNotch | None = None
        self._batch_targets = None
        if self.tracker is not None:
            self._dynamic_notch(params.fs_hz)      # its limits checked at fs_hz

    @classmethod
    def from_params(cls, params=None, report=None) -> "Prefilter":
        return cls(stage_params(PrefilterParams, "prefilter", params), report)

    def process(self, batch, input: str = "imu"):
        """An IMU batch (returns the filtered samples), or what the dynamic notches follow:
        ``peaks`` (:class:`~imuflow.dsp.spectrum.VibrationLines`) or ``rotor``
        (:class:`~imuflow.imu.RotorSpeed`), which return None."""
        if input != "imu":
            if input not in self.INPUTS:
                raise ValueError(f"unknown input {input!r}; inputs: {', '.join(self.INPUTS)}")
            if self.tracker is None:
                self.report.count(f"{input}_ignored")   # notch_mode fixed: nothing follows them
            else:
                self.tracker.take(batch, input)
            return None
        if self.tracker is not None:
            self._batch_targets = self.tracker.at(batch.t_ns)
            if self.dynamic is not None and self.stream is not None and \
                    self._stream_rate(batch) == self.rate:
                self.dynamic.queue_targets(self._batch_targets)
                self._batch_targets = None
        out = super().process(self._screen(batch))
        if self.dynamic is not None:
            self.report.info["notch_hz"] = ", ".join(
                "off" if not np.isfinite(f) else f"{f:.2f}" for f in self.dynamic.centre_hz)
        return out

    def _dynamic_notch(self, fs_hz) -> DynamicNotch:
        p = self.params
        f_max = p.notch_max_hz or 0.45 * fs_hz
        if not 0 < p.notch_min_hz < f_max < fs_hz / 2:
            field = "notch_min_hz" if p.notch_min_hz >= f_max else "notch_max_hz"
            raise ParamError(field, f"need 0 < notch_min_hz ({p.notch_min_hz:g}) < notch_max_hz "
                                    f"({f_max:g}) < Nyquist ({fs_hz / 2:g} Hz at {fs_hz:g} Hz)")
        h = np.tile(np.arange(1, p.notch_harmonics + 1), p.notch_count)
        block = max(1, int(round(p.notch_block_s * fs_hz)))
        # the k-th harmonic moves k times as fast as its fundamental
        return DynamicNotch(fs_hz, h.size, q=p.notch_q, f_min_hz=p.notch_min_hz, f_max_hz=f_max,
                            slew_hz_s=p.notch_slew_hz_s * h, block=block, n_channels=6)

    @classmethod
    def describe(cls, params=None) -> list[str]:
        """What ``imuflow check`` prints: the design at ``fs_hz``."""
        stage = cls.from_params(params)
        p = stage.params
        lines = [f"design at {p.fs_hz:g} Hz: {design(p, p.fs_hz).describe()}"]
        if stage.tracker is not None:
            lines.append(f"dynamic notch: {p.notch_count} line(s) x {p.notch_harmonics} "
                         f"harmonic(s), Q {p.notch_q:g}, {p.notch_min_hz:g}-"
                         f"{p.notch_max_hz or 0.45 * p.fs_hz:g} Hz, slew {p.notch_slew_hz_s:g} Hz/s, "
                         f"retuned every {p.notch_block_s * 1e3:g} ms; follows rotor once it sends, "
                         "else peaks")
        return lines

    @classmethod
    def validate(cls, params=None) -> None:
        """The params, and the design at ``fs_hz`` (a stream at another rate redesigns)."""
        p = cls.from_params(params).params
        design(p, p.fs_hz)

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
            self.dynamic = None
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
        if self.tracker is not None:
            # first, so that it sees the input at its own times (the rotor speed's)
            self.dynamic = self._dynamic_notch(fs_hz)
            if self._batch_targets is not None:
                self.dynamic.queue_targets(self._batch_targets)
                self._batch_targets = None
            filters.insert(0, self.dynamic)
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


class NotchTargets:
    """What the dynamic notches follow: the rotor speed and its harmonics once the ``rotor``
    input has sent samples, else the strongest vibration lines of the latest
    ``peaks`` report (gyro axes first, accel when the gyro shows none), within the notch
    frequency limits, each with its harmonics. Targets are given per IMU sample: the rotor
    speed interpolated at the sample time (held past its last sample); a line extrapolated
    from the middle of the PSD's span (where its estimate stands) along its drift since the
    previous report (a line that moved by more than ``MATCH_BINS`` bins is a new one: no
    drift), since the PSD is half a span late; NaN (the notch holds) before the first.
    """

    MATCH_BINS = 4
    ROTOR_KEEP = 1_000_000
    """Rotor samples kept at most (the ones before the IMU's time are dropped as it passes)."""

    def __init__(self, p: PrefilterParams, report):
        self.p = p
        self.report = report
        self.harmonics = np.arange(1, p.notch_harmonics + 1, dtype=float)
        self.lines = np.full(p.notch_count, np.nan)     # fundamentals from the peaks, Hz
        self.drift = np.zeros(p.notch_count)            # their drift, Hz/s
        self.lines_t = 0                                # sensor time they stand at, ns
        self.rotor_t = np.empty(0, np.int64)
        self.rotor_f = np.empty(0)

    def take(self, value, input: str) -> None:
        if input == "rotor":
            self.report.count("rotor_samples", len(value))
            if len(value) and self.rotor_t.size and value.t_ns[0] <= self.rotor_t[-1]:
                # time went back: the old samples describe another run
                self.rotor_t, self.rotor_f = self.rotor_t[:0], self.rotor_f[:0]
            self.rotor_t = np.concatenate([self.rotor_t, value.t_ns])[-self.ROTOR_KEEP:]
            self.rotor_f = np.concatenate([self.rotor_f, value.f_hz])[-self.ROTOR_KEEP:]
            return
        self.report.count("peaks_reports")
        if self.rotor_t.size:
            return                           # the rotor speed is the better reference
        new = self._strongest(value)
        if new is None:
            return                           # no line in the limits: the notches hold
        t_mid = int(value.t_ns - value.span_s * 5e8)
        dt = (t_mid - self.lines_t) / 1e9
        tol = self.MATCH_BINS * max(value.resolution_hz, 0.25)
        drift = np.zeros_like(new)
        for i, f in enumerate(new):
            if not np.isfinite(f) or dt <= 0:
                continue
            near = np.abs(self.lines - f)
            j = int(np.nanargmin(near)) if np.isfinite(near).any() else -1
            if j >= 0 and near[j] < tol:
                drift[i] = (f - self.lines[j]) / dt
        self.lines, self.drift, self.lines_t = new, drift, t_mid

    def _strongest(self, v):
        p = self.p
        f_max = p.notch_max_hz or np.inf
        inside = (v.f_hz >= p.notch_min_hz) & (v.f_hz <= f_max)
        pick = inside & (v.axis < 3)
        if not pick.any():
            pick = inside & (v.axis >= 3)
        f, a = v.f_hz[pick], v.amplitude[pick]
        out = []
        sep = max(2.0 * v.resolution_hz, 1.0)   # the same line seen on several axes is one
        for i in np.argsort(a)[::-1]:
            if all(abs(f[i] - g) > sep for g in out):
                out.append(f[i])
            if len(out) == p.notch_count:
                break
        return np.array(out + [np.nan] * (p.notch_count - len(out))) if out else None

    def at(self, t_ns) -> np.ndarray:
        """Targets (n, notch_count * notch_harmonics) for IMU samples at ``t_ns``, Hz."""
        t = np.asarray(t_ns)
        if self.rotor_t.size:
            f = np.interp(t, self.rotor_t, self.rotor_f)[:, None]
            f[t < self.rotor_t[0]] = np.nan
            if t.size:       # what the IMU has passed is not needed again (one kept to interpolate)
                k = max(int(np.searchsorted(self.rotor_t, t[-1])) - 1, 0)
                self.rotor_t, self.rotor_f = self.rotor_t[k:], self.rotor_f[k:]
        else:
            f = self.lines + np.outer((t - self.lines_t) / 1e9, self.drift)
        return (f[:, :, None] * self.harmonics).reshape(t.size, -1)

"""Vibration seen by an IMU triad: sinusoidal lines with harmonics, rotor vibration whose
fundamental follows a motor speed that changes during the flight, and band-limited random
vibration, applied to the physical input before sampling.

Vibration is applied to the continuous physical input before sampling, so that it aliases
at the sensor rate as in a real sensor with no anti-alias filter in front of its ADC:
sinusoidal lines (:class:`VibrationLine`, with harmonics) are evaluated exactly at the sample
instants t_k; band-limited random vibration (:class:`RandomVibration`) with a one-sided PSD
(breakpoints, log-log interpolation, as in MIL-STD-810 random-vibration profiles) is generated
at an internal rate M * rate_hz (M = ceil(2.5 f_max / rate_hz)) by an FIR filter
(:func:`random_vibration_fir`: window design, variance normalised to the integral of the PSD)
on white noise, and every M-th internal sample is picked, without an anti-alias filter. The
streaming realization is :class:`imuflow.sim.imu_errors.ImuErrorModel`'s; random vibration is
indexed by sample number on that uniform grid (jitter in t_ns moves the lines but not the
random part). Rotor vibration (:class:`RotorVibration`) is a line with harmonics whose
frequency is the rotation frequency of :class:`MotorSpeed` (a piecewise-linear profile in
time): its phase is the exact integral ``2 pi k int_0^t f(s) ds`` evaluated at the sample
instants (harmonic k), so a line swept past the sensor's Nyquist frequency folds back as in a
real sensor. The amplitude is constant (a real rotor's imbalance force grows with the square of
its speed; scale ``amplitude`` for the speed of interest).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import firwin2

from imuflow.sim.checks import axis3

__all__ = ["VibrationLine", "MotorSpeed", "RotorVibration", "RandomVibration", "Vibration",
           "random_vibration_fir"]


@dataclass(frozen=True, eq=False)
class VibrationLine:
    """A sinusoidal vibration line with harmonics, applied before sampling.

    Parameters
    ----------
    freq_hz : float
        Fundamental frequency, Hz (may exceed the sensor's Nyquist frequency: it aliases).
    amplitude : array_like, shape (3,) or scalar
        Peak amplitude of the fundamental per axis, rad/s (gyro) or m/s^2 (accel).
    phase_rad : float
        Phase of the fundamental at t = 0 (the first sample), rad.
    harmonics : sequence of float
        Amplitudes of the 2nd, 3rd, ... harmonics relative to the fundamental. Harmonic k has
        the phase k * phase_rad (phase-locked, as from a rotor).
    """

    freq_hz: float
    amplitude: np.ndarray
    phase_rad: float = 0.0
    harmonics: tuple = ()

    def __post_init__(self):
        if not (np.isfinite(self.freq_hz) and self.freq_hz > 0):
            raise ValueError(f"vibration line freq_hz must be > 0, got {self.freq_hz!r}")
        object.__setattr__(self, "freq_hz", float(self.freq_hz))
        object.__setattr__(self, "amplitude", axis3(self.amplitude, "vibration line amplitude", nonneg=False))
        object.__setattr__(self, "phase_rad", float(self.phase_rad))
        h = tuple(float(x) for x in self.harmonics)
        if any(not np.isfinite(x) for x in h):
            raise ValueError(f"vibration line harmonics must be finite numbers, got {self.harmonics!r}")
        object.__setattr__(self, "harmonics", h)


@dataclass(frozen=True, eq=False)
class MotorSpeed:
    """Rotation frequency of the rotors during the flight: linear between breakpoints, held
    before the first and after the last.

    Parameters
    ----------
    points : sequence of (t_s, f_hz) pairs
        Time from the first sample, s (strictly increasing, >= 0), and rotation frequency,
        Hz (> 0).
    """

    points: tuple

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
            raise ValueError(f"motor speed must be a list of [t_s, f_hz] pairs, got {self.points!r}")
        t, f = pts[:, 0], pts[:, 1]
        if np.any(~np.isfinite(pts)) or np.any(t < 0) or np.any(np.diff(t) <= 0) or np.any(f <= 0):
            raise ValueError("motor speed needs times >= 0 s, strictly increasing, and "
                             f"frequencies > 0 Hz; got {self.points!r}")
        object.__setattr__(self, "points", tuple((float(a), float(b)) for a, b in pts))

    def freq_at(self, t_s) -> np.ndarray:
        """Rotation frequency at ``t_s`` (s from the first sample), Hz."""
        t, f = np.array(self.points).T
        return np.interp(np.asarray(t_s, dtype=float), t, f)

    def cycles_at(self, t_s) -> np.ndarray:
        """Revolutions since the first sample, ``int_0^t f(s) ds`` (exact: trapezoids between
        breakpoints, a linear piece within), at ``t_s`` >= 0 s."""
        t = np.asarray(t_s, dtype=float)
        tb, fb = np.array(self.points).T
        # breakpoints from 0 on, the speed held before the first
        tb = np.concatenate([[0.0], tb]) if tb[0] > 0 else tb
        fb = np.concatenate([[fb[0]], fb]) if tb.size > fb.size else fb
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (fb[1:] + fb[:-1]) * np.diff(tb))])
        k = np.clip(np.searchsorted(tb, t, side="right") - 1, 0, tb.size - 1)
        dt = t - tb[k]
        slope = np.append(np.diff(fb) / np.diff(tb), 0.0)[k]
        slope = np.where(k == tb.size - 1, 0.0, slope)      # held after the last
        return cum[k] + fb[k] * dt + 0.5 * slope * dt * dt


@dataclass(frozen=True, eq=False)
class RotorVibration:
    """Vibration at the rotor's rotation frequency and its harmonics, applied before sampling.

    Parameters
    ----------
    speed : MotorSpeed
    amplitude : array_like, shape (3,) or scalar
        Peak amplitude of the fundamental per axis, rad/s (gyro) or m/s^2 (accel).
    harmonics : sequence of float
        Amplitudes of the 2nd, 3rd, ... harmonics relative to the fundamental (phase-locked).
    phase_rad : float
        Phase of the fundamental at the first sample, rad (harmonic k: k times it).
    """

    speed: MotorSpeed
    amplitude: np.ndarray
    harmonics: tuple = ()
    phase_rad: float = 0.0

    def __post_init__(self):
        if not isinstance(self.speed, MotorSpeed):
            raise ValueError("RotorVibration.speed must be a MotorSpeed")
        object.__setattr__(self, "amplitude", axis3(self.amplitude, "rotor vibration amplitude", nonneg=False))
        h = tuple(float(x) for x in self.harmonics)
        if any(not np.isfinite(x) for x in h):
            raise ValueError(f"rotor vibration harmonics must be finite numbers, got {self.harmonics!r}")
        object.__setattr__(self, "harmonics", h)
        object.__setattr__(self, "phase_rad", float(self.phase_rad))

    def at(self, t_s) -> np.ndarray:
        """The vibration at ``t_s`` (s from the first sample), (n, 3)."""
        cyc = self.speed.cycles_at(t_s)
        out = np.zeros((np.size(t_s), 3))
        for k, rel in enumerate((1.0,) + self.harmonics, start=1):
            # the fractional revolution first: sin of a large phase loses digits
            s = np.sin(2.0 * math.pi * np.mod(k * cyc, 1.0) + k * self.phase_rad)
            out += s[:, None] * (rel * self.amplitude)
        return out


@dataclass(frozen=True, eq=False)
class RandomVibration:
    """Band-limited random vibration with a one-sided PSD, applied before sampling.

    Parameters
    ----------
    psd : sequence of (freq_hz, psd) pairs
        Breakpoints of the one-sided PSD, (rad/s)^2/Hz (gyro) or (m/s^2)^2/Hz (accel), at
        strictly increasing frequencies > 0, Hz; log-log interpolation between breakpoints,
        zero outside the first and last. Two points with equal PSD give a flat band.
    axes : array_like, shape (3,) or scalar
        Relative amplitude per axis (the PSD is scaled by axes**2). Axes are independent.
    """

    psd: tuple
    axes: np.ndarray = 1.0

    def __post_init__(self):
        pts = np.asarray(self.psd, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise ValueError("random vibration psd must be a list of at least two [freq_hz, psd] pairs, "
                             f"got {self.psd!r}")
        f, p = pts[:, 0], pts[:, 1]
        if np.any(~np.isfinite(pts)) or np.any(f <= 0) or np.any(np.diff(f) <= 0) or np.any(p <= 0):
            raise ValueError("random vibration psd needs strictly increasing frequencies > 0 and PSD values > 0, "
                             f"got {self.psd!r}")
        object.__setattr__(self, "psd", tuple((float(a), float(b)) for a, b in pts))
        object.__setattr__(self, "axes", axis3(self.axes, "random vibration axes"))

    @property
    def f_max_hz(self) -> float:
        """Highest frequency of the PSD, Hz."""
        return self.psd[-1][0]

    def psd_at(self, freq_hz):
        """One-sided PSD at ``freq_hz`` (Hz), SI^2/Hz, for one axis with scale 1."""
        f = np.asarray(freq_hz, dtype=float)
        fb = np.log([a for a, _ in self.psd])
        pb = np.log([b for _, b in self.psd])
        out = np.zeros_like(f)
        inside = (f >= self.psd[0][0]) & (f <= self.psd[-1][0])
        out[inside] = np.exp(np.interp(np.log(f[inside]), fb, pb))
        return out

    def variance(self) -> float:
        """Integral of the PSD (the variance per axis with scale 1), SI^2."""
        total = 0.0
        for (f1, p1), (f2, p2) in zip(self.psd[:-1], self.psd[1:]):
            s = math.log(p2 / p1) / math.log(f2 / f1)
            if abs(s + 1.0) < 1e-12:
                total += p1 * f1 * math.log(f2 / f1)
            else:
                total += p1 * f1 / (s + 1.0) * ((f2 / f1) ** (s + 1.0) - 1.0)
        return total


@dataclass(frozen=True, eq=False)
class Vibration:
    """Vibration seen by one triad: sinusoidal lines and band-limited random vibration."""

    lines: tuple = ()
    random: RandomVibration | None = None
    rotor: RotorVibration | None = None

    def __post_init__(self):
        lines = tuple(self.lines)
        if any(not isinstance(x, VibrationLine) for x in lines):
            raise ValueError("Vibration.lines must hold VibrationLine objects")
        object.__setattr__(self, "lines", lines)
        if self.random is not None and not isinstance(self.random, RandomVibration):
            raise ValueError("Vibration.random must be a RandomVibration or None")
        if self.rotor is not None and not isinstance(self.rotor, RotorVibration):
            raise ValueError("Vibration.rotor must be a RotorVibration or None")

    @property
    def active(self) -> bool:
        return bool(self.lines) or self.random is not None or self.rotor is not None


@functools.lru_cache(maxsize=32)
def random_vibration_fir(psd: tuple, rate_hz: float):
    """Oversampling factor and FIR that shape unit-variance white noise to a random-vibration PSD.

    Parameters
    ----------
    psd : tuple of (freq_hz, psd) pairs
        :attr:`RandomVibration.psd` (a tuple, so that designs are cached).
    rate_hz : float
        Sensor sample rate, Hz.

    Returns
    -------
    m : int
        Oversampling factor M = ceil(2.5 f_max / rate_hz): the noise is shaped at M rate_hz.
    h : ndarray (numtaps,)
        Taps (:func:`scipy.signal.firwin2`, odd length 129 to 4097), scaled so that the output
        variance is the integral of the PSD.
    """
    rv = RandomVibration(psd)
    f_max = rv.f_max_hz
    m = max(1, int(math.ceil(2.5 * f_max / rate_hz)))
    fs_int = m * rate_hz
    fb = np.array([f for f, _ in psd])
    feature = min(fb[0], float(np.min(np.diff(fb))) if len(fb) > 1 else fb[0])
    numtaps = int(min(4097, max(129, 4.0 * fs_int / feature)))
    numtaps += 1 - numtaps % 2
    grid = np.linspace(0.0, fs_int / 2.0, 8193)
    gain = np.sqrt(rv.psd_at(grid) * fs_int / 2.0)
    h = firwin2(numtaps, grid, gain, fs=fs_int)
    h *= math.sqrt(rv.variance() / float(np.sum(h * h)))
    return m, h

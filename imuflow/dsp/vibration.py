"""Vibration levels and clipping counts as the autopilots compute them.

ArduPilot (``libraries/AP_InertialSensor/AP_InertialSensor.cpp``,
``calc_vibration_and_clipping``, called for every raw accelerometer sample at the sensor
rate; the ``VIBE`` log message and the MAVLink ``VIBRATION`` message): per axis,

1. a "floor": the accelerometer low-passed by a first-order filter at 5 Hz
   (``AP_INERTIAL_SENSOR_ACCEL_VIBE_FLOOR_FILT_HZ``);
2. the squared difference between the sample and that floor, low-passed at 2 Hz
   (``AP_INERTIAL_SENSOR_ACCEL_VIBE_FILT_HZ``);
3. the level is the square root of that (``get_vibration_levels``), m/s^2: a running RMS of
   what lies above about 5 Hz.

Both filters are ArduPilot's ``LowPassFilter`` (``DigitalLPF``): ``y += (x - y) * alpha``
with ``alpha = dt / (dt + 1 / (2 pi fc))`` from each sample's own interval ``dt``
(``calc_lowpass_alpha_dt``, 0 at ``dt = 0``); the floor starts at the first sample
(``DigitalLPF`` initialises to it), the mean square at 0. A sample counts as clipped when
any axis exceeds the clip limit in magnitude (the backend's ``get_clip_limit()``:
``(16 - 0.5) g`` = 152.0 m/s^2 by default, :data:`CLIP_LIMIT_M_S2`; the sensor's own clip flag
where the source has one), and ``clipping`` is the running count.

Sampled slower than the vibration (a telemetry link's few Hz), the same recursion sees the
vibration aliased into white noise and its 5 Hz "high-pass" passes only part of it: for a
white input of standard deviation sigma sampled at interval dt the level settles at
``sigma * g(dt)`` with ``g = beta * sqrt(2 / (1 + beta))``, ``beta = 1 - alpha(dt, 5 Hz)``
(the root of the sum of the squared impulse response of ``1 - alpha / (1 - beta z^-1)``).
:func:`white_gain` gives g; dividing a telemetry-rate level by ``g(dt)`` and multiplying by
``g`` at the sensor rate is the rate correction :func:`vibration_levels` applies when asked
(``sensor_rate_hz``). It is exact only for white (fully aliased) vibration; slow motion in
the samples is amplified by it, not removed.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from imuflow import units

__all__ = ["VibrationLevels", "vibration_levels", "white_gain", "lowpass_alpha",
           "FLOOR_HZ", "LEVEL_HZ", "CLIP_LIMIT_M_S2"]

FLOOR_HZ = 5.0
"""ArduPilot's ``AP_INERTIAL_SENSOR_ACCEL_VIBE_FLOOR_FILT_HZ``: the floor's cutoff, Hz."""
LEVEL_HZ = 2.0
"""ArduPilot's ``AP_INERTIAL_SENSOR_ACCEL_VIBE_FILT_HZ``: the mean square's cutoff, Hz."""
CLIP_LIMIT_M_S2 = (16.0 - 0.5) * units.G
"""ArduPilot's default clip limit (``AP_InertialSensor_Backend::_clip_limit``), m/s^2."""


def lowpass_alpha(dt_s, cutoff_hz: float):
    """ArduPilot's ``calc_lowpass_alpha_dt``: ``dt / (dt + 1 / (2 pi fc))`` (0 at dt <= 0)."""
    dt = np.maximum(np.asarray(dt_s, dtype=float), 0.0)
    return dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))


def white_gain(dt_s: float, floor_hz: float = FLOOR_HZ) -> float:
    """Steady level of the metric for unit white input sampled every ``dt_s`` (module docstring)."""
    beta = 1.0 - float(lowpass_alpha(dt_s, floor_hz))
    return beta * math.sqrt(2.0 / (1.0 + beta))


@numba.njit(cache=True, nogil=True)
def _kernel(x, a_floor, a_level, floor, msq, started, out):
    n, na = x.shape
    for i in range(n):
        af, al = a_floor[i], a_level[i]
        for k in range(na):
            v = x[i, k]
            if not started[0]:
                floor[k] = v            # DigitalLPF: the first sample initialises the output
            else:
                floor[k] += (v - floor[k]) * af
            d = v - floor[k]
            msq[k] += (d * d - msq[k]) * al
            out[i, k] = math.sqrt(msq[k]) if msq[k] > 0.0 else 0.0
        started[0] = True


def _clip_mask(x: np.ndarray, clipped, clip_limit: float) -> np.ndarray:
    """Samples clipped: the sensor's flag, or any axis beyond the limit (0: flags only)."""
    clip = np.zeros(len(x), bool) if clipped is None else np.asarray(clipped, bool).copy()
    if clip_limit > 0:
        clip |= np.any(np.abs(x) > clip_limit, axis=1)
    return clip


class VibrationLevels:
    """ArduPilot's vibration levels and clipping count over a stream of accelerometer samples.

    Parameters
    ----------
    clip_limit_m_s2 : float
        A sample with any axis beyond this magnitude counts as clipped, m/s^2 (0: only the
        ``clipped`` flags given to :meth:`process`).
    floor_hz, level_hz : float
        The two cutoffs (ArduPilot's 5 and 2 Hz).

    Attributes
    ----------
    level : ndarray (3,)
        Latest level per axis, m/s^2.
    clipping : int
        Clipped samples so far.
    samples : int
        Samples taken (non-finite ones are not).
    """

    def __init__(self, clip_limit_m_s2: float = CLIP_LIMIT_M_S2, floor_hz: float = FLOOR_HZ,
                 level_hz: float = LEVEL_HZ):
        if not (floor_hz > 0 and level_hz > 0):
            raise ValueError(f"cutoffs must be > 0 Hz, got floor {floor_hz!r}, level {level_hz!r}")
        if not clip_limit_m_s2 >= 0:
            raise ValueError(f"clip_limit_m_s2 must be >= 0 (0: flags only), got {clip_limit_m_s2!r}")
        self.clip_limit_m_s2 = float(clip_limit_m_s2)
        self.floor_hz, self.level_hz = float(floor_hz), float(level_hz)
        self.clipping = 0
        self.samples = 0
        self.reset()

    def reset(self) -> None:
        """Forget the filters (the next sample starts them again); the counts are kept."""
        self._floor = np.zeros(3)
        self._msq = np.zeros(3)
        self._started = np.zeros(1, dtype=np.bool_)
        self._t_last: int | None = None
        self.level = np.zeros(3)

    def process(self, t_ns, accel, clipped=None) -> np.ndarray:
        """Levels (n, 3), m/s^2, after each of the samples ``accel`` (n, 3) at ``t_ns`` (n,);
        ``clipped`` (n,) bool: the sensor's own clip flags (added to the limit test).

        Each sample's ``dt`` is the time since the previous one (the first sample of the
        stream only starts the floor). A non-finite sample is skipped (not filtered, not
        counted): the result has a row per finite sample.
        """
        t = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        x = np.ascontiguousarray(accel, dtype=np.float64).reshape(t.size, 3)
        good = np.all(np.isfinite(x), axis=1)
        if not good.all():
            t, x = t[good], x[good]
            clipped = None if clipped is None else np.asarray(clipped)[good]
        n = t.size
        out = np.empty((n, 3))
        if not n:
            return out
        prev = t[0] if self._t_last is None else self._t_last
        dt = np.diff(t, prepend=prev) * 1e-9
        _kernel(x, lowpass_alpha(dt, self.floor_hz), lowpass_alpha(dt, self.level_hz),
                self._floor, self._msq, self._started, out)
        self._t_last = int(t[-1])
        self.clipping += int(np.count_nonzero(_clip_mask(x, clipped, self.clip_limit_m_s2)))
        self.samples += n
        self.level = out[-1].copy()
        return out


def vibration_levels(t_ns, accel, clipped=None, clip_limit_m_s2: float = CLIP_LIMIT_M_S2,
                     sensor_rate_hz: float | None = None):
    """Levels (n, 3), m/s^2, and the running clip count (n,) of a whole record (its finite
    samples).

    ``sensor_rate_hz``: the record was sampled below the rate the autopilot computes the
    metric at (a telemetry IMU): scale each level by ``white_gain(1 / sensor_rate_hz) /
    white_gain(dt)``, ``dt`` the record's median interval (module docstring for when that
    holds).
    """
    t = np.asarray(t_ns, dtype=np.int64).reshape(-1)
    x = np.asarray(accel, dtype=float).reshape(t.size, 3)
    levels = VibrationLevels(clip_limit_m_s2).process(t, x, clipped)
    good = np.all(np.isfinite(x), axis=1)
    clip = _clip_mask(x, clipped, clip_limit_m_s2)[good]
    if sensor_rate_hz and good.sum() > 1:
        dt = float(np.median(np.diff(t[good]))) * 1e-9
        if dt > 0:
            levels = levels * (white_gain(1.0 / sensor_rate_hz) / white_gain(dt))
    return levels, np.cumsum(clip)

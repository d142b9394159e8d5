"""The process noise of an IMU stream of snapshots: the motion between samples the filter
cannot see.

A telemetry link (MAVLink RAW_IMU at 4-50 Hz) carries instantaneous samples of the rate and
specific force, not their means over the interval, while the mechanization holds each sample
over the interval before it (:mod:`imuflow.ins.strapdown`). The error of one interval's
increment is ``e = integral over dt of (x(s) - x(t_k)) ds``. Taking the signal between
samples as a random walk whose increments over one interval have the variance ``s^2`` of the
sample-to-sample differences, ``Var(e) = s^2 dt^2 / 3`` (the integral of a Wiener process
pinned at one end: ``q dt^3 / 3`` with ``q = s^2 / dt``; Brown and Hwang 2012, section 2.8,
the integrated Wiener process). As white noise over the interval that is a density

    N^2 = Var(e) / dt = s^2 dt / 3,

added in quadrature to the sensor's own angle and velocity random walk. ``s`` is estimated
per axis as the RMS of the differences over a sliding window of sensor time (intervals longer
than 1.5 times the median, gaps, are left out); it includes the sensor's white noise, a small
and conservative excess.

Provides :class:`SnapshotNoise`.
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["SnapshotNoise"]


class SnapshotNoise:
    """Sliding estimate of the extra white noise of a snapshot IMU stream (module docstring).

    Estimates are made at each multiple of ``every_s`` of sensor time, from the samples of
    the window that ends there: they depend on the samples' times only, not on how the
    stream was cut into batches (a file read in large blocks, a live link sample by sample).

    Parameters
    ----------
    window_s : sensor time over which the differences are averaged, s
    min_samples : differences needed before an estimate is given
    every_s : spacing of the estimates in sensor time, s

    Attributes
    ----------
    rate_hz : median sample rate of the last estimate's window, Hz (0 before an estimate)
    gyro, accel : ndarray (3,)
        The last estimate's extra density, rad/sqrt(s) and m/s/sqrt(s), per axis.
    """

    def __init__(self, window_s: float = 20.0, min_samples: int = 8, every_s: float = 1.0):
        self.window_ns = int(window_s * 1e9)
        self.min_samples = int(min_samples)
        self.every_ns = int(every_s * 1e9)
        self._chunks: deque = deque()    # (t (n,), gyro (n, 3), accel (n, 3))
        self._last_ns: int | None = None
        self.rate_hz = 0.0
        self.gyro = np.zeros(3)
        self.accel = np.zeros(3)

    def update(self, t_ns, gyro, accel) -> list:
        """Take a batch of samples (rates, m/s^2); the estimates it completes, as
        ``(t_ns, rate_hz, gyro (3,), accel (3,))`` each valid for the samples after
        ``t_ns``."""
        t = np.asarray(t_ns, dtype=np.int64)
        if not len(t):
            return []
        first = self._last_ns if self._last_ns is not None else int(t[0])
        self._last_ns = int(t[-1])
        self._chunks.append((t, np.asarray(gyro, float), np.asarray(accel, float)))
        marks = np.arange((first // self.every_ns + 1) * self.every_ns, int(t[-1]) + 1,
                          self.every_ns, dtype=np.int64)
        if not marks.size:
            return []
        tt = np.concatenate([c[0] for c in self._chunks])
        g = np.concatenate([c[1] for c in self._chunks])
        a = np.concatenate([c[2] for c in self._chunks])
        out = []
        for mark in marks:
            lo = int(np.searchsorted(tt, mark - self.window_ns, side="right"))
            hi = int(np.searchsorted(tt, mark, side="right"))
            est = self._estimate(tt[lo:hi], g[lo:hi], a[lo:hi])
            if est is not None:
                self.rate_hz, self.gyro, self.accel = est
                out.append((int(mark), *est))
        while len(self._chunks) > 1 and self._chunks[1][0][-1] < t[-1] - self.window_ns:
            self._chunks.popleft()
        return out

    def _estimate(self, t, g, a):
        dt = np.diff(t) * 1e-9
        if len(dt) < self.min_samples:
            return None
        med = float(np.median(dt))
        ok = (dt > 0) & (dt <= 1.5 * med) & np.isfinite(g).all(axis=1)[1:] \
            & np.isfinite(a).all(axis=1)[1:] & np.isfinite(g).all(axis=1)[:-1] \
            & np.isfinite(a).all(axis=1)[:-1]
        if np.count_nonzero(ok) < self.min_samples:
            return None
        dg = np.diff(g, axis=0)[ok]
        da = np.diff(a, axis=0)[ok]
        return (1.0 / med, np.sqrt(np.mean(dg ** 2, axis=0) * med / 3.0),
                np.sqrt(np.mean(da ** 2, axis=0) * med / 3.0))

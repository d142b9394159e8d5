"""Spectral analysis of IMU signals: PSD, spectrogram, scalogram, motion band and vibration lines.

Ma, Zheng & Wu 2007 (sections 2 and 4.1) split the IMU errors by their spectrum and compare
the Fourier transform, the short-time Fourier transform (Gabor 1946) and the continuous
wavelet transform. This module provides, as pure functions on time-first arrays
``(n,)`` or ``(n, k)`` (one column per axis) sampled at ``fs_hz``:

- :func:`welch_psd`: one-sided power spectral density by Welch's method (Welch 1967),
  in (unit of x)^2 / Hz;
- :func:`spectrogram`: STFT power (or magnitude) per segment, Hamming window by default;
- :func:`cwt_scalogram`: continuous wavelet transform over scales, with PyWavelets'
  continuous wavelets, or with a discrete wavelet such as db5 through its integrated wavelet
  function (the scheme of :func:`pywt.cwt` and of MATLAB's ``cwt(s, scales, 'db5')``, which
  the paper used);
- :func:`motion_band_edge`: the upper edge of the motion band, as the frequency below which a
  given fraction of the power above the noise floor lies (method in its docstring);
- :func:`vibration_peaks`: narrow lines (vibration) standing above a median-filtered floor,
  with frequency and sinusoid amplitude;
- :class:`StreamingSpectrum`: the same PSD estimate on a live stream (spectrogram rows as
  segments complete, Welch average over the last segments) for a thin service.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pywt
from scipy import ndimage, signal

__all__ = [
    "welch_psd",
    "spectrogram",
    "cwt_scalogram",
    "motion_band_edge",
    "vibration_peaks",
    "Peaks",
    "VibrationLines",
    "StreamingSpectrum",
]


def _as_signal(x, name="x"):
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2):
        raise ValueError(f"{name} must be an (n,) or (n, k) array (time first), got {x.shape}")
    if x.shape[0] < 2:
        raise ValueError(f"{name} needs at least 2 samples, got {x.shape[0]}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or Inf")
    return x


def _check_fs(fs_hz):
    if not (np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be a positive number of Hz, got {fs_hz!r}")
    return float(fs_hz)


def welch_psd(x, fs_hz: float, nperseg: int | None = None, window="hann",
              overlap: float = 0.5, detrend="constant"):
    """One-sided power spectral density by Welch's method, per column.

    Parameters
    ----------
    x : array_like (n,) or (n, k)
        Signal, any unit u.
    fs_hz : float
        Sample rate, Hz.
    nperseg : int, optional
        Segment length; default the largest power of two <= n / 8 (about 15 averaged
        segments with 50 % overlap), at least 16 and at most n.
    window : str or tuple
        Window (:func:`scipy.signal.get_window`).
    overlap : float
        Fraction of a segment shared with the next, in [0, 1).
    detrend : str or False
        Per-segment detrending (``"constant"`` removes the mean: DC bias does not leak).

    Returns
    -------
    f_hz : ndarray (m,)
        Frequencies 0 .. fs/2, Hz.
    psd : ndarray (m,) or (m, k)
        PSD, u^2/Hz; ``sum(psd) * df`` is the variance.
    """
    x = _as_signal(x)
    fs = _check_fs(fs_hz)
    n = x.shape[0]
    if nperseg is None:
        nperseg = min(n, max(16, 2 ** int(math.floor(math.log2(max(n / 8, 1))))))
    if int(nperseg) != nperseg or not (2 <= nperseg <= n):
        raise ValueError(f"nperseg must be an integer in [2, n={n}], got {nperseg!r}")
    if not (0 <= overlap < 1):
        raise ValueError(f"overlap must be in [0, 1), got {overlap!r}")
    nperseg = int(nperseg)
    f, p = signal.welch(x, fs=fs, window=window, nperseg=nperseg,
                        noverlap=int(overlap * nperseg), detrend=detrend, axis=0)
    return f, p


def spectrogram(x, fs_hz: float, nperseg: int = 256, noverlap: int | None = None,
                window="hamming", scaling: str = "psd"):
    """Short-time Fourier transform spectrogram, per column.

    Parameters
    ----------
    x : array_like (n,) or (n, k)
        Signal, unit u.
    fs_hz : float
        Sample rate, Hz.
    nperseg : int
        Window length, samples (the paper uses Hamming windows of 4 and 512).
    noverlap : int, optional
        Samples shared by consecutive windows; default ``nperseg // 2``.
    window : str or tuple
        Window, default Hamming.
    scaling : {"psd", "magnitude"}
        ``"psd"``: power spectral density per segment, u^2/Hz. ``"magnitude"``: |STFT| scaled
        so that a sinusoid of amplitude A centred on a bin shows about A/2, u.

    Returns
    -------
    f_hz : ndarray (m,)
        Frequencies, Hz.
    t_s : ndarray (nt,)
        Segment centres, s from the first sample.
    S : ndarray (nt, m) or (nt, m, k)
        Spectrogram, time first.
    """
    x = _as_signal(x)
    fs = _check_fs(fs_hz)
    n = x.shape[0]
    if int(nperseg) != nperseg or not (2 <= nperseg <= n):
        raise ValueError(f"nperseg must be an integer in [2, n={n}], got {nperseg!r}")
    nperseg = int(nperseg)
    noverlap = nperseg // 2 if noverlap is None else int(noverlap)
    if not (0 <= noverlap < nperseg):
        raise ValueError(f"noverlap must be in [0, nperseg), got {noverlap!r}")
    if scaling == "psd":
        mode, sc = "psd", "density"
    elif scaling == "magnitude":
        mode, sc = "magnitude", "spectrum"
    else:
        raise ValueError(f"scaling must be 'psd' or 'magnitude', got {scaling!r}")
    f, t, s = signal.spectrogram(x, fs=fs, window=window, nperseg=nperseg, noverlap=noverlap,
                                 detrend=False, scaling=sc, mode=mode, axis=0)
    # scipy puts frequency first and time last: (m, nt) or (m, k, nt)
    s = np.moveaxis(s, -1, 0)
    return f, t, s


def cwt_scalogram(x, fs_hz: float, scales, wavelet="morl", precision: int = 12):
    """Continuous wavelet transform over ``scales``, per column.

    For PyWavelets' continuous wavelets (morl, mexh, cmorB-C, gausN, ...) this is
    :func:`pywt.cwt`. For a discrete wavelet (db5, sym8, ...) the same scheme is applied to the
    wavelet function from the cascade algorithm: ``C(a, b) = -sqrt(a) d/db [x * Psi_a](b)``
    with ``Psi`` the integral of psi sampled at scale a (as :func:`pywt.cwt` and MATLAB's
    ``cwt``); for a biorthogonal wavelet the decomposition psi is used.

    Parameters
    ----------
    x : array_like (n,) or (n, k)
        Signal, unit u.
    fs_hz : float
        Sample rate, Hz.
    scales : array_like (ns,)
        Positive scales, samples.
    wavelet : str
        Wavelet name.
    precision : int
        Cascade iterations for the wavelet function (2^precision points over its support).

    Returns
    -------
    coefs : ndarray (n, ns) or (n, ns, k)
        CWT coefficients, time first (real, or complex for complex wavelets), u * sqrt(s)
        scaled as :func:`pywt.cwt`; ``abs(coefs)**2`` is the scalogram.
    f_hz : ndarray (ns,)
        Pseudo-frequency of each scale, ``pywt.scale2frequency(wavelet, a) * fs``, Hz.
    """
    x = _as_signal(x)
    fs = _check_fs(fs_hz)
    scales = np.atleast_1d(np.asarray(scales, dtype=float))
    if scales.ndim != 1 or scales.size == 0 or np.any(scales <= 0):
        raise ValueError("scales must be a non-empty 1-D array of positive numbers")
    xt = np.ascontiguousarray(x.T)  # (n,) or (k, n)
    if wavelet in pywt.wavelist(kind="continuous"):
        c, f = pywt.cwt(xt, scales, wavelet, sampling_period=1.0 / fs, axis=-1,
                        precision=precision)
    elif wavelet in pywt.wavelist(kind="discrete"):
        c = _cwt_discrete(xt, scales, pywt.Wavelet(wavelet), precision)
        f = np.array([pywt.scale2frequency(wavelet, a, precision) for a in scales]) * fs
    else:
        raise ValueError(f"unknown wavelet {wavelet!r}: accepted pywt.wavelist() names, "
                         f"continuous ({', '.join(pywt.wavelist(kind='continuous'))}) or "
                         f"discrete (db1..db38, sym2..sym20, coif1..coif17, bior*, rbio*, "
                         f"haar, dmey)")
    # c: (ns, n) or (ns, k, n) -> time first
    c = np.moveaxis(c, -1, 0)
    return c, np.asarray(f, dtype=float)


def _cwt_discrete(xt, scales, w, precision):
    res = pywt.integrate_wavelet(w, precision=precision)
    int_psi, xgrid = res[0], res[-1]
    step = xgrid[1] - xgrid[0]
    n = xt.shape[-1]
    rows = xt.reshape(-1, n)
    out = np.empty((scales.size, rows.shape[0], n))
    for i, a in enumerate(scales):
        j = (np.arange(a * (xgrid[-1] - xgrid[0]) + 1) / (a * step)).astype(int)
        j = j[j < int_psi.size]
        kern = int_psi[j][::-1]
        conv = signal.fftconvolve(rows, kern[None, :], axes=-1)
        coef = -np.sqrt(a) * np.diff(conv, axis=-1)
        d = (coef.shape[-1] - n) / 2.0
        if d < 0:
            raise ValueError(f"scale {a} is too small for wavelet {w.name}")
        out[i] = coef[:, int(math.floor(d)):coef.shape[-1] - int(math.ceil(d))]
    return out.reshape((scales.size,) + xt.shape)


def _floor_filter(psd, kernel):
    return ndimage.median_filter(psd, size=(kernel,) + (1,) * (psd.ndim - 1), mode="nearest")


def motion_band_edge(f_hz, psd, fraction: float = 0.99, noise_floor=None,
                     floor_band_hz=None, margin: float = 2.0, kernel_bins: int = 9,
                     fmin_hz: float | None = None):
    """Upper edge of the motion band, estimated from a PSD.

    Method (cumulative power above the noise floor):

    1. narrow lines are removed by a running median over ``kernel_bins`` bins (a line
       narrower than half the kernel does not move the median), giving ``S_m(f)``;
    2. the noise floor ``S_0`` is the median of ``S_m`` over ``floor_band_hz`` (default the
       upper half of the spectrum, where white sensor noise dominates), unless given;
    3. the motion power density is the excess ``max(S_m - margin * S_0, 0)`` (``margin``
       keeps the floor's own scatter out), for ``f >= fmin_hz`` (default: DC bin excluded);
    4. the edge is the lowest frequency at which the cumulative excess reaches ``fraction``
       of its total.

    Parameters
    ----------
    f_hz : ndarray (m,)
        Frequencies, Hz (e.g. from :func:`welch_psd`).
    psd : ndarray (m,) or (m, k)
        PSD, u^2/Hz.
    fraction : float
        Fraction of the motion power below the edge, in (0, 1).
    noise_floor : float or array (k,), optional
        Known floor, u^2/Hz (e.g. from the Allan white-noise coefficient).
    floor_band_hz : (float, float), optional
        Band used to estimate the floor, Hz.
    margin : float
        Factor (>= 1) over the floor below which power counts as noise.
    kernel_bins : int
        Running-median length, bins (odd).
    fmin_hz : float, optional
        Ignore frequencies below this, Hz (default: only the DC bin).

    Returns
    -------
    edge_hz : float or ndarray (k,)
        Estimated upper edge, Hz; NaN where nothing stands above the floor.
    """
    f = np.asarray(f_hz, dtype=float)
    p = np.asarray(psd, dtype=float)
    if f.ndim != 1 or p.shape[0] != f.size or p.ndim not in (1, 2) or f.size < 4:
        raise ValueError("f_hz must be (m,) with m >= 4 and psd (m,) or (m, k)")
    if not (0 < fraction < 1):
        raise ValueError(f"fraction must be in (0, 1), got {fraction!r}")
    if margin < 1:
        raise ValueError(f"margin must be >= 1, got {margin!r}")
    one = p.ndim == 1
    p2 = p[:, None] if one else p
    sm = _floor_filter(p2, int(kernel_bins) | 1)
    if noise_floor is None:
        lo, hi = floor_band_hz if floor_band_hz is not None else (f[-1] / 2, f[-1])
        sel = (f >= lo) & (f <= hi)
        if sel.sum() < 3:
            raise ValueError(f"floor_band_hz={floor_band_hz!r} holds fewer than 3 bins")
        floor = np.median(sm[sel], axis=0)
    else:
        floor = np.broadcast_to(np.asarray(noise_floor, dtype=float), (p2.shape[1],))
    fmin = f[1] if fmin_hz is None else fmin_hz
    excess = np.maximum(sm - margin * floor, 0.0)
    excess[f < fmin] = 0.0
    cum = np.cumsum(excess, axis=0)
    total = cum[-1]
    edge = np.full(p2.shape[1], np.nan)
    for c in np.nonzero(total > 0)[0]:
        i = int(np.searchsorted(cum[:, c], fraction * total[c]))
        edge[c] = f[min(i, f.size - 1)]
    return float(edge[0]) if one else edge


@dataclass
class Peaks:
    """Vibration lines of one axis, strongest first.

    Attributes
    ----------
    f_hz : ndarray (p,)
        Line frequency (parabolic interpolation of log PSD around the peak bin), Hz.
    amplitude : ndarray (p,)
        Amplitude of the equivalent sinusoid, ``sqrt(2 * sum(psd - floor) * df)`` over the
        line's bins, u.
    excess_db : ndarray (p,)
        Height of the peak over the floor, dB.
    """

    f_hz: np.ndarray
    amplitude: np.ndarray
    excess_db: np.ndarray


@dataclass
class VibrationLines:
    """The vibration lines of every axis of one PSD, a row per line: what a dynamic notch
    follows (the ``SpectrumPeaks`` message, :mod:`imuflow.msg.vibration`).

    Attributes
    ----------
    t_ns : int
        Sensor time of the estimate (the end of its last segment), ns.
    axis : ndarray (p,) int
        Channel of each line (0-5: gyro x, y, z, accel x, y, z).
    f_hz, amplitude : ndarray (p,)
        Line frequency, Hz, and amplitude of the equivalent sinusoid (rad/s or m/s^2).
    resolution_hz, span_s : float
        Bin spacing of the PSD, Hz; sensor time its segments cover, s.
    """

    t_ns: int
    axis: np.ndarray
    f_hz: np.ndarray
    amplitude: np.ndarray
    resolution_hz: float = 0.0
    span_s: float = 0.0

    def __post_init__(self):
        self.axis = np.asarray(self.axis, dtype=np.uint32).reshape(-1)
        self.f_hz = np.asarray(self.f_hz, dtype=float).reshape(-1)
        self.amplitude = np.asarray(self.amplitude, dtype=float).reshape(-1)

    def __len__(self) -> int:
        return int(self.f_hz.size)


def vibration_peaks(f_hz, psd, prominence_db: float = 10.0, kernel_bins: int | None = None,
                    halfwidth_bins: int = 3, fmin_hz: float | None = None,
                    max_peaks: int | None = None):
    """Narrow spectral lines above a median-filtered floor.

    The floor is a running median of the PSD (``kernel_bins`` long, default m/16 and at
    least 15, odd); peaks of ``10 log10(psd / floor)`` with height and prominence at least
    ``prominence_db`` are found with :func:`scipy.signal.find_peaks`.

    Parameters
    ----------
    f_hz : ndarray (m,)
        Frequencies, Hz (evenly spaced, from :func:`welch_psd`).
    psd : ndarray (m,) or (m, k)
        PSD, u^2/Hz.
    prominence_db : float
        Minimum height of a line over the floor, dB.
    kernel_bins : int, optional
        Running-median length, bins.
    halfwidth_bins : int
        Bins on each side of a peak summed into its power (a Hann window's main lobe is
        +-2 bins).
    fmin_hz : float, optional
        Ignore lines below this frequency, Hz (default: the first two bins).
    max_peaks : int, optional
        Keep at most this many lines per axis.

    Returns
    -------
    Peaks or list of Peaks
        One :class:`Peaks` for a 1-D PSD, a list (one per axis) for (m, k).
    """
    f = np.asarray(f_hz, dtype=float)
    p = np.asarray(psd, dtype=float)
    if f.ndim != 1 or p.shape[0] != f.size or p.ndim not in (1, 2) or f.size < 8:
        raise ValueError("f_hz must be (m,) with m >= 8 and psd (m,) or (m, k)")
    df = f[1] - f[0]
    one = p.ndim == 1
    p2 = p[:, None] if one else p
    kb = kernel_bins if kernel_bins is not None else max(15, f.size // 16)
    kb = int(kb) | 1
    floor = np.maximum(_floor_filter(p2, kb), 1e-300)
    fmin = f[min(2, f.size - 1)] if fmin_hz is None else fmin_hz
    out = []
    for c in range(p2.shape[1]):
        ratio = 10.0 * np.log10(np.maximum(p2[:, c], 1e-300) / floor[:, c])
        idx, props = signal.find_peaks(ratio, height=prominence_db, prominence=prominence_db)
        idx = idx[f[idx] >= fmin]
        fr, amp, ex = [], [], []
        for i in idx:
            a, b = max(0, i - halfwidth_bins), min(f.size, i + halfwidth_bins + 1)
            power = np.sum(np.maximum(p2[a:b, c] - floor[a:b, c], 0.0)) * df
            delta = 0.0
            if 0 < i < f.size - 1:
                ym, y0, yp = np.log(np.maximum(p2[i - 1:i + 2, c], 1e-300))
                den = ym - 2 * y0 + yp
                delta = 0.5 * (ym - yp) / den if den < 0 else 0.0
            fr.append(f[i] + delta * df)
            amp.append(math.sqrt(2.0 * power))
            ex.append(ratio[i])
        order = np.argsort(amp)[::-1]
        if max_peaks is not None:
            order = order[:max_peaks]
        out.append(Peaks(np.asarray(fr)[order], np.asarray(amp)[order], np.asarray(ex)[order]))
    return out[0] if one else out


class StreamingSpectrum:
    """Live PSD of a stream: one spectrogram row per completed segment and a running Welch
    average.

    Segments of ``nperseg`` samples start every ``hop = nperseg - noverlap`` samples from the
    start of the stream. Each completed segment gives its periodogram, exactly as
    :func:`scipy.signal.spectrogram` (``mode="psd"``, density scaling, one-sided) computes it
    for that segment; :meth:`psd` averages the last ``n_average`` of them, which equals
    :func:`scipy.signal.welch` over the samples they cover. Feed it with
    :func:`motion_band_edge` and :func:`vibration_peaks`.

    Parameters
    ----------
    fs_hz : float
        Sample rate, Hz.
    nperseg : int
        Segment length, samples.
    noverlap : int, optional
        Overlap of consecutive segments, samples (default ``nperseg // 2``).
    window : str or tuple
        Window (default Hann, as :func:`welch_psd`).
    n_average : int
        Segments in the running average.
    detrend : {"constant", False}
        Remove each segment's mean (as scipy's default) or not.

    Attributes
    ----------
    f_hz : ndarray (nperseg // 2 + 1,)
        Frequencies, Hz.
    n_segments : int
        Segments completed so far.
    """

    def __init__(self, fs_hz: float, nperseg: int = 256, noverlap: int | None = None,
                 window="hann", n_average: int = 16, detrend="constant"):
        self.fs_hz = _check_fs(fs_hz)
        if int(nperseg) != nperseg or nperseg < 2:
            raise ValueError(f"nperseg must be an integer >= 2, got {nperseg!r}")
        self.nperseg = int(nperseg)
        self.noverlap = self.nperseg // 2 if noverlap is None else int(noverlap)
        if not (0 <= self.noverlap < self.nperseg):
            raise ValueError(f"noverlap must be in [0, nperseg), got {noverlap!r}")
        if int(n_average) != n_average or n_average < 1:
            raise ValueError(f"n_average must be an integer >= 1, got {n_average!r}")
        if detrend not in ("constant", False):
            raise ValueError(f"detrend must be 'constant' or False, got {detrend!r}")
        self.hop = self.nperseg - self.noverlap
        self.n_average = int(n_average)
        self.detrend = detrend
        self.win = signal.get_window(window, self.nperseg)
        self.f_hz = np.fft.rfftfreq(self.nperseg, 1.0 / self.fs_hz)
        scale = np.full(self.f_hz.size, 2.0 / (self.fs_hz * np.sum(self.win ** 2)))
        scale[0] /= 2.0
        if self.nperseg % 2 == 0:
            scale[-1] /= 2.0
        self._scale = scale[:, None]
        self.reset()

    def reset(self) -> None:
        """Start a new stream."""
        self._buf = None
        self._t = np.empty(0, dtype=np.int64)
        self._next = 0       # stream index of the next segment start
        self._base = 0       # stream index of buffer row 0
        self._recent = []    # last n_average periodograms, each (nf, k)
        self.n_segments = 0

    def process(self, x, t_ns=None):
        """Add a batch (n, k) or (n,) of finite samples, with optional sensor times.

        Returns
        -------
        t_mid_ns : ndarray (m,) int64 or None
            Sensor time of sample ``nperseg // 2`` of each completed segment (its centre, as
            the segment times of :func:`scipy.signal.spectrogram`), ns, if ``t_ns`` was given.
        rows : ndarray (m, nf, k) or (m, nf)
            Periodogram of each segment completed by this batch, u^2/Hz.
        """
        x = np.asarray(x, dtype=float)
        one = x.ndim == 1
        x2 = x[:, None] if one else x
        if x2.ndim != 2:
            raise ValueError(f"a batch must be an (n,) or (n, k) array, got shape {x.shape}")
        if not np.all(np.isfinite(x2)):
            raise ValueError("the batch contains NaN or Inf (hold or drop them first)")
        if self._buf is None:
            self._buf = np.empty((0, x2.shape[1]))
        elif x2.shape[1] != self._buf.shape[1]:
            raise ValueError(f"a batch must have {self._buf.shape[1]} channels, got "
                             f"{x2.shape[1]}")
        self._buf = np.concatenate([self._buf, x2], axis=0)
        if t_ns is not None:
            t_ns = np.asarray(t_ns, dtype=np.int64)
            if t_ns.shape != (x2.shape[0],):
                raise ValueError("t_ns must be (n,) with one time per sample")
            self._t = np.concatenate([self._t, t_ns])
        end = self._base + self._buf.shape[0]
        m = 0 if end < self._next + self.nperseg else (end - self._next - self.nperseg) // \
            self.hop + 1
        k = self._buf.shape[1]
        if m == 0:
            rows = np.empty((0, self.f_hz.size, k))
            t_mid = np.empty(0, dtype=np.int64) if t_ns is not None else None
            return t_mid, (rows[:, :, 0] if one else rows)
        a = self._next - self._base
        seg = np.lib.stride_tricks.sliding_window_view(
            self._buf[a:a + (m - 1) * self.hop + self.nperseg], self.nperseg, axis=0)[::self.hop]
        seg = seg.transpose(0, 2, 1)  # (m, nperseg, k)
        if self.detrend == "constant":
            seg = seg - seg.mean(axis=1, keepdims=True)
        spec = np.fft.rfft(seg * self.win[None, :, None], axis=1)
        rows = (spec.real ** 2 + spec.imag ** 2) * self._scale[None]
        t_mid = None
        if t_ns is not None and self._t.size:
            t_mid = self._t[a + self.hop * np.arange(m) + self.nperseg // 2]
        self._next += m * self.hop
        self.n_segments += m
        self._recent.extend(rows[-self.n_average:])
        del self._recent[:-self.n_average]
        drop = self._next - self._base
        self._buf = self._buf[drop:]
        if self._t.size:
            self._t = self._t[drop:]
        self._base = self._next
        return t_mid, (rows[:, :, 0] if one else rows)

    def psd(self):
        """Welch average of the last ``n_average`` segments.

        Returns
        -------
        f_hz : ndarray (nf,)
        psd : ndarray (nf, k) or None
            u^2/Hz; None before the first segment.
        """
        if not self._recent:
            return self.f_hz, None
        return self.f_hz, np.mean(self._recent, axis=0)

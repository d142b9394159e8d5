"""Allan-family deviations of IMU signals, vectorised over axes.

Provides the overlapping and non-overlapping Allan deviation (ADEV), the modified Allan
deviation (MDEV), the time deviation (TDEV), the Hadamard deviations (HDEV, OHDEV) and the
total deviation (TOTDEV), on
rate samples (rad/s, m/s^2), on increments (rad, m/s per sample) or on the integrated signal
(angle rad, velocity m/s), and the tau grids ``octave``, ``decade``, ``all`` and N per decade.

Definitions follow NIST SP 1065 (W. J. Riley, "Handbook of Frequency Stability Analysis",
2008): eqs. (7) and (11) for ADEV / OADEV, (14) for MDEV, (15) for TDEV = tau MDEV / sqrt(3),
(18) and (20) for HDEV / OHDEV and (25) for TOTDEV, written on the integrated signal ("phase")
x. For an IMU the rate y plays the
part of fractional frequency, and x = integral of y dt is the angle (gyro) or the velocity
(accelerometer); the deviation therefore has the unit of the rate (rad/s or m/s^2), TDEV the
unit of x (rad or m/s), and IEEE Std 952-1997 (Annex C) reads the noise terms off ADEV.

Not provided, of SP 1065's set: the bias-corrected total family (MTOTDEV, TTOTDEV, HTOTDEV),
Theo1 and the time-interval errors (TIE, MTIE): they need O(n m) work per tau (or a noise-type
bias correction) and no IMU analysis here uses them.

Rate samples are integrated as allantools does (mean removed, a leading zero), so
``x = [0, cumsum(y - mean(y)) * dt]`` has ``n + 1`` points; removing the mean leaves every
deviation unchanged and keeps the cumulative sum small.

The inner loops are fused numba kernels over (sample, axis) with the axes contiguous, one pass
over the data per tau: no temporaries the size of the record. A strided overlapping ADEV
(``max_overlap``) is offered because it is what the streaming estimator in
:mod:`imuflow.allan.streaming` computes exactly with bounded memory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

__all__ = [
    "Deviation",
    "KINDS",
    "DATA_TYPES",
    "to_phase",
    "tau_grid",
    "adev",
    "oadev",
    "mdev",
    "tdev",
    "hdev",
    "ohdev",
    "totdev",
    "deviation",
]

DATA_TYPES = ("rate", "increment", "phase")
"""Accepted ``data_type`` values: rate samples (rad/s, m/s^2), increments per sample
(rad, m/s: rate * dt), or the integrated signal itself (rad, m/s)."""

KINDS = ("adev", "oadev", "mdev", "tdev", "hdev", "ohdev", "totdev")
"""Deviation kinds: ADEV non-overlapping, overlapping ADEV, modified ADEV, time deviation,
Hadamard, overlapping Hadamard, total deviation."""

# Difference order d of each kind (Greenhall's d: 2 Allan, 3 Hadamard) and whether the
# estimator overlaps (stride 1) or not (stride m).
_ORDER = {"adev": 2, "oadev": 2, "mdev": 2, "tdev": 2, "hdev": 3, "ohdev": 3, "totdev": 2}
_OVERLAP = {"adev": False, "oadev": True, "mdev": True, "tdev": True, "hdev": False,
            "ohdev": True, "totdev": True}
MODIFIED = ("mdev", "tdev")
"""Kinds of the modified Allan variance (its sums, its EDF)."""


@dataclass
class Deviation:
    """A deviation on a grid of cluster times, for one or several axes.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    taus : ndarray (k,)
        Cluster times, s (``m / fs_hz``).
    m : ndarray (k,) int64
        Averaging factors (samples per cluster).
    dev : ndarray (k,) or (k, n_axes)
        Deviation, unit of the rate (rad/s or m/s^2). NaN where no term was available.
    n_terms : ndarray (k,) int64
        Number of squared differences summed at each tau (per axis, the smallest).
    stride : ndarray (k,) int64
        Estimator stride in samples (1 fully overlapping, m non-overlapping).
    n_samples : int
        Number of rate samples (phase points minus one).
    fs_hz : float
        Sample rate, Hz.
    """

    kind: str
    taus: np.ndarray
    m: np.ndarray
    dev: np.ndarray
    n_terms: np.ndarray
    stride: np.ndarray
    n_samples: int
    fs_hz: float
    meta: dict = field(default_factory=dict)

    @property
    def order(self) -> int:
        """Difference order d (2 Allan, 3 Hadamard)."""
        return _ORDER[self.kind]

    @property
    def avar(self) -> np.ndarray:
        """Variance (deviation squared)."""
        return self.dev ** 2


def _as_2d(data):
    arr = np.asarray(data, dtype=np.float64)
    if arr.ndim == 1:
        return arr[:, None], True
    if arr.ndim == 2:
        return arr, False
    raise ValueError(f"data must be 1-D (n,) or 2-D (n, n_axes); got shape {arr.shape}")


def _check_fs(fs_hz):
    fs = float(fs_hz)
    if not np.isfinite(fs) or fs <= 0:
        raise ValueError(f"fs_hz must be a positive finite sample rate in Hz; got {fs_hz!r}")
    return fs


@numba.njit(cache=True, nogil=True)
def _phase_t(arr, scale, demean):
    """x[a, 0] = 0, x[a, i+1] = x[a, i] + (arr[i, a] - mean_a) * scale: (n_axes, n+1).

    One pass for the means (when ``demean``), one for the running sums; rows of ``arr`` are
    read in order (the axes of a sample are adjacent in memory).
    """
    n, na = arr.shape
    off = np.zeros(na)
    if demean and n > 0:
        for i in range(n):
            for a in range(na):
                off[a] += arr[i, a]
        for a in range(na):
            off[a] /= n
    xt = np.empty((na, n + 1))
    acc = np.zeros(na)
    for a in range(na):
        xt[a, 0] = 0.0
    for i in range(n):
        for a in range(na):
            acc[a] += (arr[i, a] - off[a]) * scale
            xt[a, i + 1] = acc[a]
    return xt


def _phase_rows(data, fs, data_type):
    """The integrated signal as (n_axes, n_points), C-contiguous (the kernels' layout)."""
    arr, _ = _as_2d(data)
    if data_type == "phase":
        return np.ascontiguousarray(arr.T)
    if data_type == "rate":
        scale = 1.0 / fs
    elif data_type == "increment":
        scale = 1.0
    else:
        raise ValueError(f"data_type must be one of {DATA_TYPES}; got {data_type!r}")
    return _phase_t(np.ascontiguousarray(arr), scale, True)


def to_phase(data, fs_hz, data_type="rate"):
    """Integrate IMU samples to the "phase" x used by the deviation formulas.

    Parameters
    ----------
    data : array_like (n,) or (n, n_axes)
        Rate samples (rad/s or m/s^2), increments (rad or m/s per sample) or the integrated
        signal (rad or m/s), as ``data_type`` says.
    fs_hz : float
        Sample rate, Hz.
    data_type : {"rate", "increment", "phase"}

    Returns
    -------
    x : ndarray (n + 1, n_axes) for rate and increments, (n, n_axes) for phase
        Integrated signal, rad (gyro) or m/s (accelerometer), C-contiguous float64.
    """
    fs = _check_fs(fs_hz)
    return np.ascontiguousarray(_phase_rows(data, fs, data_type).T)


def _max_m(n_phase, kind):
    """Largest averaging factor with at least one term for ``kind``."""
    d = _ORDER[kind]
    if kind in MODIFIED:
        return (n_phase - 1) // 3 if n_phase >= 4 else 0
    if kind == "totdev":
        return n_phase - 1
    return (n_phase - 1) // d


def tau_grid(n_samples, fs_hz, grid="octave", *, kind="oadev", max_m=None):
    """Averaging factors m (tau = m / fs_hz) for a record of ``n_samples`` rate samples.

    Parameters
    ----------
    n_samples : int
        Number of rate samples in the record.
    fs_hz : float
        Sample rate, Hz.
    grid : {"octave", "decade", "all"} or int or array_like
        ``"octave"``: m = 1, 2, 4, 8, ...; ``"decade"``: 1, 2, 4, 10, 20, 40, ... (Stable32);
        ``"all"``: every m; an int p: p points per decade (m = round(10^(j/p)), unique);
        an array: cluster times in seconds, rounded to the nearest m.
    kind : str
        Deviation kind; sets the largest m that still has one term.
    max_m : int, optional
        Cap on m.

    Returns
    -------
    m : ndarray int64, sorted unique, each with at least one term.
    """
    fs = _check_fs(fs_hz)
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}; got {kind!r}")
    n_phase = int(n_samples) + 1
    top = _max_m(n_phase, kind)
    if max_m is not None:
        top = min(top, int(max_m))
    if top < 1:
        return np.zeros(0, dtype=np.int64)
    if isinstance(grid, str):
        if grid == "octave":
            m = 2 ** np.arange(int(np.floor(np.log2(top))) + 1)
        elif grid == "decade":
            dec = 10 ** np.arange(int(np.floor(np.log10(top))) + 1)
            m = (dec[:, None] * np.array([1, 2, 4])[None, :]).ravel()
        elif grid == "all":
            m = np.arange(1, top + 1)
        else:
            raise ValueError(
                "grid must be 'octave', 'decade', 'all', an int (points per decade) or an "
                f"array of taus in s; got {grid!r}")
    elif np.isscalar(grid) and float(grid).is_integer() and int(grid) > 0:
        p = int(grid)
        j = np.arange(int(np.floor(p * np.log10(top))) + 1)
        m = np.round(10.0 ** (j / p))
    else:
        taus = np.atleast_1d(np.asarray(grid, dtype=np.float64))
        if taus.ndim != 1 or not np.all(np.isfinite(taus)) or np.any(taus <= 0):
            raise ValueError("taus must be positive finite cluster times in seconds")
        m = np.round(taus * fs)
    m = np.unique(np.asarray(m, dtype=np.int64))
    return m[(m >= 1) & (m <= top)]


# ---------------------------------------------------------------------------------------
# numba kernels: one fused pass per tau, axes innermost (contiguous)


@numba.njit(cache=True, nogil=True, fastmath=True)
def _diff_sums_t(xt, ms, strides, order, block):
    """Sums of squared order-th differences of the rows of xt (n_axes, n) at lags m.

    Per axis, blocked over the record (outer loop) and over taus (inner loop), so that a
    block of x and its near neighbours stay in cache while every tau is served (the +2m block
    of one octave is the +m block of the next). ``fastmath`` only lets the sum of squares be
    reassociated (vectorised); inputs are finite (checked).
    """
    na, n = xt.shape
    k = ms.shape[0]
    acc = np.zeros((k, na))
    counts = np.zeros(k, dtype=np.int64)
    top = 0
    for t in range(k):
        top = max(top, n - order * ms[t])
    for a in range(na):
        xa = xt[a]
        for b0 in range(0, top, block):
            for t in range(k):
                m = ms[t]
                s = strides[t]
                last = n - order * m  # number of start positions
                if b0 >= last:
                    continue
                b1 = min(b0 + block, last)
                i0 = ((b0 + s - 1) // s) * s
                if i0 >= b1:
                    continue
                sacc = 0.0
                if order == 2:
                    if s == 1:
                        for i in range(i0, b1):
                            v = xa[i + 2 * m] - 2.0 * xa[i + m] + xa[i]
                            sacc += v * v
                    else:
                        for i in range(i0, b1, s):
                            v = xa[i + 2 * m] - 2.0 * xa[i + m] + xa[i]
                            sacc += v * v
                else:
                    if s == 1:
                        for i in range(i0, b1):
                            v = xa[i + 3 * m] - 3.0 * xa[i + 2 * m] + 3.0 * xa[i + m] - xa[i]
                            sacc += v * v
                    else:
                        for i in range(i0, b1, s):
                            v = xa[i + 3 * m] - 3.0 * xa[i + 2 * m] + 3.0 * xa[i + m] - xa[i]
                            sacc += v * v
                acc[t, a] += sacc
                if a == 0:
                    counts[t] += (b1 - 1 - i0) // s + 1
    return acc, counts


def _diff_sums(x, ms, strides, order, block=8192, *, rows=False):
    """Sums of squared order-th differences of x (n, n_axes), or of xt (n_axes, n) with
    ``rows=True``, at lags m with the given strides: (sums (k, n_axes), counts (k,))."""
    xt = np.ascontiguousarray(x if rows else np.asarray(x, dtype=np.float64).T)
    return _diff_sums_t(xt, np.asarray(ms, dtype=np.int64), np.asarray(strides, dtype=np.int64),
                        int(order), int(block))


@numba.njit(cache=True, nogil=True)
def _mdev_sums(x, ms):
    """Sums for MDEV (SP 1065 eq. 14): squared m-sums of second differences.

    The window sum is updated incrementally and recomputed directly every
    max(1024, 16 m) steps so rounding does not accumulate over long records.
    """
    n, na = x.shape
    k = ms.shape[0]
    sums = np.zeros((k, na))
    counts = np.zeros(k, dtype=np.int64)
    v = np.zeros(na)
    acc = np.zeros(na)
    for t in range(k):
        m = ms[t]
        nt = n - 3 * m + 1
        if nt <= 0:
            continue
        resync = max(1024, 16 * m)
        acc[:] = 0.0
        for j in range(nt):
            if j % resync == 0:
                v[:] = 0.0
                for i in range(j, j + m):
                    for a in range(na):
                        v[a] += x[i + 2 * m, a] - 2.0 * x[i + m, a] + x[i, a]
            else:
                jj = j - 1
                for a in range(na):
                    v[a] += (x[jj + 3 * m, a] - 3.0 * x[jj + 2 * m, a] + 3.0 * x[jj + m, a]
                             - x[jj, a])
            for a in range(na):
                acc[a] += v[a] * v[a]
        for a in range(na):
            sums[t, a] = acc[a]
        counts[t] = nt
    return sums, counts


@numba.njit(cache=True, nogil=True)
def _totdev_sums(x, ms):
    """Sums for TOTDEV (SP 1065 eq. 25) with reflection of x at both ends, in place."""
    n, na = x.shape
    k = ms.shape[0]
    sums = np.zeros((k, na))
    counts = np.zeros(k, dtype=np.int64)
    acc = np.zeros(na)
    for t in range(k):
        m = ms[t]
        acc[:] = 0.0
        for i in range(1, n - 1):
            for a in range(na):
                lo_i = i - m
                if lo_i >= 0:
                    xl = x[lo_i, a]
                else:
                    xl = 2.0 * x[0, a] - x[-lo_i, a]
                hi_i = i + m
                if hi_i <= n - 1:
                    xh = x[hi_i, a]
                else:
                    xh = 2.0 * x[n - 1, a] - x[2 * (n - 1) - hi_i, a]
                v = xl - 2.0 * x[i, a] + xh
                acc[a] += v * v
        for a in range(na):
            sums[t, a] = acc[a]
        counts[t] = n - 2
    return sums, counts


def to_kind(kind, dev, tau):
    """The deviation of ``kind`` from the square root of its variance sums: TDEV is
    tau MDEV / sqrt(3) (SP 1065 eq. 15), the others are that root."""
    if kind == "tdev":
        return dev * (np.asarray(tau, dtype=np.float64) / np.sqrt(3.0))[:, None]
    return dev


def _strides(kind, m, max_overlap):
    if not _OVERLAP[kind]:
        return m.copy()
    if max_overlap is None:
        return np.ones_like(m)
    p = int(max_overlap)
    if p < 1:
        raise ValueError(f"max_overlap must be a positive integer; got {max_overlap!r}")
    return np.maximum(1, m // p)


def deviation(kind, data, fs_hz, taus="octave", *, data_type="rate", max_overlap=None,
              max_m=None):
    """Compute one deviation kind on a grid of cluster times.

    Parameters
    ----------
    kind : {"adev", "oadev", "mdev", "tdev", "hdev", "ohdev", "totdev"}
    data : array_like (n,) or (n, n_axes)
        Samples, see ``data_type``; finite values only.
    fs_hz : float
        Sample rate, Hz.
    taus : grid spec
        See :func:`tau_grid`.
    data_type : {"rate", "increment", "phase"}
    max_overlap : int, optional
        For the overlapping kinds: use stride max(1, m // max_overlap) instead of 1, i.e. at
        most ``max_overlap`` overlapping clusters per cluster length. This is the estimator
        that :class:`imuflow.allan.streaming.StreamingAllan` reproduces exactly.
    max_m : int, optional
        Cap on the averaging factor.

    Returns
    -------
    Deviation
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}; got {kind!r}")
    fs = _check_fs(fs_hz)
    xt = _phase_rows(data, fs, data_type)
    squeeze = np.ndim(data) == 1
    # a NaN or Inf anywhere propagates to the end of the running sum (phase input: check all)
    probe = xt if data_type == "phase" or xt.shape[1] < 2 else xt[:, -1]
    if not np.all(np.isfinite(probe)):
        raise ValueError("data contain NaN or Inf; remove them first (imuflow.allan.guards "
                         "finds them, analyse_arrays splits the record there)")
    n_phase = xt.shape[1]
    n_samples = n_phase - 1
    m = tau_grid(n_samples, fs, taus, kind=kind, max_m=max_m)
    strides = _strides(kind, m, max_overlap)
    if kind in MODIFIED:
        sums, counts = _mdev_sums(np.ascontiguousarray(xt.T), m)
        denom = 2.0 * m.astype(float) ** 2
    elif kind == "totdev":
        sums, counts = _totdev_sums(np.ascontiguousarray(xt.T), m)
        denom = np.full(m.shape, 2.0)
    else:
        order = _ORDER[kind]
        sums, counts = _diff_sums(xt, m, strides, order, rows=True)
        denom = np.full(m.shape, 2.0 if order == 2 else 6.0)
    tau = m / fs
    with np.errstate(invalid="ignore", divide="ignore"):
        var = sums / (denom * counts * tau ** 2)[:, None]
    var[counts == 0] = np.nan
    dev = to_kind(kind, np.sqrt(var), tau)
    if squeeze:
        dev = dev[:, 0]
    return Deviation(kind=kind, taus=tau, m=m, dev=dev, n_terms=counts, stride=strides,
                     n_samples=n_samples, fs_hz=fs)


def adev(data, fs_hz, taus="octave", *, data_type="rate", overlapping=True,
         max_overlap=None, max_m=None):
    """Allan deviation, overlapping (default, SP 1065 eq. 11) or not (eq. 7).

    See :func:`deviation` for the parameters; ``dev`` has the unit of the rate.
    """
    kind = "oadev" if overlapping else "adev"
    return deviation(kind, data, fs_hz, taus, data_type=data_type, max_overlap=max_overlap,
                     max_m=max_m)


def oadev(data, fs_hz, taus="octave", *, data_type="rate", max_overlap=None, max_m=None):
    """Overlapping Allan deviation (SP 1065 eq. 11), unit of the rate."""
    return deviation("oadev", data, fs_hz, taus, data_type=data_type,
                     max_overlap=max_overlap, max_m=max_m)


def mdev(data, fs_hz, taus="octave", *, data_type="rate", max_m=None):
    """Modified Allan deviation (SP 1065 eq. 14), unit of the rate."""
    return deviation("mdev", data, fs_hz, taus, data_type=data_type, max_m=max_m)


def tdev(data, fs_hz, taus="octave", *, data_type="rate", max_m=None):
    """Time deviation tau MDEV / sqrt(3) (SP 1065 eq. 15), unit of the integrated signal."""
    return deviation("tdev", data, fs_hz, taus, data_type=data_type, max_m=max_m)


def hdev(data, fs_hz, taus="octave", *, data_type="rate", max_m=None):
    """Non-overlapping Hadamard deviation (SP 1065 eq. 18), unit of the rate."""
    return deviation("hdev", data, fs_hz, taus, data_type=data_type, max_m=max_m)


def ohdev(data, fs_hz, taus="octave", *, data_type="rate", max_overlap=None, max_m=None):
    """Overlapping Hadamard deviation (SP 1065 eq. 20), unit of the rate."""
    return deviation("ohdev", data, fs_hz, taus, data_type=data_type,
                     max_overlap=max_overlap, max_m=max_m)


def totdev(data, fs_hz, taus="octave", *, data_type="rate", max_m=None):
    """Total deviation (SP 1065 eq. 25, reflected phase, no bias correction), rate unit."""
    return deviation("totdev", data, fs_hz, taus, data_type=data_type, max_m=max_m)

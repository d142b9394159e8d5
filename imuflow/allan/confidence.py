"""Equivalent degrees of freedom and chi-square confidence intervals of Allan deviations.

EDF follows Greenhall's algorithm: C. A. Greenhall and W. J. Riley, "Uncertainty of
stability variances based on finite differences", Proc. 35th PTTI Meeting, 2003 (the
"Greenhall 2004" of allantools and Stable32), eqs. (7)-(13) and its Tables 1-3. It covers
the Allan (d = 2) and Hadamard (d = 3) variances, overlapping, non-overlapping and strided
(stride factor S = m / stride), unmodified (F = m) and modified (F = 1), for power-law noise
S_y(f) ~ f^alpha with alpha in {2, 1, 0, -1, -2} (and -3, -4 for Hadamard). One case the paper
leaves to a separate formula (unmodified, alpha = +2, fewer than d+1 strides of data) falls
back to the SP 1065 Table 5 formula for white phase noise.

TOTDEV uses SP 1065 Table 7 (edf = b N/m - c, for alpha 0, -1, -2).

The interval for a variance estimate s^2 with edf nu at confidence p is
[nu s^2 / chi2_{(1+p)/2}(nu), nu s^2 / chi2_{(1-p)/2}(nu)] (SP 1065 eq. 45).

Noise types of an IMU, as alpha of the rate PSD: quantization Q -> +2 (white "phase", i.e.
white angle), angle/velocity random walk N -> 0 (white rate), bias instability B -> -1
(flicker rate), rate random walk K -> -2, rate ramp R -> deterministic (slope +1; handled as
-2 for the Allan variance, whose Greenhall EDF needs alpha > 1 - 2d).

Also the simple IEEE 952 / paper rule for the relative error of an Allan deviation computed
from N samples with clusters of n samples: sigma_err = 1 / sqrt(2 (N/n - 1)) (IEEE Std
952-1997, Annex C, eq. C.31; the paper's 25 % bound gives tau_max = T / 9).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy import special

__all__ = [
    "ONE_SIGMA",
    "chi2_ppf",
    "norm_ppf",
    "t_ppf",
    "edf_greenhall",
    "edf_totdev",
    "edf_for",
    "chi2_interval",
    "noise_alpha_from_slope",
    "alpha_from_model",
    "sigma_err_ieee",
    "ALPHA_OF_TERM",
    "unified_interval",
]


# Quantiles of the chi-square, normal and Student-t laws: the special functions that
# scipy.stats' ``ppf`` evaluates (chi2: 2 gammaincinv(nu / 2, q); norm: ndtri; t: stdtrit),
# called directly. The fits ask for thousands of them per update (the live monitor: about
# 170 per Allan snapshot), and ``stats.<law>.ppf`` spends 0.5 ms a call checking and
# broadcasting its arguments around a 2 us evaluation.


def chi2_ppf(q, nu):
    """Quantile ``q`` of the chi-square law with ``nu`` degrees of freedom (NaN for nu <= 0,
    as ``scipy.stats.chi2.ppf``)."""
    nu = np.asarray(nu, dtype=np.float64)
    out = 2.0 * special.gammaincinv(np.where(nu > 0, nu, np.nan) / 2.0, q)
    return float(out) if out.ndim == 0 else out


def norm_ppf(q):
    """Quantile ``q`` of the standard normal law."""
    return float(special.ndtri(q))


def t_ppf(q, dof):
    """Quantile ``q`` of Student's t law with ``dof`` degrees of freedom."""
    return float(special.stdtrit(dof, q))


ONE_SIGMA = math.erf(1.0 / math.sqrt(2.0))
"""0.6827: the probability inside +-1 sigma of a normal law (the usual 'error bar')."""

ALPHA_OF_TERM = {"Q": 2, "N": 0, "B": -1, "K": -2, "R": -2}
"""Power-law exponent alpha of the rate PSD for each IEEE 952 noise term (R: see module)."""

# Greenhall & Riley 2003, Table 1 (modified variances, large r): (a0, a1) by alpha row
# (+2 .. -4) and d column (1, 2, 3); None where alpha + 2d <= 1.
_T1 = {
    2: [(2 / 3, 1 / 3), (7 / 9, 1 / 2), (22 / 25, 2 / 3)],
    1: [(0.840, 0.345), (0.997, 0.616), (1.141, 0.843)],
    0: [(1.079, 0.368), (1.033, 0.607), (1.184, 0.848)],
    -1: [None, (1.048, 0.534), (1.180, 0.816)],
    -2: [None, (1.302, 0.535), (1.175, 0.777)],
    -3: [None, None, (1.194, 0.703)],
    -4: [None, None, (1.489, 0.702)],
}
# Table 2 (unmodified variances, large r).
_T2 = {
    2: [(3 / 2, 1 / 2), (35 / 18, 1.0), (231 / 100, 3 / 2)],
    1: [(78.6, 25.2), (790.0, 410.0), (9950.0, 6520.0)],
    0: [(2 / 3, 1 / 6), (2 / 3, 1 / 3), (7 / 9, 1 / 2)],
    -1: [None, (0.852, 0.375), (0.997, 0.617)],
    -2: [None, (1.079, 0.368), (1.033, 0.607)],
    -3: [None, None, (1.053, 0.553)],
    -4: [None, None, (1.302, 0.535)],
}
# Table 3 (unmodified, alpha = +1): (b0, b1) by d.
_T3 = [(6.0, 4.0), (15.23, 12.0), (47.8, 40.0)]
_JMAX = 100


def _sw(t, alpha):
    """Greenhall eq. (7), vectorised over t."""
    t = np.asarray(t, dtype=np.float64)
    at = np.abs(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        lg = np.where(at > 0, np.log(np.where(at > 0, at, 1.0)), 0.0)
    if alpha == 2:
        return -at
    if alpha == 1:
        return t ** 2 * lg
    if alpha == 0:
        return at ** 3
    if alpha == -1:
        return t ** 4 * lg
    if alpha == -2:
        return at ** 5
    if alpha == -3:
        return t ** 6 * lg
    if alpha == -4:
        return at ** 7
    raise ValueError(f"alpha must be an integer in -4..2; got {alpha}")


def _sx(t, F, alpha):
    """Greenhall eq. (8)."""
    if math.isinf(F):
        return _sw(t, alpha + 2)
    return F * F * (2.0 * _sw(t, alpha) - _sw(t - 1.0 / F, alpha) - _sw(t + 1.0 / F, alpha))


_BINOM = {1: (2, 1), 2: (6, 4, 1), 3: (20, 15, 6, 1)}


def _sz(t, F, alpha, d):
    """Greenhall eq. (9): the d-th difference of sx."""
    t = np.asarray(t, dtype=np.float64)
    c = _BINOM[d]
    out = c[0] * _sx(t, F, alpha)
    sign = -1.0
    for k in range(1, d + 1):
        out = out + sign * c[k] * (_sx(t - k, F, alpha) + _sx(t + k, F, alpha))
        sign = -sign
    return out


def _basic_sum(J, M, S, F, alpha, d):
    """Greenhall eq. (10): sz(0)^2 + (1 - J/M) sz(J/S)^2 + sum_{j<J} 2 (1 - j/M) sz(j/S)^2,
    evaluated as P - Q / M with the parts P, Q that do not depend on M (cached: a growing
    record, as the live monitor's, changes M at every update and nothing else)."""
    p, q = _basic_sum_parts(int(J), S, F, int(alpha), int(d))
    return p - q / M


@lru_cache(maxsize=4096)
def _basic_sum_parts(J, S, F, alpha, d):
    """(P, Q) of :func:`_basic_sum`: P = sz(0)^2 + sz(J/S)^2 + 2 sum_{j<J} sz(j/S)^2,
    Q = J sz(J/S)^2 + 2 sum_{j<J} j sz(j/S)^2."""
    first = float(_sz(0.0, F, alpha, d)) ** 2
    last = float(_sz(J / S, F, alpha, d)) ** 2
    if J > 1:
        j = np.arange(1, J, dtype=np.float64)
        z2 = _sz(j / S, F, alpha, d) ** 2
        inner, inner_j = float(np.sum(z2)), float(np.sum(j * z2))
    else:
        inner = inner_j = 0.0
    return first + last + 2.0 * inner, J * last + 2.0 * inner_j


def _edf_wpm_simple(N, m):
    """SP 1065 Table 5, white PM: (N+1)(N-2m) / (2(N-m)), N phase points."""
    return max(1.0, (N + 1) * (N - 2 * m) / (2.0 * (N - m)))


@lru_cache(maxsize=4096)
def _edf_greenhall_one(alpha, d, m, N, S, modified):
    alpha = int(alpha)
    F = 1 if modified else m
    L = m / F + m * d
    if N < L:
        return float("nan")
    M = 1 + math.floor(S * (N - L) / m)
    J = min(M, (d + 1) * S)
    r = M / S
    if modified:
        if J <= _JMAX:
            inv = _basic_sum(J, M, S, 1, alpha, d) / (float(_sz(0.0, 1, alpha, d)) ** 2 * M)
        elif r > d + 1:
            a0, a1 = _T1[alpha][d - 1]
            inv = (a0 - a1 / r) / r
        else:
            mp = _JMAX / r
            inv = _basic_sum(_JMAX, _JMAX, mp, 1, alpha, d) / (
                float(_sz(0.0, 1, alpha, d)) ** 2 * _JMAX)
        return 1.0 / inv
    if alpha <= 0:
        if J <= _JMAX:
            mp = m if m * (d + 1) <= _JMAX else math.inf
            inv = _basic_sum(J, M, S, mp, alpha, d) / (float(_sz(0.0, mp, alpha, d)) ** 2 * M)
        elif r > d + 1:
            a0, a1 = _T2[alpha][d - 1]
            inv = (a0 - a1 / r) / r
        else:
            mp = _JMAX / r
            inv = _basic_sum(_JMAX, _JMAX, mp, math.inf, alpha, d) / (
                float(_sz(0.0, math.inf, alpha, d)) ** 2 * _JMAX)
        return 1.0 / inv
    if alpha == 1:
        if J <= _JMAX:
            inv = _basic_sum(J, M, S, m, 1, d) / (float(_sz(0.0, m, 1, d)) ** 2 * M)
        elif r > d + 1:
            a0, a1 = _T2[1][d - 1]
            b0, b1 = _T3[d - 1]
            inv = (a0 - a1 / r) / ((b0 + b1 * math.log(m)) ** 2 * r)
        else:
            mp = _JMAX / r
            b0, b1 = _T3[d - 1]
            inv = _basic_sum(_JMAX, _JMAX, mp, mp, 1, d) / ((b0 + b1 * math.log(m)) ** 2 * _JMAX)
        return 1.0 / inv
    # alpha == 2, unmodified
    K = math.ceil(r)
    if K <= d:
        return _edf_wpm_simple(N, m)
    a0 = math.comb(4 * d, 2 * d) / math.comb(2 * d, d) ** 2
    a1 = d / 2.0
    return 1.0 / ((a0 - a1 / r) / M)


def edf_greenhall(alpha, d, m, n_phase, *, stride=None, modified=False):
    """Equivalent degrees of freedom by Greenhall's algorithm.

    Parameters
    ----------
    alpha : int or array_like of int
        Power-law exponent of the rate PSD, per tau (see :data:`ALPHA_OF_TERM`).
    d : int
        Difference order: 2 for Allan, 3 for Hadamard variances.
    m : int or array_like of int
        Averaging factors.
    n_phase : int
        Number of phase points (rate samples + 1).
    stride : int or array_like, optional
        Estimator stride in samples; default 1 (fully overlapping). Use ``m`` for the
        non-overlapping estimators.
    modified : bool
        True for MDEV.

    Returns
    -------
    edf : ndarray (k,)
        NaN where the record is shorter than the filter.
    """
    m = np.atleast_1d(np.asarray(m, dtype=np.int64))
    alpha = np.broadcast_to(np.atleast_1d(np.asarray(alpha, dtype=np.int64)), m.shape)
    if stride is None:
        stride = np.ones_like(m)
    stride = np.broadcast_to(np.atleast_1d(np.asarray(stride, dtype=np.int64)), m.shape)
    out = np.empty(m.shape, dtype=np.float64)
    for i in range(m.size):
        a = int(alpha[i])
        a = max(a, 2 - 2 * d)  # Greenhall needs alpha + 2d > 1
        a = min(a, 2)
        S = max(1, int(m[i] // max(1, stride[i])))
        if modified and a > 2:
            a = 2
        out[i] = _edf_greenhall_one(a, int(d), int(m[i]), int(n_phase), S, bool(modified))
    return out


def edf_totdev(alpha, m, n_phase):
    """EDF of TOTDEV, SP 1065 Table 7: b N/m - c (alpha 0, -1, -2; others use alpha 0)."""
    table = {0: (1.50, 0.0), -1: (1.17, 0.22), -2: (0.93, 0.36)}
    m = np.atleast_1d(np.asarray(m, dtype=np.float64))
    alpha = np.broadcast_to(np.atleast_1d(np.asarray(alpha)), m.shape)
    b = np.array([table.get(int(a), table[0] if a > 0 else table[-2])[0] for a in alpha])
    c = np.array([table.get(int(a), table[0] if a > 0 else table[-2])[1] for a in alpha])
    T = n_phase - 1.0
    return np.maximum(1.0, b * T / m - c)


def edf_for(dev, alpha):
    """EDF for every tau of a :class:`~imuflow.allan.deviation.Deviation`.

    Parameters
    ----------
    dev : Deviation
    alpha : int or array_like (k,)
        Noise type per tau.

    Returns
    -------
    edf : ndarray (k,)
    """
    n_phase = dev.n_samples + 1
    if dev.kind == "totdev":
        return edf_totdev(alpha, dev.m, n_phase)
    return edf_greenhall(alpha, dev.order, dev.m, n_phase, stride=dev.stride,
                         modified=dev.kind in ("mdev", "tdev"))


def chi2_interval(dev, edf, confidence=ONE_SIGMA):
    """Chi-square confidence interval of a deviation (SP 1065 eq. 45).

    Parameters
    ----------
    dev : array_like
        Deviation estimates (any unit).
    edf : array_like
        Equivalent degrees of freedom (broadcast against ``dev``).
    confidence : float
        Two-sided confidence level in (0, 1), e.g. 0.683 or 0.95.

    Returns
    -------
    lo, hi : ndarray
        Bounds in the unit of ``dev``; NaN where edf is not positive.
    """
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must be in (0, 1); got {confidence!r}")
    dev = np.asarray(dev, dtype=np.float64)
    edf = np.asarray(edf, dtype=np.float64)
    if dev.ndim == 2 and edf.ndim == 1:
        edf = edf[:, None]
    edf = np.broadcast_to(edf, dev.shape)
    good = np.isfinite(edf) & (edf > 0)
    e = np.where(good, edf, 1.0)
    c_lo = chi2_ppf((1.0 - confidence) / 2.0, e)
    c_hi = chi2_ppf((1.0 + confidence) / 2.0, e)
    lo = np.sqrt(e / c_hi) * dev
    hi = np.sqrt(e / c_lo) * dev
    lo = np.where(good, lo, np.nan)
    hi = np.where(good, hi, np.nan)
    return lo, hi


def noise_alpha_from_slope(taus, dev, order=2):
    """Noise type per tau from the local log-log slope of the deviation.

    sigma^2 ~ tau^mu with mu = -alpha - 1 for -3 < alpha <= 1; mu = -2 is read as white
    angle noise (quantization, alpha = +2), the IMU case. The slope is the centred
    difference over the neighbouring taus, smoothed over three points.

    Parameters
    ----------
    taus : ndarray (k,)
    dev : ndarray (k,) or (k, n_axes)
    order : int
        2 (Allan) or 3 (Hadamard): the largest meaningful mu is 2d - 3.

    Returns
    -------
    alpha : ndarray of int, shape of ``dev``
    """
    taus = np.asarray(taus, dtype=np.float64)
    dev = np.asarray(dev, dtype=np.float64)
    one = dev.ndim == 1
    d2 = dev[:, None] if one else dev
    k = taus.size
    alpha = np.zeros(d2.shape, dtype=np.int64)
    if k < 2:
        return alpha[:, 0] if one else alpha
    with np.errstate(divide="ignore", invalid="ignore"):
        lt = np.log(taus)
        ld = np.log(np.where(d2 > 0, d2, np.nan))
        mu = 2.0 * np.gradient(ld, lt, axis=0)
    if k >= 3:
        pad = np.vstack([mu[:1], mu, mu[-1:]])
        st = np.stack([pad[:-2], pad[1:-1], pad[2:]])
        cnt = np.isfinite(st).sum(axis=0)
        mu = np.where(cnt > 0, np.nansum(st, axis=0) / np.maximum(cnt, 1), np.nan)
    mu = np.where(np.isfinite(mu), mu, -1.0)
    a = np.rint(-mu - 1.0)
    a = np.where(mu < -1.5, 2, a)
    lo = 2 - 2 * order
    alpha = np.clip(a, max(lo, -4), 2).astype(np.int64)
    return alpha[:, 0] if one else alpha


def alpha_from_model(taus, coeffs):
    """Noise type per tau from a fitted five-term model: that of the dominant term.

    Parameters
    ----------
    taus : ndarray (k,)
    coeffs : mapping or sequence
        C_n for n = -2..2 of sigma^2 = sum C_n tau^n (order Q, N, B, K, R).

    Returns
    -------
    alpha : ndarray (k,) int
    """
    c = np.asarray(coeffs, dtype=np.float64)
    taus = np.asarray(taus, dtype=np.float64)
    contrib = c[None, :] * taus[:, None] ** np.arange(-2, 3)[None, :]
    dom = np.argmax(contrib, axis=1)
    table = np.array([2, 0, -1, -2, -2])
    return table[dom]


def sigma_err_ieee(n_samples, m):
    """Relative error of an Allan deviation: 1 / sqrt(2 (N/m - 1)) (IEEE 952 eq. C.31).

    Parameters
    ----------
    n_samples : int
        Record length in samples.
    m : array_like
        Samples per cluster.

    Returns
    -------
    ndarray
        Relative (1-sigma) error; inf where N/m <= 1.
    """
    r = float(n_samples) / np.asarray(m, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(r > 1, 1.0 / np.sqrt(2.0 * (r - 1.0)), np.inf)


@lru_cache(maxsize=8)
def _unified_belt(confidence):
    """The Feldman-Cousins belt of a unit Gaussian with mean mu >= 0: (mu, x1, x2) on a grid,
    [x1(mu), x2(mu)] the acceptance interval of likelihood-ratio ordering."""
    from scipy.special import ndtr
    mus = np.concatenate([np.linspace(0.0, 6.0, 1201), np.linspace(6.01, 40.0, 200)])
    mu = mus[1:]

    def lower(b):
        # the other end of the interval with the likelihood ratio of b (> mu):
        # R(x) = exp(-(x-mu)^2/2) for x >= 0, exp(x mu - mu^2/2) below 0
        return np.where(b <= 2.0 * mu, 2.0 * mu - b, (mu * mu - (b - mu) ** 2) / (2.0 * mu))

    # bisection on the upper end b in (mu, mu + 10), for every mu at once: the probability
    # inside [lower(b), b] rises with b
    lo_b, hi_b = mu.copy(), mu + 10.0
    for _ in range(60):
        mid = 0.5 * (lo_b + hi_b)
        inside = ndtr(mid - mu) - ndtr(lower(mid) - mu)
        up = inside < confidence
        lo_b = np.where(up, mid, lo_b)
        hi_b = np.where(up, hi_b, mid)
    b = 0.5 * (lo_b + hi_b)
    # mu = 0: the interval is [-inf, b], one-sided
    x1 = np.concatenate([[-np.inf], lower(b)])
    x2 = np.concatenate([[norm_ppf(confidence)], b])
    return mus, x1, x2


def unified_interval(x, confidence=ONE_SIGMA):
    """Feldman-Cousins unified interval for the mean mu >= 0 of a unit Gaussian observed at x.

    G. J. Feldman and R. D. Cousins, "Unified approach to the classical statistical analysis
    of small signals", Phys. Rev. D 57, 3873 (1998), section IV.B: the acceptance interval
    of each mu is ordered by the likelihood ratio P(x | mu) / P(x | max(0, x)); the interval
    is every mu whose acceptance interval holds x. It covers at the nominal level for every
    mu >= 0 and passes by itself from an upper limit (small or negative x) to a two-sided
    interval, so that reporting a term as "not detected" with [0, hi] does not under-cover
    where the decision is made on the same data (the "flip-flopping" of section II).

    Parameters
    ----------
    x : float
        The estimate divided by its standard error (may be negative).
    confidence : float

    Returns
    -------
    lo, hi : float
        In units of the standard error.
    """
    mus, x1, x2 = _unified_belt(float(confidence))
    x = float(x)
    if x > 30.0:
        z = norm_ppf((1.0 + confidence) / 2.0)
        return x - z, x + z
    ok = np.isfinite(x1)
    # x1 and x2 rise with mu: hi is where x1(mu) = x, lo where x2(mu) = x
    hi = float(np.interp(x, x1[ok], mus[ok])) if x >= x1[ok][0] else float(mus[ok][0])
    lo = 0.0 if x <= x2[0] else float(np.interp(x, x2, mus))
    return lo, hi

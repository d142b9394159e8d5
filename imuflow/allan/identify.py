"""Identification of the five IEEE 952 noise terms Q, N, B, K, R from an Allan deviation.

Model (IEEE Std 952-1997 Annex C; Ma, Zheng & Wu 2007 eq. 7; :mod:`imuflow.allan.model`):

    sigma^2(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2
                 = sum_{n=-2..2} C_n tau^n.

:func:`finish_result` applies both methods below to every axis of a
:class:`~imuflow.allan.deviation.Deviation`, with Greenhall EDFs and chi-square bounds, and
returns the :class:`~imuflow.allan.result.AllanResult` that the offline analysis
(:mod:`imuflow.allan.offline`) and the live monitor (:mod:`imuflow.allan.streaming`) report.

Two methods:

``fit_slope``
    The IEEE slope method: a line of slope -1, -1/2, 0, +1/2, +1 is laid on the log-log
    curve where the curve has that slope and read at tau = sqrt(3) (Q), 1 (N), 3 (K),
    sqrt(2) (R); B is the flat level divided by 0.6648 (the paper's Table 1 factor;
    sqrt(2 ln2 / pi) = 0.6643). The region of a term is the run of taus whose smoothed local
    slope is within ``tol`` of the line's, around its most precise tau; the line is the
    precision-weighted mean of log(sigma / tau^slope) over that run (the tau range reported),
    B the minimum over its run, and the bounds are those of the most precise (B: the
    minimum's) tau (the run's points are correlated). A term
    with no such region is reported not identified, with the line touching the curve's upper
    confidence limit from below as an upper bound (each term lies below the total).

``fit_nnls``
    Weighted non-negative least squares on sigma^2 (the paper fits sigma = sum A_n tau^(n/2);
    fitting the variance keeps the problem linear and the coefficients non-negative, which
    is what the five independent terms require). Weights are 1 / var(sigma^2_i) with
    var = 2 sigma^4 / edf (chi-square), iterated: the noise type at each tau is taken from
    the fitted model's dominant term, the EDF recomputed (Greenhall) and the weights taken
    from the model rather than from the noisy estimate (iteratively reweighted; avoids the
    low bias of data-based weights). Bounds: the estimates at neighbouring taus are
    correlated, so the coefficient covariance is the sandwich (A'WA)^-1 A'W Sigma W A (A'WA)^-1
    with Sigma_ij = rho_ij s_i s_j, rho from the asymptotic spectral formula
    rho_ij ~ int |H_i|^2 |H_j|^2 S^2 df / sqrt(...) for the fitted PSD S (discrete Allan
    transfer function H); each coefficient gets a Satterthwaite EDF 2 C^2 / var(C) and a
    chi-square interval, mapped to the parameter. With the exact covariance of the
    estimates (:mod:`imuflow.allan.covariance`, fully overlapping ADEV of one record) it
    replaces Greenhall's EDF and the asymptotic rho in the weights and the sandwich, is
    taken as known (widened by chi2 / dof only where chi2 exceeds its 95 % point), and
    every term's bounds are the Feldman-Cousins unified interval of its coefficient
    (Feldman & Cousins 1998), the fit redone with the scatter at each end of the interval.
    A term the fit sets to zero is reported as not detected with that interval from the
    fit with the term free: [0, hi] for an estimate near or below zero (without the exact
    covariance: the same interval with the scatter of the fit).

``select_terms``
    The terms the data support: backward elimination by Akaike's information criterion on
    the generalised chi2 (a term stays when it lowers chi2 by more than 2); the bounds
    include the Akaike-weighted spread of each value over the candidate models (Burnham &
    Anderson 2002, eq. 4.9) over the candidates that keep the term (its own presence is in
    its Feldman-Cousins interval). :func:`finish_result` then checks the model against the 95 %
    band of the measured curve (:func:`imuflow.allan.guards.check_model_band`), names each
    region that does not fit and why, and puts the slope read-offs beside the fit with their
    agreement (:func:`agreement`).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy import optimize

from imuflow.allan.confidence import (ONE_SIGMA, alpha_from_model, chi2_interval, chi2_ppf,
                                      edf_for, edf_greenhall, noise_alpha_from_slope, norm_ppf,
                                      t_ppf, unified_interval)
from imuflow.allan.covariance import avar_covariance_basis
from imuflow.allan.guards import check_model_band, check_taus, finding
from imuflow.allan.model import FACTORS, POWERS, TERMS, sampled_flicker_psd
from imuflow.allan.result import AXES, TERM_UNITS, AllanResult, AxisResult, NoiseTerm, sensor_of
from imuflow.units import DEG

__all__ = ["B_FACTOR_SLOPE", "AIC_PENALTY", "fit_slope", "fit_nnls", "select_terms",
           "agreement", "generalised_chi2", "avar_correlation", "mixed_edf_ratio", "finish_result", "edf_segmented"]

B_FACTOR_SLOPE = 0.6648
"""Flat-level factor of the slope method (the paper's Table 1)."""

_SLOPES = {"Q": -1.0, "N": -0.5, "B": 0.0, "K": 0.5, "R": 1.0}
_READ_AT = {"Q": math.sqrt(3.0), "N": 1.0, "K": 3.0, "R": math.sqrt(2.0)}


# ---------------------------------------------------------------------------------------
# slope method


def fit_slope(taus, dev, lo=None, hi=None, *, sensor="gyro", tol=0.1, tol_b=0.1):
    """IEEE 952 slope-method read-off of Q, N, B, K, R.

    Parameters
    ----------
    taus : ndarray (k,)
        Cluster times, s.
    dev : ndarray (k,)
        Allan deviation, rad/s or m/s^2.
    lo, hi : ndarray (k,), optional
        Confidence bounds of ``dev``; without them the bounds equal the value.
    sensor : {"gyro", "accel"}
        Sets the units.
    tol, tol_b : float
        Largest difference between the local (3-point smoothed) slope and the line's slope
        for a tau to belong to the term's region (tol_b for the flat B region).

    Returns
    -------
    dict[str, NoiseTerm]
    """
    taus = np.asarray(taus, dtype=np.float64)
    dev = np.asarray(dev, dtype=np.float64)
    lo = dev if lo is None else np.asarray(lo, dtype=np.float64)
    hi = dev if hi is None else np.asarray(hi, dtype=np.float64)
    units = TERM_UNITS[sensor]
    ok = np.isfinite(dev) & (dev > 0)
    out = {}
    if ok.sum() < 2:
        for t in TERMS:
            out[t] = NoiseTerm(t, math.nan, math.nan, math.nan, units[t], math.nan, math.nan,
                               "slope", False, "fewer than two usable taus")
        return out
    tk, dk, lk, hk = taus[ok], dev[ok], lo[ok], hi[ok]
    lt = np.log(tk)
    local = np.gradient(np.log(dk), lt)
    if local.size >= 3:
        pad = np.concatenate([local[:1], local, local[-1:]])
        local = (pad[:-2] + pad[1:-1] + pad[2:]) / 3.0
    # weight of each tau: inverse variance of log(sigma) from its interval
    width = np.log(np.where(np.isfinite(hk) & (hk > lk) & (lk > 0), hk / lk, np.nan))
    w = np.where(np.isfinite(width) & (width > 0), 1.0 / np.maximum(width, 1e-12) ** 2, 1.0)
    for t in TERMS:
        s = _SLOPES[t]
        scale = 1.0 / B_FACTOR_SLOPE if t == "B" else _READ_AT[t] ** s
        # sigma = coef * tau^s, read at tau_r: the parameter is sigma_term(tau_r) for
        # Q (sqrt3 Q / T at T = sqrt3), N, K (K sqrt(T/3) at T = 3), R (R T / sqrt2 at sqrt2)
        line = np.log(dk) - s * lt
        tol_t = tol_b if t == "B" else tol
        cand = np.abs(local - s) <= tol_t
        if t == "B" and not cand.any():
            i = _clear_minimum(dk, hk)
            if i is not None:
                # no run within tol of flat, but a clear minimum (both sides rise above its
                # upper bound): IEEE 952 C.1.3 reads B at the bottom of the curve
                near = np.abs(local - s) <= 0.25
                a = b = i
                while a > 0 and near[a - 1]:
                    a -= 1
                while b < near.size - 1 and near[b + 1]:
                    b += 1
                value = dk[i] * scale
                out[t] = NoiseTerm(t, value, value * lk[i] / dk[i], value * hk[i] / dk[i],
                                   units[t], float(tk[a]), float(tk[b]), "slope", True,
                                   f"read at the curve's minimum, tau = {tk[i]:g} s (no run "
                                   f"of slope within {tol_t:g} of 0)")
                continue
        if cand.any():
            # the run of taus with this slope around its most precise point; a fixed-slope
            # line fitted to it (weighted mean of log(sigma / tau^s))
            best = int(np.flatnonzero(cand)[np.argmax(w[cand])])
            a = best
            while a > 0 and cand[a - 1]:
                a -= 1
            b = best
            while b < cand.size - 1 and cand[b + 1]:
                b += 1
            sl = slice(a, b + 1)
            if t == "B":
                # the flat minimum (IEEE 952 C.1.3), with the bounds of that tau
                best = a + int(np.argmin(dk[sl]))
                value = dk[best] * scale
            else:
                value = math.exp(np.sum(w[sl] * line[sl]) / np.sum(w[sl])) * scale
            # bounds of the most precise point (the points of the run are correlated)
            rel_lo, rel_hi = lk[best] / dk[best], hk[best] / dk[best]
            out[t] = NoiseTerm(t, value, value * rel_lo, value * rel_hi, units[t],
                               float(tk[a]), float(tk[b]), "slope", True, "")
        else:
            # no such region: the line touching the curve's upper limit from below is an
            # upper bound of the term
            upper = np.where(np.isfinite(hk), hk, dk) / tk ** s
            i = int(np.argmin(upper))
            value = dk[i] / tk[i] ** s * scale
            out[t] = NoiseTerm(
                t, value, 0.0, hk[i] / tk[i] ** s * scale, units[t], float(tk[i]),
                float(tk[i]), "slope", False,
                f"no region of slope {s:+g} (closest local slope {local[i]:+.2f}); value and "
                "hi are upper bounds")
    return out


def _clear_minimum(dev, hi):
    """Index of an interior minimum of ``dev`` that both sides rise above the minimum's
    upper bound ``hi``, or None."""
    if dev.size < 3:
        return None
    i = int(np.argmin(dev))
    if i == 0 or i == dev.size - 1 or not np.isfinite(hi[i]):
        return None
    if np.max(dev[:i]) > hi[i] and np.max(dev[i + 1:]) > hi[i]:
        return i
    return None


# ---------------------------------------------------------------------------------------
# spectral correlation of Allan variance estimates


_PSD_CACHE: dict = {}
_PSD_CACHE_SIZE = 32


def _psd_terms(f, fs_hz):
    """One-sided rate PSD of each term per unit coefficient C_n, shape (5, nf); read-only.

    Cached per grid (the fits call it with a few grids many times; the averaged flicker's
    Hurwitz zeta is ~1 ms per thousand frequencies, a live monitor's update many of them).
    """
    f = np.asarray(f, dtype=np.float64)
    key = (float(fs_hz), f.size, hash(f.tobytes()))
    hit = _PSD_CACHE.get(key)
    if hit is not None and np.array_equal(hit[0], f):
        return hit[1]
    g = _psd_terms_of(f, fs_hz)
    g.setflags(write=False)
    if len(_PSD_CACHE) >= _PSD_CACHE_SIZE:
        _PSD_CACHE.clear()
    _PSD_CACHE[key] = (f.copy(), g)
    return g


def _psd_terms_of(f, fs_hz):
    tau0 = 1.0 / fs_hz
    g = np.empty((5, f.size))
    # white angle of variance Q^2 per sample, differenced: avar = 3 Q^2 / tau^2
    g[0] = 2.0 * tau0 * (2.0 * np.sin(np.pi * f * tau0) / tau0) ** 2 / 3.0
    g[1] = 2.0                                          # N^2 / tau
    # flicker averaged over each sample interval: avar = 2 ln2 B^2 / pi at every m
    g[2] = sampled_flicker_psd(f, fs_hz) / FACTORS[2]
    g[3] = (1.0 / (2.0 * np.pi ** 2 * f ** 2)) * 3.0    # K^2 tau / 3
    g[4] = 0.0                                          # ramp: deterministic
    return g


def avar_correlation(m, fs_hz, coeffs, span):
    """Correlation matrix of Allan variance estimates at averaging factors ``m``.

    rho_ij = sqrt(min(L_i, L_j) / max(L_i, L_j)) * I_ij / sqrt(I_ii I_jj),
    I_ij = int_0^{fs/2} |H_i|^2 |H_j|^2 G(f)^2 df, with the discrete Allan transfer function
    |H_m(f)|^2 = 2 sin^4(pi f m tau0) / (m sin(pi f tau0))^2 and G the one-sided rate PSD of
    the model ``coeffs``. Asymptotic (many terms) form of the covariance of two overlapping
    quadratic estimators; sin^4 is replaced by its mean 3/8 beyond 12 periods.

    Parameters
    ----------
    m : ndarray (k,) int
    fs_hz : float
    coeffs : ndarray (5,)
        C_n of the model.
    span : ndarray (k,)
        Samples spanned by each estimator (N - d m).

    Returns
    -------
    rho : ndarray (k, k)
    """
    f, sqrt_f, h2 = _correlation_kernel(tuple(np.asarray(m, dtype=np.float64).tolist()),
                                        float(fs_hz))
    g = np.asarray(coeffs, dtype=np.float64) @ _psd_terms(f, fs_hz)
    w = h2 * (g * sqrt_f)[None, :]  # f from d(ln f); split between the two factors
    integ = w @ w.T
    d = np.sqrt(np.diag(integ))
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = integ / np.outer(d, d)
    span = np.asarray(span, dtype=np.float64)
    rho *= np.sqrt(np.minimum.outer(span, span) / np.maximum.outer(span, span))
    rho[~np.isfinite(rho)] = 0.0
    np.fill_diagonal(rho, 1.0)
    return rho


def _allan_transfer(m, fs_hz, n_freq):
    """Log-spaced frequencies f (``n_freq``, from 1e-3 / (max m tau0) to fs / 2) and the
    discrete Allan transfer function |H_m(f)|^2 = 2 sin^4(pi f m tau0) / (m sin(pi f tau0))^2
    (k, n_freq), sin^4 replaced by its mean 3/8 beyond 12 periods."""
    m = np.asarray(m, dtype=np.float64)
    tau0 = 1.0 / fs_hz
    f = np.geomspace(1e-3 / (m.max() * tau0), 0.5 * fs_hz, n_freq)
    x = np.pi * f[None, :] * m[:, None] * tau0
    s4 = np.where(x > 12 * np.pi, 0.375, np.sin(x) ** 4)
    return f, 2.0 * s4 / (m[:, None] * np.sin(np.pi * f * tau0)[None, :]) ** 2


@lru_cache(maxsize=64)
def _correlation_kernel(m, fs_hz):
    """The grid f (6000 points), sqrt(f) and |H_m(f)|^2 (k, 6000) of :func:`avar_correlation`
    for the averaging factors ``m`` (tuple), cached (read-only): they do not depend on the
    model, which every refit of a record changes."""
    f, h2 = _allan_transfer(m, fs_hz, 6000)
    for a in (f, h2):
        a.setflags(write=False)
    sqrt_f = np.sqrt(f)
    sqrt_f.setflags(write=False)
    return f, sqrt_f, h2


@lru_cache(maxsize=64)
def _allan_kernels(m, fs_hz):
    """Frequencies (log-spaced) and the quadrature weights of int |H_m|^2 G df and
    int |H_m|^4 G^2 df for the averaging factors ``m`` (tuple), cached: the same grid serves
    every refit of a record."""
    f, h2 = _allan_transfer(m, fs_hz, 3000)
    lf = np.log(f)
    w = np.empty_like(lf)                              # trapezoid weights in ln f
    d = np.diff(lf)
    w[0], w[-1] = d[0] / 2.0, d[-1] / 2.0
    w[1:-1] = (d[:-1] + d[1:]) / 2.0
    fw = f * w
    return f, h2 * fw[None, :], h2 ** 2 * fw[None, :]


def mixed_edf_ratio(m, fs_hz, coeffs):
    """EDF of a mix of noise terms over the EDF of its dominant term alone, per tau.

    Greenhall's EDF is for one power law; where two terms share the variance (around every
    crossover) the estimate scatters less than either alone would suggest. With the
    asymptotic spectral form of the estimator's variance, var(s^2) ~ int |H|^4 G^2 df, the
    EDF ratio is Q(G) / Q(G_dom), Q(G) = (int |H|^2 G df)^2 / int |H|^4 G^2 df, for the
    model's one-sided rate PSD G and that of its dominant term G_dom (discrete Allan
    transfer function H as in :func:`avar_correlation`); 1 where the dominant term is the
    deterministic ramp.

    Parameters
    ----------
    m : ndarray (k,)
        Averaging factors.
    fs_hz : float
    coeffs : ndarray (5,)
        C_n of the model.

    Returns
    -------
    ratio : ndarray (k,), clipped to [0.5, 10]
    """
    m = np.asarray(m, dtype=np.float64)
    c = np.asarray(coeffs, dtype=np.float64)
    f, k1, k2 = _allan_kernels(tuple(m.tolist()), float(fs_hz))
    g = _psd_terms(f, fs_hz) * c[:, None]               # (5, nf)
    g_full = g.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        q_full = (k1 @ g_full) ** 2 / (k2 @ g_full ** 2)
        q_term = (k1 @ g.T) ** 2 / (k2 @ (g ** 2).T)    # (k, 5)
    contrib = c[None, :] * (m[:, None] / fs_hz) ** POWERS[None, :]
    dom = np.argmax(contrib, axis=1)
    ratio = q_full / q_term[np.arange(m.size), dom]
    ratio = np.where(np.isfinite(ratio) & (dom != 4), ratio, 1.0)
    return np.clip(ratio, 0.5, 10.0)


# ---------------------------------------------------------------------------------------
# weighted NNLS


def generalised_chi2(resid, Sigma):
    """r' Sigma^-1 r for residuals ``resid`` of correlated estimates with covariance
    ``Sigma`` (pseudo-inverse: neighbouring octaves are strongly correlated)."""
    if resid.size == 0:
        return 0.0
    return float(resid @ np.linalg.pinv(Sigma, rcond=1e-10, hermitian=True) @ resid)


def _nnls_weighted(A, a, sd):
    w = 1.0 / sd
    Aw = A * w[:, None]
    scale = np.linalg.norm(Aw, axis=0)
    scale[scale == 0] = 1.0
    x, _ = optimize.nnls(Aw / scale, a * w, maxiter=50 * A.shape[1])
    return x / scale


_BIRGE_MIN_DOF = 8
_BIRGE_FLOOR = 0.5


def _sandwich(A, sd, Sigma, cols):
    """Covariance of the WLS coefficients on columns ``cols``."""
    Ac = A[:, cols]
    W = 1.0 / sd ** 2
    AtW = Ac.T * W[None, :]
    try:
        inv = np.linalg.inv(AtW @ Ac)
    except np.linalg.LinAlgError:
        inv = np.linalg.pinv(AtW @ Ac)
    B = inv @ AtW
    return B @ Sigma @ B.T, B


def _unified_edges(j, cols, c, a, A, cov_idx, scale, confidence, iterations=20,
                   profile_passes=10):
    """Feldman-Cousins interval (lo, hi) of coefficient ``j`` with the scatter of the
    estimates taken where the coefficient is at each end (Neyman: a value's acceptance
    interval is made with the law at that value; the covariance of Allan variances grows
    with the terms).

    At each trial value the other coefficients of ``cols`` are profiled: refitted (weighted
    NNLS, reweighted until they move by less than 1e-4 of themselves, at most
    ``profile_passes`` times) to the data with c_j held there, so that the law is taken at
    the model the data allow with that value (the profile construction of a Neyman belt
    with nuisance parameters; K. Cranmer, "Frequentist hypothesis testing with background
    uncertainty", PHYSTAT 2003). Held at their fit with c_j's own estimate, they put the
    covariance of a trial ramp on top of a random walk that had taken part of the ramp
    already: the 7 h five-term R's bounds covered 78 % of 200 seeds, 73 % profiled
    (benchmarks/RESULTS.md "Allan bounds coverage"). The estimate at each trial is the WLS
    fit with columns ``cols`` and the weights and covariance of that model (``cov_idx(c)``:
    the exact covariance of the fitted taus' estimates for the coefficients ``c``, times
    ``scale``). Returns (lo, hi, converged)."""
    pos = int(np.flatnonzero(cols == j)[0])
    others = cols[cols != j]

    def cov_at(c_t):
        S_t = cov_idx(c_t) * scale
        d = np.diag(S_t)
        if not (np.all(np.isfinite(S_t)) and np.all(d > 0)):
            return None
        return S_t

    def at(mu):
        c_t = c.copy()
        c_t[j] = mu
        S_t = cov_at(c_t)
        for _ in range(profile_passes if others.size else 0):
            if S_t is None:
                return None
            was = c_t[others].copy()
            c_t[others] = _nnls_weighted(A[:, others], a - mu * A[:, j], np.sqrt(np.diag(S_t)))
            S_t = cov_at(c_t)
            if np.all(np.abs(c_t[others] - was) <= 1e-4 * np.abs(c_t[others])):
                break
        if S_t is None:
            return None
        V, B = _sandwich(A, np.sqrt(np.diag(S_t)), S_t, cols)
        return float((B @ a)[pos]), math.sqrt(max(V[pos, pos], 0.0))

    first = at(max(c[j], 0.0))
    if first is None or not first[1] > 0:
        v = max(c[j], 0.0)
        return v, v, False
    edges, ok = [], True
    for side in (0, 1):
        cf, sf = first
        mu = unified_interval(cf / sf, confidence)[side] * sf
        done = False
        for _ in range(iterations):
            got = at(mu)
            if got is None or not got[1] > 0:
                break
            cf, sf = got
            new = unified_interval(cf / sf, confidence)[side] * sf
            if abs(new - mu) <= 1e-4 * max(abs(new), sf):
                mu, done = new, True
                break
            mu = new
        ok &= done
        edges.append(max(0.0, mu))
    return edges[0], edges[1], ok


def fit_nnls(taus, dev, edf, *, m=None, fs_hz=None, n_samples=None, order=2, sensor="gyro",
             confidence=ONE_SIGMA, terms=TERMS, tau_range=None, edf_func=None, iterations=3,
             correlated=True, drop=(), drop_note="", avar_cov=None, bounds=True):
    """Weighted non-negative least-squares fit of the five-term model.

    Parameters
    ----------
    taus : ndarray (k,)
        Cluster times, s.
    dev : ndarray (k,)
        Allan deviation, rad/s or m/s^2.
    edf : ndarray (k,)
        Equivalent degrees of freedom of ``dev`` (first-pass weights).
    m : ndarray (k,), optional
        Averaging factors (default ``round(taus * fs_hz)``); with ``fs_hz`` and
        ``n_samples`` they enable the correlation-aware bounds.
    fs_hz : float, optional
        Sample rate, Hz.
    n_samples : int, optional
        Record length, samples.
    order : int
        Difference order of the deviation (2: Allan).
    sensor : {"gyro", "accel"}
    confidence : float
        Two-sided level of the bounds.
    terms : sequence of str
        Terms allowed in the model (others fixed at zero).
    tau_range : (float, float), optional
        Only taus inside are fitted, s.
    edf_func : callable, optional
        ``edf_func(alpha) -> edf (k,)`` for the analysed taus; when given, the noise type is
        re-identified from the model and the EDF recomputed at each iteration.
    iterations : int
        Reweighting iterations.
    correlated : bool
        Use the tau-tau correlation for the bounds (needs ``fs_hz`` and ``n_samples``).
    drop : sequence of str
        Terms of ``terms`` held at zero in the fit (not supported by the data, see
        :func:`select_terms`): reported not detected with a one-sided upper bound.
    drop_note : str
        Note of the dropped terms.
    avar_cov : callable, optional
        ``avar_cov(coeffs) -> (k, k)`` covariance of the Allan variance estimates at every
        tau of ``taus`` for the model ``coeffs`` (the exact finite-record covariance of a
        mixture, :func:`imuflow.allan.covariance.avar_covariance`; an object with
        ``block(idx)``, as :class:`ExactAvarCov`, gives the fitted taus' rows and columns
        directly). When given it sets the
        weights (instead of Greenhall's EDF of the dominant term) and the tau-tau covariance
        of the bounds, whatever ``correlated``, and every term's bounds are the
        Feldman-Cousins interval of its coefficient with the scatter at each end.
    bounds : bool
        False: the coefficients only (the terms' bounds are NaN), for the selection's trials.

    Returns
    -------
    terms_out : dict[str, NoiseTerm]
    info : dict
        "coeffs" (C_n), "edf" (final per tau), "alpha", "used" (mask), "cov", "birge",
        "tau_range", and for :func:`select_terms` "chi2" (generalised, with the tau-tau
        correlation), "Sigma" (covariance of the fitted sigma^2) and "idx" (fitted taus).
    """
    taus = np.asarray(taus, dtype=np.float64)
    dev = np.asarray(dev, dtype=np.float64)
    edf = np.asarray(edf, dtype=np.float64)
    units = TERM_UNITS[sensor]
    for t in terms:
        if t not in TERMS:
            raise ValueError(f"terms must be a subset of {TERMS}; got {t!r}")
    use = np.isfinite(dev) & (dev > 0) & np.isfinite(edf) & (edf > 0)
    if tau_range is not None:
        use &= (taus >= tau_range[0] * (1 - 1e-9)) & (taus <= tau_range[1] * (1 + 1e-9))
    allowed = np.array([t in terms for t in TERMS])
    free = allowed & np.array([t not in drop for t in TERMS])

    def empty(note):
        out = {t: NoiseTerm(t, math.nan, math.nan, math.nan, units[t], math.nan, math.nan,
                            "nnls", False, note) for t in TERMS}
        return out, {"coeffs": np.zeros(5), "edf": edf, "alpha": None, "used": use,
                     "cov": None}

    if use.sum() < 2:
        return empty("fewer than two usable taus")
    idx = np.flatnonzero(use)
    tu, a = taus[idx], dev[idx] ** 2
    cov_idx = None          # coeffs -> the exact covariance at the fitted taus
    if avar_cov is not None:
        block = getattr(avar_cov, "block", None)
        cov_idx = block(idx) if block is not None else (lambda cc: avar_cov(cc)[np.ix_(idx, idx)])
    A_all = tu[:, None] ** POWERS[None, :]
    A = A_all.copy()
    A[:, ~free] = 0.0
    e = edf[idx].copy()
    sd = a * np.sqrt(2.0 / e)
    c = np.zeros(5)
    alpha = None
    full_edf = edf.copy()
    for it in range(max(1, iterations)):
        c = _nnls_weighted(A, a, sd)
        model = A @ c
        if not np.any(model > 0):
            return empty("the fit found no noise (constant signal?)")
        if cov_idx is not None:
            var = np.diag(cov_idx(c))
            if np.all(np.isfinite(var) & (var > 0)):
                sd = np.sqrt(var)
                continue
        if edf_func is not None:
            alpha = alpha_from_model(taus, c)
            full_edf = np.asarray(edf_func(alpha), dtype=np.float64)
            if fs_hz is not None:
                mm_all = np.round(taus * fs_hz) if m is None else np.asarray(m, np.float64)
                ok_m = np.isfinite(mm_all) & (mm_all >= 1)
                full_edf[ok_m] *= mixed_edf_ratio(mm_all[ok_m], fs_hz, c)
            e = full_edf[idx]
            bad = ~(np.isfinite(e) & (e > 0))
            e[bad] = edf[idx][bad]
        sd = np.maximum(model, 1e-300) * np.sqrt(2.0 / e)
    c = _nnls_weighted(A, a, sd)
    model = A @ c

    k = idx.size
    Sigma = None
    exact = False
    if avar_cov is not None:
        # the exact covariance of the estimates for the fitted mixture (the weights sd of
        # the fit stay those it was made with: the sandwich needs them)
        S_fit = cov_idx(c)
        if np.all(np.isfinite(S_fit)) and np.all(np.diag(S_fit) > 0):
            Sigma = S_fit
            exact = True
            full_edf = np.full(taus.shape, np.nan)
            full_edf[idx] = 2.0 * model ** 2 / np.diag(Sigma)
    if Sigma is None and correlated and fs_hz is not None and n_samples is not None:
        mm = np.round(tu * fs_hz) if m is None else np.asarray(m, dtype=np.float64)[idx]
        span = np.maximum(1.0, n_samples + 1 - order * mm)
        rho = avar_correlation(mm, fs_hz, c, span)
        Sigma = rho * np.outer(sd, sd)
    elif Sigma is None:
        Sigma = np.diag(sd ** 2)
    active = np.flatnonzero((c > 0) & free)
    resid = a - model
    dof = k - active.size
    birge = 1.0
    chi2 = generalised_chi2(resid, Sigma)
    if exact:
        # the covariance is known (exact for the fitted model), not estimated: the bounds
        # take it as it is (scipy's absolute_sigma), widened by the reduced chi-square only
        # where the model misses the data beyond their scatter (chi2 above its 95 % point)
        if dof > 0 and chi2 > chi2_ppf(0.95, dof):
            birge = chi2 / dof
    elif dof > 0:
        # the asymptotic covariance scaled by the reduced chi-square (Birge ratio; as
        # scipy's curve_fit without absolute_sigma): widens every bound where the model
        # misses the data by more than their errors allow, and narrows them where the
        # asymptotic tau-tau covariance is larger than the scatter shows; with few degrees
        # of freedom the ratio is too noisy to narrow by
        birge = chi2 / dof if dof >= _BIRGE_MIN_DOF else max(1.0, chi2 / dof)
        birge = max(birge, _BIRGE_FLOOR)
    if dof >= _BIRGE_MIN_DOF and not exact:
        # a covariance scaled by an estimated chi2 / dof has Student-t, not normal, tails
        # with dof degrees of freedom: the bounds at the two-sided level take t's quantile
        qt = (1.0 + confidence) / 2.0
        birge *= (t_ppf(qt, dof) / norm_ppf(qt)) ** 2
    Sigma_b = Sigma * birge
    cov = np.full((5, 5), np.nan)
    if active.size:
        V, _ = _sandwich(A, sd, Sigma_b, active)
        cov[np.ix_(active, active)] = V
    lo_q = (1.0 - confidence) / 2.0
    hi_q = (1.0 + confidence) / 2.0
    info = {"coeffs": c, "edf": full_edf, "alpha": alpha, "used": use, "cov": cov,
            "birge": birge, "tau_range": (float(tu[0]), float(tu[-1])), "chi2": chi2,
            "Sigma": Sigma, "idx": idx, "n_free": int(active.size)}
    if not bounds:
        return empty("bounds not computed")[0], info

    contrib = c[None, :] * tu[:, None] ** POWERS[None, :]
    dominant = np.argmax(contrib, axis=1)
    out = {}
    for j, t in enumerate(TERMS):
        if not allowed[j]:
            out[t] = NoiseTerm(t, 0.0, 0.0, 0.0, units[t], math.nan, math.nan, "nnls", False,
                               "excluded from the model")
            continue
        where = np.flatnonzero(dominant == j)
        note = ""
        if where.size == 0:
            frac = contrib[:, j] / np.maximum(model, 1e-300)
            where = np.flatnonzero(frac >= 0.1)
            note = "never the dominant term"
        if where.size == 0:
            tmin, tmax = float(tu[0]), float(tu[-1])
        else:
            tmin, tmax = float(tu[where[0]]), float(tu[where[-1]])
        f = FACTORS[j]
        if c[j] > 0 and exact:
            c_lo, c_hi, ok = _unified_edges(j, active, c, a, A_all, cov_idx, birge, confidence)
            if not ok:
                note = (note + "; " if note else "") + "poorly determined"
            out[t] = NoiseTerm(t, math.sqrt(c[j] / f), math.sqrt(c_lo / f),
                               math.sqrt(c_hi / f), units[t], tmin, tmax, "nnls", True, note)
        elif c[j] > 0:
            var = cov[j, j]
            nu = 2.0 * c[j] ** 2 / var if var > 0 else math.inf
            if not math.isfinite(nu):
                c_lo = c_hi = c[j]
            elif nu >= 2.0:
                c_lo = nu * c[j] / chi2_ppf(hi_q, nu)
                c_hi = nu * c[j] / chi2_ppf(lo_q, nu)
            else:
                # poorly determined: the chi-square law with nu < 2 is all tail; use the
                # normal interval, clipped at zero
                zz = norm_ppf(hi_q) * math.sqrt(var)
                c_lo, c_hi = max(0.0, c[j] - zz), c[j] + zz
                note = (note + "; " if note else "") + "poorly determined"
            out[t] = NoiseTerm(t, math.sqrt(c[j] / f), math.sqrt(c_lo / f),
                               math.sqrt(c_hi / f), units[t], tmin, tmax, "nnls", True, note)
        else:
            # not detected: the Feldman-Cousins interval of the coefficient from the fit
            # with the term free; it covers at ``confidence`` whatever the true value,
            # though the same data decided "not detected" (no flip-flopping, FC section II)
            cols = np.union1d(active, [j]).astype(int)
            if exact:
                low, up, _ = _unified_edges(j, cols, c, a, A_all, cov_idx, birge, confidence)
            else:
                V, B = _sandwich(A_all, sd, Sigma_b, cols)
                pos = int(np.flatnonzero(cols == j)[0])
                c_free = float((B @ a)[pos])
                s_free = math.sqrt(max(V[pos, pos], 0.0))
                if s_free > 0:
                    low, up = (v * s_free for v in unified_interval(c_free / s_free,
                                                                    confidence))
                else:
                    low, up = 0.0, max(0.0, c_free)
            why = drop_note if t in drop and drop_note else "not detected"
            out[t] = NoiseTerm(t, 0.0, math.sqrt(min(low, up) / f), math.sqrt(up / f), units[t],
                               float(tu[0]), float(tu[-1]), "nnls", False,
                               f"{why}; [lo, hi] is the Feldman-Cousins interval (hi an "
                               "upper limit)")
    return out, info


# ---------------------------------------------------------------------------------------
# which terms the data support


AIC_PENALTY = 2.0
"""Akaike's penalty per free coefficient: a term stays when it lowers the generalised chi2
by more than 2, i.e. when its coefficient exceeds about 1.4 times its own standard error."""


def select_terms(taus, dev, edf, *, terms=TERMS, penalty=AIC_PENALTY, **kw):
    """The terms the data support, by Akaike's information criterion (backward elimination).

    Every term of ``terms`` the full fit keeps is removed in turn; the removal that lowers
    AIC = chi2 + ``penalty`` x (free coefficients) most is made, and so on until no removal
    lowers it (Akaike 1974; Burnham & Anderson 2002, ch. 2). chi2 is generalised: the
    residual of sigma^2 weighed by the inverse covariance of the estimates (tau-tau
    correlation of :func:`avar_correlation`) of the full model, the same matrix for every
    candidate so that their chi2 compare.

    Parameters
    ----------
    taus, dev, edf : ndarray (k,)
        As :func:`fit_nnls`.
    terms : sequence of str
        Terms allowed.
    penalty : float
        Information-criterion penalty per coefficient (2: AIC).
    **kw
        Passed to :func:`fit_nnls` (``m``, ``fs_hz``, ``n_samples``, ``order``, ``sensor``,
        ``confidence``, ``edf_func``).

    Returns
    -------
    terms_out : dict[str, NoiseTerm]
        The fit on the selected terms; a term dropped is not detected, with its
        Feldman-Cousins interval ([0, upper limit] where its estimate is near zero).
    info : dict
        :func:`fit_nnls`'s, plus "selection": {"criterion", "selected", "dropped":
        {term: AIC rise when kept}, "aic": of the selection, "alternatives": [(terms,
        delta AIC, values)] within 2 of the best, "chi2_rise_without": {kept term: chi2
        rise without it}} and "selection_spread": {term: the Akaike-weighted rms of value -
        value over the candidate models that keep the term (0 for a term dropped)}.
    """
    full, info = fit_nnls(taus, dev, edf, terms=terms, **kw)
    c = info["coeffs"]
    if "Sigma" not in info or not np.any(c > 0):
        info["selection"] = {"criterion": "AIC", "selected": [t for t in terms],
                             "dropped": {}, "aic": math.nan, "alternatives": []}
        info["selection_spread"] = {}
        return full, info
    idx = info["idx"]
    Sigma = info["Sigma"]
    a = np.asarray(dev, dtype=np.float64)[idx] ** 2
    A = np.asarray(taus, dtype=np.float64)[idx][:, None] ** POWERS[None, :]
    quick = dict(kw, correlated=False, bounds=False)

    def score(coeffs):
        k = int(np.count_nonzero(coeffs > 0))
        return generalised_chi2(a - A @ coeffs, Sigma) + penalty * k

    def values(coeffs):
        return {t: math.sqrt(coeffs[j] / FACTORS[j]) for j, t in enumerate(TERMS)}

    present = [t for j, t in enumerate(TERMS) if c[j] > 0 and t in terms]
    dropped = [t for t in terms if t not in present]
    best = score(c)
    seen = [(tuple(present), best, values(c))]
    gains = {}
    rise = {}
    while len(present) > 1:
        trials = []
        for t in present:
            _, inf_t = fit_nnls(taus, dev, edf, terms=terms, drop=dropped + [t], **quick)
            sc = score(inf_t["coeffs"])
            kept = tuple(x for x in present if x != t)
            seen.append((kept, sc, values(inf_t["coeffs"])))
            trials.append((sc, t))
        sc, t = min(trials)
        if sc >= best:
            # the terms kept: how much chi2 rises without each (a likelihood-ratio statistic)
            rise = {x: float(s_x - best + penalty) for s_x, x in trials}
            break
        gains[t] = best - sc
        best = sc
        present.remove(t)
        dropped.append(t)
    note = "not supported by the data (AIC, Akaike 1974)"
    if dropped and any(t in terms for t in dropped):
        out, info = fit_nnls(taus, dev, edf, terms=terms, drop=dropped, drop_note=note, **kw)
    else:
        out = full
    chosen = info["coeffs"]
    chosen_v = values(chosen)
    alts = [(list(k), float(sc - best), v) for k, sc, v in seen
            if set(k) != set(present) and sc - best < penalty]
    # the spread over the candidate models by their Akaike weights exp(-delta / 2)
    # (Burnham & Anderson 2002, eq. 4.9: the unconditional variance's selection part)
    delta = np.array([sc - best for _, sc, _ in seen])
    w = np.exp(-0.5 * np.maximum(delta, 0.0))
    w /= w.sum()
    spread = {}
    for t in terms:
        # over the candidates that keep t: whether t itself is there is in its own
        # (Feldman-Cousins) interval; the spread adds how the other terms' selection moves it
        keep = np.array([v[t] > 0 for _, _, v in seen])
        if not chosen_v[t] > 0 or not keep.any():
            spread[t] = 0.0
            continue
        d2 = np.array([(v[t] - chosen_v[t]) ** 2 for _, _, v in seen])
        spread[t] = float(math.sqrt(np.sum(w[keep] * d2[keep]) / np.sum(w[keep])))
    info["selection"] = {"criterion": "AIC", "selected": list(present),
                         "dropped": {t: float(g) for t, g in gains.items()},
                         "aic": float(best), "alternatives": alts,
                         "chi2_rise_without": rise}
    info["selection_spread"] = spread
    return out, info


def _widen(term, spread, confidence):
    """The bounds of ``term`` widened in quadrature by the selection spread ``spread`` (an
    rms, i.e. one sigma: scaled to the two-sided ``confidence`` by the normal quantile)."""
    if not spread > 0:
        return term
    zs = norm_ppf((1.0 + confidence) / 2.0) * spread
    if not term.valid:
        # not detected: [0, hi] is the profile upper limit of the model that keeps the term
        # (fit_nnls), i.e. of the candidate that the spread would add: nothing to widen
        return term
    lo = term.value - math.hypot(term.value - term.lo, zs)
    hi = term.value + math.hypot(term.hi - term.value, zs)
    note = term.note
    if zs > 0.25 * (term.hi - term.lo):
        # say so where it matters: the selection spread is a good part of the interval
        note = (note + "; " if note else "") + \
            f"bounds include a spread of {100 * spread / term.value:.2g} % over the " \
            "candidate models (Akaike weights)"
    return NoiseTerm(term.name, term.value, max(0.0, lo), hi, term.unit, term.tau_min_s,
                     term.tau_max_s, term.method, term.valid, note)


def agreement(terms, slope, taus, model_dev):
    """The fit beside the IEEE 952 slope read-offs, term by term.

    For Q, N, K, R the fitted value is compared with the read-off; for B the read-off is
    the curve's flat level (its minimum / 0.6648), and the fitted model is read the same
    way, at its own minimum over the fitted taus, so that both come from the flat region.

    Returns
    -------
    dict[str, dict]
        {"fit", "slope", "ratio" (fit / slope), "agree" (the two intervals overlap),
        "fit_flat_level" (B only: model minimum / 0.6648)}; None where either is missing.
    """
    out = {}
    for t in TERMS:
        ft, st = terms.get(t), slope.get(t)
        fit_v, fit_lo, fit_hi = (ft.value, ft.lo, ft.hi) if ft is not None and ft.valid \
            else (math.nan, math.nan, math.nan)
        row = {"fit": fit_v}
        if t == "B":
            ok = np.isfinite(model_dev) & (model_dev > 0)
            flat = float(np.min(model_dev[ok])) / B_FACTOR_SLOPE if ok.any() else math.nan
            row["fit_flat_level"] = flat
            if math.isfinite(flat) and ft is not None and ft.value > 0:
                # the model's minimum carries the fit's relative uncertainty of B at most
                rel_lo = ft.lo / ft.value if ft.valid else 1.0
                rel_hi = ft.hi / ft.value if ft.valid else 1.0
                fit_v, fit_lo, fit_hi = flat, flat * rel_lo, flat * rel_hi
            elif math.isfinite(flat):
                fit_v = fit_lo = fit_hi = flat
        if st is not None and st.valid and math.isfinite(fit_v) and fit_v > 0:
            row["slope"] = st.value
            row["ratio"] = fit_v / st.value
            row["agree"] = bool(fit_lo <= st.hi and st.lo <= fit_hi)
        else:
            row["slope"] = st.value if st is not None and st.valid else math.nan
            row["ratio"] = math.nan
            row["agree"] = None
        out[t] = row
    return out


# ---------------------------------------------------------------------------------------
# every axis of a deviation: bounds, the model and the slope read-offs


def edf_segmented(dev, alpha):
    """EDF per tau of a deviation (of a record maybe split into segments), with the record
    length implied by the terms actually summed: Greenhall's (SP 1065 Table 7 for TOTDEV).

    Parameters
    ----------
    dev : Deviation
    alpha : int or (k,) int
        Noise type per tau (:data:`imuflow.allan.confidence.ALPHA_OF_TERM`).
    """
    if dev.kind == "totdev":
        return edf_for(dev, alpha)
    d = dev.order
    m = dev.m.astype(np.int64)
    s = np.maximum(1, dev.stride.astype(np.int64))
    cnt = dev.n_terms.astype(np.int64)
    modified = dev.kind in ("mdev", "tdev")
    if modified:
        n_eq = cnt + 3 * m - 1
    else:
        n_eq = (cnt - 1) * s + d * m + 1
    out = np.full(m.shape, np.nan)
    alpha = np.broadcast_to(np.asarray(alpha), m.shape)
    for i in range(m.size):
        if cnt[i] < 1:
            continue
        out[i] = edf_greenhall(int(alpha[i]), d, int(m[i]), int(n_eq[i]), stride=int(s[i]),
                               modified=modified)[0]
    return out


STRIDED_EXACT_TERMS = 256
"""Terms per cluster length (m / stride) from which a strided overlapping estimator is given
the fully overlapping one's exact covariance: its sum of d_k^2 is a Riemann sum, at step
stride, of the full one, whose lag covariances are smooth on the scale m (N, B, K, R), so
the two covariances differ by O((stride / m)^2); white angle Q, nonzero only at the
breakpoints, is stride times larger in the strided estimate, where (tau >= P / fs) it is
a negligible share of the Allan variance. ``imuflow allan FILE`` uses P = 1024 (the live
monitor too, with Greenhall's EDF: :func:`finish_result` ``strided_exact``)."""


def _exact_avar_cov(dev, mask, strided=False):
    """``coeffs -> (k, k)`` exact covariance of the Allan variance estimates at the taus of
    ``mask`` (NaN elsewhere), for an overlapping ADEV of one contiguous record, fully
    overlapping or (``strided``) strided with at least :data:`STRIDED_EXACT_TERMS` terms per
    cluster length (there the fully overlapping one's); None for any other estimator
    (coarser strides, segmented, modified, Hadamard, total), which keeps Greenhall's EDF and
    the asymptotic tau-tau correlation."""
    m = dev.m.astype(np.int64)
    if dev.kind != "oadev" or not mask.any() or int(dev.meta.get("segments", 1)) != 1:
        return None
    full = dev.n_samples + 1 - 2 * m
    stride = np.maximum(np.asarray(dev.stride, dtype=np.int64), 1)
    fine = (stride == 1) | (strided & (m >= STRIDED_EXACT_TERMS * stride))
    terms = -(-full // stride)                       # ceil(full / stride): every stride-th
    if np.any(~fine[mask]) or np.any(np.abs(dev.n_terms[mask] - terms[mask]) > 1):
        return None
    sel = np.flatnonzero(mask & (full >= 1))
    if sel.size < 2:
        return None
    return ExactAvarCov(avar_covariance_basis(m[sel], full[sel], dev.fs_hz), sel, m.size)


class ExactAvarCov:
    """``coeffs -> (k, k)`` covariance of the Allan variance estimates at the taus ``sel``
    of ``k``, NaN elsewhere: the quadratic form sum_ab C_a C_b S^(ab) of the exact basis
    ``basis`` (5, 5, n, n) of :func:`imuflow.allan.covariance.avar_covariance` (the same
    values, without rebuilding its cache key at every call). :meth:`block` gives a callable
    for the rows and columns of some taus only, as the fits ask for it many times."""

    def __init__(self, basis, sel, k):
        self.sel, self.k = np.asarray(sel), int(k)
        n = self.sel.size
        self._flat = np.asarray(basis).reshape(25, n * n)

    @staticmethod
    def _form(flat, coeffs, n):
        """sum_ab C_a C_b S^(ab) of a flattened basis (25, n * n), as (n, n)."""
        c = np.asarray(coeffs, dtype=np.float64)
        return (np.outer(c, c).ravel() @ flat).reshape(n, n)

    def __call__(self, coeffs):
        out = np.full((self.k, self.k), np.nan)
        out[np.ix_(self.sel, self.sel)] = self._form(self._flat, coeffs, self.sel.size)
        return out

    def block(self, idx):
        """``coeffs -> (len(idx), len(idx))``: the covariance at the taus ``idx`` (NaN
        where one of them has no exact covariance)."""
        idx = np.asarray(idx)
        where = np.searchsorted(self.sel, idx)
        inside = (where < self.sel.size) & (self.sel[np.minimum(where, self.sel.size - 1)] == idx)
        if not inside.all():
            nan = np.full((idx.size, idx.size), np.nan)
            return lambda coeffs: nan.copy()
        n = self.sel.size
        sub = self._flat.reshape(25, n, n)[:, where][:, :, where].reshape(25, -1)
        return lambda coeffs: self._form(sub, coeffs, idx.size)


def finish_result(dev, axes=AXES, *, confidence=ONE_SIGMA, max_rel_error=0.25,
                  fit_tau_range=None, terms=TERMS, warnings=None, static=None,
                  sensor_time_ns=None, strided_exact=False):
    """Bounds and identification for every axis of a deviation.

    Parameters
    ----------
    dev : Deviation
        ADEV (``oadev`` or ``adev``) with ``dev`` of shape (k, n_axes).
    axes : sequence of str
        Axis names (their prefix "gyro"/"accel" sets the units).
    confidence : float
        Two-sided level of all bounds.
    max_rel_error : float
        Taus whose IEEE relative error 1/sqrt(2(N/m-1)) exceeds this are not fitted.
    fit_tau_range : (float, float), optional
        Explicit fit range, s (overrides ``max_rel_error``).
    terms : sequence of str
        Terms in the model.
    warnings : list, optional
        Findings to carry into the result.
    static : bool, optional
    sensor_time_ns : int, optional
    strided_exact : bool
        A strided overlapping estimator (``max_overlap`` P >= :data:`STRIDED_EXACT_TERMS`)
        of one contiguous record gets the exact covariance and the Feldman-Cousins bounds
        of the fully overlapping one (an offline analysis: the basis is computed once per
        record length, about 1 s); False: Greenhall's EDF, as a live monitor whose record
        grows at every update does.

    Returns
    -------
    AllanResult
    """
    findings = list(warnings or [])
    d2 = dev.dev if dev.dev.ndim == 2 else dev.dev[:, None]
    if len(axes) != d2.shape[1]:
        raise ValueError(f"{len(axes)} axis names for {d2.shape[1]} channels")
    tf, reliable = check_taus(dev.n_samples, dev.fs_hz, dev.m, max_rel_error=max_rel_error)
    findings.extend(tf)
    if fit_tau_range is None:
        fit_mask = reliable
    else:
        fit_mask = (dev.taus >= fit_tau_range[0]) & (dev.taus <= fit_tau_range[1])
    rng = (float(dev.taus[fit_mask][0]), float(dev.taus[fit_mask][-1])) if fit_mask.any() \
        else (math.nan, math.nan)
    constant = {w.get("axis") for w in findings if w.get("code") == "constant_signal"}
    memo = {}

    def edf_of(alpha):
        # the selection refits ask for the same noise types again and again
        key = np.asarray(alpha).tobytes()
        if key not in memo:
            memo[key] = edf_segmented(dev, alpha)
        return memo[key].copy()
    avar_cov = _exact_avar_cov(dev, fit_mask, strided_exact)
    results = []
    for j, name in enumerate(axes):
        sensor = sensor_of(name)
        y = d2[:, j]
        ax_warn = []
        alpha0 = noise_alpha_from_slope(dev.taus, y, dev.order)
        edf0 = edf_segmented(dev, alpha0)
        good = np.isfinite(y) & (y > 0)
        if good.sum() < 2 or not fit_mask.any():
            ax_warn.append("fewer than two usable cluster times: no model")
        if name in constant:
            # a constant channel leaves only rounding in the deviation: nothing to fit
            good[:] = False
            ax_warn.append("constant signal: no model")
        use = fit_mask & good
        terms_out, info = select_terms(
            np.where(use, dev.taus, np.nan), np.where(use, y, np.nan), edf0, m=dev.m,
            fs_hz=dev.fs_hz, n_samples=dev.n_samples, order=dev.order, sensor=sensor,
            confidence=confidence, terms=terms,
            edf_func=edf_of, avar_cov=avar_cov)
        spread = info.get("selection_spread", {})
        terms_out = {t: _widen(v, spread.get(t, 0.0), confidence)
                     for t, v in terms_out.items()}
        coeffs = info["coeffs"]
        if np.any(coeffs > 0):
            alpha = alpha_from_model(dev.taus, coeffs)
            edf = edf_segmented(dev, alpha) * mixed_edf_ratio(dev.m, dev.fs_hz, coeffs)
        else:
            edf = edf0
        lo, hi = chi2_interval(y, edf, confidence)
        slope = fit_slope(dev.taus[use], y[use], lo[use], hi[use], sensor=sensor)
        model = np.sqrt(np.maximum(coeffs[None, :] * dev.taus[:, None] ** POWERS[None, :],
                                   0.0).sum(axis=1))
        band, misfit = ({"confidence": None, "inside_fraction": math.nan, "inside": [],
                         "regions": []}, [])
        if np.any(coeffs > 0):
            band, misfit = check_model_band(dev.taus, y, model, edf, use, axis=name)
        findings.extend(misfit)
        ax_warn.extend(f["message"] for f in misfit)
        r = terms_out["R"]
        named = any(f.get("code") == "drift_ramp" and f.get("axis") == name for f in findings)
        # AIC keeps a term that lowers chi2 by 2 (a chance of about 8 % for an absent term
        # with a positive coefficient); a named drift is a claim about the record: the ramp
        # must also pass the likelihood-ratio test at 95 % (chi2 rise 3.84 without it)
        rise_r = info.get("selection", {}).get("chi2_rise_without", {}).get("R", math.inf)
        if r.valid and r.value > 0 and not named and rise_r >= chi2_ppf(0.95, 1):
            # a rate ramp in a static record is a drift (temperature, warm-up), not noise
            per_h, unit = (r.value * 3600.0 * 3600.0 / DEG, "deg/h") if sensor == "gyro" \
                else (r.value * 3600.0, "m/s^2")
            msg = (f"{name}: drift ramp of {per_h:.3g} {unit} per h (R = {r.value:.3g} "
                   f"{r.unit}): a deterministic drift (temperature?), not a noise term; "
                   "detrend the record before reading K")
            findings.append(finding("drift_ramp", "warning", msg, axis=name, rate_ramp=r.value))
            ax_warn.append(msg)
        sel = info.get("selection", {})
        results.append(AxisResult(axis=name, sensor=sensor, taus=dev.taus.copy(), adev=y.copy(),
                                  lo=lo, hi=hi, edf=edf, n_terms=dev.n_terms.copy(),
                                  terms=terms_out, slope=slope, confidence=confidence,
                                  fit_tau_range=rng, warnings=ax_warn, selection=sel,
                                  band=band,
                                  agreement=agreement(terms_out, slope, dev.taus[use],
                                                      model[use])))
    return AllanResult(axes=results, fs_hz=dev.fs_hz, n_samples=dev.n_samples, kind=dev.kind,
                       max_overlap=dev.meta.get("max_overlap"), confidence=confidence,
                       static=static, warnings=findings, sensor_time_ns=sensor_time_ns,
                       segments=int(dev.meta.get("segments", 1)))

"""Covariance of overlapping Allan variance estimates (imuflow.allan.covariance) and the
Feldman-Cousins interval of a term not detected: against the dense quadratic-form formula
2 tr(A_i S A_j S) + 4 mu' A_i S A_j mu, a direct sum over every lag, Monte Carlo records, and
the closed forms of the unified interval."""

import math

import numpy as np
import pytest
from scipy import stats

from imuflow.allan import deviation as D
from imuflow.allan.confidence import unified_interval
from imuflow.allan.covariance import avar_covariance
from imuflow.allan.identify import finish_result

FS = 100.0
DT = 1.0 / FS


def _oadev_matrices(n, ms):
    """A_i with s^2_i = y' A_i y for the fully overlapping ADEV of n rate samples (x the
    running sum of y dt with a leading zero, SP 1065 eq. 11), built term by term."""
    P = np.vstack([np.zeros(n), np.tril(np.ones((n, n)))]) * DT
    out = []
    for m in ms:
        M = n + 1 - 2 * m
        Dm = np.zeros((M, n + 1))
        k = np.arange(M)
        Dm[k, k] += 1.0
        Dm[k, k + m] -= 2.0
        Dm[k, k + 2 * m] += 1.0
        G = Dm @ P
        out.append(G.T @ G / (2.0 * M * (m * DT) ** 2))
    return out


def test_covariance_equals_dense_quadratic_form_formula():
    """Q, N, K noise and a ramp R t on 200 samples: Cov(s^2_i, s^2_j) for m = 1..32 equals
    2 tr(A_i S A_j S) + 4 mu' A_i S A_j mu (Gaussian quadratic forms, S the covariance of
    the rate samples as generated, mu the ramp) to 1e-9."""
    n, ms = 200, np.array([1, 2, 3, 4, 8, 16, 32])
    A = _oadev_matrices(n, ms)
    rng = np.random.default_rng(3)
    y = rng.standard_normal(n)
    ref = D.oadev(y, FS, taus=ms * DT).dev ** 2
    assert [float(y @ a @ y) for a in A] == pytest.approx(ref, rel=1e-12)
    Q, N, K, R = 2e-4, 1e-3, 3e-4, 4e-4
    Dq = (np.eye(n + 1)[1:] - np.eye(n + 1)[:-1]) / DT       # white angle, differenced
    Lk = np.tril(np.ones((n, n))) * K * math.sqrt(DT)          # random walk of the rate
    S = N * N * FS * np.eye(n) + Q * Q * Dq @ Dq.T + Lk @ Lk.T
    mu = R * np.arange(n) * DT
    exact = np.array([[2.0 * np.trace(A[i] @ S @ A[j] @ S) + 4.0 * mu @ A[i] @ S @ A[j] @ mu
                       for j in range(ms.size)] for i in range(ms.size)])
    coeffs = np.array([3 * Q * Q, N * N, 0.0, K * K / 3.0, R * R / 2.0])
    got = avar_covariance(ms, n + 1 - 2 * ms, FS, coeffs)
    np.testing.assert_allclose(got, exact, rtol=1e-9)


def _gacv(L, c):
    """Generalised autocovariance of the integrated signal, written out: white angle,
    random walk (white rate), flicker (t^2 ln|t|), integrated random walk (discrete)."""
    a = np.abs(L)
    with np.errstate(divide="ignore", invalid="ignore"):
        fl = np.where(a > 0, L * L * np.log(np.maximum(a, 1.0)), 0.0)
    return (c[0] / 3.0 * (a == 0) - c[1] * DT * a / 2.0
            + c[2] * DT ** 2 * fl / (4.0 * math.log(2.0)) + c[3] * DT ** 3 * (a ** 3 - a) / 4.0)


def test_long_lags_summed_by_quadrature_equal_the_sum_over_every_lag():
    """m up to 2048 on 20,000 samples with all four random terms: the quadrature of the long
    pieces and the flicker tails equals the sum of n_ij(L) C_ij(L)^2 over every lag to 1e-5."""
    n = 20_000
    ms = np.array([1, 16, 256, 1024, 2048])
    Ms = n + 1 - 2 * ms
    c = np.array([3e-8, 1e-6, 1e-7, 1e-9, 0.0])
    got = avar_covariance(ms, Ms, FS, c)
    w = (1.0, -2.0, 1.0)
    for i, j in [(0, 0), (1, 3), (2, 2), (3, 4), (4, 4), (0, 4)]:
        L = np.arange(-Ms[i] + 1, Ms[j], dtype=np.float64)
        C = sum(w[a] * w[b] * _gacv(L + b * ms[j] - a * ms[i], c)
                for a in range(3) for b in range(3))
        pairs = np.maximum(0.0, np.minimum(Ms[i], Ms[j] - L) - np.maximum(0.0, -L))
        ref = np.sum(pairs * C * C) / (2.0 * Ms[i] * Ms[j] * (ms[i] * DT) ** 2
                                       * (ms[j] * DT) ** 2)
        assert got[i, j] == pytest.approx(ref, rel=1e-5), (i, j)


def test_covariance_matches_monte_carlo_records_with_flicker():
    """400 records of 2^13 samples with Q, N, flicker B (1/f shaping of the spectrum over
    twice the record) and K, crossovers inside the range: the sample variance of the
    octave Allan variance is the predicted one to within Monte Carlo error (each tau within
    25 %, their mean within 8 %), neighbouring correlations within 0.1."""
    n, R = 2 ** 13, 400
    Q, N, B, K = 1.3e-4, 1e-3, 7e-4, 1e-4
    rng = np.random.default_rng(11)
    f = np.fft.rfftfreq(2 * n, DT)
    shape = np.zeros_like(f)
    shape[1:] = np.sqrt(B * B / (math.pi * f[1:]) * FS / 2.0)
    vals = []
    for _ in range(R):
        y = N * math.sqrt(FS) * rng.standard_normal(n)
        y += np.diff(Q * rng.standard_normal(n + 1)) / DT
        y += np.fft.irfft(np.fft.rfft(rng.standard_normal(2 * n)) * shape, n=2 * n)[:n]
        y += np.cumsum(K * math.sqrt(DT) * rng.standard_normal(n))
        d = D.oadev(y, FS)
        vals.append(d.dev ** 2)
    keep = d.m <= n // 9
    v = np.array(vals)[:, keep]
    m = d.m[keep]
    coeffs = np.array([3 * Q * Q, N * N, 2 * math.log(2) / math.pi * B * B, K * K / 3, 0.0])
    pred = avar_covariance(m, n + 1 - 2 * m, FS, coeffs)
    emp = np.cov(v.T)
    ratio = np.diag(emp) / np.diag(pred)
    assert np.all(np.abs(ratio - 1.0) < 0.25), ratio
    assert abs(np.mean(ratio) - 1.0) < 0.08, ratio
    ce = emp / np.sqrt(np.outer(np.diag(emp), np.diag(emp)))
    cp = pred / np.sqrt(np.outer(np.diag(pred), np.diag(pred)))
    assert np.all(np.abs(np.diag(ce, 1) - np.diag(cp, 1)) < 0.1)


@pytest.mark.parametrize("confidence", [0.6827, 0.9])
def test_unified_interval_closed_forms_and_coverage(confidence):
    """Feldman-Cousins: at x = 0 the interval is [0, mu] with 2 Phi(mu) - 1 = confidence;
    for large x it is x -+ z; and it covers mu >= 0 at the nominal level (4000 draws per mu,
    within 3 binomial sigma)."""
    lo, hi = unified_interval(0.0, confidence)
    assert lo == 0.0
    assert 2 * stats.norm.cdf(hi) - 1 == pytest.approx(confidence, abs=1e-6)
    z = stats.norm.ppf((1 + confidence) / 2)
    assert unified_interval(12.0, confidence) == pytest.approx((12 - z, 12 + z), abs=1e-6)
    rng = np.random.default_rng(5)
    tol = 3 * math.sqrt(confidence * (1 - confidence) / 4000)
    for mu in (0.0, 0.3, 1.0, 1.7, 3.0):
        xs = mu + rng.standard_normal(4000)
        iv = np.array([unified_interval(x, confidence) for x in xs])
        cov = np.mean((iv[:, 0] <= mu) & (mu <= iv[:, 1]))
        assert abs(cov - confidence) < tol, (mu, cov)


def test_weak_term_not_detected_has_upper_bound_covering_near_nominal():
    """The paper's gyro for 20 min (K detected in few seeds: tau <= 133 s holds about one
    octave of it): the 68.3 % bounds of K, [0, upper limit] where not detected, hold the
    simulated K in 50-86 % of 40 seeds (the previous two-sided upper quantile plus the
    selection spread held it in all of them)."""
    fs, n = 100.0, 120_000
    N, B, K = (v * math.pi / 180 for v in (0.0325, 0.024, 0.0015))
    inside = 0
    f = np.fft.rfftfreq(2 * n, 1 / fs)
    shape = np.zeros_like(f)
    shape[1:] = np.sqrt(B * B / (math.pi * f[1:]) * fs / 2.0)
    for seed in range(40):
        rng = np.random.default_rng(700 + seed)
        y = N * math.sqrt(fs) * rng.standard_normal(n)
        y += np.fft.irfft(np.fft.rfft(rng.standard_normal(2 * n)) * shape, n=2 * n)[:n]
        y += np.cumsum(K * math.sqrt(1 / fs) * rng.standard_normal(n))
        res = finish_result(D.oadev(y, fs), ("gyro_x",))
        inside += res.axes[0].terms["K"].contains(K)
    assert 20 <= inside <= 34, inside

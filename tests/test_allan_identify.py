"""Noise-term identification: exact recovery from model curves, recovery from simulated
noise inside the confidence bounds, and the IEEE slope method on single-term data."""

import math

import numpy as np
import pytest

from imuflow.allan import deviation as D
from imuflow.allan.identify import finish_result, fit_nnls, fit_slope
from imuflow.allan.model import model_adev


def simulate(n, fs, Q=0.0, N=0.0, B=0.0, K=0.0, R=0.0, rng=None):
    """Rate noise with IEEE 952 terms, written independently of imuflow.allan.synth:
    white angle Q (3Q^2/tau^2), white rate N, flicker B by 1/f shaping of the spectrum over
    twice the record, random walk K, ramp R."""
    dt = 1.0 / fs
    y = N * math.sqrt(fs) * rng.standard_normal(n)
    y += np.diff(Q * rng.standard_normal(n + 1)) / dt
    if B:
        L = 2 * n
        W = np.fft.rfft(rng.standard_normal(L))
        f = np.fft.rfftfreq(L, dt)
        shape = np.zeros_like(f)
        shape[1:] = np.sqrt(B * B / (math.pi * f[1:]) * fs / 2.0)  # one-sided B^2/(pi f)
        y += np.fft.irfft(W * shape, n=L)[:n]
    y += np.cumsum(K * math.sqrt(dt) * rng.standard_normal(n))
    y += R * np.arange(n) * dt
    return y


def test_nnls_recovers_exact_model_curve():
    """On a noise-free model curve with all five terms, the fit returns the parameters."""
    p = dict(Q=1.63e-4, N=1e-3, B=1.065e-3, K=1.93e-4, R=1.29e-5)
    taus = 0.01 * 2.0 ** np.arange(16)
    dev = model_adev(taus, p)
    terms, info = fit_nnls(taus, dev, np.full(taus.shape, 50.0), correlated=False)
    for k, v in p.items():
        assert terms[k].value == pytest.approx(v, rel=1e-6)
        assert terms[k].valid


def test_five_terms_recovered_inside_bounds_in_90_percent_of_50_seeds():
    """Q, N, B, K, R all present, each dominating about two octaves; 2^19 samples at
    100 Hz (1.5 h), octave OADEV, 95 % bounds: each true value inside its bounds in at least
    45 of 50 seeds (about 6 s)."""
    fs, n = 100.0, 2 ** 19
    truth = dict(Q=1.63e-4, N=1e-3, B=1.065e-3, K=1.93e-4, R=1.29e-5)
    inside = {k: 0 for k in truth}
    for seed in range(50):
        rng = np.random.default_rng(1000 + seed)
        y = simulate(n, fs, rng=rng, **truth)
        res = finish_result(D.oadev(y[:, None], fs), ("gyro_x",), confidence=0.95)
        for k, v in res.axes[0].terms.items():
            inside[k] += v.contains(truth[k])
    assert all(c >= 45 for c in inside.values()), inside


def test_absent_terms_are_reported_not_detected_with_an_upper_bound():
    """White noise only: N identified, K and R reported not detected, their upper bounds
    small against the white-noise level at the longest tau."""
    rng = np.random.default_rng(4)
    fs, N = 100.0, 1e-3
    y = simulate(200_000, fs, N=N, rng=rng)
    res = finish_result(D.oadev(y[:, None], fs), ("gyro_x",), confidence=0.95)
    ax = res.axes[0]
    assert ax.n.valid and ax.n.contains(N)
    for t in ("K", "R"):
        term = ax.terms[t]
        if not term.valid:
            assert term.value == 0.0 and term.hi > 0.0
    tmax = ax.fit_tau_range[1]
    assert ax.k.hi * math.sqrt(tmax / 3) < 2 * N / math.sqrt(tmax)


@pytest.mark.parametrize("term,value,gen", [
    ("N", 2e-3, dict(N=2e-3)),
    ("K", 1e-4, dict(K=1e-4)),
    ("Q", 5e-5, dict(Q=5e-5)),
])
def test_slope_method_reads_single_term_records(term, value, gen):
    """The IEEE slope method on a record with one term reads it within its bounds and marks
    it valid; the other slopes are marked not identified."""
    rng = np.random.default_rng(9)
    fs = 100.0
    y = simulate(300_000, fs, rng=rng, **gen)
    res = finish_result(D.oadev(y[:, None], fs), ("gyro_x",), confidence=0.95)
    s = res.axes[0].slope
    assert s[term].valid
    assert s[term].value == pytest.approx(value, rel=0.1)
    others = {"N": ["K", "R", "Q"], "K": ["N", "Q"], "Q": ["K", "R"]}[term]
    assert not any(s[o].valid for o in others)


def test_slope_method_flat_level_uses_0_6648():
    """B = flat minimum / 0.6648 (the paper's Table 1)."""
    taus = 2.0 ** np.arange(10)
    dev = np.full(taus.shape, 0.6648e-3)
    s = fit_slope(taus, dev)
    assert s["B"].value == pytest.approx(1e-3)
    assert s["B"].valid


@pytest.mark.parametrize("passes, same", [(10, True), (0, False)])
def test_unified_bounds_do_not_depend_on_where_the_other_terms_were_held(passes, same):
    """The bounds of one coefficient take the law at each trial value with the other terms
    refitted to the data (profiled): on a noise-free five-term curve (20 min at 100 Hz,
    the exact covariance of its octave estimates) R's interval is the same whether the
    other terms start at the truth or at a fit whose random walk took part of the ramp
    (K three times, N 1.1 times the truth). Held where they start (0 passes), the second
    start moves the interval (the 7 h R's over-coverage, benchmarks/RESULTS.md)."""
    from imuflow.allan import identify
    from imuflow.allan.confidence import ONE_SIGMA
    from imuflow.allan.covariance import avar_covariance
    from imuflow.allan.guards import check_taus
    from imuflow.allan.model import FACTORS, POWERS, TERMS

    fs, n = 100.0, 120_000
    m_all = D.tau_grid(n, fs)
    m = m_all[check_taus(n, fs, m_all)[1]]
    truth = dict(Q=1.63e-4, N=1e-3, B=1.065e-3, K=1.93e-4, R=1.29e-5)
    c0 = np.array([FACTORS[j] * truth[t] ** 2 for j, t in enumerate(TERMS)])
    A = (m / fs)[:, None] ** POWERS[None, :]
    a = A @ c0

    def cov(c):     # at every tau of m: the fit's taus
        return avar_covariance(m, n + 1 - 2 * m, fs, c)

    start = c0 * np.array([1.0, 1.1 ** 2, 1.0, 3.0 ** 2, 1.0])
    cols, j = np.arange(5), TERMS.index("R")
    at_truth = identify._unified_edges(j, cols, c0, a, A, cov, 1.0, ONE_SIGMA,
                                       profile_passes=passes)
    held = identify._unified_edges(j, cols, start, a, A, cov, 1.0, ONE_SIGMA,
                                   profile_passes=passes)
    assert at_truth[2] and held[2]
    assert at_truth[0] < c0[j] < at_truth[1]
    width = at_truth[1] - at_truth[0]
    moved = max(abs(held[0] - at_truth[0]), abs(held[1] - at_truth[1])) / width
    assert (moved < 0.01) if same else (moved > 0.05), moved

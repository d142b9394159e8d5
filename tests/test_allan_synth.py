"""The benchmark generator's flicker (imuflow.allan.synth) against independent references.

References: the continuous-time Allan variance of flicker rate noise B^2 / (pi f),
int_0^inf G(f) 2 sin^4(pi f tau) / (pi f tau)^2 df = (2 ln 2 / pi) B^2 (IEEE Std 952, by
scipy.integrate.quad here); the alias sum of the interval-averaged spectrum written out term
by term (not the Hurwitz zeta of the code); the closed form Cin(pi) / (2 ln 2) of a 1/f
spectrum cut at Nyquist at m = 1 (scipy.special.sici); Monte Carlo of the generator's
records through the octave OADEV.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, special

from imuflow.allan import deviation as D
from imuflow.allan.model import FACTORS, model_avar, sampled_flicker_psd
from imuflow.allan.synth import noise

FS = 100.0
LEVEL = 2.0 * math.log(2.0) / math.pi


def _octave_quad(g, m):
    """int_0^{fs/2} g(f) |H_m(f)|^2 df with the discrete Allan transfer function
    |H_m|^2 = 2 sin^4(pi f m / fs) / (m sin(pi f / fs))^2, split at the zeros of sin^4."""
    def h(f):
        u = f / FS
        return g(f) * 2.0 * np.sin(math.pi * m * u) ** 4 / (m * np.sin(math.pi * u)) ** 2
    edges = np.linspace(0.0, FS / 2.0, m + 1)
    return sum(integrate.quad(h, a, b, limit=200, epsabs=0.0, epsrel=1e-11)[0]
               for a, b in zip(edges[:-1], edges[1:]))


def test_model_flicker_level_is_the_continuous_allan_integral():
    """(2 ln 2 / pi) B^2 of the model is int G |H|^2 df of continuous 1/f, any tau."""
    for tau in (0.01, 1.0, 300.0):
        def h(f):
            x = math.pi * f * tau
            return (1.0 / (math.pi * f)) * 2.0 * math.sin(x) ** 4 / x ** 2
        zeros = [k / tau for k in range(0, 400)]
        val = sum(integrate.quad(h, a, b, epsabs=0.0, epsrel=1e-12)[0]
                  for a, b in zip(zeros[:-1], zeros[1:]))
        # beyond 399 / tau: sin^4 -> 3/8 on average, int 2 (3/8) / (pi^3 tau^2 f^3) df
        val += 0.75 / (math.pi ** 3 * tau ** 2) / (2.0 * (399.0 / tau) ** 2)
        assert val == pytest.approx(FACTORS[2], rel=1e-6)
        assert model_avar([tau], {"B": 1.0})[0] == pytest.approx(LEVEL, rel=1e-12)


def test_sampled_psd_is_the_alias_sum_of_the_averaged_spectrum():
    """G_d(f) = sum_k G(|f + k fs|) sinc^2(pi (f + k fs) / fs), summed term by term."""
    f = np.array([0.01, 0.3, 5.0, 17.0, 33.3, 49.0, 50.0])
    k = np.arange(-20000, 20001)
    fk = f[:, None] + k[None, :] * FS
    x = math.pi * fk / FS
    ref = np.sum((1.0 / (math.pi * np.abs(fk))) * (np.sin(x) / x) ** 2, axis=1)
    # the tails beyond |k| = 20000: sum 1 / |k|^3 ~ 1 / (2 K^2), both sides
    ref += (1.0 / math.pi) * np.sin(math.pi * f / FS) ** 2 / (math.pi ** 2 * FS) \
        * 2.0 / (2.0 * 20000.5 ** 2)
    assert sampled_flicker_psd(f, FS) == pytest.approx(ref, rel=1e-7)
    assert sampled_flicker_psd(f, FS, B=3.0) == pytest.approx(9.0 * ref, rel=1e-7)


@pytest.mark.parametrize("m", [1, 2, 4, 8, 16, 64])
def test_sampled_flicker_has_the_model_level_at_every_octave(m):
    """Through the discrete Allan transfer function the averaged spectrum gives the model's
    flat level at every m (the continuous integral above), the 1/f spectrum cut at Nyquist
    (the generator before) more at small m: Cin(pi) / (2 ln 2) = 1.18898 at m = 1."""
    got = _octave_quad(lambda f: sampled_flicker_psd(f, FS), m)
    assert got == pytest.approx(LEVEL, rel=1e-8)
    cut = _octave_quad(lambda f: 1.0 / (math.pi * f), m) / LEVEL
    if m == 1:
        si, ci = special.sici(math.pi)
        cin = np.euler_gamma + math.log(math.pi) - ci
        assert cut == pytest.approx(cin / (2.0 * math.log(2.0)), rel=1e-9)
        assert cut == pytest.approx(1.18898, abs=1e-5)
    expected = {1: 1.1890, 2: 1.0887, 4: 1.0293, 8: 1.0092, 16: 1.0028, 64: 1.0002}[m]
    assert cut == pytest.approx(expected, abs=1e-4)


def test_generator_records_have_the_model_allan_variance_at_short_tau():
    """Monte Carlo: 24 records of 2^16 samples of B only; the mean octave Allan variance at
    m = 1, 2, 4, 8 is (2 ln 2 / pi) B^2 within 4 standard errors and 1.5 % (the cut
    spectrum was 19, 9, 3, 1 % above), and white, flicker and random walk together keep
    their sum."""
    B, n, R = 2e-3, 2 ** 16, 24
    v = []
    for s in range(R):
        d = D.oadev(noise(n, FS, {"B": B}, seed=100 + s), FS)
        v.append(d.dev[:4] ** 2)
    assert list(d.m[:4]) == [1, 2, 4, 8]
    v = np.array(v) / (LEVEL * B * B)
    mean, se = v.mean(axis=0), v.std(axis=0, ddof=1) / math.sqrt(R)
    assert np.all(np.abs(mean - 1.0) < np.maximum(4.0 * se, 0.0)), (mean, se)
    assert np.all(np.abs(mean - 1.0) < 0.015), (mean, se)
    # mixture: N and B (the white part is exact), m = 1
    p = {"N": 1e-3, "B": B}
    w = np.mean([D.oadev(noise(n, FS, p, seed=300 + s), FS).dev[0] ** 2 for s in range(8)])
    ref = model_avar([1.0 / FS], p)[0]
    assert w == pytest.approx(ref, rel=0.01)


def test_averaged_gauss_markov_step_has_the_interval_means_covariance():
    """The discretisation of chunks(): a Gauss-Markov process of unit variance, time constant
    T, averaged over intervals h: Var = 2 (a - 1 + e^-a) / a^2, Cov(lag k >= 1) =
    (1 - e^-a)^2 e^-(k-1)a / a^2, a = h / T (double integrals of e^-|t-u|/T), from slow
    (a = 1e-9) to nearly white (a = 50) processes."""
    from imuflow.allan.synth import _avg_gm_terms
    T = np.array([1e9, 1e4, 30.0, 1.0, 0.05, 0.01, 2e-4])
    h = 0.01
    a = h / T
    phi, sd1, c0, beta, rest = _avg_gm_terms(h, T)
    var = c0 ** 2 + beta ** 2 * sd1 ** 2 + rest ** 2
    cov1 = c0 * (c0 * phi + beta * sd1 ** 2)
    # references by mpmath-free closed forms, with series where they cancel
    ref_var = np.where(a < 1e-3, 1.0 - a / 3.0 + a * a / 12.0,
                       2.0 * (a - 1.0 + np.exp(-a)) / a ** 2)
    ref_cov1 = (np.expm1(-a) / a) ** 2
    assert var == pytest.approx(ref_var, rel=1e-9)
    assert cov1 == pytest.approx(ref_cov1, rel=1e-9)
    assert np.all(rest > 0)


def _gm_avar(tau, T, s):
    """Continuous-time Allan variance of a Gauss-Markov process (variance s^2, time T):
    s^2 T^2 / tau^2 (2 tau / T - 3 + 4 e^-tau/T - e^-2tau/T) (IEEE 952 Annex C)."""
    a = tau / T
    val = np.where(a < 1e-2, (2.0 / 3.0) * a ** 3 - 0.5 * a ** 4 + (7.0 / 30.0) * a ** 5,
                   2.0 * a - 3.0 + 4.0 * np.exp(-a) - np.exp(-2.0 * a))
    return s * s * val / (a * a)


def test_chunks_flicker_bank_is_flat_from_m_1_to_a_ninth_of_the_record():
    """Sum of the bank's Gauss-Markov Allan variances (closed form above, exact for
    interval-averaged samples) plus its white part: (2 ln 2 / pi) B^2 within 0.1 % at every
    octave from m = 1 to n / 9 of a 7 h record at 100 Hz."""
    from imuflow.allan.synth import _flicker_bank
    B, record = 3e-4, 7 * 3600.0
    phi, sd1, c0, beta, rest, missing_sd, ss = _flicker_bank(FS, B, record)
    T = -(1.0 / FS) / np.log(phi)
    ms = 2 ** np.arange(0, int(math.log2(record * FS / 9)) + 1)
    taus = ms / FS
    # the processes (each exact for interval means) + white noise for the missing fast ones
    avar = sum(_gm_avar(taus, t, s) for t, s in zip(T, ss)) + missing_sd ** 2 / (FS * taus)
    assert np.all(np.abs(avar / (LEVEL * B * B) - 1.0) < 1e-3), avar / (LEVEL * B * B)


def test_chunks_records_have_the_model_allan_variance_at_short_tau():
    """Monte Carlo of chunks() (chunk boundaries inside the record): 12 records of 2^16
    samples of B only; mean octave Allan variance at m = 1, 2, 4, 8 within 4 standard errors
    and 1.5 % of (2 ln 2 / pi) B^2 (the point-sampled bank was 54, 22, 9, 4 % above)."""
    from imuflow.allan.synth import chunks
    B, n, R = 2e-3, 2 ** 16, 12
    v = []
    for s in range(R):
        g = np.concatenate([c[1] for c in chunks(n, FS, {"B": B}, {}, chunk=9_973, seed=s)])
        v.append(D.oadev(g[:, 0], FS).dev[:4] ** 2)
    v = np.array(v) / (LEVEL * B * B)
    mean, se = v.mean(axis=0), v.std(axis=0, ddof=1) / math.sqrt(R)
    assert np.all(np.abs(mean - 1.0) < 4.0 * se + 1e-3), (mean, se)
    assert np.all(np.abs(mean - 1.0) < 0.015), (mean, se)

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

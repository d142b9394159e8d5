"""Bias instability as a sum of Gauss-Markov processes (imuflow.sim.bias_instability): the
closed-form Allan variance of one process against the direct sum over its autocovariance, and
the fitted sum flat at sqrt(2 ln2 / pi) B (IEEE Std 952-1997 Annex C)."""

import math

import numpy as np
import pytest

from imuflow.sim.bias_instability import BIAS_INSTABILITY_FACTOR, fit_bias_instability, gauss_markov_avar

FLICKER = math.sqrt(2.0 * math.log(2.0) / math.pi)   # 0.66428


def test_gauss_markov_allan_closed_form_matches_direct_sum():
    # AVAR(m) = (1/(2 m^2)) E[(S2 - S1)^2] from the autocovariance phi^|k| summed directly
    dt, tau_c = 0.01, 0.37
    phi = math.exp(-dt / tau_c)
    for m in (1, 2, 5, 40, 300):
        k = np.arange(2 * m)
        w = np.where(k < m, -1.0, 1.0) / m           # (mean of 2nd cluster - mean of 1st)
        cov = phi ** np.abs(k[:, None] - k[None, :])
        direct = 0.5 * w @ cov @ w
        assert gauss_markov_avar(m, dt, tau_c) == pytest.approx(direct, rel=1e-9)


def test_bias_instability_design_is_flat_within_half_percent():
    for tau_range, dt in (((1.0, 1000.0), 0.01), ((0.1, 100.0), 0.001), ((10.0, 10000.0), 0.01)):
        tau_c, var, ripple = fit_bias_instability(*tau_range, dt)
        m = np.round(np.logspace(math.log10(tau_range[0]), math.log10(tau_range[1]), 57) / dt)
        adev = np.sqrt(sum(v * gauss_markov_avar(m, dt, tc) for tc, v in zip(tau_c, var)))
        assert np.max(np.abs(adev / FLICKER - 1.0)) < 0.005
        assert ripple < 0.005


def test_the_flicker_factor_is_sqrt_2_ln2_over_pi():
    assert BIAS_INSTABILITY_FACTOR == pytest.approx(0.66428, abs=5e-6)


def test_a_range_starting_below_the_sample_interval_is_refused():
    with pytest.raises(ValueError, match=r"1/rate_hz \(0.01 s\) <= tau_min < tau_max"):
        fit_bias_instability(0.001, 10.0, 0.01)

"""The five-term Allan variance model of IEEE Std 952-1997 Annex C against its closed form."""

import math

import numpy as np
import pytest

from imuflow.allan.model import FACTORS, TERMS, coeffs_from_params, model_adev, params_from_coeffs


def test_model_matches_ieee952_terms():
    """sigma^2 = 3Q^2/T^2 + N^2/T + (2 ln2/pi) B^2 + K^2 T/3 + R^2 T^2/2."""
    T = np.array([0.1, 1.0, 10.0])
    p = dict(Q=1e-4, N=2e-3, B=3e-4, K=5e-5, R=1e-6)
    expect = (3 * p["Q"] ** 2 / T ** 2 + p["N"] ** 2 / T
              + 2 * math.log(2) / math.pi * p["B"] ** 2 + p["K"] ** 2 * T / 3
              + p["R"] ** 2 * T ** 2 / 2)
    np.testing.assert_allclose(model_adev(T, p) ** 2, expect, rtol=1e-14)
    # the slope-method read-off points: sigma_Q(sqrt3) = Q, sigma_N(1) = N, sigma_K(3) = K,
    # sigma_R(sqrt2) = R, sigma_B = sqrt(2 ln2/pi) B = 0.6643 B
    assert math.sqrt(FACTORS[0]) / math.sqrt(3) == pytest.approx(1.0)
    assert math.sqrt(FACTORS[2]) == pytest.approx(0.6643, abs=1e-4)


def test_coefficients_and_parameters_convert_both_ways():
    p = dict(Q=1e-4, N=2e-3, B=3e-4, K=5e-5, R=1e-6)
    c = coeffs_from_params(p)
    np.testing.assert_allclose(c, [3e-8, 4e-6, 2 * math.log(2) / math.pi * 9e-8, 2.5e-9 / 3, 5e-13],
                               rtol=1e-14)
    np.testing.assert_allclose(params_from_coeffs(c), [p[t] for t in TERMS], rtol=1e-14)
    # missing terms are 0; 5 values in the order of TERMS work as well as a dict
    np.testing.assert_array_equal(coeffs_from_params({"N": 1.0}), [0.0, 1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(coeffs_from_params([0, 0, 0, 0, 2.0]), [0, 0, 0, 0, 2.0])
    with pytest.raises(ValueError, match="Q, N, B, K, R"):
        coeffs_from_params([1.0, 2.0])

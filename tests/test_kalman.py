"""Kalman kernels against the textbook formulas in numpy and scipy.

References: ``K = P H^T (H P H^T + R)^-1``, ``P+ = (I - K H) P`` (the short form, equal to the
Joseph form for the optimal gain), the normalised innovation ``y^T S^-1 y``; scipy's
``expm`` and ``chi2``; published chi-square quantiles.
"""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from imuflow.ins.attitude import quat_to_dcm
from imuflow.ins.error_model import (ACC_DCM, ACC_DT, ACC_FORCE, N_ACC, N_STATES_BIAS,
                                     error_dynamics)
from imuflow.ins.kalman import correct, gate_threshold, propagate, transition_matrix


def random_spd(n, rng):
    a = rng.normal(size=(n, n))
    return a @ a.T + n * np.eye(n)


def textbook(P, H, y, r):
    S = H @ P @ H.T + np.diag(r)
    K = P @ H.T @ np.linalg.inv(S)
    return K @ y, (np.eye(P.shape[0]) - K @ H) @ P, y @ np.linalg.solve(S, y), S


@pytest.mark.parametrize("m", [3, 6])
def test_joseph_update_equals_the_textbook_update(m):
    rng = np.random.default_rng(m)
    P = random_spd(15, rng)
    H = rng.normal(size=(m, 15)) * (rng.random((m, 15)) < 0.4)  # sparse, like GNSS rows
    y, r = rng.normal(size=m), rng.random(m) + 0.1
    x_ref, P_ref, nis_ref, S = textbook(P, H, y, r)
    x, sd = np.zeros(15), np.empty(m)
    Pk = P.copy()
    nis = correct(Pk, H, y, r, np.inf, x, sd)
    assert nis == pytest.approx(nis_ref, rel=1e-12)
    np.testing.assert_allclose(sd, np.sqrt(np.diag(S)), rtol=1e-13)
    np.testing.assert_allclose(x, x_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Pk, P_ref, rtol=1e-9, atol=1e-11)
    np.testing.assert_array_equal(Pk, Pk.T)


def test_gate_rejects_the_update_and_leaves_the_state_alone():
    rng = np.random.default_rng(2)
    P = random_spd(15, rng)
    H = np.eye(3, 15)
    y, r = np.array([30.0, -20.0, 10.0]), np.ones(3)
    nis_ref = textbook(P, H, y, r)[2]
    x, Pk = np.zeros(15), P.copy()
    nis = correct(Pk, H, y, r, nis_ref * 0.99, x, np.empty(3))
    assert nis == pytest.approx(nis_ref, rel=1e-12)
    np.testing.assert_array_equal(Pk, P)
    assert not x.any()


def test_an_indefinite_innovation_covariance_is_refused():
    P = np.zeros((15, 15))
    x = np.zeros(15)
    assert correct(P, np.eye(3, 15), np.ones(3), np.zeros(3), np.inf, x, np.empty(3)) == np.inf
    assert not x.any()


def test_gate_threshold_is_the_chi_square_quantile():
    # published 99.9 % points: 16.266 (3 dof), 22.458 (6 dof)
    assert gate_threshold(0.999, 3) == pytest.approx(16.266, abs=5e-4)
    assert gate_threshold(0.999, 6) == pytest.approx(22.458, abs=5e-4)
    assert gate_threshold(0.0, 3) == math.inf and gate_threshold(1.0, 6) == math.inf


def test_second_order_transition_matches_expm_for_a_short_step():
    # F of the error model at 40 deg N, 100 m/s, banked; one 10 ms step
    dt = 0.01
    q = np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3])
    C = quat_to_dcm(q)
    acc = np.zeros(N_ACC)
    acc[ACC_DT] = dt
    acc[ACC_FORCE:ACC_FORCE + 3] = C @ [1.0, -0.5, -9.8] * dt
    acc[ACC_DCM:ACC_DCM + 9] = (C * dt).ravel()
    nav = np.concatenate([[0.7, 2.1, 500.0, 90.0, 40.0, -2.0], q])
    k = N_STATES_BIAS
    M = np.zeros((k, k))
    error_dynamics(nav, acc, k, np.full(3, 300.0), np.full(3, 300.0), M)
    Phi = np.zeros((k, k))
    transition_matrix(M.copy(), Phi, np.zeros((k, k)), k)
    exact = expm(M)
    # the series remainder after the M^2 term is bounded by |M|^3 / 6 e^|M|
    n = np.linalg.norm(M, 2)
    assert np.linalg.norm(Phi - exact, 2) <= n**3 / 6 * math.exp(n)
    np.testing.assert_allclose(Phi, exact, atol=2e-6)
    # and it is second order: first order alone is off by |M^2| / 2
    assert np.abs(np.eye(k) + M - exact).max() > 100 * np.abs(Phi - exact).max()


def test_propagation_is_phi_p_phi_transpose_plus_trapezoidal_noise():
    rng = np.random.default_rng(4)
    k = 15
    Phi = np.eye(k) + 0.1 * rng.normal(size=(k, k)) * (rng.random((k, k)) < 0.3)
    P, Q = random_spd(k, rng), random_spd(k, rng) * 1e-3
    ref = Phi @ P @ Phi.T + 0.5 * (Phi @ Q @ Phi.T + Q)
    work = [np.zeros((k, k)) for _ in range(3)]
    propagate(P, Phi, Q, *work, k)
    np.testing.assert_allclose(P, ref, rtol=1e-12)
    np.testing.assert_array_equal(P, P.T)


@pytest.mark.parametrize("m", [1, 2, 3, 5, 6])
def test_the_gate_of_any_dimension_is_scipys_chi_square_quantile(m):
    """A measurement of m components whose normalised innovation is just above the
    quantile of scipy.stats.chi2 is rejected, just below it is taken."""
    from scipy.stats import chi2

    rng = np.random.default_rng(10 + m)
    P = random_spd(15, rng)
    H = np.eye(m, 15)
    r = np.ones(m)
    S = H @ P @ H.T + np.diag(r)
    L = np.linalg.cholesky(S)
    e = rng.normal(size=m)
    e /= np.linalg.norm(e)
    limit = chi2.ppf(0.9999, m)
    gate = gate_threshold(0.9999, m)
    for factor, taken in ((1.001, False), (0.999, True)):
        y = L @ e * math.sqrt(limit * factor)        # y^T S^-1 y = limit * factor
        x, Pk = np.zeros(15), P.copy()
        nis = correct(Pk, H, y, r, gate, x, np.empty(m))
        assert nis == pytest.approx(limit * factor, rel=1e-10)
        assert bool(x.any()) is taken

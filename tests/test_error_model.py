"""Error-state model: F against the nonlinear navigation equations, the closed-loop reset.

References: finite differences of the continuous NED navigation equations of
``ins_reference`` (position in latitude, longitude, height; velocity with Coriolis,
transport rate and normal gravity; attitude ``C' = C [w_ib x] - [w_in x] C``) through the
error definitions of the module docstring; the filter's covariance against the error the
nonlinear mechanization actually makes.
"""

import math

import numpy as np
import pytest

from ins_reference import displaced, navigation_error, navigation_rates, unpacked

from imuflow.ins import earth, evaluate
from imuflow.ins.attitude import quat_to_dcm, rotvec_to_quat
from imuflow.ins.ekf import Ekf, InitialSigma
from imuflow.ins.error_model import (ACC_DCM, ACC_DCM_DTHETA, ACC_DCM_DV, ACC_DT, ACC_FORCE,
                                     ACCEL_BIAS, ACCEL_SCALE, ATT, GYRO_BIAS, GYRO_SCALE,
                                     N_ACC, N_STATES_SCALE, POS, STATE_NAMES, VEL, accumulate,
                                     error_dynamics, feed_back)
from imuflow.ins.imu_noise import ImuNoise
from imuflow.sim.trajectory import from_segments

TINY = 1e-12

# a moving, banked state at 40 deg N: every coupling of F is exercised
Q_NB = np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3])
TRUE_NAV = np.concatenate([[0.7, 2.1, 500.0, 60.0, 25.0, -3.0], Q_NB])
TRUE = unpacked(TRUE_NAV)
F_B = np.array([0.5, -0.3, -9.7])     # specific force, body, m/s^2
W_B = np.array([0.02, -0.01, 0.05])   # body rate, rad/s


def error_rate(dx, h_s=0.1):
    """d/dt of the navigation error of a state off by ``dx`` (21,) whose IMU has the sensor
    errors of ``dx`` (measured = (1 + s) true + b; errors true minus estimate)."""
    est = unpacked(displaced(TRUE_NAV, dx[:9]))
    w_e = W_B + dx[GYRO_BIAS:GYRO_BIAS + 3] + W_B * dx[GYRO_SCALE:GYRO_SCALE + 3]
    f_e = F_B + dx[ACCEL_BIAS:ACCEL_BIAS + 3] + F_B * dx[ACCEL_SCALE:ACCEL_SCALE + 3]
    de, dt = navigation_rates(est, f_e, w_e), navigation_rates(TRUE, F_B, W_B)

    def moved(s):
        return navigation_error(tuple(a + s * b for a, b in zip(est, de)),
                                tuple(a + s * b for a, b in zip(TRUE, dt)))

    return (moved(h_s) - moved(-h_s)) / (2 * h_s)


def model_f(dt=1.0, tau=math.inf):
    """F (21, 21) of error_dynamics for constant attitude, specific force and rate."""
    C = TRUE[4]
    acc = np.zeros(N_ACC)
    acc[ACC_DT] = dt
    acc[ACC_FORCE:ACC_FORCE + 3] = C @ F_B * dt
    acc[ACC_DCM:ACC_DCM + 9] = (C * dt).ravel()
    acc[ACC_DCM_DTHETA:ACC_DCM_DTHETA + 9] = (C * (W_B * dt)).ravel()
    acc[ACC_DCM_DV:ACC_DCM_DV + 9] = (C * (F_B * dt)).ravel()
    nav = TRUE_NAV
    M = np.zeros((N_STATES_SCALE, N_STATES_SCALE))
    error_dynamics(nav, acc, N_STATES_SCALE, np.full(3, tau), np.full(3, tau), M)
    return M / dt


def test_dynamics_matrix_matches_finite_differences_of_the_navigation_equations():
    steps = np.array([1.0] * 3 + [0.01] * 3 + [1e-4] * 3 + [1e-5] * 3 + [1e-3] * 3
                     + [1e-4] * 6)
    fd = np.zeros((9, N_STATES_SCALE))
    for j, e in enumerate(steps):
        dx = np.zeros(N_STATES_SCALE)
        dx[j] = e
        fd[:, j] = (error_rate(dx) - error_rate(-dx)) / (2 * e)
    F = model_f()[:9]
    # block by block, to 1 % of the block's largest entry: the model neglects how the radii
    # of curvature and gravity change with latitude (0.3 % of their blocks here)
    for r0 in (POS, VEL, ATT):
        for c0 in range(0, N_STATES_SCALE, 3):
            blk, ref = F[r0:r0 + 3, c0:c0 + 3], fd[r0:r0 + 3, c0:c0 + 3]
            scale = max(np.abs(ref).max(), 1e-30)
            assert np.all(np.abs(blk - ref) <= 0.01 * scale), (STATE_NAMES[r0], c0, blk, ref)
    assert np.abs(fd[VEL:VEL + 3, ATT:ATT + 3]).max() > 8.0  # [f x]: the check has teeth


def test_bias_rows_decay_with_the_correlation_time():
    F = model_f(dt=0.01, tau=250.0)
    np.testing.assert_allclose(np.diag(F)[GYRO_BIAS:ACCEL_BIAS + 3], -1.0 / 250.0, rtol=1e-12)
    assert not F[GYRO_SCALE:].any()  # scale factors: random constants


def test_accumulator_integrates_attitude_and_specific_force_over_the_samples():
    rng = np.random.default_rng(1)
    acc = np.zeros(N_ACC)
    ref_c, ref_ct, ref_cv = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    for dt in (0.01, 0.02, 0.005):
        q = rng.normal(size=4)
        C = quat_to_dcm(q / np.linalg.norm(q))
        work = rng.normal(size=9)
        accumulate(acc, C, work, dt, True)
        ref_c += C * dt
        ref_ct += C @ np.diag(work[3:6])
        ref_cv += C @ np.diag(work[6:9])
    assert acc[ACC_DT] == pytest.approx(0.035)
    np.testing.assert_allclose(acc[ACC_DCM:ACC_DCM + 9], ref_c.ravel(), rtol=1e-14)
    np.testing.assert_allclose(acc[ACC_DCM_DTHETA:ACC_DCM_DTHETA + 9], ref_ct.ravel(),
                               rtol=1e-13)
    np.testing.assert_allclose(acc[ACC_DCM_DV:ACC_DCM_DV + 9], ref_cv.ravel(), rtol=1e-13)


def test_feed_back_removes_a_known_error():
    true = np.concatenate([[0.7, 2.1, 500.0, 50.0, 1.0, 0.0], rotvec_to_quat([0.1, -0.2, 1.0])])
    dx = np.array([12.0, -7.0, 3.0, 0.2, -0.1, 0.05, 1e-3, -2e-3, 5e-3,
                   *np.arange(1, 13) * 1e-4])
    est = displaced(true, dx[:9])
    corr = np.full(12, 0.5)
    feed_back(est, corr, dx, N_STATES_SCALE)
    rm, rn = earth.radii(true[0])
    # second order: feed_back takes the radii at the estimate, 12 m away
    assert (est[0] - true[0]) * rm == pytest.approx(0.0, abs=1e-4)
    assert (est[1] - true[1]) * rn == pytest.approx(0.0, abs=1e-4)
    np.testing.assert_allclose(est[2:6], true[2:6], atol=1e-12)
    np.testing.assert_allclose(est[6:10], true[6:10], atol=1e-12)
    np.testing.assert_allclose(corr, 0.5 + dx[9:21], rtol=1e-15)


@pytest.mark.parametrize("moving", [False, True])
def test_error_model_predicts_the_mechanization_error(moving):
    # with P0 of rank one on a sensor error, P[:, j] / sigma_j = Phi e_j; times a small true
    # bias it must equal the error the nonlinear mechanization actually makes
    segs = [{"kind": "turn", "duration_s": 60, "rate_dps": 3}] if moving else \
        [{"kind": "static", "duration_s": 60}]
    tr = from_segments(segs, {"lat_deg": 40, "alt_m": 100, "heading_deg": 30,
                              "speed_mps": 100 if moving else 0}, 100.0)
    free = Ekf(ImuNoise(), initial=tr.state(0)).process(tr.t_ns, tr.gyro, tr.accel)
    base = evaluate.error_state(free, tr, k=9)[-1]  # error-free integration residue (mm)
    for j, b in ((9, 1e-6), (10, 1e-6), (11, 1e-6), (12, 1e-3), (13, 1e-3), (14, 1e-3)):
        gb = np.full(3, TINY)
        ab = np.full(3, TINY)
        gyro, accel = tr.gyro.copy(), tr.accel.copy()
        if j < 12:
            gb[j - 9] = b
            gyro[:, j - 9] += b
        else:
            ab[j - 12] = b
            accel[:, j - 12] += b
        ekf = Ekf(ImuNoise(gyro_bias_tau_s=math.inf, accel_bias_tau_s=math.inf),
                  initial=tr.state(0), sigma=InitialSigma(TINY, TINY, TINY, gb, ab))
        sol = ekf.process(tr.t_ns, gyro, accel)
        pred = ekf.covariance[:9, j] / b
        actual = evaluate.error_state(sol, tr, k=9)[-1] - base
        scale = np.abs(actual).reshape(3, 3).max(axis=1).repeat(3)
        assert np.all(np.abs(pred - actual) <= 0.03 * scale), (j, pred, actual)


def test_extra_states_enter_like_their_sensor_bias_and_decay():
    from imuflow.ins.error_model import (ACC_DCM, ACC_DT, KIND_ACCEL, KIND_GNSS, KIND_GYRO, N_ACC,
                                         decay_extra, extra_dynamics, feed_back_extra)

    acc = np.zeros(N_ACC)
    acc[ACC_DT] = 0.1
    C = np.arange(9.0).reshape(3, 3) / 10
    acc[ACC_DCM:ACC_DCM + 9] = (C * 0.1).ravel()
    xtab = np.array([[KIND_GYRO, 1, 10.0, 1e-4, 0.0], [KIND_ACCEL, 2, 20.0, 1e-3, 0.0],
                     [KIND_GNSS, 0, 300.0, 2.0, 0.0]])
    M = np.full((18, 18), 7.0)
    extra_dynamics(acc, xtab, 15, M)
    np.testing.assert_allclose(M[6:9, 15], -C[:, 1] * 0.1)       # gyro y: -C_b^n column y
    np.testing.assert_allclose(M[3:6, 16], C[:, 2] * 0.1)        # accel z: +C_b^n column z
    assert not M[:15, 17].any()                                  # the receiver: no dynamics
    np.testing.assert_allclose(np.diag(M)[15:], [-0.01, -0.005, -0.1 / 300])
    assert not M[15:, :15].any()
    xnom, corr = np.array([1.0, 2.0, 3.0]), np.zeros(12)
    decay_extra(xtab, 5.0, xnom, corr)
    np.testing.assert_allclose(xnom, [math.exp(-0.5), 2 * math.exp(-0.25), 3 * math.exp(-5 / 300)])
    np.testing.assert_allclose(corr[[1, 5]], [math.exp(-0.5) - 1, 2 * (math.exp(-0.25) - 1)])
    assert corr[[0, 2, 3, 4]].tolist() == [0, 0, 0, 0]
    x = np.zeros(18)
    x[15:] = [0.5, 0.25, 0.125]
    before_n, before_c = xnom.copy(), corr.copy()
    feed_back_extra(xtab, xnom, corr, x, 15)
    np.testing.assert_allclose(xnom - before_n, [0.5, 0.25, 0.125])
    np.testing.assert_allclose((corr - before_c)[[1, 5]], [0.5, 0.25])
    assert np.count_nonzero(corr - before_c) == 2

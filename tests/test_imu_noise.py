"""IMU noise model: the discrete process noise against closed forms and G Qc G^T.

References: the first-order Gauss-Markov process ``b' = -b / tau + w`` with white-noise
density ``q = 2 sigma^2 / tau`` (steady-state variance ``sigma^2``) and its discrete noise as
the integral ``int_0^dt exp(-2 s / tau) q ds`` (scipy quad); ``G Qc G^T dt`` built in numpy.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from imuflow.ins.attitude import quat_to_dcm, rotvec_to_quat
from imuflow.ins.ekf import Ekf, InitialSigma
from imuflow.ins.error_model import ACCEL_BIAS, ATT, GYRO_BIAS, N_STATES_SCALE, VEL
from imuflow.ins.imu_noise import (ImuNoise, bias_transition, gauss_markov_variance,
                                   process_noise)
from imuflow.sim.trajectory import from_segments


@pytest.mark.parametrize("dt", [1e-3, 0.1, 50.0])
def test_gauss_markov_variance_is_the_integral_of_its_white_noise(dt):
    sigma, tau = 2e-4, 30.0
    q = 2 * sigma**2 / tau
    ref = quad(lambda s: math.exp(-2 * s / tau) * q, 0.0, dt)[0]
    assert gauss_markov_variance(sigma, tau, 0.0, dt) == pytest.approx(ref, rel=1e-10)


def test_gauss_markov_noise_density_is_two_sigma_squared_over_tau():
    sigma, tau, dt = 3e-3, 100.0, 1e-6
    assert gauss_markov_variance(sigma, tau, 0.0, dt) / dt == pytest.approx(2 * sigma**2 / tau,
                                                                             rel=1e-7)


def test_random_walk_adds_its_density_squared_times_dt():
    assert gauss_markov_variance(0.0, math.inf, 1e-5, 4.0) == pytest.approx(4e-10, rel=1e-15)
    assert gauss_markov_variance(1e-3, math.inf, 1e-5, 4.0) == pytest.approx(4e-10, rel=1e-15)
    assert gauss_markov_variance(1e-3, 10.0, 1e-5, 4.0) == pytest.approx(
        1e-6 * (1 - math.exp(-0.8)) + 4e-10, rel=1e-14)


def test_bias_transition_is_the_exponential_decay():
    nz = ImuNoise(gyro_bias_tau_s=(10.0, 20.0, math.inf), accel_bias_tau_s=300.0)
    Phi = np.eye(15)
    bias_transition(nz.kernel_parameters(), 0.5, Phi)
    np.testing.assert_allclose(np.diag(Phi)[GYRO_BIAS:GYRO_BIAS + 3],
                               [math.exp(-0.05), math.exp(-0.025), 1.0], rtol=1e-15)
    np.testing.assert_allclose(np.diag(Phi)[ACCEL_BIAS:ACCEL_BIAS + 3], math.exp(-0.5 / 300),
                               rtol=1e-15)


def test_process_noise_is_g_qc_g_transpose_dt():
    nz = ImuNoise(gyro_arw=(1e-3, 2e-3, 3e-3), accel_vrw=(4e-3, 5e-3, 6e-3),
                  gyro_bias_instability=1e-4, gyro_bias_tau_s=50.0, gyro_rrw=1e-6,
                  accel_bias_instability=(1e-3, 2e-3, 3e-3), accel_bias_tau_s=math.inf,
                  accel_rw=1e-5)
    q = rotvec_to_quat([0.3, -0.2, 1.1])
    nav = np.concatenate([[0.7, 2.1, 100.0, 1.0, 2.0, 3.0], q])
    dt, k = 0.02, N_STATES_SCALE
    Q = np.full((k, k), np.nan)
    process_noise(nav, nz.kernel_parameters(), dt, k, Q)
    # G maps (gyro white, accel white) to the attitude (-C) and velocity (C) errors
    C = quat_to_dcm(q)
    G = np.zeros((k, 6))
    G[ATT:ATT + 3, 0:3] = -C
    G[VEL:VEL + 3, 3:6] = C
    Qc = np.diag(np.concatenate([nz.gyro_arw, nz.accel_vrw]) ** 2)
    ref = G @ Qc @ G.T * dt
    a = nz.arrays()
    ref[GYRO_BIAS:GYRO_BIAS + 3, GYRO_BIAS:GYRO_BIAS + 3] = np.diag(
        a["gyro_bias_instability"]**2 * (1 - np.exp(-2 * dt / 50.0)) + a["gyro_rrw"]**2 * dt)
    ref[ACCEL_BIAS:ACCEL_BIAS + 3, ACCEL_BIAS:ACCEL_BIAS + 3] = np.diag(a["accel_rw"]**2 * dt)
    np.testing.assert_allclose(Q, ref, rtol=1e-12, atol=1e-30)


def test_gauss_markov_bias_variance_relaxes_to_its_steady_state():
    tr = from_segments([{"kind": "static", "duration_s": 30}],
                       {"lat_deg": 40, "lon_deg": 120, "alt_m": 100}, 100.0)
    nz = ImuNoise(gyro_bias_instability=1e-4, gyro_bias_tau_s=10.0)
    ekf = Ekf(nz, initial=tr.state(0), sigma=InitialSigma(gyro_bias=3e-4, accel_bias=1e-12))
    ekf.process(tr.t_ns, tr.gyro, tr.accel)
    decay = math.exp(-2 * 30.0 / 10.0)
    assert ekf.covariance[GYRO_BIAS, GYRO_BIAS] == pytest.approx(
        3e-4**2 * decay + 1e-4**2 * (1 - decay), rel=3e-3)


def test_initial_bias_sigma_combines_turn_on_and_instability():
    a = ImuNoise(gyro_bias_init=3e-4, gyro_bias_instability=4e-4).arrays()
    np.testing.assert_allclose(a["gyro_bias_total"], 5e-4, rtol=1e-15)


def test_kernel_parameters_pack_the_fields_per_axis():
    nz = ImuNoise(gyro_arw=1.0, accel_vrw=2.0, gyro_bias_instability=3.0, gyro_bias_tau_s=4.0,
                  gyro_rrw=5.0, accel_bias_instability=6.0, accel_bias_tau_s=7.0, accel_rw=8.0)
    rows = np.repeat(np.arange(1.0, 9.0), 3).reshape(8, 3)
    np.testing.assert_array_equal(nz.kernel_parameters(), rows)


@pytest.mark.parametrize("field, value, match", [
    ("gyro_arw", -1.0, ">= 0"), ("accel_vrw", math.nan, ">= 0"), ("gyro_rrw", (1, 2), None),
    ("gyro_bias_tau_s", 0.0, "> 0"),
])
def test_bad_values_are_refused(field, value, match):
    with pytest.raises(ValueError, match=match):
        ImuNoise(**{field: value})



def test_extra_bias_components_become_table_rows_per_axis():
    from imuflow.ins.error_model import KIND_ACCEL, KIND_GYRO, XT_AXIS, XT_KIND, XT_SIGMA, XT_TAU

    nz = ImuNoise(gyro_bias_extra=[(2.0, (1.0, 2.0, 3.0)), (20.0, 4.0)],
                  accel_bias_extra=[(5.0, 6.0)])
    t = nz.extra_states()
    assert t.shape == (9, 5)
    np.testing.assert_array_equal(t[:, XT_KIND], [KIND_GYRO] * 6 + [KIND_ACCEL] * 3)
    np.testing.assert_array_equal(t[:, XT_AXIS], [0, 1, 2] * 3)
    np.testing.assert_array_equal(t[:, XT_TAU], [2.0] * 3 + [20.0] * 3 + [5.0] * 3)
    np.testing.assert_array_equal(t[:, XT_SIGMA], [1, 2, 3, 4, 4, 4, 6, 6, 6])


def test_extra_states_noise_and_transition_are_the_gauss_markov_ones():
    from imuflow.ins.imu_noise import extra_noise, extra_transition

    t = ImuNoise(gyro_bias_extra=[(30.0, 2e-4)]).extra_states()
    Q, Phi = np.zeros((18, 18)), np.eye(18)
    extra_noise(t, 0.5, 15, Q)
    extra_transition(t, 0.5, 15, Phi)
    q = 2 * 2e-4 ** 2 / 30.0
    ref = quad(lambda s: math.exp(-2 * s / 30.0) * q, 0.0, 0.5)[0]
    np.testing.assert_allclose(np.diag(Q)[15:], ref, rtol=1e-10)
    np.testing.assert_allclose(np.diag(Phi)[15:], math.exp(-0.5 / 30.0), rtol=1e-15)
    assert not Q[:15].any()


@pytest.mark.parametrize("extra", [[(0.0, 1.0)], [(1.0, -1.0)], [(1.0, (1.0, 2.0))], [(math.nan, 1.0)]])
def test_bad_extra_components_are_refused(extra):
    with pytest.raises(ValueError, match="tau_s > 0, sigma >= 0"):
        ImuNoise(gyro_bias_extra=extra)

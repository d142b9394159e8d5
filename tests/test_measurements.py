"""GNSS measurement models: innovations against an independently placed antenna, H against
finite differences of the innovation.

References: the antenna position from :func:`imuflow.ins.earth.ned_to_lla` (geodetic <-> ECEF,
exact) of the lever arm resolved with the true attitude; the antenna velocity by central
differences in time of that position along the navigation equations of ``ins_reference``;
the states of the finite differences displaced by ``ins_reference.displaced`` (the error
convention of :mod:`imuflow.ins.error_model`).
"""

import math

import numpy as np
import pytest

from ins_reference import displaced, navigation_rates, unpacked

from imuflow.ins import earth
from imuflow.ins.attitude import quat_to_dcm
from imuflow.ins.error_model import ATT, GYRO_BIAS, N_STATES_BIAS, POS, VEL
from imuflow.ins.measurements import (GnssMeasurement, gnss_position, gnss_velocity,
                                      imu_position)

Q_NB = np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3])
NAV = np.concatenate([[0.7, 2.1, 500.0, 60.0, 25.0, -3.0], Q_NB])
LEVER = np.array([2.0, 0.5, -1.5])   # antenna in the body frame, m
W_IB = np.array([0.1, -0.05, 0.3])   # body rate, rad/s: a lever-arm velocity of ~0.7 m/s
K = N_STATES_BIAS


def antenna_lla(nav, dt_s=0.0):
    """Geodetic antenna position ``dt_s`` after the state (IMU moved along its velocity)."""
    return earth.ned_to_lla(quat_to_dcm(nav[6:10]) @ LEVER + nav[3:6] * dt_s, *nav[:3])


def antenna_velocity(nav, h_s=1e-3):
    """NED velocity of the antenna: central difference in time of its geodetic position."""
    x = unpacked(nav)
    d = navigation_rates(x, np.zeros(3), W_IB)   # the specific force does not move it
    pts = []
    for s in (-h_s, h_s):
        lat, lon, h, v, C = (a + s * b for a, b in zip(x, d))
        u, _, w = np.linalg.svd(C)                 # back onto the rotations
        pts.append(earth.ned_to_lla((u @ w) @ LEVER, lat, lon, h))
    (la0, lo0, h0), (la1, lo1, h1) = pts
    rm, rn = earth.radii(nav[0])
    return np.array([(la1 - la0) * (rm + h0), (lo1 - lo0) * (rn + h0) * math.cos(la0),
                     -(h1 - h0)]) / (2 * h_s)


def fix_at(nav, dt_s=0.0):
    lat, lon, alt = antenna_lla(nav, dt_s)
    return GnssMeasurement(0, float(lat), float(lon), float(alt), np.array([1.0, 1.0, 2.0]),
                           antenna_velocity(nav), np.array([0.1, 0.1, 0.2]))


def innovation(nav, fix, dx=None, dt_s=0.0):
    """Position and velocity innovations of the state displaced by the error ``dx`` (15,)."""
    dx = np.zeros(K) if dx is None else dx
    est = displaced(nav, dx[:9])
    C = quat_to_dcm(est[6:10])
    w = W_IB + dx[GYRO_BIAS:GYRO_BIAS + 3]     # the estimated rate carries the bias error
    return np.concatenate([gnss_position(fix, est, C, LEVER, dt_s, K)[0],
                           gnss_velocity(fix, est, C, LEVER, w, K)[0]])


@pytest.mark.parametrize("dt_s", [0.0, 0.05])
def test_innovations_vanish_for_the_true_state(dt_s):
    z = innovation(NAV, fix_at(NAV, dt_s), dt_s=dt_s)
    assert np.abs(z[:3]).max() < 1e-5        # m: the lever arm and the 3 m moved to the fix
    # m/s: the model's rate w_nb includes the transport rate, the antenna's w_eb does not
    assert np.abs(z[3:]).max() < 1e-4


def test_h_equals_finite_differences_of_the_innovation():
    fix = fix_at(NAV)
    steps = np.array([1.0] * 3 + [0.01] * 3 + [1e-4] * 3 + [1e-4] * 3 + [1e-3] * 3)
    fd = np.zeros((6, K))
    for j, e in enumerate(steps):
        dx = np.zeros(K)
        dx[j] = e
        fd[:, j] = (innovation(NAV, fix, dx) - innovation(NAV, fix, -dx)) / (2 * e)
    C = quat_to_dcm(NAV[6:10])
    H = np.vstack([gnss_position(fix, NAV, C, LEVER, 0.0, K)[1],
                   gnss_velocity(fix, NAV, C, LEVER, W_IB, K)[1]])
    np.testing.assert_allclose(H[:3], fd[:3], atol=1e-6)
    # the velocity rows neglect the navigation-frame rate in the lever-arm term: it turns
    # C l with the attitude error, |w_in| |l| = 2e-4 m/s per rad
    w_in = earth.OMEGA_E + np.linalg.norm(NAV[3:5]) / earth.A
    np.testing.assert_allclose(H[3:], fd[3:], atol=2 * w_in * np.linalg.norm(LEVER))
    assert np.abs(H[:3, ATT:ATT + 3]).max() > 1.5 and np.abs(H[3:, ATT:ATT + 3]).max() > 0.2


def test_measurement_noise_is_the_stated_accuracy_squared():
    fix = fix_at(NAV)
    C = quat_to_dcm(NAV[6:10])
    np.testing.assert_array_equal(gnss_position(fix, NAV, C, LEVER, 0.0, K)[2], [1.0, 1.0, 4.0])
    np.testing.assert_allclose(gnss_velocity(fix, NAV, C, LEVER, W_IB, K)[2], [0.01, 0.01, 0.04])
    H = gnss_position(fix, NAV, C, LEVER, 0.0, K)[1]
    np.testing.assert_array_equal(H[:, POS:POS + 3], np.eye(3))
    np.testing.assert_array_equal(gnss_velocity(fix, NAV, C, LEVER, W_IB, K)[1][:, VEL:VEL + 3],
                                  np.eye(3))


def test_imu_position_undoes_the_lever_arm():
    lat, lon, alt = antenna_lla(NAV)
    lever_n = quat_to_dcm(NAV[6:10]) @ LEVER
    got = imu_position(float(lat), float(lon), float(alt), lever_n)
    rm, rn = earth.radii(NAV[0])
    assert (got[0] - NAV[0]) * rm == pytest.approx(0.0, abs=1e-6)
    assert (got[1] - NAV[1]) * rn * math.cos(NAV[0]) == pytest.approx(0.0, abs=1e-6)
    assert got[2] == pytest.approx(NAV[2], abs=1e-6)



def test_a_velocity_without_vertical_is_the_horizontal_rows_of_the_full_one():
    full = fix_at(NAV)
    horiz = GnssMeasurement(0, full.lat_rad, full.lon_rad, full.alt_m, full.pos_std_m,
                            np.array([full.vel_ned[0], full.vel_ned[1], np.nan]), full.vel_std_mps)
    C = quat_to_dcm(NAV[6:10])
    z3, H3, r3 = gnss_velocity(full, NAV, C, LEVER, W_IB, K)
    z2, H2, r2 = gnss_velocity(horiz, NAV, C, LEVER, W_IB, K)
    assert z2.shape == (2,) and H2.shape == (2, K) and r2.shape == (2,)
    np.testing.assert_array_equal(z2, z3[:2])
    np.testing.assert_array_equal(H2, H3[:2])
    np.testing.assert_array_equal(r2, r3[:2])


def test_the_two_component_velocity_update_is_the_textbook_kalman_update():
    """Position and horizontal velocity (5 rows) through the filter's gated Joseph update,
    against K = P H^T (H P H^T + R)^-1 written here."""
    from imuflow.ins.kalman import correct

    rng = np.random.default_rng(5)
    a = rng.normal(size=(K, K))
    P = a @ a.T * 0.01 + np.eye(K) * 0.1
    f = fix_at(NAV)
    f = GnssMeasurement(0, f.lat_rad + 1e-7, f.lon_rad - 2e-7, f.alt_m + 1.0, f.pos_std_m,
                        np.array([f.vel_ned[0] + 0.2, f.vel_ned[1] - 0.1, np.nan]), f.vel_std_mps)
    C = quat_to_dcm(NAV[6:10])
    yp, Hp, rp = gnss_position(f, NAV, C, LEVER, 0.0, K)
    yv, Hv, rv = gnss_velocity(f, NAV, C, LEVER, W_IB, K)
    y, H, r = np.concatenate([yp, yv]), np.vstack([Hp, Hv]), np.concatenate([rp, rv])
    assert y.shape == (5,)
    S = H @ P @ H.T + np.diag(r)
    Kg = P @ H.T @ np.linalg.inv(S)
    I_KH = np.eye(K) - Kg @ H
    P_ref = I_KH @ P @ I_KH.T + Kg @ np.diag(r) @ Kg.T
    x, Pk = np.zeros(K), P.copy()
    nis = correct(Pk, H, y, r, np.inf, x, np.empty(5))
    assert nis == pytest.approx(y @ np.linalg.solve(S, y), rel=1e-10)
    np.testing.assert_allclose(x, Kg @ y, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(Pk, P_ref, rtol=1e-8, atol=1e-12)


def test_the_receiver_error_state_enters_with_minus_identity_and_its_estimate_is_removed():
    from imuflow.ins.measurements import GnssMeasurement, gnss_position

    nav = np.array([0.7, 2.0, 100.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    fix = GnssMeasurement(0, 0.7, 2.0, 100.0, 2.0)
    z0, H0, r0 = gnss_position(fix, nav, np.eye(3), np.zeros(3), 0.0, 18)
    z, H, r = gnss_position(fix, nav, np.eye(3), np.zeros(3), 0.0, 18, 15, np.array([1.0, -2.0, 0.5]))
    np.testing.assert_array_equal(H[:, 15:18], -np.eye(3))
    np.testing.assert_array_equal(H[:, :15], H0[:, :15])
    assert not H0[:, 15:].any()
    # predicted minus (measured minus the estimated receiver error)
    np.testing.assert_allclose(z - z0, [1.0, -2.0, 0.5])
    np.testing.assert_array_equal(r, r0)

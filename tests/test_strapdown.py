"""Strapdown mechanization against physics: a static IMU stays put, the error-free paper
flight follows its truth, bias-driven drift follows the closed forms, coning is corrected."""

import math

import numpy as np
import pytest

from imuflow.ins import attitude as at
from imuflow.ins import earth
from imuflow.ins.strapdown import InsState, Strapdown
from imuflow.sim.trajectory import from_segments, paper_flight

D2R = math.pi / 180


def _pos_err(sol, lat, lon, alt):
    return earth.lla_to_ned(sol.lat_rad, sol.lon_rad, sol.alt_m, lat, lon, alt)


def _static_imu(lat, alt, roll, pitch, yaw, n, rate=100.0):
    """Ideal static IMU written here from the physics: Earth rate and gravity in the body."""
    cbn = at.euler_to_dcm(roll, pitch, yaw)
    g = float(earth.gravity(lat, alt))
    w_ie = np.array([earth.OMEGA_E * math.cos(lat), 0.0, -earth.OMEGA_E * math.sin(lat)])
    gyro = np.tile(cbn.T @ w_ie, (n, 1))
    accel = np.tile(cbn.T @ np.array([0.0, 0.0, -g]), (n, 1))
    t_ns = (np.arange(1, n + 1) * (1e9 / rate)).astype(np.int64)
    return t_ns, gyro, accel


def test_ideal_static_imu_stays_within_1m_over_1h():
    lat, lon, alt = 40 * D2R, 120 * D2R, 100.0
    roll, pitch, yaw = 2 * D2R, -3 * D2R, 30 * D2R
    t_ns, gyro, accel = _static_imu(lat, alt, roll, pitch, yaw, 360_000)
    st = InsState.from_euler(0, lat, lon, alt, [0, 0, 0], roll, pitch, yaw)
    sol = Strapdown(st).process(t_ns, gyro, accel)
    err = _pos_err(sol, lat, lon, alt)
    assert np.max(np.linalg.norm(err, axis=1)) < 1.0
    assert np.max(np.abs(sol.vel_ned)) < 1e-3
    assert at.quat_angle(sol.quat[-1], st.quat) < 1e-8


def test_error_free_paper_flight_within_1m_after_300s():
    tr = paper_flight(100.0)
    sol = Strapdown(tr.state(0)).process(tr.t_ns, tr.gyro, tr.accel)
    err = _pos_err(sol, tr.lat_rad, tr.lon_rad, tr.alt_m)
    assert np.linalg.norm(err[-1]) < 1.0  # measured: about 1 mm
    assert np.max(np.linalg.norm(err, axis=1)) < 1.0
    assert np.max(np.abs(sol.vel_ned - tr.vel_ned)) < 1e-3


def test_error_free_manoeuvres_follow_truth():
    segs = [{"kind": "static", "duration_s": 5}, {"kind": "accelerate", "duration_s": 20,
                                                  "to_speed_mps": 60},
            {"kind": "turn", "duration_s": 30, "rate_dps": 6},
            {"kind": "climb", "duration_s": 30, "climb_m": 200},
            {"kind": "turn", "duration_s": 20, "angle_deg": -90},
            {"kind": "accelerate", "duration_s": 15, "to_speed_mps": 0},
            {"kind": "turn", "duration_s": 10, "angle_deg": 180}]
    tr = from_segments(segs, {"lat_deg": 45, "lon_deg": 10, "alt_m": 100}, 100.0)
    sol = Strapdown(tr.state(0)).process(tr.t_ns, tr.gyro, tr.accel)
    err = _pos_err(sol, tr.lat_rad, tr.lon_rad, tr.alt_m)
    assert np.max(np.linalg.norm(err, axis=1)) < 0.05  # measured: 9 mm
    assert np.max(at.quat_angle(sol.quat, tr.quat)) < 1e-6


@pytest.mark.parametrize("axis", [0, 1])
def test_gyro_bias_drift_matches_g_b_t3_over_6(axis):
    # level, heading north: a gyro bias b about x (north) or y (east) tilts the platform
    # and the horizontal position error grows as g b t^3 / 6 (t << Schuler period)
    lat, lon, alt, b, T = 40 * D2R, 120 * D2R, 100.0, 1e-4, 30.0
    t_ns, gyro, accel = _static_imu(lat, alt, 0.0, 0.0, 0.0, int(T * 100))
    gyro[:, axis] += b
    sol = Strapdown(InsState(0, lat, lon, alt)).process(t_ns, gyro, accel)
    err = _pos_err(sol, lat, lon, alt)[-1]
    g = float(earth.gravity(lat, alt))
    closed = g * b * T**3 / 6
    # x bias tilts about north -> east error (+), y bias tilts about east -> north error (-)
    expected = np.array([0.0, closed, 0.0]) if axis == 0 else np.array([-closed, 0.0, 0.0])
    assert err[1 - axis] == pytest.approx(expected[1 - axis], rel=0.10)
    assert abs(err[axis]) < 0.1 * closed


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_accel_bias_drift_matches_b_t2_over_2(axis):
    lat, lon, alt, b, T = 40 * D2R, 120 * D2R, 100.0, 0.01, 30.0
    t_ns, gyro, accel = _static_imu(lat, alt, 0.0, 0.0, 0.0, int(T * 100))
    accel[:, axis] += b
    sol = Strapdown(InsState(0, lat, lon, alt)).process(t_ns, gyro, accel)
    err = _pos_err(sol, lat, lon, alt)[-1]
    assert err[axis] == pytest.approx(b * T**2 / 2, rel=0.10)


def _coning_imu(rate, beta, omega, T, lat):
    """Classical coning motion (Savage 1998): q(t) = [cos b/2, 0, sin b/2 cos wt, sin b/2 sin wt],
    body rate [-2 w sin^2(b/2), -w sin b sin wt, w sin b cos wt]. IMU means by Simpson's rule
    on 16 sub-steps; Earth rate and gravity added."""
    n, m = int(round(T * rate)), 16
    tf = np.arange(n * m + 1) / (rate * m)
    sb = math.sin(beta / 2)
    q = np.stack([np.full_like(tf, math.cos(beta / 2)), 0 * tf, sb * np.cos(omega * tf),
                  sb * np.sin(omega * tf)], -1)
    sbeta = math.sin(beta)
    w = np.stack([np.full_like(tf, -2 * omega * sb**2), -omega * sbeta * np.sin(omega * tf),
                  omega * sbeta * np.cos(omega * tf)], -1)
    c = at.quat_to_dcm(q)
    w_ie = np.array([earth.OMEGA_E * math.cos(lat), 0, -earth.OMEGA_E * math.sin(lat)])
    gvec = np.array([0, 0, -float(earth.gravity(lat, 0.0))])
    wi = w + np.einsum("nji,j->ni", c, w_ie)
    fi = np.einsum("nji,j->ni", c, gvec)
    wts = np.ones(m + 1)
    wts[1:-1:2], wts[2:-1:2] = 4, 2
    idx = np.arange(n)[:, None] * m + np.arange(m + 1)[None, :]
    gyro = np.einsum("nkj,k->nj", wi[idx], wts) / (3 * m)
    accel = np.einsum("nkj,k->nj", fi[idx], wts) / (3 * m)
    t_ns = np.round(np.arange(1, n + 1) * 1e9 / rate).astype(np.int64)
    return t_ns, gyro, accel, q[0], q[-1]


def test_coning_correction_removes_coning_drift():
    beta, omega, T, lat = 1 * D2R, 2 * math.pi * 5, 10.0, 40 * D2R
    errs = {}
    for rate in (100.0, 200.0):
        t_ns, gyro, accel, q0, q1 = _coning_imu(rate, beta, omega, T, lat)
        st = InsState(0, lat, 2.0, 0.0, [0, 0, 0], q0)
        for con in (False, True):
            sol = Strapdown(st, coning=con).process(t_ns, gyro, accel)
            errs[rate, con] = at.quat_angle(sol.quat[-1], q1)
    # uncorrected: the classical drift rate (w sin^2 b / 2)(1 - sin x / x), x = w h
    x = omega / 100.0
    closed = omega * math.sin(beta) ** 2 / 2 * (1 - math.sin(x) / x) * T
    assert errs[100.0, False] == pytest.approx(closed, rel=0.01)
    assert errs[100.0, True] < 0.05 * errs[100.0, False]
    # the corrected residual is fourth order in the sample interval
    assert errs[200.0, True] < errs[100.0, True] / 8


def test_streaming_equals_offline():
    tr = from_segments([{"kind": "turn", "duration_s": 20, "rate_dps": 5},
                        {"kind": "climb", "duration_s": 20, "gamma_deg": 5}],
                       {"speed_mps": 80}, 100.0)
    whole = Strapdown(tr.state(0)).process(tr.t_ns, tr.gyro, tr.accel)
    sd = Strapdown(tr.state(0))
    cuts = np.sort(np.random.default_rng(2).choice(np.arange(1, len(tr)), 25, replace=False))
    parts = [sd.process(tr.t_ns[a:b], tr.gyro[a:b], tr.accel[a:b])
             for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(tr)])]
    lat = np.concatenate([p.lat_rad for p in parts])
    q = np.concatenate([p.quat for p in parts])
    np.testing.assert_array_equal(lat, whole.lat_rad)
    np.testing.assert_array_equal(q, whole.quat)
    assert sd.state.t_ns == tr.t_ns[-1]


def test_increment_input_equals_rate_input():
    tr = from_segments([{"kind": "turn", "duration_s": 10, "rate_dps": 10}], {"speed_mps": 50}, 200)
    dt = 1 / 200
    a = Strapdown(tr.state(0)).process(tr.t_ns[1:], tr.gyro[1:], tr.accel[1:])
    b = Strapdown(tr.state(0), input="increment").process(tr.t_ns[1:], tr.gyro[1:] * dt,
                                                          tr.accel[1:] * dt)
    np.testing.assert_allclose(b.lat_rad, a.lat_rad, rtol=0, atol=1e-15)
    np.testing.assert_allclose(b.quat, a.quat, atol=1e-14)


def test_bad_input_is_refused():
    st = InsState(10, 0.5, 0.1, 0.0)
    sd = Strapdown(st)
    with pytest.raises(ValueError, match="rate"):
        Strapdown(st, input="angles")
    with pytest.raises(ValueError, match="shape"):
        sd.process(np.array([20]), np.zeros((1, 2)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="integer"):
        sd.process(np.array([20.0]), np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="increase"):
        sd.process(np.array([5]), np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="finite"):
        sd.process(np.array([20]), np.full((1, 3), np.nan), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="lat"):
        InsState(0, 2.0, 0.0, 0.0)

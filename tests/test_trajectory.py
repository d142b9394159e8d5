"""Trajectory generator: truth and error-free IMU against closed forms of the motion."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from imuflow.ins import attitude as at
from imuflow.ins import earth
from imuflow.ins.strapdown import Strapdown
from imuflow.sim.trajectory import from_segments, paper_flight

D2R = math.pi / 180
G0 = 9.80665


@pytest.fixture(scope="module")
def paper():
    return paper_flight(100.0)


def test_paper_flight_truth(paper):
    tr = paper
    assert len(tr) == 30001 and tr.rate_hz == 100.0
    np.testing.assert_array_equal(np.diff(tr.t_ns), 10_000_000)
    assert tr.lat_rad[0] == pytest.approx(40 * D2R) and tr.lon_rad[0] == pytest.approx(120 * D2R)
    np.testing.assert_allclose(tr.alt_m, 5000.0, atol=1e-9)
    np.testing.assert_allclose(tr.vel_ned, np.tile([300.0, 0, 0], (len(tr), 1)), atol=1e-12)
    np.testing.assert_allclose(tr.lon_rad, 120 * D2R, atol=1e-15)
    np.testing.assert_allclose(tr.euler, 0.0, atol=1e-15)
    # 300 s at 300 m/s is a 90 km arc of the meridian at 5000 m
    arc, _ = quad(lambda p: float(earth.radii(p)[0]) + 5000.0, tr.lat_rad[0], tr.lat_rad[-1],
                  epsabs=1e-8)
    assert arc == pytest.approx(90_000.0, abs=1e-4)


def test_paper_flight_imu_closed_forms(paper):
    tr = paper
    v, h = 300.0, 5000.0
    # mean over each interval = value at the interval's mid latitude to well below 1e-12
    lat = 0.5 * (tr.lat_rad[1:] + tr.lat_rad[:-1])
    rm, _ = earth.radii(lat)
    w = earth.OMEGA_E
    gyro = np.stack([w * np.cos(lat), -v / (rm + h) * np.ones_like(lat), -w * np.sin(lat)], -1)
    accel = np.stack([0 * lat, -2 * w * v * np.sin(lat), -earth.gravity(lat, h) + v**2 / (rm + h)],
                     -1)
    np.testing.assert_allclose(tr.gyro[1:], gyro, atol=1e-14)
    np.testing.assert_allclose(tr.accel[1:], accel, atol=1e-10)


def test_static_imu_senses_earth_rate_and_gravity():
    tr = from_segments([{"kind": "static", "duration_s": 10}],
                       {"lat_deg": -33, "lon_deg": 151, "alt_m": 50, "heading_deg": 70,
                        "roll_deg": 5, "pitch_deg": -10}, 100.0)
    cbn = at.euler_to_dcm(5 * D2R, -10 * D2R, 70 * D2R)
    lat = -33 * D2R
    np.testing.assert_allclose(tr.gyro, np.tile(cbn.T @ earth.earth_rate_ned(lat), (len(tr), 1)),
                               atol=1e-18)
    np.testing.assert_allclose(tr.accel, np.tile(-cbn.T @ earth.gravity_ned(lat, 50.0),
                                                 (len(tr), 1)), atol=1e-14)
    np.testing.assert_allclose(tr.vel_ned, 0.0)
    np.testing.assert_allclose(np.linalg.norm(tr.gyro, axis=1), earth.OMEGA_E, rtol=1e-14)


def test_coordinated_turn():
    V, r = 100.0, 3 * D2R
    tr = from_segments([{"kind": "turn", "duration_s": 40, "rate_dps": 3, "ramp_s": 4}],
                       {"speed_mps": V, "alt_m": 1000}, 100.0)
    # heading change rate * (duration - ramp)
    assert tr.euler[-1, 2] == pytest.approx(r * 36, abs=1e-9)
    mid = len(tr) // 2
    bank = math.atan(V * r / G0)
    assert tr.euler[mid, 0] == pytest.approx(bank, abs=1e-12)
    # body z carries gravity and the centripetal force; no side force beyond the (local g -
    # g0) mismatch of the bank definition; both up to the Coriolis term 2 W V = 0.015 m/s^2
    g = float(earth.gravity(tr.lat_rad[mid], 1000.0))
    assert abs(tr.accel[mid, 1]) < 2e-2
    assert tr.accel[mid, 2] == pytest.approx(-(g * math.cos(bank) + V * r * math.sin(bank)),
                                             abs=2.0 * earth.OMEGA_E * V)
    # centripetal acceleration V * r from the truth velocity
    acc = np.linalg.norm((tr.vel_ned[mid + 1] - tr.vel_ned[mid - 1]) / 0.02)
    assert acc == pytest.approx(V * r, rel=1e-6)
    np.testing.assert_allclose(np.linalg.norm(tr.vel_ned, axis=1), V, rtol=1e-12)
    np.testing.assert_allclose(tr.alt_m, 1000.0, atol=1e-9)


def test_turntable_yaw_at_rest():
    tr = from_segments([{"kind": "turn", "duration_s": 10, "angle_deg": 90}], {}, 100.0)
    np.testing.assert_allclose(tr.vel_ned, 0.0)
    assert tr.euler[-1, 2] == pytest.approx(math.pi / 2, abs=1e-12)
    assert np.max(tr.gyro[:, 2]) == pytest.approx(90 * D2R / (10 - 2), rel=1e-3)


def test_climb_reaches_its_height_and_pitches_along_the_path():
    tr = from_segments([{"kind": "climb", "duration_s": 60, "climb_m": 500}],
                       {"speed_mps": 80, "alt_m": 200}, 100.0)
    assert tr.alt_m[-1] - 200 == pytest.approx(500.0, abs=1e-3)
    gamma = -np.arcsin(tr.vel_ned[:, 2] / np.linalg.norm(tr.vel_ned, axis=1))
    np.testing.assert_allclose(tr.euler[:, 1], gamma, atol=1e-12)
    assert tr.euler[-1, 1] == pytest.approx(0.0, abs=1e-12)
    tr = from_segments([{"kind": "climb", "duration_s": 30, "gamma_deg": -4}], {"speed_mps": 50})
    assert tr.vel_ned[len(tr) // 2, 2] == pytest.approx(50 * math.sin(4 * D2R), rel=1e-12)


def test_accelerate():
    tr = from_segments([{"kind": "accelerate", "duration_s": 12, "to_speed_mps": 40},
                        {"kind": "accelerate", "duration_s": 12, "accel_mps2": -2}], {}, 100.0)
    i = int(6 * 100)
    a = 40.0 / (12 - 2)
    assert np.linalg.norm(tr.vel_ned[1200]) == pytest.approx(40.0, abs=1e-9)
    assert tr.accel[i, 0] == pytest.approx(a, abs=1e-3)  # specific force along x
    assert np.linalg.norm(tr.vel_ned[-1]) == pytest.approx(20.0, abs=1e-9)


def test_error_free_imu_at_1khz_integrates_to_truth():
    segs = [{"kind": "accelerate", "duration_s": 10, "to_speed_mps": 50},
            {"kind": "turn", "duration_s": 20, "angle_deg": 120},
            {"kind": "climb", "duration_s": 20, "gamma_deg": 10}]
    tr = from_segments(segs, {"lat_deg": 60, "lon_deg": -20}, 1000.0)
    assert len(tr) == 50_001
    sol = Strapdown(tr.state(0)).process(tr.t_ns, tr.gyro, tr.accel)
    err = earth.lla_to_ned(sol.lat_rad, sol.lon_rad, sol.alt_m, tr.lat_rad, tr.lon_rad, tr.alt_m)
    assert np.max(np.linalg.norm(err, axis=1)) < 1e-3


def test_long_trajectory_is_seamless_across_blocks():
    # more samples than one generation block (131072): no step at the seam
    tr = from_segments([{"kind": "straight", "duration_s": 1400}], {"speed_mps": 250}, 100.0)
    d2 = np.diff(tr.lat_rad, 2)
    assert np.max(np.abs(d2 - np.median(d2))) < 1e-15
    sol = Strapdown(tr.state(0)).process(tr.t_ns, tr.gyro, tr.accel)
    err = earth.lla_to_ned(sol.lat_rad[-1], sol.lon_rad[-1], sol.alt_m[-1], tr.lat_rad[-1],
                           tr.lon_rad[-1], tr.alt_m[-1])
    assert np.linalg.norm(err) < 1.0


def test_times_for_a_rate_that_does_not_divide_a_second():
    tr = from_segments([{"kind": "static", "duration_s": 2}], {"t0_ns": 5}, 3.0)
    np.testing.assert_array_equal(tr.t_ns, [5, 333333338, 666666672, 1000000005, 1333333338,
                                            1666666672, 2000000005])


@pytest.mark.parametrize("segs,start,msg", [
    ([{"kind": "loop", "duration_s": 1}], {}, "kind"),
    ([{"kind": "straight"}], {}, "duration_s"),
    ([{"kind": "static", "duration_s": 5}], {"speed_mps": 10}, "speed 0"),
    ([{"kind": "turn", "duration_s": 5, "rate_dps": 1, "angle_deg": 5}], {}, "exactly one"),
    ([{"kind": "turn", "duration_s": 5, "rate_dps": 1, "ramp_s": 3}], {}, "ramp_s"),
    ([{"kind": "climb", "duration_s": 5, "gamma_deg": 3}], {}, "speed > 0"),
    ([{"kind": "straight", "duration_s": 5, "speed": 3}], {}, "unknown key"),
    ([{"kind": "straight", "duration_s": 5}], {"latitude": 3}, "unknown key"),
    ([{"kind": "accelerate", "duration_s": 5, "to_speed_mps": -5}], {}, "negative"),
    ([], {}, "non-empty"),
])
def test_bad_scenarios_are_refused(segs, start, msg):
    with pytest.raises(ValueError, match=msg):
        from_segments(segs, start, 100.0)


def test_a_streamed_trajectory_equals_the_whole_one_whatever_the_windows():
    """TrajectoryStream (bounded memory: one block and the window) against from_segments
    over a flight of static, turn, climb and straight segments, read in windows of random
    lengths that cross its blocks; every value identical."""
    from imuflow.sim.trajectory import TrajectoryStream

    segs = [{"kind": "static", "duration_s": 3.0},
            {"kind": "accelerate", "duration_s": 10.0, "to_speed_mps": 40.0},
            {"kind": "turn", "duration_s": 12.0, "angle_deg": 90.0},
            {"kind": "climb", "duration_s": 10.0, "climb_m": 50.0},
            {"kind": "straight", "duration_s": 1400.0}]      # past one block of 131072 rows
    whole = from_segments(segs, {"lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 100.0}, 100.0)
    stream = TrajectoryStream(segs, {"lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 100.0}, 100.0)
    assert len(stream) == len(whole) == 143501
    rng = np.random.default_rng(3)
    k = 0
    while k < len(whole):
        k1 = k + int(rng.integers(1, 2500))
        r = stream.rows(k, k1)
        k1 = min(k1, len(whole))
        for name in ("t_ns", "lat_rad", "lon_rad", "alt_m", "vel_ned", "quat", "gyro", "accel"):
            np.testing.assert_array_equal(r[name], getattr(whole, name)[k:k1], err_msg=name)
        assert len(stream._held["lat"]) <= 131072 + 2500    # bounded: a block and a window
        k = k1
    with pytest.raises(ValueError, match="in order"):
        stream.rows(0, 10)

"""imuflow.ins.aligner: which alignment ``auto`` picks from what is wired and what the data
allow, the attitude each method gives (against the attitude the test's IMU and field were
made from: scipy rotations, the WMM field of pygeomag), and why it gives none."""

import math

import numpy as np
import pytest
from pygeomag import GeoMag
from scipy.spatial.transform import Rotation

from imuflow.ins import noise
from imuflow.ins.aligner import Aligner
from imuflow.ins.earth import gravity
from imuflow.ins.measurements import GnssMeasurement

LAT, LON, ALT = -35.3633, 149.1652, 584.0
YEAR = 2026.5
T0 = 10_000_000_000


def imu_at_rest(roll_deg, pitch_deg, yaw_deg, n=50, rate=50.0, turn_rad_s=0.0):
    """(t, gyro, accel) of an IMU at rest with the given attitude (specific force -g up)."""
    c_nb = Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True).inv()
    f = c_nb.apply([0.0, 0.0, -gravity(math.radians(LAT), ALT)])
    t = T0 - ((n - 1 - np.arange(n)) * (1e9 / rate)).astype(np.int64)
    return t, np.tile([0.0, 0.0, turn_rad_s], (n, 1)), np.tile(f, (n, 1))


def fix(t_ns=T0, vel=None, lat=LAT, lon=LON):
    return GnssMeasurement(t_ns, math.radians(lat), math.radians(lon), ALT, (2.0, 2.0, 4.0),
                           None if vel is None else np.asarray(vel, float),
                           None if vel is None else np.array([0.3, 0.3, 0.3]))


def body_field(roll_deg, pitch_deg, yaw_deg):
    r = GeoMag().calculate(glat=LAT, glon=LON, alt=ALT / 1000, time=YEAR)
    c_nb = Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True).inv()
    return c_nb.apply(np.array([r.x, r.y, r.z]) * 1e-9)


def aligner(method="auto", **kw):
    return Aligner(method, noise=noise.datasheet(), year=YEAR, **kw)


def test_auto_takes_the_gnss_course_when_moving_even_without_vertical_velocity():
    a = aligner()
    a.add_imu(*imu_at_rest(1.0, -2.0, 0.0))
    got = a.attempt(fix(vel=[10.0, 10.0, math.nan]), T0)
    assert got.method == "gnss_velocity" and got.yaw == pytest.approx(math.pi / 4)
    assert math.degrees(got.roll) == pytest.approx(1.0) and math.degrees(got.pitch) == pytest.approx(-2.0)


def test_auto_takes_the_magnetometer_when_slow_and_level_with_the_wmm_declination():
    a = aligner()
    a.add_imu(*imu_at_rest(3.0, -4.0, 140.4))
    a.add_mag(np.array([T0]), body_field(3.0, -4.0, 140.4)[None])
    got = a.attempt(fix(vel=[0.5, 0.3, math.nan]), T0)
    assert got.method == "mag" and "WMM" in got.text
    assert math.degrees(got.yaw) == pytest.approx(140.4, abs=1e-6)
    assert got.std[2] == pytest.approx(math.radians(10.0))         # mag_heading_std_rad


def test_without_magnetometer_or_speed_it_says_why():
    a = aligner()
    a.add_imu(*imu_at_rest(0.0, 0.0, 30.0))
    assert a.attempt(fix(vel=[1.9, 0.0, math.nan]), T0) is None
    assert "GNSS speed 1.9 m/s, below the 5 m/s" in a.reason
    assert "no magnetometer wired" in a.reason
    assert "gyros too poor to gyrocompass" in a.reason


def test_a_field_that_is_not_the_earths_is_refused():
    a = aligner()
    a.add_imu(*imu_at_rest(0.0, 0.0, 30.0))
    a.add_mag(np.array([T0]), np.array([[0.0, 0.0, 1e-6]]))
    assert a.attempt(fix(), T0) is None
    assert "magnetometer reads 1.0 uT: not the Earth's field" in a.reason


def test_too_short_says_how_long_it_needs():
    a = aligner()
    a.add_imu(*imu_at_rest(0.0, 0.0, 0.0, n=20))      # 0.38 s at 50 Hz
    assert a.attempt(fix(vel=[20.0, 0.0, 0.0]), T0) is None
    assert a.reason == "too short to align: needs 0.90 s of IMU before a fix, has 0.38 s"


def test_a_fix_without_velocity_takes_the_course_of_the_position_change():
    a = aligner()
    a.add_imu(*imu_at_rest(0.0, 0.0, 0.0))
    assert a.attempt(fix(T0 - 1_000_000_000), T0) is None          # no earlier fix yet
    # 20 m/s towards the east over 1 s
    dlon = math.degrees(20.0 / (6378137.0 * math.cos(math.radians(LAT))))
    got = a.attempt(fix(T0, lon=LON + dlon), T0)
    assert got.method == "gnss_velocity" and "position change" in got.text
    assert math.degrees(got.yaw) == pytest.approx(90.0, abs=0.2)
    assert got.vel_ned[1] == pytest.approx(20.0, rel=0.01)
    # its accuracy: two 2 m positions over 1 s, sqrt(2) * 2 m/s per axis
    assert got.vel_std_mps[0] == pytest.approx(2 * math.sqrt(2))


def test_accelerating_is_not_levelled_for_a_magnetometer_heading():
    a = aligner()
    t, g, f = imu_at_rest(0.0, 0.0, 0.0)
    a.add_imu(t, g, f * 1.2)
    a.add_mag(np.array([T0]), body_field(0.0, 0.0, 0.0)[None])
    assert a.attempt(fix(), T0) is None and "accelerating (specific force 20 % off" in a.reason


def test_attitude_method_takes_the_autopilots_attitude_at_the_fix():
    a = aligner("attitude")
    a.add_imu(*imu_at_rest(0.0, 0.0, 0.0))
    assert a.attempt(fix(), T0) is None and "no attitude input wired" in a.reason
    a.add_attitude(np.array([T0 - 2_000_000_000, T0 - 100_000_000]),
                   np.radians([[1.0, 2.0, 3.0], [4.0, 5.0, 140.4]]))
    got = a.attempt(fix(), T0)
    assert got.method == "attitude" and np.degrees([got.roll, got.pitch, got.yaw]) == \
        pytest.approx([4.0, 5.0, 140.4])


def test_levelling_in_a_turn_widens_the_tilt_sigma():
    """In a coordinated turn the specific force is along the body z axis: levelling reads
    level while the bank is atan(w v / g); the sigma is widened to that."""
    w, v = math.radians(6.0), 20.0
    a = aligner()
    a.add_imu(*imu_at_rest(0.0, 0.0, 0.0, turn_rad_s=w))
    got = a.attempt(fix(vel=[v, 0.0, 0.0]), T0)
    bias = float(np.sqrt(np.mean(noise.datasheet().arrays()["gyro_bias_total"] ** 2)))
    want = math.atan2((w - 3 * bias) * v, gravity(math.radians(LAT), ALT))
    assert got.std[0] == pytest.approx(want) and got.std[1] == pytest.approx(want)


def test_an_unknown_method_is_refused():
    with pytest.raises(ValueError, match="accepted: auto, gnss, gnss_velocity"):
        Aligner("compass")

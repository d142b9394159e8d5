"""imuflow.ins.magnetic: the tilt-compensated magnetometer heading against the World Magnetic
Model's field (pygeomag) rotated into the body by a known attitude (scipy's rotations), and
the declination against pygeomag directly."""

import math

import numpy as np
import pytest
from pygeomag import GeoMag
from scipy.spatial.transform import Rotation

from imuflow.ins import magnetic

CANBERRA = (-35.3633, 149.1652, 584.0)


def field_ned(lat_deg, lon_deg, alt_m, year):
    """WMM field in NED (north, east, down), T."""
    r = GeoMag().calculate(glat=lat_deg, glon=lon_deg, alt=alt_m / 1000.0, time=year)
    return np.array([r.x, r.y, r.z]) * 1e-9, r.d


@pytest.mark.parametrize("roll,pitch,yaw", [(0, 0, 0), (0, 0, 140.4), (5, -3, -100), (-12, 8, 33),
                                            (20, 15, 179)])
def test_heading_of_the_wmm_field_rotated_by_a_known_attitude(roll, pitch, yaw):
    b_ned, d_deg = field_ned(*CANBERRA, 2026.5)
    # body = C_n^b * field; scipy's "ZYX" (yaw, pitch, roll) is C_b^n
    c_bn = Rotation.from_euler("ZYX", [yaw, pitch, roll], degrees=True)
    b_body = c_bn.inv().apply(b_ned)
    got = magnetic.mag_heading(b_body, math.radians(roll), math.radians(pitch),
                               math.radians(d_deg))
    err = (math.degrees(got) - yaw + 180.0) % 360.0 - 180.0
    assert abs(err) < 1e-9


def test_a_wrong_tilt_turns_the_heading_by_about_tan_inclination():
    """Why the alignment levels first: 1 deg of roll error on a field inclined by -66 deg."""
    b_ned, d_deg = field_ned(*CANBERRA, 2026.5)
    d = math.radians(d_deg)
    # facing magnetic north: the horizontal field along x, a roll error mixes z into y
    b_body = Rotation.from_euler("ZYX", [d_deg, 0.0, 0.0], degrees=True).inv().apply(b_ned)
    inc = math.atan2(b_ned[2], math.hypot(b_ned[0], b_ned[1]))
    got = magnetic.mag_heading(b_body, math.radians(1.0), 0.0, d)
    assert abs(abs(math.degrees(got - d)) - abs(math.tan(inc))) < 0.05


def test_declination_is_the_wmm_one():
    lat, lon, alt = CANBERRA
    _, d_deg = field_ned(lat, lon, alt, 2025.5)
    assert magnetic.declination(math.radians(lat), math.radians(lon), alt, 2025.5) == \
        pytest.approx(math.radians(d_deg), abs=1e-12)
    assert 11.0 < d_deg < 14.0          # Canberra: about 12.7 deg east


def test_decimal_year():
    import datetime as dt

    t = dt.datetime(2025, 7, 2, 12, tzinfo=dt.timezone.utc).timestamp()
    assert magnetic.decimal_year(t) == pytest.approx(2025.5, abs=1e-3)

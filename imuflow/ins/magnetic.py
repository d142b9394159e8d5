"""The Earth's magnetic field for heading: declination from the World Magnetic Model and the
tilt-compensated magnetometer heading.

Provides
--------
- :func:`declination`: the angle from true to magnetic north (east positive) at a place and
  date, from the World Magnetic Model (NOAA/BGS WMM2025, through ``pygeomag``; Chulliat et
  al., "The US/UK World Magnetic Model for 2025-2030", NOAA Technical Report, 2024).
- :func:`decimal_year`: the date a declination is computed for, from Unix time.
- :func:`to_level`: a body-frame vector in the level (heading) frame, ``Ry(pitch) Rx(roll) v``.
- :func:`mag_heading`: true heading from a body-frame field, a roll and pitch and the
  declination: in the level frame the field reads ``H [cos(D - psi), sin(D - psi), .]``, so
  ``psi = D + atan2(-m_y, m_x)`` (Groves 2013, section 6.1.1, eqs. 6.3-6.5).
- :data:`EARTH_FIELD_RANGE_T`: the range of the Earth's field strength at the surface; a
  magnetometer reading outside it is not the Earth's field (a disturbance, a unit error).

Units: rad, T; body FRD, NED.
"""

from __future__ import annotations

import datetime as _dt
import math
from functools import lru_cache

import numpy as np

__all__ = ["EARTH_FIELD_RANGE_T", "declination", "decimal_year", "to_level", "mag_heading"]

EARTH_FIELD_RANGE_T = (20e-6, 70e-6)
"""The Earth's field strength at the surface lies within 22-67 uT (WMM2025 charts), T."""


def decimal_year(unix_s: float) -> float:
    """The date of Unix time ``unix_s`` (s) as a decimal year (2025.5 is early July 2025)."""
    d = _dt.datetime.fromtimestamp(unix_s, _dt.timezone.utc)
    start = _dt.datetime(d.year, 1, 1, tzinfo=_dt.timezone.utc)
    end = _dt.datetime(d.year + 1, 1, 1, tzinfo=_dt.timezone.utc)
    return d.year + (d - start).total_seconds() / (end - start).total_seconds()


@lru_cache(maxsize=1)
def _model():
    from pygeomag import GeoMag

    return GeoMag()


def declination(lat_rad: float, lon_rad: float, alt_m: float, year: float) -> float:
    """Magnetic declination (rad, east of true north positive) from the WMM.

    Parameters
    ----------
    lat_rad, lon_rad : geodetic position, rad
    alt_m : height, m (above the ellipsoid; MSL is as good: the field changes ~1e-5 per m)
    year : decimal year; outside the model's 5-year life the model is extrapolated (the
        declination drifts by about 0.1 deg a year)
    """
    r = _model().calculate(glat=math.degrees(lat_rad), glon=math.degrees(lon_rad),
                           alt=alt_m / 1000.0, time=float(year), allow_date_outside_lifespan=True)
    return math.radians(r.d)


def to_level(v, roll, pitch):
    """Body-frame vector(s) ``v`` (..., 3) in the level frame: ``Ry(pitch) Rx(roll) v``
    (the frame of the heading: x forward along the horizontal, z down)."""
    v = np.asarray(v, dtype=float)
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    y1 = cr * v[..., 1] - sr * v[..., 2]
    z1 = sr * v[..., 1] + cr * v[..., 2]
    return np.stack([cp * v[..., 0] + sp * z1, y1, -sp * v[..., 0] + cp * z1], axis=-1)


def mag_heading(field_b, roll, pitch, declination_rad):
    """True heading (rad, in (-pi, pi]) from the body-frame magnetic field ``field_b`` (..., 3)
    (any unit), roll and pitch (rad) and the declination (rad)."""
    m = to_level(field_b, roll, pitch)
    psi = declination_rad + np.arctan2(-m[..., 1], m[..., 0])
    return np.arctan2(np.sin(psi), np.cos(psi))

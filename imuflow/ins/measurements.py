"""GNSS measurement models of the error-state filter: innovation, H and R.

A measurement is used as ``z = Z_ins - Z = H x + v`` (Groves 2013, chapter 14, for the
loosely coupled position and velocity): ``Z_ins`` predicted from the INS state, ``Z`` the
measured value, ``x`` the error state of :mod:`imuflow.ins.error_model`, ``v`` white with
diagonal covariance ``R``.

Provides
--------
- :class:`GnssMeasurement`: one GNSS fix (antenna position, optional velocity, accuracies).
- :func:`gnss_position`: the antenna position with the lever arm, in NED metres; the
  prediction is moved along the velocity from the last IMU sample to the fix time; with the
  receiver's correlated error as states, minus that error.
- :func:`gnss_velocity`: the antenna velocity, with the lever-arm rotation term
  ``C_b^n (w_nb x l)``.
- :func:`imu_position`: the IMU position under an antenna position (the lever arm undone),
  for a reset to a fix.

Units: rad, m, m/s, rad/s; lever arm in the body frame (FRD), m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .earth import OMEGA_E, radii
from .error_model import ATT, GYRO_BIAS, POS, VEL

__all__ = ["GnssMeasurement", "gnss_position", "gnss_velocity", "imu_position"]


def _skew(v):
    """``[v x]`` of one vector: attitude.skew serves (..., 3) arrays and takes ten times as
    long for one; this runs three times per fix."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass
class GnssMeasurement:
    """One GNSS fix.

    Attributes
    ----------
    t_ns : int
        Time of validity (sensor time base), ns.
    lat_rad, lon_rad, alt_m : float
        Antenna position, rad, rad, m above the ellipsoid.
    pos_std_m : float or (3,)
        1-sigma north, east, down (one number: all three), m.
    vel_ned : (3,) or None
        Antenna velocity, m/s; a component that is NaN is not measured (a receiver that
        gives ground speed and course has no vertical velocity).
    vel_std_mps : float or (3,) or None
        1-sigma of each velocity component, m/s (default 0.1 m/s when a velocity is given).
    fix_type : int
        0/1 none, 2 = 2D, 3 = 3D, >3 DGPS/RTK (MAVLink GPS_FIX_TYPE numbering).
    """

    t_ns: int
    lat_rad: float
    lon_rad: float
    alt_m: float
    pos_std_m: object = 3.0
    vel_ned: object = None
    vel_std_mps: object = None
    fix_type: int = 3


def gnss_position(fix: GnssMeasurement, nav, C, lever_b, dt_s, k, error_state=None,
                  error_nominal=None):
    """Linearised antenna-position measurement.

    Parameters
    ----------
    fix : GnssMeasurement
    nav : (10,)
        Packed INS state (``strapdown.NAV_FIELDS``) at the last IMU sample.
    C : (3, 3)
        ``C_b^n`` of that state.
    lever_b : (3,)
        Antenna position relative to the IMU in the body frame, m.
    dt_s : float
        Fix time minus the state's time, s.
    k : int
        Number of error states.
    error_state : int, optional
        First of the receiver's correlated-error states (N, E, D; measured minus true, m),
        None without them.
    error_nominal : (3,), optional
        The filter's estimate of that error, removed from the measurement.

    Returns
    -------
    z : (3,)
        Predicted minus measured antenna position, NED, m.
    H : (3, k)
        ``dz/dx``: identity on the position error, ``[C l x]`` on the attitude error, minus
        identity on the receiver error (``z = dr - e - v``).
    r : (3,)
        Measurement variances, m^2.
    """
    lat, lon, h = nav[0], nav[1], nav[2]
    v = nav[3:6]
    rm, rn = radii(lat)
    lever_n = C @ lever_b
    z = np.array([lever_n[0] + v[0] * dt_s - (fix.lat_rad - lat) * (rm + h),
                  lever_n[1] + v[1] * dt_s - (fix.lon_rad - lon) * (rn + h) * math.cos(lat),
                  lever_n[2] + v[2] * dt_s + (fix.alt_m - h)])
    H = np.zeros((3, k))
    H[0, POS] = H[1, POS + 1] = H[2, POS + 2] = 1.0
    # the estimated C = (I - [psi x]) C_true puts the lever arm off by psi x (C l)
    H[:, ATT:ATT + 3] = _skew(lever_n)
    if error_state is not None:
        H[0, error_state] = H[1, error_state + 1] = H[2, error_state + 2] = -1.0
        if error_nominal is not None:
            z = z + error_nominal
    return z, H, np.square(fix.pos_std_m)


def gnss_velocity(fix: GnssMeasurement, nav, C, lever_b, omega_ib_b, k):
    """Linearised antenna-velocity measurement.

    Parameters
    ----------
    fix : GnssMeasurement
        With ``vel_ned`` and ``vel_std_mps``.
    nav, C, lever_b, k
        As for :func:`gnss_position`.
    omega_ib_b : (3,)
        Corrected body rate of the last IMU sample, rad/s.

    Returns
    -------
    z : (m,)
        Predicted minus measured antenna velocity, NED, m/s, of the ``m`` components the fix
        measures (its finite ones, in N, E, D order: 2 for a receiver without vertical
        velocity).
    H : (m, k)
        Identity on the velocity error, ``[C (w_nb x l) x]`` on the attitude error,
        ``-C [l x]`` on the gyro bias error.
    r : (m,)
        Measurement variances, (m/s)^2.
    """
    lat, h = nav[0], nav[2]
    v = nav[3:6]
    sl, cl = math.sin(lat), math.cos(lat)
    rm, rn = radii(lat)
    w_in = np.array([OMEGA_E * cl + v[1] / (rn + h), -v[0] / (rm + h),
                     -OMEGA_E * sl - v[1] * sl / cl / (rn + h)])
    w_nb = omega_ib_b - C.T @ w_in
    lever_rate_n = C @ np.cross(w_nb, lever_b)
    z = v + lever_rate_n - fix.vel_ned
    H = np.zeros((3, k))
    H[0, VEL] = H[1, VEL + 1] = H[2, VEL + 2] = 1.0
    H[:, ATT:ATT + 3] = _skew(lever_rate_n)
    H[:, GYRO_BIAS:GYRO_BIAS + 3] = -C @ _skew(lever_b)
    r = np.square(np.broadcast_to(np.asarray(fix.vel_std_mps, dtype=float), (3,)))
    have = np.isfinite(z)
    if have.all():
        return z, H, r
    return z[have], np.ascontiguousarray(H[have]), r[have]


def imu_position(lat_rad, lon_rad, alt_m, lever_n):
    """Position of the IMU under an antenna at (lat, lon, alt) with the lever arm ``lever_n``
    (NED, m): ``(lat, lon, alt)`` of the IMU, rad, rad, m."""
    rm, rn = radii(lat_rad)
    return (lat_rad - lever_n[0] / (rm + alt_m),
            lon_rad - lever_n[1] / ((rn + alt_m) * math.cos(lat_rad)),
            alt_m + lever_n[2])

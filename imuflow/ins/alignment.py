"""Initial alignment: levelling, gyrocompassing, heading from GNSS velocity, state from a fix.

Provides
--------
- :func:`level`: roll and pitch from the mean specific force of a non-accelerating IMU.
- :func:`gyrocompass`: heading from the mean angular rate (Earth rate) once levelled.
- :func:`coarse_align_static`: both, with 1-sigma accuracies from the IMU noise model and a
  decision whether the gyro grade allows gyrocompassing.
- :func:`heading_from_velocity`: course over ground from GNSS velocity once moving.
- :func:`state_from_fix`: a :class:`~imuflow.ins.strapdown.InsState` from a GNSS fix and an
  attitude.

References: Groves 2013, section 5.6.2 (coarse alignment, eqs. 5.101-5.104); Titterton and
Weston, "Strapdown Inertial Navigation Technology", 2nd ed., section 10.2 (accuracy
sigma_tilt ~ b_a / g, sigma_heading ~ b_g / (W cos lat)).

Units: rad, rad/s, m/s^2, m/s. Body FRD, NED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .earth import OMEGA_E, gravity
from .strapdown import InsState

__all__ = [
    "Alignment",
    "level",
    "gyrocompass",
    "coarse_align_static",
    "heading_from_velocity",
    "state_from_fix",
]


@dataclass
class Alignment:
    """Result of a coarse alignment.

    Attributes
    ----------
    roll, pitch : float
        rad.
    yaw : float
        rad; NaN when the heading could not be determined.
    std : ndarray (3,)
        1-sigma of roll, pitch, yaw, rad (yaw: inf when unknown).
    gyrocompassed : bool
        True when the yaw came from the gyros.
    """

    roll: float
    pitch: float
    yaw: float
    std: np.ndarray
    gyrocompassed: bool


def level(accel_mean):
    """Roll and pitch (rad) from the mean specific force ``accel_mean`` (..., 3), m/s^2, FRD.

    At rest ``f^b = C_n^b [0, 0, -g]``, so ``roll = atan2(-f_y, -f_z)`` and
    ``pitch = atan2(f_x, hypot(f_y, f_z))``.
    """
    f = np.asarray(accel_mean, dtype=float)
    if f.shape[-1:] != (3,):
        raise ValueError(f"accel_mean must have shape (..., 3), got {f.shape}")
    roll = np.arctan2(-f[..., 1], -f[..., 2])
    pitch = np.arctan2(f[..., 0], np.hypot(f[..., 1], f[..., 2]))
    return roll, pitch


def gyrocompass(gyro_mean, roll, pitch):
    """Heading (rad) from the mean angular rate ``gyro_mean`` (..., 3), rad/s, of a static IMU.

    The rate is rotated into the level (heading) frame, where the Earth rate reads
    ``[W cos(lat) cos(yaw), -W cos(lat) sin(yaw), -W sin(lat)]``.
    """
    w = np.asarray(gyro_mean, dtype=float)
    if w.shape[-1:] != (3,):
        raise ValueError(f"gyro_mean must have shape (..., 3), got {w.shape}")
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    # w_l = Ry(pitch) Rx(roll) w_b
    y1 = cr * w[..., 1] - sr * w[..., 2]
    z1 = sr * w[..., 1] + cr * w[..., 2]
    x2 = cp * w[..., 0] + sp * z1
    return np.arctan2(-y1, x2)


def coarse_align_static(gyro, accel, lat_rad, noise=None, heading_rad=None,
                        max_heading_std_rad=math.radians(5.0)):
    """Static coarse alignment: levelling, plus gyrocompassing when the gyros allow it.

    Parameters
    ----------
    gyro, accel : array (n, 3)
        Static IMU samples, rad/s and m/s^2 (rates, not increments).
    lat_rad : float
        Latitude, rad.
    noise : imuflow.ins.imu_noise.ImuNoise, optional
        Noise model for the accuracies (none: accuracies from the sample scatter only).
    heading_rad : float, optional
        Heading to use when gyrocompassing is not possible or not wanted.
    max_heading_std_rad : float
        Gyrocompassing is used when its predicted 1-sigma heading error is below this.

    Returns
    -------
    Alignment
    """
    g = np.asarray(gyro, dtype=float)
    a = np.asarray(accel, dtype=float)
    if g.ndim != 2 or g.shape[1] != 3 or a.shape != g.shape or len(g) < 2:
        raise ValueError("gyro and accel must have the same shape (n, 3) with n >= 2")
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(a))):
        raise ValueError("gyro and accel must be finite")
    n = len(g)
    fm = a.mean(axis=0)
    wm = g.mean(axis=0)
    roll, pitch = level(fm)
    gl = float(gravity(lat_rad, 0.0))
    # white-noise scatter of the means, plus the bias uncertainty of the model
    sa_white = float(np.std(a, axis=0).mean()) / math.sqrt(n)
    sg_white = float(np.std(g, axis=0).mean()) / math.sqrt(n)
    ab = gb = 0.0
    if noise is not None:
        arr = noise.arrays()
        ab = float(np.sqrt(np.mean(arr["accel_bias_total"] ** 2)))
        gb = float(np.sqrt(np.mean(arr["gyro_bias_total"] ** 2)))
    tilt_std = math.hypot(ab, sa_white) / gl
    heading_std = math.hypot(gb, sg_white) / (OMEGA_E * math.cos(lat_rad))
    if heading_std < max_heading_std_rad:
        yaw = float(gyrocompass(wm, roll, pitch))
        return Alignment(float(roll), float(pitch), yaw,
                         np.array([tilt_std, tilt_std, heading_std]), True)
    yaw = float("nan") if heading_rad is None else float(heading_rad)
    ystd = float("inf") if heading_rad is None else math.radians(1.0)
    return Alignment(float(roll), float(pitch), yaw, np.array([tilt_std, tilt_std, ystd]), False)


def heading_from_velocity(vel_ned, min_speed_mps=5.0):
    """Course over ground ``atan2(vE, vN)`` (rad), NaN where the horizontal speed < min_speed.

    Parameters
    ----------
    vel_ned : array (..., 3)
        m/s.
    min_speed_mps : float
        Horizontal speed below which the course is undefined, m/s.
    """
    v = np.asarray(vel_ned, dtype=float)
    if v.shape[-1:] != (3,):
        raise ValueError(f"vel_ned must have shape (..., 3), got {v.shape}")
    sp = np.hypot(v[..., 0], v[..., 1])
    h = np.arctan2(v[..., 1], v[..., 0])
    return np.where(sp >= min_speed_mps, h, np.nan)


def state_from_fix(fix, roll, pitch, yaw, t_ns=None):
    """Navigation state from a GNSS fix and an attitude.

    Parameters
    ----------
    fix : imuflow.ins.measurements.GnssMeasurement
        Position (and velocity; a component it lacks, e.g. the vertical, is zero).
    roll, pitch, yaw : float
        rad.
    t_ns : int, optional
        State time; the position is moved along the fix velocity from ``fix.t_ns`` to it.
    """
    from .earth import radii

    t = fix.t_ns if t_ns is None else int(t_ns)
    v = np.zeros(3) if fix.vel_ned is None else np.asarray(fix.vel_ned, dtype=float)
    v = np.where(np.isfinite(v), v, 0.0)
    dt = (t - fix.t_ns) * 1e-9
    rm, rn = radii(fix.lat_rad)
    lat = fix.lat_rad + v[0] * dt / (rm + fix.alt_m)
    lon = fix.lon_rad + v[1] * dt / ((rn + fix.alt_m) * math.cos(fix.lat_rad))
    alt = fix.alt_m - v[2] * dt
    return InsState.from_euler(t, lat, lon, alt, v, roll, pitch, yaw)

"""Independent references for the INS tests, written here apart from imuflow's own code.

- an error generator (white noise, constant turn-on bias and random walk per IMU axis; white
  GNSS errors), independent of imuflow.sim's error models;
- the continuous NED navigation equations, for finite differences of the error dynamics;
- states displaced by a known error in the filter's convention (estimate minus truth for
  navigation, ``C_est = (I - [psi x]) C_true``), and that error read back.
"""

import math

import numpy as np

from imuflow.ins import earth
from imuflow.ins.attitude import quat_multiply, quat_to_dcm, rotvec_to_quat, skew
from imuflow.ins.measurements import GnssMeasurement
from imuflow.ins.strapdown import InsState

G_STD = np.array([2.0, 2.0, 3.0])  # m, N E D
V_STD = 0.1  # m/s


def imu_with_errors(tr, noise, rng):
    """White noise + constant turn-on bias + random walk, per axis, at the trajectory rate."""
    n = len(tr)
    dt = 1.0 / tr.rate_hz
    a = noise.arrays()
    bg = rng.normal(0, 1, 3) * a["gyro_bias_init"] + np.cumsum(
        rng.normal(0, 1, (n, 3)) * a["gyro_rrw"] * math.sqrt(dt), axis=0)
    ba = rng.normal(0, 1, 3) * a["accel_bias_init"] + np.cumsum(
        rng.normal(0, 1, (n, 3)) * a["accel_rw"] * math.sqrt(dt), axis=0)
    gyro = tr.gyro + bg + rng.normal(0, 1, (n, 3)) * a["gyro_arw"] / math.sqrt(dt)
    accel = tr.accel + ba + rng.normal(0, 1, (n, 3)) * a["accel_vrw"] / math.sqrt(dt)
    return gyro, accel, bg, ba


def gnss_fix(tr, i, rng, std=G_STD, vstd=V_STD, lever=None, fix_type=3):
    """A fix at row i of the truth with white errors (antenna at ``lever`` in the body)."""
    lat, lon, alt = tr.lat_rad[i], tr.lon_rad[i], tr.alt_m[i]
    rm, rn = earth.radii(lat)
    off = np.zeros(3) if lever is None else quat_to_dcm(tr.quat[i]) @ np.asarray(lever)
    e = rng.normal(0, 1, 3) * std + off
    return GnssMeasurement(int(tr.t_ns[i]), lat + e[0] / (rm + alt),
                           lon + e[1] / ((rn + alt) * math.cos(lat)), alt - e[2], std,
                           tr.vel_ned[i] + rng.normal(0, vstd, 3), vstd, fix_type)


def perturbed_start(tr, sigma, rng):
    """The truth's first state with position, velocity and attitude errors of 1-sigma
    ``sigma`` (an InitialSigma)."""
    s0 = tr.state(0)
    dx = np.concatenate([rng.normal(0, 1, 3) * np.broadcast_to(sigma.pos_m, 3),
                         rng.normal(0, 1, 3) * np.broadcast_to(sigma.vel_mps, 3),
                         rng.normal(0, 1, 3) * np.asarray(sigma.att_rad)])
    return InsState.from_vector(s0.t_ns, displaced(s0.as_vector(), dx))


def displaced(nav, dx):
    """The packed state ``nav`` (lat, lon, alt, v_ned, quat) moved by the navigation error
    ``dx`` (9,): position error NED m, velocity error m/s, attitude error psi rad."""
    lat, lon, alt = nav[0], nav[1], nav[2]
    rm, rn = earth.radii(lat)
    q = quat_multiply(rotvec_to_quat(-np.asarray(dx[6:9])), nav[6:10])
    return np.concatenate([[lat + dx[0] / (rm + alt), lon + dx[1] / ((rn + alt) * math.cos(lat)),
                            alt - dx[2]], nav[3:6] + dx[3:6], q])


def navigation_error(est, true):
    """The 9 navigation error states of ``est`` with respect to ``true``, each a tuple
    (lat, lon, h, v_ned, C_b^n) (first order in the error)."""
    rm, rn = earth.radii(true[0])
    dr = [(est[0] - true[0]) * (rm + true[2]),
          (est[1] - true[1]) * (rn + true[2]) * math.cos(true[0]), true[2] - est[2]]
    a = est[4] @ true[4].T           # = I - [psi x] to first order
    s = 0.5 * (a.T - a)
    return np.concatenate([dr, est[3] - true[3], [s[2, 1], s[0, 2], s[1, 0]]])


def navigation_rates(x, f_b, w_b):
    """Time derivative of x = (lat, lon, h, v_ned, C_b^n) for the specific force ``f_b``
    (m/s^2) and body rate ``w_b`` (rad/s): the NED navigation equations with WGS-84 radii,
    Earth rate, transport rate, Coriolis and normal gravity."""
    lat, _lon, h, v, C = x
    rm, rn = earth.radii(lat)
    w_ie = earth.OMEGA_E * np.array([math.cos(lat), 0.0, -math.sin(lat)])
    w_en = np.array([v[1] / (rn + h), -v[0] / (rm + h), -v[1] * math.tan(lat) / (rn + h)])
    g = np.array([0.0, 0.0, float(earth.gravity(lat, h))])
    return (v[0] / (rm + h), v[1] / ((rn + h) * math.cos(lat)), -v[2],
            C @ f_b + g - np.cross(2 * w_ie + w_en, v), C @ skew(w_b) - skew(w_ie + w_en) @ C)


def unpacked(nav):
    """(lat, lon, h, v_ned, C_b^n) of a packed state."""
    return (nav[0], nav[1], nav[2], np.asarray(nav[3:6]), quat_to_dcm(nav[6:10]))

"""Strapdown inertial mechanization in the local-level NED frame (WGS-84).

Provides :class:`InsState` (one navigation state), :class:`NavSolution` (a batch of states),
and :class:`Strapdown`, a streaming integrator of IMU samples that keeps explicit state:
``Strapdown(state).process(t_ns, gyro, accel) -> NavSolution``; a stream of batches gives
exactly the result of the concatenated signal.

Algorithm (Savage, "Strapdown inertial navigation integration algorithm design",
J. Guidance, Control and Dynamics 21(1-2), 1998; Groves 2013, section 5.5 for the NED form):

- attitude: quaternion update ``q_k = exp(-zeta) * q_{k-1} * exp(phi)`` with the body
  rotation vector ``phi = dtheta_k + (dtheta_{k-1} x dtheta_k) / 12`` (two-sample coning
  correction) and the navigation-frame rotation ``zeta = (w_ie^n + w_en^n) dt``;
- velocity: ``dv_n = (I - [zeta x] / 2) C_b^n(k-1) (dv + dtheta x dv / 2
  + (dtheta_{k-1} x dv + dv_{k-1} x dtheta) / 12)`` (rotation and sculling correction), plus
  ``(g - (2 w_ie + w_en) x v) dt`` with the Coriolis term at the extrapolated mid-interval
  velocity;
- position: trapezoidal integration of the velocity in (lat, lon, alt).

Each sample is the integral over the interval (t[k-1], t[k]]: an angle increment (rad) and a
velocity increment (m/s) with ``input="increment"``, or the mean rate (rad/s) and mean
specific force (m/s^2) over the interval with ``input="rate"`` (the increments are then
``rate * dt``). Body frame FRD, quaternion [w, x, y, z] body->NED, time int64 ns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import attitude
from .earth import E2, OMEGA_E, gravity_jit, jit, radii_jit

__all__ = ["InsState", "NavSolution", "Strapdown", "NAV_FIELDS"]

#: column order of the packed navigation vector used by the kernels
NAV_FIELDS = ("lat_rad", "lon_rad", "alt_m", "vn", "ve", "vd", "qw", "qx", "qy", "qz")


@dataclass
class InsState:
    """One navigation state.

    Attributes
    ----------
    t_ns : int
        Sensor time, ns.
    lat_rad, lon_rad : float
        Geodetic latitude and longitude, rad.
    alt_m : float
        Height above the WGS-84 ellipsoid, m.
    vel_ned : ndarray (3,)
        Velocity north, east, down, m/s.
    quat : ndarray (4,)
        Attitude quaternion [w, x, y, z], body (FRD) -> NED.
    """

    t_ns: int
    lat_rad: float
    lon_rad: float
    alt_m: float
    vel_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))

    def __post_init__(self):
        self.t_ns = int(self.t_ns)
        self.lat_rad = float(self.lat_rad)
        self.lon_rad = float(self.lon_rad)
        self.alt_m = float(self.alt_m)
        self.vel_ned = np.asarray(self.vel_ned, dtype=float).reshape(3).copy()
        q = np.asarray(self.quat, dtype=float).reshape(4)
        self.quat = attitude.quat_normalize(q)
        vals = [self.lat_rad, self.lon_rad, self.alt_m, *self.vel_ned, *self.quat]
        if not np.all(np.isfinite(vals)):
            raise ValueError("InsState needs finite lat_rad, lon_rad, alt_m, vel_ned and quat")
        if abs(self.lat_rad) >= math.pi / 2:
            raise ValueError("InsState lat_rad must lie strictly between -pi/2 and pi/2")

    @classmethod
    def from_euler(cls, t_ns, lat_rad, lon_rad, alt_m, vel_ned, roll, pitch, yaw):
        """Build a state from Z-Y-X Euler angles (rad)."""
        return cls(t_ns, lat_rad, lon_rad, alt_m, vel_ned, attitude.euler_to_quat(roll, pitch, yaw))

    @property
    def euler(self):
        """``[roll, pitch, yaw]`` in rad."""
        return attitude.quat_to_euler(self.quat)

    def as_vector(self):
        """Packed vector (10,) in the order of :data:`NAV_FIELDS`."""
        return np.concatenate([[self.lat_rad, self.lon_rad, self.alt_m], self.vel_ned, self.quat])

    @classmethod
    def from_vector(cls, t_ns, x):
        """Inverse of :meth:`as_vector`."""
        x = np.asarray(x, dtype=float)
        return cls(int(t_ns), x[0], x[1], x[2], x[3:6], x[6:10])


@dataclass
class NavSolution:
    """A batch of navigation states (field names as in imuflow.sim.trajectory.Trajectory).

    Attributes
    ----------
    t_ns : ndarray int64 (n,)
    lat_rad, lon_rad, alt_m : ndarray (n,)
        rad, rad, m.
    vel_ned : ndarray (n, 3)
        m/s.
    quat : ndarray (n, 4)
        [w, x, y, z] body->NED.
    gyro_bias, accel_bias : ndarray (n, 3) or None
        Filter estimates (rad/s, m/s^2), filled by :class:`imuflow.ins.ekf.Ekf`.
    p_diag : ndarray (n, k) or None
        Diagonal of the error-state covariance (SI units of the states squared), EKF only.
    alt_datum : str
        What ``alt_m`` is measured from: ``"ellipsoid"`` (WGS-84) or ``"msl"``
        (:mod:`imuflow.ins.datum`).
    """

    t_ns: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    alt_m: np.ndarray
    vel_ned: np.ndarray
    quat: np.ndarray
    gyro_bias: np.ndarray | None = None
    accel_bias: np.ndarray | None = None
    p_diag: np.ndarray | None = None
    alt_datum: str = "ellipsoid"

    def __len__(self):
        return len(self.t_ns)

    @classmethod
    def from_packed(cls, t_ns, x, **extra):
        """Build from a packed (n, 10) array in the order of :data:`NAV_FIELDS`."""
        return cls(
            np.asarray(t_ns, dtype=np.int64),
            x[:, 0].copy(),
            x[:, 1].copy(),
            x[:, 2].copy(),
            x[:, 3:6].copy(),
            x[:, 6:10].copy(),
            **extra,
        )

    @property
    def euler(self):
        """``[roll, pitch, yaw]`` (n, 3) in rad."""
        return attitude.quat_to_euler(self.quat)

    def take(self, idx) -> "NavSolution":
        """The rows ``idx`` (indices, a boolean mask or a slice) as a new solution."""
        return NavSolution(**{k: (v[idx] if isinstance(v, np.ndarray) else v)
                              for k, v in self.__dict__.items()})

    def state(self, i=-1):
        """The :class:`InsState` of row ``i``."""
        return InsState(
            int(self.t_ns[i]), self.lat_rad[i], self.lon_rad[i], self.alt_m[i],
            self.vel_ned[i], self.quat[i],
        )

    @staticmethod
    def concatenate(parts):
        """Join solutions in time order (fields that are None in any part become None; the
        datum is the first part's)."""
        parts = list(parts)
        if not parts:
            raise ValueError("concatenate needs at least one NavSolution")
        out = {}
        for name in ("t_ns", "lat_rad", "lon_rad", "alt_m", "vel_ned", "quat",
                     "gyro_bias", "accel_bias", "p_diag"):
            vals = [getattr(p, name) for p in parts]
            out[name] = None if any(v is None for v in vals) else np.concatenate(vals)
        return NavSolution(**out, alt_datum=parts[0].alt_datum)


# --------------------------------------------------------------------------------------
# numba kernels. Scalar code on purpose: no temporaries inside the per-sample loop.


@jit
def _mech_step(nav, prev, corr, gx, gy, gz, ax, ay, az, dt, increment, coning, work):
    """Advance the packed state ``nav`` (10,) by one sample; see the module docstring.

    ``prev`` (7,): previous corrected increments dtheta (0:3), dv (3:6) and a flag (6).
    ``corr`` (12,): gyro bias, accel bias (rad/s, m/s^2), gyro and accel scale factors.
    ``work`` (9,) receives the velocity increment in NED (0:3) and the corrected body
    increments dtheta (3:6), dv (6:9), used by the filter's covariance accumulators.
    """
    # compensated increments: meas = (1 + s) * true + b
    if increment:
        t0 = (gx - corr[0] * dt) / (1.0 + corr[6])
        t1 = (gy - corr[1] * dt) / (1.0 + corr[7])
        t2 = (gz - corr[2] * dt) / (1.0 + corr[8])
        u0 = (ax - corr[3] * dt) / (1.0 + corr[9])
        u1 = (ay - corr[4] * dt) / (1.0 + corr[10])
        u2 = (az - corr[5] * dt) / (1.0 + corr[11])
    else:
        t0 = (gx - corr[0]) * dt / (1.0 + corr[6])
        t1 = (gy - corr[1]) * dt / (1.0 + corr[7])
        t2 = (gz - corr[2]) * dt / (1.0 + corr[8])
        u0 = (ax - corr[3]) * dt / (1.0 + corr[9])
        u1 = (ay - corr[4]) * dt / (1.0 + corr[10])
        u2 = (az - corr[5]) * dt / (1.0 + corr[11])
    if coning and prev[6] > 0.0:
        p0, p1, p2 = prev[0], prev[1], prev[2]
        w0, w1, w2 = prev[3], prev[4], prev[5]
    else:  # no history: constant-rate assumption, both corrections vanish
        p0, p1, p2 = t0, t1, t2
        w0, w1, w2 = u0, u1, u2
    prev[0], prev[1], prev[2] = t0, t1, t2
    prev[3], prev[4], prev[5] = u0, u1, u2
    prev[6] = 1.0
    # body rotation vector with coning correction
    f0 = t0 + (p1 * t2 - p2 * t1) / 12.0
    f1 = t1 + (p2 * t0 - p0 * t2) / 12.0
    f2 = t2 + (p0 * t1 - p1 * t0) / 12.0
    # velocity increment with rotation and sculling corrections
    b0 = u0 + 0.5 * (t1 * u2 - t2 * u1) + ((p1 * u2 - p2 * u1) + (w1 * t2 - w2 * t1)) / 12.0
    b1 = u1 + 0.5 * (t2 * u0 - t0 * u2) + ((p2 * u0 - p0 * u2) + (w2 * t0 - w0 * t2)) / 12.0
    b2 = u2 + 0.5 * (t0 * u1 - t1 * u0) + ((p0 * u1 - p1 * u0) + (w0 * t1 - w1 * t0)) / 12.0

    lat, h = nav[0], nav[2]
    vn, ve, vd = nav[3], nav[4], nav[5]
    qw, qx, qy, qz = nav[6], nav[7], nav[8], nav[9]
    sl, cl = math.sin(lat), math.cos(lat)
    rm, rn = radii_jit(lat)
    wie0, wie2 = OMEGA_E * cl, -OMEGA_E * sl
    wen0 = ve / (rn + h)
    wen1 = -vn / (rm + h)
    wen2 = -ve * sl / cl / (rn + h)
    z0, z1, z2 = (wie0 + wen0) * dt, wen1 * dt, (wie2 + wen2) * dt

    # C_b^n(k-1) (b) via the quaternion
    c0 = (qw * qw + qx * qx - qy * qy - qz * qz) * b0 + 2 * (qx * qy - qw * qz) * b1 \
        + 2 * (qx * qz + qw * qy) * b2
    c1 = 2 * (qx * qy + qw * qz) * b0 + (qw * qw - qx * qx + qy * qy - qz * qz) * b1 \
        + 2 * (qy * qz - qw * qx) * b2
    c2 = 2 * (qx * qz - qw * qy) * b0 + 2 * (qy * qz + qw * qx) * b1 \
        + (qw * qw - qx * qx - qy * qy + qz * qz) * b2
    d0 = c0 - 0.5 * (z1 * c2 - z2 * c1)
    d1 = c1 - 0.5 * (z2 * c0 - z0 * c2)
    d2 = c2 - 0.5 * (z0 * c1 - z1 * c0)
    g = gravity_jit(lat, h)
    # Coriolis at the mid-interval velocity, extrapolated from specific force and gravity
    mn, me, md = vn + 0.5 * d0, ve + 0.5 * d1, vd + 0.5 * (d2 + g * dt)
    k0, k1, k2 = 2.0 * wie0 + wen0, wen1, 2.0 * wie2 + wen2
    vn1 = vn + d0 - (k1 * md - k2 * me) * dt
    ve1 = ve + d1 - (k2 * mn - k0 * md) * dt
    vd1 = vd + d2 + (g - (k0 * me - k1 * mn)) * dt

    # attitude: q <- exp(-zeta) * q * exp(phi)
    a2 = f0 * f0 + f1 * f1 + f2 * f2
    if a2 < 1e-8:
        rw = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
        rk = 0.5 - a2 / 48.0
    else:
        a = math.sqrt(a2)
        rw = math.cos(0.5 * a)
        rk = math.sin(0.5 * a) / a
    rx, ry, rz = rk * f0, rk * f1, rk * f2
    nw = qw * rw - qx * rx - qy * ry - qz * rz
    nx = qw * rx + qx * rw + qy * rz - qz * ry
    ny = qw * ry - qx * rz + qy * rw + qz * rx
    nz = qw * rz + qx * ry - qy * rx + qz * rw
    e2 = z0 * z0 + z1 * z1 + z2 * z2
    if e2 < 1e-8:
        ew = 1.0 - e2 / 8.0
        ek = -(0.5 - e2 / 48.0)
    else:
        e = math.sqrt(e2)
        ew = math.cos(0.5 * e)
        ek = -math.sin(0.5 * e) / e
    ex, ey, ez = ek * z0, ek * z1, ek * z2
    mw = ew * nw - ex * nx - ey * ny - ez * nz
    mx = ew * nx + ex * nw + ey * nz - ez * ny
    my = ew * ny - ex * nz + ey * nw + ez * nx
    mz = ew * nz + ex * ny - ey * nx + ez * nw
    s = 1.0 / math.sqrt(mw * mw + mx * mx + my * my + mz * mz)
    if mw < 0.0:
        s = -s

    # position: trapezoidal velocity, radii at mid-interval height
    h1 = h - 0.5 * (vd + vd1) * dt
    hm = 0.5 * (h + h1)
    lat1 = lat + 0.5 * (vn + vn1) * dt / (rm + hm)
    latm = 0.5 * (lat + lat1)
    sm = math.sin(latm)
    rnm = rn * math.sqrt((1.0 - E2 * sl * sl) / (1.0 - E2 * sm * sm))
    lon1 = nav[1] + 0.5 * (ve + ve1) * dt / ((rnm + hm) * math.cos(latm))

    nav[0], nav[1], nav[2] = lat1, lon1, h1
    nav[3], nav[4], nav[5] = vn1, ve1, vd1
    nav[6], nav[7], nav[8], nav[9] = mw * s, mx * s, my * s, mz * s
    work[0], work[1], work[2] = d0, d1, d2
    work[3], work[4], work[5] = t0, t1, t2
    work[6], work[7], work[8] = u0, u1, u2


@jit
def _strapdown_loop(t_ns, gyro, accel, nav, prev, tlast, corr, increment, coning, out):
    work = np.empty(9)
    for i in range(t_ns.shape[0]):
        dt = (t_ns[i] - tlast[0]) * 1e-9
        if dt > 0.0:
            _mech_step(nav, prev, corr, gyro[i, 0], gyro[i, 1], gyro[i, 2],
                       accel[i, 0], accel[i, 1], accel[i, 2], dt, increment, coning, work)
            tlast[0] = t_ns[i]
        for j in range(10):
            out[i, j] = nav[j]


def check_imu_batch(t_ns, gyro, accel):
    """Validate an IMU batch at the door; returns (t_ns int64 (n,), gyro (n,3), accel (n,3))."""
    t = np.asarray(t_ns)
    if t.ndim != 1 or not (np.issubdtype(t.dtype, np.integer)):
        raise ValueError("t_ns must be a 1-D integer array of sensor times in ns")
    t = t.astype(np.int64, copy=False)
    g = np.ascontiguousarray(gyro, dtype=float)
    a = np.ascontiguousarray(accel, dtype=float)
    if g.shape != (t.size, 3) or a.shape != (t.size, 3):
        raise ValueError(
            f"gyro and accel must have shape (n, 3) with n = len(t_ns) = {t.size}; "
            f"got {g.shape} and {a.shape}"
        )
    return np.ascontiguousarray(t), g, a


class Strapdown:
    """Streaming strapdown integrator (NED, WGS-84), error-free mechanization.

    Parameters
    ----------
    initial : InsState
        State at time ``initial.t_ns``.
    input : {"rate", "increment"}
        ``"rate"``: gyro in rad/s and accel in m/s^2 (mean over each sample interval);
        ``"increment"``: angle increments in rad and velocity increments in m/s.
    coning : bool
        Apply the two-sample coning and sculling corrections (default True).

    Notes
    -----
    A sample at time ``t[k]`` covers ``(t[k-1], t[k]]`` where ``t[k-1]`` is the previous
    sample's time (or the initial state's time). A sample with the state's own time is a
    no-op, so a trajectory's row 0 may be fed along with the rest.
    """

    def __init__(self, initial: InsState, input: str = "rate", coning: bool = True):
        if input not in ("rate", "increment"):
            raise ValueError("input must be either 'rate' or 'increment'")
        if not isinstance(initial, InsState):
            raise ValueError("initial must be an InsState")
        self.input = input
        self.coning = bool(coning)
        self.reset(initial)

    def reset(self, state: InsState):
        """Restart from ``state`` (clears the coning/sculling history)."""
        self._nav = state.as_vector()
        self._prev = np.zeros(7)
        self._tlast = np.array([state.t_ns], dtype=np.int64)
        self._corr = np.zeros(12)

    @property
    def state(self) -> InsState:
        """The current :class:`InsState`."""
        return InsState.from_vector(int(self._tlast[0]), self._nav)

    def process(self, t_ns, gyro, accel) -> NavSolution:
        """Integrate a batch of IMU samples.

        Parameters
        ----------
        t_ns : int array (n,)
            Sample times, ns, strictly increasing and not before the current state.
        gyro : array (n, 3)
            rad/s (``input="rate"``) or rad (``input="increment"``), FRD.
        accel : array (n, 3)
            m/s^2 specific force (``"rate"``) or m/s velocity increment (``"increment"``).

        Returns
        -------
        NavSolution
            The state after each sample.
        """
        t, g, a = check_imu_batch(t_ns, gyro, accel)
        if t.size and (t[0] < self._tlast[0] or np.any(np.diff(t) <= 0)):
            raise ValueError("t_ns must increase strictly and not precede the current state")
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(a))):
            raise ValueError("gyro and accel must be finite (use the EKF to skip bad samples)")
        out = np.empty((t.size, 10))
        _strapdown_loop(t, g, a, self._nav, self._prev, self._tlast, self._corr,
                        self.input == "increment", self.coning, out)
        return NavSolution.from_packed(t, out)

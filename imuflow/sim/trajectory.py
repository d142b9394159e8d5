"""Truth trajectories and their error-free IMU signals (the simulator's kinematic part).

Provides :class:`Trajectory`, :func:`paper_flight` (the flight of Ma, Zheng and Wu 2007,
section 5: start 120 deg E, 40 deg N, 5000 m; level flight due north at 300 m/s for 300 s)
and :func:`from_segments`, which chains YAML-friendly scenario segments (static, straight,
turn, climb, accelerate).

Model
-----
The vehicle follows a kinematic profile: speed ``V``, heading ``psi`` and flight-path angle
``gamma`` (all smooth in time), velocity ``V [cos g cos psi, cos g sin psi, -sin g]`` in NED,
attitude ``roll = bank + roll_offset``, ``pitch = gamma + pitch_offset``, ``yaw = psi`` with
the coordinated-turn bank ``atan(V psi' / g0)``. Every rate change has raised-cosine edges
(``ramp_s``), so attitude, angular rate and specific force are continuous.

Position is integrated from the velocity (Simpson's rule at half the sample interval, WGS-84
radii). The IMU is derived from the truth with the same Earth model as the mechanization
(:mod:`imuflow.ins.earth`):

- gyro ``w_ib^b = w_nb^b + C_n^b (w_ie^n + w_en^n)``,
- accel ``f^b = C_n^b (dv/dt + (2 w_ie^n + w_en^n) x v - g^n)``,

and sample ``k`` holds their **mean over (t[k-1], t[k]]** (Simpson's rule), which is what an
integrating IMU reports; ``gyro[k] * dt`` is the angle increment. Row 0 holds the
instantaneous values at ``t[0]``. Fed to :class:`imuflow.ins.strapdown.Strapdown` from the
state at ``t[0]``, the error-free paper flight stays within millimetres of the truth.

Segment format (dicts, YAML-friendly; angles in degrees there, SI inside)
--------------------------------------------------------------------------
``start`` (all keys optional)::

    {lat_deg: 40, lon_deg: 120, alt_m: 5000, speed_mps: 300, heading_deg: 0,
     gamma_deg: 0, roll_deg: 0, pitch_deg: 0, t0_ns: 0}

``roll_deg`` / ``pitch_deg`` are constant offsets of the body from the flight path (a tilted
bench, an angle of attack). Each segment has ``kind`` and ``duration_s`` and:

- ``static``: speed must be 0 (stop first with ``accelerate``); nothing moves.
- ``straight``: speed, heading and flight-path angle held (a climb continues if gamma != 0).
- ``turn``: ``rate_dps`` (deg/s, positive to the right) or ``angle_deg`` (total heading
  change); ``coordinated`` (default true: bank ``atan(V psi'/g0)``; false: wings level);
  heading change ``rate * (duration_s - ramp_s)``. At zero speed this is a turntable yaw.
- ``climb``: ``gamma_deg`` (flight-path angle held in the middle; negative descends) or
  ``climb_m`` (height change, solved for gamma); gamma returns to its value before the
  segment by the end. Needs speed > 0.
- ``accelerate``: ``accel_mps2`` or ``to_speed_mps``; speed change
  ``accel * (duration_s - ramp_s)``.
- ``ramp_s`` (turn, climb, accelerate): edge length, s, default ``min(2, duration_s / 2)``,
  ``0 < ramp_s <= duration_s / 2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imuflow.ins import attitude
from imuflow.ins.earth import OMEGA_E, _gravity, _radii, gravity_jit, jit, radii_jit
from imuflow.ins.strapdown import InsState

__all__ = ["Trajectory", "TrajectoryStream", "paper_flight", "from_segments", "PAPER_START",
           "PAPER_SEGMENTS"]

G0 = 9.80665  # m/s^2, used only to define the coordinated-turn bank angle

PAPER_START = {"lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 5000.0, "speed_mps": 300.0,
               "heading_deg": 0.0}
PAPER_SEGMENTS = [{"kind": "straight", "duration_s": 300.0}]

_START_KEYS = {"lat_deg", "lon_deg", "alt_m", "speed_mps", "heading_deg", "gamma_deg",
               "roll_deg", "pitch_deg", "t0_ns"}
_SEG_KEYS = {
    "static": {"kind", "duration_s"},
    "straight": {"kind", "duration_s"},
    "turn": {"kind", "duration_s", "rate_dps", "angle_deg", "coordinated", "ramp_s"},
    "climb": {"kind", "duration_s", "gamma_deg", "climb_m", "ramp_s"},
    "accelerate": {"kind", "duration_s", "accel_mps2", "to_speed_mps", "ramp_s"},
}
_BLOCK = 131072  # output samples per vectorised block (bounds memory, ~100 MB)


@dataclass
class Trajectory:
    """Truth and error-free IMU at the sample times.

    Attributes
    ----------
    t_ns : ndarray int64 (n,)
        Sample times, ns.
    lat_rad, lon_rad, alt_m : ndarray (n,)
        Geodetic position, rad, rad, m (WGS-84 ellipsoidal height).
    vel_ned : ndarray (n, 3)
        Velocity, m/s.
    quat : ndarray (n, 4)
        Attitude [w, x, y, z], body (FRD) -> NED.
    gyro : ndarray (n, 3)
        Mean angular rate over (t[k-1], t[k]], rad/s, FRD (row 0: instantaneous).
    accel : ndarray (n, 3)
        Mean specific force over (t[k-1], t[k]], m/s^2, FRD (row 0: instantaneous).
    rate_hz : float
        Sample rate, Hz.
    """

    t_ns: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    alt_m: np.ndarray
    vel_ned: np.ndarray
    quat: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    rate_hz: float

    def __len__(self):
        return len(self.t_ns)

    @property
    def t_s(self):
        """Time since the first sample, s (float)."""
        return (self.t_ns - self.t_ns[0]) * 1e-9

    @property
    def euler(self):
        """``[roll, pitch, yaw]`` (n, 3), rad."""
        return attitude.quat_to_euler(self.quat)

    def state(self, i=0) -> InsState:
        """The truth at row ``i`` as a :class:`imuflow.ins.strapdown.InsState`."""
        return InsState(int(self.t_ns[i]), self.lat_rad[i], self.lon_rad[i], self.alt_m[i],
                        self.vel_ned[i], self.quat[i])

    def slice(self, i0, i1):
        """Rows ``i0:i1`` as a new Trajectory (views)."""
        s = slice(i0, i1)
        return Trajectory(self.t_ns[s], self.lat_rad[s], self.lon_rad[s], self.alt_m[s],
                          self.vel_ned[s], self.quat[s], self.gyro[s], self.accel[s],
                          self.rate_hz)


def paper_flight(rate_hz: float = 100.0, duration_s: float = 300.0) -> Trajectory:
    """The paper's flight: 120 deg E, 40 deg N, 5000 m, due north at 300 m/s, level.

    Parameters
    ----------
    rate_hz : float
        IMU sample rate, Hz (100 in the paper).
    duration_s : float
        Length, s (300 in the paper).
    """
    return from_segments([{"kind": "straight", "duration_s": duration_s}], PAPER_START, rate_hz)


# --------------------------------------------------------------------------------------
# segment table


def _num(d, key, where, default=None, positive=False):
    v = d.get(key, default)
    if v is None:
        return None
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: '{key}' must be a number, got {v!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{where}: '{key}' must be finite, got {v!r}")
    if positive and v <= 0:
        raise ValueError(f"{where}: '{key}' must be > 0, got {v!r}")
    return v


def _one_of(d, a, b, where):
    va, vb = d.get(a), d.get(b)
    if (va is None) == (vb is None):
        raise ValueError(f"{where}: give exactly one of '{a}' and '{b}'")
    return (a, _num(d, a, where)) if va is not None else (b, _num(d, b, where))


def _compile(segments, start):
    if not isinstance(start, dict):
        raise ValueError("start must be a dict (keys: " + ", ".join(sorted(_START_KEYS)) + ")")
    bad = set(start) - _START_KEYS
    if bad:
        raise ValueError(f"start: unknown key(s) {sorted(bad)}; accepted: {sorted(_START_KEYS)}")
    st = {
        "lat": math.radians(_num(start, "lat_deg", "start", 40.0)),
        "lon": math.radians(_num(start, "lon_deg", "start", 120.0)),
        "alt": _num(start, "alt_m", "start", 0.0),
        "roll_off": math.radians(_num(start, "roll_deg", "start", 0.0)),
        "pitch_off": math.radians(_num(start, "pitch_deg", "start", 0.0)),
        "t0_ns": int(start.get("t0_ns", 0)),
    }
    if abs(st["lat"]) >= math.radians(89.0):
        raise ValueError("start: 'lat_deg' must lie within +-89 deg (NED is singular at a pole)")
    V = _num(start, "speed_mps", "start", 0.0)
    if V < 0:
        raise ValueError("start: 'speed_mps' must be >= 0")
    psi = math.radians(_num(start, "heading_deg", "start", 0.0))
    gam = math.radians(_num(start, "gamma_deg", "start", 0.0))
    if not isinstance(segments, (list, tuple)) or not segments:
        raise ValueError("segments must be a non-empty list of dicts")
    rows = []
    t0 = 0.0
    for i, seg in enumerate(segments):
        where = f"segment {i}"
        if not isinstance(seg, dict) or seg.get("kind") not in _SEG_KEYS:
            raise ValueError(f"{where}: 'kind' must be one of {sorted(_SEG_KEYS)}")
        kind = seg["kind"]
        where = f"segment {i} ({kind})"
        bad = set(seg) - _SEG_KEYS[kind]
        if bad:
            raise ValueError(f"{where}: unknown key(s) {sorted(bad)}; "
                             f"accepted: {sorted(_SEG_KEYS[kind])}")
        D = _num(seg, "duration_s", where, positive=True)
        if D is None:
            raise ValueError(f"{where}: 'duration_s' is required")
        T = _num(seg, "ramp_s", where, min(2.0, D / 2.0), positive=True)
        if T > D / 2.0 + 1e-12:
            raise ValueError(f"{where}: 'ramp_s' must be <= duration_s / 2")
        aV = r = dg = 0.0
        coord = 0.0
        if kind == "static":
            if V > 1e-12:
                raise ValueError(f"{where}: speed is {V} m/s at its start; a static segment "
                                 "needs speed 0 (add an accelerate segment with to_speed_mps: 0)")
        elif kind == "turn":
            key, val = _one_of(seg, "rate_dps", "angle_deg", where)
            r = math.radians(val) if key == "rate_dps" else math.radians(val) / (D - T)
            coord = 1.0 if bool(seg.get("coordinated", True)) else 0.0
            bank = math.degrees(math.atan(V * abs(r) / G0))
            if coord and bank > 80.0:
                raise ValueError(f"{where}: coordinated bank of {bank:.1f} deg is beyond 80 deg")
        elif kind == "climb":
            if V <= 0:
                raise ValueError(f"{where}: a climb needs speed > 0")
            key, val = _one_of(seg, "gamma_deg", "climb_m", where)
            if key == "gamma_deg":
                target = math.radians(val)
            else:
                target = _solve_climb(val, V, gam, D, T, where)
            if abs(target) >= math.radians(89.0):
                raise ValueError(f"{where}: flight-path angle must lie within +-89 deg")
            dg = target - gam
        elif kind == "accelerate":
            key, val = _one_of(seg, "accel_mps2", "to_speed_mps", where)
            aV = val if key == "accel_mps2" else (val - V) / (D - T)
            if V + aV * (D - T) < -1e-9:
                raise ValueError(f"{where}: speed would become negative")
        rows.append((t0, D, T, aV, r, dg, coord, V, psi, gam, kind == "static"))
        V = max(V + aV * (D - T), 0.0)
        psi = psi + r * (D - T)
        t0 += D
    tab = {k: np.array([row[j] for row in rows]) for j, k in enumerate(
        ("t0", "D", "T", "aV", "r", "dg", "coord", "V0", "psi0", "gam0", "static"))}
    return st, tab, t0


def _window(u, D, T):
    """Raised-cosine window: w, w', W = integral of w from 0; w rises over T and falls over T."""
    rise = u < T
    fall = u > D - T
    ur = np.clip(u / T, 0.0, 1.0)
    uf = np.clip((D - u) / T, 0.0, 1.0)
    w = np.where(rise, 0.5 - 0.5 * np.cos(np.pi * ur),
                 np.where(fall, 0.5 - 0.5 * np.cos(np.pi * uf), 1.0))
    wd = np.where(rise, 0.5 * np.pi / T * np.sin(np.pi * ur),
                  np.where(fall, -0.5 * np.pi / T * np.sin(np.pi * uf), 0.0))
    Wr = 0.5 * (u - T / np.pi * np.sin(np.pi * ur))
    Wf = (D - T) - 0.5 * ((D - u) - T / np.pi * np.sin(np.pi * uf))
    W = np.where(rise, Wr, np.where(fall, Wf, 0.5 * T + (u - T)))
    return w, wd, W


def _solve_climb(climb_m, V, gam0, D, T, where):
    from scipy.optimize import brentq

    u = np.linspace(0.0, D, 4001)
    w = _window(u, D, T)[0]

    def height(target):
        s = np.sin(gam0 + (target - gam0) * w)
        return V * np.sum((s[1:] + s[:-1]) * 0.5 * np.diff(u)) - climb_m

    lim = math.radians(85.0)
    if height(-lim) * height(lim) > 0:
        raise ValueError(f"{where}: 'climb_m' {climb_m} m is not reachable at {V} m/s "
                         f"in {D} s (|gamma| <= 85 deg)")
    return brentq(height, -lim, lim, xtol=1e-13)


def _profile(tau, st, tab):
    """Speed, heading, flight path and body attitude with their rates at times ``tau`` (s).

    ``tau`` must be sorted; it is split at the segment starts and each piece is evaluated
    with that segment's scalars (constant pieces are plain fills).
    """
    n = tau.size
    out = [np.empty(n) for _ in range(9)]
    V, Vd, psi, psid, gam, gamd, roll, rolld, pitch = out
    cuts = np.searchsorted(tau, tab["t0"][1:], side="left")
    edges = np.concatenate([[0], cuts, [n]])
    for s in range(len(tab["t0"])):
        a, b = int(edges[s]), int(edges[s + 1])
        if b <= a:
            continue
        D, T = tab["D"][s], tab["T"][s]
        aV, r, dg, coord = tab["aV"][s], tab["r"][s], tab["dg"][s], tab["coord"][s]
        V0, psi0, gam0 = tab["V0"][s], tab["psi0"][s], tab["gam0"][s]
        if aV == 0.0 and r == 0.0 and dg == 0.0:
            V[a:b], Vd[a:b], psi[a:b], psid[a:b] = V0, 0.0, psi0, 0.0
            gam[a:b], gamd[a:b], roll[a:b], rolld[a:b] = gam0, 0.0, st["roll_off"], 0.0
            pitch[a:b] = gam0 + st["pitch_off"]
            continue
        u = np.clip(tau[a:b] - tab["t0"][s], 0.0, D)
        w, wd, W = _window(u, D, T)
        v = np.maximum(V0 + aV * W, 0.0)
        vd_ = aV * w
        pd = r * w
        k = v * pd / G0
        V[a:b], Vd[a:b] = v, vd_
        psi[a:b], psid[a:b] = psi0 + r * W, pd
        g = gam0 + dg * w
        gam[a:b], gamd[a:b] = g, dg * wd
        roll[a:b] = coord * np.arctan(k) + st["roll_off"]
        rolld[a:b] = coord * (vd_ * pd + v * r * wd) / G0 / (1.0 + k * k)
        pitch[a:b] = g + st["pitch_off"]
    return V, Vd, psi, psid, gam, gamd, roll, rolld, pitch


def _cumsimpson(f, dt, y0):
    """Integrate samples ``f`` at step dt/2 (odd length 2m+1) from y0.

    Returns values at all 2m+1 points: Simpson at the panel ends, the quadratic's first-half
    rule (h/12 (5 f0 + 8 f1 - f2)) at the mid points.
    """
    f0, f1, f2 = f[:-1:2], f[1::2], f[2::2]
    full = dt / 6.0 * (f0 + 4.0 * f1 + f2)
    half = 0.5 * dt / 12.0 * (5.0 * f0 + 8.0 * f1 - f2)
    y = np.empty(f.shape)
    ends = y0 + np.concatenate([[0.0], np.cumsum(full)])
    y[::2] = ends
    y[1::2] = ends[:-1] + half
    return y


@jit
def _imu_points(V, Vd, psi, psid, gam, gamd, roll, rolld, pitch, lat, alt, gyro, accel, quat):
    """Instantaneous gyro and accel (body FRD) at every point, quaternion at even points."""
    for i in range(V.shape[0]):
        cg, sg, cy, sy = math.cos(gam[i]), math.sin(gam[i]), math.cos(psi[i]), math.sin(psi[i])
        v = V[i]
        vn, ve, vd = v * cg * cy, v * cg * sy, -v * sg
        an = Vd[i] * cg * cy - v * (sg * gamd[i] * cy + cg * sy * psid[i])
        ae = Vd[i] * cg * sy - v * (sg * gamd[i] * sy - cg * cy * psid[i])
        ad = -Vd[i] * sg - v * cg * gamd[i]
        sl, cl = math.sin(lat[i]), math.cos(lat[i])
        rm, rn = radii_jit(lat[i])
        h = alt[i]
        wen_n, wen_e, wen_d = ve / (rn + h), -vn / (rm + h), -ve * sl / cl / (rn + h)
        wie_n, wie_d = OMEGA_E * cl, -OMEGA_E * sl
        kn, ke, kd = 2.0 * wie_n + wen_n, wen_e, 2.0 * wie_d + wen_d
        fx = an + (ke * vd - kd * ve)
        fy = ae + (kd * vn - kn * vd)
        fz = ad + (kn * ve - ke * vn) - gravity_jit(lat[i], h)
        wx, wy, wz = wie_n + wen_n, wen_e, wie_d + wen_d
        cr, sr = math.cos(roll[i]), math.sin(roll[i])
        cp, sp = math.cos(pitch[i]), math.sin(pitch[i])
        # NED -> body: C_n^b = Rx(roll)^T Ry(pitch)^T Rz(yaw)^T, in planar steps
        x1, y1 = cy * wx + sy * wy, -sy * wx + cy * wy
        x2, z2 = cp * x1 - sp * wz, sp * x1 + cp * wz
        pd = psid[i]
        gyro[i, 0] = rolld[i] - pd * sp + x2
        gyro[i, 1] = gamd[i] * cr + pd * sr * cp + cr * y1 + sr * z2
        gyro[i, 2] = -gamd[i] * sr + pd * cr * cp - sr * y1 + cr * z2
        x1, y1 = cy * fx + sy * fy, -sy * fx + cy * fy
        x2, z2 = cp * x1 - sp * fz, sp * x1 + cp * fz
        accel[i, 0] = x2
        accel[i, 1] = cr * y1 + sr * z2
        accel[i, 2] = -sr * y1 + cr * z2
        if i % 2 == 0:
            c1, s1 = math.cos(0.5 * roll[i]), math.sin(0.5 * roll[i])
            c2, s2 = math.cos(0.5 * pitch[i]), math.sin(0.5 * pitch[i])
            c3, s3 = math.cos(0.5 * psi[i]), math.sin(0.5 * psi[i])
            qw = c1 * c2 * c3 + s1 * s2 * s3
            sign = 1.0 if qw >= 0.0 else -1.0
            k = i // 2
            quat[k, 0] = sign * qw
            quat[k, 1] = sign * (s1 * c2 * c3 - c1 * s2 * s3)
            quat[k, 2] = sign * (c1 * s2 * c3 + s1 * c2 * s3)
            quat[k, 3] = sign * (c1 * c2 * s3 - s1 * s2 * c3)


def _block(k0, m, rate, st, tab, p0):
    """Truth at output samples k0..k0+m and IMU means for samples k0+1..k0+m.

    ``p0`` = (lat, lon, alt) at sample k0. Returns dict of arrays of length m+1 (IMU rows
    of length m+1 too; row 0 is the instantaneous value at k0).
    """
    dt = 1.0 / rate
    tau = (k0 + 0.5 * np.arange(2 * m + 1)) * dt
    prof = _profile(tau, st, tab)
    V, _Vd, psi, _psid, gam = prof[:5]
    cg = np.cos(gam)
    vn, ve, vd = V * cg * np.cos(psi), V * cg * np.sin(psi), -V * np.sin(gam)
    lat0, lon0, alt0 = p0
    alt = _cumsimpson(-vd, dt, alt0)
    if np.any(vn != 0.0) or np.any(ve != 0.0):
        lat = np.full(tau.shape, lat0)
        for _ in range(8):  # fixed point: the meridian radius depends on the latitude
            rm, _rn = _radii(lat)
            new = _cumsimpson(vn / (rm + alt), dt, lat0)
            done = np.max(np.abs(new - lat)) < 1e-13
            lat = new
            if done:
                break
        _rm, rn = _radii(lat)
        lon = _cumsimpson(ve / ((rn + alt) * np.cos(lat)), dt, lon0)
    else:
        lat = np.full(tau.shape, lat0)
        lon = np.full(tau.shape, lon0)
    gyro_i = np.empty((tau.size, 3))
    accel_i = np.empty((tau.size, 3))
    quat = np.empty((m + 1, 4))
    _imu_points(*prof, lat, alt, gyro_i, accel_i, quat)

    def mean(x):
        out = np.empty((m + 1, 3))
        out[0] = x[0]
        out[1:] = (x[:-1:2] + 4.0 * x[1::2] + x[2::2]) * (1.0 / 6.0)
        return out

    vel = np.stack([vn[::2], ve[::2], vd[::2]], -1)
    return {"lat": lat[::2], "lon": lon[::2], "alt": alt[::2], "vel": vel, "quat": quat,
            "gyro": mean(gyro_i), "accel": mean(accel_i)}


def _static_block(m, st, tab, p0, seg):
    lat, lon, alt = p0
    roll = tab["coord"][seg] * 0.0 + st["roll_off"]
    pitch = tab["gam0"][seg] + st["pitch_off"]
    yaw = tab["psi0"][seg]
    cbn = attitude.euler_to_dcm(roll, pitch, yaw)
    wie = np.array([OMEGA_E * math.cos(lat), 0.0, -OMEGA_E * math.sin(lat)])
    g = np.array([0.0, 0.0, -float(_gravity(lat, alt))])
    q = attitude.euler_to_quat(roll, pitch, yaw)
    n = m + 1
    return {"lat": np.full(n, lat), "lon": np.full(n, lon), "alt": np.full(n, alt),
            "vel": np.zeros((n, 3)), "quat": np.broadcast_to(q, (n, 4)),
            "gyro": np.broadcast_to(cbn.T @ wie, (n, 3)),
            "accel": np.broadcast_to(cbn.T @ g, (n, 3))}


def _times(t0_ns: int, rate: float, k0: int, k1: int) -> np.ndarray:
    """Times of samples k0..k1-1, ns (exact multiples of the period when it is whole ns)."""
    k = np.arange(k0, k1, dtype=np.int64)
    period = 1e9 / rate
    if float(period).is_integer():
        return t0_ns + k * int(period)
    return t0_ns + np.round(k * period).astype(np.int64)


def _compiled(segments, start, rate_hz):
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
    st, tab, total = _compile(segments, start if start is not None else {
        "lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 5000.0})
    n = int(round(total * rate)) + 1
    if n < 2:
        raise ValueError("the scenario is shorter than one sample interval")
    return rate, st, tab, n


def _blocks(rate, st, tab, n, block=_BLOCK):
    """The trajectory's rows in order, ``(k, arrays)`` per block: the first block holds rows
    0..m, each later one the rows after the previous block's last (the position carried from
    it: Simpson's rule restarts at a block's first row)."""
    p = (st["lat"], st["lon"], st["alt"])
    k0 = 0
    first = True
    while k0 < n - 1:
        m = min(block, n - 1 - k0)
        t_a, t_b = k0 / rate, (k0 + m) / rate
        s_a = max(int(np.searchsorted(tab["t0"], t_a, side="right")) - 1, 0)
        s_b = max(int(np.searchsorted(tab["t0"], t_b, side="left")) - 1, 0)
        if all(tab["static"][s_a:s_b + 1]) and tab["static"][s_a]:
            blk = _static_block(m, st, tab, p, s_a)
        else:
            blk = _block(k0, m, rate, st, tab, p)
        lo = 0 if first else 1  # row k0 already given by the previous block
        yield k0 + lo, {name: arr[lo:] for name, arr in blk.items()}
        p = (blk["lat"][-1], blk["lon"][-1], blk["alt"][-1])
        k0 += m
        first = False


def from_segments(segments, start=None, rate_hz: float = 100.0) -> Trajectory:
    """Build a trajectory from scenario segments (format in the module docstring).

    Parameters
    ----------
    segments : list of dict
        Scenario segments, in order.
    start : dict, optional
        Initial position, speed, heading, flight path and body offsets (degrees, m, m/s).
        Defaults to the paper's start point at rest.
    rate_hz : float
        IMU sample rate, Hz (> 0; up to tens of kHz).

    Returns
    -------
    Trajectory
        ``round(total_duration * rate_hz) + 1`` samples from ``start["t0_ns"]``; all of it in
        memory (136 bytes a sample: :class:`TrajectoryStream` gives the same rows in bounded
        memory).
    """
    rate, st, tab, n = _compiled(segments, start, rate_hz)
    out = {name: np.empty(shp) for name, shp in (
        ("lat", (n,)), ("lon", (n,)), ("alt", (n,)), ("vel", (n, 3)), ("quat", (n, 4)),
        ("gyro", (n, 3)), ("accel", (n, 3)))}
    for k, blk in _blocks(rate, st, tab, n):
        for name, arr in blk.items():
            out[name][k:k + len(arr)] = arr
    return Trajectory(_times(st["t0_ns"], rate, 0, n), out["lat"], out["lon"], out["alt"],
                      out["vel"], out["quat"], out["gyro"], out["accel"], rate)


class TrajectoryStream:
    """The rows of :func:`from_segments` computed as they are asked for, in bounded memory
    (one block of ``block`` rows and the rows asked for), for a flight of any length.

    :meth:`rows` is asked in order: ``rows(k0, k1)`` then ``rows(k1, k2)`` ... (a window may
    start anywhere at or after the previous one's start). The values equal those of
    :func:`from_segments` exactly: the same blocks computed the same way.
    """

    def __init__(self, segments, start=None, rate_hz: float = 100.0, block: int = _BLOCK):
        self.rate_hz, self._st, tab, self.n = _compiled(segments, start, rate_hz)
        self.t0_ns = int(self._st["t0_ns"])
        self._gen = _blocks(self.rate_hz, self._st, tab, self.n, block)
        self._k = 0              # first row held
        self._held: dict | None = None

    def __len__(self):
        return self.n

    def times(self, k0: int, k1: int) -> np.ndarray:
        """Times of rows k0..k1-1, ns (any rows, computed)."""
        return _times(self.t0_ns, self.rate_hz, k0, k1)

    def rows(self, k0: int, k1: int) -> dict:
        """Rows k0..k1-1: ``t_ns``, ``lat_rad``, ``lon_rad``, ``alt_m``, ``vel_ned``, ``quat``,
        ``gyro``, ``accel`` (the :class:`Trajectory` attributes; views of the rows held)."""
        k1 = min(k1, self.n)
        if k0 < self._k:
            raise ValueError(f"rows are computed in order: row {k0} is before the rows held "
                             f"(from {self._k})")
        held = self._held
        end = self._k + (len(held["lat"]) if held is not None else 0)
        if end < k1:
            # the rows from k0 on that are held, then the next blocks: one copy per block
            off = min(k0, end) - self._k
            parts = [{name: v[off:] for name, v in held.items()}] if held is not None else []
            self._k += off
            while end < k1:
                _, blk = next(self._gen)
                parts.append(blk)
                end += len(blk["lat"])
            self._held = held = {name: np.concatenate([p[name] for p in parts]) for name in parts[-1]}
        i0, i1 = k0 - self._k, k1 - self._k
        return {"t_ns": self.times(k0, k1), "lat_rad": held["lat"][i0:i1],
                "lon_rad": held["lon"][i0:i1], "alt_m": held["alt"][i0:i1],
                "vel_ned": held["vel"][i0:i1], "quat": held["quat"][i0:i1],
                "gyro": held["gyro"][i0:i1], "accel": held["accel"][i0:i1]}

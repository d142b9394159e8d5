"""Reference messages into ``ref_<source>`` streams: ATTITUDE, ATTITUDE_QUATERNION, AHRS2,
SIMSTATE and GLOBAL_POSITION_INT.

ATTITUDE and ATTITUDE_QUATERNION are the autopilot's attitude estimate (MAVLink common set),
GLOBAL_POSITION_INT its position and velocity estimate (ArduPilot's EKF, PX4's EKF2), AHRS2
ArduPilot's secondary DCM estimate and SIMSTATE a simulator's truth (ArduPilot's
``ardupilotmega`` set); AHRS2 and SIMSTATE carry no time field and get an inferred time from
the vehicle clock (:data:`~imuflow.io.mavlink.streams.FLAG_TIME_INFERRED`). The attitude
streams have both attitude forms, converted with :mod:`imuflow.ins.attitude`: ``quat``
[w, x, y, z] rotating body (FRD) to NED and ``euler`` (roll, pitch, yaw) rad, Z-Y-X. A
quaternion made from Euler angles keeps the sign of the half-angle product (``w`` may be
negative); a sent quaternion keeps the sender's sign. GLOBAL_POSITION_INT has no attitude
(``quat`` NaN; ``euler`` NaN but the yaw of its heading); its altitude is above mean sea level
(``alt_msl_m``), not the ellipsoid (``alt_m`` NaN); lat = lon = 0 means no estimate yet (NaN).
The same message also feeds the GNSS fallback of :mod:`~imuflow.io.mavlink.gnss` while no
receiver message has come.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from imuflow import units
from imuflow.ins.attitude import euler_to_quat, quat_to_euler
from imuflow.io.mavlink import gnss
from imuflow.io.mavlink.streams import FLAG_TIME_INFERRED, Stream

if TYPE_CHECKING:
    from imuflow.io.mavlink.decoder import MavlinkDecoder

ESTIMATE = "the autopilot's attitude estimate"
POSITION_ESTIMATE = "the autopilot's position and velocity estimate"
_HDG_UNKNOWN = 0xFFFF    # GLOBAL_POSITION_INT hdg: "unknown"


def _ref_stream(dec: MavlinkDecoder, source: str, **info) -> Stream:
    return dec._stream("ref_" + source.lower(), "reference", source, 0, **info)


def on_attitude(dec: MavlinkDecoder, m, arr: int) -> None:
    """ATTITUDE: Euler angles rad and body rates rad/s."""
    if not dec._accept(m):
        return
    t = dec._clock.boot_ms(m.time_boot_ms, arr)
    s = _ref_stream(dec, "ATTITUDE", label=ESTIMATE)
    dec._push(s, t, arr, 0, (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed))


def on_attitude_quaternion(dec: MavlinkDecoder, m, arr: int) -> None:
    """ATTITUDE_QUATERNION: q1..q4 = [w, x, y, z] and body rates rad/s."""
    if not dec._accept(m):
        return
    t = dec._clock.boot_ms(m.time_boot_ms, arr)
    s = _ref_stream(dec, "ATTITUDE_QUATERNION", label=ESTIMATE)
    dec._push(s, t, arr, 0, (m.q1, m.q2, m.q3, m.q4, m.rollspeed, m.pitchspeed, m.yawspeed))


def _inferred_time(dec: MavlinkDecoder, m, arr: int) -> int | None:
    """Sensor time ns of an untimed message from the followed source; None: drop it."""
    if not dec._accept(m):
        return None
    t = dec._clock.infer(arr)
    if t is None:
        dec._c["no_clock"] += 1
    return t


def on_ahrs2(dec: MavlinkDecoder, m, arr: int) -> None:
    """AHRS2 (no time field): Euler angles rad, altitude m MSL, lat/lng 1e-7 deg."""
    t = _inferred_time(dec, m, arr)
    if t is None:
        return
    s = _ref_stream(dec, "AHRS2", label="ArduPilot's secondary attitude estimate (DCM)")
    dec._push(s, t, arr, FLAG_TIME_INFERRED, (m.roll, m.pitch, m.yaw, m.altitude, m.lat, m.lng))


def on_simstate(dec: MavlinkDecoder, m, arr: int) -> None:
    """SIMSTATE (no time field): Euler angles rad, specific force m/s^2, rates rad/s, lat/lng."""
    t = _inferred_time(dec, m, arr)
    if t is None:
        return
    s = _ref_stream(dec, "SIMSTATE", truth=True,
                    label="simulator truth: attitude, specific force, body rates, position")
    dec._push(s, t, arr, FLAG_TIME_INFERRED,
              (m.roll, m.pitch, m.yaw, m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro,
               m.lat, m.lng))


def on_global_position(dec: MavlinkDecoder, m, arr: int) -> None:
    """GLOBAL_POSITION_INT: the autopilot's position estimate (lat/lon 1e-7 deg, alt mm MSL,
    vx/vy/vz cm/s NED, hdg cdeg), and the GNSS fallback while no receiver has sent."""
    if not dec._accept(m):
        return
    t = dec._clock.boot_ms(m.time_boot_ms, arr)
    s = _ref_stream(dec, "GLOBAL_POSITION_INT", label=POSITION_ESTIMATE)
    dec._push(s, t, arr, 0, (m.lat, m.lon, m.alt, m.vx, m.vy, m.vz, m.hdg))
    gnss.on_global_position(dec, m, arr)


def _global_position(v: np.ndarray, out: dict) -> None:
    """SI columns of GLOBAL_POSITION_INT rows into ``out`` (module docstring)."""
    none = (v[:, 0] == 0) & (v[:, 1] == 0)
    out["lat_deg"] = np.where(none, np.nan, v[:, 0] * units.DEG_E7_TO_DEG)
    out["lon_deg"] = np.where(none, np.nan, v[:, 1] * units.DEG_E7_TO_DEG)
    out["alt_msl_m"] = np.where(none, np.nan, v[:, 2] * units.MM)
    out["vel_ned"] = np.where(none[:, None], np.nan, v[:, 3:6] * units.CM)
    n = len(v)
    yaw = np.where(v[:, 6] == _HDG_UNKNOWN, np.nan, v[:, 6] * units.CDEG)
    out["euler"] = np.column_stack([np.full(n, np.nan), np.full(n, np.nan), np.angle(np.exp(1j * yaw))])
    out["quat"] = np.full((n, 4), np.nan)


def convert(dec: MavlinkDecoder, s: Stream, v: np.ndarray, keep: np.ndarray) -> dict:
    """SI batch columns of the rows ``v`` of a reference stream; NaN where the source is silent."""
    n = len(v)
    nan3 = np.full((n, 3), np.nan)
    nan1 = np.full(n, np.nan)
    src = s.info.source
    out = {"gyro": nan3, "accel": nan3.copy(), "vel_ned": nan3.copy(), "lat_deg": nan1,
           "lon_deg": nan1.copy(), "alt_m": nan1.copy(), "alt_msl_m": nan1.copy()}
    if src == "GLOBAL_POSITION_INT":
        _global_position(v, out)
        out["flags"] = np.zeros(n, np.uint32)
        return out
    if src == "ATTITUDE_QUATERNION":
        q = v[:, 0:4].copy()
        norm = np.linalg.norm(q, axis=1)
        q /= np.where(norm > 0, norm, np.nan)[:, None]
        out["quat"], out["euler"] = q, quat_to_euler(q)
        out["gyro"] = v[:, 4:7].copy()
    else:
        e = v[:, 0:3].copy()
        out["euler"] = e
        out["quat"] = euler_to_quat(e[:, 0], e[:, 1], e[:, 2], nonnegative_w=False)
        if src == "ATTITUDE":
            out["gyro"] = v[:, 3:6].copy()
        elif src in ("AHRS2", "SIMSTATE"):
            li, ai = (4, 3) if src == "AHRS2" else (9, None)
            lat, lon = v[:, li], v[:, li + 1]
            none = (lat == 0) & (lon == 0)
            out["lat_deg"] = np.where(none, np.nan, lat * units.DEG_E7_TO_DEG)
            out["lon_deg"] = np.where(none, np.nan, lon * units.DEG_E7_TO_DEG)
            if ai is not None:                   # AHRS2 altitude: MSL, not the ellipsoid
                out["alt_msl_m"] = np.where(none, np.nan, v[:, ai])
            if src == "SIMSTATE":
                out["accel"] = v[:, 3:6].copy()
                out["gyro"] = v[:, 6:9].copy()
    dec._drop(keep, ~np.isfinite(out["quat"]).all(axis=1), "nan")
    out["flags"] = np.zeros(n, np.uint32)
    return out


# GLOBAL_POSITION_INT is both a reference and the GNSS fallback: this handler takes it (the
# decoder merges these handlers after gnss.HANDLERS) and passes it on to the fallback
HANDLERS = {"ATTITUDE": on_attitude, "ATTITUDE_QUATERNION": on_attitude_quaternion,
            "AHRS2": on_ahrs2, "SIMSTATE": on_simstate, "GLOBAL_POSITION_INT": on_global_position}

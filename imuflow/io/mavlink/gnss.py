"""GNSS messages into ``gnss<i>`` streams: GPS_RAW_INT, GPS2_RAW and the GLOBAL_POSITION_INT
fallback.

GPS_RAW_INT and GPS2_RAW are receiver fixes (``gnss0``, ``gnss1``). GLOBAL_POSITION_INT is
the autopilot's fused position estimate, not a fix: it becomes the labelled ``gnss_fallback``
only while the vehicle has sent no receiver message. Units follow the MAVLink common message
set (mavlink.io/en/messages/common.html); the package docstring (:mod:`imuflow.io.mavlink`)
lists them and the batch keys.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from imuflow import units
from imuflow.io.mavlink.streams import FLAG_ALT_MSL, FLAG_FALLBACK, FLAG_NO_FIX, Stream

if TYPE_CHECKING:
    from imuflow.io.mavlink.decoder import MavlinkDecoder

_UINT16_UNKNOWN = 0xFFFF   # GPS_RAW_INT eph, epv, vel, cog: "unknown"
_SATS_UNKNOWN = 255


def on_gps_raw(dec: MavlinkDecoder, m, arr: int) -> None:
    """GPS_RAW_INT (instance 0) or GPS2_RAW (instance 1): a receiver fix."""
    if not dec._accept(m):
        return
    t, clock = dec._time_us(m.time_usec, arr, recent=False)
    inst = 0 if m._type == "GPS_RAW_INT" else 1
    dec._gnss_seen = True
    s = dec._stream(f"gnss{inst}", "gnss", m._type, inst)
    s.info.clock = clock
    dec._push(s, t, arr, 0, (m.fix_type, m.lat, m.lon, m.alt, m.alt_ellipsoid, m.eph, m.epv,
                             m.vel, m.cog, m.satellites_visible, m.h_acc, m.v_acc, m.vel_acc))


def on_global_position(dec: MavlinkDecoder, m, arr: int) -> None:
    """GLOBAL_POSITION_INT: the fallback stream, suppressed once a receiver message was seen."""
    if not dec.gnss_fallback or not dec._accept(m):
        return
    t = dec._clock.boot_ms(m.time_boot_ms, arr)
    if dec._gnss_seen:
        dec._c["fallback_suppressed"] += 1
        return
    s = dec._stream("gnss_fallback", "gnss", "GLOBAL_POSITION_INT", 0, fallback=True,
                    label="GLOBAL_POSITION_INT: the autopilot's fused position estimate, "
                          "not a GNSS receiver fix (no GPS_RAW_INT/GPS2_RAW seen)")
    dec._push(s, t, arr, FLAG_FALLBACK, (m.lat, m.lon, m.alt, m.vx, m.vy, m.vz))


def velocity_from_course(speed_mps: np.ndarray, course_rad: np.ndarray,
                         down_mps: np.ndarray) -> np.ndarray:
    """NED velocity (n, 3) m/s from ground speed m/s, course over ground rad and down m/s."""
    return np.stack([speed_mps * np.cos(course_rad), speed_mps * np.sin(course_rad), down_mps],
                    axis=1)


def convert(dec: MavlinkDecoder, s: Stream, v: np.ndarray, keep: np.ndarray) -> dict:
    """SI batch columns of the rows ``v`` of a GNSS stream (positions NaN without a fix)."""
    n = len(v)
    nan = np.full(n, np.nan)
    flags = np.zeros(n, np.uint32)
    if s.info.source == "GLOBAL_POSITION_INT":
        lat = v[:, 0] * units.DEG_E7_TO_DEG
        lon = v[:, 1] * units.DEG_E7_TO_DEG
        alt_msl = v[:, 2] * units.MM
        vel = v[:, 3:6] * units.CM
        flags |= FLAG_ALT_MSL
        return {"lat_deg": lat, "lon_deg": lon, "alt_m": alt_msl.copy(), "alt_msl_m": alt_msl,
                "alt_ellipsoid_m": nan.copy(), "vel_ned": vel, "h_acc_m": nan, "v_acc_m": nan.copy(), "s_acc_mps": nan.copy(),
                "hdop": nan.copy(), "vdop": nan.copy(), "fix_type": np.full(n, -1, np.int8),
                "num_sats": np.full(n, -1, np.int16), "flags": flags}
    fix = v[:, 0].astype(np.int8)
    lat = v[:, 1] * units.DEG_E7_TO_DEG
    lon = v[:, 2] * units.DEG_E7_TO_DEG
    alt_msl = v[:, 3] * units.MM
    ell = v[:, 4]
    alt_ell = np.where(ell != 0, ell * units.MM, np.nan)   # 0: not given (MAVLink 1, old firmware)
    alt = np.where(ell != 0, alt_ell, alt_msl)
    flags[ell == 0] |= FLAG_ALT_MSL
    u16 = _UINT16_UNKNOWN
    hdop = np.where(v[:, 5] == u16, np.nan, v[:, 5] * units.CENTI)
    vdop = np.where(v[:, 6] == u16, np.nan, v[:, 6] * units.CENTI)
    spd = np.where(v[:, 7] == u16, np.nan, v[:, 7] * units.CM)
    cog = np.where(v[:, 8] == u16, np.nan, v[:, 8] * units.CDEG)
    vel = velocity_from_course(spd, cog, nan)
    sats = np.where(v[:, 9] == _SATS_UNKNOWN, -1, v[:, 9]).astype(np.int16)
    h_acc = np.where(v[:, 10] > 0, v[:, 10] * units.MM, np.nan)
    v_acc = np.where(v[:, 11] > 0, v[:, 11] * units.MM, np.nan)
    s_acc = np.where(v[:, 12] > 0, v[:, 12] * units.MM, np.nan)
    nofix = fix < 2
    if nofix.any():
        lat[nofix] = np.nan
        lon[nofix] = np.nan
        alt[nofix] = np.nan
        alt_msl[nofix] = np.nan
        alt_ell[nofix] = np.nan
        flags[nofix] |= FLAG_NO_FIX
        dec._c["no_fix"] += int(np.count_nonzero(nofix & keep))
    return {"lat_deg": lat, "lon_deg": lon, "alt_m": alt, "alt_msl_m": alt_msl,
            "alt_ellipsoid_m": alt_ell, "vel_ned": vel,
            "h_acc_m": h_acc, "v_acc_m": v_acc, "s_acc_mps": s_acc, "hdop": hdop,
            "vdop": vdop, "fix_type": fix, "num_sats": sats, "flags": flags}


HANDLERS = {"GPS_RAW_INT": on_gps_raw, "GPS2_RAW": on_gps_raw,
            "GLOBAL_POSITION_INT": on_global_position}

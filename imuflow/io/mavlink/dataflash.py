"""ArduPilot DataFlash message columns into the decoder's streams: IMU, GPS (with GPA), MAG,
ATT and AHR2.

Blocks of one message type arrive as numpy columns with the format multipliers applied
(:func:`imuflow.io.mavlink.files.iter_dataflash`); they are converted as a whole, with no
per-message work. Formats and units follow ArduPilot's ``LogStructure.h``,
``AP_InertialSensor_Logging.cpp`` and ``AP_GPS`` logging (the package docstring,
:mod:`imuflow.io.mavlink`, lists them): IMU GyrX.. rad/s, AccX.. m/s^2, T degC; GPS Lat/Lng
deg, Alt m MSL, Spd m/s, GCrs deg, VZ m/s down; GPA HAcc/VAcc m, SAcc m/s; MAG MagX..
milligauss (the field with the offsets applied); ATT Roll/Pitch/Yaw deg. IMU / IMU2 / IMU3
(MAG / MAG2 / MAG3) take their instance from the ``I`` column of newer logs, else from the
name.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from imuflow import units
from imuflow.ins.attitude import euler_to_quat
from imuflow.io.mavlink.gnss import velocity_from_course
from imuflow.io.mavlink.imu import clip_flags
from imuflow.io.mavlink.streams import FLAG_ALT_MSL, FLAG_NO_FIX, Stream

if TYPE_CHECKING:
    from imuflow.io.mavlink.decoder import MavlinkDecoder

_USED = ("IMU", "GPS", "GPA", "MAG", "ATT", "AHR")   # message names without the instance digit
_NEEDED = {"IMU": ("GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"),
           "GPS": ("Status", "Lat", "Lng", "Alt"), "MAG": ("MagX", "MagY", "MagZ"),
           "ATT": ("Roll", "Pitch", "Yaw")}   # the columns each message must have to be read
_GPA_MAX_AGE_NS = units.S   # a GPS row takes the accuracies of a GPA at most this much older


def feed(dec: MavlinkDecoder, name: str, cols: dict[str, np.ndarray]) -> None:
    """Take a block of one DataFlash message type (see :meth:`MavlinkDecoder.feed_dataflash`)."""
    n = len(next(iter(cols.values()))) if cols else 0
    dec.message_counts[name] = dec.message_counts.get(name, 0) + n
    if n == 0:
        return
    base = name.rstrip("0123456789")
    if base not in _USED:
        dec._c["ignored"] += n
        return
    # only numeric, one-value columns are read: a damaged FMT can type a column as text or
    # an array, and such a column is then as good as missing
    cols = {k: v for k, v in cols.items() if v.dtype.kind in "iuf" and v.ndim == 1}
    if "TimeUS" in cols:
        t = cols["TimeUS"].astype(np.int64) * units.US
    elif "TimeMS" in cols:
        t = cols["TimeMS"].astype(np.int64) * units.MS
    else:
        dec._c["no_clock"] += n
        return
    need = _NEEDED.get(base if name != "AHR2" else "ATT", ())
    if any(k not in cols for k in need):   # a FMT without the fields (a damaged log)
        dec._c["bad_data"] += n
        return
    suffix = name[len(base):]
    if not suffix.isdigit() and suffix:
        dec._c["ignored"] += n
        return
    if "I" in cols:
        inst = cols["I"].astype(np.int64)
    else:
        inst = np.full(n, int(suffix) - 1 if suffix else 0, np.int64)
    if base == "GPA":
        _gpa(dec, inst, t, cols)
        return
    for i in np.unique(inst):
        sel = inst == i
        sub = {k: c[sel] for k, c in cols.items()}
        ti = t[sel]
        if base == "IMU":
            _imu(dec, int(i), ti, sub)
        elif base == "GPS":
            _gps(dec, int(i), ti, sub)
        elif base == "MAG":
            _mag(dec, int(i), ti, sub)
        elif base == "ATT":
            _att(dec, "ATT", ti, sub)
        elif base == "AHR" and name == "AHR2":
            _att(dec, "AHR2", ti, sub)


def _stream(dec: MavlinkDecoder, name, kind, source, instance, **info) -> Stream:
    s = dec._streams.get(name)
    if s is None:
        s = dec._stream(name, kind, source, instance, clock="dataflash",
                        sensor_id=f"dataflash:{source}[{instance}]", **info)
        s.info.system_id = s.info.component_id = None
    return s


def _chunk(s: Stream, t: np.ndarray, data: dict) -> None:
    if not len(t):                 # every row dropped (NaN) and counted
        return
    data["t_ns"] = t
    data["arrival_ns"] = t.copy()  # logged on board: no separate arrival clock
    s.chunks.append(data)
    mx = int(t.max())
    s.max_t = mx if s.max_t is None else max(s.max_t, mx)


def _imu(dec: MavlinkDecoder, inst, t, c):
    s = _stream(dec, f"imu{inst}", "imu", "IMU", inst)
    g = np.stack([c["GyrX"], c["GyrY"], c["GyrZ"]], axis=1).astype(np.float64)
    a = np.stack([c["AccX"], c["AccY"], c["AccZ"]], axis=1).astype(np.float64)
    tc = c.get("T", c.get("Temp"))   # "T" in current logs, "Temp" in older ones
    temp = tc.astype(np.float64) if tc is not None else np.full(len(t), np.nan)
    keep = np.ones(len(t), bool)
    dec._drop(keep, ~(np.isfinite(g).all(axis=1) & np.isfinite(a).all(axis=1)), "nan")
    flags = clip_flags(dec, g, a, keep)
    _chunk(s, t[keep], {"gyro": g[keep], "accel": a[keep], "temperature_c": temp[keep],
                        "flags": flags[keep]})


def _mag(dec: MavlinkDecoder, inst, t, c):
    s = _stream(dec, f"mag{inst}", "mag", "MAG", inst)
    f = np.stack([c["MagX"], c["MagY"], c["MagZ"]], axis=1).astype(np.float64) * units.MILLIGAUSS
    keep = np.ones(len(t), bool)
    dec._drop(keep, ~np.isfinite(f).all(axis=1), "nan")
    _chunk(s, t[keep], {"field": f[keep], "flags": np.zeros(int(keep.sum()), np.uint32)})


def _gpa(dec: MavlinkDecoder, inst, t, c):
    for i in np.unique(inst):
        sel = inst == i
        prev = dec._gpa.get(int(i))
        cols = [t[sel]] + [c[k][sel].astype(np.float64) if k in c else np.full(int(sel.sum()), np.nan)
                           for k in ("HAcc", "VAcc", "SAcc", "VDop")]
        if prev is not None:  # keep the last row of the previous block for matching
            cols = [np.concatenate([p[-1:], x]) for p, x in zip(prev, cols)]
        dec._gpa[int(i)] = cols


def _gps(dec: MavlinkDecoder, inst, t, c):
    s = _stream(dec, f"gnss{inst}", "gnss", "GPS", inst)
    n = len(t)
    fix = c["Status"].astype(np.int8)
    lat = c["Lat"].astype(np.float64)
    lon = c["Lng"].astype(np.float64)
    alt = c["Alt"].astype(np.float64)
    spd = c["Spd"].astype(np.float64) if "Spd" in c else np.full(n, np.nan)
    crs = c["GCrs"].astype(np.float64) * units.DEG if "GCrs" in c else np.full(n, np.nan)
    vz = c["VZ"].astype(np.float64) if "VZ" in c else np.full(n, np.nan)
    vel = velocity_from_course(spd, crs, vz)
    hacc = vacc = sacc = vdop = np.full(n, np.nan)
    gpa = dec._gpa.get(inst)
    if gpa is not None and len(gpa[0]):
        j = np.searchsorted(gpa[0], t, side="right") - 1
        ok = (j >= 0) & (t - gpa[0][np.maximum(j, 0)] <= _GPA_MAX_AGE_NS)
        jj = np.maximum(j, 0)
        hacc, vacc, sacc, vdop = (np.where(ok, x[jj], np.nan) for x in gpa[1:])
    hdop = c["HDop"].astype(np.float64) if "HDop" in c else np.full(n, np.nan)
    sats = c["NSats"].astype(np.int16) if "NSats" in c else np.full(n, -1, np.int16)
    flags = np.full(n, FLAG_ALT_MSL, np.uint32)
    nofix = fix < 2
    if nofix.any():
        lat, lon, alt = (np.where(nofix, np.nan, x) for x in (lat, lon, alt))
        flags[nofix] |= FLAG_NO_FIX
        dec._c["no_fix"] += int(np.count_nonzero(nofix))
    _chunk(s, t, {"lat_deg": lat, "lon_deg": lon, "alt_m": alt, "alt_msl_m": alt.copy(),
                  "vel_ned": vel, "h_acc_m": hacc, "v_acc_m": vacc, "s_acc_mps": sacc,
                  "hdop": hdop, "vdop": vdop, "fix_type": fix, "num_sats": sats, "flags": flags})


def _att(dec: MavlinkDecoder, source, t, c):
    s = _stream(dec, "ref_attitude" if source == "ATT" else "ref_ahrs2", "reference", source, 0,
                label="the autopilot's attitude estimate (DataFlash)")
    n = len(t)
    e = np.stack([c["Roll"], c["Pitch"], c["Yaw"]], axis=1).astype(np.float64) * units.DEG
    nan1 = np.full(n, np.nan)
    lat = c["Lat"].astype(np.float64) if "Lat" in c else nan1
    lon = c["Lng"].astype(np.float64) if "Lng" in c else nan1.copy()
    alt = c["Alt"].astype(np.float64) if "Alt" in c else nan1.copy()
    quat = euler_to_quat(e[:, 0], e[:, 1], e[:, 2], nonnegative_w=False)
    _chunk(s, t, {"quat": quat, "euler": e, "gyro": np.full((n, 3), np.nan),
                  "accel": np.full((n, 3), np.nan), "lat_deg": lat, "lon_deg": lon,
                  "alt_m": alt, "flags": np.zeros(n, np.uint32)})

"""IMU messages into ``imu<i>`` streams: HIGHRES_IMU, SCALED_IMU/2/3 and RAW_IMU, with the
magnetometer they carry (``xmag .. zmag``) as the batch's ``mag`` column.

The three message families carry the same fields (``xgyro .. zacc``, ``temperature``) in
different units and with different time and instance fields, so one handler reads them all,
driven by :data:`MESSAGES`, a table of what each message is. Units follow the MAVLink common
message set (mavlink.io/en/messages/common.html) and ArduPilot's GCS_MAVLink ``send_raw_imu`` /
``send_scaled_imu`` (RAW_IMU from ArduPilot holds the same mG and mrad/s as SCALED_IMU); the
table in the package docstring (:mod:`imuflow.io.mavlink`) lists them.

One IMU instance has one stream, fed by the best message the vehicle sends for it
(HIGHRES_IMU > SCALED_IMU* > RAW_IMU); a worse one is counted ``superseded`` and dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from imuflow import units
from imuflow.io.mavlink.streams import (FLAG_CLIPPED, FLAG_CLIPPED_ACCEL, FLAG_CLIPPED_GYRO,
                                        FLAG_STALE, Stream)

if TYPE_CHECKING:
    from imuflow.io.mavlink.decoder import MavlinkDecoder


@dataclass(frozen=True, slots=True)
class ImuMessage:
    """How one IMU message type is read.

    Attributes
    ----------
    priority : higher wins an instance that several message types feed
    time_usec : time from ``time_usec`` (us since boot or since the Unix epoch); else from
        ``time_boot_ms``
    instance : the IMU instance this type always describes; None: the message's ``id`` field
    gyro_scale, accel_scale : rad/s and m/s^2 per unit of the fields; None: the unit depends on
        the autopilot (RAW_IMU, see :func:`raw_scale`)
    mag_scale : T per unit of ``xmag .. zmag`` (gauss in HIGHRES_IMU, milligauss in the integer
        messages; RAW_IMU's from ArduPilot are the same milligauss as SCALED_IMU's)
    integer : int16 fields (a value at -32768 or +-32767 is saturated) with the temperature in
        cdegC, 0 meaning "no sensor"; else SI floats with the temperature in degC
    fields_updated : the message has HIGHRES_IMU's ``fields_updated`` bitmask
    """

    priority: int
    time_usec: bool
    instance: int | None
    gyro_scale: float | None
    accel_scale: float | None
    mag_scale: float
    integer: bool
    fields_updated: bool = False


_SCALED = dict(priority=2, time_usec=False, gyro_scale=units.MRAD_PER_S, accel_scale=units.MG,
               mag_scale=units.MILLIGAUSS, integer=True)

MESSAGES: dict[str, ImuMessage] = {
    "HIGHRES_IMU": ImuMessage(priority=3, time_usec=True, instance=None, gyro_scale=1.0,
                              accel_scale=1.0, mag_scale=units.GAUSS, integer=False,
                              fields_updated=True),
    "SCALED_IMU": ImuMessage(instance=0, **_SCALED),
    "SCALED_IMU2": ImuMessage(instance=1, **_SCALED),
    "SCALED_IMU3": ImuMessage(instance=2, **_SCALED),
    "RAW_IMU": ImuMessage(priority=1, time_usec=True, instance=None, gyro_scale=None,
                          accel_scale=None, mag_scale=units.MILLIGAUSS, integer=True),
}

# per-row lookups by the row's code, the index of its message type in MESSAGES
_CODE = {name: code for code, name in enumerate(MESSAGES)}
_SPECS = tuple(MESSAGES.values())
_GYRO_SCALE = np.array([np.nan if m.gyro_scale is None else m.gyro_scale for m in _SPECS])
_ACCEL_SCALE = np.array([np.nan if m.accel_scale is None else m.accel_scale for m in _SPECS])
_PER_AUTOPILOT = np.array([m.gyro_scale is None for m in _SPECS])
_MAG_SCALE = np.array([m.mag_scale for m in _SPECS])
_INTEGER = np.array([m.integer for m in _SPECS])
_FIELDS_UPDATED = np.array([m.fields_updated for m in _SPECS])
_ALL_UPDATED = 0x3F   # HIGHRES_IMU fields_updated bits of xacc .. zgyro
_MAG_UPDATED = 0x1C0  # HIGHRES_IMU fields_updated bits of xmag .. zmag


def on_message(dec: MavlinkDecoder, m, arr: int) -> None:
    """Append one IMU message of any type in :data:`MESSAGES` to its instance's stream."""
    if not dec._accept(m):
        return
    mtype = m._type
    spec = MESSAGES[mtype]
    if spec.time_usec:
        t, clock = dec._time_us(m.time_usec, arr)
    else:
        t, clock = dec._clock.boot_ms(m.time_boot_ms, arr), None
    s = _instance_stream(dec, m.id if spec.instance is None else spec.instance, spec, mtype)
    if s is None:
        return
    if clock is not None:
        s.info.clock = clock
    if spec.gyro_scale is None:
        s.has_raw = True
    dec._push(s, t, arr, 0, (_CODE[mtype], m.xgyro, m.ygyro, m.zgyro, m.xacc, m.yacc, m.zacc,
                             m.temperature, m.fields_updated if spec.fields_updated else 0,
                             m.xmag, m.ymag, m.zmag))


def _instance_stream(dec: MavlinkDecoder, instance: int, spec: ImuMessage,
                     source: str) -> Stream | None:
    s = dec._imu_by_instance.get(instance)
    if s is None:
        # the instance is part of the sensor id where the message names it (its id field)
        sid = f"mavlink:{dec._src[0]}:{source}" + \
            (f"[{instance}]" if instance and spec.instance is None else "")
        s = dec._stream(f"imu{instance}", "imu", source, instance, sensor_id=sid)
        s.priority = spec.priority
        dec._imu_by_instance[instance] = s
    elif spec.priority < s.priority:
        dec._c["superseded"] += 1
        return None
    elif spec.priority > s.priority:
        s.priority = spec.priority
        s.info.source = source
        s.info.sensor_id = f"mavlink:{s.info.system_id}:{source}"
    return s


def raw_scale(dec: MavlinkDecoder) -> tuple[float, float] | None:
    """(rad/s, m/s^2) per RAW_IMU unit for the vehicle's autopilot; None if not convertible.

    ArduPilot sends mrad/s and mG; other autopilots send ADC counts of unknown scale unless
    the decoder was given ``raw_imu_scale``.
    """
    if dec.autopilot == "ardupilot":
        return units.MRAD_PER_S, units.MG
    return dec.raw_imu_scale


def clip_flags(dec: MavlinkDecoder, g: np.ndarray, a: np.ndarray, keep: np.ndarray,
               sat_g: np.ndarray | bool = False, sat_a: np.ndarray | bool = False) -> np.ndarray:
    """Per-sample clipping flags of gyro ``g`` (n, 3) rad/s and accel ``a`` (n, 3) m/s^2.

    A sample is clipped when an axis reaches ``clip_fraction`` of the range (ArduPilot's
    15.5 g of 16 g rule) or when ``sat_g`` / ``sat_a`` say its message's own range is
    exhausted; the clipped samples that are kept are counted ``clipped``.
    """
    flags = np.zeros(len(g), np.uint32)
    with np.errstate(invalid="ignore"):
        cg = sat_g | (np.abs(g) >= dec.gyro_clip).any(axis=1)
        ca = sat_a | (np.abs(a) >= dec.accel_clip).any(axis=1)
    flags[cg] |= FLAG_CLIPPED | FLAG_CLIPPED_GYRO
    flags[ca] |= FLAG_CLIPPED | FLAG_CLIPPED_ACCEL
    dec._c["clipped"] += int(np.count_nonzero((cg | ca) & keep))
    return flags


def convert(dec: MavlinkDecoder, s: Stream, v: np.ndarray, keep: np.ndarray) -> dict:
    """SI batch columns of the rows ``v`` of an IMU stream; clears ``keep`` of dropped rows."""
    code = v[:, 0].astype(np.intp)
    g = v[:, 1:4].copy()
    a = v[:, 4:7].copy()
    temp = v[:, 7].copy()
    is_int = _INTEGER[code]
    # int16 at its extreme: the message's own range is exhausted
    sat_g = is_int & ((np.abs(g) >= 32767) | (g == -32768)).any(axis=1)
    sat_a = is_int & ((np.abs(a) >= 32767) | (a == -32768)).any(axis=1)
    gs = _GYRO_SCALE[code]
    as_ = _ACCEL_SCALE[code]
    per_autopilot = _PER_AUTOPILOT[code]
    if per_autopilot.any():
        scale = raw_scale(dec)
        if scale is None:
            dec._drop(keep, per_autopilot, "unconvertible")
        else:
            gs[per_autopilot], as_[per_autopilot] = scale
    g *= gs[:, None]
    a *= as_[:, None]
    # integer temperatures: cdegC, 0 means "no sensor" (MAVLink: 0 degC is sent as 1)
    temp = np.where(is_int, np.where(temp == 0, np.nan, temp * units.CENTI), temp)
    dec._drop(keep, ~(np.isfinite(g).all(axis=1) & np.isfinite(a).all(axis=1)), "nan")
    flags = clip_flags(dec, g, a, keep, sat_g, sat_a)
    updated = v[:, 8].astype(np.int64)
    stale = _FIELDS_UPDATED[code] & ((updated & _ALL_UPDATED) != _ALL_UPDATED)
    flags[stale] |= FLAG_STALE
    return {"gyro": g, "accel": a, "temperature_c": temp, "mag": _mag(dec, v[:, 9:12], code,
                                                                      updated, keep),
            "flags": flags}


def _mag(dec: MavlinkDecoder, raw: np.ndarray, code: np.ndarray, updated: np.ndarray,
         keep: np.ndarray) -> np.ndarray:
    """The magnetometer (n, 3) T of IMU rows; NaN where the message carries none: all three
    fields 0 (ArduPilot's "no compass") or, in HIGHRES_IMU, not flagged updated. Counted
    ``mag_absent``."""
    m = raw * _MAG_SCALE[code][:, None]
    absent = np.all(raw == 0, axis=1) | ~np.isfinite(m).all(axis=1)
    absent |= _FIELDS_UPDATED[code] & ((updated & _MAG_UPDATED) != _MAG_UPDATED)
    m[absent] = np.nan
    dec._c["mag_absent"] += int(np.count_nonzero(absent & keep))
    return m


HANDLERS = dict.fromkeys(MESSAGES, on_message)

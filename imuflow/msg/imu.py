"""``ImuBatch`` messages <-> :class:`imuflow.imu.ImuSamples` (SI on both sides, no conversion).

The message holds one packed array per axis (``gyro_x`` ... ``accel_z``); the library holds
(n, 3) arrays. Optional per-sample arrays (``arrival_time_ns``, ``flags``, ``temperature_c``)
are empty in a message that does not carry them and None in the library value.
"""

from __future__ import annotations

import numpy as np

from imuflow.imu import ImuSamples

GYRO = ("gyro_x", "gyro_y", "gyro_z")
"""ImuBatch array fields of the angular rate, rad/s."""
ACCEL = ("accel_x", "accel_y", "accel_z")
"""ImuBatch array fields of the specific force, m/s^2."""
AXES = GYRO + ACCEL
"""The six channels in the order of :attr:`ImuSamples.x`."""


def imu_arrays(t_ns, gyro, accel, **optional) -> dict:
    """Array dict of an ImuBatch from (n,) times and (n, 3) gyro [rad/s] / accel [m/s^2].

    ``optional`` arrays (``arrival_time_ns``, ``flags``, ``temperature_c``) are included when
    not None and not empty.
    """
    gyro = np.asarray(gyro, dtype=np.float64)
    accel = np.asarray(accel, dtype=np.float64)
    out = {"sensor_time_ns": np.asarray(t_ns, dtype=np.int64)}
    for i, name in enumerate(GYRO):
        out[name] = gyro[:, i]
    for i, name in enumerate(ACCEL):
        out[name] = accel[:, i]
    for name, values in optional.items():
        if values is not None and len(values):
            out[name] = values
    return out


def _optional(msg, name: str, n: int):
    a = msg.arrays.get(name)
    return a if a is not None and a.size == n and n else None


def samples_from_message(msg) -> ImuSamples:
    """The samples of a decoded ImuBatch :class:`imuflow.msg.codec.Message` (``rate_hz`` 0
    when the message states no nominal rate)."""
    n = msg.require("sensor_time_ns", *GYRO, *ACCEL)
    f = msg.fields
    return ImuSamples(msg.arrays["sensor_time_ns"], msg.stack(*GYRO), msg.stack(*ACCEL),
                      rate_hz=float(f.nominal_rate_hz), sensor_id=f.sensor_id,
                      frame=f.frame, arrival_ns=_optional(msg, "arrival_time_ns", n),
                      flags=_optional(msg, "flags", n),
                      temperature_c=_optional(msg, "temperature_c", n))


def message_parts(s: ImuSamples) -> tuple[dict, dict]:
    """``(fields, arrays)`` of the ImuBatch for ``s``, for :meth:`Codec.encode`."""
    fields = {"sensor_id": s.sensor_id, "frame": s.frame, "nominal_rate_hz": float(s.rate_hz)}
    return fields, imu_arrays(s.t_ns, s.gyro, s.accel, flags=s.flags, temperature_c=s.temperature_c,
                              arrival_time_ns=s.arrival_ns)

"""``MagBatch`` messages <-> :class:`imuflow.imu.MagSamples` (tesla on both sides)."""

from __future__ import annotations

import numpy as np

from imuflow.imu import MagSamples

FIELD = ("mag_x", "mag_y", "mag_z")
"""MagBatch array fields of the flux density, T."""


def samples_from_message(msg) -> MagSamples:
    """The samples of a decoded MagBatch :class:`imuflow.msg.codec.Message`."""
    n = msg.require("sensor_time_ns", *FIELD)
    flags = msg.arrays["flags"]
    f = msg.fields
    return MagSamples(msg.arrays["sensor_time_ns"], msg.stack(*FIELD), float(f.nominal_rate_hz),
                      f.sensor_id, f.frame, flags if flags.size == n and n else None)


def message_parts(s: MagSamples) -> tuple[dict, dict]:
    """``(fields, arrays)`` of the MagBatch for ``s``, for :meth:`Codec.encode`."""
    arrays = {"sensor_time_ns": s.t_ns}
    for i, name in enumerate(FIELD):
        arrays[name] = np.ascontiguousarray(s.field[:, i])
    if s.flags is not None and len(s.flags):
        arrays["flags"] = s.flags
    return {"sensor_id": s.sensor_id, "frame": s.frame, "nominal_rate_hz": float(s.rate_hz)}, arrays

"""``SpectrumPeaks`` messages <-> :class:`imuflow.dsp.spectrum.VibrationLines`, ``RotorSpeed``
messages <-> :class:`imuflow.imu.RotorSpeed` (Hz and SI on both sides, no conversion)."""

from __future__ import annotations

import numpy as np

from imuflow.dsp.spectrum import VibrationLines
from imuflow.imu import RotorSpeed


def lines_parts(lines: VibrationLines, sensor_id: str = "") -> tuple[dict, dict]:
    """``(fields, arrays)`` of the SpectrumPeaks for ``lines``, for :meth:`Codec.encode`."""
    fields = {"sensor_id": sensor_id, "estimate_time_ns": int(lines.t_ns),
              "resolution_hz": float(lines.resolution_hz), "span_s": float(lines.span_s)}
    return fields, {"axis": lines.axis, "frequency_hz": lines.f_hz, "amplitude": lines.amplitude}


def lines_from_message(msg) -> VibrationLines:
    """The lines of a decoded SpectrumPeaks :class:`imuflow.msg.codec.Message`."""
    f = msg.fields
    return VibrationLines(int(f.estimate_time_ns), msg.arrays["axis"], msg.arrays["frequency_hz"],
                          msg.arrays["amplitude"], float(f.resolution_hz), float(f.span_s))


def rotor_parts(r: RotorSpeed) -> tuple[dict, dict]:
    """``(fields, arrays)`` of the RotorSpeed message for ``r``."""
    return {"source": r.source}, {"sensor_time_ns": r.t_ns,
                                  "frequency_hz": np.ascontiguousarray(r.f_hz)}


def rotor_from_message(msg) -> RotorSpeed:
    """The samples of a decoded RotorSpeed :class:`imuflow.msg.codec.Message`."""
    return RotorSpeed(msg.arrays["sensor_time_ns"], msg.arrays["frequency_hz"], msg.fields.source)

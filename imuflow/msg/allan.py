"""Allan models: the ``AllanModel`` message (schemas/imuflow/v1/allan.proto) <-> the dict form
of :meth:`imuflow.allan.result.AllanResult.to_dict`, SI throughout.

The dict form is also what ``imuflow allan FILE --json`` writes, so a model identified offline
on a static record can be the prior that ``allan_monitor`` publishes before it has static data
of its own, and the fusion reads a model the same way whichever way it came.
"""

from __future__ import annotations

import math

from imuflow.allan.model import TERMS
from imuflow.v1 import allan_pb2

def model_fields(d: dict, sensor_id: str = "") -> dict:
    """AllanModel fields (for ``Codec.encode``) from an ``AllanResult.to_dict()`` dict."""
    axes = []
    for ad in d["axes"]:
        ax = allan_pb2.AxisNoise(axis=ad["axis"], tau_s=_nums(ad["tau_s"]), adev=_nums(ad["adev"]),
                                 adev_lo=_nums(ad["adev_lo"]), adev_hi=_nums(ad["adev_hi"]))
        for t in TERMS:
            td = ad["terms"][t]
            term = getattr(ax, t.lower())
            term.value = _num(td["value"])
            term.lo = _num(td["lo"])
            term.hi = _num(td["hi"])
            term.unit = td.get("unit", "")
            term.tau_min_s = _num(td.get("tau_min_s"))
            term.tau_max_s = _num(td.get("tau_max_s"))
            term.valid = bool(td.get("valid", True)) and math.isfinite(term.value)
        axes.append(ax)
    return {"sensor_id": sensor_id, "sensor_time_ns": int(d.get("sensor_time_ns") or 0),
            "samples": int(d.get("n_samples", 0)), "rate_hz": float(d.get("fs_hz", 0.0)),
            "static_data": bool(d.get("static")), "confidence": float(d.get("confidence", 0.6827)),
            "axes": axes,
            "warnings": [w["message"] if isinstance(w, dict) else str(w) for w in d.get("warnings", [])]}


def _num(v) -> float:
    return float("nan") if v is None else float(v)


def _nums(vs) -> list:
    return [_num(v) for v in vs]


def model_dict(fields) -> dict:
    """The ``AllanResult.to_dict()`` form of an AllanModel message's fields (the inverse of
    :func:`model_fields`; NaN read back as None), so a consumer reads a model the same way
    from a message and from ``imuflow allan --json``."""
    axes = []
    for ax in fields.axes:
        terms = {}
        for t in TERMS:
            term = getattr(ax, t.lower())
            terms[t] = {"name": t, "value": _opt(term.value), "lo": _opt(term.lo),
                        "hi": _opt(term.hi), "unit": term.unit,
                        "tau_min_s": _opt(term.tau_min_s), "tau_max_s": _opt(term.tau_max_s),
                        "valid": bool(term.valid)}
        axes.append({"axis": ax.axis, "tau_s": [_opt(v) for v in ax.tau_s],
                     "adev": [_opt(v) for v in ax.adev],
                     "adev_lo": [_opt(v) for v in ax.adev_lo],
                     "adev_hi": [_opt(v) for v in ax.adev_hi], "terms": terms})
    return {"sensor_time_ns": int(fields.sensor_time_ns), "n_samples": int(fields.samples),
            "fs_hz": float(fields.rate_hz), "static": bool(fields.static_data),
            "confidence": float(fields.confidence), "warnings": list(fields.warnings),
            "axes": axes}


def _opt(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None

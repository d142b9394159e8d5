"""JSON that every reader takes: RFC 8259 has no NaN or Infinity (Python's ``json`` writes
them, jq and JavaScript refuse them), so a quantity that is not known is written ``null``."""

from __future__ import annotations

import math

import numpy as np


def finite(v) -> float | None:
    """``v`` as a float, or None where it is None, NaN or infinite.

    >>> finite(1), finite(float("nan")), finite(None)
    (1.0, None, None)
    """
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def clean(v):
    """A JSON-ready copy of nested dicts, lists and tuples: floats finite or None, numpy
    scalars as Python's.

    >>> clean({"rms": [1.5, float("nan")], "n": np.int64(3), "ok": np.bool_(True)})
    {'rms': [1.5, None], 'n': 3, 'ok': True}
    """
    if isinstance(v, dict):
        return {str(k): clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [clean(x) for x in v]
    if isinstance(v, (bool, np.bool_)) or v is None:
        return None if v is None else bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return finite(v)
    if isinstance(v, np.ndarray):
        return clean(v.tolist())
    return v

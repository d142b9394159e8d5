"""Every deviation of NIST SP 1065 that imuflow computes, at chosen cluster times, each with
its equivalent degrees of freedom and chi-square bounds.

The set (:data:`FAMILY`): ADEV, OADEV, MDEV, TDEV, HDEV, OHDEV and TOTDEV
(:mod:`imuflow.allan.deviation`, SP 1065 section 5); the EDF is Greenhall's
(:func:`imuflow.allan.identify.edf_segmented`: Greenhall & Riley 2003, SP 1065 Table 7 for
TOTDEV) for the noise type at each tau, taken from a fitted five-term model where there is
one (the dominant term, :func:`imuflow.allan.confidence.alpha_from_model`) and otherwise
from the deviation's own log-log slope; the bounds are SP 1065 eq. 45. A record split at gaps
or NaN sums each segment (TOTDEV's reflection needs one: on a split record it is computed on
the longest segment, and says so).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from imuflow.allan import deviation as _dev
from imuflow.allan.confidence import (ONE_SIGMA, alpha_from_model, chi2_interval,
                                      noise_alpha_from_slope)
from imuflow.allan.identify import edf_segmented
from imuflow.allan.model import coeffs_from_params
from imuflow.allan.offline import _segments, segmented_deviation

__all__ = ["FAMILY", "BoundedDeviation", "deviation_family", "UNITS"]

FAMILY = _dev.KINDS
"""adev, oadev, mdev, tdev, hdev, ohdev, totdev."""

UNITS = {"gyro": ("rad/s", "rad"), "accel": ("m/s^2", "m/s")}
"""Unit of each sensor's deviations: of the rate, and of its integral (TDEV)."""


@dataclass
class BoundedDeviation:
    """One deviation kind on every axis.

    Attributes
    ----------
    kind : str
    taus : ndarray (k,)
        Cluster times, s.
    m : ndarray (k,) int
    dev, lo, hi, edf : ndarray (k, n_axes)
        Deviation and bounds (unit: :data:`UNITS`, TDEV the second), EDF.
    alpha : ndarray (k, n_axes) int
        Noise type used for the EDF.
    n_terms : ndarray (k,) int
    confidence : float
    note : str
    """

    kind: str
    taus: np.ndarray
    m: np.ndarray
    dev: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    edf: np.ndarray
    alpha: np.ndarray
    n_terms: np.ndarray
    confidence: float
    note: str = ""
    missing_taus: list = field(default_factory=list)

    def to_dict(self, axes) -> dict:
        def lst(a):
            return [None if not np.isfinite(v) else float(v) for v in np.asarray(a, float)]

        return {"kind": self.kind, "tau_s": lst(self.taus), "m": [int(v) for v in self.m],
                "n_terms": [int(v) for v in self.n_terms], "confidence": self.confidence,
                "note": self.note, "missing_tau_s": list(self.missing_taus),
                "axes": {ax: {"dev": lst(self.dev[:, j]), "lo": lst(self.lo[:, j]),
                              "hi": lst(self.hi[:, j]), "edf": lst(self.edf[:, j]),
                              "alpha": [int(v) for v in self.alpha[:, j]]}
                         for j, ax in enumerate(axes)}}


def deviation_family(data, fs_hz, kinds=FAMILY, taus="octave", *, valid=None, breaks=None,
                     models=None, confidence=ONE_SIGMA):
    """Deviations of ``kinds`` at ``taus`` with EDF and bounds (module docstring).

    Parameters
    ----------
    data : ndarray (n, n_axes)
        Rates: rad/s (gyro), m/s^2 (accelerometer).
    fs_hz : float
    kinds : sequence of str
        Of :data:`FAMILY`.
    taus : grid spec
        :func:`imuflow.allan.deviation.tau_grid`'s: a named grid, N per decade or cluster
        times in s (each rounded to a whole number of samples).
    valid, breaks : ndarray (n,) bool, optional
        Usable samples and segment starts (:class:`imuflow.allan.guards.RecordChecker`).
    models : sequence of dict or None, optional
        Per axis, the fitted Q, N, B, K, R (SI) that sets the noise type per tau; None (or a
        None entry): the deviation's slope.
    confidence : float

    Returns
    -------
    dict kind -> BoundedDeviation
    """
    arr = np.asarray(data, dtype=np.float64)
    n, na = arr.shape
    valid = np.isfinite(arr).all(axis=1) if valid is None else np.asarray(valid, bool)
    breaks = np.zeros(n, bool) if breaks is None else np.asarray(breaks, bool)
    out = {}
    for kind in kinds:
        if kind not in FAMILY:
            raise ValueError(f"kind {kind!r}: accepted {', '.join(FAMILY)}")
        note = ""
        if kind == "totdev":
            segs = _segments(valid, breaks)
            if not segs:
                continue
            a, b = max(segs, key=lambda s: s[1] - s[0])
            if len(segs) > 1:
                note = (f"on the longest of {len(segs)} segments ({b - a} samples): the "
                        f"reflection of TOTDEV needs one contiguous record")
            dev = _dev.deviation(kind, arr[a:b], fs_hz, taus)
        else:
            dev = segmented_deviation(kind, arr, fs_hz, taus, valid=valid, breaks=breaks)
        alpha = np.zeros((dev.m.size, na), dtype=np.int64)
        edf = np.zeros((dev.m.size, na))
        for j in range(na):
            model = None if models is None else models[j]
            if model is not None and np.any(coeffs_from_params(model) > 0):
                alpha[:, j] = alpha_from_model(dev.taus, coeffs_from_params(model))
            else:
                alpha[:, j] = noise_alpha_from_slope(dev.taus, dev.dev[:, j], dev.order)
            edf[:, j] = edf_segmented(dev, alpha[:, j])
        lo, hi = chi2_interval(dev.dev, edf, confidence)
        missing = []
        if not isinstance(taus, str) and not np.isscalar(taus):
            got = set(np.round(dev.taus, 12))
            missing = [float(t) for t in np.atleast_1d(taus)
                       if round(round(float(t) * fs_hz) / fs_hz, 12) not in got]
        out[kind] = BoundedDeviation(kind, dev.taus, dev.m, dev.dev, lo, hi, edf, alpha,
                                     dev.n_terms, confidence, note, missing)
    return out

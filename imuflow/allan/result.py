"""Result data model of an Allan analysis: one identified noise term, one axis, all axes.

Plain dataclasses with ``to_dict`` (JSON-ready: lists and floats, NaN as None) mirroring the
``AllanModel`` / ``AxisNoise`` / ``NoiseTerm`` messages of ``schemas/imuflow/v1/allan.proto``.
All values SI: gyro signal rad/s (Q rad, N rad/sqrt(s), B rad/s, K rad/s/sqrt(s), R rad/s^2),
accelerometer m/s^2 (Q m/s, N m/s/sqrt(s), B m/s^2, K m/s^2/sqrt(s), R m/s^3).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from imuflow.allan.model import model_adev
from imuflow.jsontext import clean, finite

__all__ = ["TERM_UNITS", "SIGNAL_UNITS", "AXES", "NoiseTerm", "AxisResult",
           "AllanResult", "sensor_of"]

TERM_UNITS = {
    "gyro": {"Q": "rad", "N": "rad/sqrt(s)", "B": "rad/s", "K": "rad/s/sqrt(s)",
             "R": "rad/s^2"},
    "accel": {"Q": "m/s", "N": "m/s/sqrt(s)", "B": "m/s^2", "K": "m/s^2/sqrt(s)",
              "R": "m/s^3"},
}
"""SI unit of each term by sensor."""

SIGNAL_UNITS = {"gyro": "rad/s", "accel": "m/s^2"}

AXES = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")


def sensor_of(axis):
    """'gyro' or 'accel' from an axis name such as 'gyro_x' (anything else: 'gyro')."""
    return "accel" if str(axis).startswith("acc") else "gyro"


def _list(a):
    return [finite(v) for v in np.asarray(a, dtype=np.float64).ravel()]


@dataclass
class NoiseTerm:
    """One identified noise coefficient.

    Attributes
    ----------
    name : str
        "Q", "N", "B", "K" or "R".
    value, lo, hi : float
        Estimate and confidence bounds, SI (``unit``). For a term not detected, ``value`` is
        0, ``lo`` 0 and ``hi`` an upper bound; ``valid`` is False.
    unit : str
    tau_min_s, tau_max_s : float
        Cluster-time range the value came from, s.
    method : str
        "nnls" (weighted non-negative least squares) or "slope" (IEEE 952 read-off).
    valid : bool
        False when the term could not be identified from these data.
    note : str
    """

    name: str
    value: float
    lo: float
    hi: float
    unit: str
    tau_min_s: float
    tau_max_s: float
    method: str
    valid: bool = True
    note: str = ""

    def to_dict(self):
        return {"name": self.name, "value": finite(self.value), "lo": finite(self.lo),
                "hi": finite(self.hi), "unit": self.unit, "tau_min_s": finite(self.tau_min_s),
                "tau_max_s": finite(self.tau_max_s), "method": self.method,
                "valid": bool(self.valid), "note": self.note}

    def contains(self, true_value):
        """True when ``true_value`` lies inside [lo, hi]."""
        return bool(self.lo <= true_value <= self.hi)


@dataclass
class AxisResult:
    """Allan analysis of one axis.

    Attributes
    ----------
    axis : str
        "gyro_x" ... "accel_z" (or any name).
    sensor : str
        "gyro" or "accel" (sets the units).
    taus : ndarray (k,)
        Cluster times, s.
    adev, lo, hi : ndarray (k,)
        Allan deviation and its confidence interval, rad/s or m/s^2.
    edf : ndarray (k,)
        Equivalent degrees of freedom.
    n_terms : ndarray (k,)
        Squared differences summed per tau.
    terms : dict[str, NoiseTerm]
        The model used downstream (weighted NNLS).
    slope : dict[str, NoiseTerm]
        The IEEE slope-method read-offs, for comparison.
    confidence : float
        Two-sided confidence level of every bound.
    fit_tau_range : (float, float)
        Cluster times fitted, s.
    warnings : list[str]
    selection : dict
        Which terms the data support (:func:`imuflow.allan.identify.select_terms`):
        "criterion", "selected", "dropped" {term: AIC rise when kept}, "aic",
        "alternatives" [(terms, delta AIC, values)], "chi2_rise_without" {kept term: rise
        of chi2 without it}.
    band : dict
        Whether the model lies inside the 95 % band of the measured deviation
        (:func:`imuflow.allan.guards.check_model_band`): "confidence", "inside_fraction",
        "inside" per tau, "regions" that do not fit and why.
    agreement : dict
        The fit beside the slope read-offs (:func:`imuflow.allan.identify.agreement`).
    """

    axis: str
    sensor: str
    taus: np.ndarray
    adev: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    edf: np.ndarray
    n_terms: np.ndarray
    terms: dict
    slope: dict
    confidence: float
    fit_tau_range: tuple = (float("nan"), float("nan"))
    warnings: list = field(default_factory=list)
    selection: dict = field(default_factory=dict)
    band: dict = field(default_factory=dict)
    agreement: dict = field(default_factory=dict)

    @property
    def q(self):
        return self.terms["Q"]

    @property
    def n(self):
        return self.terms["N"]

    @property
    def b(self):
        return self.terms["B"]

    @property
    def k(self):
        return self.terms["K"]

    @property
    def r(self):
        return self.terms["R"]

    def model_adev(self, taus=None):
        """ADEV of the identified model at ``taus`` (default: the analysed taus)."""
        t = self.taus if taus is None else np.asarray(taus, dtype=np.float64)
        return model_adev(t, {k: v.value for k, v in self.terms.items()})

    def to_dict(self):
        return {
            "axis": self.axis, "sensor": self.sensor,
            "signal_unit": SIGNAL_UNITS[self.sensor],
            "tau_s": _list(self.taus), "adev": _list(self.adev), "adev_lo": _list(self.lo),
            "adev_hi": _list(self.hi), "edf": _list(self.edf),
            "n_terms": [int(v) for v in np.asarray(self.n_terms).ravel()],
            "confidence": float(self.confidence),
            "fit_tau_range_s": [finite(self.fit_tau_range[0]), finite(self.fit_tau_range[1])],
            "terms": {k: v.to_dict() for k, v in self.terms.items()},
            "slope_method": {k: v.to_dict() for k, v in self.slope.items()},
            "warnings": list(self.warnings),
            "selection": clean(self.selection),
            "fit_check": clean(self.band),
            "agreement": clean(self.agreement),
        }


@dataclass
class AllanResult:
    """Allan analysis of an IMU record (all axes).

    Attributes
    ----------
    axes : list[AxisResult]
    fs_hz : float
        Sample rate, Hz.
    n_samples : int
        Samples analysed (per axis, before exclusions).
    kind : str
        Deviation kind the model was fitted on ("oadev" or "adev").
    max_overlap : int or None
        Overlap cap of the estimator (None: fully overlapping).
    confidence : float
    static : bool or None
        Whether the data were judged (or declared) static.
    warnings : list[dict]
        Guard findings: {"code", "severity", "message"}.
    sensor_time_ns : int or None
        Sensor time of the last sample used.
    segments : int
        Contiguous segments the record was split into (gaps, NaN).
    """

    axes: list
    fs_hz: float
    n_samples: int
    kind: str = "oadev"
    max_overlap: int | None = None
    confidence: float = 0.6827
    static: bool | None = None
    warnings: list = field(default_factory=list)
    sensor_time_ns: int | None = None
    segments: int = 1

    def axis(self, name):
        """The :class:`AxisResult` called ``name``."""
        for a in self.axes:
            if a.axis == name:
                return a
        raise KeyError(f"no axis {name!r}; have {[a.axis for a in self.axes]}")

    @property
    def duration_s(self):
        return self.n_samples / self.fs_hz

    def to_dict(self):
        return {
            "fs_hz": float(self.fs_hz), "n_samples": int(self.n_samples),
            "duration_s": float(self.duration_s), "kind": self.kind,
            "max_overlap": self.max_overlap, "confidence": float(self.confidence),
            "static": self.static, "segments": int(self.segments),
            "sensor_time_ns": None if self.sensor_time_ns is None else int(self.sensor_time_ns),
            "warnings": list(self.warnings),
            "axes": [a.to_dict() for a in self.axes],
        }

    def to_json(self, **kw):
        """JSON text of :meth:`to_dict` (NaN written as null)."""
        kw.setdefault("indent", 2)
        return json.dumps(self.to_dict(), allow_nan=False, **kw)

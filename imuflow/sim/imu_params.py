"""Error parameters of a simulated MEMS IMU: per-triad SI values, presets and the YAML form.

Provides :class:`SensorErrors` (one triad: gyro or accelerometer) and :class:`ImuErrorParams`
(both triads; presets :meth:`ImuErrorParams.paper`, the MIMU of Ma, Zheng & Wu 2007, Tables 2
to 4, and :meth:`ImuErrorParams.ideal`), read from and written to YAML dicts in user units
through :mod:`imuflow.units` (:meth:`ImuErrorParams.from_dict`, :data:`YAML_KEYS`). The
streaming model they parameterise is :class:`imuflow.sim.imu_errors.ImuErrorModel`.

The five Allan terms (IEEE Std 952-1997 Annex C; IEEE Std 1293-1998; the paper's Table 1),
sigma^2(tau) = 3Q^2/tau^2 + N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2:

- ``quantization`` Q (rad, m/s): ADEV = sqrt(3) Q / tau;
- ``white_noise`` N (rad/sqrt(s), m/s/sqrt(s)): ADEV = N / sqrt(tau);
- ``bias_instability`` B (rad/s, m/s^2): ADEV flat at sqrt(2 ln2/pi) B = 0.6643 B over
  ``bias_instability_tau_s`` (:mod:`imuflow.sim.bias_instability`);
- ``random_walk`` K (rad/s/sqrt(s), m/s^2/sqrt(s)): ADEV = K sqrt(tau/3);
- ``ramp`` R (rad/s^2, m/s^3): ADEV = R tau / sqrt(2);

and the terms drawn once per run or fixed: ``bias`` and ``turn_on_bias_sigma``,
``scale_factor`` (and sigma), ``misalignment`` (and sigma), the ``range`` of the output, and
the ``vibration`` of the physical input (:mod:`imuflow.sim.vibration`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from imuflow import units as U
from imuflow.sim.checks import axis3, check_keys
from imuflow.sim.vibration import RandomVibration, Vibration, VibrationLine

__all__ = ["SensorErrors", "ImuErrorParams", "YAML_KEYS"]


@dataclass(frozen=True, eq=False)
class SensorErrors:
    """Error parameters of one sensor triad (gyro or accelerometer), SI, per axis.

    Every per-axis field accepts a number (same on all axes) or 3 numbers (x, y, z).
    Units are given as gyro / accelerometer.

    Parameters
    ----------
    quantization : Q, rad / m/s (quantization of the integrated output; LSB = sqrt(12) Q).
    white_noise : N, rad/sqrt(s) / m/s/sqrt(s) (angle / velocity random walk).
    bias_instability : B, rad/s / m/s^2 (ADEV flat at 0.6643 B over ``bias_instability_tau_s``).
    bias_instability_tau_s : (tau_min, tau_max), s: cluster times where the B term is flat.
    random_walk : K, rad/s/sqrt(s) / m/s^2/sqrt(s) (rate / acceleration random walk).
    ramp : R, rad/s^2 / m/s^3 (rate ramp).
    bias : fixed bias, rad/s / m/s^2.
    turn_on_bias_sigma : 1-sigma of the bias drawn once per run (bias repeatability), rad/s / m/s^2.
    scale_factor : fixed scale-factor error, fraction (0.001 = 0.1 %).
    scale_factor_sigma : 1-sigma of the scale-factor error drawn once per run, fraction.
    misalignment : fixed small-angle cross-coupling matrix (3, 3), rad, zero diagonal;
        ``misalignment[i, j]`` is the sensitivity of sensor axis i to true axis j.
    misalignment_sigma : 1-sigma of each off-diagonal element drawn once per run, rad
        (per sensor axis: row i of the matrix uses ``misalignment_sigma[i]``).
    range : full scale (clipping limit, +-range), rad/s / m/s^2; ``inf`` for none.
    vibration : :class:`Vibration` applied to the physical input before sampling.
    """

    quantization: np.ndarray = 0.0
    white_noise: np.ndarray = 0.0
    bias_instability: np.ndarray = 0.0
    bias_instability_tau_s: tuple = (1.0, 1000.0)
    random_walk: np.ndarray = 0.0
    ramp: np.ndarray = 0.0
    bias: np.ndarray = 0.0
    turn_on_bias_sigma: np.ndarray = 0.0
    scale_factor: np.ndarray = 0.0
    scale_factor_sigma: np.ndarray = 0.0
    misalignment: np.ndarray = 0.0
    misalignment_sigma: np.ndarray = 0.0
    range: np.ndarray = math.inf
    vibration: Vibration = field(default_factory=Vibration)

    def __post_init__(self):
        for name in ("quantization", "white_noise", "bias_instability", "random_walk",
                     "turn_on_bias_sigma", "scale_factor_sigma", "misalignment_sigma"):
            object.__setattr__(self, name, axis3(getattr(self, name), name))
        for name in ("ramp", "bias", "scale_factor"):
            object.__setattr__(self, name, axis3(getattr(self, name), name, nonneg=False))
        rng = axis3(self.range, "range", allow_inf=True)
        if np.any(rng <= 0):
            raise ValueError(f"range must be > 0 (or inf for no clipping), got {self.range!r}")
        object.__setattr__(self, "range", rng)
        mis = np.asarray(self.misalignment, dtype=float)
        if mis.ndim == 0:
            if mis != 0:
                raise ValueError("misalignment must be a 3x3 matrix with zero diagonal (or 0)")
            mis = np.zeros((3, 3))
        if mis.shape != (3, 3) or np.any(~np.isfinite(mis)):
            raise ValueError(f"misalignment must be a 3x3 matrix of finite numbers, got {self.misalignment!r}")
        if np.any(np.diag(mis) != 0):
            raise ValueError("misalignment must have a zero diagonal: the diagonal is scale_factor")
        object.__setattr__(self, "misalignment", mis)
        tau = tuple(float(x) for x in np.asarray(self.bias_instability_tau_s, dtype=float).ravel())
        if len(tau) != 2 or not (0 < tau[0] < tau[1] < math.inf):
            raise ValueError("bias_instability_tau_s must be [tau_min, tau_max] with 0 < tau_min < tau_max, "
                             f"got {self.bias_instability_tau_s!r}")
        object.__setattr__(self, "bias_instability_tau_s", tau)
        if not isinstance(self.vibration, Vibration):
            raise ValueError("vibration must be a Vibration")

    def replace(self, **changes) -> "SensorErrors":
        """Return a copy with ``changes`` applied (SI values)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, eq=False)
class ImuErrorParams:
    """Error parameters of an IMU: a gyro triad and an accelerometer triad (SI)."""

    gyro: SensorErrors = field(default_factory=SensorErrors)
    accel: SensorErrors = field(default_factory=SensorErrors)

    @classmethod
    def ideal(cls) -> "ImuErrorParams":
        """No errors at all: the output equals the input (no clipping either)."""
        return cls(SensorErrors(), SensorErrors())

    @classmethod
    def paper(cls) -> "ImuErrorParams":
        """The MIMU of Ma, Zheng & Wu 2007.

        Allan terms identified from their 7 h static test (Tables 3 and 4): gyro
        N = 0.0325 deg/sqrt(s), B = 0.024 deg/s, K = 0.0015 deg/s/sqrt(s); accelerometer
        N = 0.0076 m/s/sqrt(s), B = 0.00354 m/s^2 (no K or R identified, no Q or R for either).
        Data sheet (Table 2), bounds used as the 1-sigma of the per-run draws: bias repeatability
        0.3 deg/s and 2 mg, scale-factor stability 0.5 % and 0.2 %; range +-200 deg/s, +-5 g.
        B is flat over 1 s to 1000 s (the paper's cluster times reach 1000 s).

        Not modelled: the data sheet's "bias variation" (< 0.8 deg/s, < 5 mg), and its random
        drift (< 1.8 deg/h/sqrt(Hz) = 0.0005 deg/sqrt(s) and < 0.3 mg/sqrt(Hz)): the identified
        N values above are 65x and 2.6x those, so the data sheet's gyro figure is probably meant
        as 1.8 deg/sqrt(h) (= 0.030 deg/sqrt(s), close to the identified 0.0325).
        Misalignment is not stated in the paper and is zero here.
        """
        gyro = SensorErrors(
            white_noise=0.0325 * U.DEG_PER_SQRT_S,
            bias_instability=0.024 * U.DEG_PER_S,
            random_walk=0.0015 * U.DEG_PER_S_PER_SQRT_S,
            turn_on_bias_sigma=0.3 * U.DEG_PER_S,
            scale_factor_sigma=0.5 * U.PERCENT,
            range=200.0 * U.DEG_PER_S,
        )
        accel = SensorErrors(
            white_noise=0.0076 * U.M_PER_S_PER_SQRT_S,
            bias_instability=0.00354,
            turn_on_bias_sigma=2.0 * U.MG,
            scale_factor_sigma=0.2 * U.PERCENT,
            range=5.0 * U.G,
        )
        return cls(gyro, accel)

    @classmethod
    def from_dict(cls, d: dict | str | None) -> "ImuErrorParams":
        """Parse a YAML-style dict in user units (see :data:`YAML_KEYS`).

        ``d`` may be ``"paper"``, ``"ideal"``, ``None`` (ideal), or a dict with optional
        ``base`` (``"paper"`` or ``"ideal"``, default ``"ideal"``) and sections ``gyro`` and
        ``accel`` whose keys override the base, e.g.
        ``{"base": "paper", "gyro": {"arw_deg_per_sqrt_h": 0.3, "range_deg_per_s": 2000}}``.
        Unknown keys raise ``ValueError`` listing the accepted ones.
        """
        if d is None:
            return cls.ideal()
        if isinstance(d, str):
            d = {"base": d}
        if not isinstance(d, dict):
            raise ValueError(f"imu error parameters must be a dict, 'paper' or 'ideal', got {d!r}")
        check_keys(d, ("base", "gyro", "accel"), "imu")
        base = d.get("base", "ideal")
        if base not in _PRESETS:
            raise ValueError(f"imu.base must be one of {sorted(_PRESETS)}, got {base!r}")
        p = _PRESETS[base]()
        gyro = _sensor_from_dict(p.gyro, d.get("gyro") or {}, "gyro")
        accel = _sensor_from_dict(p.accel, d.get("accel") or {}, "accel")
        return cls(gyro, accel)

    def to_dict(self) -> dict:
        """Return the parameters as a YAML-style dict in user units (inverse of :meth:`from_dict`)."""
        return {"base": "ideal", "gyro": _sensor_to_dict(self.gyro, "gyro"),
                "accel": _sensor_to_dict(self.accel, "accel")}


_PRESETS = {"paper": ImuErrorParams.paper, "ideal": ImuErrorParams.ideal}

# YAML keys: field -> list of (key, unit constant); the first key is the canonical one.
_GYRO_KEYS = {
    "quantization": [("quantization_deg", U.DEG), ("quantization_urad", U.URAD)],
    "white_noise": [("arw_deg_per_sqrt_h", U.DEG_PER_SQRT_H), ("arw_deg_per_sqrt_s", U.DEG_PER_SQRT_S),
                    ("arw_deg_per_h_per_sqrt_hz", U.DEG_PER_H_PER_SQRT_HZ)],
    "bias_instability": [("bias_instability_deg_per_h", U.DEG_PER_H),
                         ("bias_instability_deg_per_s", U.DEG_PER_S)],
    "bias_instability_tau_s": [("bias_instability_tau_s", 1.0)],
    "random_walk": [("rrw_deg_per_h_per_sqrt_h", U.DEG_PER_H_PER_SQRT_H),
                    ("rrw_deg_per_s_per_sqrt_s", U.DEG_PER_S_PER_SQRT_S)],
    "ramp": [("rate_ramp_deg_per_h2", U.DEG_PER_H2), ("rate_ramp_deg_per_s2", U.DEG_PER_S2)],
    "bias": [("bias_deg_per_s", U.DEG_PER_S), ("bias_deg_per_h", U.DEG_PER_H)],
    "turn_on_bias_sigma": [("turn_on_bias_sigma_deg_per_s", U.DEG_PER_S),
                           ("turn_on_bias_sigma_deg_per_h", U.DEG_PER_H)],
    "scale_factor": [("scale_factor_percent", U.PERCENT), ("scale_factor_ppm", U.PPM)],
    "scale_factor_sigma": [("scale_factor_sigma_percent", U.PERCENT), ("scale_factor_sigma_ppm", U.PPM)],
    "misalignment": [("misalignment_mrad", U.MRAD), ("misalignment_deg", U.DEG)],
    "misalignment_sigma": [("misalignment_sigma_mrad", U.MRAD), ("misalignment_sigma_deg", U.DEG)],
    "range": [("range_deg_per_s", U.DEG_PER_S)],
    "vibration": [("vibration", None)],
}
_ACCEL_KEYS = {
    "quantization": [("quantization_m_per_s", 1.0)],
    "white_noise": [("vrw_m_per_s_per_sqrt_h", U.M_PER_S_PER_SQRT_H), ("vrw_m_per_s_per_sqrt_s", U.M_PER_S_PER_SQRT_S),
                    ("vrw_ug_per_sqrt_hz", U.UG_PER_SQRT_HZ), ("vrw_mg_per_sqrt_hz", U.MG_PER_SQRT_HZ)],
    "bias_instability": [("bias_instability_mg", U.MG), ("bias_instability_ug", U.UG),
                         ("bias_instability_m_per_s2", 1.0)],
    "bias_instability_tau_s": [("bias_instability_tau_s", 1.0)],
    "random_walk": [("accel_random_walk_m_per_s2_per_sqrt_s", 1.0),
                    ("accel_random_walk_mg_per_sqrt_h", U.MG_PER_SQRT_H)],
    "ramp": [("accel_ramp_m_per_s3", 1.0)],
    "bias": [("bias_mg", U.MG), ("bias_m_per_s2", 1.0)],
    "turn_on_bias_sigma": [("turn_on_bias_sigma_mg", U.MG), ("turn_on_bias_sigma_m_per_s2", 1.0)],
    "scale_factor": [("scale_factor_percent", U.PERCENT), ("scale_factor_ppm", U.PPM)],
    "scale_factor_sigma": [("scale_factor_sigma_percent", U.PERCENT), ("scale_factor_sigma_ppm", U.PPM)],
    "misalignment": [("misalignment_mrad", U.MRAD), ("misalignment_deg", U.DEG)],
    "misalignment_sigma": [("misalignment_sigma_mrad", U.MRAD), ("misalignment_sigma_deg", U.DEG)],
    "range": [("range_g", U.G), ("range_m_per_s2", 1.0)],
    "vibration": [("vibration", None)],
}
_LINE_AMPLITUDE_KEYS = {"gyro": [("amplitude_deg_per_s", U.DEG_PER_S)],
                        "accel": [("amplitude_g", U.G), ("amplitude_m_per_s2", 1.0)]}
_PSD_KEYS = {"gyro": [("psd_deg2_per_s2_per_hz", U.DEG2_PER_S2_PER_HZ)],
             "accel": [("psd_g2_per_hz", U.G2_PER_HZ), ("psd_m2_per_s4_per_hz", 1.0)]}

YAML_KEYS = {
    "imu": ["base", "gyro", "accel"],
    "gyro": [k for alts in _GYRO_KEYS.values() for k, _ in alts],
    "accel": [k for alts in _ACCEL_KEYS.values() for k, _ in alts],
    "vibration": ["lines", "random"],
    "vibration.lines[]": ["freq_hz", "amplitude_deg_per_s (gyro) | amplitude_g | amplitude_m_per_s2 (accel)",
                          "phase_deg", "harmonics"],
    "vibration.random": ["psd_deg2_per_s2_per_hz (gyro) | psd_g2_per_hz | psd_m2_per_s4_per_hz (accel)", "axes"],
}
"""Accepted keys of the YAML form, per section (alternatives for one quantity are exclusive)."""


def _pick(d, alternatives, where):
    """Return (key, unit, value) for the one alternative present in ``d``, or None."""
    present = [(k, u) for k, u in alternatives if k in d]
    if len(present) > 1:
        raise ValueError(f"{where}: give only one of {', '.join(k for k, _ in present)} (same quantity)")
    if not present:
        return None
    k, u = present[0]
    return k, u, d[k]


def _num(value, where):
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a number or list of numbers, got {value!r}") from None


def _vibration_from_dict(d, sensor):
    where = f"{sensor}.vibration"
    check_keys(d, ("lines", "random"), where)
    lines = []
    amp_keys = _LINE_AMPLITUDE_KEYS[sensor]
    for i, ld in enumerate(d.get("lines") or []):
        lw = f"{where}.lines[{i}]"
        check_keys(ld, ["freq_hz", *[k for k, _ in amp_keys], "phase_deg", "harmonics"], lw)
        if "freq_hz" not in ld:
            raise ValueError(f"{lw}: freq_hz is required")
        amp = _pick(ld, amp_keys, lw)
        if amp is None:
            raise ValueError(f"{lw}: one of {', '.join(k for k, _ in amp_keys)} is required")
        k, u, v = amp
        lines.append(VibrationLine(float(ld["freq_hz"]), _num(v, f"{lw}.{k}") * u,
                                   float(ld.get("phase_deg", 0.0)) * U.DEG, tuple(ld.get("harmonics") or ())))
    random = None
    rd = d.get("random")
    if rd:
        rw = f"{where}.random"
        psd_keys = _PSD_KEYS[sensor]
        check_keys(rd, [*[k for k, _ in psd_keys], "axes"], rw)
        got = _pick(rd, psd_keys, rw)
        if got is None:
            raise ValueError(f"{rw}: one of {', '.join(k for k, _ in psd_keys)} is required")
        k, u, v = got
        pts = np.asarray(v, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"{rw}.{k} must be a list of [freq_hz, psd] pairs, got {v!r}")
        random = RandomVibration(tuple((f, p * u) for f, p in pts), rd.get("axes", 1.0))
    return Vibration(tuple(lines), random)


def _vibration_to_dict(v: Vibration, sensor):
    out = {}
    ak, au = _LINE_AMPLITUDE_KEYS[sensor][0]
    if v.lines:
        out["lines"] = [{"freq_hz": ln.freq_hz, ak: (ln.amplitude / au).tolist(),
                         "phase_deg": ln.phase_rad / U.DEG, "harmonics": list(ln.harmonics)} for ln in v.lines]
    if v.random is not None:
        pk, pu = _PSD_KEYS[sensor][0]
        out["random"] = {pk: [[f, p / pu] for f, p in v.random.psd], "axes": v.random.axes.tolist()}
    return out


def _sensor_from_dict(base: SensorErrors, d: dict, sensor: str) -> SensorErrors:
    table = _GYRO_KEYS if sensor == "gyro" else _ACCEL_KEYS
    check_keys(d, YAML_KEYS[sensor], sensor)
    changes = {}
    for fname, alts in table.items():
        got = _pick(d, alts, sensor)
        if got is None:
            continue
        k, u, v = got
        if fname == "vibration":
            changes[fname] = _vibration_from_dict(v or {}, sensor)
        elif fname == "range" and v is None:
            changes[fname] = math.inf      # null: no clipping
        else:
            changes[fname] = _num(v, f"{sensor}.{k}") * u
    try:
        return dataclasses.replace(base, **changes)
    except ValueError as e:
        raise ValueError(f"{sensor}: {e}") from None


def _sensor_to_dict(p: SensorErrors, sensor: str) -> dict:
    table = _GYRO_KEYS if sensor == "gyro" else _ACCEL_KEYS
    out = {}
    for fname, alts in table.items():
        k, u = alts[0]
        v = getattr(p, fname)
        if fname == "vibration":
            out[k] = _vibration_to_dict(v, sensor)
            continue
        arr = np.asarray(v, dtype=float) / u
        if arr.ndim == 1 and np.all(arr == arr[0]):
            out[k] = float(arr[0])
        else:
            out[k] = arr.tolist()
    return out

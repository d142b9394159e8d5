"""IMU noise models for the filter: from a data sheet, or from an Allan identification.

The paper (Ma, Zheng & Wu 2007, section 3) models the long-term errors with Allan variance
and puts them in the integrated filter; "direct Kalman integration" instead takes the data
sheet. Both land in :class:`imuflow.ins.imu_noise.ImuNoise` (SI units).

Data-sheet rule (:func:`datasheet`), for the paper's MIMU: white noise from the "random drift"
line; turn-on bias 1-sigma from "bias repeatability"; as the sheet states no in-run bias
stability, the bias is modelled as a first-order Gauss-Markov process whose 1-sigma is the
repeatability with a 1 h correlation time. The gyro line reads "< 1.8 deg/h/sqrt(Hz)", 65 times
below the N = 0.0325 deg/sqrt(s) the paper identifies; read as 1.8 deg/sqrt(h) it agrees with
it within 8 %, so that reading is taken (a unit slip in the paper). The accelerometer line
"< 0.3 mg/sqrt(Hz)" is taken as printed.

Allan rule (:func:`noise_from_allan_model`, the one mapping from Allan terms to the filter's
noise; IEEE Std 952-1997 coefficients, SI): the angle/velocity random walk ``N`` is the white
noise density, the rate random walk ``K`` the bias random walk, and the bias-instability
coefficient ``B`` (the Allan floor is ``sqrt(2 ln 2 / pi) B = 0.664 B``) becomes a first-order
Gauss-Markov bias whose Allan peak equals that floor: a Gauss-Markov process of 1-sigma
``sigma`` peaks at ``0.4375 sigma`` near ``T = 1.89 tau``, so
``sigma = 0.664 B / 0.4375 = 1.52 B``, with a chosen correlation time ``tau``.
"""

from __future__ import annotations

import math

import numpy as np

from imuflow import units
from imuflow.ins.imu_noise import ImuNoise

__all__ = ["DATASHEET", "datasheet", "noise_from_allan_model"]

DATASHEET = {
    "gyro_arw": 1.8 * units.DEG_PER_SQRT_H,          # rad/sqrt(s)
    "accel_vrw": 0.3 * units.MG_PER_SQRT_HZ,         # m/s/sqrt(s)
    "gyro_bias_repeatability": 0.3 * units.DEG_PER_S,  # rad/s
    "accel_bias_repeatability": 2.0 * units.MG,      # m/s^2
    "bias_tau_s": 3600.0,
}

_IEEE_FLAT = math.sqrt(2.0 * math.log(2.0) / math.pi)  # 0.6643: Allan floor = B * this
_GM_PEAK = 0.4375  # max Allan deviation of a Gauss-Markov process / its sigma, at T ~ 1.89 tau

# (sensor, Allan term) -> (ImuNoise field, factor from the coefficient to the field)
GM_SIGMA_PER_B = _IEEE_FLAT / _GM_PEAK
"""1-sigma of the Gauss-Markov bias given to a bias instability B (the rule of the module
docstring): sigma = GM_SIGMA_PER_B * B."""

_ALLAN_TO_FIELD = {
    ("gyro", "N"): ("gyro_arw", 1.0),
    ("gyro", "B"): ("gyro_bias_instability", GM_SIGMA_PER_B),
    ("gyro", "K"): ("gyro_rrw", 1.0),
    ("accel", "N"): ("accel_vrw", 1.0),
    ("accel", "B"): ("accel_bias_instability", GM_SIGMA_PER_B),
    ("accel", "K"): ("accel_rw", 1.0),
}


def datasheet(**overrides) -> ImuNoise:
    """The paper's data-sheet model (see the module docstring); ``overrides`` are ImuNoise fields."""
    d = DATASHEET
    fields = dict(gyro_arw=d["gyro_arw"], accel_vrw=d["accel_vrw"],
                  gyro_bias_instability=d["gyro_bias_repeatability"],
                  accel_bias_instability=d["accel_bias_repeatability"],
                  gyro_bias_tau_s=d["bias_tau_s"], accel_bias_tau_s=d["bias_tau_s"],
                  gyro_bias_init=d["gyro_bias_repeatability"],
                  accel_bias_init=d["accel_bias_repeatability"])
    fields.update(overrides)
    return ImuNoise(**fields)


def _identified(term: dict | None):
    """The SI value of an Allan term dict (``NoiseTerm.to_dict()``), None if not identified."""
    if term is None:
        return None
    v = term.get("value")
    if not term.get("valid", True) or v is None or not math.isfinite(v):
        return None
    return float(v)


def noise_from_allan_model(model: dict, base: ImuNoise | None = None,
                           tau_s: float = 300.0) -> ImuNoise:
    """The filter's noise model from an Allan identification (the rule of the module docstring).

    Parameters
    ----------
    model : dict
        The ``AllanResult.to_dict()`` form (what ``imuflow allan --json`` writes and
        :func:`imuflow.msg.allan.model_dict` makes of an AllanModel message): ``axes`` a
        list of ``{"axis": "gyro_x" ... "accel_z", "terms": {"N"|"B"|"K": {"value": SI,
        "valid": bool}}}``.
    base : ImuNoise, optional
        The model to start from (default all zero). A term that is missing, not valid or not
        finite keeps ``base``'s value, and so do the fields Allan variance does not describe:
        the turn-on bias sigmas (a record after the turn-on cannot see the turn-on bias) and
        the scale-factor sigmas.
    tau_s : float
        Gauss-Markov correlation time of the bias instability, s.

    Returns
    -------
    ImuNoise
    """
    base = base if base is not None else ImuNoise()
    fields = {name: np.array(getattr(base, name), dtype=float)
              for name in base.__dataclass_fields__}
    fields["gyro_bias_tau_s"] = fields["accel_bias_tau_s"] = tau_s
    terms = {ax["axis"]: ax.get("terms", {}) for ax in model["axes"]}
    for (sensor, term), (name, factor) in _ALLAN_TO_FIELD.items():
        for i, xyz in enumerate("xyz"):
            v = _identified(terms.get(f"{sensor}_{xyz}", {}).get(term))
            if v is not None:
                fields[name][i] = v * factor
    return ImuNoise(**fields)

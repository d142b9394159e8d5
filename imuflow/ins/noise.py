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
noise, used by the ``gnss_fusion`` service and the paper experiment alike; IEEE Std 952-1997
coefficients, SI): the angle/velocity random walk ``N`` is the white noise density, the rate
random walk ``K`` the bias random walk, and the bias-instability coefficient ``B`` (flicker
noise: an Allan floor of ``sqrt(2 ln 2 / pi) B = 0.664 B``) becomes a small sum of first-order
Gauss-Markov processes fitted to that floor over the cluster times that matter for GNSS
outages (default 1 s to 1000 s; :func:`flicker_components`). One process cannot do it: a
Gauss-Markov process of 1-sigma ``sigma`` and time ``tau`` has the Allan variance (IEEE Std
952-1997 Annex C; Brown and Hwang 2012)

    sigma_A^2(T) = 2 sigma^2 tau / T [1 - tau / (2 T) (3 - 4 exp(-T/tau) + exp(-2T/tau))]

(:func:`gauss_markov_allan_variance`), which peaks at ``0.6174 sigma`` near ``T = 1.89 tau``
(:data:`GM_ALLAN_PEAK`; an earlier rule here took 0.4375, a factor sqrt(2) low) and falls off
as ``T^(-1/2)`` above and ``T^(1/2)`` below: one process matched at its peak predicts a bias
change over a 30 s outage several times smaller than flicker noise has. Three processes with
log-spaced times (about 0.8, 18 and 320 s for 1-1000 s) hold the floor within 5 %; the
correlation times and weights come from a non-negative least-squares fit of the Allan
variance, the ends of the log-spaced grid chosen for the smallest ripple. The same
construction of flicker noise is the simulator's (:mod:`imuflow.sim.bias_instability`, with
more processes); the filter takes few because each is three states per sensor.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from imuflow import units
from imuflow.ins.imu_noise import ImuNoise

__all__ = ["DATASHEET", "GM_ALLAN_PEAK", "GM_ALLAN_PEAK_AT", "datasheet", "flicker_components",
           "gauss_markov_allan_variance", "noise_from_allan_model"]

DATASHEET = {
    "gyro_arw": 1.8 * units.DEG_PER_SQRT_H,          # rad/sqrt(s)
    "accel_vrw": 0.3 * units.MG_PER_SQRT_HZ,         # m/s/sqrt(s)
    "gyro_bias_repeatability": 0.3 * units.DEG_PER_S,  # rad/s
    "accel_bias_repeatability": 2.0 * units.MG,      # m/s^2
    "bias_tau_s": 3600.0,
}

_IEEE_FLAT = math.sqrt(2.0 * math.log(2.0) / math.pi)  # 0.6643: Allan floor = B * this

_ALLAN_TO_FIELD = {
    ("gyro", "N"): "gyro_arw",
    ("gyro", "K"): "gyro_rrw",
    ("accel", "N"): "accel_vrw",
    ("accel", "K"): "accel_rw",
}
"""(sensor, Allan term) -> the ImuNoise field that takes the coefficient as it is."""


def gauss_markov_allan_variance(T, sigma, tau):
    """Allan variance at cluster time ``T`` (s, array_like) of a first-order Gauss-Markov
    process of stationary 1-sigma ``sigma`` and correlation time ``tau`` s (continuous time,
    the closed form of the module docstring), in the unit of ``sigma`` squared."""
    x = np.asarray(T, dtype=float) / tau
    return 2.0 * sigma ** 2 / x * (1.0 - (3.0 - 4.0 * np.exp(-x) + np.exp(-2.0 * x)) / (2.0 * x))


def _gm_peak():
    from scipy.optimize import minimize_scalar

    r = minimize_scalar(lambda x: -gauss_markov_allan_variance(x, 1.0, 1.0), bounds=(0.5, 5.0),
                        method="bounded", options={"xatol": 1e-10})
    return math.sqrt(-r.fun), float(r.x)


GM_ALLAN_PEAK, GM_ALLAN_PEAK_AT = _gm_peak()
"""Largest Allan deviation of a Gauss-Markov process over its sigma (0.6174), and the cluster
time of that peak over its correlation time (1.893)."""


@functools.lru_cache(maxsize=32)
def flicker_components(n: int = 3, range_s: tuple = (1.0, 1000.0)):
    """Gauss-Markov processes whose summed Allan deviation is the flicker floor of B = 1.

    Parameters
    ----------
    n : int
        Number of processes (1: the one whose Allan peak is the floor, at the geometric
        middle of the range).
    range_s : (float, float)
        Cluster times over which the floor is held, s.

    Returns
    -------
    tau_s : ndarray (n,)
        Correlation times, s, ascending.
    sigma_per_b : ndarray (n,)
        Stationary 1-sigma of each over B (multiply by B).
    ripple : float
        Largest relative deviation of the sum's Allan deviation from ``0.6643 B`` over the
        range (200 log-spaced cluster times).
    """
    from scipy.optimize import nnls

    t1, t2 = (float(v) for v in range_s)
    if not (n >= 1 and 0 < t1 < t2):
        raise ValueError(f"flicker_components needs n >= 1 and 0 < range_s[0] < range_s[1], "
                         f"got n={n}, range_s={range_s}")
    T = np.logspace(math.log10(t1), math.log10(t2), 200)

    def ripple(tau, sig):
        adev = np.sqrt(sum(gauss_markov_allan_variance(T, s, t) for t, s in zip(tau, sig)))
        return float(np.max(np.abs(adev / _IEEE_FLAT - 1.0)))

    if n == 1:
        tau = np.array([math.sqrt(t1 * t2) / GM_ALLAN_PEAK_AT])
        sig = np.array([_IEEE_FLAT / GM_ALLAN_PEAK])
        return tau, sig, ripple(tau, sig)
    best = None
    # ends of the log-spaced grid of times, in decades from the range's ends
    for lo in np.linspace(-1.0, 0.5, 16):
        for hi in np.linspace(-1.0, 0.5, 16):
            tau = np.logspace(math.log10(t1) + lo, math.log10(t2) + hi, n)
            A = np.stack([gauss_markov_allan_variance(T, 1.0, t) for t in tau], axis=1)
            w, _ = nnls(A / _IEEE_FLAT ** 2, np.ones(T.size))
            r = ripple(tau, np.sqrt(w))
            if best is None or r < best[2]:
                best = (tau, np.sqrt(w), r)
    return best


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


def noise_from_allan_model(model: dict, base: ImuNoise | None = None, components=3,
                           range_s: tuple = (1.0, 1000.0)) -> ImuNoise:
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
    components : int or (int, int)
        Gauss-Markov processes per axis for the bias instability (:func:`flicker_components`),
        for both sensors or (gyro, accelerometer): the slowest is ``*_bias_instability`` /
        ``*_bias_tau_s``, the others ``*_bias_extra`` (three filter states each). A bias
        instability identified as zero on every axis of a sensor gets no extra components, and
        an axis whose B is zero a constant bias (``tau`` infinite).
    range_s : (float, float)
        Cluster times over which their Allan deviation holds the flicker floor, s.

    Returns
    -------
    ImuNoise
    """
    base = base if base is not None else ImuNoise()
    fields = {name: np.array(getattr(base, name), dtype=float)
              for name in base.__dataclass_fields__}
    terms = {ax["axis"]: ax.get("terms", {}) for ax in model["axes"]}

    def value(sensor, i, term):
        return _identified(terms.get(f"{sensor}_{'xyz'[i]}", {}).get(term))

    for (sensor, term), name in _ALLAN_TO_FIELD.items():
        for i in range(3):
            v = value(sensor, i, term)
            if v is not None:
                fields[name][i] = v
    n = np.broadcast_to(np.asarray(components, dtype=int), (2,))
    for sensor, n_s in zip(("gyro", "accel"), n):
        tau, sig, _ = flicker_components(int(n_s), tuple(float(v) for v in range_s))
        b = [value(sensor, i, "B") for i in range(3)]
        if all(v is None for v in b):
            continue                      # no bias instability identified: base's model stays
        have = np.array([v is not None for v in b])
        bv = np.array([0.0 if v is None else v for v in b])
        fields[f"{sensor}_bias_instability"][have] = sig[-1] * bv[have]
        # no instability: the bias is a random constant (its turn-on value), not a process
        # relaxing to zero (which would make the filter believe its estimate ever better)
        fields[f"{sensor}_bias_tau_s"][have] = np.where(bv[have] > 0, tau[-1], math.inf)
        fields[f"{sensor}_bias_extra"] = () if not np.any(bv > 0) else \
            tuple((t, s * bv) for t, s in zip(tau[:-1], sig[:-1]))
    return ImuNoise(**fields)

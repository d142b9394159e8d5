"""What the bias models predict over the paper's 30 s GNSS outage (Ma, Zheng & Wu 2007).

The filter models the gyro bias instability B of an Allan identification as a small sum of
first-order Gauss-Markov processes fitted to its flicker floor
(:func:`imuflow.ins.noise.noise_from_allan_model`, the ``gnss_fusion`` node's
``bias_components`` over ``bias_fit_range_s``), the data-sheet model as a 1 h Gauss-Markov bias
of the repeatability; the simulator makes flicker noise as a sum of
Gauss-Markov processes over the cluster times where its Allan deviation is flat
(:func:`imuflow.sim.bias_instability.fit_bias_instability`). Provides

- :func:`fast_flicker`: the part of the simulated flicker with correlation times up to the
  outage length, the bias change no estimator can carry into the outage;
- :func:`bias_drift_over_outage`: the horizontal position drift each model predicts over the
  outage from a known bias (g times the triple integral of the bias change, by quadrature).

Units: deg/s for biases, m for drifts, s.
"""

from __future__ import annotations

import math

import numpy as np

from imuflow.experiment import chains as C
from imuflow.experiment import environments as E


def fast_flicker(tc_max_s=30.0):
    """The simulator's flicker components (paper gyro) with correlation times <= ``tc_max_s``.

    Returns
    -------
    dict
        ``tc_max_s``; ``sigma_over_b``: their standard deviation over B; ``b_deg_s``: B of
        the paper's gyro; ``sigma_deg_s``: their standard deviation, deg/s.
    """
    from imuflow.sim.bias_instability import fit_bias_instability
    from imuflow.sim.imu_params import ImuErrorParams
    from imuflow.units import DEG_PER_S

    p = ImuErrorParams.paper().gyro
    tc, var, _ = fit_bias_instability(*p.bias_instability_tau_s, 1.0 / E.FS_HZ)
    fast = math.sqrt(float(np.sum(var[tc <= tc_max_s])))
    b = float(p.bias_instability[0] / DEG_PER_S)
    return {"tc_max_s": tc_max_s, "sigma_over_b": fast, "b_deg_s": b, "sigma_deg_s": fast * b}


def bias_drift_over_outage(T=E.OUTAGE_S[1] - E.OUTAGE_S[0], n=600):
    """Horizontal drift per axis over ``T`` s from a known gyro bias, for each bias model.

    The variance of ``g int (T - r)^2 / 2 (b(r) - b(0)) dr`` for a Gauss-Markov process of
    variance s^2 and time tc, whose increment covariance is
    s^2 (e^{-|r1-r2|/tc} - e^{-r1/tc} - e^{-r2/tc} + 1), by quadrature on ``n`` points.

    Returns
    -------
    dict
        ``T_s``; ``b_identified_deg_s`` (gyro_y B of the Allan prior); the filter's mapping of
        B: ``gm_tau_s`` and ``gm_sigma_over_b`` (its processes), ``gm_range_s`` (the cluster
        times they are fitted over) and ``gm_ripple`` (their Allan deviation's largest
        deviation from the floor there); ``filter_gm_m`` (that sum), ``flicker_m`` (the
        simulator's flicker of the paper's gyro), ``datasheet_sigma_deg_s``,
        ``datasheet_tau_s`` and ``datasheet_gm_m`` (the data-sheet model's bias).
    """
    from imuflow.ins.earth import gravity
    from imuflow.ins.noise import DATASHEET, flicker_components
    from imuflow.sim.bias_instability import fit_bias_instability
    from imuflow.sim.imu_params import ImuErrorParams
    from imuflow.units import DEG_PER_S

    g = float(gravity(math.radians(40.0), 5000.0))
    r = (np.arange(n) + 0.5) * T / n
    w = g * (T - r) ** 2 / 2 * T / n
    r1, r2 = np.meshgrid(r, r, indexing="ij")

    def var(s2, tc):
        return w @ (s2 * (np.exp(-abs(r1 - r2) / tc) - np.exp(-r1 / tc) - np.exp(-r2 / tc) + 1)) @ w

    b = C.prior_term("gyro_y", "B")
    rng = tuple(float(v) for v in C.FUSION["bias_fit_range_s"])
    tau, k, ripple = flicker_components(int(C.FUSION["bias_components"][0]), rng)  # sigma = k B
    p = ImuErrorParams.paper().gyro
    tc, var_k, _ = fit_bias_instability(*p.bias_instability_tau_s, 1.0 / E.FS_HZ)
    flicker = math.sqrt(sum(var(v * p.bias_instability[1] ** 2, t) for t, v in zip(tc, var_k)))
    ds, ds_tau = DATASHEET["gyro_bias_repeatability"], DATASHEET["bias_tau_s"]
    return {"T_s": T, "b_identified_deg_s": b / DEG_PER_S, "gm_sigma_over_b": [float(v) for v in k],
            "gm_tau_s": [float(v) for v in tau], "gm_range_s": rng, "gm_ripple": float(ripple),
            "filter_gm_m": math.sqrt(sum(var((kk * b) ** 2, t) for t, kk in zip(tau, k))),
            "flicker_m": flicker, "datasheet_sigma_deg_s": ds / DEG_PER_S, "datasheet_tau_s": ds_tau,
            "datasheet_gm_m": math.sqrt(var(ds ** 2, ds_tau))}

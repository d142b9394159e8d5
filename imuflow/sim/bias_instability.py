"""Bias instability (flicker noise) as a sum of first-order Gauss-Markov processes.

The bias-instability term B (rad/s, m/s^2) of the Allan model (IEEE Std 952-1997 Annex C;
IEEE Std 1293-1998; Ma, Zheng & Wu 2007, Table 1) has an Allan deviation flat at
sqrt(2 ln2/pi) B = 0.6643 B (:data:`BIAS_INSTABILITY_FACTOR`; the paper's Table 1 prints
"B/0.6648", a slip for 0.6648 B; texts also use 0.664). The simulator builds it as a sum of
first-order Gauss-Markov processes with log-spaced correlation times (2 per decade, from
tau_min/3 to 2 tau_max) whose variances are fitted by non-negative least squares so that the
exact discrete Allan variance of the sum (:func:`gauss_markov_avar`) equals (2 ln2/pi) B^2 over
``bias_instability_tau_s`` = (tau_min, tau_max) (:func:`fit_bias_instability`). The
superposition of Lorentzian spectra with log-uniform correlation times is the classical
construction of 1/f (flicker) noise (A. van der Ziel, Physica 16, 1950; M. S. Keshner, "1/f
noise", Proc. IEEE 70(3), 1982); the Allan variance of one Gauss-Markov process is that of
IEEE Std 952-1997 Annex C (also N. El-Sheimy, H. Hou, X. Niu, IEEE Trans. Instrum. Meas.
57(1), 2008). The ADEV is flat within 0.5 % over the range (about 1 % when tau_min is the
sample interval; the achieved figure is ``ImuErrorModel.bias_instability_ripple``), and falls
off outside it (slope +1/2 below tau_min, -1/2 above tau_max). The streaming realization of
the processes is :class:`imuflow.sim.imu_errors.ImuErrorModel`'s.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.optimize import nnls

__all__ = ["BIAS_INSTABILITY_FACTOR", "gauss_markov_avar", "fit_bias_instability"]

BIAS_INSTABILITY_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
"""ADEV of flicker (bias-instability) noise divided by B: sqrt(2 ln2 / pi) = 0.66428."""

_GM_PER_DECADE = 2.0


def gauss_markov_avar(m, dt, tau_c):
    """Exact Allan variance at m-sample clusters of a unit-variance sampled Gauss-Markov process.

    ``m`` (array_like) clusters of samples ``dt`` s apart, correlation time ``tau_c`` s.

    Autocovariance phi^|k| with phi = exp(-dt/tau_c): AVAR(m) = (Var(S_m) - Cov(S_m, S'_m)) / m^2,
    Var(S_m) = m + 2 [m phi (1-phi) - phi (1-phi^m)] / (1-phi)^2,
    Cov = phi (1-phi^m)^2 / (1-phi)^2.
    """
    m = np.asarray(m, dtype=float)
    a = dt / tau_c
    q = -math.expm1(-a)            # 1 - phi
    phi = 1.0 - q
    qm = -np.expm1(-m * a)         # 1 - phi^m
    var_s = m + 2.0 * (m * phi * q - phi * qm) / (q * q)
    cov = phi * qm * qm / (q * q)
    return (var_s - cov) / (m * m)


@functools.lru_cache(maxsize=64)
def fit_bias_instability(tau_min_s: float, tau_max_s: float, dt_s: float):
    """Gauss-Markov correlation times and variances whose sum has a flat Allan deviation.

    Parameters
    ----------
    tau_min_s, tau_max_s : float
        Cluster-time range where the ADEV is to be flat, s (tau_min_s >= dt_s).
    dt_s : float
        Sample interval, s.

    Returns
    -------
    tau_c : ndarray, shape (k,)
        Correlation times, s (2 per decade from tau_min/3 to 2 tau_max, zero weights dropped).
    variance : ndarray, shape (k,)
        Variance of each process for B = 1 (multiply by B^2), (unit of B)^2.
    ripple : float
        Largest relative deviation of the resulting ADEV from 0.6643 B over the range.
    """
    if not (dt_s > 0 and tau_min_s >= dt_s * (1 - 1e-9) and tau_max_s > tau_min_s):
        raise ValueError(f"bias_instability_tau_s must satisfy 1/rate_hz ({dt_s} s) <= tau_min < tau_max, "
                         f"got ({tau_min_s}, {tau_max_s})")
    lo, hi = math.log10(tau_min_s) - 0.5, math.log10(tau_max_s) + 0.3
    tau_c = np.logspace(lo, hi, int(math.ceil((hi - lo) * _GM_PER_DECADE)) + 1)
    m = np.unique(np.maximum(1.0, np.round(np.logspace(math.log10(tau_min_s), math.log10(tau_max_s), 200) / dt_s)))
    a = np.stack([gauss_markov_avar(m, dt_s, tc) for tc in tau_c], axis=1)
    w, _ = nnls(a, np.ones(len(m)))
    ripple = float(np.max(np.abs(np.sqrt(a @ w) - 1.0)))
    keep = w > 0
    return tau_c[keep], w[keep] * BIAS_INSTABILITY_FACTOR ** 2, ripple

"""The five-term Allan variance model of IEEE Std 952-1997 Annex C (Ma, Zheng & Wu 2007, eq. 7):

    sigma^2(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2
                 = sum_{n=-2..2} C_n tau^n,

with C_n = FACTORS[n] * param^2 for the terms Q, N, B, K, R (:data:`TERMS`), SI: gyro Q rad,
N rad/sqrt(s), B rad/s, K rad/s/sqrt(s), R rad/s^2; accelerometer Q m/s, N m/s/sqrt(s),
B m/s^2, K m/s^2/sqrt(s), R m/s^3. Identification from a measured deviation is
:mod:`imuflow.allan.identify`'s.

The terms are the continuous-time ones, and they hold at every cluster time tau = m / fs of a
sampled record, m = 1 included, for a sensor whose sample is the mean rate over its interval
(the angle or velocity increment over 1 / fs divided by 1 / fs: delta-angle outputs, or a
decimation filter that averages): IEEE Std 952-1997 Annex C defines the Allan variance from
the sampled angle theta(t_k), which for such a sensor is the continuous angle at t_k (as in
time and frequency metrology, NIST SP 1065, Riley 2008, sec. 4: a frequency sample is the
mean over tau_0, (x_{k+1} - x_k) / tau_0 of the phase x). For
flicker the sampled spectrum is then :func:`sampled_flicker_psd` (1/f times sinc^2, folded
at fs / 2), not 1/f cut at Nyquist (an ideal anti-alias filter: 19 % more Allan variance at
m = 1, 9 % at m = 2). The one discrete-time term the model leaves out is K^2 / (6 fs^2 tau), a
random walk sampled at points rather than averaged (:mod:`imuflow.allan.synth`,
:mod:`imuflow.allan.covariance` have it): white-like, 4e-8 of N^2 for the paper's gyro at 100 Hz.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TERMS", "POWERS", "FACTORS", "model_avar", "model_adev", "coeffs_from_params",
           "params_from_coeffs", "sampled_flicker_psd"]

TERMS = ("Q", "N", "B", "K", "R")
"""IEEE Std 952 noise terms: quantization, angle/velocity random walk, bias instability,
rate random walk, rate ramp."""

POWERS = np.arange(-2, 3)
"""Power n of tau for Q, N, B, K, R in sigma^2 = sum C_n tau^n."""

FACTORS = np.array([3.0, 1.0, 2.0 * math.log(2.0) / math.pi, 1.0 / 3.0, 0.5])
"""C_n = FACTORS[n] * param^2 (IEEE 952)."""


def _params_array(params):
    if isinstance(params, dict):
        return np.array([float(params.get(t, 0.0) or 0.0) for t in TERMS])
    p = np.asarray(params, dtype=np.float64)
    if p.shape != (5,):
        raise ValueError("params must be a dict with keys Q, N, B, K, R or 5 values")
    return p


def coeffs_from_params(params):
    """C_n (n = -2..2) from the parameters Q, N, B, K, R (dict or 5 values, SI)."""
    return FACTORS * _params_array(params) ** 2


def params_from_coeffs(c):
    """Q, N, B, K, R from the coefficients C_n (non-negative)."""
    return np.sqrt(np.maximum(np.asarray(c, dtype=np.float64), 0.0) / FACTORS)


def model_avar(taus, params):
    """Allan variance of the five-term model, (signal unit)^2.

    Parameters
    ----------
    taus : array_like
        Cluster times, s.
    params : dict or sequence
        Q, N, B, K, R in SI.
    """
    t = np.asarray(taus, dtype=np.float64)
    c = coeffs_from_params(params)
    return np.sum(c[None, :] * t[..., None] ** POWERS, axis=-1)


def model_adev(taus, params):
    """Allan deviation of the five-term model (rad/s or m/s^2)."""
    return np.sqrt(model_avar(taus, params))


def sampled_flicker_psd(f, fs_hz, B=1.0):
    """One-sided PSD of flicker rate noise B^2 / (pi f) averaged over each sample interval.

    A sensor whose sample k is the mean rate over [k, k + 1) / fs (the angle increment over
    the interval divided by it) has the continuous PSD times sinc^2(pi f / fs), folded onto
    [0, fs / 2] by the sampling:

        G_d(f) = sum_k G(|f + k fs|) sinc^2(pi (f + k fs) / fs)
               = B^2 sin^2(pi u) / (pi^3 fs) [zeta(3, u) + zeta(3, 1 - u)],   u = f / fs,

    (zeta the Hurwitz zeta function). Its Allan variance at every cluster time m / fs is the
    continuous-time one, (2 ln 2 / pi) B^2, exactly: the sampled angle is the continuous
    angle at the sample instants.

    Parameters
    ----------
    f : array_like
        Frequencies, 0 < f <= fs / 2, Hz.
    fs_hz : float
    B : float
        Bias instability coefficient (signal unit).

    Returns
    -------
    ndarray
        (signal unit)^2 / Hz.
    """
    from scipy.special import zeta
    u = np.asarray(f, dtype=np.float64) / fs_hz
    return (B * B / (math.pi ** 3 * fs_hz)) * np.sin(math.pi * u) ** 2 * \
        (zeta(3.0, u) + zeta(3.0, 1.0 - u))

"""Synthetic IMU noise with known IEEE 952 terms, for benchmarks and demonstrations.

Each term is generated so that its Allan variance is the IEEE 952 expression:

- Q: white angle (velocity) noise of std Q per sample, differenced: 3 Q^2 / tau^2 exactly;
- N: white rate noise of std N sqrt(fs): N^2 / tau;
- B: flicker rate noise, one-sided PSD B^2 / (pi f), averaged over each sample interval
  (:func:`sampled_flicker_psd`), shaped in the frequency domain over twice the record (so
  the circular wrap does not reach the data): (2 ln2 / pi) B^2 at every cluster time;
- K: random walk of the rate, increments of std K / sqrt(fs): K^2 tau / 3
  (plus K^2 / (6 fs^2 tau), the discrete-time correction);
- R: a ramp R t: R^2 tau^2 / 2 exactly.

Sampling. A sample is the mean rate over its interval, i.e. the increment of the angle
(velocity) over 1 / fs divided by 1 / fs, as an integrating MEMS gyro outputs it (delta-angle
outputs, or a decimation filter that averages its internal samples). IEEE Std 952-1997
Annex C defines the Allan variance from the sampled angle theta(t_k); for an averaging
sensor theta(t_k) is the continuous angle at t_k, so the sampled Allan variance equals the
continuous-time IEEE 952 expression at every tau = m / fs, including m = 1 (the model of
:mod:`imuflow.allan.model` and the flicker autocovariance of
:mod:`imuflow.allan.covariance`, t^2 ln|t|, are both that). White rate noise of variance
N^2 fs per sample is the same under either view; flicker is not: 1/f cut at fs / 2 (an
ideal anti-alias filter, then sampling) adds 19 % to the Allan variance at m = 1, 9 % at
m = 2 (the averaging attenuates near Nyquist by sinc^2 and folds in the power above it).
The random walk K is sampled at points (cumulative sum of increments), hence its small
discrete-time correction.

The simulator of the project (``imuflow.sim``) models a whole IMU; this module only makes
noise, and :func:`chunks` makes long records chunk by chunk in bounded memory (flicker then
by a sum of first-order Gauss-Markov processes, two per octave of correlation time, each
averaged over the sample interval).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["noise", "chunks", "sampled_flicker_psd", "PAPER_GYRO", "PAPER_ACCEL"]

from imuflow.allan.model import sampled_flicker_psd
from imuflow.units import DEG

PAPER_GYRO = {"Q": 0.0, "N": 0.0325 * DEG, "B": 0.024 * DEG, "K": 0.0015 * DEG, "R": 0.0}
"""The paper's Table 3 (gyro), SI: N rad/sqrt(s), B rad/s, K rad/s/sqrt(s)."""
PAPER_ACCEL = {"Q": 0.0, "N": 0.0076, "B": 0.00354, "K": 0.0, "R": 0.0}
"""The paper's Table 4 (accelerometer), SI: N m/s/sqrt(s), B m/s^2."""


@lru_cache(maxsize=4)
def _flicker_shape(L, fs_hz):
    """Amplitude per rfft bin (length L) turning unit white noise into averaged flicker, B = 1."""
    f = np.fft.rfftfreq(L, 1.0 / fs_hz)
    shape = np.zeros_like(f)
    # white noise of unit variance has one-sided PSD 2 / fs; scale to G_d
    shape[1:] = np.sqrt(sampled_flicker_psd(f[1:], fs_hz) * fs_hz / 2.0)
    shape.setflags(write=False)
    return shape


def _flicker(n, fs_hz, B, n_axes, rng):
    """Flicker rate noise as a sensor that averages over each sample interval outputs it.

    The spectrum is shaped over twice the record (the circular wrap does not reach the
    data) with :func:`sampled_flicker_psd`, not with B^2 / (pi f) cut at fs / 2: the latter
    (an ideal low-pass at Nyquist, then sampling) has an Allan variance 1.189, 1.089, 1.029,
    1.009, 1.003 times the model's at m = 1, 2, 4, 8, 16 (tests/test_allan_synth.py), which
    pushed the fitted Q and N up at short tau (issue 13).
    """
    L = 2 * n
    w = rng.standard_normal((L, n_axes))
    W = np.fft.rfft(w, axis=0)
    shape = B * _flicker_shape(L, float(fs_hz))
    return np.fft.irfft(W * shape[:, None], n=L, axis=0)[:n]


def noise(n, fs_hz, params, n_axes=1, seed=None):
    """Rate noise with the given IEEE 952 terms.

    Parameters
    ----------
    n : int
        Samples.
    fs_hz : float
        Sample rate, Hz.
    params : dict
        Q, N, B, K, R in SI (missing keys are zero). Either one dict for all axes or a
        list of dicts, one per axis.
    n_axes : int
    seed : int or numpy Generator

    Returns
    -------
    ndarray (n, n_axes)
        Rate, rad/s (gyro parameters) or m/s^2 (accelerometer parameters).
    """
    rng = np.random.default_rng(seed)
    plist = params if isinstance(params, (list, tuple)) else [params] * n_axes
    if len(plist) != n_axes:
        raise ValueError("one parameter dict per axis")
    out = np.zeros((n, n_axes))
    dt = 1.0 / fs_hz
    t = np.arange(n) * dt
    for j, p in enumerate(plist):
        Q, N, B, K, R = (float(p.get(k, 0.0) or 0.0) for k in "QNBKR")
        y = out[:, j]
        if N:
            y += N * math.sqrt(fs_hz) * rng.standard_normal(n)
        if Q:
            th = Q * rng.standard_normal(n + 1)
            y += np.diff(th) / dt
        if B:
            y += _flicker(n, fs_hz, B, 1, rng)[:, 0]
        if K:
            y += np.cumsum(K * math.sqrt(dt) * rng.standard_normal(n))
        if R:
            y += R * t
    return out


def _gm_bank(fs_hz, B, t_min, t_max, per_octave=2):
    """Correlation times and stds of a Gauss-Markov sum approximating flicker B^2/(pi f)."""
    k = max(2, int(math.ceil(per_octave * math.log2(t_max / t_min))) + 1)
    taus = np.geomspace(t_min, t_max, k)
    # a GM of variance s^2 and time constant T has one-sided PSD 4 s^2 T / (1 + (2 pi f T)^2);
    # summed over T in ratio r (integral over ln T) this is s^2 / (f ln r) = B^2 / (pi f)
    r = taus[1] / taus[0]
    s2 = B * B * math.log(r) / math.pi
    return taus, np.full(taus.shape, math.sqrt(s2))


def _avg_gm_terms(dt, T):
    """Exact discretisation of Gauss-Markov processes (unit variance, correlation times T)
    sampled as averages over each interval dt.

    With x_k the state at the start of interval k and a = dt / T, phi = exp(-a):
    x_{k+1} = phi x_k + e1_k, the interval's mean x_k (1 - phi) / a + e2_k, (e1, e2) jointly
    Gaussian: Var e1 = 1 - phi^2, Cov(e1, e2) = (1 - phi)^2 / a,
    Var e2 = 2 g(a) / a^2, g(a) = a - 2 (1 - phi) + (1 - phi^2) / 2 (its series below 0.1).
    e2 = beta e1 + (independent part of std ``rest``).

    Returns phi, std of e1, the mean's coefficient c0 on x_k, beta, rest (arrays like T).
    """
    a = dt / np.asarray(T, dtype=np.float64)
    phi = np.exp(-a)
    v1 = -np.expm1(-2.0 * a)
    cov = np.expm1(-a) ** 2 / a
    n = np.arange(3, 16)
    coef = (-1.0) ** n * (2.0 - 2.0 ** (n - 1)) / np.array([math.factorial(int(k)) for k in n])
    g_series = np.sum(coef[None, :] * a[:, None] ** n[None, :], axis=1)
    g_direct = a + 2.0 * np.expm1(-a) - 0.5 * np.expm1(-2.0 * a)
    g = np.where(a < 0.1, g_series, g_direct)
    v2 = 2.0 * g / (a * a)
    beta = cov / v1
    rest = np.sqrt(np.maximum(v2 - cov * cov / v1, 0.0))
    return phi, np.sqrt(v1), -np.expm1(-a) / a, beta, rest


def _flicker_bank(fs_hz, B, record_s):
    """Gauss-Markov bank for :func:`chunks`: correlation times from 1 / (32 fs) to 100 times
    the record, two per octave, each sampled as its interval average, plus the white noise
    the missing faster processes would give (variance per sample 2 s^2 T_min / (r - 1) fs).

    Returns (phi, sd_e1, c0, beta, rest, missing_sd, s): per process (``rest`` the std of
    the part of its interval mean independent of its state), the std per sample of the white
    noise standing for the missing processes, and the processes' stds.
    """
    dt = 1.0 / fs_hz
    tt, ss = _gm_bank(fs_hz, B, dt / 32.0, 100.0 * record_s)
    r = tt[1] / tt[0]
    phi, sd1, c0, beta, rest = _avg_gm_terms(dt, tt)
    missing_sd = math.sqrt(2.0 * ss[0] ** 2 * tt[0] / (r - 1.0) * fs_hz)
    return phi, ss * sd1, c0, beta, ss * rest, missing_sd, ss


def chunks(n_total, fs_hz, gyro_params, accel_params, *, chunk=1_000_000, seed=0,
           t0_ns=0, gravity=(0.0, 0.0, -9.80665)):
    """Yield (t_ns, gyro, accel) chunks of a static record with the given noise terms.

    Memory is O(chunk). White (N), random walk (K), ramp (R) and quantization (Q) are
    exact; flicker (B) is a sum of first-order Gauss-Markov processes, two per octave of
    correlation time from 1/(32 fs) to 100 times the record, each averaged over the sample
    interval (exact discretisation, :func:`_avg_gm_terms`), and white noise for the faster
    processes left out: its Allan variance is (2 ln 2 / pi) B^2 within 0.1 % from m = 1 to
    the record's length / 9 (tests/test_allan_synth.py; a point-sampled bank from 1/(4 fs)
    was 54 % above at m = 1). :func:`noise` shapes flicker exactly but needs the whole record
    in memory.

    Parameters
    ----------
    n_total : int
        Samples in the record.
    fs_hz : float
    gyro_params, accel_params : dict
        Q, N, B, K, R (SI), applied to each of the three axes.
    chunk : int
        Samples per chunk.
    seed : int
    t0_ns : int
    gravity : 3 floats
        Mean specific force added to the accelerometer (FRD, z down: -g), m/s^2.
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / fs_hz
    params = [gyro_params] * 3 + [accel_params] * 3
    T = n_total * dt
    banks = []
    for p in params:
        B = float(p.get("B", 0.0) or 0.0)
        if B:
            phi, sd1, c0, beta, rest, missing_sd, ss = _flicker_bank(fs_hz, B, T)
            # the independent parts of every process's mean and the missing processes are
            # white and independent: one draw for their sum
            white_sd = math.sqrt(np.sum(rest ** 2) + missing_sd ** 2)
            banks.append((phi, sd1, c0, beta, white_sd, rng.standard_normal(phi.size) * ss))
        else:
            banks.append(None)
    rw = np.zeros(6)
    th_prev = np.array([float(p.get("Q", 0.0) or 0.0) for p in params]) * rng.standard_normal(6)
    from scipy.signal import lfilter  # here, not at the top: scipy.signal takes ~1 s to import
    done = 0
    while done < n_total:
        n = min(chunk, n_total - done)
        t_ns = t0_ns + np.round((done + np.arange(n)) * dt * 1e9).astype(np.int64)
        out = np.empty((n, 6))
        tsec = (done + np.arange(n)) * dt
        for j, p in enumerate(params):
            Q, N, B, K, R = (float(p.get(k, 0.0) or 0.0) for k in "QNBKR")
            y = np.zeros(n)
            if N:
                y += N * math.sqrt(fs_hz) * rng.standard_normal(n)
            if Q:
                th = Q * rng.standard_normal(n)
                y += np.diff(np.concatenate([[th_prev[j]], th])) / dt
                th_prev[j] = th[-1]
            if K:
                inc = K * math.sqrt(dt) * rng.standard_normal(n)
                c = np.cumsum(inc) + rw[j]
                rw[j] = c[-1]
                y += c
            if R:
                y += R * tsec
            if banks[j] is not None:
                phi, sd1, c0, beta, white_sd, state = banks[j]
                # interval means: c0 x_k + beta e1_k, with x_k the state at the start
                # (x_0 the carried state, x_{k+1} = z_k)
                acc = white_sd * rng.standard_normal(n)
                acc[0] += np.dot(c0, state)
                for i in range(phi.size):
                    e = sd1[i] * rng.standard_normal(n)
                    z = lfilter([1.0], [1.0, -phi[i]], e, zi=[phi[i] * state[i]])[0]
                    state[i] = z[-1]
                    acc += beta[i] * e
                    acc[1:] += c0[i] * z[:-1]
                y += acc
            out[:, j] = y
        out[:, 3:] += np.asarray(gravity)[None, :]
        done += n
        yield t_ns, out[:, :3], out[:, 3:]

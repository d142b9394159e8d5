"""IMU noise model of the error-state filter and its process noise.

Provides :class:`ImuNoise` (white noise, bias instability as a first-order Gauss-Markov
process or a sum of them, bias random walks, initial sigmas; SI units) and the kernels that
turn it into the filter's discrete process model over a covariance step of ``dt``:

- :func:`process_noise`: ``Q = G Qc G^T dt`` in the layout of :mod:`imuflow.ins.error_model`:
  the white gyro and accelerometer noise enter the attitude and velocity errors through
  ``C_b^n`` (``C diag(N^2) C^T dt``), the biases directly;
- :func:`gauss_markov_variance`: the variance a bias gains over ``dt``,
  ``sigma^2 (1 - exp(-2 dt / tau)) + K^2 dt``; the Gauss-Markov part is the exact discrete
  noise of ``b' = -b / tau + w`` with white-noise density ``q = 2 sigma^2 / tau``, so the
  steady-state variance is ``sigma^2`` (Brown and Hwang, "Introduction to Random Signals
  and Applied Kalman Filtering", 4th ed., 2012: the first-order Gauss-Markov process);
- :func:`bias_transition`: the exact transition ``exp(-dt / tau)`` of those states;
- :func:`extra_transition`, :func:`extra_noise`: the same for the extra Gauss-Markov states
  of :mod:`imuflow.ins.error_model` (further bias components, the receiver's correlated
  error), from their table (:meth:`ImuNoise.extra_states` makes the IMU's rows).

Where the numbers come from (a data sheet, an Allan identification): :mod:`imuflow.ins.noise`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .earth import jit
from .error_model import (ACCEL_BIAS, ATT, GYRO_BIAS, KIND_ACCEL, KIND_GYRO, N_XT, VEL,
                          XT_AXIS, XT_KIND, XT_RW, XT_SIGMA, XT_TAU, body_to_nav_dcm)

__all__ = ["ImuNoise", "gauss_markov_variance", "bias_transition", "process_noise",
           "extra_transition", "extra_noise",
           "GYRO_WHITE", "ACCEL_WHITE", "GYRO_GM_SIGMA", "GYRO_GM_TAU", "GYRO_RW",
           "ACCEL_GM_SIGMA", "ACCEL_GM_TAU", "ACCEL_RW"]

# rows of ImuNoise.kernel_parameters(), each (3,) for x, y, z
GYRO_WHITE, ACCEL_WHITE = 0, 1
GYRO_GM_SIGMA, GYRO_GM_TAU, GYRO_RW = 2, 3, 4
ACCEL_GM_SIGMA, ACCEL_GM_TAU, ACCEL_RW = 5, 6, 7


def _axes(v, name):
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(a) | np.isinf(a)) or np.any(a < 0) or np.any(np.isnan(a)):
        raise ValueError(f"ImuNoise.{name} must be >= 0 (a number or 3 numbers, x y z)")
    return a


def _components(v, name):
    """Extra bias components as an (m, 4) array of rows (tau_s, sigma_x, sigma_y, sigma_z)."""
    rows = []
    for c in v if v is not None else ():
        c = np.hstack([np.ravel(np.asarray(x, dtype=float)) for x in c])
        if c.size == 2:
            c = np.concatenate([c[:1], np.repeat(c[1:], 3)])
        if c.size != 4 or not np.all(np.isfinite(c)) or c[0] <= 0 or np.any(c[1:] < 0):
            raise ValueError(f"ImuNoise.{name} entries must be (tau_s > 0, sigma >= 0) with sigma "
                             "a number or 3 numbers, x y z")
        rows.append(c)
    return np.array(rows, dtype=float).reshape(len(rows), 4)


@dataclass(frozen=True)
class ImuNoise:
    """IMU noise model for the filter (SI units). Each field is a number or 3 numbers (x, y, z).

    Attributes
    ----------
    gyro_arw : rad/sqrt(s)
        Angle random walk N (white rate noise density, rad/s/sqrt(Hz)).
    accel_vrw : m/s/sqrt(s)
        Velocity random walk N (white specific-force density, m/s^2/sqrt(Hz)).
    gyro_bias_instability : rad/s
        Steady-state 1-sigma of the first-order Gauss-Markov gyro bias.
    accel_bias_instability : m/s^2
        Steady-state 1-sigma of the Gauss-Markov accelerometer bias.
    gyro_bias_tau_s, accel_bias_tau_s : s
        Correlation times of those processes; ``math.inf`` makes them random constants.
    gyro_rrw : rad/s/sqrt(s)
        Rate random walk K (bias random walk).
    accel_rw : m/s^2/sqrt(s)
        Accelerometer bias random walk.
    gyro_bias_init, accel_bias_init : rad/s, m/s^2
        1-sigma of the turn-on bias (initial uncertainty only).
    gyro_scale_std, accel_scale_std : dimensionless
        1-sigma of the scale-factor errors (initial uncertainty; used with 21 states).
    gyro_bias_extra, accel_bias_extra : sequence of (tau_s, sigma)
        Further first-order Gauss-Markov components of the bias instability, each with its
        correlation time (s) and stationary 1-sigma (a number or x y z; rad/s, m/s^2), added
        to the one above: a flicker floor is a sum of them (:mod:`imuflow.ins.noise`). Each
        is three more filter states. Stored as an (m, 4) array of (tau_s, sx, sy, sz).
    """

    gyro_arw: object = 0.0
    accel_vrw: object = 0.0
    gyro_bias_instability: object = 0.0
    accel_bias_instability: object = 0.0
    gyro_bias_tau_s: object = 300.0
    accel_bias_tau_s: object = 300.0
    gyro_rrw: object = 0.0
    accel_rw: object = 0.0
    gyro_bias_init: object = 0.0
    accel_bias_init: object = 0.0
    gyro_scale_std: object = 0.0
    accel_scale_std: object = 0.0
    gyro_bias_extra: object = ()
    accel_bias_extra: object = ()

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            if name.endswith("_extra"):
                object.__setattr__(self, name, _components(getattr(self, name), name))
                continue
            a = _axes(getattr(self, name), name)
            if name.endswith("tau_s") and np.any(a <= 0):
                raise ValueError(f"ImuNoise.{name} must be > 0 (math.inf for a constant)")
            object.__setattr__(self, name, a)

    def arrays(self):
        """Fields as (3,) arrays, plus ``gyro_bias_total`` / ``accel_bias_total``: the
        initial bias 1-sigma ``sqrt(init^2 + instability^2)``."""
        d = {name: np.asarray(getattr(self, name)) for name in self.__dataclass_fields__}
        d["gyro_bias_total"] = np.hypot(d["gyro_bias_init"], d["gyro_bias_instability"])
        d["accel_bias_total"] = np.hypot(d["accel_bias_init"], d["accel_bias_instability"])
        return d

    def extra_states(self):
        """The extra-state table rows of the further bias components (:data:`error_model.XT_KIND`
        ... columns): (3 m_gyro + 3 m_accel, N_XT), gyro components first, x y z each."""
        rows = []   # the random walk K stays on the first component: XT_RW 0
        for kind, comps in ((KIND_GYRO, self.gyro_bias_extra), (KIND_ACCEL, self.accel_bias_extra)):
            for c in comps:
                for j in range(3):
                    r = np.zeros(N_XT)
                    r[XT_KIND], r[XT_AXIS], r[XT_TAU], r[XT_SIGMA] = kind, j, c[0], c[1 + j]
                    rows.append(r)
        return np.array(rows, dtype=float).reshape(len(rows), N_XT)

    def kernel_parameters(self):
        """The process-noise parameters packed for the kernels: (8, 3), rows GYRO_WHITE ...
        ACCEL_RW of this module."""
        return np.ascontiguousarray(np.stack([
            self.gyro_arw, self.accel_vrw, self.gyro_bias_instability, self.gyro_bias_tau_s,
            self.gyro_rrw, self.accel_bias_instability, self.accel_bias_tau_s, self.accel_rw,
        ]).astype(float))


@jit
def gauss_markov_variance(sigma, tau_s, rw, dt):
    """Variance a bias gains over ``dt``: Gauss-Markov (steady-state 1-sigma ``sigma``,
    correlation time ``tau_s``) plus random walk (density ``rw``), SI units squared."""
    return sigma ** 2 * (1.0 - math.exp(-2.0 * dt / tau_s)) + rw ** 2 * dt


@jit
def bias_transition(qpar, dt, Phi):
    """Set the bias diagonal of ``Phi`` to the exact Gauss-Markov transition ``exp(-dt/tau)``.

    ``qpar`` is :meth:`ImuNoise.kernel_parameters`.
    """
    for j in range(3):
        Phi[GYRO_BIAS + j, GYRO_BIAS + j] = math.exp(-dt / qpar[GYRO_GM_TAU, j])
        Phi[ACCEL_BIAS + j, ACCEL_BIAS + j] = math.exp(-dt / qpar[ACCEL_GM_TAU, j])


@jit
def process_noise(nav, qpar, dt, k, Q):
    """``Q = G Qc G^T dt`` over a covariance step of ``dt`` s, into ``Q`` (k, k).

    Parameters
    ----------
    nav : (10,)
        Packed navigation state (``strapdown.NAV_FIELDS``): its attitude resolves the white
        noise in NED.
    qpar : (8, 3)
        :meth:`ImuNoise.kernel_parameters`.
    dt : float
        Step, s.
    k : int
        Number of states; the scale-factor states have no process noise.
    Q : (k, k)
        Receives the noise.
    """
    Q[:k, :k] = 0.0
    C = np.empty((3, 3))
    body_to_nav_dcm(nav, C)
    # white rate noise -> attitude, white specific-force noise -> velocity: G = -C_b^n, C_b^n
    for i in range(3):
        for j in range(3):
            sa = 0.0
            sv = 0.0
            for m in range(3):
                sa += C[i, m] * C[j, m] * qpar[GYRO_WHITE, m] * qpar[GYRO_WHITE, m]
                sv += C[i, m] * C[j, m] * qpar[ACCEL_WHITE, m] * qpar[ACCEL_WHITE, m]
            Q[ATT + i, ATT + j] = sa * dt
            Q[VEL + i, VEL + j] = sv * dt
    for j in range(3):
        Q[GYRO_BIAS + j, GYRO_BIAS + j] = gauss_markov_variance(
            qpar[GYRO_GM_SIGMA, j], qpar[GYRO_GM_TAU, j], qpar[GYRO_RW, j], dt)
        Q[ACCEL_BIAS + j, ACCEL_BIAS + j] = gauss_markov_variance(
            qpar[ACCEL_GM_SIGMA, j], qpar[ACCEL_GM_TAU, j], qpar[ACCEL_RW, j], dt)


@jit
def extra_transition(xtab, dt, k0, Phi):
    """Set the extra states' diagonal of ``Phi`` to ``exp(-dt / tau)`` (rows of ``xtab``,
    states ``k0 + r``)."""
    for r in range(xtab.shape[0]):
        Phi[k0 + r, k0 + r] = math.exp(-dt / xtab[r, XT_TAU])


@jit
def extra_noise(xtab, dt, k0, Q):
    """The extra states' discrete noise over ``dt`` into the diagonal of ``Q``
    (:func:`gauss_markov_variance` of each row)."""
    for r in range(xtab.shape[0]):
        Q[k0 + r, k0 + r] = gauss_markov_variance(xtab[r, XT_SIGMA], xtab[r, XT_TAU],
                                                  xtab[r, XT_RW], dt)

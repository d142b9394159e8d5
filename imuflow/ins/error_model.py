"""Error-state model of the strapdown INS in NED: state layout, dynamics F, closed-loop reset.

Error state (estimate minus truth for navigation, truth minus estimate for sensor errors)::

    POS         0:3   dr   position error, NED, m   (dN = (R_M + h) dlat,
                                                    dE = (R_N + h) cos(lat) dlon, dD = -dh)
    VEL         3:6   dv   velocity error, NED, m/s
    ATT         6:9   psi  attitude error, NED, rad (C_est = (I - [psi x]) C_true)
    GYRO_BIAS   9:12  bg   gyro bias error, rad/s        (bias_true - bias_est)
    ACCEL_BIAS  12:15 ba   accel bias error, m/s^2
    GYRO_SCALE  15:18 sg   gyro scale-factor error (optional, 21 states)
    ACCEL_SCALE 18:21 sa   accel scale-factor error (optional)
    extra       k0:k       further first-order Gauss-Markov states (optional), one row each
                           of an extra-state table (:data:`XT_KIND` ... :data:`XT_RW`): the
                           receiver's correlated position error e (N, E, D, m; measured
                           minus true, truth minus estimate as the sensor errors) and the
                           faster components of a bias instability modelled as a sum of
                           Gauss-Markov processes (:mod:`imuflow.ins.noise`), each entering
                           like its sensor's bias; k0 is 15 or 21

Sensor model: ``measured = (1 + s) * true + b + noise``.

Dynamics ``x' = F x + G w``: the phi-angle error model in NED (Titterton and Weston 2004,
eqs. 12.6-12.13; Groves 2013, section 14.2.4) with the position error in metres,
Earth-rate, transport-rate and gravity-gradient couplings, and the sensor errors entering
through ``C_b^n``; the biases are first-order Gauss-Markov (``-1/tau``, see
:mod:`imuflow.ins.imu_noise`), the scale factors random constants; an extra state of a bias
component enters as its sensor's bias does, a receiver error state only the GNSS measurement
(:mod:`imuflow.ins.measurements`).

Provides
--------
- the layout: :data:`POS` ... :data:`ACCEL_SCALE` (first index of each 3-block),
  :data:`N_STATES_BIAS` (15), :data:`N_STATES_SCALE` (21), :data:`STATE_NAMES`;
- :func:`accumulate`: per IMU sample, the integrals of the fast-varying entries of F
  (specific force and ``C_b^n``) between covariance steps, in an accumulator laid out as
  :data:`ACC_DT` ... :data:`N_ACC`;
- :func:`error_dynamics`: ``M = integral of F dt`` over the accumulated interval, assembled
  from the named 3x3 blocks of F (slow terms at the end of the interval, fast terms from
  the accumulator);
- :func:`extra_dynamics`: the rows and columns of the extra states in that integral;
- :func:`body_to_nav_dcm`: ``C_b^n`` of the state's quaternion (in the kernels, and per fix);
- :func:`feed_back`: the closed-loop reset, the estimated error removed from the nominal
  navigation state and added to the sensor corrections; :func:`feed_back_extra` the same
  for the extra states, whose nominal values (the filter's estimate of each process) decay
  with it (:func:`decay_extra`: the mean of a Gauss-Markov process relaxes as
  ``exp(-dt / tau)``).
"""

from __future__ import annotations

import math

import numpy as np

from .earth import OMEGA_E, gravity_jit, jit, radii, radii_jit

__all__ = ["POS", "VEL", "ATT", "GYRO_BIAS", "ACCEL_BIAS", "GYRO_SCALE", "ACCEL_SCALE",
           "N_STATES_BIAS", "N_STATES_SCALE", "STATE_NAMES", "ACC_DT", "ACC_FORCE",
           "ACC_DCM", "ACC_DCM_DTHETA", "ACC_DCM_DV", "N_ACC", "accumulate",
           "body_to_nav_dcm", "error_dynamics", "feed_back", "XT_KIND", "XT_AXIS", "XT_TAU",
           "XT_SIGMA", "XT_RW", "N_XT", "KIND_GYRO", "KIND_ACCEL", "KIND_GNSS",
           "extra_dynamics", "decay_extra", "feed_back_extra"]

# first index of each 3-component block of the error state
POS, VEL, ATT, GYRO_BIAS, ACCEL_BIAS, GYRO_SCALE, ACCEL_SCALE = 0, 3, 6, 9, 12, 15, 18
N_STATES_BIAS = 15   # navigation + biases
N_STATES_SCALE = 21  # ... + scale factors

STATE_NAMES = (
    "dN", "dE", "dD", "dvN", "dvE", "dvD", "psiN", "psiE", "psiD",
    "bgx", "bgy", "bgz", "bax", "bay", "baz",
    "sgx", "sgy", "sgz", "sax", "say", "saz",
)

# accumulator over the interval since the last covariance step
ACC_DT = 0            # interval, s
ACC_FORCE = 1         # (3,) integral of f^n dt: the NED velocity increments, m/s
ACC_DCM = 4           # (3, 3) row-major integral of C_b^n dt, s
ACC_DCM_DTHETA = 13   # (3, 3) sum of C_b^n diag(dtheta), rad (scale-factor states only)
ACC_DCM_DV = 22       # (3, 3) sum of C_b^n diag(dv), m/s (scale-factor states only)
N_ACC = 31

# columns of the extra-state table (one row per extra state, state index k0 + row)
XT_KIND = 0     # KIND_GYRO, KIND_ACCEL: a bias component of that sensor; KIND_GNSS: receiver
XT_AXIS = 1     # the sensor axis (x, y, z) or the NED axis of the receiver error: 0, 1, 2
XT_TAU = 2      # correlation time, s
XT_SIGMA = 3    # stationary 1-sigma (SI unit of the state)
XT_RW = 4       # random-walk density added to it, unit / sqrt(s)
N_XT = 5
KIND_GYRO, KIND_ACCEL, KIND_GNSS = 0, 1, 2


@jit
def body_to_nav_dcm(nav, C):
    """``C_b^n`` (3, 3) into ``C`` from the quaternion of the packed state ``nav`` (10,)."""
    qw, qx, qy, qz = nav[6], nav[7], nav[8], nav[9]
    C[0, 0] = qw * qw + qx * qx - qy * qy - qz * qz
    C[0, 1] = 2 * (qx * qy - qw * qz)
    C[0, 2] = 2 * (qx * qz + qw * qy)
    C[1, 0] = 2 * (qx * qy + qw * qz)
    C[1, 1] = qw * qw - qx * qx + qy * qy - qz * qz
    C[1, 2] = 2 * (qy * qz - qw * qx)
    C[2, 0] = 2 * (qx * qz - qw * qy)
    C[2, 1] = 2 * (qy * qz + qw * qx)
    C[2, 2] = qw * qw - qx * qx - qy * qy + qz * qz


@jit
def accumulate(acc, C, work, dt, with_scale):
    """Add one IMU sample to the accumulator ``acc`` (N_ACC,).

    Parameters
    ----------
    acc : (N_ACC,)
        Accumulator, layout ACC_*.
    C : (3, 3)
        ``C_b^n`` at the start of the sample interval.
    work : (9,)
        The mechanization's NED velocity increment (0:3) and corrected body increments
        dtheta (3:6, rad) and dv (6:9, m/s) of the sample (``strapdown._mech_step``).
    dt : float
        Sample interval, s.
    with_scale : bool
        Accumulate the scale-factor couplings too (21 states).
    """
    acc[ACC_DT] += dt
    for i in range(3):
        acc[ACC_FORCE + i] += work[i]
    for i in range(3):
        for j in range(3):
            acc[ACC_DCM + 3 * i + j] += C[i, j] * dt
    if with_scale:
        for i in range(3):
            for j in range(3):
                acc[ACC_DCM_DTHETA + 3 * i + j] += C[i, j] * work[3 + j]
                acc[ACC_DCM_DV + 3 * i + j] += C[i, j] * work[6 + j]


@jit
def _add_scaled(M, r0, c0, B, s):
    """``M[r0:r0+3, c0:c0+3] += B s``."""
    for i in range(3):
        for j in range(3):
            M[r0 + i, c0 + j] += B[i, j] * s


@jit
def _add_product(M, r0, c0, A, B, s):
    """``M[r0:r0+3, c0:c0+3] += (A @ B) s``."""
    for i in range(3):
        for j in range(3):
            p = 0.0
            for m in range(3):
                p += A[i, m] * B[m, j]
            M[r0 + i, c0 + j] += p * s


@jit
def _add_skew(M, r0, c0, a0, a1, a2, s):
    """``M[r0:r0+3, c0:c0+3] += [a x] s``."""
    M[r0, c0 + 1] += -a2 * s
    M[r0, c0 + 2] += a1 * s
    M[r0 + 1, c0] += a2 * s
    M[r0 + 1, c0 + 2] += -a0 * s
    M[r0 + 2, c0] += -a1 * s
    M[r0 + 2, c0 + 1] += a0 * s


@jit
def _add_accumulated(M, r0, c0, acc, a0, s):
    """``M[r0:r0+3, c0:c0+3] += acc[a0:a0+9].reshape(3, 3) s`` (an accumulated DCM term)."""
    for i in range(3):
        for j in range(3):
            M[r0 + i, c0 + j] += acc[a0 + 3 * i + j] * s


@jit
def error_dynamics(nav, acc, k, gyro_tau_s, accel_tau_s, M):
    """``M = integral of F dt`` over the interval accumulated in ``acc``.

    Parameters
    ----------
    nav : (10,)
        Packed navigation state at the end of the interval (``strapdown.NAV_FIELDS``); the
        slow terms of F (position, velocity) are taken there.
    acc : (N_ACC,)
        Accumulator of :func:`accumulate` (fast terms: specific force, ``C_b^n``).
    k : int
        Number of states, 15 or 21.
    gyro_tau_s, accel_tau_s : (3,)
        Gauss-Markov correlation times of the biases, s (``inf``: random constants).
    M : (k, k)
        Receives the integral.
    """
    dt = acc[ACC_DT]
    lat, h = nav[0], nav[2]
    vn, ve, vd = nav[3], nav[4], nav[5]
    sl, cl = math.sin(lat), math.cos(lat)
    tl = sl / cl
    rm, rn = radii_jit(lat)
    Rm, Rn = rm + h, rn + h
    g = gravity_jit(lat, h)
    M[:k, :k] = 0.0

    # derivatives of the Earth rate w_ie^n and the transport rate w_en^n with respect to
    # the position error (dN, dE, dD) and of w_en^n with respect to the velocity error;
    # w_ie = W (cos lat, 0, -sin lat), w_en = (ve / Rn, -vn / Rm, -ve tan(lat) / Rn)
    d_ie_dr = np.zeros((3, 3))
    d_ie_dr[0, 0] = -OMEGA_E * sl / Rm
    d_ie_dr[2, 0] = -OMEGA_E * cl / Rm
    d_en_dr = np.zeros((3, 3))
    d_en_dr[0, 2] = ve / (Rn * Rn)
    d_en_dr[1, 2] = -vn / (Rm * Rm)
    d_en_dr[2, 0] = -ve / (cl * cl * Rn * Rm)
    d_en_dr[2, 2] = -ve * tl / (Rn * Rn)
    d_en_dv = np.zeros((3, 3))
    d_en_dv[0, 1] = 1.0 / Rn
    d_en_dv[1, 0] = -1.0 / Rm
    d_en_dv[2, 1] = -tl / Rn
    d_cor_dr = np.empty((3, 3))  # d(2 w_ie + w_en) / dr
    d_in_dr = np.empty((3, 3))   # d(w_ie + w_en) / dr
    for i in range(3):
        for j in range(3):
            d_cor_dr[i, j] = 2.0 * d_ie_dr[i, j] + d_en_dr[i, j]
            d_in_dr[i, j] = d_ie_dr[i, j] + d_en_dr[i, j]
    v_x = np.zeros((3, 3))       # [v x]
    v_x[0, 1], v_x[0, 2] = -vd, ve
    v_x[1, 0], v_x[1, 2] = vd, -vn
    v_x[2, 0], v_x[2, 1] = -ve, vn
    # w_in = w_ie + w_en (attitude), 2 w_ie + w_en (Coriolis and transport in the velocity)
    win0 = OMEGA_E * cl + ve / Rn
    win1 = -vn / Rm
    win2 = -OMEGA_E * sl - ve * tl / Rn
    wc0 = 2.0 * OMEGA_E * cl + ve / Rn
    wc1 = win1
    wc2 = -2.0 * OMEGA_E * sl - ve * tl / Rn

    # position: dr' = F_rr dr + dv, F_rr from differentiating dN = (R_M + h) dlat,
    # dE = (R_N + h) cos(lat) dlon along the motion (the change of R_M, R_N with latitude
    # neglected, as that of gravity below: terms of 1e-8 /s and 1e-8 /s^2)
    M[POS + 0, POS + 0] = -vd / Rm * dt
    M[POS + 0, POS + 2] = vn / Rm * dt
    M[POS + 1, POS + 0] = ve * tl / Rm * dt
    M[POS + 1, POS + 1] = (-vd / Rn - vn * tl / Rm) * dt
    M[POS + 1, POS + 2] = ve / Rn * dt
    for i in range(3):
        M[POS + i, VEL + i] = dt
    # velocity: dv' = [f^n x] psi - (2 w_ie + w_en) x dv + [v x] d(2 w_ie + w_en)
    #               + dg + C_b^n dba      (perturbing v' = C f + g - (2 w_ie + w_en) x v)
    _add_product(M, VEL, POS, v_x, d_cor_dr, dt)
    _add_product(M, VEL, VEL, v_x, d_en_dv, dt)
    # vertical gravity gradient: g grows by 2 g / R per metre down (free-air gradient,
    # R the Gaussian mean radius sqrt(R_M R_N) + h; dD = -dh)
    M[VEL + 2, POS + 2] += 2.0 * g / (math.sqrt(rm * rn) + h) * dt
    _add_skew(M, VEL, VEL, wc0, wc1, wc2, -dt)
    _add_skew(M, VEL, ATT, acc[ACC_FORCE], acc[ACC_FORCE + 1], acc[ACC_FORCE + 2], 1.0)
    # attitude: psi' = -w_in x psi + d(w_ie + w_en)/dr dr + d(w_en)/dv dv - C_b^n dbg
    #               (the navigation frame's rate error enters the attitude directly)
    _add_scaled(M, ATT, POS, d_in_dr, dt)
    _add_scaled(M, ATT, VEL, d_en_dv, dt)
    _add_skew(M, ATT, ATT, win0, win1, win2, -dt)
    # sensor errors through C_b^n: measured = (1 + s) true + b, errors true - estimate
    _add_accumulated(M, ATT, GYRO_BIAS, acc, ACC_DCM, -1.0)
    _add_accumulated(M, VEL, ACCEL_BIAS, acc, ACC_DCM, 1.0)
    if k > N_STATES_BIAS:
        _add_accumulated(M, ATT, GYRO_SCALE, acc, ACC_DCM_DTHETA, -1.0)
        _add_accumulated(M, VEL, ACCEL_SCALE, acc, ACC_DCM_DV, 1.0)
    # first-order Gauss-Markov biases: b' = -b / tau
    for j in range(3):
        M[GYRO_BIAS + j, GYRO_BIAS + j] = -dt / gyro_tau_s[j]
        M[ACCEL_BIAS + j, ACCEL_BIAS + j] = -dt / accel_tau_s[j]


@jit
def extra_dynamics(acc, xtab, k0, M):
    """Add the extra states' part of ``M = integral of F dt`` (after :func:`error_dynamics`).

    Parameters
    ----------
    acc : (N_ACC,)
        Accumulator of :func:`accumulate`.
    xtab : (n, N_XT)
        Extra-state table (columns XT_*), state ``k0 + r`` for row ``r``.
    k0 : int
        First extra state (15 or 21).
    M : (k0 + n, k0 + n)
        The integral (its first k0 rows and columns from :func:`error_dynamics` with k0).
    """
    dt = acc[ACC_DT]
    k = k0 + xtab.shape[0]
    for i in range(k):
        for c in range(k0, k):
            M[i, c] = 0.0
            M[c, i] = 0.0
    for r in range(xtab.shape[0]):
        kind = int(xtab[r, XT_KIND])
        j = int(xtab[r, XT_AXIS])
        c = k0 + r
        # a bias component enters like its sensor's bias: column j of C_b^n
        if kind == KIND_GYRO:
            for i in range(3):
                M[ATT + i, c] -= acc[ACC_DCM + 3 * i + j]
        elif kind == KIND_ACCEL:
            for i in range(3):
                M[VEL + i, c] += acc[ACC_DCM + 3 * i + j]
        M[c, c] = -dt / xtab[r, XT_TAU]


@jit
def decay_extra(xtab, dt, xnom, corr):
    """Relax the nominal values ``xnom`` (n,) of the extra states over ``dt`` s as their
    Gauss-Markov means do, ``exp(-dt / tau)``, and the bias corrections ``corr`` (12,) with
    them (a bias component's nominal value is part of its sensor's correction)."""
    for r in range(xtab.shape[0]):
        d = xnom[r] * math.expm1(-dt / xtab[r, XT_TAU])
        xnom[r] += d
        kind = int(xtab[r, XT_KIND])
        if kind == KIND_GYRO or kind == KIND_ACCEL:
            corr[3 * kind + int(xtab[r, XT_AXIS])] += d


def feed_back_extra(xtab, xnom, corr, x, k0):
    """Closed-loop reset of the extra states: their estimate ``x[k0:]`` is added to their
    nominal values ``xnom`` and, for a bias component, to its sensor's correction ``corr``."""
    n = xtab.shape[0]
    if not n:
        return
    dx = x[k0:k0 + n]
    xnom += dx
    kind = xtab[:, XT_KIND].astype(int)
    imu = kind != KIND_GNSS
    np.add.at(corr, 3 * kind[imu] + xtab[imu, XT_AXIS].astype(int), dx[imu])


def _quat_product(p, q):
    """Hamilton product of two quaternions [w, x, y, z]: attitude.quat_multiply serves
    (..., 4) arrays and takes ten times as long for one pair; this runs at every fix."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw])


def feed_back(nav, corr, x, k):
    """Closed-loop reset: remove the error estimate ``x`` from the nominal state in place.

    Parameters
    ----------
    nav : (10,)
        Packed navigation state (``strapdown.NAV_FIELDS``).
    corr : (12,)
        Sensor corrections: gyro bias (0:3, rad/s), accel bias (3:6, m/s^2), gyro and
        accel scale factors (6:12).
    x : (k,)
        Error estimate in the layout of this module.
    k : int
        Number of states, 15 or 21.
    """
    lat, h = nav[0], nav[2]
    rm, rn = radii(lat)
    nav[0] = lat - x[POS + 0] / (rm + h)
    nav[1] = nav[1] - x[POS + 1] / ((rn + h) * math.cos(lat))
    nav[2] = h + x[POS + 2]
    nav[3:6] -= x[VEL:VEL + 3]
    psi = x[ATT:ATT + 3]
    a = float(np.linalg.norm(psi))
    if a > 0.0:  # q <- exp(psi) * q: the attitude error is resolved in NED
        e = np.concatenate([[math.cos(0.5 * a)], math.sin(0.5 * a) / a * psi])
        q = _quat_product(e, nav[6:10])
        q /= math.sqrt(q @ q)
        nav[6:10] = q if q[0] >= 0 else -q
    corr[0:6] += x[GYRO_BIAS:ACCEL_BIAS + 3]
    if k == N_STATES_SCALE:
        corr[6:12] += x[GYRO_SCALE:ACCEL_SCALE + 3]

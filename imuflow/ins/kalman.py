"""Generic Kalman filter steps for the error-state filter, as numba kernels.

Provides
--------
- :func:`transition_matrix`: the discrete transition ``Phi = I + M + M^2 / 2`` from the
  integral ``M`` of the dynamics matrix ``F`` over a step: the power series of
  ``expm(F dt)`` to second order (Groves 2013, section 3.2.3).
- :func:`propagate`: ``P <- Phi P Phi^T + (Phi Q Phi^T + Q) / 2``: the system noise
  ``Q = G Qc G^T dt`` taken at both ends of the step (trapezoid rule for the integral of
  ``Phi(s) Q Phi(s)^T``; Groves 2013, section 3.2.3).
- :func:`correct`: one measurement update with a chi-square gate on the normalised
  innovation and the Joseph-form covariance update ``(I - K H) P (I - K H)^T + K R K^T``
  (Bucy and Joseph 1968; Groves 2013, section 3.2), which stays symmetric positive definite
  where the short form ``(I - K H) P`` loses it to rounding.
- :func:`gate_threshold`: the chi-square quantile used as the gate.
- :func:`sandwich`, :func:`matmul_sparse`: the small dense products behind them.

The kernels work in place on preallocated (n, n) arrays and skip the zero entries of their
left factor: the error-state transition matrix is mostly zeros, and avoiding BLAS keeps
them quick to compile and to call at every covariance step. Measurements have at most six
components, solved by Cholesky factorisation without LAPACK.
"""

from __future__ import annotations

import math

import numpy as np

from .earth import jit

__all__ = ["matmul_sparse", "sandwich", "transition_matrix", "propagate", "correct",
           "gate_threshold"]


@jit
def matmul_sparse(A, B, C, n):
    """``C = A @ B`` for the leading n x n blocks, skipping the zeros of A."""
    for i in range(n):
        for j in range(n):
            C[i, j] = 0.0
        for m in range(n):
            a = A[i, m]
            if a != 0.0:
                for j in range(n):
                    C[i, j] += a * B[m, j]


@jit
def sandwich(A, X, T1, T2, out, n):
    """``out = A X A^T`` for a symmetric X, as ``A (A X)^T``: two sparse-A products.

    T1 and T2 are (n, n) work arrays.
    """
    matmul_sparse(A, X, T1, n)
    for i in range(n):
        for j in range(n):
            T2[i, j] = T1[j, i]
    matmul_sparse(A, T2, out, n)


@jit
def transition_matrix(M, Phi, T, n):
    """``Phi = I + M + M^2 / 2`` with ``M = integral of F dt`` over the step.

    T is an (n, n) work array (receives ``M^2``).
    """
    matmul_sparse(M, M, T, n)
    for i in range(n):
        for j in range(n):
            Phi[i, j] = M[i, j] + 0.5 * T[i, j]
        Phi[i, i] += 1.0


@jit
def propagate(P, Phi, Q, W, T1, T2, n):
    """``P <- Phi P Phi^T + (Phi Q Phi^T + Q) / 2`` in place, made exactly symmetric.

    Parameters
    ----------
    P : (n, n)
        Covariance at the start of the step; receives the covariance at its end.
    Phi : (n, n)
        Transition matrix over the step.
    Q : (n, n)
        System noise accumulated over the step (``G Qc G^T dt``).
    W, T1, T2 : (n, n)
        Work arrays.
    """
    sandwich(Phi, P, T1, T2, W, n)
    sandwich(Phi, Q, T1, T2, P, n)
    for i in range(n):
        for j in range(n):
            P[i, j] = W[i, j] + 0.5 * (P[i, j] + Q[i, j])
    for i in range(n):
        for j in range(i + 1, n):
            s = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = s
            P[j, i] = s


@jit
def correct(P, H, y, r, gate, x, sdiag):
    """Gate and apply one measurement ``y = H x + v``, ``v ~ N(0, diag(r))``.

    Parameters
    ----------
    P : (k, k)
        Error-state covariance; receives the Joseph-form update when the fix passes.
    H : (m, k)
        Measurement matrix.
    y : (m,)
        Innovation, predicted minus measured.
    r : (m,)
        Measurement noise variances (R is diagonal).
    gate : float
        Threshold on the normalised innovation squared (``inf``: no gate).
    x : (k,)
        Receives the error estimate ``K y`` when the fix passes.
    sdiag : (m,)
        Receives the innovation 1-sigma ``sqrt(diag(H P H^T + R))``.

    Returns
    -------
    float
        The normalised innovation squared ``y^T S^-1 y``; when it exceeds ``gate`` nothing
        changes. ``inf`` when ``S`` is not positive definite.
    """
    k = P.shape[0]
    m = y.shape[0]
    PHt = np.zeros((k, m))
    for i in range(k):
        for j in range(m):
            s = 0.0
            for l in range(k):
                h = H[j, l]
                if h != 0.0:
                    s += P[i, l] * h
            PHt[i, j] = s
    S = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for l in range(k):
                h = H[i, l]
                if h != 0.0:
                    s += h * PHt[l, j]
            S[i, j] = s
        S[i, i] += r[i]
        sdiag[i] = math.sqrt(S[i, i])
    # Cholesky S = L L^T
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = S[i, j]
            for l in range(j):
                s -= L[i, l] * L[j, l]
            if i == j:
                if s <= 0.0:
                    return np.inf
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    # z = L^-1 y, d2 = |z|^2
    z = np.zeros(m)
    d2 = 0.0
    for i in range(m):
        s = y[i]
        for l in range(i):
            s -= L[i, l] * z[l]
        z[i] = s / L[i, i]
        d2 += z[i] * z[i]
    if d2 > gate:
        return d2
    # K = PHt S^-1: solve S K^T = PHt^T column by column
    K = np.zeros((k, m))
    w = np.zeros(m)
    for i in range(k):
        for a in range(m):
            s = PHt[i, a]
            for l in range(a):
                s -= L[a, l] * w[l]
            w[a] = s / L[a, a]
        for a in range(m - 1, -1, -1):
            s = w[a]
            for l in range(a + 1, m):
                s -= L[l, a] * K[i, l]
            K[i, a] = s / L[a, a]
    for i in range(k):
        s = 0.0
        for j in range(m):
            s += K[i, j] * y[j]
        x[i] = s
    # Joseph form: (I - K H) P (I - K H)^T + K R K^T
    A = np.zeros((k, k))
    for i in range(k):
        for j in range(k):
            s = 0.0
            for l in range(m):
                s -= K[i, l] * H[l, j]
            A[i, j] = s
        A[i, i] += 1.0
    T = np.zeros((k, k))
    T2 = np.zeros((k, k))
    Pn = np.zeros((k, k))
    sandwich(A, P, T, T2, Pn, k)
    for i in range(k):
        for j in range(i, k):
            s = 0.0
            for l in range(m):
                s += K[i, l] * r[l] * K[j, l]
            v = 0.5 * (Pn[i, j] + Pn[j, i]) + s
            P[i, j] = v
            P[j, i] = v
    return d2


def gate_threshold(probability: float, dof: int) -> float:
    """Chi-square gate: the ``probability`` quantile with ``dof`` degrees of freedom.

    ``probability`` 0 or 1 (or outside (0, 1)) disables the gate (``inf``).
    """
    if not 0 < probability < 1:
        return np.inf
    from scipy.stats import chi2

    return chi2.ppf(probability, dof)

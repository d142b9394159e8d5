"""Covariance of overlapping Allan variance estimates for a mixture of noise terms.

For Gaussian data the overlapping Allan variance at averaging factor m,

    s^2(m) = sum_{k=0}^{M-1} d_k^2 / (2 M tau^2),   d_k = x_{k+2m} - 2 x_{k+m} + x_k,

(x the integrated signal, M = n + 1 - 2m terms, tau = m / fs; SP 1065 eq. 11) is a quadratic
form, and Cov(d_k^2, d_l^2) = 2 Cov(d_k, d_l)^2 (Isserlis). Hence, exactly for a finite
record,

    Cov(s^2_i, s^2_j) = sum_L n_ij(L) C_ij(L)^2 / (2 M_i M_j tau_i^2 tau_j^2),

with C_ij(L) = Cov(d^(i)_k, d^(j)_{k+L}) = sum_{a,b} w_a w_b R(L + b m_j - a m_i),
w = (1, -2, 1), and n_ij(L) the number of pairs (k, k + L) inside both sums. R is the
generalised autocovariance of x (Greenhall & Riley 2003, the function sw of
:mod:`imuflow.allan.confidence`): it only has to be right up to terms that the second
difference annihilates, and for a mixture of independent terms it is the sum of theirs. Per
unit coefficient C_n of sigma^2 = sum C_n tau^n (:mod:`imuflow.allan.model`), lag L samples,
dt = 1 / fs:

    Q (white angle, x_k = theta_k):             R = (C / 3) [L = 0]
    N (white rate: x a random walk):            R = -C dt |L| / 2
    B (flicker rate, 1/f):                      R = C / (4 ln 2) dt^2 L^2 ln|L|
    K (random walk of the rate, discrete):      R = C dt^3 (|L|^3 - |L|) / 4

(each gives its IEEE 952 Allan variance; K's -|L| is the discrete-time correction
K^2 / (6 fs^2 tau) of :mod:`imuflow.allan.synth`). The ramp R t is deterministic: it adds
the same delta_i = R tau_i^2 to every d^(i)_k, so its square adds no scatter but its cross
term 2 delta_i sum_k d_k does:

    + R^2 sum_L n_ij(L) C_ij(L) / (M_i M_j),   R^2 = 2 C_R.

Since C_ij is linear in the coefficients, the covariance is a quadratic form in them,
Sigma = sum_{n, n'} C_n C_n' S^(n n') (S^(R n) = S^(n R) the ramp's cross term, S^(R R) = 0):
the basis matrices S are computed once per grid of averaging factors and record length
(cached), every refit then costs a (5, 5) contraction.

The sum over L is exact (term by term) where the pieces between the breakpoints
{a m_i - b m_j} are short; longer pieces, on which C_ij is a polynomial (N, K) or smooth (B),
are integrated by Gauss-Legendre (the midpoint form of the sum); Q contributes only at the
breakpoints and is summed there exactly. Beyond the outermost breakpoints only flicker is
correlated (C ~ L^-2); its tails are summed on pieces growing geometrically to the end of the
record. The asymptotic spectral form used before (many terms, no cross-term structure,
:func:`imuflow.allan.identify.avar_correlation`) is its large-M limit with the kernels
approximated; near crossovers of Q and N it overstated the scatter by 25-65 % in variance.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["avar_covariance", "avar_covariance_basis", "gacv_terms"]

_W = np.array([1.0, -2.0, 1.0])
_DIRECT = 512          # pieces up to this many lags are summed term by term
_GL = np.polynomial.legendre.leggauss(24)
_TERMS_RANDOM = (0, 1, 2, 3)   # Q, N, B, K (R is deterministic)


def gacv_terms(L, dt):
    """Generalised autocovariance of the integrated signal per unit coefficient C_n.

    Parameters
    ----------
    L : ndarray
        Lags in samples (any real; Q is nonzero only at 0).
    dt : float
        Sample interval, s.

    Returns
    -------
    ndarray (5, *L.shape)
        For Q, N, B, K, R (R zero).
    """
    L = np.asarray(L, dtype=np.float64)
    a = np.abs(L)
    out = np.zeros((5,) + L.shape)
    out[0] = np.where(a == 0, 1.0 / 3.0, 0.0)
    out[1] = -0.5 * dt * a
    with np.errstate(divide="ignore", invalid="ignore"):
        out[2] = np.where(a > 0, L * L * np.log(np.where(a > 0, a, 1.0)), 0.0) * \
            (dt * dt / (4.0 * math.log(2.0)))
    out[3] = 0.25 * dt ** 3 * (a ** 3 - a)
    return out


def _cross(L, mi, mj, dt):
    """C_ij(L) per unit coefficient for N, B, K: (3, len(L))."""
    out = np.zeros((3, L.size))
    for a in range(3):
        for b in range(3):
            g = gacv_terms(L + b * mj - a * mi, dt)
            out += (_W[a] * _W[b]) * g[1:4]
    return out


def _pairs(L, Mi, Mj):
    """n_ij(L): pairs (k, k + L) with 0 <= k < Mi and 0 <= k + L < Mj."""
    return np.maximum(0.0, np.minimum(Mi, Mj - L) - np.maximum(0.0, -L))


def _nodes(a, b):
    """Points and weights summing a smooth g over the integers a..b-1."""
    if b - a <= _DIRECT:
        return np.arange(a, b, dtype=np.float64), np.ones(b - a)
    x, w = _GL
    h = 0.5 * (b - a)
    return (a - 0.5) + h * (x + 1.0), h * w


def _tail_edges(start, stop):
    """Edges from ``start`` to ``stop`` with pieces doubling from _DIRECT."""
    edges = [start]
    step = _DIRECT
    while edges[-1] < stop:
        edges.append(min(stop, edges[-1] + step))
        step *= 2
    return edges


def _pair_basis(mi, mj, Mi, Mj, dt):
    """sum_L n_ij(L) C^n(L) C^n'(L) for n, n' in Q, N, B, K: (4, 4), and
    sum_L n_ij(L) C^n(L): (4,)."""
    knots = sorted({a * mi - b * mj for a in range(3) for b in range(3)})
    lo, hi = -int(Mi) + 1, int(Mj)  # lags with pairs: lo .. hi - 1
    inner = [k for k in knots if lo <= k < hi]
    # the tail below the breakpoints (flicker only), the pieces between them, the last
    # breakpoint itself and the tail above
    below = _tail_edges(0, inner[0] - lo)            # distances below the lowest one
    pieces = [(inner[0] - below[r + 1], inner[0] - below[r]) for r in range(len(below) - 1)]
    pieces += [(inner[r], inner[r + 1]) for r in range(len(inner) - 1)]
    pieces.append((inner[-1], inner[-1] + 1))
    above = _tail_edges(inner[-1] + 1, hi)
    pieces += [(above[r], above[r + 1]) for r in range(len(above) - 1)]
    pts, wts = [], []
    for a, b in pieces:
        if b > a:
            p, w = _nodes(a, b)
            pts.append(p)
            wts.append(w)
    L = np.concatenate(pts)
    w = np.concatenate(wts) * _pairs(L, Mi, Mj)
    g = _cross(L, mi, mj, dt)                         # (3, nL): N, B, K
    S = np.zeros((4, 4))
    S[1:, 1:] = (g * w[None, :]) @ g.T
    # Q: only at the breakpoints, where theta_k meets itself
    kq = np.array(inner, dtype=np.float64)
    gq = np.zeros(kq.size)
    for a in range(3):
        for b in range(3):
            gq += _W[a] * _W[b] * (kq + b * mj - a * mi == 0) / 3.0
    gk = _cross(kq, mi, mj, dt)
    nk = _pairs(kq, Mi, Mj)
    S[0, 0] = np.sum(nk * gq * gq)
    S[0, 1:] = S[1:, 0] = (gk * (nk * gq)[None, :]).sum(axis=1)
    T = np.concatenate([[np.sum(nk * gq)], g @ w])
    return S, T


@lru_cache(maxsize=16)
def _basis_cached(m, n_terms, fs_hz):
    m = np.asarray(m, dtype=np.int64)
    M = np.asarray(n_terms, dtype=np.int64)
    dt = 1.0 / fs_hz
    k = m.size
    S = np.zeros((5, 5, k, k))
    for i in range(k):
        for j in range(i, k):
            if M[i] < 1 or M[j] < 1:
                continue
            s, t = _pair_basis(int(m[i]), int(m[j]), float(M[i]), float(M[j]), dt)
            ti, tj = m[i] * dt, m[j] * dt
            s = s / (2.0 * M[i] * M[j] * ti * ti * tj * tj)
            t = t / (float(M[i]) * float(M[j]))
            S[:4, :4, i, j] = s
            S[:4, :4, j, i] = s.T
            S[4, :4, i, j] = S[:4, 4, i, j] = t
            S[4, :4, j, i] = S[:4, 4, j, i] = t
    S.setflags(write=False)
    return S


def avar_covariance_basis(m, n_terms, fs_hz):
    """The basis S^(n n') (5, 5, k, k) of :func:`avar_covariance` (cached; read-only).

    Parameters
    ----------
    m : array_like (k,) int
        Averaging factors.
    n_terms : array_like (k,) int
        Terms M of each overlapping estimate (stride 1): n + 1 - 2 m for n rate samples.
    fs_hz : float
    """
    return _basis_cached(tuple(int(v) for v in np.asarray(m).ravel()),
                         tuple(int(v) for v in np.asarray(n_terms).ravel()), float(fs_hz))


def avar_covariance(m, n_terms, fs_hz, coeffs):
    """Covariance (k, k) of the overlapping Allan variance estimates at factors ``m``.

    Parameters
    ----------
    m, n_terms, fs_hz
        As :func:`avar_covariance_basis`.
    coeffs : array_like (5,)
        C_n of the model sigma^2 = sum C_n tau^n (Q, N, B, K, R).

    Returns
    -------
    ndarray (k, k)
        (signal unit)^4.
    """
    S = avar_covariance_basis(m, n_terms, fs_hz)
    c = np.asarray(coeffs, dtype=np.float64)
    return np.einsum("a,b,abij->ij", c, c, S)

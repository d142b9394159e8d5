"""The exact law of a term's estimate, beside which the Monte Carlo pulls are judged.

For Gaussian data the overlapping Allan variance at averaging factor m is a quadratic form of
the second differences d_k = x_{k+2m} - 2 x_{k+m} + x_k of the integrated signal,

    s^2(m) = sum_{k=0}^{M-1} d_k^2 / (2 M tau^2),

so the weighted least-squares estimate of a coefficient, c_j = b' s^2 (b the row of the
fit's (A'WA)^-1 A'W at the true model, as ``bench_allan_pulls.py`` fits it), is a quadratic
form too, plus a linear term from the ramp (d_k has the mean R tau^2). Its law is that of
sum_r lambda_r (z_r^2 - 1) + l_r z_r with z standard normal, lambda the eigenvalues of
L' W L (W the weights of each d_k^2, L L' the covariance of the d_k) and l the ramp's
projection: cumulants kappa_2 = 2 sum lambda^2 + sum l^2, kappa_3 = 8 sum lambda^3 +
6 sum lambda l^2, kappa_4 = 48 sum lambda^4 + 48 sum lambda^2 l^2 (Mathai & Provost,
"Quadratic forms in random variables", 1992, ch. 3).

The d_k of the longest cluster times (``--octaves`` octaves below the longest fitted, where
a term such as R has its few degrees of freedom) are taken at ``--per`` points per cluster
(their covariance from the generalised autocovariance of each term,
:func:`imuflow.allan.covariance.gacv_terms`); the eigenvalues are scaled so that the
variance of that part equals the exact finite-record one
(:func:`imuflow.allan.covariance.avar_covariance`; the points' sum reproduces it to 0.5 %),
and the shorter cluster times, with many degrees of freedom each, add a Gaussian part with
the rest of the exact variance. Prints, per term, the law's skewness, excess kurtosis, the
probability of |pull| < 1 and its 15.9 / 84.1 % quantiles (from 200,000 draws).

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_allan_law.py --terms R,K
    (7 h five-term set; about 30 s, most of it the covariance basis of the record's grid)
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from bench_allan_coverage import FS, five_terms
from imuflow.allan import deviation as D
from imuflow.allan import identify
from imuflow.allan.covariance import avar_covariance, gacv_terms
from imuflow.allan.guards import check_taus
from imuflow.allan.model import FACTORS, POWERS, TERMS
from imuflow.allan.synth import PAPER_GYRO

_W = np.array([1.0, -2.0, 1.0])


def second_difference_cov(k, m, coeffs, fs_hz):
    """Covariance (P, P) of d at start indices ``k`` (P,) with averaging factors ``m`` (P,)
    for the model ``coeffs`` (C_n of Q, N, B, K; the ramp adds only a mean)."""
    lag = k[None, :] - k[:, None]
    mi, mj = m[:, None], m[None, :]
    C = np.zeros(lag.shape)
    for a in range(3):
        for b in range(3):
            g = gacv_terms(lag + b * mj - a * mi, 1.0 / fs_hz)
            C += _W[a] * _W[b] * np.tensordot(coeffs[:4], g[:4], axes=1)
    return C


def estimator_law(m, n, fs_hz, coeffs, b, *, octaves=4, per=4):
    """(lambda, l, sigma_gauss) of the law of b' s^2 - E[b' s^2] (see the module docstring).

    Parameters
    ----------
    m : ndarray (k,) int
        Averaging factors of the fitted cluster times.
    n : int
        Rate samples in the record.
    fs_hz : float
    coeffs : ndarray (5,)
        The true model, C_n of Q, N, B, K, R.
    b : ndarray (k,)
        Weights of the Allan variances in the estimate.
    octaves : int
        Cluster times within this many octaves of the longest are taken point by point.
    per : int
        Points per cluster of those.
    """
    M = n + 1 - 2 * m
    tau = m / fs_hz
    S = avar_covariance(m, M, fs_hz, coeffs)
    var_total = float(b @ S @ b)
    big = m >= m.max() / 2 ** octaves
    var_big = float(b[big] @ S[np.ix_(big, big)] @ b[big])
    ks, ms, w, mean = [], [], [], []
    for i in np.flatnonzero(big):
        step = max(1, int(m[i]) // per)
        k = np.arange(0, M[i], step)
        ks.append(k)
        ms.append(np.full(k.size, m[i]))
        w.append(np.full(k.size, b[i] / (2.0 * k.size * tau[i] ** 2)))
        mean.append(np.full(k.size, math.sqrt(2.0 * coeffs[4]) * tau[i] ** 2))
    k, mm, w, mean = (np.concatenate(v) for v in (ks, ms, w, mean))
    ev, U = np.linalg.eigh(second_difference_cov(k, mm, coeffs, fs_hz))
    L = U * np.sqrt(np.clip(ev, 0.0, None))
    lam, V = np.linalg.eigh(L.T @ (w[:, None] * L))
    lin = V.T @ (2.0 * (L.T @ (w * mean)))
    scale = math.sqrt(var_big / (2.0 * np.sum(lam ** 2) + np.sum(lin ** 2)))
    keep = (np.abs(lam) > 1e-9 * np.abs(lam).max()) | (np.abs(lin) > 1e-9 * np.abs(lin).max())
    return lam[keep] * scale, lin[keep] * scale, math.sqrt(max(var_total - var_big, 0.0))


def law_summary(lam, lin, sigma_g, draws=200_000, seed=0):
    """Skewness, excess kurtosis, P(|pull| < 1), 15.9 % and 84.1 % quantiles of the pull."""
    k2 = 2.0 * np.sum(lam ** 2) + np.sum(lin ** 2) + sigma_g ** 2
    k3 = 8.0 * np.sum(lam ** 3) + 6.0 * np.sum(lam * lin ** 2)
    k4 = 48.0 * np.sum(lam ** 4) + 48.0 * np.sum(lam ** 2 * lin ** 2)
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(draws // 10_000):
        z = rng.standard_normal((10_000, lam.size))
        parts.append((z * z - 1.0) @ lam + z @ lin + sigma_g * rng.standard_normal(10_000))
    q = np.concatenate(parts) / math.sqrt(k2)
    lo, hi = np.quantile(q, [0.15866, 0.84134])
    return k3 / k2 ** 1.5, k4 / k2 ** 2, float(np.mean(np.abs(q) < 1.0)), float(lo), float(hi)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--set", default="five", choices=("five", "paper"))
    p.add_argument("--duration", type=float, default=25200.0, help="record length, s")
    p.add_argument("--terms", default="R", help="comma-separated, of Q,N,B,K,R")
    p.add_argument("--octaves", type=int, default=4)
    p.add_argument("--per", type=int, default=4)
    args = p.parse_args(argv)
    truth = five_terms(args.duration) if args.set == "five" else PAPER_GYRO
    n = int(round(args.duration * FS))
    m_all = D.tau_grid(n, FS)
    _, mask = check_taus(n, FS, m_all)
    m = m_all[mask]
    c = np.array([FACTORS[j] * truth.get(t, 0.0) ** 2 for j, t in enumerate(TERMS)])
    S = avar_covariance(m, n + 1 - 2 * m, FS, c)
    A = (m / FS)[:, None] ** POWERS[None, :]
    cols = np.flatnonzero(c > 0)
    _, B = identify._sandwich(A, np.sqrt(np.diag(S)), S, cols)
    print(f"{args.set} set, {args.duration:g} s at {FS:g} Hz, {m.size} octaves fitted; exact "
          f"law of the plain fit's estimate at the true model ({args.octaves} octaves point "
          f"by point, {args.per} a cluster)")
    print(f"{'term':4} {'skewness':>9} {'ex. kurtosis':>13} {'P(|pull|<1)':>12} "
          f"{'q15.9':>7} {'q84.1':>7}")
    for t in args.terms.split(","):
        j = TERMS.index(t)
        if j not in cols:
            print(f"{t:4} not in the set")
            continue
        row = B[int(np.flatnonzero(cols == j)[0])]
        law = estimator_law(m, n, FS, c, row, octaves=args.octaves, per=args.per)
        sk, ku, inside, lo, hi = law_summary(*law)
        print(f"{t:4} {sk:9.3f} {ku:13.3f} {inside:12.3f} {lo:7.3f} {hi:7.3f}", flush=True)


if __name__ == "__main__":
    main()

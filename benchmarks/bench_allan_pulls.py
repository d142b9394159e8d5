"""Why a term's bounds over- or under-cover: its reported bounds beside the plain fit.

For each seed of the coverage benchmark's term set (``bench_allan_coverage.py``, the same
records), the unconstrained weighted least-squares fit of all five coefficients with the
exact covariance of the Allan variance estimates at the *true* model (no selection, no
non-negativity, no bounds at the fitted model): its pull (estimate - truth) / sigma, in the
coefficient of the Allan variance. Beside it, whether the bounds ``finish_result`` reports
hold the truth. Prints the pulls' mean, sd, skewness and excess kurtosis, the coverage of
+-1 sigma and of the reported bounds on the same seeds, and the seeds where they differ.
``bench_allan_law.py`` gives the exact law these pulls should follow.

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_allan_pulls.py --term R --seeds 200

(7 h five-term set; about 1 s a seed on a quiet machine, RESULTS.md "Allan bounds coverage".)
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy import stats

from bench_allan_coverage import FS, five_terms
from imuflow.allan import deviation as D
from imuflow.allan import identify
from imuflow.allan.guards import check_taus
from imuflow.allan.model import FACTORS, POWERS, TERMS
from imuflow.allan.synth import noise


def pull_and_cover(y, truth, term):
    """(pull of ``term`` in the plain fit at the true covariance, reported bounds hold it)."""
    dev = D.oadev(y, FS)
    _, mask = check_taus(dev.n_samples, dev.fs_hz, dev.m)
    c_true = np.array([FACTORS[j] * truth[t] ** 2 for j, t in enumerate(TERMS)])
    idx = np.flatnonzero(mask)
    S = identify._exact_avar_cov(dev, mask)(c_true)[np.ix_(idx, idx)]
    A = dev.taus[idx][:, None] ** POWERS[None, :]
    a = (dev.dev[idx, 0] if dev.dev.ndim == 2 else dev.dev[idx]) ** 2
    V, B = identify._sandwich(A, np.sqrt(np.diag(S)), S, np.arange(5))
    j = TERMS.index(term)
    pull = float(((B @ a)[j] - c_true[j]) / math.sqrt(V[j, j]))
    reported = identify.finish_result(dev, ("gyro_x",)).axes[0].terms[term]
    return pull, bool(reported.contains(truth[term]))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--term", default="R", choices=TERMS)
    p.add_argument("--seeds", type=int, default=200)
    p.add_argument("--duration", type=float, default=25200.0, help="record length, s")
    p.add_argument("--seed-offset", type=int, default=0, help="added to the coverage "
                   "benchmark's seeds of the five-term set at this length")
    args = p.parse_args(argv)
    truth = five_terms(args.duration)
    base = 10_000 * 2 + int(args.duration) % 997 + args.seed_offset   # as bench_allan_coverage
    n = int(round(args.duration * FS))
    pulls, covered = [], []
    for s in range(args.seeds):
        pull, cov = pull_and_cover(noise(n, FS, truth, seed=base + s), truth, args.term)
        pulls.append(pull)
        covered.append(cov)
    pulls, covered = np.array(pulls), np.array(covered)
    plain = np.abs(pulls) < 1
    print(f"{args.term}, {args.duration:g} s, five-term set, seeds {base}..{base + args.seeds - 1}")
    print(f"  plain fit at the true covariance: pull mean {pulls.mean():.3f}, sd "
          f"{pulls.std():.3f}, skewness {stats.skew(pulls):.2f}, excess kurtosis "
          f"{stats.kurtosis(pulls):.2f}; +-1 sigma covers "
          f"{100 * plain.mean():.1f} %")
    print(f"  reported bounds cover {100 * covered.mean():.1f} %; covered only by the reported "
          f"{int((covered & ~plain).sum())}, only by +-1 sigma {int((plain & ~covered).sum())}")


if __name__ == "__main__":
    main()

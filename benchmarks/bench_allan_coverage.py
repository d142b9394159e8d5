"""Coverage of the Allan identification's bounds by Monte Carlo (issue 13 item 1). Prints
figures; not a test.

For each record length (20 min and 7 h at 100 Hz) and each term set, ``--seeds`` records of
one axis are simulated with :func:`imuflow.allan.synth.noise` (flicker by 1/f shaping of the
spectrum over twice the record, averaged over each sample as an integrating sensor outputs it,
white, random walk, white angle and ramp: each term's Allan variance is its IEEE 952
expression at every cluster time), analysed as ``imuflow allan`` does (octave OADEV,
:func:`imuflow.allan.identify.finish_result`, 68.3 % bounds), and each identified term is
checked against the value simulated: the share of seeds whose [lo, hi] holds it is the
coverage (68.3 % nominal; the issue asks 60-76 %, i.e. within about 2 binomial sigma of
50 seeds), the median ratio identified / true the bias.

Term sets:

  paper   the paper's gyro (Table 3: N, B, K), as in the issue's "20 min of the paper's gyro";
  five    all five terms, each dominating about two octaves of tau inside the fitted range
          (T / 9): crossovers Q/N, N/B, B/K, K/R at 0.05 s, 1 s, T/80 and T/20.

Usage:  .venv/bin/python benchmarks/bench_allan_coverage.py [--quick] [--seeds 50]
            [--sets paper,five] [--durations 1200,25200] [--seed-offset 0]
        (--quick: 10 seeds and the 20 min record only)
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from imuflow.allan import deviation as D
from imuflow.allan.identify import finish_result
from imuflow.allan.model import FACTORS, TERMS
from imuflow.allan.synth import PAPER_GYRO, noise

FS = 100.0
B_LEVEL = FACTORS[2]


def five_terms(duration_s, N=1e-3):
    """All five terms with crossovers at 0.05 s (Q/N), 1 s (N/B), T/80 (B/K), T/20 (K/R)."""
    t1, t2, t3, t4 = 0.05, 1.0, duration_s / 80.0, duration_s / 20.0
    Q = N * math.sqrt(t1 / 3.0)
    B = N / math.sqrt(B_LEVEL * t2)
    K = math.sqrt(3.0 * B_LEVEL / t3) * B
    R = K * math.sqrt(2.0 / (3.0 * t4))
    return {"Q": Q, "N": N, "B": B, "K": K, "R": R}


def run(duration_s, name, truth, seeds, base_seed, max_overlap=None, strided_exact=True):
    n = int(round(duration_s * FS))
    inside = {t: 0 for t in TERMS if truth.get(t)}
    ratios = {t: [] for t in inside}
    valid = {t: 0 for t in inside}
    t0 = time.perf_counter()
    for s in range(seeds):
        y = noise(n, FS, truth, seed=base_seed + s)
        res = finish_result(D.oadev(y, FS, max_overlap=max_overlap), ("gyro_x",),
                            strided_exact=strided_exact)
        ax = res.axes[0]
        for t in inside:
            term = ax.terms[t]
            inside[t] += term.contains(truth[t])
            valid[t] += bool(term.valid)
            ratios[t].append(term.value / truth[t])
    dt = time.perf_counter() - t0
    rows = []
    for t in inside:
        r = np.array(ratios[t])
        rows.append((t, 100.0 * inside[t] / seeds, float(np.median(r)),
                     float(np.std(r)), valid[t]))
    return rows, dt


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="10 seeds, 20 min only")
    p.add_argument("--seeds", type=int, default=50)
    p.add_argument("--sets", default="paper,five", help="term sets, comma-separated")
    p.add_argument("--durations", default="1200,25200", help="record lengths in s")
    p.add_argument("--seed-offset", type=int, default=0,
                   help="added to every seed (other records than the default run's)")
    p.add_argument("--max-overlap", type=int, default=None,
                   help="stride max(1, m / P) above m = P, as `imuflow allan FILE` and the live "
                   "monitor compute in bounded memory (1024 there); default: fully overlapping")
    p.add_argument("--greenhall", action="store_true",
                   help="with --max-overlap: the live monitor's bounds (Greenhall's EDF and "
                   "the asymptotic correlation), not the exact covariance `imuflow allan FILE` "
                   "gives a strided estimate")
    args = p.parse_args(argv)
    seeds = 10 if args.quick else args.seeds
    durations = [1200.0] if args.quick else [float(v) for v in args.durations.split(",")]
    sets = args.sets.split(",")
    overlap = ("fully overlapping" if args.max_overlap is None
               else f"stride m / {args.max_overlap} above m = {args.max_overlap}, "
               + ("Greenhall's EDF" if args.greenhall else "exact covariance"))
    print(f"{seeds} seeds per case, 68.3 % bounds, octave OADEV at {FS:g} Hz ({overlap})")
    print(f"{'record':>8} {'set':6} {'term':4} {'coverage %':>10} {'median est/true':>16} "
          f"{'sd est/true':>12} {'valid':>6}")
    total = time.perf_counter()
    for dur in durations:
        for k, name in enumerate(sets):
            truth = PAPER_GYRO if name == "paper" else five_terms(dur)
            rows, dt = run(dur, name, truth, seeds,
                           10_000 * (k + 1) + int(dur) % 997 + args.seed_offset,
                           args.max_overlap, not args.greenhall)
            label = f"{dur / 60:g} min" if dur < 3600 else f"{dur / 3600:g} h"
            for t, cov, med, sd, v in rows:
                print(f"{label:>8} {name:6} {t:4} {cov:10.0f} {med:16.4f} {sd:12.4f} "
                      f"{v:>6}")
            print(f"{'':>8} {name:6} ({dt:.1f} s, {dt / seeds:.2f} s per seed)", flush=True)
    print(f"total {time.perf_counter() - total:.1f} s")


if __name__ == "__main__":
    main()

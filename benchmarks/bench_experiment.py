"""Speed of the paper's experiment (issue 7): 20 seeds x every variant, within 10 minutes.

Prints the wall time of the flights (simulation, prefilter, wavelet, fusion, evaluation and the
free-inertial references, in worker processes over (seed, environment) tasks), the time per
flight, and the time of the paper's other figures (7 h static record + Allan, Fig. 4, Fig. 6,
the noise table). ``--serial`` also times one process, for the speed-up.

    .venv/bin/python benchmarks/bench_experiment.py [--seeds 20] [--serial]
"""

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--serial", action="store_true", help="also time workers=1")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    logging.getLogger("imuflow.ins.ekf").setLevel(logging.ERROR)

    from imuflow.experiment import figures, paper_results, stats
    from imuflow.experiment import runner as R

    seeds = list(range(1, args.seeds + 1))
    variants = list(R.DEFAULT_VARIANTS)
    n = len(seeds) * len(variants)
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start")
    t0 = time.perf_counter()
    R.warm_up_flight()
    print(f"warm-up (numba kernels from cache or compiled): {time.perf_counter() - t0:.1f} s")
    modes = [None] + ([1] if args.serial else [])
    for w in modes:
        exp = R.run_experiment(seeds, variants, workers=w)
        runs = [r for res in exp["results"] for r in res["runs"].values()]
        sims = [e["simulate_s"] for res in exp["results"] for e in res["env"].values()]
        per = sum(r["seconds"] for r in runs) / len(runs)
        print(f"workers={exp['workers']}: {n} flights ({len(seeds)} seeds x {len(variants)} variants) "
              f"in {exp['wall_s']:.1f} s = {n / exp['wall_s']:.1f} flights/s; per flight "
              f"{1e3 * per:.0f} ms of chain + fusion + evaluation, {1e3 * sum(sims) / len(sims):.0f} ms "
              f"per simulated environment; load average now {os.getloadavg()[0]:.1f}")
    if not args.no_figures:
        with tempfile.TemporaryDirectory() as d:
            t1 = time.perf_counter()
            agg = stats.aggregate(exp["results"], exp["variants"])
            figures.plot_fig7(exp["results"], Path(d) / "fig7.png")
            figures.plot_variants(agg, exp["variants"], Path(d) / "variants.png")
            t2 = time.perf_counter()
            ex = paper_results.paper_figures(d, static_hours=7.0)
            t3 = time.perf_counter()
        print(f"aggregate + Fig. 7 + variants PNG: {t2 - t1:.1f} s; paper figures (7 h static record "
              f"simulated and analysed {ex['fig3']['seconds']:.1f} s, Fig. 4, Fig. 6, noise table): "
              f"{t3 - t2:.1f} s")
    print(f"total: {time.perf_counter() - t0:.1f} s (budget 600 s)")


if __name__ == "__main__":
    main()

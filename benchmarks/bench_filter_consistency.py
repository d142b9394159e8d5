"""Is the fusion's confidence honest? Monte Carlo of the paper's flight (issue 13 items 3, 4).

Run:  .venv/bin/python benchmarks/bench_filter_consistency.py [--seeds 50] [--workers 2]

For each seed, the paper's flight (Ma, Zheng & Wu 2007: 300 s due north at 300 m/s, IMU
100 Hz, GNSS 1 Hz lost 120-150 s; the simulator's default receiver: white 1/1/2 m plus a
300 s Gauss-Markov error of 2/2/4 m, imuflow/sim/gnss.py) is simulated with two IMUs

- ``paper``: the paper's IMU (Tables 2-4: white noise, bias instability flat 1-1000 s, rate
  random walk, turn-on bias, scale factor), the filter given the Allan model the experiment's
  ``allan`` node publishes (its prior: the paper's identification);
- ``white``: white noise only (the paper's N), the filter given an Allan model of those N
  alone (what identifying that IMU yields),

and fused by the ``gnss_fusion`` stage with the params of the experiment's ``ins_pre`` node
(the service's defaults; ``--param name=value`` overrides one, e.g. ``gnss_error_share=0`` for
a white-receiver filter, ``bias_components=1``), raw IMU. Printed per IMU:

- at the outage end (the last 10 Hz row before the first fix after it): the actual RMS error
  over the seeds per N/E axis, the RMS of the filter's own 1-sigma there, and their ratio
  (1-sigma / actual; target 0.8-1.2);
- while GNSS is valid (rows after 10 s outside the outage): the NEES of the 6 position and
  velocity states averaged over seeds and rows, with the 95 % band of that average for 6
  states (chi-square with 6 x seeds degrees of freedom over the seeds, per row), and the
  share of rows whose seed-average is inside it; the mean NIS of the accepted fixes against
  their dimension (6 with velocity).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

IMUS = ("paper", "white")


def _white_model():
    """An Allan model (dict form) of the white-only IMU: the paper's N on every axis."""
    from imuflow.experiment.environments import WHITE_ONLY
    from imuflow.units import DEG_PER_SQRT_S

    n_g = WHITE_ONLY["gyro"]["arw_deg_per_sqrt_s"] * DEG_PER_SQRT_S
    n_a = WHITE_ONLY["accel"]["vrw_m_per_s_per_sqrt_s"]
    return {"axes": [{"axis": f"{s}_{a}", "terms": {"N": {"value": n, "valid": True},
                                                    "B": {"value": 0.0, "valid": True},
                                                    "K": {"value": 0.0, "valid": True}}}
                     for s, n in (("gyro", n_g), ("accel", n_a)) for a in "xyz"]}


def run_seed(args):
    """One seed, both IMUs: the figures of the module docstring before averaging."""
    seed, overrides = args
    logging.disable(logging.WARNING)
    from imuflow.experiment import chains as C
    from imuflow.experiment.environments import ENVIRONMENTS, OUTAGE_S
    from imuflow.imu import ImuSamples
    from imuflow.sim.scenario import Simulator
    from imuflow.stages import Fusion, harness
    from imuflow.ins.rows import NavRows

    out = {}
    for imu_name in IMUS:
        data = Simulator({"scenario": "paper", "seed": int(seed),
                          "imu": ENVIRONMENTS[imu_name]["imu"]}).run()
        imu, gnss, truth = data["imu"], data["gnss"], data["truth"]
        model = C.prior_model() if imu_name == "paper" else _white_model()
        params = {**C.node_params("ins_pre"), **overrides}
        t0 = time.perf_counter()
        run = harness.run(Fusion, [("gnss", gnss), ("noise", model),
                                   ("imu", ImuSamples(imu["t_ns"], imu["gyro"], imu["accel"],
                                                      rate_hz=100.0))], params)
        t_fuse = time.perf_counter() - t0
        outs = run.outputs["nav"]
        rows = NavRows(type(outs[0].solution).concatenate([o.solution for o in outs]),
                       np.concatenate([o.std for o in outs]), np.concatenate([o.flags for o in outs]))
        truth_sol = C.truth_solution(truth)
        err, std, s = C.evaluate_run(rows, truth_sol)
        rel = (err.t_ns - truth_sol.t_ns[0]) / 1e9
        e = np.column_stack([err.ned, err.vel])
        nees = np.sum((e / std[:, :6]) ** 2, axis=1)
        valid = (np.all(np.isfinite(e), axis=1) & (rel >= C.node_params("eval_pre")["settle_s"])
                 & ~((rel > OUTAGE_S[0]) & (rel <= OUTAGE_S[1])))
        ekf = run.stage.ekf
        nis = [(r["nis"], r["dof"]) for r in ekf.innovations if r["accepted"] is True]
        out[imu_name] = {"outage_err": s["outage"]["ned_m"], "outage_sigma": s["outage"]["sigma_ned_m"],
                         "nees_t": np.round(rel[valid], 2), "nees": nees[valid],
                         "nis": np.array([n for n, _ in nis]), "nis_dof": np.array([d for _, d in nis]),
                         "states": ekf.k, "fuse_s": t_fuse,
                         "rejected": ekf.stats["fixes_rejected_gate"]}
    return out


def summarize(results, n):
    from scipy.stats import chi2

    lo, hi = chi2.ppf([0.025, 0.975], 6 * n) / n
    print(f"\n{n} seeds of the paper flight; the 95 % band of the {n}-seed mean NEES (6 states): "
          f"[{lo:.2f}, {hi:.2f}]")
    print(f"{'IMU':6s} {'states':>6s} | {'outage end: actual RMS N/E (m)':>31s} {'filter 1-sigma N/E':>19s} "
          f"{'1-sigma/actual N/E':>19s} | {'mean NEES':>9s} {'rows in band':>12s} | "
          f"{'mean NIS / dof':>14s} | {'fuse s':>6s}")
    figures = {}
    for name in IMUS:
        r = [res[name] for res in results]
        err = np.array([x["outage_err"] for x in r])
        sig = np.array([x["outage_sigma"] for x in r])
        act = np.sqrt(np.mean(err ** 2, axis=0))
        fil = np.sqrt(np.mean(sig ** 2, axis=0))
        # the seed-average NEES per row (rows common to every seed)
        common = set(r[0]["nees_t"].tolist())
        for x in r[1:]:
            common &= set(x["nees_t"].tolist())
        t = np.array(sorted(common))
        per = np.array([x["nees"][np.searchsorted(x["nees_t"], t)] for x in r])
        avg = per.mean(axis=0)
        inside = float(np.mean((avg >= lo) & (avg <= hi)))
        nis = np.concatenate([x["nis"] for x in r])
        dof = np.concatenate([x["nis_dof"] for x in r])
        fuse = float(np.median([x["fuse_s"] for x in r]))
        figures[name] = {"actual": act, "sigma": fil, "nees": float(avg.mean()), "inside": inside,
                         "nis": float(nis.mean()), "dof": float(dof.mean())}
        print(f"{name:6s} {r[0]['states']:6d} | {act[0]:14.1f} / {act[1]:5.1f}      "
              f"{fil[0]:8.1f} / {fil[1]:5.1f}   {fil[0] / act[0]:8.2f} / {fil[1] / act[1]:4.2f}   | "
              f"{avg.mean():9.2f} {100 * inside:11.0f} % | {nis.mean():6.2f} / {dof.mean():.0f}    | "
              f"{fuse:6.2f}")
    return figures


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--param", action="append", default=[],
                    help="a gnss_fusion param over the experiment's, name=value (YAML value)")
    args = ap.parse_args()
    import yaml

    overrides = {}
    for p in args.param:
        k, _, v = p.partition("=")
        overrides[k] = yaml.safe_load(v)
    t0 = time.perf_counter()
    run_seed((0, overrides))   # warm the numba cache in this process before forking
    tasks = [(s, overrides) for s in range(1, args.seeds + 1)]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as ex:
            results = list(ex.map(run_seed, tasks))
    else:
        results = [run_seed(t) for t in tasks]
    print(f"params over the experiment's ins_pre node: {overrides or 'none'}")
    summarize(results, args.seeds)
    print(f"\n{args.seeds} seeds x {len(IMUS)} IMUs in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()

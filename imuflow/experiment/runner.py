"""The paper's A/B experiment, seed by seed: each variant (an IMU environment and a chain) of
one simulated flight, and many seeds in parallel processes.

Ma, Zheng & Wu 2007, section 5 (Fig. 7): the paper's flight through (A) *direct Kalman
integration* (the raw IMU into the GNSS/INS filter with the data-sheet noise model) and (B)
*pre-processed* (the optimal FIR low-pass, Donoho wavelet de-noising, and the filter with the
Allan-identified model), plus the chains in between (:data:`imuflow.experiment.chains.CHAINS`)
in several IMU environments (:data:`imuflow.experiment.environments.ENVIRONMENTS`). A
*variant* is ``"<environment>/<chain>"``. The stages are the services' own, with the A/B
graph's params (:mod:`imuflow.experiment.chains`); the free-inertial references are in
:mod:`imuflow.experiment.free_inertial`, the per-flight diagnostics in
:mod:`imuflow.experiment.diagnostics`.

Units: SI; times int64 ns inside, seconds in the results.
"""

from __future__ import annotations

import fnmatch
import os
import time
from dataclasses import dataclass

import numpy as np

from imuflow.experiment.chains import CHAINS, cache_key, run_chain, truth_solution
from imuflow.experiment.diagnostics import _gnss_error, decompose_outage, imu_error_adev, state_errors_at
from imuflow.experiment.environments import ENVIRONMENTS, FS_HZ, OUTAGE_S, rate_hz, scenario
from imuflow.experiment.free_inertial import free_inertial, sensor_errors_at

HEADLINE = ("paper/A", "paper/B")
"""The paper's comparison: its IMU, direct against pre-processed."""



def compatible(env: str, chain: str) -> bool:
    """Whether ``chain`` can run on environment ``env``: a decimating chain on a sensor-rate
    environment, the others on a 100 Hz one; a dynamic notch where there is a rotor speed."""
    c = CHAINS[chain]
    if c.sensor_rate != (rate_hz(env) != FS_HZ):
        return False
    return not c.notch or bool(ENVIRONMENTS[env].get("rotor"))


DEFAULT_VARIANTS = tuple(f"{e}/{c}" for e in ENVIRONMENTS for c in CHAINS if compatible(e, c))
"""Every environment with every chain that can run on it."""


@dataclass(frozen=True)
class Variant:
    environment: str
    chain: str

    @property
    def name(self) -> str:
        return f"{self.environment}/{self.chain}"


def parse_variants(specs) -> list[Variant]:
    """Variants from names or shell patterns (``paper/*``, ``*/B``, ``A`` = ``*/A``).

    Raises ``ValueError`` naming the accepted environments and chains.
    """
    out: list[str] = []
    for spec in specs:
        for part in str(spec).split(","):
            part = part.strip()
            if not part:
                continue
            if "/" not in part:
                part = f"*/{part}" if part in CHAINS else f"{part}/*"
            hit = [v for v in DEFAULT_VARIANTS if fnmatch.fnmatchcase(v, part)]
            if not hit:
                raise ValueError(f"unknown variant {part!r}: give ENVIRONMENT/CHAIN with environment "
                                 f"in {', '.join(ENVIRONMENTS)} and chain in {', '.join(CHAINS)} "
                                 "(shell patterns allowed; the chains *-A, *-B decimate and run "
                                 "only on the @1k environments, the others only on the 100 Hz ones)")
            out += [v for v in hit if v not in out]
    return [Variant(*v.split("/")) for v in out]


def run_seed(seed: int, variants, *, duration_s=None, keep_series=True, free=True):
    """Simulate each environment of ``variants`` once for ``seed`` and run its chains.

    Parameters
    ----------
    seed : int
    variants : iterable of Variant (or names)
    duration_s : float, optional
        Shorter flight (tests); the outage stays at 120-150 s, so >= 160 s.
    keep_series : bool
        Keep the 10 Hz error series (for Fig. 7).
    free : bool
        Also run the free-inertial references.

    Returns
    -------
    dict
        ``{"seed", "runs": {variant: result}, "env": {environment: {...}}}``; a result has
        ``rms_horizontal_gnss_m``, ``rms_ned_gnss_m``, ``outage`` (``ned_m``, ``horizontal_m``,
        ``sigma_ned_m`` (the filter's own 1-sigma there), ``end_s``), ``mean_nees``,
        ``fixes_used``, ``fixes_rejected``, ``seconds``, ``adev_1s`` (the Allan deviation at 1 s
        of the error of the IMU the fusion was fed, per axis: ``gyro`` rad/s, ``accel``
        m/s^2) and optionally ``t_s`` / ``ned_m`` (float32) series. The free-inertial
        references are run for the 100 Hz environments only.
    """
    from imuflow.sim.scenario import Simulator

    variants = list(variants)
    vs = variants if all(isinstance(v, Variant) for v in variants) else parse_variants(
        [v.name if isinstance(v, Variant) else v for v in variants])
    by_env: dict[str, list[str]] = {}
    for v in vs:
        by_env.setdefault(v.environment, []).append(v.chain)
    out = {"seed": int(seed), "runs": {}, "env": {}}
    for env, chains in by_env.items():
        t0 = time.perf_counter()
        sim = Simulator(scenario(env, seed, duration_s))
        data = sim.run()
        imu, gnss, truth = data["imu"], data["gnss"], data["truth"]
        rotor = None
        if "rotor" in data:
            from imuflow.imu import RotorSpeed

            rotor = RotorSpeed(data["rotor"]["t_ns"], data["rotor"]["f_hz"], "sim")
        truth_sol = truth_solution(truth)
        t_sim = time.perf_counter() - t0
        x = np.column_stack([imu["gyro"], imu["accel"]])
        free_env = free and rate_hz(env) == FS_HZ and (duration_s is None or duration_s >= OUTAGE_S[1])
        info = {"gnss": _gnss_error(gnss, truth), "simulate_s": t_sim,
                "clipped": {k: v.tolist() for k, v in sim.imu_model.clipped_count.items()}}
        cache: dict = {}
        for chain in chains:
            t1 = time.perf_counter()
            t_ns, y, fusion, err, std, s = run_chain(chain, imu["t_ns"], x, gnss, truth_sol, cache,
                                                     rotor=rotor)
            sol, f = fusion.full_rate, fusion.ekf
            res = {"rms_horizontal_gnss_m": s["rms_horizontal_gnss_m"], "rms_ned_gnss_m": s["rms_ned_gnss_m"],
                   "rms_3d_gnss_m": s["rms_3d_gnss_m"], "mean_nees": s["mean_nees"], "outage": s["outage"],
                   "nav_eval": s["nav_eval"],
                   "fixes_used": int(f.stats["fixes_used"]), "fixes_rejected": int(f.stats["fixes_rejected_gate"]),
                   "seconds": time.perf_counter() - t1}
            res["at_outage_start"] = state_errors_at(sol, truth, OUTAGE_S[0])
            res["adev_1s"] = imu_error_adev(t_ns, y, truth, 1.0, FS_HZ)
            if free_env:
                res["decomposition"] = decompose_outage(sol, t_ns, y, truth, sim)
            if keep_series:
                res["t_s"] = ((err.t_ns - truth["t_ns"][0]) / 1e9).astype(np.float32)
                res["ned_m"] = err.ned.astype(np.float32)
                res["sigma_ned_m"] = std[:, :3].astype(np.float32)
            out["runs"][f"{env}/{chain}"] = res
        if free_env:
            corr = sensor_errors_at(sim, truth, imu["t_ns"])
            fr = {"raw_sensor_unknown": free_inertial(imu["t_ns"], imu["gyro"], imu["accel"], truth).tolist(),
                  "raw_sensor_known": free_inertial(imu["t_ns"], imu["gyro"], imu["accel"], truth,
                                                    correction=corr).tolist()}
            if cache_key("B") in cache:
                t_ns, y = cache[cache_key("B")]
                corr_b = sensor_errors_at(sim, truth, t_ns)
                fr["pre_sensor_known"] = free_inertial(t_ns, y[:, :3], y[:, 3:], truth,
                                                       correction=corr_b).tolist()
            info["free_inertial_ned_m"] = fr
        out["env"][env] = info
    return out


# --- many seeds -------------------------------------------------------------------------------

def warm_up_flight():
    """Compile (or load from the numba cache) every kernel of a flight once, before forking,
    so that the workers inherit them instead of compiling each its own."""
    run_seed(0, [Variant("paper", "B")], duration_s=3.0, keep_series=False, free=False)
    from imuflow.ins.strapdown import InsState, Strapdown

    st = InsState(0, 0.7, 2.1, 100.0, np.zeros(3), np.array([1.0, 0, 0, 0]))
    Strapdown(st).process(np.array([10_000_000], np.int64), np.zeros((1, 3)), np.zeros((1, 3)))


def _task(args):
    seed, names, duration_s, keep_series = args
    return run_seed(seed, names, duration_s=duration_s, keep_series=keep_series)


def run_experiment(seeds, variants=DEFAULT_VARIANTS, *, workers=None, duration_s=None,
                   keep_series=True, progress=None):
    """Run ``variants`` for every seed, in ``workers`` processes (default: the CPU count).

    Tasks are (seed, environment) pairs so both cores stay busy to the end. ``progress(k)``
    is called with the number of flights (variant runs) finished by each task.

    Returns
    -------
    dict
        ``{"seeds": [...], "variants": [...], "results": [run_seed output per seed, merged],
        "wall_s": float, "workers": int}``.
    """
    vs = parse_variants(variants) if not all(isinstance(v, Variant) for v in variants) else list(variants)
    names = [v.name for v in vs]
    envs = list(dict.fromkeys(v.environment for v in vs))
    tasks = [(int(s), [n for n in names if n.startswith(e + "/")], duration_s, keep_series)
             for s in seeds for e in envs]
    workers = workers or os.cpu_count() or 1
    workers = max(1, min(workers, len(tasks)))
    t0 = time.perf_counter()
    merged: dict[int, dict] = {}

    def collect(r, k):
        m = merged.setdefault(r["seed"], {"seed": r["seed"], "runs": {}, "env": {}})
        m["runs"].update(r["runs"])
        m["env"].update(r["env"])
        if progress is not None:
            progress(k)

    if workers == 1:
        for tk in tasks:
            collect(_task(tk), len(tk[1]))
    else:
        import multiprocessing as mp

        warm_up_flight()      # numba kernels compiled (or loaded) once, inherited by the workers
        ctx = mp.get_context("fork")
        with ctx.Pool(workers) as pool:
            for r in pool.imap_unordered(_task, tasks):
                collect(r, len(r["runs"]))
    results = [merged[int(s)] for s in seeds]
    return {"seeds": [int(s) for s in seeds], "variants": names, "results": results,
            "wall_s": time.perf_counter() - t0, "workers": workers}

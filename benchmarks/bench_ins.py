"""INS / EKF benchmarks (issue 6) and the paper-flight figures.

Run:  .venv/bin/python benchmarks/bench_ins.py [--repeat 3] [--mc 50] [--skip-compile]

Prints
- numba compile time (fresh cache, in a subprocess) and cached load time;
- trajectory generation (imuflow.sim.trajectory), IMU samples per second;
- strapdown mechanization alone, samples per second;
- the full filter: mechanization + covariance propagation + GNSS updates at 1 Hz, the
  paper's 300 s flight at 100 Hz and at 1 kHz, for several covariance intervals, against a
  straightforward per-sample numpy implementation (written below) in the same run;
- the paper's flight fused with the paper's error figures (GNSS 1 Hz, lost 120-150 s):
  RMS error while GNSS is valid and the error at the end of the outage, next to a
  free-inertial propagation of the same figures over 30 s from a perfect state (the
  project's brief cautions: about 20 m horizontal and 2 m vertical);
- the real SITL log (../shared/data/mavlink/vtol-quadplane-sitl.tlog) against SIMSTATE;
- with --mc N: the Monte Carlo consistency check of tests/test_ekf.py with N runs.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from imuflow.ins import earth, evaluate  # noqa: E402
from imuflow.ins.attitude import quat_to_dcm, rotvec_to_quat, quat_multiply  # noqa: E402
from imuflow.ins.ekf import Ekf, EkfConfig, InitialSigma  # noqa: E402
from imuflow.ins.imu_noise import ImuNoise  # noqa: E402
from imuflow.ins.measurements import GnssMeasurement  # noqa: E402
from imuflow.ins.strapdown import Strapdown  # noqa: E402
from imuflow.sim.trajectory import from_segments, paper_flight  # noqa: E402

D2R = math.pi / 180

# the paper's Allan figures (Ma, Zheng & Wu 2007, Tables 3 and 4)
PAPER_NOISE = dict(gyro_n=0.0325 * D2R, gyro_b=0.024 * D2R, gyro_k=0.0015 * D2R,
                   accel_n=0.0076, accel_b=0.00354)
# the filter's model of them: bias B as a random constant of 1-sigma B (turn-on), ARW N, RRW K
FILTER_NOISE = ImuNoise(gyro_arw=PAPER_NOISE["gyro_n"], accel_vrw=PAPER_NOISE["accel_n"],
                        gyro_rrw=PAPER_NOISE["gyro_k"], gyro_bias_tau_s=math.inf,
                        accel_bias_tau_s=math.inf, gyro_bias_init=PAPER_NOISE["gyro_b"],
                        accel_bias_init=PAPER_NOISE["accel_b"])
GNSS_STD = np.array([3.0, 3.0, 5.0])  # m; the paper does not say
GNSS_VSTD = 0.1  # m/s


def best(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


# --------------------------------------------------------------------------------------
# error generators (white + constant bias + random walk; white GNSS)


def imu_errors(tr, gyro_n, accel_n, gyro_b, accel_b, gyro_k=0.0, accel_k=0.0, seed=0):
    rng = np.random.default_rng(seed)
    n, dt = len(tr), 1.0 / tr.rate_hz
    bg = rng.normal(0, gyro_b, 3) + np.cumsum(rng.normal(0, gyro_k * math.sqrt(dt), (n, 3)), 0)
    ba = rng.normal(0, accel_b, 3) + np.cumsum(rng.normal(0, accel_k * math.sqrt(dt), (n, 3)), 0)
    gyro = tr.gyro + bg + rng.normal(0, gyro_n / math.sqrt(dt), (n, 3))
    accel = tr.accel + ba + rng.normal(0, accel_n / math.sqrt(dt), (n, 3))
    return gyro, accel, bg, ba


def gnss(tr, outage=(120.0, 150.0), seed=1, std=GNSS_STD, vstd=GNSS_VSTD):
    rng = np.random.default_rng(seed)
    step = int(round(tr.rate_hz))
    out = []
    for i in range(step, len(tr), step):
        if outage[0] < tr.t_s[i] <= outage[1]:
            continue
        lat, alt = tr.lat_rad[i], tr.alt_m[i]
        rm, rn = earth.radii(lat)
        e = rng.normal(0, 1, 3) * std
        out.append(GnssMeasurement(int(tr.t_ns[i]), lat + e[0] / (rm + alt),
                                   tr.lon_rad[i] + e[1] / ((rn + alt) * math.cos(lat)),
                                   alt - e[2], std, tr.vel_ned[i] + rng.normal(0, vstd, 3),
                                   vstd, 3))
    return out


# --------------------------------------------------------------------------------------
# baseline: a straightforward per-sample numpy implementation of the same filter


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def baseline_fuse(state0, t_ns, gyro, accel, fixes, noise, sigma):
    """Per-sample numpy: first-order attitude/velocity/position update, 15x15 covariance
    propagation every sample (Phi = I + F dt), Kalman update at each fix. No numba."""
    lat, lon, h = state0.lat_rad, state0.lon_rad, state0.alt_m
    v = state0.vel_ned.copy()
    q = state0.quat.copy()
    bg, ba = np.zeros(3), np.zeros(3)
    a = noise.arrays()
    P = np.diag(np.concatenate([np.full(3, sigma.pos_m), np.full(3, sigma.vel_mps),
                                np.asarray(sigma.att_rad, float) * np.ones(3),
                                a["gyro_bias_total"], a["accel_bias_total"]]) ** 2)
    qc = np.zeros(15)
    qc[3:6] = a["accel_vrw"] ** 2
    qc[6:9] = a["gyro_arw"] ** 2
    qc[9:12] = a["gyro_rrw"] ** 2
    qc[12:15] = a["accel_rw"] ** 2
    fi = 0
    tlast = state0.t_ns
    out = np.empty((len(t_ns), 3))
    for k in range(len(t_ns)):
        dt = (t_ns[k] - tlast) * 1e-9
        tlast = t_ns[k]
        if dt <= 0:
            out[k] = (lat, lon, h)
            continue
        rm, rn = earth.radii(lat)
        w_ie = np.array([earth.OMEGA_E * math.cos(lat), 0, -earth.OMEGA_E * math.sin(lat)])
        w_en = np.array([v[1] / (rn + h), -v[0] / (rm + h), -v[1] * math.tan(lat) / (rn + h)])
        C = quat_to_dcm(q)
        f_n = C @ (accel[k] - ba)
        g = np.array([0, 0, float(earth.gravity(lat, h))])
        v_new = v + (f_n + g - np.cross(2 * w_ie + w_en, v)) * dt
        q = quat_multiply(quat_multiply(rotvec_to_quat(-(w_ie + w_en) * dt), q),
                          rotvec_to_quat((gyro[k] - bg) * dt))
        q /= np.linalg.norm(q)
        vm = 0.5 * (v + v_new)
        lat, lon, h = lat + vm[0] * dt / (rm + h), lon + vm[1] * dt / ((rn + h) * math.cos(lat)), \
            h - vm[2] * dt
        v = v_new
        F = np.zeros((15, 15))
        F[0:3, 3:6] = np.eye(3)
        F[3:6, 6:9] = _skew(f_n)
        F[3:6, 3:6] = -_skew(2 * w_ie + w_en)
        F[3:6, 12:15] = C
        F[6:9, 6:9] = -_skew(w_ie + w_en)
        F[6:9, 9:12] = -C
        F[5, 2] = 2 * g[2] / math.sqrt(rm * rn)
        Phi = np.eye(15) + F * dt
        G = np.zeros((15, 15))
        G[3:6, 3:6], G[6:9, 6:9], G[9:, 9:] = C, C, np.eye(6)
        P = Phi @ P @ Phi.T + G @ np.diag(qc) @ G.T * dt
        while fi < len(fixes) and fixes[fi].t_ns <= t_ns[k]:
            f = fixes[fi]
            fi += 1
            rm, rn = earth.radii(lat)
            y = np.array([(lat - f.lat_rad) * (rm + h), (lon - f.lon_rad) * (rn + h) * math.cos(lat),
                          -(h - f.alt_m)])
            y = np.concatenate([y, v - f.vel_ned])
            H = np.zeros((6, 15))
            H[:, :6] = np.eye(6)
            R = np.diag(np.concatenate([np.square(np.broadcast_to(f.pos_std_m, 3)),
                                        np.square(np.broadcast_to(f.vel_std_mps, 3))]))
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            x = K @ y
            P = (np.eye(15) - K @ H) @ P
            P = 0.5 * (P + P.T)
            lat -= x[0] / (rm + h)
            lon -= x[1] / ((rn + h) * math.cos(lat))
            h += x[2]
            v = v - x[3:6]
            q = quat_multiply(rotvec_to_quat(x[6:9]), q)
            bg, ba = bg + x[9:12], ba + x[12:15]
        out[k] = (lat, lon, h)
    return out


# --------------------------------------------------------------------------------------


def compile_times():
    code = (
        "import time; t0 = time.perf_counter()\n"
        "import numpy as np\n"
        "from imuflow.sim.trajectory import paper_flight\n"
        "from imuflow.ins.ekf import Ekf\n"
        "from imuflow.ins.imu_noise import ImuNoise\n"
        "from imuflow.ins.strapdown import Strapdown\n"
        "t1 = time.perf_counter()\n"
        "tr = paper_flight(100.0, 2.0)\n"
        "Strapdown(tr.state(0)).process(tr.t_ns, tr.gyro, tr.accel)\n"
        "e = Ekf(ImuNoise(gyro_arw=1e-4), initial=tr.state(0))\n"
        "e.process(tr.t_ns, tr.gyro, tr.accel)\n"
        "from imuflow.ins.measurements import GnssMeasurement\n"
        "s = e.state; e.add_gnss(GnssMeasurement(s.t_ns, s.lat_rad, s.lon_rad, s.alt_m, 1.0))\n"
        "print(f'{t1 - t0:.3f} {time.perf_counter() - t1:.3f}')\n"
    )
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d, PYTHONPATH=str(REPO))
        res = []
        for _ in range(2):
            p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, check=True)
            res.append([float(x) for x in p.stdout.split()])
    return res


def bench_speed(repeat):
    print("\n# trajectory generation (error-free IMU + truth), 100 Hz unless stated")
    for name, segs, start, rate in (
        ("static 7 h", [{"kind": "static", "duration_s": 7 * 3600}], {}, 100.0),
        ("straight 1 h", [{"kind": "straight", "duration_s": 3600}], {"speed_mps": 50}, 100.0),
        ("paper flight at 1 kHz", [{"kind": "straight", "duration_s": 300}],
         {"lat_deg": 40, "lon_deg": 120, "alt_m": 5000, "speed_mps": 300}, 1000.0),
        ("manoeuvres 600 s", [{"kind": "turn", "duration_s": 60, "rate_dps": 3},
                              {"kind": "climb", "duration_s": 60, "gamma_deg": 5},
                              {"kind": "accelerate", "duration_s": 60, "accel_mps2": 1}] * 3
         + [{"kind": "straight", "duration_s": 60}], {"speed_mps": 100}, 100.0),
    ):
        t, tr = best(lambda: from_segments(segs, start, rate), repeat)
        print(f"{name:28s} {len(tr):>9d} samples  {t:7.3f} s  {len(tr) / t / 1e6:6.2f} M samples/s")

    tr = paper_flight(100.0)
    gyro, accel, _, _ = imu_errors(tr, **PAPER_NOISE, seed=0)
    t, _ = best(lambda: Strapdown(tr.state(0)).process(tr.t_ns, gyro, accel), repeat)
    print(f"\n# strapdown mechanization alone: paper flight 100 Hz  {t * 1e3:7.1f} ms  "
          f"{len(tr) / t / 1e6:6.2f} M samples/s")

    noise = FILTER_NOISE
    sigma = InitialSigma(pos_m=3.0, vel_mps=0.1, att_rad=(0.01, 0.01, 0.02))
    print("\n# full filter: mechanization + covariance propagation + GNSS updates at 1 Hz")
    print(f"{'case':40s} {'samples':>8s} {'time':>9s} {'samples/s':>11s}  x real time")
    results = {}
    for rate in (100.0, 1000.0):
        trr = tr if rate == 100.0 else paper_flight(rate)
        g, a, _, _ = imu_errors(trr, **PAPER_NOISE, seed=0)
        fx = gnss(trr)
        for ci in (0.0, 0.01, 0.1):
            def run():
                e = Ekf(noise, initial=trr.state(0), sigma=sigma,
                        config=EkfConfig(cov_interval_s=ci))
                return e.run(trr.t_ns, g, a, fx)
            t, _ = best(run, repeat)
            label = f"paper {rate:.0f} Hz, cov every {'sample' if ci == 0 else f'{ci} s'}"
            results[(rate, ci)] = len(trr) / t
            print(f"{label:40s} {len(trr):8d} {t:8.3f}s {len(trr) / t:11.0f}  "
                  f"{300.0 / t:7.0f}")
    # baseline on the first 30 s (extrapolated rate); same run
    n0 = 3001
    fx = [f for f in gnss(tr) if f.t_ns <= tr.t_ns[n0 - 1]]
    t, base = best(lambda: baseline_fuse(tr.state(0), tr.t_ns[:n0], gyro[:n0], accel[:n0], fx,
                                         noise, sigma), 1)
    bl = n0 / t
    e = Ekf(noise, initial=tr.state(0), sigma=sigma, config=EkfConfig(cov_interval_s=0.0))
    ours = e.run(tr.t_ns[:n0], gyro[:n0], accel[:n0], fx)
    d = earth.lla_to_ned(ours.lat_rad[-1], ours.lon_rad[-1], ours.alt_m[-1], *base[-1])
    print(f"{'baseline per-sample numpy, 100 Hz':40s} {n0:8d} {t:8.3f}s {bl:11.0f}  "
          f"{30.0 / t:7.1f}   (|difference to imuflow| {np.linalg.norm(d):.2f} m at 30 s)")
    print(f"speed-up over the baseline: {results[(100.0, 0.0)] / bl:.0f}x (covariance every "
          f"sample), {results[(100.0, 0.01)] / bl:.0f}x (default), "
          f"{results[(100.0, 0.1)] / bl:.0f}x (0.1 s)")


def bench_paper(runs=20):
    """The paper's flight with its error figures, and the free-inertial caution (module docstring)."""
    tr = paper_flight(100.0)
    noise = FILTER_NOISE
    sigma = InitialSigma(pos_m=3.0, vel_mps=0.1, att_rad=(0.01, 0.01, 0.02))
    print("\n# the paper's flight with its error figures (bias B taken as a random constant "
          "of 1-sigma B, ARW N, RRW K; accel N, B)")
    print(f"GNSS 1 Hz, 1-sigma {GNSS_STD[0]:.0f}/{GNSS_STD[1]:.0f}/{GNSS_STD[2]:.0f} m N/E/D, "
          f"{GNSS_VSTD} m/s; lost 120-150 s; {runs} runs")
    rms, end_out, tfuse = [], [], []
    for r in range(runs):
        g, a, _, _ = imu_errors(tr, **PAPER_NOISE, seed=100 + r)
        fx = gnss(tr, seed=200 + r)
        t0 = time.perf_counter()
        e = Ekf(noise, initial=tr.state(0), sigma=sigma)
        sol = e.run(tr.t_ns, g, a, fx)
        tfuse.append(time.perf_counter() - t0)
        err = evaluate.compare(sol, tr)
        s = evaluate.summarize(err, outages=[(int(120e9), int(150e9))], settle_s=10.0)
        rms.append(s["rms_ned_gnss_m"] + [s["rms_horizontal_gnss_m"]])
        end_out.append(s["outages"][0]["ned_m"] + [s["outages"][0]["horizontal_m"]])
    rms, end_out = np.array(rms), np.array(end_out)
    print(f"fused in {np.median(tfuse):.3f} s (median of {runs}); "
          f"events {e.stats['fixes_used']} fixes used, {e.stats['fixes_rejected_gate']} rejected")
    print("RMS while GNSS valid (mean over runs)   N/E/D "
          + "/".join(f"{v:.2f}" for v in rms[:, :3].mean(0)) + f" m, horizontal {rms[:, 3].mean():.2f} m")
    print("error at the end of the outage (RMS over runs)   N/E/D "
          + "/".join(f"{v:.1f}" for v in np.sqrt((end_out[:, :3] ** 2).mean(0)))
          + f" m, horizontal {math.sqrt((end_out[:, 3] ** 2).mean()):.1f} m")
    print("paper (direct Kalman): about 10 m with GPS; 200 m lat, 300 m lon, 200 m alt at the "
          "end of the outage")

    # the caution: free-inertial 30 s from a perfect state, the same figures
    tr30 = paper_flight(100.0, 30.0)
    ends = []
    for r in range(200):
        g, a, _, _ = imu_errors(tr30, **PAPER_NOISE, seed=1000 + r)
        sol = Strapdown(tr30.state(0)).process(tr30.t_ns, g, a)
        ends.append(evaluate.compare(sol, tr30).ned[-1])
    ends = np.array(ends)
    e = Ekf(noise, initial=tr30.state(0), sigma=InitialSigma(pos_m=1e-9, vel_mps=1e-9,
                                                             att_rad=1e-12))
    e.process(tr30.t_ns, tr30.gyro, tr30.accel)
    sd = np.sqrt(np.diag(e.covariance)[:3])
    print("free-inertial 30 s from a perfect state, paper figures: RMS over 200 runs N/E/D "
          + "/".join(f"{v:.1f}" for v in np.sqrt((ends ** 2).mean(0)))
          + f" m, horizontal {math.sqrt((ends[:, :2] ** 2).sum(1).mean()):.1f} m; "
          "filter 1-sigma N/E/D " + "/".join(f"{v:.1f}" for v in sd) + " m")
    g = 9.80
    b = PAPER_NOISE["gyro_b"]
    print(f"closed forms per axis: gyro bias g b t^3/6 = {g * b * 30**3 / 6:.1f} m, "
          f"ARW g N t^2.5/sqrt(20) = {g * PAPER_NOISE['gyro_n'] * 30**2.5 / math.sqrt(20):.1f} m, "
          f"RRW g K t^3.5/sqrt(252) = {g * PAPER_NOISE['gyro_k'] * 30**3.5 / math.sqrt(252):.1f} m, "
          f"accel bias b t^2/2 = {PAPER_NOISE['accel_b'] * 450:.1f} m, "
          f"VRW N t^1.5/sqrt(3) = {PAPER_NOISE['accel_n'] * 30**1.5 / math.sqrt(3):.1f} m")


def bench_mc(runs):
    sys.path.insert(0, str(REPO / "tests"))
    from test_ekf import MC_OUTAGE, monte_carlo

    t0 = time.perf_counter()
    t, nees, hor, gerr, bias_z = monte_carlo(runs)
    el = time.perf_counter() - t0
    lo, hi = evaluate.nees_bounds(15, runs)
    avg = nees.mean(0)
    valid = (t > 10) & ~((t > MC_OUTAGE[0]) & (t <= MC_OUTAGE[1]))
    print(f"\n# Monte Carlo consistency, {runs} runs of tests/test_ekf.py's scenario "
          f"(120 s, 50 Hz, turns, GNSS lost {MC_OUTAGE[0]:.0f}-{MC_OUTAGE[1]:.0f} s), {el:.1f} s")
    print(f"15-state NEES averaged over runs: 95 % bounds [{lo:.2f}, {hi:.2f}]; inside at "
          f"{100 * np.mean((avg > lo) & (avg < hi)):.0f} % of the {avg.size} epochs; "
          f"mean {avg.mean():.2f} (min {avg.min():.1f}, max {avg.max():.1f})")
    print(f"bias estimates within 2 sigma at the end: {100 * np.mean(bias_z < 2):.1f} % of "
          f"{bias_z.size} (runs x 6)")
    print(f"horizontal RMS while GNSS valid {math.sqrt(np.mean(hor[:, valid] ** 2)):.2f} m; "
          f"GNSS horizontal RMS error {math.sqrt(np.mean(gerr ** 2)):.2f} m")


def bench_tlog():
    sys.path.insert(0, str(REPO / "tests"))
    from test_ekf import TLOG, fuse_sitl_tlog

    if not os.path.exists(TLOG):
        print("\n# SITL log: ../shared/data/mavlink/vtol-quadplane-sitl.tlog not present")
        return
    t0 = time.perf_counter()
    ekf, sol, nav, gn = fuse_sitl_tlog()
    el = time.perf_counter() - t0
    st = ekf.stats
    print(f"\n# real log vtol-quadplane-sitl.tlog (SCALED_IMU2 ~4 Hz, GPS_RAW_INT 5 Hz, "
          f"SIMSTATE reference), read + fused in {el:.2f} s")
    print(f"horizontal error vs SIMSTATE at {nav.size} instants within 50 ms of a SIMSTATE "
          f"sample: RMS {math.sqrt(np.mean(nav ** 2)):.1f} m, median {np.median(nav):.1f} m, "
          f"95 % {np.percentile(nav, 95):.1f} m, max {nav.max():.1f} m, last {nav[-1]:.2f} m")
    print(f"the GNSS fixes themselves vs SIMSTATE: RMS {math.sqrt(np.mean(gn ** 2)):.1f} m, "
          f"max {gn.max():.1f} m")
    print(f"fixes used {st['fixes_used']}, rejected by the gate {st['fixes_rejected_gate']}, "
          f"resets {st['resets_from_gnss']}, IMU gaps {st['imu_gaps']}, backwards "
          f"{st['imu_time_backwards']}")


def main():
    import logging

    logging.getLogger("imuflow.ins.ekf").setLevel(logging.ERROR)  # events are counted in stats
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--mc", type=int, default=0, help="Monte Carlo runs (0: skip)")
    ap.add_argument("--paper-runs", type=int, default=20)
    ap.add_argument("--skip-compile", action="store_true")
    args = ap.parse_args()
    if not args.skip_compile:
        (imp0, c0), (imp1, c1) = compile_times()
        print(f"# numba: first run with an empty cache {c0:.1f} s (compile), cached {c1:.2f} s; "
              f"import {imp0:.2f} s / {imp1:.2f} s")
    bench_speed(args.repeat)
    bench_paper(args.paper_runs)
    bench_tlog()
    if args.mc:
        bench_mc(args.mc)


if __name__ == "__main__":
    main()

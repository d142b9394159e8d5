"""Simulator speed (issue 3): IMU samples generated per second, and memory while streaming.

Run:  .venv/bin/python benchmarks/bench_sim.py [--repeat 3] [--hours 7]

Cases (100 Hz, one IMU sample = gyro xyz + accel xyz + flags):
- ImuErrorModel with the paper's error model (ImuErrorParams.paper(): N, B, K, turn-on bias,
  scale factor, clipping), 7 h static in one call and in 10 s chunks;
- the same plus every other term (quantization, rate ramp, misalignment, a vibration line with
  harmonics and band-limited random vibration to 300 Hz on both triads);
- Simulator("static") 7 h streamed in 10 s chunks (IMU + truth + GNSS dicts), with the peak
  Python heap (tracemalloc) to show it does not grow with the run length;
- Simulator("paper"): the paper's 300 s flight (trajectory included).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import tracemalloc

import numpy as np

from imuflow.sim.imu_errors import ImuErrorModel
from imuflow.sim.imu_params import ImuErrorParams
from imuflow.sim.scenario import Simulator
from imuflow.sim.vibration import RandomVibration, Vibration, VibrationLine


def static_arrays(n, rate):
    t = np.arange(n, dtype=np.int64) * int(round(1e9 / rate))
    g = np.zeros((n, 3))
    a = np.zeros((n, 3))
    a[:, 2] = -9.80
    return t, g, a


def full_params():
    p = ImuErrorParams.paper()
    g = p.gyro.replace(quantization=2e-6, ramp=1e-7, misalignment_sigma=1e-3,
                       vibration=Vibration((VibrationLine(70.0, 0.01, 0.0, (0.5, 0.2)),),
                                           RandomVibration(((20.0, 1e-6), (300.0, 1e-6)))))
    a = p.accel.replace(quantization=1e-4, misalignment_sigma=1e-3,
                        vibration=Vibration((VibrationLine(70.0, 0.5, 0.0, (0.5, 0.2)),),
                                            RandomVibration(((20.0, 0.01), (300.0, 0.01)))))
    return ImuErrorParams(g, a)


def time_model(params, n, rate, chunk):
    t, g, a = static_arrays(n, rate)
    m = ImuErrorModel(params, rate, seed=1)
    t0, c0 = time.perf_counter(), time.process_time()
    if chunk is None:
        m.apply(t, g, a)
    else:
        for k in range(0, n, chunk):
            m.apply(t[k:k + chunk], g[k:k + chunk], a[k:k + chunk])
    return time.perf_counter() - t0, time.process_time() - c0


def time_simulator(cfg, chunk_s, trace=False):
    if trace:
        tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    sim = Simulator(cfg)
    n = 0
    fixes = 0
    for c in sim.chunks(chunk_s=chunk_s):
        n += len(c["imu"]["t_ns"])
        fixes += len(c["gnss"]["t_ns"])
    e = (time.perf_counter() - t0, time.process_time() - c0)
    peak = None
    if trace:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return e, n, fixes, peak


def report(name, n, times):
    """times: (wall, cpu) pairs. CPU time is less sensitive to other jobs on the 2 shared cores."""
    wall = [w for w, _ in times]
    cpu = [c for _, c in times]
    best, med = min(wall), statistics.median(wall)
    print(f"{name:58s} {n:>9d} samples  wall: best {n / best / 1e6:5.2f} M/s, median {n / med / 1e6:5.2f} M/s"
          f" ({med:.2f} s);  CPU: {n / statistics.median(cpu) / 1e6:5.2f} M/s")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--hours", type=float, default=7.0)
    args = ap.parse_args()
    rate = 100.0
    n = int(args.hours * 3600 * rate)
    print(f"load average (1 min) at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    paper = ImuErrorParams.paper()
    full = full_params()
    # warm-up: design caches (bias-instability fit, vibration FIR)
    time_model(paper, 1000, rate, None)
    time_model(full, 1000, rate, None)
    report("ImuErrorModel paper(), one call", n, [time_model(paper, n, rate, None) for _ in range(args.repeat)])
    report("ImuErrorModel paper(), 10 s chunks", n, [time_model(paper, n, rate, 1000) for _ in range(args.repeat)])
    report("ImuErrorModel paper() + Q, R, misalignment, vibration", n,
           [time_model(full, n, rate, None) for _ in range(args.repeat)])
    cfg = {"scenario": "static", "duration_s": args.hours * 3600, "seed": 1}
    runs = [time_simulator(cfg, 10.0) for _ in range(args.repeat)]
    report("Simulator('static') streamed, 10 s chunks (IMU+truth+GNSS)", runs[0][1], [r[0] for r in runs])
    e, ns, fixes, peak = time_simulator(cfg, 10.0, trace=True)
    e1, ns1, _, peak1 = time_simulator({**cfg, "duration_s": 3600.0}, 10.0, trace=True)
    print(f"  peak Python heap while streaming: {peak / 1e6:.1f} MB for {args.hours:g} h, "
          f"{peak1 / 1e6:.1f} MB for 1 h ({fixes} GNSS fixes in {args.hours:g} h)")
    runs = [time_simulator("paper", 10.0) for _ in range(args.repeat)]
    report("Simulator('paper') 300 s flight incl. trajectory", runs[0][1], [r[0] for r in runs])
    print(f"load average (1 min) at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

"""Throughput of decimation (issue 15): 8 kHz x 6 axes down to 1 kHz through the paper's
optimal FIR (remez, 400/500 Hz, 0.1 dB, 60 dB), streamed in batches, against one call of
``scipy.signal.resample_poly`` with the same taps on the whole signal; and the stage
(:class:`imuflow.stages.decimate.Decimate`, times and arrival times included) through the
harness. Throughput in input samples per second, counting each axis (6 per instant). Also
the dynamic notch (:class:`imuflow.dsp.lowpass.DynamicNotch`, one notch and its 2nd harmonic
retuned every 5 ms) at 1 kHz, against a fixed notch pair (``StreamingNotch``).
Best of ``--repeat`` runs.

    /work/main/.venv/bin/python benchmarks/bench_decimate.py
"""

from __future__ import annotations

import argparse

import numpy as np
from bench_dsp import best, stream as stream_batches
from scipy import signal

from imuflow.dsp.decimate import NaiveDecimator, StreamingDecimator
from imuflow.dsp.lowpass import DynamicNotch, StreamingNotch, design_lowpass, design_notch
from imuflow.imu import ImuSamples
from imuflow.stages import Decimate, harness

FS, OUT = 8000.0, 1000.0


def best_of_built(build, fn, repeat):
    """Best time of ``fn(build())``, the build not timed."""
    times = []
    for _ in range(repeat):
        obj = build()
        times.append(best(lambda: fn(obj), 1))
    return min(times)


def stream(dec, x, batch):
    return np.concatenate(stream_batches(dec, x, batch))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="signal length, s at 8 kHz")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    n = int(a.seconds * FS)
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, (n, 6)) + [0, 0, 0, 0, 0, 9.81]
    d = design_lowpass(FS, 400.0, 500.0, 0.1, 60.0)
    m = int(FS / OUT)
    print(d.describe())
    ref = signal.resample_poly(x, 1, m, window=d.taps, padtype="edge", axis=0)
    print(f"{n} x 6 samples at {FS:g} Hz -> {OUT:g} Hz (input samples/s, all axes):")
    t_ref = best(lambda: signal.resample_poly(x, 1, m, window=d.taps, padtype="edge", axis=0),
                 a.repeat)
    print(f"  scipy.signal.resample_poly, one call        {x.size / t_ref / 1e6:8.1f} M/s")
    for batch in (8000, 800, 80):
        t = best(lambda: stream(StreamingDecimator(d.taps, m), x, batch), a.repeat)
        err = np.abs(stream(StreamingDecimator(d.taps, m), x, batch) - ref).max()
        print(f"  StreamingDecimator, batches of {batch:5d}       {x.size / t / 1e6:8.1f} M/s"
              f"  (max |y - resample_poly| {err:.1e})")
    t = best(lambda: stream(NaiveDecimator(m), x, 800), a.repeat)
    print(f"  NaiveDecimator, batches of   800            {x.size / t / 1e6:8.1f} M/s")
    tt = np.round(np.arange(n) * 1e9 / FS).astype(np.int64)
    s = ImuSamples(tt, x[:, :3], x[:, 3:], rate_hz=FS, arrival_ns=tt + 1)
    script = [("imu", s.take(slice(k, k + 800))) for k in range(0, n, 800)]
    params = {"rate_hz": OUT, "passband_hz": 400.0, "stopband_hz": 500.0, "fs_hz": FS}
    t = best(lambda: harness.run(Decimate, script, params), a.repeat)
    print(f"  Decimate stage (harness), batches of 800    {x.size / t / 1e6:8.1f} M/s"
          "  (with its design, made at the first batch)")

    def designed():
        stage = Decimate.from_params(params)
        stage.process(s.take(slice(0, 0)))          # an empty batch at the rate: the design
        return stage

    t = best_of_built(designed, lambda stage: harness.run(stage, script), a.repeat)
    print(f"  Decimate stage (harness), batches of 800    {x.size / t / 1e6:8.1f} M/s"
          "  (designed beforehand: the streaming rate)")

    x1 = x[: n // 8]                               # the same seconds at 1 kHz
    f = np.linspace(80.0, 200.0, len(x1))

    def dynamic():
        dn = DynamicNotch(1000.0, 2, q=5.0, f_min_hz=50.0, f_max_hz=450.0, block=5)
        dn.queue_targets(np.column_stack([f, 2 * f]))
        return stream(dn, x1, 100)

    t_dyn = best(dynamic, a.repeat)
    t_fix = best(lambda: stream(StreamingNotch(design_notch(1000.0, [100.0, 200.0], 5.0), 1000.0),
                                x1, 100), a.repeat)
    print(f"1 kHz x 6 axes, two notches, batches of 100 (input samples/s, all axes):")
    print(f"  DynamicNotch, retuned every 5 samples       {x1.size / t_dyn / 1e6:8.1f} M/s")
    print(f"  StreamingNotch (fixed)                      {x1.size / t_fix / 1e6:8.1f} M/s")


if __name__ == "__main__":
    main()

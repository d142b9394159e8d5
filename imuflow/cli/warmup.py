"""Compile imuflow's numba kernels into their on-disk cache once, at set-up.

    python -m imuflow.cli.warmup

The kernels (strapdown, Kalman filter, FIR and notch filters, Allan deviations and the live
Allan monitor, the simulator's trajectory) are compiled at their first call and cached
beside their sources (``cache=True``). On a fresh install that first call used to be inside
a running node: about 25 CPU s for the default pipeline's kernels, during which the node
falls behind its input, and in the test suite several processes that start together each
compiled the same kernels. ``make setup`` (and so ``make demo`` and ``make test``) runs this
once after installing the packages: a short flight of the paper's scenario through every
stage of the default pipeline, and a live and an offline Allan analysis, each on a few
seconds of data, so that every kernel is compiled with the argument types the stages use.
A kernel edited later is recompiled at its next call, as before.
"""

from __future__ import annotations

import logging
import sys
import time

import numpy as np


def warm_up() -> list[str]:
    """Run every kernel once; the names of the steps run."""
    from imuflow.allan.offline import analyse_arrays
    from imuflow.experiment.runner import warm_up_flight
    from imuflow.imu import ImuSamples
    from imuflow.stages import AllanMonitor, harness

    logging.getLogger("imuflow.ins.ekf").setLevel(logging.ERROR)   # its "aligned" event
    steps = []
    warm_up_flight()    # the experiment's flight: simulator, prefilter, de-noiser, INS, filter
    steps.append("flight")
    rng = np.random.default_rng(0)
    n, fs = 3000, 100.0
    t_ns = (np.arange(n) * 1e9 / fs).astype(np.int64)
    gyro, accel = rng.normal(0, 1e-3, (n, 3)), rng.normal(0, 1e-2, (n, 3)) + [0, 0, -9.8]
    analyse_arrays(t_ns, gyro, accel, fs)
    steps.append("allan offline")
    batch = ImuSamples(t_ns, gyro, accel, fs)
    harness.run(AllanMonitor, [("imu", batch)], {"update_interval_s": 10.0})
    steps.append("allan monitor")
    return steps


def main() -> int:
    t0 = time.process_time()
    try:
        steps = warm_up()
    except Exception as e:   # never fails a set-up: the kernels then compile at first use
        print(f"imuflow.cli.warmup: not all kernels compiled ahead ({type(e).__name__}: {e}); "
              "the rest compile at their first call", file=sys.stderr)
        return 0
    print(f"numba kernels compiled into their cache ({', '.join(steps)}; "
          f"{time.process_time() - t0:.0f} CPU s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The Allan monitor stage in-process (imuflow/stages/allan_monitor.py): the prior first, the
white noise it identifies against the closed form N = sigma / sqrt(fs), when it publishes."""

import json

import numpy as np
import pytest

from imuflow.imu import ImuSamples
from imuflow.stages import AllanMonitor, harness

RATE = 100.0


def static(seconds, sigma_g=1e-3, sigma_a=1e-2, seed=0, rate=RATE):
    n = int(seconds * rate)
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=np.int64) * int(1e9 / rate)
    a = rng.normal(0, sigma_a, (n, 3))
    a[:, 2] -= 9.80665
    return ImuSamples(t, rng.normal(0, sigma_g, (n, 3)), a, rate_hz=rate)


def batches(s, size=1000):
    return [("imu", s.with_samples(s.t_ns[k:k + size], s.x[k:k + size])) for k in range(0, len(s), size)]


def test_white_noise_is_identified_as_sigma_over_sqrt_fs():
    s = static(300.0)
    run = harness.run(AllanMonitor, batches(s), {"assume_static": True, "min_static_s": 60.0,
                                                 "update_interval_s": 50.0})
    models = run.outputs["model"]
    assert models and all(m["origin"] == "live" for m in models)
    last = models[-1]
    n = {a["axis"]: a["terms"]["N"]["value"] for a in last["axes"]}
    # white rate noise of std sigma sampled at fs: N = sigma / sqrt(fs) (IEEE Std 952, C.1)
    for axis in ("gyro_x", "gyro_y", "gyro_z"):
        assert n[axis] == pytest.approx(1e-3 / np.sqrt(RATE), rel=0.05)
    for axis in ("accel_x", "accel_y", "accel_z"):
        assert n[axis] == pytest.approx(1e-2 / np.sqrt(RATE), rel=0.05)
    # not before min_static_s of data
    assert models[0]["n_samples"] >= 60.0 * RATE


def test_the_prior_comes_first_and_stands_until_more_data_than_it_holds(tmp_path):
    prior = {"n_samples": 10**7, "fs_hz": RATE, "axes": []}
    path = tmp_path / "prior.json"
    path.write_text(json.dumps(prior))
    run = harness.run(AllanMonitor, batches(static(120.0)), {"prior": str(path), "assume_static": True})
    (model,) = run.outputs["model"]                  # 12,000 samples never outweigh 10^7
    assert model["origin"] == "prior" and model["n_samples"] == 10**7


def test_a_stream_without_a_rate_is_warned_about_once():
    s = static(10.0)
    s.rate_hz = 0.0
    run = harness.run(AllanMonitor, batches(s, 100))
    assert run.outputs["model"] == [] and len(run.report.warnings) == 1
    assert run.report.counters["batches_without_rate"] == 10

"""The Allan monitor stage in-process (imuflow/stages/allan_monitor.py): the prior first, the
white noise it identifies against the closed form N = sigma / sqrt(fs), when it publishes, and
live telemetry that states no rate: the rate from jittered time stamps at 10 and 50 Hz, and
the reason given once where the analysis is not meaningful (4 Hz, intervals too uneven)."""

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


def telemetry(seconds, rate, jitter=0.03, seed=1, sigma_g=1e-3, sigma_a=1e-2, gaps=((0.3, 12), (0.7, 30))):
    """A static IMU as live telemetry delivers it: no stated rate, each time stamp jittered by
    a normal ``jitter`` periods (1-sigma), and runs of samples lost (start fraction, count)."""
    s = static(seconds, sigma_g, sigma_a, seed, rate)
    rng = np.random.default_rng(seed + 100)
    t = s.t_ns + np.round(rng.normal(0, jitter * 1e9 / rate, len(s))).astype(np.int64)
    keep = np.ones(len(s), bool)
    for at, count in gaps:
        keep[int(at * len(s)):int(at * len(s)) + count] = False
    return ImuSamples(t[keep], s.gyro[keep], s.accel[keep], rate_hz=0.0, sensor_id="mavlink:1:RAW_IMU")


@pytest.mark.parametrize("rate, seconds", [(10.0, 900.0), (50.0, 300.0)])
def test_a_live_rate_is_taken_from_the_data_and_its_white_noise_identified(rate, seconds):
    s = telemetry(seconds, rate)
    run = harness.run(AllanMonitor, batches(s, int(rate / 2)),        # half-second batches
                      {"assume_static": True, "min_static_s": 60.0, "update_interval_s": 50.0})
    models = run.outputs["model"]
    assert models and not any("not meaningful" in w.message for w in run.report.warnings)
    info = run.report.info["rate"]
    assert info.startswith(f"{rate:.4g} Hz from the data") and "spread" in info, info
    n = {a["axis"]: a["terms"]["N"]["value"] for a in models[-1]["axes"]}
    # white rate noise of std sigma sampled at fs: N = sigma / sqrt(fs) (IEEE Std 952, C.1)
    for axis in ("gyro_x", "gyro_y", "gyro_z"):
        assert n[axis] == pytest.approx(1e-3 / np.sqrt(rate), rel=0.05), axis
    for axis in ("accel_x", "accel_y", "accel_z"):
        assert n[axis] == pytest.approx(1e-2 / np.sqrt(rate), rel=0.05), axis


def test_telemetry_at_4_hz_is_said_once_to_be_too_slow_and_publishes_nothing():
    s = telemetry(600.0, 4.0)
    run = harness.run(AllanMonitor, batches(s, 2), {"assume_static": True, "min_static_s": 60.0})
    assert run.outputs["model"] == []
    (w,) = run.report.warnings
    assert "not meaningful" in w.message and "at 4 Hz the cluster at tau = 1 s holds 4 samples" \
        in w.message and "needs at least 8" in w.message, w.message
    assert run.report.info["analysis"].startswith("not meaningful")
    assert run.report.counters["samples_not_analysed"] == len(s)
    assert "not meaningful" in run.report.info["summary"]


def test_intervals_spread_beyond_the_bound_are_said_once_to_break_the_analysis():
    s = telemetry(120.0, 50.0, jitter=0.3)     # intervals spread ~42 %: sqrt(2) x 0.3
    run = harness.run(AllanMonitor, batches(s, 25), {"assume_static": True})
    assert run.outputs["model"] == []
    (w,) = run.report.warnings
    assert "spread" in w.message and "above the 20 % bound" in w.message, w.message

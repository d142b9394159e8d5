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


class FitClock:
    """Wall time of a loaded machine: ``fit_s`` per snapshot of the stage's monitor, and the
    test adds each batch's own cost."""

    def __init__(self, fit_s):
        self.t, self.fit_s = 0.0, fit_s

    def __call__(self):
        return self.t

    def wrap(self, monitor):
        snapshot = monitor.snapshot

        def slow_snapshot(*a, **k):
            self.t += self.fit_s
            return snapshot(*a, **k)
        monitor.snapshot = slow_snapshot


def monitor_run(s, behind, share, fit_s=2.0, size=500, batch_s=1.0):
    """The stage over ``s`` with a fake wall clock; returns (stage, report, models, wall s)."""
    from imuflow.stages.allan_monitor import AllanMonitorParams
    from imuflow.stages.base import Report, stage_params

    clock, report = FitClock(fit_s), Report()
    params = stage_params(AllanMonitorParams, "allan_monitor",
                          {"assume_static": True, "min_static_s": 10.0, "update_interval_s": 5.0,
                           "max_fit_share": share})
    stage = AllanMonitor(params, report, clock=clock, behind=lambda: behind)
    models, wrapped = [], False
    for _, batch in batches(s, size):
        if not wrapped and stage.monitor is not None:
            clock.wrap(stage.monitor)                # built at the first batch (its rate)
            wrapped = True
        models.append(stage.process(batch))
        clock.t += batch_s                           # 5 s of data in 1 s: 5x real time
    final = stage.finish()
    return stage, report, [m for m in models if m is not None], final, clock.t


def test_a_monitor_behind_its_input_skips_fits_but_analyses_every_sample():
    s = static(100.0)                # 10,000 samples; batches of 5 s, each after the first
    due = 100 // 5 - 1               # with an update due (5 s after the first sample)
    keep, rk, models_keep, final_keep, _ = monitor_run(s, behind=False, share=0.25)
    late, rl, models_late, final_late, wall = monitor_run(s, behind=True, share=0.25)
    # keeping up (the harness, a real-time source): every update fitted, whatever it costs
    assert keep.fits == due and keep.monitor.skipped_updates == 0
    assert "updates_skipped" not in rk.counters
    assert len(models_keep) == due                   # min_static_s 10: from the first on
    # behind: fits of 2 s may take a quarter of the wall time (each begins 8 s or more after
    # the one before, and the first batch that far on brings one)
    assert late.fits + late.monitor.skipped_updates == due
    assert 0.25 * wall - 2.0 - 1.0 <= 2.0 * late.fits <= 0.25 * wall + 2.0, (late.fits, wall)
    assert late.fits < due / 4
    assert rl.counters["updates_skipped"] == late.monitor.skipped_updates
    # every sample analysed either way, and the model at the end is the same, from all of them
    assert rl.counters["samples_analysed"] == rk.counters["samples_analysed"] == len(s)
    assert late.monitor.static_samples == keep.monitor.static_samples == len(s)
    assert final_late["n_samples"] == final_keep["n_samples"] == len(s)
    n = {a["axis"]: a["terms"]["N"]["value"] for a in final_late["axes"]}
    ref = {a["axis"]: a["terms"]["N"]["value"] for a in final_keep["axes"]}
    assert n == ref
    assert n["gyro_x"] == pytest.approx(1e-3 / np.sqrt(RATE), rel=0.05)   # N = sigma / sqrt(fs)
    assert 0 < len(models_late) <= late.fits
    assert "update(s) skipped: fits kept to 25 % of the wall time" in rl.info["summary"]
    # max_fit_share 1: never skipped, even behind
    never, _, _, _, _ = monitor_run(static(30.0), behind=True, share=1.0)
    assert never.fits == 5 and never.monitor.skipped_updates == 0

"""The decimate stage in-process (imuflow/stages/decimate.py): against resample_poly with the
stage's taps at exact times, a gap, naive mode, and its param errors."""

import numpy as np
import pytest
from scipy import signal

from imuflow.imu import ImuSamples
from imuflow.stages import Decimate, ParamError, harness

RATE = 1000.0


def imu(n, rate=RATE, t0=0, seed=3):
    rng = np.random.default_rng(seed)
    t = t0 + np.round(np.arange(n) * 1e9 / rate).astype(np.int64)
    x = rng.normal(0, 0.01, (n, 6)) + np.sin(2 * np.pi * 3.0 * t / 1e9)[:, None]
    return ImuSamples(t, x[:, :3], x[:, 3:], rate_hz=rate, sensor_id="s", arrival_ns=t + 1)


def batches(s, size):
    return [("imu", s.take(slice(k, k + size))) for k in range(0, len(s), size)]


def joined(run):
    outs = run.outputs["imu"]
    return (np.concatenate([o.t_ns for o in outs]), np.concatenate([o.x for o in outs]),
            [o.arrival_ns for o in outs], outs)


@pytest.mark.parametrize("size", [1, 37, 1000, 5000])
def test_stream_equals_resample_poly_at_the_centre_sample_times(size):
    s = imu(5003)
    run = harness.run(Decimate, batches(s, size), {"rate_hz": 100.0})
    t, y, a, outs = joined(run)
    stage_taps = run.stage.design.taps
    ref = signal.resample_poly(s.x, 1, 10, window=stage_taps, padtype="edge", axis=0)
    assert y.shape == ref.shape and np.abs(y - ref).max() < 1e-12
    assert np.array_equal(t, s.t_ns[::10]) and np.array_equal(np.concatenate(a), s.arrival_ns[::10])
    assert all(o.rate_hz == 100.0 for o in outs)
    assert run.stage.design.stopband_hz == 50.0 and run.stage.design.meets_spec


def test_a_gap_flushes_and_restarts_each_segment_on_its_own_grid():
    a, b = imu(403), imu(500, t0=2_000_000_000, seed=4)
    s = ImuSamples(np.concatenate([a.t_ns, b.t_ns]), np.concatenate([a.gyro, b.gyro]),
                   np.concatenate([a.accel, b.accel]), rate_hz=RATE)
    run = harness.run(Decimate, batches(s, 64), {"rate_hz": 100.0})
    t, y, _, _ = joined(run)
    h = run.stage.design.taps
    ref = np.concatenate([signal.resample_poly(seg.x, 1, 10, window=h, padtype="edge", axis=0)
                          for seg in (a, b)])
    assert np.abs(y - ref).max() < 1e-12
    assert np.array_equal(t, np.concatenate([a.t_ns[::10], b.t_ns[::10]]))
    assert run.report.counters["decimator_resets"] == 1
    assert "gap" in run.report.warnings[0].message and run.report.warnings[0].t_ns == b.t_ns[0]


def test_naive_mode_outputs_every_mth_sample():
    s = imu(1000)
    run = harness.run(Decimate, batches(s, 33), {"rate_hz": 250.0, "mode": "naive"})
    t, y, _, _ = joined(run)
    assert np.array_equal(y, s.x[::4]) and np.array_equal(t, s.t_ns[::4])


@pytest.mark.parametrize("params, field", [
    ({"rate_hz": 100.0, "passband_hz": 50.0}, "passband_hz"),
    ({"rate_hz": 100.0, "passband_hz": 40.0, "stopband_hz": 65.0}, "stopband_hz"),
    ({"rate_hz": 2000.0}, "rate_hz"),
    ({"rate_hz": 100.0, "max_taps": 11}, "max_taps"),
])
def test_a_param_it_cannot_use_is_named(params, field):
    assert [f for f, _ in Decimate.check(params)] == [field]


def test_a_rate_that_is_not_a_multiple_is_warned():
    s = imu(300, rate=950.0)
    run = harness.run(Decimate, [("imu", s)], {"rate_hz": 100.0})
    assert "not a multiple" in run.report.warnings[0].message
    assert run.outputs["imu"][-1].rate_hz == 95.0

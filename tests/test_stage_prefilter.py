"""The prefilter stage in-process (imuflow/stages/prefilter.py): against scipy.signal.lfilter
with the steady initial state, batch boundaries, gaps, rates, and its param errors."""

import numpy as np
import pytest

from imuflow.imu import ImuSamples
from imuflow.stages import ParamError, Prefilter, harness

from test_dsp_services import close, fir_reference, hold

RATE = 100.0


def imu(n, rate=RATE, t0=0, seed=3, arrival=True):
    rng = np.random.default_rng(seed)
    t = t0 + np.round(np.arange(n) * 1e9 / rate).astype(np.int64)
    x = rng.normal(0, 0.01, (n, 6)) + np.sin(2 * np.pi * 2.0 * t / 1e9)[:, None]
    return ImuSamples(t, x[:, :3], x[:, 3:], rate_hz=rate, sensor_id="s",
                      arrival_ns=t + 1 if arrival else None)


def batches(s, size):
    return [("imu", s.with_samples(s.t_ns[k:k + size], s.x[k:k + size], s.arrival_ns[k:k + size]))
            for k in range(0, len(s), size)]


def joined(run):
    outs = run.outputs["imu"]
    return np.concatenate([o.t_ns for o in outs]), np.concatenate([o.x for o in outs])


def test_stream_of_batches_equals_lfilter_with_steady_state_at_true_times():
    s = imu(1000)
    run = harness.run(Prefilter, batches(s, 37))
    t, y = joined(run)
    taps, ref = fir_reference(s.x, RATE)
    d = (taps.size - 1) // 2
    # the first d outputs (timed before the first input: the steady-state assumption) are
    # dropped and counted; the rest is lfilter's output at the input times minus d samples
    assert len(y) == len(s) - d and run.report.counters["dropped_before_start"] == d
    close(y, ref[d:])
    assert np.array_equal(t, s.t_ns[d:] - d * 10_000_000) and t[0] == s.t_ns[0]
    assert f"{taps.size} taps" in run.report.info["summary"]
    assert f"first {d} outputs of each segment" in run.report.info["start"]
    # each output sample keeps the arrival time of the input sample it came from
    arrival = np.concatenate([o.arrival_ns for o in run.outputs["imu"]])
    assert np.array_equal(arrival, s.arrival_ns[d:])


def test_a_gap_restarts_the_filter_and_nan_is_held():
    a, b = imu(400), imu(400, t0=4_500_000_000, seed=4)
    x = np.concatenate([a.x, b.x])
    x[50, 1] = np.nan
    s = ImuSamples(np.concatenate([a.t_ns, b.t_ns]), x[:, :3], x[:, 3:], rate_hz=RATE)
    run = harness.run(Prefilter, [("imu", s)])
    t, y = joined(run)
    c = run.report.counters
    assert c["filter_resets"] == 1 and c["repaired_samples"] == 1
    assert "gap" in run.report.warnings[0].message and run.report.warnings[0].t_ns == b.t_ns[0]
    xh = hold(x)
    taps, ref_a = fir_reference(xh[:400], RATE)
    d = (taps.size - 1) // 2
    # each segment loses its first d outputs: none is timed before its segment's first input
    assert c["dropped_before_start"] == 2 * d and np.all(np.diff(t) > 0)
    assert t[400 - d] == b.t_ns[0]
    close(y[:400 - d], ref_a[d:])
    close(y[400 - d:], fir_reference(xh[400:], RATE)[1][d:])


def test_a_change_of_rate_redesigns_at_the_new_rate():
    a, b = imu(300), imu(600, rate=200.0, t0=3_000_000_000)
    run = harness.run(Prefilter, [("imu", a), ("imu", b)])
    assert "sample rate changed 100 -> 200 Hz" in run.report.warnings[0].message
    assert "at 200 Hz" in run.stage.design.describe()
    taps, ref = fir_reference(b.x, 200.0)
    close(run.outputs["imu"][-1].x, ref[(taps.size - 1) // 2:])


def test_a_stream_without_a_rate_is_designed_at_fs_hz():
    s = imu(300)
    s.rate_hz = 0.0
    run = harness.run(Prefilter, [("imu", s)], {"fs_hz": 50.0, "passband_hz": 5.0, "stopband_hz": 10.0})
    assert run.stage.rate == 50.0 and "at 50 Hz" in run.stage.design.describe()


@pytest.mark.parametrize("params, field", [
    ({"passband_hz": 10.0, "stopband_hz": 11.0, "attenuation_db": 80.0, "max_taps": 51}, "max_taps"),
    ({"passband_hz": 12.0, "stopband_hz": 8.0}, "stopband_hz"),
    ({"stopband_hz": 60.0}, "stopband_hz"),             # above Nyquist at fs_hz = 100
    ({"notch_hz": [75.0]}, "notch_hz"),
    ({"passband_hz": "ten"}, "passband_hz"),            # the manifest's type
])
def test_params_it_cannot_use_name_the_param(params, field):
    with pytest.raises(ParamError) as e:
        Prefilter.validate(params)
    assert e.value.field == field
    # `imuflow check` reports what the stage adds to the manifest's own checks
    problems = list(Prefilter.check(params))
    assert problems == ([] if field == "passband_hz" else [(field, e.value.message)])


def test_a_stream_wholly_in_the_passband_passes_unchanged():
    """A 4 Hz telemetry stream (Nyquist 2 Hz) under an 8 Hz passband: nothing to remove."""
    s = imu(200, rate=4.0)
    run = harness.run(Prefilter, batches(s, 7), {"passband_hz": 8.0, "stopband_hz": 16.0})
    t, x = joined(run)
    np.testing.assert_array_equal(t, s.t_ns)
    np.testing.assert_array_equal(x, s.x)
    assert run.report.info["design"].startswith("none: the stream's Nyquist frequency (2 Hz)")
    assert sum("wholly in the passband" in w.message for w in run.report.warnings) == 1

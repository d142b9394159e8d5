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


# -- dynamic notches ------------------------------------------------------------------------

SWEEP_S = 60.0


def swept_line(fs=1000.0, seconds=SWEEP_S):
    """Gyro with a line swept 80 -> 200 Hz (2 Hz/s, amplitude 0.2 rad/s) over white noise,
    accel at rest: the line's frequency per sample and the samples."""
    t = np.arange(int(seconds * fs)) / fs
    f = 80.0 + 120.0 * t / seconds
    line = 0.2 * np.sin(2 * np.pi * (80.0 * t + 60.0 * t ** 2 / seconds))
    x = np.random.default_rng(0).normal(0, 0.002, (t.size, 6))
    x[:, :3] += line[:, None]
    x[:, 5] += 9.81
    tn = np.round(t * 1e9).astype(np.int64)
    return f, ImuSamples(tn, x[:, :3], x[:, 3:], rate_hz=fs, sensor_id="s")


DYNAMIC = {"notch_mode": "dynamic", "passband_hz": 300.0, "stopband_hz": 400.0,
           "attenuation_db": 40.0, "fs_hz": 1000.0, "notch_q": 5.0, "notch_slew_hz_s": 20.0}


def track(run, f, feed, step=50):
    """Feed the sweep in batches (``feed(batch, a)`` gives the other inputs first); returns
    the centre error after each batch (Hz), and the line's attenuation in 1 s windows from
    5 s on (dB), the low-pass passing it (300/400 Hz) so that the notch alone acts on it."""
    s = run.x_in
    err = []
    for a in range(0, len(s), step):
        b = s.take(slice(a, a + step))
        feed(b, a)
        run.feed("imu", b)
        err.append(run.stage.dynamic.centre_hz[0] - f[min(a + step, len(f)) - 1])
    run.finish()
    out = run.outputs["imu"]
    t = np.concatenate([o.t_ns for o in out])
    y = np.concatenate([o.x for o in out])[:, 0]
    x = s.gyro[np.searchsorted(s.t_ns, t[0]):][:len(y), 0]
    att = [20 * np.log10(np.std(x[i:i + 1000]) / np.std(y[i:i + 1000]))
           for i in range(5000, len(y) - 1000, 1000)]
    return np.abs(np.array(err)), np.array(att)


def test_the_dynamic_notch_follows_the_rotor_speed_of_a_sweep():
    from imuflow.imu import RotorSpeed
    f, s = swept_line()
    run = harness.StageRun(Prefilter, DYNAMIC, wired={"imu", "rotor"})
    run.x_in = s
    err, att = track(run, f, lambda b, a: run.feed("rotor", RotorSpeed(b.t_ns, f[a:a + len(b)])))
    # settled from the first batch (0.05 s): within 0.01 Hz; down 38 dB (the noise floor)
    assert err[1:].max() < 2.0 and att.min() > 30.0
    assert run.report.counters["rotor_samples"] == len(s)


def test_the_dynamic_notch_follows_the_spectrum_peaks_of_a_sweep():
    # the spectrum stage's reports (512-sample segments, one at most every 0.1 s) drive it: the
    # first report comes at 0.5 s; from 1 s on within 2 Hz (measured 0.3 Hz) and the line is
    # down at least 30 dB (measured 34 dB) in every 1 s window from 5 s on
    from imuflow.stages import Spectrum
    f, s = swept_line()
    spec = Spectrum.from_params({"nperseg": 512, "overlap": 0.75, "n_average": 1,
                                 "report_s": 0.1, "fs_hz": 1000.0})
    run = harness.StageRun(Prefilter, DYNAMIC, wired={"imu", "peaks"})
    run.x_in = s

    def feed(b, a):
        for report in spec.process(b, budget_s=None).reports:
            run.feed("peaks", report.lines())

    err, att = track(run, f, feed)
    settled = np.arange(len(err)) * 0.05 >= 1.0
    assert err[settled].max() < 2.0 and att.min() > 30.0
    assert run.report.counters["peaks_reports"] > 400       # a new segment every 0.128 s


def test_fixed_mode_ignores_peaks_and_a_bad_notch_limit_is_named():
    from imuflow.dsp.spectrum import VibrationLines
    run = harness.StageRun(Prefilter, {}, wired={"imu", "peaks"})
    run.feed("peaks", VibrationLines(0, [0], [50.0], [1.0]))
    assert run.report.counters["peaks_ignored"] == 1
    assert [f for f, _ in Prefilter.check({"notch_mode": "dynamic", "notch_max_hz": 60.0})] \
        == ["notch_max_hz"]

def test_a_value_beyond_any_imu_range_is_held_and_counted_as_a_nan_is():
    # issue 17 finding 12: 1e30 (a damaged field) passed through and rang through the FIR
    s = imu(400)
    x = s.x.copy()
    x[50, 1] = 1e30
    x[60, 4] = -3e5                                        # 30,000 g
    bad = s.with_samples(s.t_ns, x, s.arrival_ns)
    nan = x.copy()
    nan[50, 1] = nan[60, 4] = np.nan
    run = harness.run(Prefilter, [("imu", bad)])
    ref = harness.run(Prefilter, [("imu", s.with_samples(s.t_ns, nan, s.arrival_ns))])
    c = run.report.counters
    assert c["out_of_range_values"] == 2 and c["repaired_samples"] == 2
    assert "beyond the IMU range" in run.report.warnings[0].message
    np.testing.assert_array_equal(joined(run)[1], joined(ref)[1])   # exactly as the NaNs
    taps, y = fir_reference(hold(nan), RATE)
    d = (taps.size - 1) // 2
    close(joined(run)[1], y[d:])


def test_a_burst_at_a_rate_it_cannot_design_for_passes_unfiltered_and_counted():
    # issue 17 finding 12: a 50 kHz burst (the design needs ~13,600 taps) ended the node
    a = imu(300)
    burst = imu(200, rate=50_000.0, t0=int(a.t_ns[-1]) + 20_000, seed=5)
    b = imu(300, t0=int(burst.t_ns[-1]) + 10_000_000, seed=6)
    run = harness.run(Prefilter, [("imu", a), ("imu", burst), ("imu", b)])
    c = run.report.counters
    assert c["unfiltered_samples"] == 200
    assert any("cannot design the low-pass at the stream's 50000 Hz" in w.message
               for w in run.report.warnings)
    t, y = joined(run)
    taps, _ = fir_reference(a.x, RATE)
    d = (taps.size - 1) // 2
    assert np.all(np.isin(burst.t_ns, t))                  # the burst, as it came
    np.testing.assert_array_equal(y[np.isin(t, burst.t_ns)], burst.x)
    assert len(t) == 300 + 200 + 300 - 2 * d   # each 100 Hz segment filtered: its first d dropped
    with pytest.raises(ParamError) as e:                   # at the configured rate: the params
        Prefilter.from_params({"fs_hz": 50_000.0}).process(burst)
    assert e.value.field == "max_taps"


@pytest.mark.parametrize("rate", [0.0, float("nan"), float("inf"), -100.0])
def test_a_batch_stating_no_usable_rate_is_filtered_at_fs_hz(rate):
    s = imu(400)
    odd = ImuSamples(s.t_ns, s.gyro, s.accel, rate_hz=rate)
    run = harness.run(Prefilter, [("imu", odd)])
    ref = harness.run(Prefilter, [("imu", s)])
    np.testing.assert_array_equal(joined(run)[1], joined(ref)[1])


def test_injected_time_jumps_restart_the_filter_and_never_end_it():
    # issue 17 finding 12: after injected time jumps (forward, back, repeated, beyond int64's
    # half range) the stage must restart and go on
    s = imu(1000)
    t = s.t_ns.copy()
    t[300:] += 10**15
    t[600:] -= 2 * 10**15
    t[700:720] = t[699]
    t[800] = 2**62
    jumped = ImuSamples(t, s.gyro, s.accel, rate_hz=RATE)
    run = harness.run(Prefilter, [("imu", jumped.take(slice(k, k + 100))) for k in range(0, 1000, 100)]
                      + [("imu", imu(200, rate=50_000.0, t0=int(t[-1]) + 10, seed=8))])
    c = run.report.counters
    assert c["filter_resets"] >= 4 and c["unfiltered_samples"] == 200
    out_t, y = joined(run)
    assert np.isfinite(y).all() and len(out_t) > 700

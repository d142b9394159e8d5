"""The FIR prefilter: meets its specification, has the stated delay, streams exactly."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import signal

from conftest import batch_bounds
from imuflow.dsp.lowpass import (DynamicNotch, StreamingFir, StreamingNotch, design_lowpass,
                                 design_notch, herrmann_numtaps, notch_sections)

SPECS = [  # fs, passband, stopband, ripple dB, attenuation dB
    (100.0, 10.0, 20.0, 0.1, 60.0),   # the default pipeline at the paper's 100 Hz
    (1000.0, 50.0, 80.0, 0.5, 80.0),
    (200.0, 30.0, 40.0, 1.0, 40.0),
]


def independent_measure(taps, fs, fp, fst):
    """Max deviation of |H| from 1 in the passband and max |H| in the stopband, from freqz
    on 20000 points per band (denser than the design's own check)."""
    _, hp = signal.freqz(taps, worN=np.linspace(0, fp, 20000), fs=fs)
    _, hs = signal.freqz(taps, worN=np.linspace(fst, fs / 2, 20000), fs=fs)
    return np.max(np.abs(np.abs(hp) - 1.0)), np.max(np.abs(hs))


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("method", ["remez", "firls"])
@pytest.mark.parametrize("phase", ["linear", "minimum"])
def test_design_meets_its_specification(spec, method, phase):
    fs, fp, fst, rdb, adb = spec
    d = design_lowpass(fs, fp, fst, rdb, adb, method=method, phase=phase)
    g = 10 ** (rdb / 20)
    dp = (g - 1) / (g + 1)           # peak-to-peak ripple rdb <=> |H| in [1 - dp, 1 + dp]
    ds = 10 ** (-adb / 20)
    dev, stop = independent_measure(d.taps, fs, fp, fst)
    assert dev <= dp * (1 + 1e-6)
    assert stop <= ds * (1 + 1e-6)
    # the report agrees with the independent measurement
    rep = d.report()
    assert rep["taps"] == d.taps.size
    assert rep["measured_ripple_db"] == pytest.approx(20 * math.log10((1 + dev) / (1 - dev)),
                                                      rel=1e-2, abs=1e-4)
    assert rep["measured_attenuation_db"] == pytest.approx(-20 * math.log10(stop), abs=0.05)
    assert rep["delay_ms"] == pytest.approx(d.delay_samples / fs * 1e3)
    assert d.meets_spec
    assert np.sum(d.taps) == pytest.approx(1.0, abs=1e-14)  # bias and gravity pass unscaled
    if phase == "linear":
        assert d.taps.size % 2 == 1


def test_remez_length_is_near_herrmann_estimate_and_minimal():
    fs, fp, fst, rdb, adb = SPECS[0]
    d = design_lowpass(fs, fp, fst, rdb, adb)
    est = herrmann_numtaps(fs, fp, fst, rdb, adb)
    assert abs(d.taps.size - est) <= 0.15 * est
    # two taps fewer cannot meet the spec (independent measurement)
    dp = (10 ** (rdb / 20) - 1) / (10 ** (rdb / 20) + 1)
    ds = 10 ** (-adb / 20)
    shorter = signal.remez(d.taps.size - 2, [0, fp, fst, fs / 2], [1, 0], weight=[1, dp / ds],
                           fs=fs, maxiter=100)
    dev, stop = independent_measure(shorter, fs, fp, fst)
    assert dev > dp or stop > ds


def test_linear_phase_delay_is_half_the_length_measured_on_an_impulse_and_noise():
    d = design_lowpass(100.0, 10.0, 20.0, 0.1, 60.0)
    n = d.taps.size
    D = (n - 1) // 2
    assert d.delay_samples == (n - 1) / 2
    # impulse: the response is symmetric about D (its centre of mass is at D)
    x = np.zeros(400)
    x[100] = 1.0
    y = signal.lfilter(d.taps, 1, x)
    k = np.arange(x.size)
    assert np.sum(k * y) / np.sum(y) == pytest.approx(100 + D, abs=1e-9)
    assert np.argmax(y) == 100 + D
    # band-limited noise comes out delayed by D: cross-correlation peaks at lag D
    rng = np.random.default_rng(0)
    u = signal.lfilter(*signal.butter(4, 5.0, fs=100.0), rng.standard_normal(5000))
    v = signal.lfilter(d.taps, 1, u)
    lags = np.arange(0, 3 * D)
    xc = [np.dot(u[1000:4000], v[1000 + L:4000 + L]) for L in lags]
    assert lags[int(np.argmax(xc))] == D
    # and matches the input shifted by D to within the passband ripple
    assert np.max(np.abs(v[1000 + D:4000 + D] - u[1000:4000])) < 0.02 * np.max(np.abs(u))


def test_minimum_phase_delay_is_the_dc_group_delay_and_smaller():
    lin = design_lowpass(100.0, 10.0, 20.0, 0.1, 60.0)
    mp = design_lowpass(100.0, 10.0, 20.0, 0.1, 60.0, phase="minimum")
    _, gd = signal.group_delay((mp.taps, [1.0]), w=[1e-4], fs=100.0)
    assert mp.delay_samples == pytest.approx(gd[0], rel=1e-4)
    assert mp.delay_samples < 0.5 * lin.delay_samples
    # a slow sine (0.3 Hz, deep in the passband) is delayed by that much
    t = np.arange(20000) / 100.0
    x = np.sin(2 * np.pi * 0.3 * t)
    y = signal.lfilter(mp.taps, 1, x)[5000:]
    tt = t[5000:]
    # least-squares phase of y: y = a sin(w t) + b cos(w t) = A sin(w (t - tau))
    w = 2 * np.pi * 0.3
    a, b = np.linalg.lstsq(np.c_[np.sin(w * tt), np.cos(w * tt)], y, rcond=None)[0]
    tau = -math.atan2(b, a) / w
    assert tau * 100.0 == pytest.approx(mp.delay_samples, abs=0.05)


def test_cap_that_prevents_the_spec_raises_or_warns():
    with pytest.raises(ValueError, match="max_taps=21"):
        design_lowpass(100.0, 10.0, 20.0, 0.1, 60.0, max_taps=21)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        d = design_lowpass(100.0, 10.0, 20.0, 0.1, 60.0, max_taps=21, on_cap="warn")
    assert any(issubclass(r.category, RuntimeWarning) for r in rec)
    assert d.taps.size == 21 and not d.meets_spec


@pytest.mark.parametrize("kw, match", [
    (dict(passband_hz=20.0, stopband_hz=10.0), "passband_hz < stopband_hz"),
    (dict(stopband_hz=60.0), "fs_hz/2"),
    (dict(method="butter"), "remez"),
    (dict(phase="zero"), "linear"),
    (dict(ripple_db=0.0), "ripple_db"),
])
def test_bad_specification_is_rejected_with_what_is_accepted(kw, match):
    args = dict(fs_hz=100.0, passband_hz=10.0, stopband_hz=20.0)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        design_lowpass(**args)


SHORT = design_lowpass(100.0, 10.0, 20.0, 0.1, 60.0)     # 31 taps: lfilter path
LONG = design_lowpass(1000.0, 10.0, 20.0, 0.1, 60.0)     # ~285 taps: FFT path for big batches


@settings(max_examples=30, deadline=None)
@given(sizes=st.lists(st.one_of(st.integers(0, 2), st.integers(0, 700)), max_size=12),
       long=st.booleans(), seed=st.integers(0, 2 ** 16))
def test_streaming_fir_equals_lfilter_on_the_whole_signal(sizes, long, seed):
    d = LONG if long else SHORT
    x = np.random.default_rng(seed).standard_normal((2000, 6))
    ref = signal.lfilter(d.taps, 1.0, x, axis=0)
    f = StreamingFir(d)
    ys = [f.process(x[a:b]) for a, b in batch_bounds(len(x), sizes)]
    assert all(y.shape == (b - a, 6) for y, (a, b) in zip(ys, batch_bounds(len(x), sizes)))
    np.testing.assert_allclose(np.concatenate(ys), ref, rtol=0, atol=1e-12)


def test_streaming_fir_one_sample_batches_and_empty_batches():
    x = np.random.default_rng(1).standard_normal((300, 3))
    ref = signal.lfilter(SHORT.taps, 1.0, x, axis=0)
    f = StreamingFir(SHORT)
    assert f.process(np.empty((0, 3))).shape == (0, 3)
    ys = []
    for i in range(300):
        ys.append(f.process(x[i:i + 1]))
        ys.append(f.process(np.empty((0, 3))))
    np.testing.assert_allclose(np.concatenate(ys), ref, rtol=0, atol=1e-12)
    f.reset()
    np.testing.assert_allclose(f.process(x), ref, rtol=0, atol=1e-12)
    # a 1-D stream stays 1-D
    g = StreamingFir(SHORT)
    np.testing.assert_allclose(np.concatenate([g.process(x[:100, 0]), g.process(x[100:, 0])]),
                               ref[:, 0], rtol=0, atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(sizes=st.lists(st.integers(0, 400), max_size=10), seed=st.integers(0, 2 ** 16))
def test_streaming_notch_equals_sosfilt_on_the_whole_signal(sizes, seed):
    sos = design_notch(100.0, [23.0, 37.0], q=8.0)
    x = np.random.default_rng(seed).standard_normal((1500, 6))
    ref = signal.sosfilt(sos, x, axis=0)
    f = StreamingNotch(sos, 100.0)
    y = np.concatenate([f.process(x[a:b]) for a, b in batch_bounds(len(x), sizes)])
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12)


def test_notch_removes_its_line_and_keeps_dc():
    fs, f0 = 200.0, 37.0
    sos = design_notch(fs, f0, q=10.0)
    t = np.arange(20000) / fs
    y = signal.sosfilt(sos, np.sin(2 * np.pi * f0 * t))
    assert np.max(np.abs(y[10000:])) < 0.01            # > 40 dB down at f0
    _, h = signal.sosfreqz(sos, worN=[0.0, 5.0], fs=fs)
    assert np.abs(h[0]) == pytest.approx(1.0, abs=1e-12)
    assert np.abs(h[1]) == pytest.approx(1.0, abs=0.01)
    with pytest.raises(ValueError, match="0, 100"):
        design_notch(fs, 150.0)


def test_nonfinite_samples_are_held_and_counted():
    rng = np.random.default_rng(5)
    x = rng.standard_normal((500, 6))
    x[10, 2] = np.nan
    x[11, 2] = np.inf
    x[200:205, 0] = -np.inf
    x[0, 4] = np.nan  # before any finite value: 0.0
    held = x.copy()
    for c in range(6):
        last = 0.0
        for i in range(500):
            if np.isfinite(held[i, c]):
                last = held[i, c]
            else:
                held[i, c] = last
    ref = signal.lfilter(SHORT.taps, 1.0, held, axis=0)
    f = StreamingFir(SHORT)
    y = np.concatenate([f.process(x[:11]), f.process(x[11:203]), f.process(x[203:])])
    assert np.all(np.isfinite(y))
    assert f.n_replaced == 8
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12)
    n = StreamingNotch(design_notch(100.0, 30.0), 100.0)
    assert np.all(np.isfinite(n.process(x)))
    assert n.n_replaced == 8


def test_streaming_rejects_a_change_of_channel_count():
    f = StreamingFir(SHORT)
    f.process(np.zeros((5, 6)))
    with pytest.raises(ValueError, match="6 channels"):
        f.process(np.zeros((5, 3)))


def test_steady_initial_state_removes_the_start_up_transient_of_gravity():
    x = 9.80665 + 0.01 * np.random.default_rng(8).standard_normal((400, 3))
    f = StreamingFir(SHORT, initial="steady")
    y = np.concatenate([f.process(x[:1]), f.process(x[1:250]), f.process(x[250:])])
    zi = signal.lfilter_zi(SHORT.taps, 1.0)[:, None] * x[0][None, :]
    ref, _ = signal.lfilter(SHORT.taps, 1.0, x, axis=0, zi=zi)
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12)
    # the output starts at the first sample (unity DC gain), not at 0 m/s^2 as the zero
    # state would, and stays within the noise (sigma 0.01) of gravity
    np.testing.assert_allclose(y[0], x[0], rtol=1e-12)
    assert np.max(np.abs(y - 9.80665)) < 0.06
    sos = design_notch(100.0, 30.0)
    n = StreamingNotch(sos, 100.0, initial="steady")
    ref = signal.sosfilt(sos, x, axis=0, zi=signal.sosfilt_zi(sos)[:, :, None] * x[0])[0]
    np.testing.assert_allclose(np.concatenate([n.process(x[:7]), n.process(x[7:])]), ref,
                               rtol=0, atol=1e-12)


def test_least_squares_design_equals_scipy_firls():
    from imuflow.dsp.lowpass import firls_lowpass

    for n, fp, fst, w in [(3, 0.1, 0.2, 1.0), (35, 0.1, 0.2, 33.0), (201, 0.01, 0.02, 1e3)]:
        ref = signal.firls(n, [0, fp, fst, 0.5], [1, 1, 0, 0], weight=[1, w], fs=1.0)
        np.testing.assert_allclose(firls_lowpass(n, fp, fst, w), ref, rtol=0, atol=1e-12)


# -- dynamic notches ------------------------------------------------------------------------

def _sweep(fs, seconds, f0=80.0, f1=200.0):
    """A line swept linearly from f0 to f1 Hz: its instantaneous frequency and the signal."""
    t = np.arange(int(seconds * fs)) / fs
    f = f0 + (f1 - f0) * t / seconds
    return f, np.sin(2 * np.pi * (f0 * t + (f1 - f0) * t ** 2 / (2 * seconds)))


def test_notch_sections_are_scipys_iirnotch():
    sos = notch_sections(1000.0, [50.0, 123.4, np.nan], [10.0, 3.0, 5.0])
    for row, (f0, q) in zip(sos, [(50.0, 10.0), (123.4, 3.0)]):
        b, a = signal.iirnotch(f0, q, fs=1000.0)
        np.testing.assert_allclose(row, np.concatenate([b, a]), rtol=0, atol=1e-15)
    assert np.array_equal(sos[2], [1, 0, 0, 1, 0, 0])


def test_dynamic_notch_at_a_fixed_target_is_the_fixed_notch():
    x = np.random.default_rng(2).normal(size=(3000, 2)) + [0.0, 9.81]
    dn = DynamicNotch(1000.0, 1, q=8.0, f_min_hz=20.0, f_max_hz=400.0, block=7)
    dn.queue_targets(np.full((3000, 1), 97.0))
    y = np.concatenate([dn.process(x[a:b]) for a, b in batch_bounds(3000, [1, 13, 500, 2486])])
    sos = design_notch(1000.0, 97.0, 8.0)
    ref, _ = signal.sosfilt(sos, x, axis=0, zi=signal.sosfilt_zi(sos)[:, :, None] * x[0])
    assert np.abs(y - ref).max() < 1e-12


def test_dynamic_notch_tracks_a_rotor_line_swept_from_80_to_200_hz():
    # the rotor speed as target (what source_sim/rotor gives): after 0.1 s the centre is within
    # 2 Hz of the line (measured 0.01 Hz) and the line is down at least 30 dB (measured > 55)
    fs = 1000.0
    f, line = _sweep(fs, 30.0)
    x = np.column_stack([line, 9.81 + 0.5 * line])
    dn = DynamicNotch(fs, 1, q=5.0, f_min_hz=50.0, f_max_hz=300.0, slew_hz_s=50.0, block=5)
    dn.queue_targets(f[:, None])
    ys, err = [], []
    for a in range(0, len(x), 100):
        ys.append(dn.process(x[a:a + 100]))
        err.append(abs(dn.centre_hz[0] - f[a + 99]))
    y = np.concatenate(ys)
    assert max(err[1:]) < 2.0
    win = np.arange(100, len(x) - 1000, 1000)   # 1 s windows from 0.1 s on
    att = [20 * np.log10(np.std(x[i:i + 1000, 0]) / np.std(y[i:i + 1000, 0])) for i in win]
    assert min(att) > 30.0
    assert abs(y[100:, 1].mean() - 9.81) < 1e-3      # the notch keeps DC (gravity)


def test_dynamic_notch_slew_and_frequency_limits():
    dn = DynamicNotch(1000.0, 2, f_min_hz=50.0, f_max_hz=300.0, slew_hz_s=[10.0, 20.0], block=10)
    dn.queue_targets(np.tile([100.0, 200.0], (10, 1)))
    dn.queue_targets(np.tile([150.0, 900.0], (1000, 1)))
    dn.process(np.zeros((10, 1)))
    assert np.array_equal(dn.centre_hz, [100.0, 200.0])     # a first target is taken at once
    dn.process(np.zeros((1000, 1)))                          # 1 s at 10 and 20 Hz/s
    np.testing.assert_allclose(dn.centre_hz, [110.0, 220.0], atol=1e-9)
    dn.process(np.zeros((20000, 1)))
    np.testing.assert_allclose(dn.centre_hz, [150.0, 300.0], atol=1e-9)  # clipped to f_max


def test_dynamic_notch_output_does_not_depend_on_the_batching():
    f, line = _sweep(1000.0, 3.0)
    x = np.column_stack([line, 9.81 + line])

    def run(bounds):
        dn = DynamicNotch(1000.0, 2, q=4.0, f_min_hz=50.0, f_max_hz=450.0, slew_hz_s=30.0, block=6)
        dn.queue_targets(np.column_stack([f, 2 * f]))
        return np.concatenate([dn.process(x[a:b]) for a, b in bounds])

    one = run([(0, len(x))])
    for sizes in ([1, 5, 7, 600, 1], [999, 1001, 3]):
        assert np.array_equal(run(batch_bounds(len(x), sizes)), one)

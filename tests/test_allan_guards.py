"""Bad input: NaN/Inf, gaps, varying rate, short records, constant signals, wrong units,
motion. Each gives a clear finding and a result; nothing crashes."""

import math

import numpy as np
import pytest

from imuflow.allan import analyse_arrays, analyse_stream
from imuflow.allan.guards import check_taus
from imuflow.units import DEG_PER_S, STANDARD_GRAVITY

FS = 100.0


def record(n=60_000, seed=0, gyro_n=5e-4, accel_n=5e-3):
    rng = np.random.default_rng(seed)
    t = (np.arange(n) * (1e9 / FS)).astype(np.int64)
    gyro = gyro_n * math.sqrt(FS) * rng.standard_normal((n, 3))
    accel = accel_n * math.sqrt(FS) * rng.standard_normal((n, 3)) + [0, 0, -STANDARD_GRAVITY]
    return t, gyro, accel


def codes(res):
    return {w["code"] for w in res.warnings}


def test_clean_record_has_no_findings():
    res = analyse_arrays(*record(), FS)
    assert codes(res) <= {"tau_too_long"}
    assert res.static is True
    assert all(ax.n.valid for ax in res.axes)


def test_nan_and_inf_split_the_record_and_are_reported():
    t, g, a = record()
    g[1000, 1] = np.nan
    a[30_000, 2] = np.inf
    res = analyse_arrays(t, g, a, FS)
    assert "nan_inf" in codes(res)
    msg = next(w["message"] for w in res.warnings if w["code"] == "nan_inf")
    assert "2 sample(s)" in msg and "t = 10 s" in msg
    assert res.segments == 3
    assert all(np.isfinite(ax.n.value) for ax in res.axes)
    ref = analyse_arrays(*record(), FS)
    # excluding two samples barely changes N
    for ax, rx in zip(res.axes, ref.axes):
        assert ax.n.value == pytest.approx(rx.n.value, rel=1e-2)


def test_time_gaps_split_the_record():
    t, g, a = record()
    t[20_000:] += 5_000_000_000      # 5 s hole
    res = analyse_arrays(t, g, a, FS)
    assert "time_gap" in codes(res)
    assert res.segments == 2
    w = next(w for w in res.warnings if w["code"] == "time_gap")
    assert "5.01 s" in w["message"]


def test_time_going_backwards_is_reported():
    t, g, a = record()
    t[30_000:] -= 2_000_000_000
    res = analyse_arrays(t, g, a, FS)
    assert "time_reversal" in codes(res)


def test_varying_sample_rate_is_reported():
    t, g, a = record()
    rng = np.random.default_rng(1)
    t = t + rng.integers(-2_000_000, 2_000_000, size=t.size)   # +-2 ms jitter on 10 ms
    t.sort()
    res = analyse_arrays(t, g, a, FS)
    assert "varying_rate" in codes(res)


def test_wrong_rate_given_is_reported():
    t, g, a = record()
    res = analyse_arrays(t, g, a, 200.0)
    assert "rate_mismatch" in codes(res) or "time_gap" in codes(res)


def test_record_shorter_than_three_clusters():
    """Fewer than 3 clusters of the smallest tau: an error finding, no crash, no model."""
    t, g, a = record(n=2)
    res = analyse_arrays(t, g, a, FS)
    assert any(w["severity"] == "error" for w in res.warnings)
    t, g, a = record(n=5)
    res = analyse_arrays(t, g, a, FS, taus=[0.02])
    assert "too_few_clusters" in codes(res)
    assert all(not ax.n.valid for ax in res.axes)


def test_long_taus_flagged_by_the_25_percent_rule():
    f, reliable = check_taus(9000, 1.0, np.array([1, 100, 1000, 2000]))
    assert reliable.tolist() == [True, True, True, False]
    assert "1/sqrt(2(N/n-1))" in f[0]["message"]


def test_constant_signal_is_an_error_for_that_axis():
    t, g, a = record()
    g[:, 0] = 0.01
    res = analyse_arrays(t, g, a, FS)
    w = [w for w in res.warnings if w["code"] == "constant_signal"]
    assert len(w) == 1 and w[0]["axis"] == "gyro_x"
    assert not res.axis("gyro_x").n.valid
    assert res.axis("gyro_y").n.valid


def test_all_constant_record_does_not_crash():
    n = 1000
    t = (np.arange(n) * 1e7).astype(np.int64)
    res = analyse_arrays(t, np.zeros((n, 3)), np.tile([0, 0, -9.8], (n, 1)), FS)
    assert sum(w["code"] == "constant_signal" for w in res.warnings) == 6
    res.to_json()


def test_deg_per_s_fed_as_rad_per_s_is_detected():
    t, g, a = record()
    res = analyse_arrays(t, g / DEG_PER_S, a, FS)     # numbers in deg/s
    assert "units_gyro" in codes(res)
    assert "deg/s" in next(w["message"] for w in res.warnings if w["code"] == "units_gyro")
    assert "units_gyro" not in codes(analyse_arrays(t, g, a, FS))


def test_accel_in_g_is_detected():
    t, g, a = record()
    res = analyse_arrays(t, g, a / STANDARD_GRAVITY, FS)
    assert "units_accel_g" in codes(res)


def test_motion_is_reported_not_static():
    t, g, a = record()
    g[10_000:40_000, 2] += 0.8       # turning
    res = analyse_arrays(t, g, a, FS)
    assert "not_static" in codes(res)
    assert res.static is False


def test_bad_shapes_are_refused_with_a_message():
    t, g, a = record(n=100)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        analyse_arrays(t, g[:, :2], a, FS)
    with pytest.raises(ValueError, match="fs_hz"):
        analyse_arrays(None, g, a)
    with pytest.raises(ValueError, match="empty"):
        analyse_stream(iter([]), FS)
    with pytest.raises(ValueError, match="tuple"):
        analyse_stream(iter([g]), FS)


def test_stream_with_all_bad_chunks_does_not_crash():
    t, g, a = record(n=500)
    g[:] = np.nan
    res = analyse_stream(iter([(t, g, a)]), FS)
    assert "nan_inf" in codes(res)
    res.to_json()


# ---------------------------------------------------------------------------------------
# records that are not the five-term model (issue 13 item 2): each fits inside the 95 %
# band of the measured ADEV at 90 % of the fitted taus, or is named

DEP_N = 360_000           # 1 h at 100 Hz
GYRO_N = 1e-3             # rad/sqrt(s)


def flicker_fft(n, B, rng):
    """Flicker of one-sided PSD B^2 / (pi f) by 1/f shaping of a white spectrum over twice
    the record (written here, independently of imuflow.allan.synth and imuflow.sim)."""
    L = 2 * n
    W = np.fft.rfft(rng.standard_normal((L, 3)), axis=0)
    f = np.fft.rfftfreq(L, 1.0 / FS)
    shape = np.zeros_like(f)
    shape[1:] = np.sqrt(B * B / (math.pi * f[1:]) * FS / 2.0)
    return np.fft.irfft(W * shape[:, None], n=L, axis=0)[:n]


def departure_record(seed, extra):
    """Gyro white + flicker + random walk plus ``extra(t_s, rng)`` (n, 3); accel white."""
    rng = np.random.default_rng(seed)
    n = DEP_N
    t_s = np.arange(n) / FS
    g = GYRO_N * math.sqrt(FS) * rng.standard_normal((n, 3))
    g += flicker_fft(n, 2e-4, rng)
    g += np.cumsum(5e-6 / math.sqrt(FS) * rng.standard_normal((n, 3)), axis=0)
    g += extra(t_s, rng)
    a = 5e-3 * math.sqrt(FS) * rng.standard_normal((n, 3)) + [0, 0, -STANDARD_GRAVITY]
    return (t_s * 1e9).astype(np.int64), g, a


def fits_or_is_named(ax):
    """Inside the 95 % band at >= 90 % of the fitted taus, or every other region named."""
    inside = ax.band["inside_fraction"]
    return inside >= 0.9 or (ax.band["regions"] and all(r["reason"] for r in ax.band["regions"]))


def test_flicker_by_1_over_f_shaping_fits_inside_the_95_percent_band():
    res = analyse_arrays(*departure_record(1, lambda t, rng: 0.0), FS)
    for name in ("gyro_x", "gyro_y", "gyro_z"):
        ax = res.axis(name)
        assert fits_or_is_named(ax), (name, ax.band)
        assert ax.agreement["N"]["agree"], ax.agreement["N"]
        assert ax.n.value == pytest.approx(GYRO_N, rel=0.02)
    assert not codes(res) & {"vibration_line", "bias_step", "drift_ramp"}


def test_temperature_ramp_is_named_a_drift_ramp_not_a_noise_term():
    """A warm-up drift as a linear rate ramp R = 2e-6 rad/s^2 (0.41 deg/s over the hour, as
    a MEMS gyro warming up): named "drift ramp" with its value per hour."""
    R = 2e-6
    res = analyse_arrays(*departure_record(2, lambda t, rng: R * t[:, None] * np.ones(3)), FS)
    ramps = [w for w in res.warnings if w["code"] == "drift_ramp"]
    assert {w["axis"] for w in ramps} == {"gyro_x", "gyro_y", "gyro_z"}
    for w in ramps:
        assert w["rate_ramp"] == pytest.approx(R, rel=0.3)
        assert "not a noise term" in w["message"] and "deg/h per h" in w["message"]
    for name in ("gyro_x", "gyro_y", "gyro_z"):
        assert fits_or_is_named(res.axis(name))


def test_quantized_rate_fits_or_is_named():
    """The rate rounded to an LSB of 1.5 x the per-sample noise (white-like rounding)."""
    lsb = 1.5 * GYRO_N * math.sqrt(FS)
    t, g, a = departure_record(3, lambda t, rng: 0.0)
    res = analyse_arrays(t, np.round(g / lsb) * lsb, a, FS)
    for name in ("gyro_x", "gyro_y", "gyro_z"):
        ax = res.axis(name)
        assert fits_or_is_named(ax), ax.band
        # rounding adds lsb^2 / 12 of white variance per sample (Widrow)
        n_q = math.sqrt(GYRO_N ** 2 + lsb ** 2 / 12.0 / FS)
        assert ax.n.value == pytest.approx(n_q, rel=0.03)


def test_vibration_line_in_a_static_record_is_named():
    """A 17 Hz line of 0.01 rad/s rms on every gyro axis: named with its frequency and
    amplitude, and the fit either follows the curve or names where it does not."""
    amp = 0.01 * math.sqrt(2.0)
    res = analyse_arrays(*departure_record(
        4, lambda t, rng: amp * np.sin(2 * math.pi * 17.0 * t)[:, None] * np.ones(3)), FS)
    lines = [w for w in res.warnings if w["code"] == "vibration_line"]
    assert {w["axis"] for w in lines} == {"gyro_x", "gyro_y", "gyro_z"}
    for w in lines:
        assert w["frequency_hz"] == pytest.approx(17.0, abs=0.2)
        assert w["rms"] == pytest.approx(0.01, rel=0.2)
        assert "not quantization" in w["message"]
    for name in ("gyro_x", "gyro_y", "gyro_z"):
        assert fits_or_is_named(res.axis(name))


def test_step_in_bias_is_named_not_folded_into_k():
    """A bias step of 0.005 rad/s at t = 1800 s: named with its size and time."""
    step = 0.005
    res = analyse_arrays(*departure_record(
        5, lambda t, rng: step * (t >= 1800.0)[:, None] * np.ones(3)), FS)
    steps = [w for w in res.warnings if w["code"] == "bias_step"]
    assert {w["axis"] for w in steps} == {"gyro_x", "gyro_y", "gyro_z"}
    for w in steps:
        assert w["step"] == pytest.approx(step, rel=0.1)
        assert w["t_s"] == pytest.approx(1800.0, abs=5.0)
    for name in ("gyro_x", "gyro_y", "gyro_z"):
        assert fits_or_is_named(res.axis(name))


@pytest.mark.parametrize("bump, small", [(0.01, True), (0.10, False)])
def test_a_misfit_says_how_large_it_is_and_names_a_ripple_as_one(bump, small):
    """A region outside the band is named by its size: on a long record (EDF 1e6, a band
    of +-0.2 %) a 1 % bump in the measured curve is a ripple the terms follow to about 1 %
    (as a Gauss-Markov bank's bias instability gives), not a signal that makes B or K
    unreadable; a 10 % bump is."""
    from imuflow.allan.guards import SMALL_MISFIT, check_model_band

    taus = 0.01 * 2.0 ** np.arange(12)
    model = 1e-3 / np.sqrt(taus)
    dev = model * (1.0 + bump * np.exp(-0.5 * np.log(taus / 0.16) ** 2))
    check, findings = check_model_band(taus, dev, model, np.full(taus.size, 1e6),
                                       np.ones(taus.size, bool), axis="gyro_x")
    assert len(check["regions"]) == 1 and len(findings) == 1
    region, text = check["regions"][0], findings[0]["message"]
    assert region["tau_min_s"] <= 0.16 <= region["tau_max_s"]
    assert (1.0 - region["ratio_min"] < SMALL_MISFIT) == small
    assert ("ripple of at most 0.99 %" in text) == small, text   # 1 - 1 / 1.01
    assert ("not to be read as B or K" in text) == (not small), text

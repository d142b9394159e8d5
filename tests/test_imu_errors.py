"""Tests of the streaming IMU error model (imuflow.sim.imu_errors) against closed forms and
references written here.

The Allan deviation reference (overlapping, from the cumulative sum) and the five-term fit are
written in this file, independent of imuflow.allan. Closed forms (IEEE Std 952-1997 Annex C;
Ma, Zheng & Wu 2007 Table 1): quantization sqrt(3) Q / tau, white N / sqrt(tau), bias
instability sqrt(2 ln2 / pi) B (flat), rate random walk K sqrt(tau / 3), ramp R tau / sqrt(2).
"""

import math

import numpy as np
import pytest
from scipy.optimize import nnls

from imuflow.sim.imu_errors import BLOCK_LEN, FLAG_CLIPPED, ImuErrorModel
from imuflow.sim.imu_params import ImuErrorParams, SensorErrors
from imuflow.sim.vibration import RandomVibration, Vibration, VibrationLine

DEG = math.pi / 180.0
G = 9.80665
FLICKER = math.sqrt(2.0 * math.log(2.0) / math.pi)   # 0.66428


def static_input(n, rate_hz=100.0):
    t = np.arange(n, dtype=np.int64) * int(round(1e9 / rate_hz))
    return t, np.zeros((n, 3)), np.zeros((n, 3))


# ---------------------------------------------------------------------------- Allan reference

def overlapping_avar(x, ms, stride_div=8):
    """Allan variance of the columns of x (n, k) at cluster sizes ms, averaged over columns.

    Overlapping estimator with cluster starts every max(1, m // stride_div) samples (fully
    overlapping for stride_div >= m; the stride only saves time, it does not bias).
    """
    c = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x - x.mean(axis=0), axis=0)])
    out = []
    for m in ms:
        s = max(1, m // stride_div)
        d = (c[2 * m::s] - 2.0 * c[m:-m:s] + c[:-2 * m:s]) / m
        out.append(0.5 * np.mean(d * d))
    return np.array(out)


def fit_allan(taus, avar, n_eff, dt):
    """Weighted NNLS of avar = c0/tau^2 + c1/tau + c2 + c3 tau; returns (c, standard errors).

    Per-point variance of the AVAR estimate from IEEE Std 952 (non-overlapping, conservative):
    var(AVAR)/AVAR^2 = 2 / (n/m - 1); weights iterated on the model values.
    """
    m = np.round(taus / dt)
    relvar = 2.0 / (n_eff / m - 1.0)
    a = np.stack([taus ** -2, taus ** -1, taus ** 0, taus ** 1], axis=1)
    model = avar
    for _ in range(3):
        sd = np.sqrt(relvar) * model
        c, _ = nnls(a / sd[:, None], avar / sd)
        model = a @ c
    sd = np.sqrt(relvar) * model
    cov = np.linalg.inv((a / sd[:, None] ** 2).T @ a)
    return c, np.sqrt(np.diag(cov))


def test_allan_identifies_q_n_b_k_from_7h_static_run():
    # The paper's static test: 7 h at 100 Hz (Ma, Zheng & Wu 2007, 3.2), its identified N, B, K,
    # plus a quantization Q that shows below 0.05 s. B flat over the whole fitted tau range so
    # the four-term model holds at every point of the fit.
    rate, n = 100.0, 7 * 3600 * 100
    dt = 1.0 / rate
    gq, gn, gb, gk = 0.0009 * DEG, 0.0325 * DEG, 0.024 * DEG, 0.0015 * DEG
    aq, an, ab = 0.0002, 0.0076, 0.00354
    tau_range = (0.01, 3000.0)
    params = ImuErrorParams(
        SensorErrors(quantization=gq, white_noise=gn, bias_instability=gb, random_walk=gk,
                     bias_instability_tau_s=tau_range),
        SensorErrors(quantization=aq, white_noise=an, bias_instability=ab, bias_instability_tau_s=tau_range))
    model = ImuErrorModel(params, rate, seed=7)
    gyro, accel, _ = model.apply(*static_input(n, rate))
    ripple = max(model.bias_instability_ripple.values())
    assert ripple < 0.01
    ms = 2 ** np.arange(0, 19)
    ms = ms[ms <= n // 10]
    taus = ms * dt
    for x, true in ((gyro, (gq, gn, gb, gk)), (accel, (aq, an, ab, 0.0))):
        c, se = fit_allan(taus, overlapping_avar(x, ms), 3 * n, dt)
        # parameters and their standard errors (delta method on sqrt)
        scale = np.array([1.0 / 3.0, 1.0, 1.0 / FLICKER ** 2, 3.0])
        est = np.sqrt(scale * c)
        for i, name in enumerate("QNBK"):
            if true[i] == 0:
                # no K in the accelerometer: the fit must find none beyond its 3-sigma bound
                assert est[i] <= math.sqrt(scale[i] * 3 * se[i]), name
                continue
            se_p = scale[i] * se[i] / (2.0 * est[i])
            if name == "K":
                # K rests on the few longest clusters, whose overlapping estimates are strongly
                # correlated for a random walk, so the fit's standard error is optimistic (about
                # half the scatter seen over seeds). Use the IEEE 952 error of the ADEV at the
                # longest cluster instead: 1/sqrt(2 (n/m - 1)), three axes.
                se_p = true[i] / math.sqrt(2.0 * (3 * n / ms[-1] - 1.0))
            tol = 3.0 * se_p + (ripple * true[i] if name == "B" else 0.0)
            assert abs(est[i] - true[i]) <= tol, (name, est[i] / true[i], se_p / true[i])


def test_bias_instability_adev_is_flat_over_its_range_in_simulation():
    # the paper preset's gyro B alone over its default range 1 s to 1000 s; 7 h at 10 Hz (the
    # design does not depend on the rate as long as tau_min >= 1/rate; 10 Hz keeps this fast)
    b = 0.024 * DEG
    params = ImuErrorParams(SensorErrors(bias_instability=b), SensorErrors())
    rate, n = 10.0, 7 * 3600 * 10
    gyro, _, _ = ImuErrorModel(params, rate, seed=3).apply(*static_input(n, rate))
    ms = np.array([10, 30, 100, 300, 1000, 3000, 10000])
    adev = np.sqrt(overlapping_avar(gyro, ms, stride_div=10 ** 9)) / (FLICKER * b)
    rel_err = 1.0 / np.sqrt(2.0 * (3 * n / ms - 1.0))      # IEEE 952 non-overlapping, three axes
    assert np.all(np.abs(adev - 1.0) < 3.0 * rel_err + 0.005), adev
    # and it falls off below the range with slope +1/2
    low = np.sqrt(overlapping_avar(gyro, [1, 3])) / (FLICKER * b)
    assert low[0] < 0.8 and low[0] < low[1] < adev[0]


def test_white_noise_and_random_walk_closed_forms():
    n_arw, k_rrw = 0.01, 0.002          # rad/sqrt(s), rad/s/sqrt(s)
    params = ImuErrorParams(SensorErrors(white_noise=n_arw), SensorErrors(random_walk=k_rrw))
    gyro, accel, _ = ImuErrorModel(params, 200.0, seed=11).apply(*static_input(400_000, 200.0))
    # white: per-sample standard deviation N sqrt(rate)
    assert gyro.std() == pytest.approx(n_arw * math.sqrt(200.0), rel=0.005)
    # random walk: increments of standard deviation K sqrt(dt), starting at zero
    inc = np.diff(accel, axis=0)
    assert inc.std() == pytest.approx(k_rrw * math.sqrt(1 / 200.0), rel=0.005)
    assert np.abs(accel[0]).max() < 5 * k_rrw * math.sqrt(1 / 200.0)


def test_white_noise_density_holds_at_1_khz():
    # the paper's gyro at 1 kHz: per-sample sigma N sqrt(1000); the same noise density
    p = ImuErrorParams.paper()
    gyro, accel, _ = ImuErrorModel(p, 1000.0, seed=2).apply(*static_input(100_000, 1000.0))
    tol = 3.3 / math.sqrt(2 * 3 * 100_000) + 0.002          # + the small B and K share
    assert gyro.std(axis=0).mean() / (0.0325 * DEG * math.sqrt(1000.0)) == pytest.approx(1.0, abs=tol)
    assert accel.std(axis=0).mean() / (0.0076 * math.sqrt(1000.0)) == pytest.approx(1.0, abs=tol)


def test_rate_ramp_is_r_times_time():
    r = np.array([1e-4, -2e-4, 3e-5])
    params = ImuErrorParams(SensorErrors(ramp=r), SensorErrors())
    t, z, _ = static_input(1000, 50.0)
    t = t + 123_456_789   # the ramp starts at the first sample
    gyro, _, _ = ImuErrorModel(params, 50.0, seed=0).apply(t, z, z)
    ts = (t - t[0]) * 1e-9
    np.testing.assert_allclose(gyro, ts[:, None] * r[None, :], rtol=1e-12, atol=1e-18)


# ---------------------------------------------------------------------------- streaming

def full_params():
    vib_g = Vibration(lines=(VibrationLine(70.0, [0.1, 0.0, 0.05], 0.3, (0.5, 0.25)),),
                      random=RandomVibration(((40.0, 1e-4), (180.0, 1e-4))))
    vib_a = Vibration(lines=(VibrationLine(23.0, 0.5),),
                      random=RandomVibration(((60.0, 0.02), (120.0, 0.05), (300.0, 0.01)), (1.0, 0.5, 2.0)))
    gyro = SensorErrors(quantization=1e-5, white_noise=0.001, bias_instability=1e-4, random_walk=1e-5,
                        ramp=1e-6, bias=0.01, turn_on_bias_sigma=0.005, scale_factor=0.001,
                        scale_factor_sigma=0.005, misalignment=[[0, 1e-3, 0], [0, 0, -2e-3], [5e-4, 0, 0]],
                        misalignment_sigma=1e-3, range=3.0, vibration=vib_g)
    accel = SensorErrors(quantization=1e-4, white_noise=0.01, bias_instability=1e-3, random_walk=1e-4,
                         turn_on_bias_sigma=0.02, scale_factor_sigma=0.002, misalignment_sigma=1e-3,
                         range=5 * G, vibration=vib_a)
    return ImuErrorParams(gyro, accel)


def test_chunked_output_equals_one_shot_bit_for_bit():
    params = full_params()
    n = 2 * BLOCK_LEN + 12345
    t = np.arange(n, dtype=np.int64) * 10_000_000
    rng = np.random.default_rng(0)
    gyro_true = rng.normal(0.0, 1.5, (n, 3))       # some samples beyond the 3 rad/s range
    accel_true = rng.normal(0.0, 20.0, (n, 3))
    whole = ImuErrorModel(params, 100.0, seed=42).apply(t, gyro_true, accel_true, return_bias=True)
    model = ImuErrorModel(params, 100.0, seed=42)
    parts, k = [], 0
    sizes = [1, 2, 7, BLOCK_LEN - 10, 9, 1, 8191, 8193, 50_000, 3]
    while k < n:
        m = sizes[len(parts) % len(sizes)]
        parts.append(model.apply(t[k:k + m], gyro_true[k:k + m], accel_true[k:k + m], return_bias=True))
        k += m
    for i in range(3):
        np.testing.assert_array_equal(whole[i], np.concatenate([p[i] for p in parts]))
    for s in ("gyro", "accel"):
        np.testing.assert_array_equal(whole[3][s], np.concatenate([p[3][s] for p in parts]))
    assert whole[2].any()       # clipping happened, so the flags were compared too


def test_same_seed_same_output_other_seed_differs():
    params = ImuErrorParams.paper()
    a = ImuErrorModel(params, 100.0, seed=5).apply(*static_input(3000))
    b = ImuErrorModel(params, 100.0, seed=5).apply(*static_input(3000))
    c = ImuErrorModel(params, 100.0, seed=6).apply(*static_input(3000))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.allclose(a[0], c[0])


def test_switching_one_term_leaves_the_others_unchanged():
    # each term draws from its own stream: white + random walk = white alone + random walk alone
    w = ImuErrorParams(SensorErrors(white_noise=0.01), SensorErrors())
    k = ImuErrorParams(SensorErrors(random_walk=0.001), SensorErrors())
    both = ImuErrorParams(SensorErrors(white_noise=0.01, random_walk=0.001), SensorErrors())
    x = [ImuErrorModel(p, 100.0, seed=9).apply(*static_input(5000))[0] for p in (w, k, both)]
    np.testing.assert_allclose(x[2], x[0] + x[1], rtol=0, atol=1e-15)


def test_ideal_model_is_the_identity():
    rng = np.random.default_rng(1)
    t = np.arange(1000, dtype=np.int64) * 1_000_000
    g, a = rng.normal(0, 10, (1000, 3)), rng.normal(0, 100, (1000, 3))
    gyro, accel, flags = ImuErrorModel(ImuErrorParams.ideal(), 1000.0, seed=0).apply(t, g, a)
    np.testing.assert_array_equal(gyro, g)
    np.testing.assert_array_equal(accel, a)
    assert not flags.any()


# ---------------------------------------------------------------------------- deterministic terms

def test_scale_factor_and_misalignment_apply_the_small_angle_matrix():
    sf = np.array([0.01, -0.002, 0.0005])
    mis = np.array([[0.0, 0.001, -0.002], [0.0005, 0.0, 0.003], [-0.001, 0.0015, 0.0]])
    params = ImuErrorParams(SensorErrors(scale_factor=sf, misalignment=mis, bias=[0.1, 0.2, 0.3]), SensorErrors())
    rng = np.random.default_rng(2)
    x = rng.normal(0, 1, (500, 3))
    t = np.arange(500, dtype=np.int64) * 10_000_000
    gyro, _, _ = ImuErrorModel(params, 100.0, seed=0).apply(t, x, np.zeros((500, 3)))
    expected = x @ (np.eye(3) + np.diag(sf) + mis).T + np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(gyro, expected, rtol=0, atol=1e-14)


def test_per_run_draws_have_the_configured_sigmas():
    # paper preset: turn-on bias 0.3 deg/s and 2 mg, scale factor 0.5 % and 0.2 % (1 sigma)
    params = ImuErrorParams.paper()
    runs = [ImuErrorModel(params, 100.0, seed=s).realization for s in range(300)]
    n = 300 * 3
    # 99.9 % interval of the sample standard deviation of n normal draws
    lo, hi = 1.0 - 3.3 / math.sqrt(2 * n), 1.0 + 3.3 / math.sqrt(2 * n)
    for key, sigma in (("gyro_bias", 0.3 * DEG), ("accel_bias", 2e-3 * G)):
        x = np.array([r[key] for r in runs]).ravel()
        assert lo < x.std() / sigma < hi
        assert abs(x.mean()) < 3.3 * sigma / math.sqrt(n)
    for key, sigma in (("gyro_matrix", 0.005), ("accel_matrix", 0.002)):
        d = np.array([np.diag(r[key]) - 1.0 for r in runs]).ravel()
        assert lo < d.std() / sigma < hi
        off = np.array([r[key] - np.diag(np.diag(r[key])) for r in runs])
        assert not off.any()       # the paper states no misalignment


def test_clipping_saturates_at_range_and_flags_those_samples():
    params = ImuErrorParams.paper()
    params = ImuErrorParams(params.gyro.replace(turn_on_bias_sigma=0.0, scale_factor_sigma=0.0, white_noise=0.0,
                                                bias_instability=0.0, random_walk=0.0),
                            params.accel.replace(turn_on_bias_sigma=0.0, scale_factor_sigma=0.0, white_noise=0.0,
                                                 bias_instability=0.0))
    n = 10
    t = np.arange(n, dtype=np.int64) * 10_000_000
    g = np.zeros((n, 3))
    a = np.zeros((n, 3))
    g[1, 0] = 250 * DEG
    g[2, 1] = -200 * DEG           # exactly at the limit counts as clipped
    g[3, 2] = 199.99 * DEG
    a[5, 2] = -6 * G
    a[6, 0] = 4.99 * G
    gyro, accel, flags = ImuErrorModel(params, 100.0, seed=0).apply(t, g, a)
    assert gyro[1, 0] == pytest.approx(200 * DEG, rel=1e-15)
    assert gyro[2, 1] == pytest.approx(-200 * DEG, rel=1e-15)
    assert accel[5, 2] == pytest.approx(-5 * G, rel=1e-15)
    assert gyro[3, 2] == pytest.approx(199.99 * DEG, rel=1e-15)
    expected = np.zeros(n, dtype=np.uint32)
    expected[[1, 2, 5]] = FLAG_CLIPPED
    np.testing.assert_array_equal(flags, expected)


def test_quantized_output_is_whole_lsb_increments_of_the_integral():
    q = 1e-4                         # rad; LSB = sqrt(12) q
    params = ImuErrorParams(SensorErrors(quantization=q, white_noise=0.01), SensorErrors())
    t, z, _ = static_input(20_000)
    gyro, _, _ = ImuErrorModel(params, 100.0, seed=4).apply(t, z + 0.3, z)
    counts = np.cumsum(gyro[:, 0]) * 0.01 / (math.sqrt(12.0) * q)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert gyro[:, 0].mean() == pytest.approx(0.3, abs=0.001)


def test_bad_inputs_are_refused_at_the_door():
    with pytest.raises(ValueError, match="tau_min"):
        ImuErrorModel(ImuErrorParams(SensorErrors(bias_instability=1.0, bias_instability_tau_s=(0.001, 10.0)),
                                     SensorErrors()), 100.0, 0)
    m = ImuErrorModel(ImuErrorParams.paper(), 100.0, 0)
    with pytest.raises(ValueError, match="shape"):
        m.apply(np.arange(3, dtype=np.int64), np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="integer"):
        m.apply(np.arange(3.0), np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="seed"):
        ImuErrorModel(ImuErrorParams.paper(), 100.0, -1)


@pytest.mark.parametrize("terms", [
    {"white_noise": 1e-3},
    {},
    {"white_noise": 1e-3, "random_walk": 1e-5},
    {"white_noise": 1e-3, "bias_instability": 1e-4},
    {"random_walk": 1e-5},
    {"white_noise": 1e-3, "quantization": 1e-4},
], ids=["white", "bias-only", "white+rw", "white+bi", "rw", "white+q"])
@pytest.mark.parametrize("constant", ["bias", "turn_on_bias_sigma"])
def test_the_samples_carry_the_bias_the_truth_reports(terms, constant):
    """Issue 13, item 5: a fixed or turn-on bias with white noise only (the commonest
    data-sheet model) was missing from the samples while the truth output reported it."""
    value = 7e-3
    e = SensorErrors(**terms, **{constant: value})
    model = ImuErrorModel(ImuErrorParams(gyro=e, accel=e), 100.0, seed=3)
    t, g0, a0 = static_input(60_000)
    g, a, _, bias = model.apply(t, g0, a0, return_bias=True)
    for name, meas in (("gyro", g), ("accel", a)):
        b = bias[name]
        assert np.all(b != 0), name                             # the truth states a bias ...
        # ... and the samples carry it: their mean error is the truth's mean bias, to within
        # the white noise's standard error (1e-3 * 10 / sqrt(600 s) = 4e-4 at most, per axis)
        assert np.allclose((meas - b).mean(axis=0), 0.0, atol=2e-3 if "random_walk" in terms
                           else 5e-4), (name, (meas - b).mean(axis=0), b.mean(axis=0))
        if constant == "bias":
            assert np.allclose(model.realization[f"{name}_bias"], value)

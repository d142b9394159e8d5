"""Noise-model sources: the data sheet and the Allan-to-filter mapping.

References: the paper's data sheet read in deg/sqrt(h), mg/sqrt(Hz), deg/s, mg (converted
here by hand); IEEE Std 952 coefficients: the flicker floor ``sqrt(2 ln 2 / pi) B``; the Allan
variance of a sampled Gauss-Markov process from its autocovariance (the simulator's exact
discrete form, :func:`imuflow.sim.bias_instability.gauss_markov_avar`, an independent
derivation) and by brute force from a simulated AR(1) record; the variance of the position
drift a bias change causes over an outage by quadrature of its autocovariance.
"""

import math

import numpy as np
import pytest

from imuflow.ins.imu_noise import ImuNoise
from imuflow.ins.noise import (GM_ALLAN_PEAK, GM_ALLAN_PEAK_AT, datasheet, flicker_components,
                               gauss_markov_allan_variance, noise_from_allan_model)
from imuflow.sim.bias_instability import gauss_markov_avar

FLOOR = math.sqrt(2 * math.log(2) / math.pi)   # flicker ADEV / B

AXES = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")


def model(values, valid=True):
    """An ``AllanResult.to_dict()``-shaped model: ``values`` {axis: {term: value}}."""
    return {"axes": [{"axis": ax, "terms": {t: {"name": t, "value": v, "valid": valid}
                                            for t, v in values.get(ax, {}).items()}}
                     for ax in AXES]}


def test_datasheet_model_reads_the_paper_sheet():
    nz = datasheet()
    np.testing.assert_allclose(nz.gyro_arw, 1.8 * math.pi / 180 / 60, rtol=1e-12)
    np.testing.assert_allclose(nz.accel_vrw, 0.3e-3 * 9.80665, rtol=1e-12)
    np.testing.assert_allclose(nz.gyro_bias_instability, 0.3 * math.pi / 180, rtol=1e-12)
    np.testing.assert_allclose(nz.accel_bias_init, 2e-3 * 9.80665, rtol=1e-12)
    np.testing.assert_array_equal(nz.gyro_bias_tau_s, 3600.0)
    assert datasheet(gyro_arw=1.0).gyro_arw[0] == 1.0


def test_allan_terms_map_to_white_noise_gauss_markov_sum_and_random_walk():
    terms = {ax: {"N": 1e-3, "B": 1e-4, "K": 1e-6} for ax in AXES[:3]}
    terms.update({ax: {"N": 2e-3, "B": 3e-3, "K": 4e-5} for ax in AXES[3:]})
    nz = noise_from_allan_model(model(terms), components=3, range_s=(1.0, 1000.0))
    np.testing.assert_allclose(nz.gyro_arw, 1e-3)
    np.testing.assert_allclose(nz.accel_vrw, 2e-3)
    np.testing.assert_allclose(nz.gyro_rrw, 1e-6)
    np.testing.assert_allclose(nz.accel_rw, 4e-5)
    tau, sig, _ = flicker_components(3, (1.0, 1000.0))
    # the slowest process in the bias states, the two faster ones as extra components
    np.testing.assert_allclose(nz.gyro_bias_instability, 1e-4 * sig[-1])
    np.testing.assert_allclose(nz.accel_bias_instability, 3e-3 * sig[-1])
    np.testing.assert_array_equal(nz.gyro_bias_tau_s, tau[-1])
    assert nz.gyro_bias_extra.shape == (2, 4) and nz.accel_bias_extra.shape == (2, 4)
    np.testing.assert_allclose(nz.gyro_bias_extra[:, 0], tau[:2])
    np.testing.assert_allclose(nz.gyro_bias_extra[:, 1:], 1e-4 * sig[:2, None] * np.ones(3))
    np.testing.assert_allclose(nz.accel_bias_extra[:, 1:], 3e-3 * sig[:2, None] * np.ones(3))


def test_gauss_markov_allan_variance_is_the_sampled_process_s_in_the_limit():
    # the exact discrete form (autocovariance phi^|k|) at a fine sampling tends to the
    # continuous closed form
    tau, dt = 10.0, 1e-3
    T = np.array([0.5, 5.0, 18.9, 100.0, 1000.0])
    np.testing.assert_allclose(gauss_markov_allan_variance(T, 2.0, tau),
                               4.0 * gauss_markov_avar(T / dt, dt, tau), rtol=2e-3)


def test_gauss_markov_allan_peak_is_0_617_sigma_not_0_4375():
    # the peak of the closed form, found on a fine grid: sqrt(2) x the 0.4375 once used here
    x = np.logspace(-1, 1, 200001)
    adev = np.sqrt(gauss_markov_allan_variance(x, 1.0, 1.0))
    assert GM_ALLAN_PEAK == pytest.approx(adev.max(), rel=1e-9)
    assert GM_ALLAN_PEAK == pytest.approx(0.6174, abs=1e-4)
    assert GM_ALLAN_PEAK / 0.4375 == pytest.approx(math.sqrt(2), rel=3e-3)
    assert GM_ALLAN_PEAK_AT == pytest.approx(x[adev.argmax()], rel=1e-4)


def test_gauss_markov_allan_peak_by_brute_force_on_a_simulated_record():
    # an AR(1) record of 1-sigma 1, tau 1 s at 100 Hz: its non-overlapping Allan deviation
    # at T = 1.89 s is the peak within its statistical scatter (about 1 % with 2e4 clusters)
    rng = np.random.default_rng(5)
    dt, tau, n = 0.01, 1.0, 4_000_000
    phi = math.exp(-dt / tau)
    from scipy.signal import lfilter
    x = lfilter([math.sqrt(1 - phi * phi)], [1, -phi], rng.standard_normal(n))
    m = 189
    means = x[: n // m * m].reshape(-1, m).mean(axis=1)
    adev = math.sqrt(0.5 * np.mean(np.diff(means) ** 2))
    assert adev == pytest.approx(GM_ALLAN_PEAK, rel=0.02)


@pytest.mark.parametrize("n, tol", [(3, 0.05), (4, 0.02)])
def test_gauss_markov_sum_holds_the_flicker_floor_from_1_to_1000_s(n, tol):
    tau, sig, ripple = flicker_components(n, (1.0, 1000.0))
    T = np.logspace(0, 3, 301)
    # the sum's Allan deviation, each process by the exact discrete form at 100 Hz
    adev = np.sqrt(sum(s * s * gauss_markov_avar(T / 0.01, 0.01, t) for t, s in zip(tau, sig)))
    assert np.max(np.abs(adev / FLOOR - 1)) < tol
    assert ripple < tol
    assert np.all(np.diff(tau) > 0)


def test_one_process_is_matched_at_its_peak_in_the_middle_of_the_range():
    tau, sig, ripple = flicker_components(1, (1.0, 1000.0))
    assert sig[0] * GM_ALLAN_PEAK == pytest.approx(FLOOR, rel=1e-9)
    assert tau[0] * GM_ALLAN_PEAK_AT == pytest.approx(math.sqrt(1000.0), rel=1e-9)
    assert ripple > 0.5           # one process cannot hold a floor over three decades


def _drift_var(T, comps, n=400):
    """Variance of the angle error int_0^T (b(r) - b(0)) dr ... through the position:
    g int_0^T (T - r)^2 / 2 (b(r) - b(0)) dr, for a sum of Gauss-Markov processes (tau, s),
    by quadrature of the increment covariance."""
    r = (np.arange(n) + 0.5) * T / n
    w = (T - r) ** 2 / 2 * T / n
    r1, r2 = np.meshgrid(r, r, indexing="ij")
    out = 0.0
    for tc, s in comps:
        c = s * s * (np.exp(-abs(r1 - r2) / tc) - np.exp(-r1 / tc) - np.exp(-r2 / tc) + 1)
        out += w @ c @ w
    return out


def test_outage_drift_of_the_sum_matches_finer_flicker_and_one_process_does_not():
    # reference: the simulator's flicker (2 processes per decade, flat within 1 %, over
    # 1-1000 s), against the filter's 3-process sum and the one-process rule, for a 30 s
    # outage from a known bias
    from imuflow.sim.bias_instability import fit_bias_instability

    tc, var, _ = fit_bias_instability(1.0, 1000.0, 0.01)
    ref = _drift_var(30.0, zip(tc, np.sqrt(var)))
    tau3, sig3, _ = flicker_components(3, (1.0, 1000.0))
    tau1, sig1, _ = flicker_components(1, (1.0, 1000.0))
    assert math.sqrt(_drift_var(30.0, zip(tau3, sig3)) / ref) == pytest.approx(1.0, abs=0.1)
    assert math.sqrt(_drift_var(30.0, zip(tau1, sig1)) / ref) < 0.8


@pytest.mark.parametrize("term", [{"value": None, "valid": True}, {"value": 5.0, "valid": False},
                                  {"value": math.nan}, None])
def test_a_term_not_identified_keeps_the_base_value(term):
    base = ImuNoise(gyro_arw=7e-4, gyro_rrw=(1e-6, 2e-6, 3e-6), gyro_bias_init=1e-3,
                    accel_bias_init=0.02, accel_scale_std=1e-3, gyro_bias_instability=5e-5)
    d = model({ax: {"N": 1e-3, "K": 9e-6} for ax in AXES})
    for ax in d["axes"]:
        if ax["axis"] == "gyro_y":
            if term is None:
                ax["terms"].pop("K")
            else:
                ax["terms"]["K"] = term
    nz = noise_from_allan_model(d, base)
    np.testing.assert_array_equal(nz.gyro_rrw, [9e-6, 2e-6, 9e-6])
    np.testing.assert_array_equal(nz.gyro_arw, 1e-3)
    # fields Allan variance does not describe stay as they were
    np.testing.assert_array_equal(nz.gyro_bias_instability, 5e-5)  # no B in the model
    np.testing.assert_array_equal(nz.gyro_bias_tau_s, base.gyro_bias_tau_s)
    assert nz.gyro_bias_extra.shape == (0, 4)
    np.testing.assert_array_equal(nz.gyro_bias_init, 1e-3)
    np.testing.assert_array_equal(nz.accel_bias_init, 0.02)
    np.testing.assert_array_equal(nz.accel_scale_std, 1e-3)


def test_axes_missing_from_the_model_keep_the_base():
    nz = noise_from_allan_model({"axes": [{"axis": "gyro_z", "terms": {"N": {"value": 1e-3}}}]},
                                ImuNoise(gyro_arw=5e-4))
    np.testing.assert_array_equal(nz.gyro_arw, [5e-4, 5e-4, 1e-3])


def test_model_message_and_json_give_the_same_noise():
    from imuflow.msg.allan import model_dict, model_fields
    from imuflow.v1 import allan_pb2

    terms = {ax: {t: {"name": t, "value": v, "lo": 0.5 * v, "hi": 2 * v, "unit": "",
                      "tau_min_s": 1.0, "tau_max_s": 10.0, "valid": t != "K"}
                  for t, v in zip("QNBKR", (1e-5, 1e-3, 1e-4, 1e-6, 0.0))} for ax in AXES}
    d = {"axes": [{"axis": ax, "tau_s": [1.0], "adev": [1.0], "adev_lo": [0.9],
                   "adev_hi": [1.1], "terms": terms[ax]} for ax in AXES]}
    msg = allan_pb2.AllanModel(**model_fields(d))
    base = datasheet()
    a = noise_from_allan_model(d, base)
    b = noise_from_allan_model(model_dict(msg), base)
    for name in ImuNoise.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.gyro_rrw, base.gyro_rrw)  # K not valid


def test_an_axis_without_b_keeps_its_base_process_and_gets_no_extra_sigma():
    base = ImuNoise(gyro_bias_instability=5e-5, gyro_bias_tau_s=3600.0)
    nz = noise_from_allan_model(model({"gyro_x": {"B": 1e-4}, "gyro_z": {"B": 2e-4}}), base)
    tau, sig, _ = flicker_components(3, (1.0, 1000.0))
    np.testing.assert_allclose(nz.gyro_bias_instability, [1e-4 * sig[-1], 5e-5, 2e-4 * sig[-1]])
    np.testing.assert_allclose(nz.gyro_bias_tau_s, [tau[-1], 3600.0, tau[-1]])
    np.testing.assert_allclose(nz.gyro_bias_extra[:, 2], 0.0)


def test_a_bias_instability_identified_as_zero_is_a_constant_bias():
    base = datasheet()
    nz = noise_from_allan_model(model({ax: {"N": 1e-3, "B": 0.0} for ax in AXES}), base)
    np.testing.assert_array_equal(nz.gyro_bias_instability, 0.0)
    np.testing.assert_array_equal(nz.gyro_bias_tau_s, math.inf)
    np.testing.assert_array_equal(nz.accel_bias_tau_s, math.inf)
    assert nz.gyro_bias_extra.shape == (0, 4) and nz.accel_bias_extra.shape == (0, 4)
    np.testing.assert_array_equal(nz.gyro_bias_init, base.gyro_bias_init)   # the turn-on stays

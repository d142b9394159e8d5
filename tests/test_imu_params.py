"""IMU error parameters (imuflow.sim.imu_params): the paper's preset in SI, the YAML form in
user units, and the checks at the door."""

import math

import numpy as np
import pytest

from imuflow.sim.imu_params import ImuErrorParams, SensorErrors

DEG = math.pi / 180.0
G = 9.80665


def test_paper_preset_holds_the_papers_numbers_in_si():
    p = ImuErrorParams.paper()
    np.testing.assert_allclose(p.gyro.white_noise, 0.0325 * DEG)
    np.testing.assert_allclose(p.gyro.bias_instability, 0.024 * DEG)
    np.testing.assert_allclose(p.gyro.random_walk, 0.0015 * DEG)
    np.testing.assert_allclose(p.accel.white_noise, 0.0076)
    np.testing.assert_allclose(p.accel.bias_instability, 0.00354)
    np.testing.assert_allclose(p.gyro.range, 200 * DEG)
    np.testing.assert_allclose(p.accel.range, 5 * G)
    np.testing.assert_allclose(p.gyro.turn_on_bias_sigma, 0.3 * DEG)
    np.testing.assert_allclose(p.accel.turn_on_bias_sigma, 2e-3 * G)
    np.testing.assert_allclose(p.gyro.scale_factor_sigma, 0.005)
    np.testing.assert_allclose(p.accel.scale_factor_sigma, 0.002)


def test_yaml_in_user_units_gives_the_si_parameters():
    d = {"gyro": {"arw_deg_per_sqrt_h": 0.0325 * 60, "bias_instability_deg_per_h": 0.024 * 3600,
                  "rrw_deg_per_s_per_sqrt_s": 0.0015, "range_deg_per_s": 200, "turn_on_bias_sigma_deg_per_s": 0.3,
                  "scale_factor_sigma_percent": 0.5, "misalignment_sigma_mrad": [1, 2, 3],
                  "vibration": {"lines": [{"freq_hz": 70, "amplitude_deg_per_s": 1.0, "phase_deg": 90,
                                           "harmonics": [0.5]}]}},
         "accel": {"vrw_m_per_s_per_sqrt_s": 0.0076, "bias_instability_mg": 0.00354 / G * 1000,
                   "range_g": 5, "turn_on_bias_sigma_mg": 2, "scale_factor_sigma_ppm": 2000,
                   "vibration": {"random": {"psd_g2_per_hz": [[20, 0.01], [200, 0.01]], "axes": [1, 1, 0.5]}}}}
    p = ImuErrorParams.from_dict(d)
    ref = ImuErrorParams.paper()
    for f in ("white_noise", "bias_instability", "random_walk", "range", "turn_on_bias_sigma", "scale_factor_sigma"):
        np.testing.assert_allclose(getattr(p.gyro, f), getattr(ref.gyro, f), rtol=1e-12, err_msg=f)
        np.testing.assert_allclose(getattr(p.accel, f), getattr(ref.accel, f), rtol=1e-12, err_msg=f)
    np.testing.assert_allclose(p.gyro.misalignment_sigma, [1e-3, 2e-3, 3e-3])
    line = p.gyro.vibration.lines[0]
    assert line.freq_hz == 70 and line.phase_rad == pytest.approx(math.pi / 2) and line.harmonics == (0.5,)
    np.testing.assert_allclose(line.amplitude, DEG)
    assert p.accel.vibration.random.psd[0][1] == pytest.approx(0.01 * G * G)
    # round trip through the canonical user-unit keys
    back = ImuErrorParams.from_dict(p.to_dict())
    np.testing.assert_allclose(back.gyro.white_noise, p.gyro.white_noise, rtol=1e-12)
    np.testing.assert_allclose(back.accel.vibration.random.axes, [1, 1, 0.5])
    # a base preset with overrides
    q = ImuErrorParams.from_dict({"base": "paper", "gyro": {"range_deg_per_s": 2000}})
    np.testing.assert_allclose(q.gyro.range, 2000 * DEG)
    np.testing.assert_allclose(q.gyro.white_noise, ref.gyro.white_noise)


def test_unknown_yaml_key_is_rejected_with_the_accepted_list():
    with pytest.raises(ValueError) as e:
        ImuErrorParams.from_dict({"gyro": {"arw_deg_per_sqrt_hr": 0.1}})
    msg = str(e.value)
    assert "arw_deg_per_sqrt_hr" in msg and "accepted keys" in msg
    assert "arw_deg_per_sqrt_h" in msg and "bias_instability_deg_per_h" in msg and "range_deg_per_s" in msg
    with pytest.raises(ValueError, match="accepted keys: base, gyro, accel"):
        ImuErrorParams.from_dict({"gyros": {}})
    with pytest.raises(ValueError, match="amplitude_g"):
        ImuErrorParams.from_dict({"accel": {"vibration": {"lines": [{"freq_hz": 5, "amp": 1}]}}})
    with pytest.raises(ValueError, match="only one of"):
        ImuErrorParams.from_dict({"gyro": {"arw_deg_per_sqrt_h": 0.1, "arw_deg_per_sqrt_s": 0.1}})


def test_bad_parameters_are_refused_at_the_door():
    with pytest.raises(ValueError, match="3 numbers"):
        SensorErrors(white_noise=[1, 2])
    with pytest.raises(ValueError, match="zero diagonal"):
        SensorErrors(misalignment=np.eye(3))

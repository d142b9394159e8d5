"""Noise-model sources: the data sheet and the Allan-to-filter mapping.

References: the paper's data sheet read in deg/sqrt(h), mg/sqrt(Hz), deg/s, mg (converted
here by hand); IEEE Std 952 coefficients: the flicker floor ``sqrt(2 ln 2 / pi) B`` and the
mapping's stated Gauss-Markov peak ``0.4375 sigma``.
"""

import math

import numpy as np
import pytest

from imuflow.ins.imu_noise import ImuNoise
from imuflow.ins.noise import datasheet, noise_from_allan_model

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


def test_allan_terms_map_to_white_noise_gauss_markov_and_random_walk():
    terms = {ax: {"N": 1e-3, "B": 1e-4, "K": 1e-6} for ax in AXES[:3]}
    terms.update({ax: {"N": 2e-3, "B": 3e-3, "K": 4e-5} for ax in AXES[3:]})
    nz = noise_from_allan_model(model(terms), tau_s=100.0)
    np.testing.assert_allclose(nz.gyro_arw, 1e-3)
    np.testing.assert_allclose(nz.accel_vrw, 2e-3)
    np.testing.assert_allclose(nz.gyro_rrw, 1e-6)
    np.testing.assert_allclose(nz.accel_rw, 4e-5)
    # GM sigma whose stated Allan peak (0.4375 sigma) equals the flicker floor (0.6643 B)
    np.testing.assert_allclose(nz.gyro_bias_instability, 1e-4 * 0.6643 / 0.4375, rtol=1e-4)
    np.testing.assert_allclose(nz.accel_bias_instability, 3e-3 * 0.6643 / 0.4375, rtol=1e-4)
    np.testing.assert_array_equal(nz.gyro_bias_tau_s, 100.0)
    np.testing.assert_array_equal(nz.accel_bias_tau_s, 100.0)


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
    nz = noise_from_allan_model(d, base, tau_s=30.0)
    np.testing.assert_array_equal(nz.gyro_rrw, [9e-6, 2e-6, 9e-6])
    np.testing.assert_array_equal(nz.gyro_arw, 1e-3)
    # fields Allan variance does not describe stay as they were
    np.testing.assert_array_equal(nz.gyro_bias_instability, 5e-5)  # no B in the model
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
    a = noise_from_allan_model(d, base, 300.0)
    b = noise_from_allan_model(model_dict(msg), base, 300.0)
    for name in ImuNoise.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.gyro_rrw, base.gyro_rrw)  # K not valid

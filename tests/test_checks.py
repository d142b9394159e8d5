"""The simulator's parameter checks (imuflow.sim.checks): per-axis triples and YAML key sets."""

import math

import numpy as np
import pytest

from imuflow.sim.checks import axis3, check_keys


def test_one_number_is_the_same_on_all_three_axes():
    np.testing.assert_array_equal(axis3(0.5, "white_noise"), [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(axis3([1, 2, 3], "white_noise"), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(axis3(-1.0, "bias", nonneg=False), [-1.0, -1.0, -1.0])
    assert np.all(np.isinf(axis3(math.inf, "range", allow_inf=True)))


@pytest.mark.parametrize("value, kw, match", [([1, 2], {}, "a number or a list of 3 numbers"),
                                              (-1.0, {}, ">= 0 on every axis"),
                                              (math.nan, dict(nonneg=False), "a number on every axis"),
                                              (math.inf, {}, ">= 0 on every axis"),
                                              (math.nan, dict(allow_inf=True), ">= 0 on every axis")])
def test_a_bad_triple_is_refused_naming_the_field(value, kw, match):
    with pytest.raises(ValueError, match=match) as e:
        axis3(value, "gyro white_noise", **kw)
    assert str(e.value).startswith("gyro white_noise must be")


def test_unknown_keys_are_refused_with_the_section_and_the_accepted_keys():
    check_keys({"rate_hz": 1.0}, ("base", "rate_hz"), "gnss")
    with pytest.raises(ValueError, match=r"unknown key\(s\) 'rate' in gnss; accepted keys: base, rate_hz"):
        check_keys({"rate": 1.0}, ("base", "rate_hz"), "gnss")
    with pytest.raises(ValueError, match="gnss must be a mapping with keys base, rate_hz"):
        check_keys([1], ("base", "rate_hz"), "gnss")

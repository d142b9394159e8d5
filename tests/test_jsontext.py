"""Strict JSON (imuflow/jsontext.py): what the standard library's strict mode accepts, read
back by it, and the examples in the docstrings."""

import doctest
import json
import math

import numpy as np

import imuflow.jsontext
from imuflow.jsontext import clean


def test_examples_in_the_docstrings_run():
    result = doctest.testmod(imuflow.jsontext)
    assert result.attempted >= 2 and result.failed == 0


def test_nan_and_infinity_become_null_and_strict_json_takes_the_rest():
    value = {"rms_ned": (1.25, math.nan, -math.inf), "nees": np.float32(5.5),
             "arr": np.array([1.0, np.nan]), 3: [np.int16(-2), None, "text", np.bool_(False)]}
    with_nan = json.dumps(value, default=lambda a: a.tolist())
    assert "NaN" in with_nan and "Infinity" in with_nan      # what Python writes by default
    text = json.dumps(clean(value), allow_nan=False)         # raises on any NaN left
    assert json.loads(text) == {"rms_ned": [1.25, None, None], "nees": 5.5, "arr": [1.0, None],
                                "3": [-2, None, "text", False]}

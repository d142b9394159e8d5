"""The NaN/Inf hold of the streaming stages: each non-finite value takes the last finite value
of its channel, across batches, and is counted."""

import numpy as np

from imuflow.dsp.repair import hold_nonfinite


def test_nonfinite_values_take_the_last_finite_value_of_their_channel_across_batches():
    nan, inf = np.nan, np.inf
    x = np.array([[nan, 1.0],
                  [2.0, inf],
                  [-inf, 3.0],
                  [nan, nan]])
    y, last, n = hold_nonfinite(x[:2], np.zeros(2))
    np.testing.assert_array_equal(y, [[0.0, 1.0], [2.0, 1.0]])   # 0.0 before any finite one
    np.testing.assert_array_equal(last, [2.0, 1.0])
    assert n == 2
    y, last, n = hold_nonfinite(x[2:], last)
    np.testing.assert_array_equal(y, [[2.0, 3.0], [2.0, 3.0]])
    np.testing.assert_array_equal(last, [2.0, 3.0])
    assert n == 3


def test_a_clean_batch_is_returned_as_is_and_an_empty_one_keeps_the_last_values():
    x = np.arange(6.0).reshape(3, 2)
    y, last, n = hold_nonfinite(x, np.full(2, 7.0))
    assert y is x and n == 0
    np.testing.assert_array_equal(last, [4.0, 5.0])
    y, last2, n = hold_nonfinite(np.empty((0, 2)), last)
    assert y.shape == (0, 2) and n == 0 and last2 is last

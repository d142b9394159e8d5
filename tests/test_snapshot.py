"""imuflow.ins.snapshot: the extra process noise of a snapshot IMU stream, against a Monte
Carlo of the integration error of a held sample over a random-walk signal, and independent of
how the stream is cut into batches."""

import numpy as np
import pytest

from imuflow.ins.snapshot import SnapshotNoise


def test_the_held_sample_error_of_a_random_walk_has_variance_s2_dt2_over_3():
    """The model behind the density: integrate a finely sampled random walk exactly and with
    the sample at the end of each interval held; the error variance per interval is
    s^2 dt^2 / 3 with s^2 the variance of the sample-to-sample difference."""
    rng = np.random.default_rng(1)
    dt, fine, n = 0.25, 500, 4000
    h = dt / fine
    x = np.cumsum(rng.normal(0.0, 0.1 * np.sqrt(h), (n, fine)), axis=1)   # q = 0.01 /s
    x += np.cumsum(np.concatenate([[0.0], x[:-1, -1]]))[:, None]        # continuous across
    exact = x.sum(axis=1) * h
    held = x[:, -1] * dt
    s2 = np.var(np.diff(x[:, -1]))
    assert np.var(exact - held) == pytest.approx(s2 * dt ** 2 / 3, rel=0.08)


def test_the_estimate_is_s_sqrt_dt_over_3_per_axis():
    rng = np.random.default_rng(2)
    rate, n = 4.0, 400
    t = (np.arange(n) * 1e9 / rate).astype(np.int64)
    s_g, s_a = np.array([0.1, 0.02, 0.05]), np.array([1.0, 0.3, 0.5])
    g = np.cumsum(rng.normal(0.0, s_g, (n, 3)), axis=0)
    a = np.cumsum(rng.normal(0.0, s_a, (n, 3)), axis=0)
    sn = SnapshotNoise(window_s=1000.0)
    est = sn.update(t, g, a)
    r, gyro, accel = est[-1][1:]
    assert r == pytest.approx(rate)
    np.testing.assert_allclose(gyro, s_g * np.sqrt(0.25 / 3), rtol=0.12)
    np.testing.assert_allclose(accel, s_a * np.sqrt(0.25 / 3), rtol=0.12)


def test_estimates_do_not_depend_on_the_batches_and_leave_out_gaps():
    rng = np.random.default_rng(3)
    t = (np.arange(200) * 0.25e9).astype(np.int64)
    t[100:] += 4_000_000_000                               # a 4 s dropout
    g, a = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    whole = SnapshotNoise().update(t, g, a)
    sn = SnapshotNoise()
    one_by_one = [e for i in range(200) for e in sn.update(t[i:i + 1], g[i:i + 1], a[i:i + 1])]
    assert [e[0] for e in whole] == [e[0] for e in one_by_one]
    for x, y in zip(whole, one_by_one):
        np.testing.assert_array_equal(x[2], y[2])
        np.testing.assert_array_equal(x[3], y[3])
    # the dropout's interval is no sample-to-sample difference: white noise of unit variance
    # gives s^2 = 2 whatever the gap
    np.testing.assert_allclose(whole[-1][2], np.sqrt(2 * 0.25 / 3), rtol=0.35)

"""Offline analysis: chunked stream equals arrays, progress, and the paper's Tables 3/4."""

import math

import numpy as np
import pytest

from imuflow.allan import analyse_arrays, analyse_stream, paper_tables
from imuflow.units import DEG, STANDARD_GRAVITY


def simulate(n, fs, rng, Q=0.0, N=0.0, B=0.0, K=0.0):
    """White N, flicker B (1/f spectral shaping over twice the record), random walk K,
    white angle Q: independent of imuflow.allan.synth."""
    dt = 1.0 / fs
    y = N * math.sqrt(fs) * rng.standard_normal(n)
    if Q:
        y += np.diff(Q * rng.standard_normal(n + 1)) / dt
    if B:
        L = 2 * n
        W = np.fft.rfft(rng.standard_normal(L))
        f = np.fft.rfftfreq(L, dt)
        shape = np.zeros_like(f)
        shape[1:] = np.sqrt(B * B / (math.pi * f[1:]) * fs / 2.0)
        y += np.fft.irfft(W * shape, n=L)[:n]
    if K:
        y += np.cumsum(K * math.sqrt(dt) * rng.standard_normal(n))
    return y


def imu(n, fs, seed, gyro=None, accel=None):
    rng = np.random.default_rng(seed)
    gyro = gyro or dict(N=1e-3, B=2e-4, K=2e-5)
    accel = accel or dict(N=5e-3, B=1e-3)
    g = np.stack([simulate(n, fs, rng, **gyro) for _ in range(3)], axis=1)
    a = np.stack([simulate(n, fs, rng, **accel) for _ in range(3)], axis=1)
    a[:, 2] -= STANDARD_GRAVITY
    t = (np.arange(n) * (1e9 / fs)).astype(np.int64)
    return t, g, a


def chunked(t, g, a, size):
    for i in range(0, t.size, size):
        yield t[i:i + size], g[i:i + size], a[i:i + size]


def test_stream_equals_arrays_with_the_same_overlap_cap():
    """analyse_stream (chunks of 7777) gives the deviations, bounds and model of
    analyse_arrays with max_overlap = P on the same data."""
    fs, n, P = 100.0, 300_000, 64
    t, g, a = imu(n, fs, 1)
    s = analyse_stream(chunked(t, g, a, 7777), fs, max_overlap=P)
    b = analyse_arrays(t, g, a, fs, max_overlap=P)
    for sa, ba in zip(s.axes, b.axes):
        k = sa.taus.size
        np.testing.assert_allclose(sa.adev, ba.adev[:k], rtol=1e-9)
        np.testing.assert_allclose(sa.lo, ba.lo[:k], rtol=1e-9)
        for name in "QNBKR":
            assert sa.terms[name].value == pytest.approx(ba.terms[name].value, rel=1e-6,
                                                         abs=1e-300)


def test_the_bounded_memory_analysis_has_the_bounds_of_the_fully_overlapping_one():
    """``imuflow allan FILE`` streams with a stride of m / 1024 above m = 1024; its terms'
    bounds are those of the fully overlapping estimator, whose coverage is measured
    (benchmarks/RESULTS.md "Allan bounds coverage"): the exact covariance and the
    Feldman-Cousins interval, not Greenhall's EDF (with which the 20 min five-term R's
    bounds covered 56 % of 200 seeds, and 70 % with this)."""
    from imuflow.allan import deviation as D
    from imuflow.allan.identify import finish_result

    fs, n = 100.0, 120_000
    t, g, a = imu(n, fs, 5, gyro=dict(N=1e-3, B=2e-4, K=2e-5, Q=1e-4))
    streamed = analyse_stream(chunked(t, g, a, 5000), fs)          # max_overlap 1024
    for j in range(3):
        full = finish_result(D.oadev(g[:, j], fs), ("gyro_x",)).axes[0].terms
        mine = streamed.axes[j].terms
        for name in "QNBK":
            if not full[name].valid:
                continue
            assert mine[name].valid, (j, name)
            for edge in ("value", "lo", "hi"):
                assert getattr(mine[name], edge) == pytest.approx(
                    getattr(full[name], edge), rel=0.01), (j, name, edge)


def test_progress_reports_samples_done():
    fs, n = 100.0, 50_000
    t, g, a = imu(n, fs, 2)
    seen = []
    analyse_stream(chunked(t, g, a, 10_000), None, progress=seen.append)
    assert seen == [10_000, 20_000, 30_000, 40_000, 50_000]


def test_result_serialises_to_json():
    import json
    fs, n = 100.0, 50_000
    res = analyse_arrays(*imu(n, fs, 3), fs)
    d = json.loads(res.to_json())
    assert d["axes"][0]["terms"]["N"]["unit"] == "rad/sqrt(s)"
    assert d["axes"][3]["terms"]["B"]["unit"] == "m/s^2"
    assert len(d["axes"][0]["tau_s"]) == len(d["axes"][0]["adev"])


def test_paper_tables_3_and_4_reproduced_on_a_7_hour_record():
    """7 h at 100 Hz with the paper's values (gyro N = 0.0325 deg/sqrt(s), B = 0.024 deg/s,
    K = 0.0015 deg/s/sqrt(s); accel N = 0.0076 m/s/sqrt(s), B = 0.00354 m/s^2): every
    value of Tables 3 and 4 lies inside the identified 99.9 % bounds (slow: about 10 s). Five
    values each inside 95 % bounds on one seed would fail for about one seed in four even
    with exact bounds; their coverage over seeds is measured in bench_allan_coverage.py."""
    fs, n = 100.0, 7 * 3600 * 100
    gyro = dict(N=0.0325 * DEG, B=0.024 * DEG, K=0.0015 * DEG)
    accel = dict(N=0.0076, B=0.00354)
    t, g, a = imu(n, fs, 2007, gyro, accel)
    res = analyse_stream(chunked(t, g, a, 1_000_000), fs, confidence=0.999)
    text = paper_tables(res)
    assert "Table 3" in text and "Table 4" in text
    rows = [ln for ln in text.splitlines() if ln.strip()[:2] in ("N ", "B ", "K ")]
    assert len(rows) == 5
    assert all(" yes " in ln for ln in rows), text
    gx = res.axis("gyro_x")
    assert gx.n.value / DEG == pytest.approx(0.0325, rel=0.01)
    assert gx.b.value / DEG == pytest.approx(0.024, abs=0.003)   # the paper's +-0.003

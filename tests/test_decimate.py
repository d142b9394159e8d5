"""Streaming decimators (imuflow/dsp/decimate.py) against scipy.signal.resample_poly and
upfirdn with the same taps, whatever the batch splitting; the naive pick; the tags."""

import numpy as np
import pytest
from scipy import signal

from imuflow.dsp.decimate import NaiveDecimator, StreamingDecimator
from imuflow.dsp.lowpass import design_lowpass

FS, M = 8000.0, 8


@pytest.fixture(scope="module")
def taps():
    return design_lowpass(FS, 400.0, 500.0, 0.1, 60.0).taps


def signal_6(n, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    return (rng.normal(0, 0.05, (n, 6)) + np.sin(2 * np.pi * 37.0 * t)[:, None]
            + 0.3 * np.sin(2 * np.pi * 1730.0 * t)[:, None] + [0, 0, 0, 0, 0, 9.81])


def run(dec, x, splits, tags=None):
    ys, ts = [], []
    edges = np.concatenate([[0], splits, [len(x)]]).astype(int)
    for a, b in zip(edges[:-1], edges[1:]):
        out = dec.process(x[a:b], None if tags is None else tags[a:b])
        ys.append(out[0] if tags is not None else out)
        if tags is not None:
            ts.append(out[1])
    tail = dec.flush(tags=tags is not None)
    ys.append(tail[0] if tags is not None else tail)
    if tags is not None:
        ts.append(tail[1])
    return np.concatenate(ys), (np.concatenate(ts) if tags is not None else None)


SPLITS = {"one batch": [], "single samples first": list(range(1, 40)),
          "primes": list(np.cumsum([7, 13, 1, 229, 3, 511, 2, 997])),
          "random": sorted(np.random.default_rng(5).choice(np.arange(1, 20000), 60, replace=False))}


@pytest.mark.parametrize("name", SPLITS)
def test_stream_equals_resample_poly_with_edge_padding_for_any_batches(taps, name):
    x = signal_6(20001)
    y, _ = run(StreamingDecimator(taps, M), x, SPLITS[name])
    ref = signal.resample_poly(x, 1, M, window=taps, padtype="edge", axis=0)
    assert y.shape == ref.shape == (2501, 6)
    assert np.abs(y - ref).max() < 1e-12


def test_inner_outputs_equal_upfirdn_of_the_signal(taps):
    # away from the ends (no padding involved) output m is upfirdn's at input index mM + D
    x = signal_6(16000)
    y, _ = run(StreamingDecimator(taps, M), x, SPLITS["primes"])
    d = (taps.size - 1) // 2
    full = signal.upfirdn(taps, np.concatenate([np.zeros(((-d) % M, 6)), x]), 1, M, axis=0)
    k0 = -(-d // M)                       # first output whose window lies inside the signal
    m = np.arange(k0, (len(x) - 1 - d) // M + 1)
    ref = full[(m * M + d + (-d) % M) // M]
    assert np.abs(y[m] - ref).max() < 1e-12


def test_each_output_carries_the_tags_of_its_centre_sample(taps):
    x = signal_6(1003)
    t = np.arange(1003, dtype=np.int64) * 125_000 + 7
    tags = np.column_stack([t, t + 1])
    y, tt = run(StreamingDecimator(taps, M), x, [5, 400, 401], tags)
    assert np.array_equal(tt[:, 0], t[::M]) and np.array_equal(tt[:, 1], t[::M] + 1)
    assert len(y) == len(tt) == 126


def test_naive_picks_every_mth_sample_on_the_same_grid(taps):
    x = signal_6(1003)
    y, _ = run(NaiveDecimator(M), x, SPLITS["primes"][:3])
    assert np.array_equal(y, x[::M])


def test_the_anti_alias_filter_removes_what_the_naive_pick_folds_in(taps):
    # a 1730 Hz line at 8 kHz folds to |1730 - 2 * 1000| = 270 Hz at the 1 kHz output; the
    # design's 60 dB stopband attenuation is what the filter must take off it
    x = np.sin(2 * np.pi * 1730.0 * np.arange(80000) / FS)[:, None]
    fir, _ = run(StreamingDecimator(taps, M), x, [])
    naive, _ = run(NaiveDecimator(M), x, [])
    f, p_fir = signal.welch(fir[:, 0], fs=FS / M, nperseg=1000)
    _, p_naive = signal.welch(naive[:, 0], fs=FS / M, nperseg=1000)
    k = np.argmin(np.abs(f - 270.0))
    assert 10 * np.log10(p_naive[k] / p_fir[k]) > 60.0


def test_nan_is_held_at_the_last_finite_value(taps):
    x = signal_6(4000)
    x[100, 2] = np.nan
    dec = StreamingDecimator(taps, M)
    y, _ = run(dec, x, [])
    x_held = x.copy()
    x_held[100, 2] = x[99, 2]
    ref = signal.resample_poly(x_held, 1, M, window=taps, padtype="edge", axis=0)
    assert dec.n_replaced == 1 and np.abs(y - ref).max() < 1e-12

"""Sensor time of a stream: the break rule on hand-built time vectors, and TimedStream keeping
a streaming stage on true time and restarting it at breaks."""

import doctest

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import signal
from scipy.special import erf

import imuflow.dsp.timing
from conftest import batch_bounds
from imuflow.dsp.lowpass import StreamingFir, design_lowpass
from imuflow.dsp.timing import TimedStream, break_reason, find_breaks, missing_samples

MS = 1_000_000  # ns
SHORT = design_lowpass(100.0, 10.0, 20.0, 0.1, 60.0)     # 31 taps at 100 Hz


def test_examples_in_the_docstrings_run():
    result = doctest.testmod(imuflow.dsp.timing, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 8 and result.failed == 0


def test_a_uniform_clock_with_jitter_inside_the_tolerance_has_no_break():
    t = np.cumsum([10 * MS, 14 * MS, 6 * MS, 10 * MS, 15 * MS, 5 * MS + 1])
    idx, dt = find_breaks(t, 100.0)
    assert idx.size == 0 and dt.size == 0
    assert find_breaks(np.empty(0, dtype=np.int64), 100.0)[0].size == 0


def test_gaps_steps_back_and_a_faster_clock_are_found_with_their_intervals():
    #        0    1    2     3     4     5     6     7     8     9
    t = MS * np.array([0, 10, 20, 50, 60, 55, 65, 69, 73, 83])
    idx, dt = find_breaks(t, 100.0)
    # 30 ms before 3 (gap), -5 ms before 5 (backwards), 4 ms before 7 and 8 (rate)
    assert idx.tolist() == [3, 5, 7, 8]
    assert dt.tolist() == [30 * MS, -5 * MS, 4 * MS, 4 * MS]
    assert dt.dtype == np.int64
    assert [break_reason(d, 10 * MS) for d in dt] == ["gap", "backwards", "rate", "rate"]


def test_the_bounds_are_exclusive_at_half_and_one_and_a_half_periods():
    t = np.cumsum([0, 15 * MS, 5 * MS, 15 * MS + 1, 5 * MS - 1])
    idx, dt = find_breaks(t, 100.0)
    assert idx.tolist() == [3, 4]
    assert dt.tolist() == [15 * MS + 1, 5 * MS - 1]
    # a tighter tolerance breaks at 10 % off
    t = np.cumsum([0, 10 * MS, 11 * MS + 1, 9 * MS - 1, 10 * MS])
    assert find_breaks(t, 100.0, tolerance=0.1)[0].tolist() == [2, 3]


def test_time_standing_still_is_a_break_going_backwards():
    t = MS * np.array([0, 10, 10, 20])
    idx, dt = find_breaks(t, 100.0)
    assert idx.tolist() == [2] and dt.tolist() == [0]
    assert break_reason(0, 10 * MS) == "backwards"


def test_the_previous_batch_end_checks_the_first_interval():
    t = MS * np.array([100, 110])
    assert find_breaks(t, 100.0)[0].size == 0                       # first sample: no interval
    assert find_breaks(t, 100.0, t_prev_ns=90 * MS)[0].size == 0    # 10 ms: on time
    idx, dt = find_breaks(t, 100.0, t_prev_ns=60 * MS)
    assert idx.tolist() == [0] and dt.tolist() == [40 * MS]
    idx, dt = find_breaks(t, 100.0, t_prev_ns=120 * MS)
    assert idx.tolist() == [0] and dt.tolist() == [-20 * MS]


def test_without_a_rate_only_time_not_advancing_is_a_break():
    t = MS * np.array([0, 1, 500, 500, 499, 10_000])
    idx, dt = find_breaks(t, None, t_prev_ns=2 * MS)
    assert idx.tolist() == [0, 3, 4]
    assert dt.tolist() == [-2 * MS, 0, -MS]


def test_a_gap_at_a_batch_boundary_counts_its_missing_samples():
    # the node runtime's rule: the previous batch ended at 1 s; at 100 Hz the next sample is
    # due at 1.01 s; it comes at 3.01 s, so 200 samples (1.01 ... 3.00 s) are missing
    idx, dt = find_breaks(np.array([3010 * MS, 3020 * MS]), 100.0, t_prev_ns=1000 * MS)
    assert idx.tolist() == [0] and break_reason(dt[0], 1e9 / 100.0) == "gap"
    assert missing_samples(dt[0], 100.0) == 200
    assert isinstance(missing_samples(dt[0], 100.0), int)
    # 1.6 periods is a break and rounds to one lost sample; one period loses none
    assert missing_samples(np.array([16 * MS, 10 * MS]), 100.0).tolist() == [1, 0]


@pytest.mark.parametrize("kw, match", [(dict(t_ns=[0.0, 1e7]), "integer nanoseconds"),
                                       (dict(t_ns=np.zeros((2, 2), np.int64)), "1-D"),
                                       (dict(fs_hz=0.0), "positive number of Hz"),
                                       (dict(tolerance=1.0), r"tolerance must be in \(0, 1\)")])
def test_bad_arguments_are_rejected_with_what_is_accepted(kw, match):
    args = dict(t_ns=[0, 10 * MS], fs_hz=100.0) | kw
    with pytest.raises(ValueError, match=match):
        find_breaks(**args)


@settings(max_examples=10, deadline=None)
@given(sizes=st.lists(st.integers(0, 300), max_size=8))
def test_a_step_at_a_known_time_comes_out_at_that_time(sizes):
    fs = 100.0
    d = design_lowpass(fs, 10.0, 20.0, 0.1, 60.0)
    t_ns = 1_000_000_000 + np.arange(1500, dtype=np.int64) * 10_000_000
    t0 = 1e9 + 7.3137e9  # ns, between samples
    width = 0.2e9  # ns; the edge lies inside the passband
    x = 0.5 * (1 + erf((t_ns - t0) / width))
    ts = TimedStream(StreamingFir(d))
    outs = [ts.process(t_ns[a:b], x[a:b]) for a, b in batch_bounds(len(x), sizes)]
    t_out = np.concatenate([o[0] for o in outs])
    y = np.concatenate([o[1] for o in outs])
    assert np.all(t_out == t_ns - int(round((d.taps.size - 1) / 2 * 1e9 / fs)))
    i = int(np.nonzero(y >= 0.5)[0][0])
    t_cross = t_out[i - 1] + (0.5 - y[i - 1]) / (y[i] - y[i - 1]) * (t_out[i] - t_out[i - 1])
    assert abs(t_cross - t0) < 0.002e9  # 2 ms = 0.2 sample at 100 Hz


def test_a_gap_in_time_restarts_the_filter_and_is_reported():
    fs = 100.0
    x = np.random.default_rng(9).standard_normal((600, 2))
    t = np.arange(600, dtype=np.int64) * 10_000_000
    t[350:] += 2_000_000_000  # 2 s gap before sample 350
    ts = TimedStream(StreamingFir(SHORT), fs_hz=fs)
    outs = [ts.process(t[i:i + 100], x[i:i + 100]) for i in range(0, 600, 100)]
    y = np.concatenate([o[1] for o in outs])
    t_out = np.concatenate([o[0] for o in outs])
    assert ts.n_breaks == 1 and ts.last_break["reason"] == "gap"
    assert ts.last_break["t_ns"] == t[350]
    # no state spans the gap: each side equals lfilter of that side alone
    np.testing.assert_allclose(y[:350], signal.lfilter(SHORT.taps, 1, x[:350], axis=0),
                               atol=1e-12)
    np.testing.assert_allclose(y[350:], signal.lfilter(SHORT.taps, 1, x[350:], axis=0),
                               atol=1e-12)
    np.testing.assert_array_equal(t_out, t - SHORT.delay_ns)
    # a doubled rate is a break too
    ts2 = TimedStream(StreamingFir(SHORT), fs_hz=fs)
    ts2.process(np.arange(10, dtype=np.int64) * 5_000_000 + 10_000_000 * 0, x[:10])
    ts2.process(np.array([10_000_000_000, 10_005_000_000]), x[:2])
    assert ts2.n_breaks >= 1


def test_several_breaks_in_one_batch_each_restart_the_stage():
    x = np.random.default_rng(4).standard_normal((300, 3))
    t = np.arange(300, dtype=np.int64) * 10 * MS
    t[100:] += 1000 * MS       # gap before 100
    t[200:] -= 3000 * MS       # time jumps back before 200
    ts = TimedStream(StreamingFir(SHORT), fs_hz=100.0)
    t_out, y = ts.process(t, x)
    assert ts.n_breaks == 2 and ts.last_break == {
        "t_ns": int(t[200]), "interval_ns": -2990 * MS, "expected_ns": 1e7, "reason": "backwards"}
    np.testing.assert_array_equal(t_out, t - SHORT.delay_ns)
    for a, b in [(0, 100), (100, 200), (200, 300)]:
        np.testing.assert_allclose(y[a:b], signal.lfilter(SHORT.taps, 1, x[a:b], axis=0),
                                   atol=1e-12)


def test_dropping_before_the_start_times_each_segment_inside_its_own_data():
    # a 30 ms gap is shorter than the FIR delay: without the drop the second segment's first
    # outputs are timed where the first segment's inputs were, and the stream's first before
    # its first input (negative here)
    x = np.random.default_rng(5).standard_normal((400, 2))
    t = np.arange(400, dtype=np.int64) * 10 * MS
    t[200:] += 20 * MS
    d = SHORT.delay_ns // (10 * MS)
    assert SHORT.delay_ns > 30 * MS
    kept = TimedStream(StreamingFir(SHORT), fs_hz=100.0)
    t_all, _ = kept.process(t, x)
    assert t_all[0] < 0 and t_all[200] < t[199]         # what dropping prevents
    ts = TimedStream(StreamingFir(SHORT), fs_hz=100.0, drop_before_start=True)
    tags = np.arange(400) + 1000
    outs = [ts.process(t[i:i + 64], x[i:i + 64], tags[i:i + 64]) for i in range(0, 400, 64)]
    t_out = np.concatenate([o[0] for o in outs])
    y = np.concatenate([o[1] for o in outs])
    tag = np.concatenate([o[2] for o in outs])
    assert ts.n_dropped == 2 * d and np.all(np.diff(t_out) > 0)
    assert t_out[0] == t[0] and t_out[200 - d] == t[200]
    for (a, b), start in (((0, 200), 0), ((200, 400), 200 - d)):
        ref = signal.lfilter(SHORT.taps, 1, x[a:b], axis=0)[d:]
        np.testing.assert_allclose(y[start:start + len(ref)], ref, atol=1e-12)
        # each output keeps the tag of the input sample it came from (input k -> output k)
        np.testing.assert_array_equal(tag[start:start + len(ref)], tags[a + d:b])


def test_tags_ride_with_their_samples_without_dropping():
    x = np.arange(50.0)
    ts = TimedStream(StreamingFir(SHORT), fs_hz=100.0)
    t = np.arange(50, dtype=np.int64) * 10 * MS
    _, _, tag = ts.process(t, x, t + 7)
    np.testing.assert_array_equal(tag, t + 7)
    assert len(ts.flush(tags=True)) == 3 and len(ts.flush()) == 2


@settings(max_examples=300, deadline=None)
@given(dt=st.integers(-10**8, 10**8), fs=st.sampled_from([50.0, 100.0, 200.0, 1000.0]))
def test_the_scalar_interval_rule_is_find_breaks_on_one_interval(dt, fs):
    from imuflow.dsp.timing import interval_break

    idx, intervals = find_breaks(np.array([dt], dtype=np.int64), fs, t_prev_ns=0)
    why = interval_break(dt, fs)
    assert (why is not None) == (idx.size == 1)
    if idx.size:
        assert why == break_reason(int(intervals[0]), 1e9 / fs)
    # a rate that is unknown, or not a rate: only time standing still or going back breaks
    for bad in (None, 0.0, float("nan"), float("inf"), -5.0):
        assert interval_break(dt, bad) == ("backwards" if dt <= 0 else None)

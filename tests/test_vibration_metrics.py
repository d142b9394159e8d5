"""ArduPilot's vibration levels and clipping counts (imuflow.dsp.vibration): the recursion
against scipy's lfilter of the same two first-order filters, a stream of batches against the
whole record, a sinusoid's level against the filters' frequency response, white noise
against the squared impulse response, clipping against a direct count; and the metric on the
shared SITL tlog's IMU against the autopilot's own VIBRATION messages."""

import numpy as np
import pytest
from scipy import signal, stats

from conftest import SHARED_DATA
from imuflow import units
from imuflow.dsp.vibration import (CLIP_LIMIT_M_S2, VibrationLevels, lowpass_alpha,
                                   vibration_levels, white_gain)

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"


def reference_levels(x, dt, floor_hz=5.0, level_hz=2.0):
    """The metric at a constant interval by scipy: the floor y[n] = (1 - a) y[n-1] + a x[n]
    started at the first sample (y[-1] = x[0]), the mean square started at 0."""
    af, al = float(lowpass_alpha(dt, floor_hz)), float(lowpass_alpha(dt, level_hz))
    floor = np.column_stack([signal.lfilter([af], [1, -(1 - af)], x[:, k],
                                            zi=[(1 - af) * x[0, k]])[0] for k in range(3)])
    # the first sample has dt 0 in the stream (alpha 0): it only starts the floor
    d2 = (x - floor) ** 2
    d2[0] = 0.0
    msq = signal.lfilter([al], [1, -(1 - al)], d2, axis=0)
    return np.sqrt(msq)


def test_a_stream_of_batches_equals_lfilter_of_the_two_first_order_filters():
    rng = np.random.default_rng(1)
    fs = 1000.0
    n = 5000
    t = np.arange(n, dtype=np.int64) * 1_000_000
    x = rng.normal(0, 0.5, (n, 3)) + np.array([0.0, 0.0, -9.8]) \
        + np.sin(2 * np.pi * 80 * t[:, None] / 1e9) * [1.0, 2.0, 3.0]
    v = VibrationLevels()
    parts, i = [], 0
    for size in rng.integers(1, 400, 100):
        parts.append(v.process(t[i:i + size], x[i:i + size]))
        i += size
        if i >= n:
            break
    got = np.concatenate(parts)
    ref = reference_levels(x[:i], 1 / fs)[:len(got)]
    # the first sample: dt 0 in the stream, the reference's first step has the same alpha 0
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(v.level, got[-1])
    assert v.samples == len(got)


def test_an_irregular_clock_uses_each_samples_own_interval():
    rng = np.random.default_rng(2)
    dt_ns = rng.integers(500_000, 3_000_000, 800)
    t = np.cumsum(dt_ns).astype(np.int64)
    x = rng.normal(0, 1, (800, 3))
    floor, msq, want = x[0].copy(), np.zeros(3), []
    for i in range(800):          # ArduPilot's loop, sample by sample
        dt = 0.0 if i == 0 else (t[i] - t[i - 1]) * 1e-9
        if i:
            floor += (x[i] - floor) * dt / (dt + 1 / (2 * np.pi * 5.0))
        msq += ((x[i] - floor) ** 2 - msq) * dt / (dt + 1 / (2 * np.pi * 2.0))
        want.append(np.sqrt(msq))
    got, _ = vibration_levels(t, x)
    np.testing.assert_allclose(got, np.array(want), rtol=1e-12, atol=1e-15)


def test_a_sinusoid_above_the_floor_settles_at_its_rms_through_the_floors_high_pass():
    fs, f, amp = 1000.0, 60.0, 2.0
    t = np.arange(int(20 * fs), dtype=np.int64) * 1_000_000
    x = np.zeros((t.size, 3))
    x[:, 1] = amp * np.sin(2 * np.pi * f * t / 1e9)
    levels, _ = vibration_levels(t, x)
    a = float(lowpass_alpha(1 / fs, 5.0))
    _, h = signal.freqz([a], [1, -(1 - a)], worN=[f], fs=fs)   # the floor's response
    expect = amp / np.sqrt(2) * abs(1 - h[0])
    # the 2 Hz filter leaves a ripple at 2 f of relative size ~ 2/(2 f) / 2
    np.testing.assert_allclose(levels[-2000:, 1].mean(), expect, rtol=5e-3)
    assert levels[-1, 0] == 0.0


def test_white_noise_settles_at_the_root_sum_of_the_squared_impulse_response():
    rng = np.random.default_rng(3)
    for dt in (1e-3, 0.24):
        a = float(lowpass_alpha(dt, 5.0))
        impulse = np.zeros(2000)
        impulse[0] = 1.0
        h = impulse - signal.lfilter([a], [1, -(1 - a)], impulse)    # x - floor
        assert white_gain(dt) == pytest.approx(np.sqrt(np.sum(h ** 2)), rel=1e-9)
        n = 400_000
        t = (np.arange(n) * dt * 1e9).astype(np.int64)
        levels, _ = vibration_levels(t, rng.normal(0, 1.0, (n, 3)))
        ms = np.mean(levels[n // 10:] ** 2)
        assert ms == pytest.approx(white_gain(dt) ** 2, rel=0.02)


def test_clipping_counts_samples_beyond_the_limit_or_flagged_by_the_sensor():
    rng = np.random.default_rng(4)
    x = rng.normal(0, 60.0, (3000, 3))
    t = np.arange(3000, dtype=np.int64) * 1_000_000
    flags = np.zeros(3000, bool)
    flags[::100] = True
    beyond = np.any(np.abs(x) > CLIP_LIMIT_M_S2, axis=1)
    v = VibrationLevels()
    v.process(t[:1000], x[:1000], flags[:1000])
    v.process(t[1000:], x[1000:], flags[1000:])
    assert v.clipping == int(np.count_nonzero(beyond | flags)) > 0
    _, running = vibration_levels(t, x, flags)
    np.testing.assert_array_equal(running, np.cumsum(beyond | flags))
    assert CLIP_LIMIT_M_S2 == pytest.approx(15.5 * 9.80665)


def test_non_finite_samples_are_skipped_and_bad_settings_refused():
    t = np.arange(10, dtype=np.int64) * 1_000_000
    x = np.ones((10, 3))
    x[4] = np.nan
    out = VibrationLevels().process(t, x)
    assert out.shape == (9, 3) and np.isfinite(out).all()
    with pytest.raises(ValueError, match="cutoffs"):
        VibrationLevels(floor_hz=0)
    with pytest.raises(ValueError, match="clip_limit"):
        VibrationLevels(clip_limit_m_s2=-1)


# -- the shared SITL tlog: ArduPilot's own VIBRATION against the metric on its telemetry IMU --

def read_tlog(path):
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path))
    imu, vib = [], []
    while (msg := m.recv_match(type=["RAW_IMU", "VIBRATION"])) is not None:
        if msg.get_type() == "RAW_IMU":
            imu.append((msg.time_usec, msg.xacc, msg.yacc, msg.zacc))
        else:
            vib.append((msg.time_usec, msg.vibration_x, msg.vibration_y, msg.vibration_z,
                        msg.clipping_0))
    return np.array(imu, dtype=float), np.array(vib, dtype=float)


@pytest.mark.skipif(not TLOG.exists(), reason=f"shared SITL tlog not found at {TLOG}")
def test_the_metric_on_the_sitl_tlogs_imu_follows_its_vibration_messages():
    """The autopilot computes VIBRATION on every raw sample of its primary accelerometer
    (ArduPilot SITL's INS_SITL_SENSOR_A: 1000 Hz); the tlog has RAW_IMU at 3.8 Hz (the
    telemetry rate), in milli-g, and RAW_IMU is the INS_ACCEL_FILTER-filtered (20 Hz)
    accelerometer, not the raw samples. At 3.8 Hz everything above 1.9 Hz aliases, so the
    metric's 5 Hz "high-pass" sees vibration and fast manoeuvres alike as white-ish noise; it
    is rate-corrected for white input (white_gain, about 6.2x: g(1 ms) 0.977 / g(0.24 s) 0.157),
    which over-states slow motion and cannot restore what the 20 Hz filter took out, and
    milli-g rounding (0.0028 m/s^2 RMS) is of the size of the quiet levels (0.005-0.01 m/s^2).
    So the agreement asked for is the one these rates allow: per axis, the levels rise and fall
    together (Spearman rank correlation at least 0.4 over the 795 samples: measured 0.47,
    0.68, 0.52), and the median of our level over theirs lies within a factor 3 (measured 2.5,
    1.0, 1.8); no sample passes the clip limit, as VIBRATION's clipping_0 does not grow
    during the log (67 throughout: clipped before the log began)."""
    imu, vib = read_tlog(TLOG)
    assert len(imu) > 700 and len(vib) > 700
    t = imu[:, 0].astype(np.int64) * units.US
    order = np.argsort(t, kind="stable")
    t, acc = t[order], imu[order, 1:] * units.MG
    keep = np.concatenate([[True], np.diff(t) > 0])         # the log repeats one second
    t, acc = t[keep], acc[keep]
    levels, clipping = vibration_levels(t, acc, sensor_rate_hz=1000.0)
    tv = vib[:, 0].astype(np.int64) * units.US
    o = np.argsort(tv, kind="stable")
    ref = np.column_stack([np.interp(t, tv[o], vib[o, k]) for k in (1, 2, 3)])
    settled = t > t[0] + 5_000_000_000            # the 2 Hz filter's start from 0
    for k, axis in enumerate("xyz"):
        ours, theirs = levels[settled, k], ref[settled, k]
        rho = stats.spearmanr(ours, theirs)[0]
        ratio = float(np.median(ours / theirs))
        assert rho >= 0.4, f"vibration_{axis}: rank correlation {rho:.2f}"
        assert 1 / 3 <= ratio <= 3, f"vibration_{axis}: median ratio {ratio:.2f}"
    assert clipping[-1] == 0
    assert vib[:, 4].max() - vib[:, 4].min() == 0

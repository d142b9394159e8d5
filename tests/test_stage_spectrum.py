"""The spectrum stage in-process (imuflow/stages/spectrum.py): the Welch PSD against
scipy.signal.welch, a known line and band edge, restarts at gaps."""

import json

import numpy as np
import pytest
from scipy import signal

from imuflow.imu import ImuSamples
from imuflow.stages import ParamError, Spectrum, harness

RATE = 200.0


def tone(n, t0=0):
    t = t0 + np.arange(n, dtype=np.int64) * 5_000_000
    ts = t / 1e9
    rng = np.random.default_rng(1)
    g = rng.normal(0, 1e-3, (n, 3))
    g[:, 0] += 0.01 * np.cos(2 * np.pi * 12.5 * ts)
    g[:, 1] += 0.2 * np.sin(2 * np.pi * 0.5 * ts)
    a = rng.normal(0, 1e-2, (n, 3))
    return ImuSamples(t, g, a, rate_hz=RATE)


def test_the_report_is_welch_of_the_last_segments_with_the_line_and_edge():
    s = tone(4096)
    params = {"nperseg": 256, "n_average": 8, "report_s": 100.0}
    run = harness.run(Spectrum, [("imu", s)], params)
    updates = run.outputs["result"] + [run.final]
    reports = [r for u in updates for r in u.reports]
    assert len(reports) == 1                         # the end reports the segments not yet in one
    r = reports[0]
    assert r.segments == 8
    # the same 8 half-overlapping Hann segments, detrended, through scipy
    last = s.x[-(128 * 7 + 256):]
    f, ref = signal.welch(last, RATE, window="hann", nperseg=256, noverlap=128, axis=0)
    np.testing.assert_allclose(r.psd[1:], ref[1:], rtol=1e-9)
    peaks = json.loads(run.report.info["peaks"])
    assert peaks["gyro_x"][0][0] == pytest.approx(12.5, abs=0.05)
    assert peaks["gyro_x"][0][1] == pytest.approx(0.01, rel=0.1)
    assert 0.3 < json.loads(run.report.info["band_edge_hz"])["gyro_y"] < 3.0
    rows = np.concatenate([u.rows for u in updates])
    assert rows.shape == (4096 // 128 - 1, 129, 6)   # every segment a spectrogram row


def test_a_gap_restarts_the_segmentation():
    a, b = tone(1000), tone(1000, t0=10_000_000_000)
    s = ImuSamples(np.concatenate([a.t_ns, b.t_ns]), np.concatenate([a.gyro, b.gyro]),
                   np.concatenate([a.accel, b.accel]), rate_hz=RATE)
    run = harness.run(Spectrum, [("imu", s)], {"nperseg": 256})
    assert run.report.counters["spectrum_resets"] == 1
    assert "a gap" in run.report.warnings[0].message
    rows = np.concatenate([u.t_mid_ns for u in run.outputs["result"]])
    assert not np.any((rows > a.t_ns[-1]) & (rows < b.t_ns[0]))   # no segment spans the gap


def test_a_stream_shorter_than_a_segment_says_so():
    run = harness.run(Spectrum, [("imu", tone(100))], {"nperseg": 256})
    assert "shorter than one segment" in run.report.info["summary"]


def test_an_unknown_window_names_the_param():
    with pytest.raises(ParamError) as e:
        Spectrum.from_params({"window": "squarish"})
    assert e.value.field == "window" and "hann" in e.value.message


def test_the_vibration_metrics_are_ardupilots_levels_clipping_and_the_dominant_lines():
    """The status carries ArduPilot's level per accel axis (the library's recursion, checked
    here against scipy's lfilter of its two first-order filters), the clipped samples (flag
    or beyond the limit) and each sensor's strongest line."""
    from imuflow.msg.flags import SampleFlag

    n = 4096
    s = tone(n)
    ts = s.t_ns / 1e9
    s.accel[:, 2] += -9.8 + 3.0 * np.sin(2 * np.pi * 40.0 * ts)      # a 40 Hz accel line
    s.accel[100, 0] = 200.0                                         # beyond 152 m/s^2
    s.flags = np.zeros(n, np.uint32)
    s.flags[[10, 20, 30]] = SampleFlag.CLIPPED
    batches = [("imu", s.take(slice(i, i + 300))) for i in range(0, n, 300)]
    run = harness.run(Spectrum, batches, {"nperseg": 256, "n_average": 8, "report_s": 5.0})
    info, c = run.report.info, run.report.counters
    assert c["accel_clipping"] == 4
    dt = 1 / RATE
    af, al = dt / (dt + 1 / (2 * np.pi * 5.0)), dt / (dt + 1 / (2 * np.pi * 2.0))
    x = s.accel
    floor = np.column_stack([signal.lfilter([af], [1, af - 1], x[:, k], zi=[(1 - af) * x[0, k]])[0]
                             for k in range(3)])
    d2 = (x - floor) ** 2
    d2[0] = 0.0
    level = np.sqrt(signal.lfilter([al], [1, al - 1], d2, axis=0)[-1])
    got = json.loads(info["vibration_m_s2"])
    np.testing.assert_allclose([got["x"], got["y"], got["z"]], level, rtol=1e-4)
    dom = json.loads(info["dominant_lines"])
    assert dom["accel"]["channel"] == "accel_z" and dom["accel"]["f_hz"] == pytest.approx(40.0, abs=0.5)
    assert dom["gyro"]["channel"] == "gyro_x" and dom["gyro"]["f_hz"] == pytest.approx(12.5, abs=0.5)
    updates = run.outputs["result"]
    assert all(u.vibration_t_ns == int(b.t_ns[-1]) for u, (_, b) in zip(updates, batches))
    assert "clipped samples" in info["summary"]


def test_a_negative_clip_limit_names_the_param():
    with pytest.raises(ParamError) as e:
        Spectrum.from_params({"clip_limit_m_s2": -1.0})
    assert e.value.field == "clip_limit_m_s2"

"""The signal stages as services: real `imuflow run` pipelines, recordings read back and compared
with the library (and scipy) applied offline in the test; bad input; `imuflow check`."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from imuflow.io.mcap_io import ReadReport, iter_messages
from imuflow.msg.codec import codec

IMU = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")


def topics(path):
    """topic -> {array name: concatenated values} of every ImuBatch topic of a recording."""
    out, seqs, report = {}, {}, ReadReport()
    for topic, schema, _, data, _, _ in iter_messages(path, report=report):
        if schema != "ImuBatch":
            continue
        m = codec(schema).decode(data)
        seqs.setdefault(topic, []).append(m.header.seq)
        if len(m):
            out.setdefault(topic, []).append({k: v.copy() for k, v in m.arrays.items() if v.size})
    assert report.complete, report.error
    # every batch of each topic recorded once, in order (a shifted or missing batch would
    # otherwise show up only as a numeric mismatch downstream)
    for topic, seq in seqs.items():
        assert seq == list(range(seq[0], seq[0] + len(seq))), (topic, seq)
    return {t: {k: np.concatenate([b[k] for b in bs]) for k in bs[0]} for t, bs in out.items()}


def samples(d):
    return np.column_stack([d[k] for k in IMU])


def fir_reference(x, fs_hz, passband_hz=10.0, stopband_hz=20.0):
    """scipy.signal.lfilter with the design's taps and the steady initial state."""
    from imuflow.dsp.lowpass import design_lowpass

    taps = design_lowpass(fs_hz, passband_hz, stopband_hz, 0.1, 60.0, "remez", "linear",
                          max_taps=401).taps
    zi = signal.lfilter_zi(taps, 1.0)[:, None] * x[0][None, :]
    return taps, signal.lfilter(taps, 1.0, x, axis=0, zi=zi)[0]


def block_reference(x, hop, wavelet="db5", level=4):
    """The de-noiser's block scheme written out with the offline `denoise` on each window:
    window b = x[bH, bH + B) gives its centre [bH + E, bH + E + H) (the first also [0, E));
    the rest comes from a last window [bH, n) at the end of the stream."""
    import pywt

    from imuflow.dsp.wavelet import denoise

    w = pywt.Wavelet(wavelet)
    E = (2 ** level - 1) * (w.dec_len - 1)
    B = hop + 2 * E
    n = len(x)
    y = np.full_like(x, np.nan)
    b = 0
    while b * hop + B <= n:
        d = denoise(x[b * hop:b * hop + B], wavelet, level)
        if b == 0:
            y[:E] = d[:E]
        y[b * hop + E:b * hop + E + hop] = d[E:E + hop]
        b += 1
    start, done = b * hop, (b * hop + E if b else 0)
    if n > done:
        tail = x[start:] if n - start < 2 ** level * (w.dec_len - 1) else denoise(x[start:], wavelet, level)
        y[done:] = tail[done - start:]
    return y


def close(a, b, rel=1e-12):
    """Equal to ``rel`` of each column's largest magnitude (a stream of batches gives the
    offline result up to rounding)."""
    scale = np.maximum(np.nanmax(np.abs(b), axis=0), 1e-6)
    np.testing.assert_allclose(a / scale, b / scale, rtol=0, atol=rel)


def test_streaming_stages_equal_scipy_and_the_offline_library(pipeline_run):
    pipe = {"name": "d", "rerun": {"enabled": False}, "record": {"path": "run/topics.mcap"},
            "nodes": [{"id": "sim", "service": "source_sim",
                       "params": {"scenario": "static", "duration_s": 30, "batch": 37,
                                  "overrides": {"gnss": None}}},
                      {"id": "lpf", "service": "prefilter", "inputs": {"imu": "sim/imu"}},
                      {"id": "wden", "service": "wavelet_denoise", "inputs": {"imu": "lpf/imu"},
                       "params": {"hop": 64}}]}
    run = pipeline_run(pipe)
    with run:
        code, out = run.wait()
    assert code == 0, out
    rec = topics(run.tmp / "run" / "topics.mcap")
    raw, lpf, wden = (rec[f"imuflow/d/{n}/imu"] for n in ("sim", "lpf", "wden"))
    x = samples(raw)
    assert len(x) == 3001
    # prefilter: lfilter of the raw signal with the design's taps, steady initial state, and
    # every output stamped d = (N-1)/2 samples earlier than the input it came with; the first
    # d outputs (timed before the first input) dropped
    taps, y_ref = fir_reference(x, 100.0)
    d = (taps.size - 1) // 2
    s = run.summary()["nodes"]
    assert f"{taps.size} taps" in s["lpf"]["info"]["design"]
    assert len(lpf["sensor_time_ns"]) == len(x) - d
    assert np.array_equal(lpf["sensor_time_ns"], raw["sensor_time_ns"][d:] - d * 10_000_000)
    close(samples(lpf), y_ref[d:])
    # wavelet: every sample once, at its input time, equal to the block scheme on the
    # low-passed stream
    assert np.array_equal(wden["sensor_time_ns"], lpf["sensor_time_ns"])
    close(samples(wden), block_reference(samples(lpf), 64))
    assert s["lpf"]["counters"]["dropped_before_start"] == d
    for nid in ("lpf", "wden"):
        c = s[nid]["counters"]
        assert c["repaired_samples"] == 0 and c["samples_out"] == 3001 - d, (nid, c)
        assert not c.get("filter_resets") and not c.get("denoiser_resets"), c
    assert float(s["wden"]["info"]["latency_s"]) == pytest.approx((135 + 64 - 1) / 100.0)


SOURCE = '''
import numpy as np
from imuflow.msg.imu import imu_arrays

RATE, N, BATCH, GAP_AT, GAP_NS = 200.0, 1600, 25, 800, 500_000_000


def signal_and_times():
    t = np.arange(N, dtype=np.int64) * 5_000_000
    t[GAP_AT:] += GAP_NS                             # 0.5 s lost in sensor time
    ts = t / 1e9
    rng = np.random.default_rng(7)
    gyro = rng.normal(0.0, 0.001, (N, 3))
    gyro[:, 0] += 0.01 * np.cos(2 * np.pi * 12.5 * ts)   # a vibration line on x
    gyro[:, 1] += 0.2 * np.sin(2 * np.pi * 0.5 * ts)     # slow motion on y
    accel = rng.normal(0.0, 0.01, (N, 3))
    accel[:, 2] -= 9.80665
    gyro[100:105, 0] = np.nan                            # 5 NaN and 1 Inf values
    accel[300, 2] = np.inf
    arrival = 1_700_000_000_000_000_000 + t + 123        # an arrival stamp per sample
    return t, gyro, accel, arrival


class Tone:
    MANIFEST = {"name": "tone", "summary": "known signal with a gap, NaN and Inf", "source": True,
                "outputs": {"imu": {"schema": "ImuBatch"}}}

    def __init__(self, node):
        self.node = node

    def run(self):
        t, gyro, accel, arrival = signal_and_times()
        for k in range(0, N, BATCH):
            s = slice(k, k + BATCH)
            self.node.send("imu", imu_arrays(t[s], gyro[s], accel[s], arrival_time_ns=arrival[s]),
                           {"sensor_id": "tone", "frame": "FRD", "nominal_rate_hz": RATE})
'''


def hold(x):
    """Non-finite values replaced by the previous finite value of the column (written out)."""
    y = x.copy()
    for j in range(y.shape[1]):
        last = 0.0
        for i in range(y.shape[0]):
            if np.isfinite(y[i, j]):
                last = y[i, j]
            else:
                y[i, j] = last
    return y


def test_gap_resets_nan_is_held_and_counted_and_the_spectrum_finds_the_line(pipeline_run, tmp_path):
    (tmp_path / "dsp_plugin_tone.py").write_text(SOURCE)
    pipe = {"name": "g", "rerun": {"save": "run/pipeline.rrd"},
            "record": {"path": "run/topics.mcap"},
            "nodes": [{"id": "src", "service": "dsp_plugin_tone:Tone"},
                      {"id": "lpf", "service": "prefilter", "inputs": {"imu": "src/imu"}},
                      {"id": "wden", "service": "wavelet_denoise", "inputs": {"imu": "src/imu"},
                       "params": {"hop": 64}},
                      {"id": "spec", "service": "spectrum", "inputs": {"imu": "src/imu"},
                       "params": {"nperseg": 256, "report_s": 1.0, "spectrogram_rows": 4}}]}
    env = {"PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    run = pipeline_run(pipe, env=env)
    with run:
        code, out = run.wait()
    assert code == 0, out
    s = run.summary()["nodes"]
    rec = topics(run.tmp / "run" / "topics.mcap")
    src, lpf, wden = (rec[f"imuflow/g/{n}/imu"] for n in ("src", "lpf", "wden"))
    x = samples(src)
    assert np.isnan(x).sum() == 5 and np.isinf(x).sum() == 1
    xh = hold(x)
    seg = [slice(0, 800), slice(800, 1600)]
    # prefilter: one reset at the gap, with a warning; each side filtered from a fresh steady
    # state; the 6 non-finite values held and counted
    c = s["lpf"]["counters"]
    assert c["filter_resets"] == 1 and c["repaired_samples"] == 6, c
    assert any("gap" in w for w in s["lpf"]["warnings"]), s["lpf"]["warnings"]
    assert np.all(np.isfinite(samples(lpf)))
    # each segment from a fresh steady state, its first d outputs (timed before the
    # segment's first input) dropped
    taps = fir_reference(xh[seg[0]], 200.0)[0]
    d = (taps.size - 1) // 2
    kept = np.concatenate([np.arange(sl.start + d, sl.stop) for sl in seg])
    assert c["dropped_before_start"] == 2 * d
    y = samples(lpf)
    for k, sl in enumerate(seg):
        close(y[k * (800 - d):(k + 1) * (800 - d)], fir_reference(xh[sl], 200.0)[1][d:])
    assert np.array_equal(lpf["sensor_time_ns"], src["sensor_time_ns"][kept] - d * 5_000_000)
    # de-noiser: the same, and the block scheme restarts at the gap
    c = s["wden"]["counters"]
    assert c["denoiser_resets"] == 1 and c["repaired_samples"] == 6, c
    assert any("gap" in w for w in s["wden"]["warnings"])
    assert np.array_equal(wden["sensor_time_ns"], src["sensor_time_ns"])
    for sl in seg:
        close(samples(wden)[sl], block_reference(xh[sl], 64))
    # arrival times ride along with their samples through both stages (for latency)
    assert np.array_equal(lpf["arrival_time_ns"], src["arrival_time_ns"][kept])
    assert np.array_equal(wden["arrival_time_ns"], src["arrival_time_ns"])
    # spectrum: segmentation restarted at the gap, values held; the 12.5 Hz line on gyro x
    # with its amplitude, the slow motion of gyro y below the edge
    c = s["spec"]["counters"]
    assert c["spectrum_resets"] == 1 and c["repaired_samples"] == 6, c
    info = s["spec"]["info"]
    peaks = json.loads(info["peaks"])
    f0, a0 = peaks["gyro_x"][0]
    assert f0 == pytest.approx(12.5, abs=0.05) and a0 == pytest.approx(0.01, rel=0.1)
    edge = json.loads(info["band_edge_hz"])["gyro_y"]
    assert edge is not None and 0.3 < edge < 3.0, info["band_edge_hz"]
    # its Rerun entities: spectrogram and PSD figures, band-edge scalars, report text
    from rerun.chunk import RrdReader

    entities = {c.entity_path for c in RrdReader(str(run.run_dir / "pipeline.rrd")).stream().to_chunks()}
    for e in ("/spec/spectrogram/gyro/image", "/spec/spectrogram/accel/colour_bar",
              "/spec/psd/gyro/psd", "/spec/psd/accel/psd", "/spec/psd/gyro/peaks",
              "/spec/band_edge", "/spec/log"):
        assert e in entities, (e, sorted(x for x in entities if x.startswith("/spec")))


BAD = """\
name: bad
nodes:
  - id: sim
    service: source_sim
    params: {scenario: static, duration_s: 5}
  - id: lpf
    service: prefilter
    inputs: {imu: sim/imu}
    params: {passband_hz: 10, stopband_hz: 11, attenuation_db: 80, max_taps: 51}
  - id: wd1
    service: wavelet_denoise
    inputs: {imu: lpf/imu}
    params: {wavelet: db99}
  - id: wd2
    service: wavelet_denoise
    inputs: {imu: lpf/imu}
    params: {level: 12}
  - id: spec
    service: spectrum
    inputs: {imu: sim/imu}
    params: {window: squarish}
"""


def test_check_rejects_bad_stage_params_naming_field_and_accepted_values(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(BAD)
    r = subprocess.run([sys.executable, "-m", "imuflow", "check", str(path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2, r
    err = r.stderr
    assert "Traceback" not in err and "4 problem(s)" in err, err
    lines = {ln.split("node ")[1].split(",")[0].strip("'"): ln for ln in err.splitlines() if "node '" in ln}
    assert ":9:" in lines["lpf"] and "field 'params.max_taps'" in lines["lpf"]
    assert "cannot meet" in lines["lpf"] and "taps)" in lines["lpf"]       # what is reached, and needed
    assert "field 'params.wavelet'" in lines["wd1"] and "db1..db38" in lines["wd1"] and "sym2..sym20" in lines["wd1"]
    assert "field 'params.level'" in lines["wd2"] and "maximum 10" in lines["wd2"]
    assert "field 'params.window'" in lines["spec"] and "hann" in lines["spec"]

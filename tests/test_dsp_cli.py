"""The signal verbs: `imuflow filter`, `imuflow denoise`, `imuflow spectrum` (files and the
paper's Figs. 4 and 6), checked against scipy and the library applied in the test."""

import struct
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from imuflow.cli import main
from imuflow.io.mcap_io import McapRecorder, iter_messages
from imuflow.msg.codec import Header, codec
from imuflow.msg.imu import imu_arrays

from test_dsp_services import block_reference, close, samples

RATE = 100.0
SIM, OTHER, GNSS = "imuflow/x/sim/imu", "imuflow/x/other/imu", "imuflow/x/sim/gnss"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """An imuflow recording: two ImuBatch topics (100 Hz, batches of 50, a 7 Hz line and
    gravity) and a GnssFix topic."""
    path = tmp_path_factory.mktemp("rec") / "in.mcap"
    rng = np.random.default_rng(11)
    n = 2500
    t = (np.arange(n) * 10_000_000).astype(np.int64)
    gyro = rng.normal(0, 0.002, (n, 3)) + 0.02 * np.sin(2 * np.pi * 7.0 * t / 1e9)[:, None]
    accel = rng.normal(0, 0.02, (n, 3)) + [0.0, 0.0, -9.80665]
    rec = McapRecorder(path)
    c = codec("ImuBatch")
    for i, k in enumerate(range(0, n, 50)):
        s = slice(k, k + 50)
        for topic, scale in ((SIM, 1.0), (OTHER, 2.0)):
            rec.write(topic, "ImuBatch", c.encode(Header(seq=i, node=topic.split("/")[2]),
                                                  {"sensor_id": "sim", "nominal_rate_hz": RATE},
                                                  imu_arrays(t[s], scale * gyro[s], accel[s])),
                      log_time_ns=int(t[k]), sequence=i)
        if k % 100 == 0:
            rec.write(GNSS, "GnssFix", codec("GnssFix").encode(
                Header(seq=k // 100, node="sim"), {"sensor_id": "sim"},
                {"sensor_time_ns": t[k:k + 1], "lat_deg": [40.0], "lon_deg": [120.0], "alt_m": [5.0]}),
                log_time_ns=int(t[k]))
    rec.close()
    return path


def read(path):
    """topic -> (list of raw payloads, {array: concatenated values})"""
    raw, arrays = {}, {}
    for topic, schema, _, data, _, _ in iter_messages(path):
        raw.setdefault(topic, []).append(data)
        m = codec(schema).decode(data)
        if len(m):
            arrays.setdefault(topic, []).append({k: v.copy() for k, v in m.arrays.items() if v.size})
    return raw, {t: {k: np.concatenate([b[k] for b in bs]) for k in bs[0]} for t, bs in arrays.items()}


def test_filter_verb_equals_lfilter_and_copies_the_other_topics(recording, tmp_path, capsys):
    from imuflow.dsp.lowpass import design_lowpass

    out = tmp_path / "lp.mcap"
    assert main(["filter", str(recording), str(out), "--topic", SIM, "--passband-hz", "5",
                 "--stopband-hz", "15", "--method", "firls", "--quiet"]) == 0
    printed = capsys.readouterr().out
    raw_in, a_in = read(recording)
    raw_out, a_out = read(out)
    # every other topic byte for byte, including the ImuBatch topic not asked for
    assert raw_out[OTHER] == raw_in[OTHER] and raw_out[GNSS] == raw_in[GNSS]
    # the processed one: lfilter with the steady initial state, shifted back by d = (N-1)/2
    # samples, its first d outputs (timed before IN's first sample) dropped
    taps = design_lowpass(RATE, 5.0, 15.0, 0.1, 60.0, "firls", "linear", max_taps=401).taps
    d = (taps.size - 1) // 2
    x = samples(a_in[SIM])
    y = samples(a_out[SIM])
    assert len(x) == 2500 and len(y) == 2500 - d
    zi = signal.lfilter_zi(taps, 1.0)[:, None] * x[0]
    close(y, signal.lfilter(taps, 1.0, x, axis=0, zi=zi)[0][d:])
    t_in = a_in[SIM]["sensor_time_ns"]
    assert np.array_equal(a_out[SIM]["sensor_time_ns"], t_in[d:] - d * 10_000_000)
    assert a_out[SIM]["sensor_time_ns"][0] == t_in[0]
    assert f"{taps.size} taps" in printed and f"2500 samples in, {2500 - d} out" in printed
    assert f"dropped_before_start {d}" in printed


def test_denoise_verb_equals_the_block_scheme_on_every_imu_topic(recording, tmp_path, capsys):
    out = tmp_path / "dn.mcap"
    assert main(["denoise", str(recording), str(out), "--level", "3", "--hop", "40",
                 "--quiet"]) == 0
    raw_in, a_in = read(recording)
    raw_out, a_out = read(out)
    assert raw_out[GNSS] == raw_in[GNSS]
    for topic in (SIM, OTHER):
        x, y = samples(a_in[topic]), samples(a_out[topic])
        assert len(y) == len(x)
        assert np.array_equal(a_out[topic]["sensor_time_ns"], a_in[topic]["sensor_time_ns"])
        close(y, block_reference(x, 40, level=3))
        assert np.std(y[:, 0]) < np.std(x[:, 0])
    assert "db5 level 3" in capsys.readouterr().out


def test_paper_fig4_writes_a_png_and_a_rerun_recording(tmp_path, capsys):
    from imuflow.runtime.rerun_sink import verify

    assert main(["spectrum", "--paper-fig4", "--out", str(tmp_path), "--rrd"]) == 0
    text = capsys.readouterr().out
    png = (tmp_path / "fig4.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 100_000
    width, height = struct.unpack(">II", png[16:24])
    assert width > 1200 and height > 600
    ok, msg = verify(tmp_path / "fig4.rrd")
    assert ok, msg
    # the aliasing as the paper shows it: none at 200 Hz, 20 and 32 of 45 lines folded
    assert "200 Hz: no aliasing" in text
    assert "20 lines above fs/2 = 50 Hz" in text and "up to 2 lines per bin" in text
    assert "32 lines above fs/2 = 25 Hz" in text and "up to 4 lines per bin" in text


def test_paper_fig6_denoises_a_simulated_static_gyro_more_with_each_level(tmp_path, capsys):
    assert main(["denoise", "--paper-fig6", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    png = (tmp_path / "fig6.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    assert "60001 samples at 100 Hz (600 s)" in text
    ratio = {int(ln.split()[1]): float(ln.split()[3]) for ln in text.splitlines()
             if ln.strip().startswith("level")}
    assert 1.0 > ratio[3] > ratio[4] > ratio[5] > 0.0, ratio


def test_spectrum_of_a_file_equals_scipy_welch_and_reports_line_and_band(tmp_path, capsys):
    from imuflow.cli.spectrum import welch_stream

    rate, n = 200.0, 24_000
    t_s = np.arange(n) / rate
    rng = np.random.default_rng(5)
    gyro = rng.normal(0, 0.001, (n, 3))
    gyro[:, 2] += 0.02 * np.sin(2 * np.pi * 17.0 * t_s)     # vibration line
    gyro[:, 0] += 0.3 * np.sin(2 * np.pi * 0.8 * t_s)       # slow motion
    accel = rng.normal(0, 0.01, (n, 3)) + [0, 0, -9.80665]
    csv = tmp_path / "imu.csv"
    cols = np.column_stack([t_s, gyro, accel])
    np.savetxt(csv, cols, delimiter=",", header="t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z",
               comments="", fmt="%.9g")
    x = np.loadtxt(csv, delimiter=",", skiprows=1)[:, 1:]
    # the bounded-memory Welch over chunks equals scipy's Welch over the whole signal
    chunks = ((np.round(t_s[k:k + 999] * 1e9).astype(np.int64), x[k:k + 999, :3], x[k:k + 999, 3:])
              for k in range(0, n, 999))
    res = welch_stream(chunks, 0.0, 1024, 0.5, "hann")
    f, p = signal.welch(x, fs=rate, nperseg=1024, noverlap=512, axis=0)
    assert res["rate_hz"] == pytest.approx(rate)
    np.testing.assert_allclose(res["f_hz"], f)
    np.testing.assert_allclose(res["psd"], p, rtol=1e-9)
    # the verb: a table with the line and the band edge, and a PNG
    png = tmp_path / "psd.png"
    assert main(["spectrum", str(csv), "--png", str(png), "--si", "--quiet"]) == 0
    text = capsys.readouterr().out
    row = {ln.split()[0]: ln for ln in text.splitlines() if ln.startswith(("gyro", "accel"))}
    line = row["gyro_z"].split("rad/s/√Hz")[1].split("Hz", 1)[1]      # after the band edge
    f0, a0 = float(line.split()[0]), float(line.split()[2])
    assert f0 == pytest.approx(17.0, abs=0.02) and a0 == pytest.approx(0.02, rel=0.05), row["gyro_z"]
    edge = float(row["gyro_x"].split("rad/s/√Hz")[1].split("Hz")[0])
    assert 0.5 < edge < 2.0, row["gyro_x"]
    assert "24000 samples at 200 Hz" in text
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_mistakes_give_one_line_and_exit_2(recording, tmp_path, capsys):
    cases = [
        (["filter", str(tmp_path / "none.mcap"), str(tmp_path / "o.mcap")], "no such file"),
        (["filter", str(recording), str(tmp_path / "o.mcap"), "--stopband-hz", "5"],
         "--stopband-hz: 5 Hz must lie above the passband edge (10 Hz)"),
        (["filter", str(recording), str(tmp_path / "o.mcap"), "--max-taps", "11"], "--max-taps:"),
        (["denoise", str(recording), str(tmp_path / "o.mcap"), "--wavelet", "db99"],
         "--wavelet: unknown wavelet 'db99': accepted are the PyWavelets discrete wavelets"),
        (["denoise", str(recording), str(tmp_path / "o.mcap"), "--hop", "20"],
         "--hop: hop must be a positive multiple of 2^level = 16"),
        (["denoise", str(recording)], "give IN and OUT.mcap"),
        (["filter", str(recording), str(tmp_path / "o.mcap"), "--topic", "imuflow/x/nope/imu"],
         "no ImuBatch topic imuflow/x/nope/imu"),
        (["spectrum", str(tmp_path / "x.txt")], "no such file"),
    ]
    # a text file is read as CSV: one that is not says which columns it lacks; a name that
    # promises a format the content does not have is refused by its content
    (tmp_path / "notes.txt").write_text("hello")
    cases.append((["spectrum", str(tmp_path / "notes.txt")], "names no column for gyro_x"))
    cases.append((["filter", str(tmp_path / "notes.txt"), str(tmp_path / "o.mcap")],
                  "columns found: hello"))
    (tmp_path / "fake.mcap").write_text("hello")
    cases.append((["filter", str(tmp_path / "fake.mcap"), str(tmp_path / "o.mcap")],
                  "not an MCAP file (bad magic bytes)"))
    (tmp_path / "notes.doc").write_text("hello")
    cases.append((["denoise", str(tmp_path / "notes.doc"), str(tmp_path / "o.mcap")],
                  "unknown format; accepted: MCAP"))
    for argv, expected in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert expected in err, (argv, err)
        assert not (tmp_path / "o.mcap").exists() and not (tmp_path / "o.mcap.part").exists()
    r = subprocess.run([sys.executable, "-m", "imuflow", "denoise", str(recording),
                        str(tmp_path / "o.mcap"), "--level", "0"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "--level: got 0, below the minimum 1" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr

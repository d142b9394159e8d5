"""Offline verbs end to end: simulate -> allan (closed-form check) -> export ros2 -> replay plan."""

import json
import subprocess
import sys

import numpy as np

from imuflow.io.mcap_io import ReadReport, iter_messages


def imuflow(*args, cwd=None):
    r = subprocess.run([sys.executable, "-m", "imuflow", *map(str, args)], capture_output=True,
                       text=True, timeout=300, cwd=cwd)
    return r.returncode, r.stdout, r.stderr


def test_simulate_then_allan_recovers_the_white_noise_of_the_model(tmp_path):
    rec = tmp_path / "static.mcap"
    code, out, err = imuflow("simulate", "-o", rec, "--scenario", "static", "--duration", "1200",
                             "--no-gnss", "--truth-decimation", "1000", "--quiet")
    assert code == 0, err
    assert "120001 IMU samples" in out
    js = tmp_path / "a.json"
    code, out, err = imuflow("allan", rec, "--json", js, "--png", tmp_path / "a.png", "--quiet",
                             "--kalibr", tmp_path / "imu.yaml")
    assert code == 0, err
    d = json.loads(js.read_text())
    # the simulator's paper model: gyro N = 0.0325 deg/sqrt(s) (Ma et al. 2007, Table 3)
    n_true = np.radians(0.0325)
    gx = next(a for a in d["axes"] if a["axis"] == "gyro_x")
    n = gx["terms"]["N"]
    assert n["lo"] * 0.95 <= n_true <= n["hi"] * 1.05, n
    # the closed form sigma(tau) = N / sqrt(tau) at tau = 0.01 s dominates the short taus
    assert abs(gx["adev"][0] / (n_true / np.sqrt(gx["tau_s"][0])) - 1) < 0.05
    assert (tmp_path / "a.png").stat().st_size > 10_000
    assert "gyroscope_noise_density" in (tmp_path / "imu.yaml").read_text()


def test_allan_refuses_a_missing_file_and_a_bad_csv_clearly(tmp_path):
    code, _, err = imuflow("allan", tmp_path / "nope.mcap")
    assert code == 2 and "no such file" in err and "Traceback" not in err
    bad = tmp_path / "x.csv"
    bad.write_text("time,gx\n1,2\n")
    code, _, err = imuflow("allan", bad, "--quiet")
    assert code == 2 and "names no column for gyro_y, gyro_z, accel_x" in err
    assert "columns found: time, gx" in err and "Traceback" not in err


def test_csv_input_matches_the_closed_form_of_white_noise(tmp_path):
    rng = np.random.default_rng(4)
    fs, n = 100.0, 60_000
    sigma = 0.01                    # rad/s per sample -> N = sigma / sqrt(fs) rad/sqrt(s)
    data = np.column_stack([np.arange(n) / fs, rng.normal(0, sigma, (n, 3)),
                            rng.normal(0, 0.02, (n, 2)), -9.8 + rng.normal(0, 0.02, n)])
    path = tmp_path / "imu.csv"
    np.savetxt(path, data, delimiter=",", header="t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z",
               comments="")
    code, out, err = imuflow("allan", path, "--json", tmp_path / "r.json", "--quiet")
    assert code == 0, err
    d = json.loads((tmp_path / "r.json").read_text())
    gz = next(a for a in d["axes"] if a["axis"] == "gyro_z")
    assert abs(gz["terms"]["N"]["value"] / (sigma / np.sqrt(fs)) - 1) < 0.03


def test_export_ros2_writes_one_imu_message_per_sample(tmp_path):
    rec = tmp_path / "p.mcap"
    assert imuflow("simulate", "-o", rec, "--scenario", "paper", "--duration", "20", "--quiet")[0] == 0
    out = tmp_path / "ros.mcap"
    code, text, err = imuflow("export", "ros2", rec, out)
    assert code == 0, err
    report = ReadReport()
    counts = {}
    for topic, schema, enc, _, _, _ in iter_messages(out, report=report):
        assert enc == "cdr"
        counts[(topic, schema)] = counts.get((topic, schema), 0) + 1
    assert report.complete
    assert counts[("/sim/imu", "sensor_msgs/msg/Imu")] == 2001
    assert counts[("/sim/gnss", "sensor_msgs/msg/NavSatFix")] == 21

"""Text files (imuflow/io/csv_imu.py): columns found by their common names, units stated or
recognised, comments, delimiters, bounded chunks, and every mistake named."""

import numpy as np
import pytest

from imuflow.errors import UserInputError
from imuflow.io.csv_imu import CsvOptions, iter_csv, read_header, time_unit_of
from imuflow.units import DEG_PER_S, G

RNG = np.random.default_rng(7)
N = 500
GYRO = RNG.normal(0, 0.01, (N, 3))
ACCEL = RNG.normal(0, 0.02, (N, 3)) + [0, 0, -9.8]


def write(path, header, t, gyro=GYRO, accel=ACCEL, delimiter=",", comments=()):
    body = np.column_stack(([t] if t is not None else []) + [gyro, accel])
    with open(path, "w") as f:
        for c in comments:
            f.write(f"# {c}\n")
        f.write(delimiter.join(header) + "\n")
        np.savetxt(f, body, delimiter=delimiter, fmt="%.17g")
    return path


def read_all(path, opts=CsvOptions(), chunk=100_000, notes=None):
    parts = list(iter_csv(path, opts, chunk=chunk, notes=notes))
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]))


@pytest.mark.parametrize("header", [
    ["t_s", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"],
    ["time", "wx", "wy", "wz", "ax", "ay", "az"],
    ["Timestamp [s]", "gx", "gy", "gz", "acc_x", "acc_y", "acc_z"],
    ["t", "angular_velocity.x", "angular_velocity.y", "angular_velocity.z",
     "linear_acceleration.x", "linear_acceleration.y", "linear_acceleration.z"],
])
def test_common_column_names_are_recognised(tmp_path, header):
    t = np.arange(N) / 100.0
    t_ns, g, a = read_all(write(tmp_path / "x.csv", header, t))
    np.testing.assert_array_equal(t_ns, np.round(t * 1e9).astype(np.int64))
    np.testing.assert_allclose(g, GYRO, rtol=1e-15)
    np.testing.assert_allclose(a, ACCEL, rtol=1e-15)


@pytest.mark.parametrize("name, scale", [("t_ms", 1e6), ("time_us", 1e3), ("timestamp_ns", 1.0),
                                         ("t [ms]", 1e6)])
def test_a_time_unit_in_the_name_is_used(tmp_path, name, scale):
    t = np.arange(N) * (1e7 / scale)            # 100 Hz in that unit
    t_ns, _, _ = read_all(write(tmp_path / "x.csv", [name, "gx", "gy", "gz", "ax", "ay", "az"], t))
    np.testing.assert_array_equal(t_ns, np.arange(N) * 10_000_000)


@pytest.mark.parametrize("t, unit", [(np.arange(N) * 0.005, "s"), (np.arange(N) * 5.0, "ms"),
                                     (np.arange(N) * 5000.0, "us"), (np.arange(N) * 5e6, "ns"),
                                     (1.7e9 + np.arange(N) * 2.0, "s"),       # Unix time, 0.5 Hz
                                     (1.7e18 + np.arange(N) * 2e9, "ns")])
def test_an_unstated_time_unit_is_recognised_and_said(tmp_path, t, unit):
    assert time_unit_of(t)[0] == unit
    notes = []
    t_ns, _, _ = read_all(write(tmp_path / "x.csv", ["time", "gx", "gy", "gz", "ax", "ay", "az"], t),
                          notes=notes)
    scale = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}[unit]
    np.testing.assert_allclose(t_ns, t * scale, rtol=1e-15, atol=1)
    assert len(notes) == 1 and f"read as {unit}" in notes[0] and "--time-unit" in notes[0]


def test_units_from_options_or_brackets_convert_to_si(tmp_path):
    t = np.arange(N) / 100.0
    path = write(tmp_path / "x.csv", ["t", "gx", "gy", "gz", "ax", "ay", "az"], t,
                 gyro=GYRO / DEG_PER_S, accel=ACCEL / G)
    _, g, a = read_all(path, CsvOptions(gyro_unit="deg/s", accel_unit="g"))
    np.testing.assert_allclose(g, GYRO, rtol=1e-12)
    np.testing.assert_allclose(a, ACCEL, rtol=1e-12)
    head = ["t", "gx [deg/s]", "gy [deg/s]", "gz [deg/s]", "ax [g]", "ay [g]", "az [g]"]
    cols = read_header(write(tmp_path / "y.csv", head, t, GYRO / DEG_PER_S, ACCEL / G))
    assert (cols.gyro_unit, cols.accel_unit) == ("deg/s", "g")
    _, g, a = read_all(tmp_path / "y.csv")
    np.testing.assert_allclose(g, GYRO, rtol=1e-12)


def test_comments_tabs_and_a_rate_without_time_column(tmp_path):
    path = write(tmp_path / "x.tsv", ["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"],
                 None, delimiter="\t", comments=["exported by a logger", "units SI"])
    with open(path, "a") as f:
        f.write("# a comment at the end\n\n")
    t_ns, g, _ = read_all(path, CsvOptions(rate_hz=200.0), chunk=64)   # several chunks
    np.testing.assert_array_equal(t_ns, np.round(np.arange(N) * 5e6).astype(np.int64))
    np.testing.assert_allclose(g, GYRO, rtol=1e-15)


@pytest.mark.parametrize("text, opts, expected", [
    ("time,gx\n1,2\n", CsvOptions(), "names no column for gyro_y, gyro_z, accel_x"),
    ("gx,gy,gz,ax,ay,az\n1,2,3,4,5,6\n", CsvOptions(), "no time column"),
    ("t,gx [rpm],gy,gz,ax,ay,az\n1,2,3,4,5,6,7\n", CsvOptions(), "gyro unit rpm unknown"),
    ("t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n0.01,1,2,x,4,5,6\n", CsvOptions(), "lines 2-3"),
    ("# only a comment\n", CsvOptions(), "no header line"),
])
def test_mistakes_name_the_file_and_what_is_accepted(tmp_path, text, opts, expected):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(UserInputError) as e:
        read_all(path, opts)
    assert expected in str(e.value) and str(path) in str(e.value)


def test_options_are_checked():
    with pytest.raises(UserInputError, match="gyro_unit 'rpm' unknown; accepted: rad/s, deg/s"):
        CsvOptions(gyro_unit="rpm")
    with pytest.raises(UserInputError, match="accepted a positive rate"):
        CsvOptions(rate_hz=0.0)

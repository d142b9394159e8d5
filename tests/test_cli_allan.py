"""``imuflow allan`` (imuflow/cli/allan.py): tau grids, --at, every deviation with its EDF
and bounds against allantools, the table with the fit beside the slope read-offs and the
measured deviation, and the user's mistakes."""

import json

import allantools
import numpy as np
import pytest

from imuflow.cli import main

FS = 100.0
N = 20_000


@pytest.fixture(scope="module")
def csv(tmp_path_factory):
    rng = np.random.default_rng(9)
    path = tmp_path_factory.mktemp("allan") / "imu.csv"
    data = np.column_stack([np.arange(N) * 10, rng.normal(0, 0.01, (N, 3)),
                            rng.normal(0, 0.02, (N, 2)), -9.8 + rng.normal(0, 0.02, N)])
    np.savetxt(path, data, delimiter=",", header="time_ms,wx,wy,wz,ax,ay,az", comments="",
               fmt=["%d"] + ["%.17g"] * 6)
    return path, data


def test_every_deviation_at_the_given_taus_equals_allantools(csv, tmp_path, capsys):
    path, data = csv
    out = tmp_path / "a.json"
    assert main(["allan", str(path), "--quiet", "--at", "0.5,5,50", "--deviations", "all",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    d = json.loads(out.read_text())["deviations"]
    assert set(d) == {"adev", "oadev", "mdev", "tdev", "hdev", "ohdev", "totdev"}
    for kind, v in d.items():
        assert v["tau_s"] == [0.5, 5.0, 50.0]
        for j, axis in enumerate(("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")):
            _, ref, _, _ = getattr(allantools, kind)(data[:, 1 + j], rate=FS, data_type="freq",
                                                     taus=np.array(v["tau_s"]))
            np.testing.assert_allclose(v["axes"][axis]["dev"], ref, rtol=1e-9)
            lo, hi = v["axes"][axis]["lo"], v["axes"][axis]["hi"]
            assert all(a < x < b for a, x, b in zip(lo, v["axes"][axis]["dev"], hi))
        assert f"{kind.upper()} (68.3 % bounds" in text
    assert "gyro_x (deg)" in text          # TDEV in the integral's unit


def test_the_table_shows_the_fit_the_slope_read_offs_and_the_measured_adev(csv, capsys):
    path, _ = csv
    assert main(["allan", str(path), "--quiet"]) == 0
    text = capsys.readouterr().out
    head = next(ln for ln in text.splitlines() if ln.strip().startswith("term"))
    assert "fit" in head and "slope" in head
    n_row = next(ln for ln in text.splitlines() if ln.strip().startswith("N "))
    fit, slope = float(n_row.split()[1]), float(n_row.split()[4])
    assert abs(slope / fit - 1) < 0.05          # white noise: the two agree
    assert "measured ADEV beside the fit (deg/h" in text and "fit/adev" in text


@pytest.mark.parametrize("grid, expected_m", [
    ("decade", [1, 2, 4, 10, 20, 40, 100, 200, 400, 1000, 2000, 4000, 10000]),
    ("5-per-decade", None), ("8", None)])
def test_tau_grids(csv, tmp_path, grid, expected_m):
    from imuflow.allan.deviation import tau_grid

    path, _ = csv
    out = tmp_path / "g.json"
    assert main(["allan", str(path), "--quiet", "--taus", grid, "--json", str(out)]) == 0
    taus = json.loads(out.read_text())["axes"][0]["tau_s"]
    per = grid.split("-")[0]
    m = expected_m or tau_grid(N, FS, int(per)).tolist()
    np.testing.assert_allclose(taus, np.array(m) / FS)


@pytest.mark.parametrize("argv, expected", [
    (["--taus", "weekly"], "--taus 'weekly': accepted octave, decade, all, or N-per-decade"),
    (["--at", "1,-2"], "--at '1,-2': accepted comma-separated positive cluster times"),
    (["--deviations", "adev,foo"], "--deviations 'adev,foo': accepted adev, oadev, mdev, tdev"),
    (["--topic", "imu2"], "no stream 'imu2'; streams: imu (imu: columns wx"),
    (["--taus", "all"], "20,000 samples give 10,000 cluster times, each with its own EDF: "
                        "limited to 4,096 samples; use N-per-decade"),
])
def test_mistakes_give_one_message_and_exit_2(csv, capsys, argv, expected):
    path, _ = csv
    code = main(["allan", str(path), "--quiet", *argv])
    err = capsys.readouterr().err
    assert code == 2 and expected in err and err.count("\n") == 1, err


def test_all_taus_of_a_short_record_without_time_column(tmp_path, capsys):
    rng = np.random.default_rng(2)
    path = tmp_path / "short.csv"
    np.savetxt(path, rng.normal(0, 1, (400, 6)), delimiter=",", header="gx,gy,gz,ax,ay,az",
               comments="")
    out = tmp_path / "s.json"
    assert main(["allan", str(path), "--quiet", "--rate", "100", "--taus", "all", "--gyro-unit",
                 "deg/s", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["fs_hz"] == 100.0 and len(d["axes"][0]["tau_s"]) == 200       # m = 1 .. n/2

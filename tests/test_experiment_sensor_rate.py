"""The sensor-rate part of the paper's experiment (issue 15): the 1 kHz environments with rotor
vibration, the front ends (naive and FIR decimation, the dynamic notch) and their report.

References: scipy.signal (resample_poly with the stage's taps, Welch PSDs), allantools (the
Allan deviation), the closed forms of the vibration rules and of folding; hand-made results
for the report's rules.
"""

import math

import allantools
import numpy as np
import pytest
from scipy import signal

from imuflow.experiment import chains as C
from imuflow.experiment import environments as E
from imuflow.experiment import findings as F
from imuflow.experiment import runner as R
from imuflow.experiment import stats, tables
from imuflow.experiment.diagnostics import imu_error_adev
from imuflow.units import DEG_PER_S

M = int(round(E.SENSOR_RATE_HZ / E.FS_HZ))


def _record(n=4000, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=np.int64) * 1_000_000 + 5_000_000_000
    x = rng.standard_normal((n, 6)) + np.sin(2 * np.pi * 3.0 * np.arange(n) / E.SENSOR_RATE_HZ)[:, None]
    return t, x


def test_fir_front_end_equals_resample_poly_with_the_stages_taps():
    from imuflow.stages import Decimate

    t, x = _record()
    got_t, got = C.decimate(t, x, C.DECIMATE)
    stage = Decimate.from_params(C.DECIMATE)
    stage._make(E.SENSOR_RATE_HZ)
    h = stage.design.taps
    ref = signal.resample_poly(x, 1, M, axis=0, window=h, padtype="edge")
    assert stage.factor == M and got.shape == ref.shape == (math.ceil(len(x) / M), 6)
    np.testing.assert_allclose(got, ref, atol=1e-12, rtol=0)
    np.testing.assert_array_equal(got_t, t[::M])         # each output at its centre sample's time


def test_naive_front_end_keeps_every_tenth_sample():
    t, x = _record(1234)
    got_t, got = C.decimate(t, x, C.NAIVE)
    np.testing.assert_array_equal(got, x[::M])
    np.testing.assert_array_equal(got_t, t[::M])


def test_rotor_rule_gives_the_stated_rms():
    # half the variance in the rotor (fundamental and harmonics, peak amplitudes a and h a), half
    # in the band, as the 100 Hz vibration rules
    rot = E.ENVIRONMENTS["paper@1k+rotor"]["rotor"]
    imu = E.ENVIRONMENTS["paper@1k+rotor"]["imu"]
    for sensor, rms, key, psd in (("gyro", E.GYRO_VIB_RMS_DEG_S, "amplitude_deg_per_s", "psd_deg2_per_s2_per_hz"),
                                  ("accel", E.ACCEL_VIB_RMS_G, "amplitude_g", "psd_g2_per_hz")):
        a = rot[sensor][key]
        line_var = a ** 2 / 2 * (1 + sum(h * h for h in rot[sensor]["harmonics"]))
        (f1, p1), (f2, _) = imu[sensor]["vibration"]["random"][psd]
        assert line_var == pytest.approx(rms ** 2 / 2) and p1 * (f2 - f1) == pytest.approx(rms ** 2 / 2)
    # everything below the sensor's Nyquist frequency, and all of it folds into 0-10 Hz at 100 Hz
    fs = [f for _, f in rot["speed_hz"]]
    for f in [*fs, *(2 * f for f in fs), *E.ROTOR["band_hz"]]:
        assert f < E.SENSOR_RATE_HZ / 2
        folded = abs(f - E.FS_HZ * round(f / E.FS_HZ))
        assert folded <= 10.0


def test_variants_pair_sensor_rate_chains_with_sensor_rate_environments():
    names = set(R.DEFAULT_VARIANTS)
    assert {"paper@1k/naive-A", "paper@1k/fir-B", "paper@1k+rotor/fir+notch-A", "paper/A"} <= names
    assert not {"paper@1k/fir+notch-A", "paper/fir-A", "paper@1k/A"} & names   # no rotor / wrong rate
    assert [v.name for v in R.parse_variants(["paper@1k/*"])] == ["paper@1k/naive-A", "paper@1k/naive-B",
                                                                  "paper@1k/fir-A", "paper@1k/fir-B"]
    with pytest.raises(ValueError, match="only on the @1k environments"):
        R.parse_variants(["paper/fir-A"])
    assert C.cache_key("fir-A") == C.cache_key("fir-A") != C.cache_key("fir+notch-A")


@pytest.fixture(scope="module")
def rotor_flight():
    """30 s of the rotor environment at 1 kHz and of the quiet one, the same seed."""
    from imuflow.sim.scenario import Simulator

    out = {}
    for env in ("paper@1k", "paper@1k+rotor"):
        sim = Simulator(E.scenario(env, 4, duration_s=30.0))
        out[env] = sim.run()
    return out


def test_rotor_environment_folds_onto_the_motion_band_only_when_decimated_naively(rotor_flight):
    d = rotor_flight["paper@1k+rotor"]
    imu = d["imu"]
    x = np.column_stack([imu["gyro"], imu["accel"]])
    # the motor speed the simulator reports follows the breakpoints (linear between)
    (t0, f0), (t1, f1) = E.ROTOR["speed_hz"][:2]
    ts = (d["rotor"]["t_ns"] - imu["t_ns"][0]) / 1e9
    np.testing.assert_allclose(d["rotor"]["f_hz"], np.interp(ts, [t0, t1], [f0, f1]), atol=1e-9)
    # vibration: the quiet run's gyro subtracted (same seed) leaves the rotor environment's 1 deg/s
    quiet = rotor_flight["paper@1k"]["imu"]["gyro"]
    vib = (imu["gyro"] - quiet) / DEG_PER_S
    assert np.std(vib[:, 0]) == pytest.approx(E.GYRO_VIB_RMS_DEG_S, rel=0.15)
    fs = E.SENSOR_RATE_HZ

    def band_power(y, rate, lo, hi):
        f, p = signal.welch(y, fs=rate, nperseg=int(rate * 4), axis=0)
        sel = (f >= lo) & (f <= hi)
        return np.trapezoid(p[sel], f[sel], axis=0)

    raw = x[:, 0] / DEG_PER_S
    # at 1 kHz the vibration sits at 90-210 Hz; 0-10 Hz holds only the sensor noise and motion
    assert band_power(raw, fs, 85, 215) > 0.8 * E.GYRO_VIB_RMS_DEG_S ** 2
    t_ns = imu["t_ns"]
    _, naive = C.decimate(t_ns, x, C.NAIVE)
    _, fir = C.decimate(t_ns, x, C.DECIMATE)
    low_naive = band_power(naive[:, 0] / DEG_PER_S, E.FS_HZ, 0.3, 10)
    low_fir = band_power(fir[:, 0] / DEG_PER_S, E.FS_HZ, 0.3, 10)
    # naive: nearly all of the vibration's variance (1 deg/s RMS) lands in 0-10 Hz; the FIR's
    # 60 dB stopband leaves the sensor noise there (the paper's N = 0.0325 deg/sqrt(s):
    # 2 N^2 x 9.7 Hz one-sided)
    noise = 2 * 0.0325 ** 2 * 9.7
    assert low_naive > 0.7 * E.GYRO_VIB_RMS_DEG_S ** 2
    assert low_fir < 3 * noise


def test_dynamic_notch_front_end_removes_the_rotor_line_at_the_sensor_rate(rotor_flight):
    from imuflow.imu import RotorSpeed

    d = rotor_flight["paper@1k+rotor"]
    imu = d["imu"]
    x = np.column_stack([imu["gyro"], imu["accel"]])
    rotor = RotorSpeed(d["rotor"]["t_ns"], d["rotor"]["f_hz"], "sim")
    t, y = C.notch(imu["t_ns"], x, rotor)
    # the 1 kHz grid kept, shifted back by the low-pass's delay (the prefilter's contract)
    assert abs(len(y) - len(x)) < 50 and np.all(np.diff(t) == 1_000_000)
    sel = slice(5000, None)                  # after the notch has settled
    f, p_raw = signal.welch(x[sel, 0], fs=E.SENSOR_RATE_HZ, nperseg=4096)
    _, p_n = signal.welch(y[sel, 0], fs=E.SENSOR_RATE_HZ, nperseg=4096)
    line = (f > 96.5) & (f < 99.5)           # the fundamental's 97 -> 98.8 Hz over 5-30 s
    harm = (f > 193) & (f < 199)
    assert 10 * np.log10(p_raw[line].max() / p_n[line].max()) > 20
    assert 10 * np.log10(p_raw[harm].max() / p_n[harm].max()) > 20
    low = f < 10                             # the motion band is left alone
    assert np.allclose(np.trapezoid(p_n[low], f[low]), np.trapezoid(p_raw[low], f[low]), rtol=0.05)


def test_imu_error_adev_equals_allantools_on_white_noise():
    rng = np.random.default_rng(11)
    n = 20_000
    t_ns = np.arange(n, dtype=np.int64) * 10_000_000
    truth = {"t_ns": t_ns[::2], "gyro": np.zeros((n // 2, 3)) + 0.1, "accel": np.zeros((n // 2, 3)) + 9.8}
    err = rng.standard_normal((n, 6)) * [1e-3, 2e-3, 3e-3, 0.01, 0.02, 0.03]
    x = err + np.r_[[0.1] * 3, [9.8] * 3]
    got = imu_error_adev(t_ns, x, truth, 1.0, 100.0)
    ok = t_ns <= truth["t_ns"][-1]
    for i, v in enumerate([*got["gyro"], *got["accel"]]):
        _, ad, _, _ = allantools.oadev(err[ok, i], rate=100.0, data_type="freq", taus=[1.0])
        assert v == pytest.approx(ad[0], rel=1e-9)


# --- the report's rules on hand-made results --------------------------------------------------

def _agg(free=30.0, fir=31.0, naive=90.0, adev_fir=1.02, naive_quiet=40.0):
    def a(hor, g, acc):
        s = lambda m: {"mean": m, "std": 1.0, "rms": m, "n": 20}    # noqa: E731
        return {"hor": s(hor), "adev_gyro": s(g * 6e-4), "adev_accel": s(acc * 7.5e-3), "gnss_h": s(2.3),
                "nees": 6.0, "rejected": 0.0}
    out = {}
    for x in ("A", "B"):
        out[f"paper@1k/fir-{x}"] = a(free, 1.0, 1.0)
        out[f"paper@1k/naive-{x}"] = a(naive_quiet, 3.16, 3.16)
        out[f"paper@1k+rotor/fir-{x}"] = a(fir, adev_fir, adev_fir)
        out[f"paper@1k+rotor/fir+notch-{x}"] = a(fir, adev_fir, adev_fir)
        out[f"paper@1k+rotor/naive-{x}"] = a(naive, 10.0, 40.0)
    return out


def test_sensor_rate_verdict_follows_the_numbers():
    ok = F.sensor_rate_verdict(_agg(), "A")
    assert "the issue's criterion holds" in ok and "3.00 times" in ok and "+3.3 %" in ok
    far = F.sensor_rate_verdict(_agg(fir=35.0), "A")            # +17 %: outside 10 %
    assert "does not hold" in far and "misses the 10 % band" in far
    weak = F.sensor_rate_verdict(_agg(naive=50.0), "B")         # 1.67 times: not twice
    assert "does not hold" in weak and "only 1.67 times" in weak
    noisy = F.sensor_rate_verdict(_agg(adev_fir=1.2), "A")      # ADEV 20 % up
    assert "does not hold" in noisy
    assert "3.16 (gyro)" in F.naive_white_noise(_agg(), "A")
    assert F.sensor_rate_verdict({}, "A") == ""


def _run(north_m):
    """A run's result as :func:`imuflow.experiment.runner.run_seed` gives it, its outage-end
    error ``north_m`` north."""
    return {"outage": {"ned_m": [north_m, 0.0, 0.0], "sigma_ned_m": [1.0, 1.0, 1.0]},
            "rms_horizontal_gnss_m": 2.0, "mean_nees": 6.0, "fixes_rejected": 0}


def test_sensor_rate_table_ratios_against_the_vibration_free_run():
    agg = _agg()
    variants = list(agg)
    results = [{"seed": s, "runs": {v: _run(agg[v]["hor"]["mean"]) for v in variants}} for s in (1, 2)]
    md = tables.sensor_rate_table(results, agg, variants)
    rows = {line.split(" | ")[0][2:]: line for line in md.splitlines()[2:]}
    assert set(rows) == set(variants)
    assert "×3.00 (+60.0 ± 0.0)" in rows["paper@1k+rotor/naive-A"]
    assert "×10.00" in rows["paper@1k+rotor/naive-B"]                 # gyro ADEV
    assert "×" not in rows["paper@1k/fir-A"]                          # the reference itself


def test_aggregate_takes_the_rms_over_axes_of_the_allan_deviation():
    res = [{"seed": 1, "runs": {"v/A": dict(_run(1.0), adev_1s={"gyro": [3.0, 0.0, 4.0],
                                                                "accel": [1.0, 1.0, 1.0]})}}]
    a = stats.aggregate(res, ["v/A"])["v/A"]
    assert a["adev_gyro"]["mean"] == pytest.approx(math.sqrt(25 / 3))
    assert a["adev_accel"]["mean"] == pytest.approx(1.0)


def test_cli_writes_the_sensor_rate_section(tmp_path):
    from imuflow.cli import main

    out = tmp_path / "exp"
    rc = main(["experiment", "paper", "--seeds", "1", "--variants", "paper@1k/fir-A",
               "paper@1k+rotor/naive-A,paper@1k+rotor/fir-A", "--out", str(out), "--quiet",
               "--no-paper-figures", "--workers", "1"])
    assert rc == 0
    md = (out / "EXPERIMENT.md").read_text()
    for s in ("## Vibration at the sensor rate", "| paper@1k+rotor/naive-A |", "**Chain A**",
              "experiment/fig7_sensor_rate.png", "3 variants, 3 simulated flights of 300 s (3 at 1 kHz)"):
        assert s in md, s
    assert "## What each part buys" not in md                    # no 100 Hz variant was run
    f = out / "experiment" / "fig7_sensor_rate.png"
    assert f.exists() and 10_000 < f.stat().st_size < 300_000

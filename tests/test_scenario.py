"""Tests of imuflow.sim.scenario: configuration, built-in scenarios and chunked streaming."""

import math

import numpy as np
import pytest

from imuflow.sim.gnss import FIX_KEYS, GnssParams, simulate_gnss
from imuflow.sim.imu_errors import ImuErrorModel
from imuflow.sim.imu_params import ImuErrorParams
from imuflow.sim.scenario import BUILTIN_SCENARIOS, CONFIG_KEYS, ScenarioConfig, Simulator

OMEGA_E = 7.292115e-5          # rad/s, WGS-84


def somigliana(lat, h):
    """WGS-84 normal gravity (NIMA TR8350.2 eq. 4-1 and the height series 4-3), written here."""
    a, f = 6378137.0, 1 / 298.257223563
    ge, k, e2 = 9.7803253359, 0.00193185265241, 0.00669437999013
    m = 0.00344978650684
    s2 = math.sin(lat) ** 2
    g0 = ge * (1 + k * s2) / math.sqrt(1 - e2 * s2)
    return g0 * (1 - 2 / a * (1 + f + m - 2 * f * s2) * h + 3 * h * h / a ** 2)


def test_ideal_static_scenario_is_earth_rate_and_gravity_at_the_start():
    sim = Simulator({"scenario": "static", "duration_s": 20, "imu": "ideal", "gnss": None,
                     "start": {"lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 100.0}})
    run = sim.run(chunk_s=3.3)
    lat = math.radians(40.0)
    np.testing.assert_allclose(run["imu"]["gyro"], np.tile([OMEGA_E * math.cos(lat), 0, -OMEGA_E * math.sin(lat)],
                                                           (2001, 1)), rtol=0, atol=1e-15)
    np.testing.assert_allclose(run["imu"]["accel"], np.tile([0, 0, -somigliana(lat, 100.0)], (2001, 1)),
                               rtol=0, atol=2e-6)
    np.testing.assert_array_equal(run["imu"]["t_ns"], np.arange(2001) * 10_000_000)
    assert len(run["gnss"]["t_ns"]) == 0
    np.testing.assert_allclose(run["truth"]["quat"], np.tile([1.0, 0, 0, 0], (2001, 1)))


def test_static_heading_rotates_the_earth_rate_into_the_body():
    cfg = {"scenario": "static", "duration_s": 1, "imu": "ideal", "start": {"lat_deg": 30.0, "heading_deg": 90.0}}
    gyro = Simulator(cfg).run()["imu"]["gyro"][0]
    lat = math.radians(30.0)
    # facing east: body x = east, body y = south, body z = down
    np.testing.assert_allclose(gyro, [0.0, -OMEGA_E * math.cos(lat), -OMEGA_E * math.sin(lat)], atol=1e-15)


def test_chunks_stream_the_same_data_as_one_pass_of_the_models():
    cfg = {"scenario": "static", "duration_s": 1500, "seed": 12, "gnss": {"latency_s": 0.35},
           "truth_decimation": 10}
    sim = Simulator(cfg)
    chunks = list(sim.chunks(chunk_s=7.77))
    assert chunks[-1]["last"] and not any(c["last"] for c in chunks[:-1])
    # contiguous windows covering the run, IMU inside its window, fixes delivered on arrival
    for a, b in zip(chunks[:-1], chunks[1:]):
        assert a["t_end_ns"] == b["t_start_ns"]
    for c in chunks:
        assert c["imu"]["t_ns"][0] == c["t_start_ns"] and c["imu"]["t_ns"][-1] < c["t_end_ns"]
        if not c["last"]:
            arr = c["gnss"]["t_arrival_ns"]
            assert np.all((arr >= c["t_start_ns"]) & (arr < c["t_end_ns"]))
    imu = {k: np.concatenate([c["imu"][k] for c in chunks]) for k in ("t_ns", "gyro", "accel", "flags")}
    # reference: the same models applied in one pass to the ideal static signal
    ideal = Simulator({**cfg, "imu": "ideal"}).run(chunk_s=1e9)
    cfg_obj = ScenarioConfig.from_dict(cfg)
    ref = ImuErrorModel(cfg_obj.imu, 100.0, 12).apply(ideal["imu"]["t_ns"], ideal["imu"]["gyro"],
                                                     ideal["imu"]["accel"], return_bias=True)
    np.testing.assert_array_equal(imu["gyro"], ref[0])
    np.testing.assert_array_equal(imu["accel"], ref[1])
    gn = {k: np.concatenate([c["gnss"][k] for c in chunks]) for k in FIX_KEYS}
    t = ideal["truth"]
    gref = simulate_gnss(ideal["imu"]["t_ns"], np.full(150001, t["lat_rad"][0]), np.full(150001, t["lon_rad"][0]),
                         np.full(150001, t["alt_m"][0]), np.zeros((150001, 3)), params=cfg_obj.gnss, seed=12)
    for k in FIX_KEYS:
        np.testing.assert_array_equal(gn[k], gref[k], err_msg=k)
    # truth decimated by 10, with the true total bias
    tt = np.concatenate([c["truth"]["t_ns"] for c in chunks])
    np.testing.assert_array_equal(tt, imu["t_ns"][::10])
    gb = np.concatenate([c["truth"]["gyro_bias"] for c in chunks])
    np.testing.assert_array_equal(gb, ref[3]["gyro"][::10])


def test_paper_scenario_has_the_papers_flight_and_outage():
    pytest.importorskip("imuflow.sim.trajectory")
    sim = Simulator("paper")
    assert sim.n_samples == 300 * 100 + 1
    run = sim.run(chunk_s=10.0)
    t = (run["gnss"]["t_ns"] - run["imu"]["t_ns"][0]) * 1e-9
    assert not np.any((t >= 120) & (t < 150)) and len(t) == 301 - 30
    truth = run["truth"]
    np.testing.assert_allclose(np.degrees(truth["lat_rad"][0]), 40.0)
    np.testing.assert_allclose(np.degrees(truth["lon_rad"][0]), 120.0)
    np.testing.assert_allclose(truth["alt_m"][0], 5000.0)
    np.testing.assert_allclose(truth["vel_ned"][:, 0], 300.0, atol=1e-6)
    # 300 s due north at 300 m/s: 90 km of latitude (published 111,034.6 m per degree at 40 N,
    # scaled to 5000 m height)
    dlat = np.degrees(truth["lat_rad"][-1] - truth["lat_rad"][0]) * 111034.6 * (1 + 5000 / 6.371e6)
    assert dlat == pytest.approx(90_000.0, rel=2e-4)
    assert not run["imu"]["flags"].any()


@pytest.mark.parametrize("name", [n for n in BUILTIN_SCENARIOS if n not in ("paper", "static")])
def test_builtin_segment_scenarios_run(name):
    pytest.importorskip("imuflow.sim.trajectory")
    run = Simulator({"scenario": name, "seed": 1}).run(chunk_s=5.0)
    n = len(run["imu"]["t_ns"])
    assert n > 1000 and run["imu"]["gyro"].shape == (n, 3) and np.all(np.isfinite(run["imu"]["accel"]))
    assert len(run["gnss"]["t_ns"]) == pytest.approx(n / 100, abs=2)


def test_imu_and_gnss_overrides_start_from_the_scenarios_own():
    c = ScenarioConfig.from_dict({"scenario": "paper", "imu": {"gyro": {"range_deg_per_s": 500}},
                                  "gnss": {"rate_hz": 5}})
    np.testing.assert_allclose(c.imu.gyro.range, math.radians(500))
    np.testing.assert_allclose(c.imu.gyro.white_noise, ImuErrorParams.paper().gyro.white_noise)
    assert c.gnss.rate_hz == 5.0 and c.gnss.outages_s == GnssParams.paper().outages_s
    assert ScenarioConfig.from_dict({"scenario": "static", "gnss": False}).gnss is None


def test_unknown_config_keys_are_rejected_with_the_accepted_list():
    with pytest.raises(ValueError) as e:
        ScenarioConfig.from_dict({"scenario": "paper", "sead": 1})
    assert "sead" in str(e.value) and all(k in str(e.value) for k in CONFIG_KEYS)
    with pytest.raises(ValueError, match="scenario must be one of"):
        ScenarioConfig.from_dict({"scenario": "loop"})
    with pytest.raises(ValueError, match="speed_mps"):   # static start has no speed
        ScenarioConfig.from_dict({"scenario": "static", "start": {"speed_mps": 3}})
    with pytest.raises(ValueError, match="accepted keys"):
        ScenarioConfig.from_dict({"imu": {"gyro": {"noise": 1}}})
    with pytest.raises(ValueError, match="segments set their own"):
        ScenarioConfig.from_dict({"scenario": "turn", "duration_s": 5})


ROTOR = {"speed_hz": [[0, 80], [4, 200]], "gyro": {"amplitude_deg_per_s": 20, "harmonics": [0.5]},
         "accel": {"amplitude_g": 3, "harmonics": [0.5]}}


@pytest.mark.parametrize("rate", [1000.0, 8000.0])
def test_rotor_vibration_at_the_sensor_rate_follows_the_motor_speed_and_clips(rate):
    # ideal IMU at rest but a +-25 deg/s gyro range: the rotor's 20 + 10 deg/s peaks clip
    cfg = {"scenario": "static", "duration_s": 5.0, "rate_hz": rate, "gnss": None,
           "imu": {"base": "ideal", "gyro": {"range_deg_per_s": 25.0}}, "rotor": ROTOR}
    sim = Simulator(cfg)
    out = sim.run(chunk_s=0.37)
    t = (out["imu"]["t_ns"] - out["imu"]["t_ns"][0]) / 1e9
    f = np.interp(t, [0.0, 4.0], [80.0, 200.0])
    assert np.allclose(out["rotor"]["f_hz"], f) and np.array_equal(out["rotor"]["t_ns"], out["imu"]["t_ns"])
    c = np.where(t < 4.0, 80.0 * t + 15.0 * t ** 2, 80.0 * 4 + 15.0 * 16 + 200.0 * (t - 4.0))
    line = np.sin(2 * np.pi * c) + 0.5 * np.sin(4 * np.pi * c)
    u = out["truth"]["gyro"][:1] + np.radians(20.0) * line[:, None]    # every axis shakes
    expect = np.clip(u, -np.radians(25.0), np.radians(25.0))
    assert np.abs(out["imu"]["gyro"] - expect).max() < 1e-9
    at_range = np.abs(u) >= np.radians(25.0)
    clipped = (out["imu"]["flags"] & 1).astype(bool)
    assert at_range.any() and np.array_equal(clipped, at_range.any(axis=1))
    assert np.array_equal(sim.imu_model.clipped_count["gyro"], at_range.sum(axis=0))
    assert np.abs(out["imu"]["accel"][:, 0] - 3 * 9.80665 * line).max() < 1e-6


def test_a_bad_rotor_mapping_names_the_key():
    with pytest.raises(ValueError, match="rotor: speed_hz is required"):
        ScenarioConfig.from_dict({"rotor": {"gyro": {"amplitude_deg_per_s": 1}}})
    with pytest.raises(ValueError, match="rotor.gyro"):
        ScenarioConfig.from_dict({"rotor": {"speed_hz": [[0, 50]], "gyro": {"amplitude_g": 1}}})

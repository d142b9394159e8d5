"""The paper's A/B experiment (imuflow.experiment, `imuflow experiment paper`, pipelines/paper-ab.yaml).

References are independent of the code under test: textbook closed forms of free-inertial
error growth (short-term forms, Titterton & Weston 2004, chapter 12: a gyro bias b tilts the platform at b t,
the position error is g b t^3 / 6; white rate noise N gives g N sqrt(t^5 / 20); rate random
walk K gives g K sqrt(t^7 / 252); an accelerometer bias b gives b t^2 / 2 and white
specific-force noise N gives N sqrt(t^3 / 3)), the folding of a PSD by sampling, the service
manifests, and the pipeline run as separate processes.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from imuflow.experiment import stats, tables
from imuflow.experiment import chains as C
from imuflow.experiment import environments as E
from imuflow.experiment import free_inertial as FI
from imuflow.experiment import runner as R
from imuflow.sim.imu_params import ImuErrorParams, SensorErrors
from imuflow.units import DEG_PER_S

ROOT = Path(__file__).resolve().parents[1]
T = 30.0


def _gravity():
    from imuflow.ins.earth import gravity

    return float(gravity(math.radians(40.0), 5000.0))


def test_closed_form_reproduces_the_textbook_growth_laws():
    g = _gravity()
    n, b, k = 5e-4, 1e-3, 2e-5          # rad/sqrt(s), rad/s, rad/s/sqrt(s)
    na, ba = 4e-3, 0.02                  # m/s/sqrt(s), m/s^2
    p = ImuErrorParams(SensorErrors(white_noise=n, turn_on_bias_sigma=b, random_walk=k),
                       SensorErrors(white_noise=na, turn_on_bias_sigma=ba))
    cf = FI.free_inertial_closed_form(p, T=T, t_before=0.0)
    un = cf["sensor_unknown"]["terms"]
    assert un["gyro_white"][0] == pytest.approx(g * n * math.sqrt(T ** 5 / 20), rel=1e-3)
    assert un["gyro_turn_on"][0] == pytest.approx(g * b * T ** 3 / 6, rel=1e-3)
    assert un["gyro_random_walk"][0] == pytest.approx(g * k * math.sqrt(T ** 7 / 252), rel=1e-3)
    assert un["accel_white"][2] == pytest.approx(na * math.sqrt(T ** 3 / 3), rel=1e-3)
    assert un["accel_turn_on"][2] == pytest.approx(ba * T ** 2 / 2, rel=1e-3)
    # gyro errors do not reach the vertical to first order
    assert un["gyro_white"][2] == 0.0
    # with the sensor known at the start, the constant parts vanish, the noise stays
    kn = cf["sensor_known"]["terms"]
    assert "gyro_turn_on" not in kn and kn["gyro_white"] == un["gyro_white"]


def test_free_inertial_run_grows_as_g_b_t3_over_6():
    # a pure, fixed pitch-axis (body y) gyro bias on the paper's flight: deterministic
    b = 0.05 * DEG_PER_S
    from imuflow.sim.scenario import Simulator

    sim = Simulator({"scenario": "paper", "seed": 1, "duration_s": 160.0,
                     "imu": {"base": "ideal", "gyro": {"bias_deg_per_s": [0.0, 0.05, 0.0]}}})
    d = sim.run()
    ned = FI.free_inertial(d["imu"]["t_ns"], d["imu"]["gyro"], d["imu"]["accel"], d["truth"])
    expect = _gravity() * b * T ** 3 / 6            # 23.1 m
    assert abs(ned[0]) == pytest.approx(expect, rel=0.05)
    assert abs(ned[1]) < 0.05 * expect
    # the same run with the sensor errors known at the start stays on the truth
    corr = FI.sensor_errors_at(sim, d["truth"], d["imu"]["t_ns"])
    known = FI.free_inertial(d["imu"]["t_ns"], d["imu"]["gyro"], d["imu"]["accel"], d["truth"], correction=corr)
    assert np.all(np.abs(known) < 0.1)


def test_aliased_random_vibration_acts_as_white_noise_of_the_folded_density():
    # 90-110 Hz band sampled at 100 Hz: both halves fold onto 0-10 Hz, so the one-sided PSD near
    # 0 Hz is twice the band's; as white noise of two-sided density N^2 = S/2 = S_band
    env = ImuErrorParams.from_dict(E.ENVIRONMENTS["white+aliased"]["imu"])
    s_band = (E.GYRO_VIB_RMS_DEG_S * DEG_PER_S) ** 2 / 2 / 20.0
    n_eq = math.sqrt(s_band)
    cf = FI.free_inertial_closed_form(env)
    got = cf["sensor_known"]["terms"]["gyro_vibration_aliased"][0]
    assert got == pytest.approx(_gravity() * n_eq * math.sqrt(T ** 5 / 20), rel=0.02)
    # vibration that stays above the motion band and below Nyquist does not fold to 0 Hz
    above = FI.free_inertial_closed_form(ImuErrorParams.from_dict(E.ENVIRONMENTS["white+above"]["imu"]))
    assert "gyro_vibration_aliased" not in above["sensor_known"]["terms"]


def test_vibration_rule_gives_the_stated_rms():
    for kind in E.VIBRATION:
        g, a = E._vibration(kind)
        line = g["lines"][0]["amplitude_deg_per_s"]
        (f1, p1), (f2, _) = g["random"]["psd_deg2_per_s2_per_hz"]
        assert line ** 2 / 2 + p1 * (f2 - f1) == pytest.approx(E.GYRO_VIB_RMS_DEG_S ** 2)
        line = a["lines"][0]["amplitude_g"]
        (f1, p1), (f2, _) = a["random"]["psd_g2_per_hz"]
        assert line ** 2 / 2 + p1 * (f2 - f1) == pytest.approx(E.ACCEL_VIB_RMS_G ** 2)


def test_runner_runs_the_pipelines_nodes_with_their_parameters():
    """The in-process stages take the A/B graph's params (read here from the YAML over the
    manifests' defaults), and the chains are wirings of its nodes."""
    graph = yaml.safe_load((ROOT / "pipelines" / "paper-ab.yaml").read_text())
    nodes = {n["id"]: n for n in graph["nodes"]}

    def params(node):
        service = nodes[node]["service"]
        man = yaml.safe_load((ROOT / "services" / service / "service.yaml").read_text())
        d = {k: v["default"] for k, v in man["params"].items()}
        d.update(nodes[node].get("params", {}))
        return d

    for node in ("lpf", "wden", "ins_direct", "ins_pre", "eval_pre"):
        assert C.node_params(node) == params(node), node
    # a file named in a pipeline is relative to the pipeline file
    prior = (ROOT / "pipelines" / nodes["allan"]["params"]["prior"]).resolve()
    assert C.node_params("allan") == dict(params("allan"), prior=str(prior))
    assert C.PREFILTER == params("lpf") and C.WAVELET == params("wden")
    assert nodes["ins_pre"]["inputs"] == {"imu": "wden/imu", "gnss": "sim/gnss", "noise": "allan/model"}
    assert C.CHAINS["B"].fusion == "ins_pre" and C.CHAINS["B"].noise == "allan"
    assert C.CHAINS["A"].fusion == "ins_direct" and C.CHAINS["A"].noise == "datasheet"
    assert prior == C.PRIOR_MODEL.resolve() and prior.is_file()
    # the prior the allan node publishes is the model file's, marked as the prior
    prior = C.prior_model()
    assert prior["origin"] == "prior"
    assert prior["n_samples"] == json.loads(C.PRIOR_MODEL.read_text())["n_samples"]


def test_parse_variants_patterns_and_errors():
    names = [v.name for v in R.parse_variants(["paper/*"])]
    at_100 = [c for c in C.CHAINS if not C.CHAINS[c].sensor_rate]   # the 1 kHz chains decimate
    assert names == [f"paper/{c}" for c in at_100]
    ab = R.parse_variants(["A,B"])          # a chain alone means it in every environment it runs on
    at_100_envs = [e for e in E.ENVIRONMENTS if E.rate_hz(e) == E.FS_HZ]
    assert {v.chain for v in ab} == {"A", "B"} and len(ab) == 2 * len(at_100_envs)
    assert {v.chain for v in R.parse_variants(["*/B"])} == {"B"}
    with pytest.raises(ValueError, match="environment in"):
        R.parse_variants(["moon/A"])


@pytest.fixture(scope="module")
def two_seeds():
    return R.run_experiment([1, 2], ["paper/A", "paper/B", "white/A"], workers=1)


def test_two_seeds_structure_and_physical_sanity(two_seeds):
    res = two_seeds
    assert res["seeds"] == [1, 2] and res["variants"] == ["paper/A", "paper/B", "white/A"]
    cf = FI.free_inertial_closed_form()
    known_h = cf["sensor_known"]["horizontal_rms_m"]       # ~34 m: sensor exact at 120 s
    unknown_h = cf["sensor_unknown"]["horizontal_rms_m"]   # ~330 m: turn-on bias not estimated
    for r in res["results"]:
        gnss = r["env"]["paper"]["gnss"]["horizontal_rms_m"]
        for v in ("paper/A", "paper/B"):
            run = r["runs"][v]
            # a consistent filter's 0.9999 gate rejects 1e-4 of the good fixes (its NIS is
            # chi-square): about 0.03 of 270 per flight, at most one here
            assert run["fixes_used"] >= 260 and run["fixes_rejected"] <= 1
            # with GNSS the fused error is of the receiver's size, not more
            assert 0.2 * gnss < run["rms_horizontal_gnss_m"] < 1.5 * gnss
            o = run["outage"]
            assert 149.0 < o["end_s"] < 150.0
            # at the outage end: free-inertial growth from the state at 120 s, of the order of
            # the closed form with the sensor errors known, far below none known
            assert known_h / 10 < o["horizontal_m"] < 10 * known_h
            assert o["horizontal_m"] < unknown_h
            # altitude: the vertical accelerometer error only, metres
            assert abs(o["ned_m"][2]) < 20.0
            assert len(run["t_s"]) == len(run["ned_m"]) > 2900
        # white noise only: a smaller drift than the full paper IMU's bias instability allows
        assert r["runs"]["white/A"]["outage"]["horizontal_m"] < 10 * \
            FI.free_inertial_closed_form(ImuErrorParams.from_dict(E.ENVIRONMENTS["white"]["imu"]))[
                "sensor_known"]["horizontal_rms_m"]
        fr = r["env"]["paper"]["free_inertial_ned_m"]
        assert np.hypot(*fr["raw_sensor_known"][:2]) < 5 * known_h
        assert np.hypot(*fr["raw_sensor_unknown"][:2]) > np.hypot(*fr["raw_sensor_known"][:2])
    agg = stats.aggregate(res["results"], res["variants"])
    assert agg["paper/A"]["hor"]["n"] == 2
    table = tables.headline_table(res["results"], agg)
    assert table.count("\n") == 6 and "| 361 (derived) |" in table


def test_in_process_runner_equals_the_pipeline_of_services(tmp_path, two_seeds):
    """`imuflow run pipelines/paper-ab.yaml` (one process per stage, over Zenoh) gives the
    runner's numbers for seed 1."""
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "imuflow", "run", str(ROOT / "pipelines" / "paper-ab.yaml"),
                        "--out", str(out), "--no-rerun", "--quiet"], cwd=ROOT, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    runs = two_seeds["results"][0]["runs"]
    for report, v in (("nav_eval_direct.json", "paper/A"), ("nav_eval_pre.json", "paper/B")):
        s = json.loads((out / report).read_text())
        o = s["outages"][0]
        assert o["end_s"] == pytest.approx(runs[v]["outage"]["end_s"], abs=0.06)
        assert np.allclose(o["ned_m"], runs[v]["outage"]["ned_m"], atol=0.05), (v, o["ned_m"])
        assert s["rms_horizontal_gnss_m"] == pytest.approx(runs[v]["nav_eval"]["rms_horizontal_gnss_m"],
                                                           abs=0.02)


def test_cli_writes_the_report(tmp_path):
    from imuflow.cli import main

    out = tmp_path / "exp"
    rc = main(["experiment", "paper", "--seeds", "1", "--variants", "paper/A,paper/B", "--out", str(out),
               "--quiet", "--static-hours", "0.1", "--workers", "1", "--rrd"])
    assert rc == 0
    md = (out / "EXPERIMENT.md").read_text()
    for s in ("## The paper's figures beside ours", "## Why the numbers differ", "Table 3, gyro errors",
              "experiment/fig7_position_errors.png", "experiment/fig3_static_allan.png",
              "experiment/fig4_ft_stft_cwt.png", "experiment/fig6_wavelet_levels.png"):
        assert s in md, s
    for png in ("fig7_position_errors", "variants", "fig3_static_allan", "fig4_ft_stft_cwt",
                "fig6_wavelet_levels"):
        f = out / "experiment" / f"{png}.png"
        assert f.exists() and 10_000 < f.stat().st_size < 300_000, png
    res = json.loads((out / "results.json").read_text())
    assert res["aggregate"]["paper/A"]["hor"]["n"] == 1
    assert (out / "experiment.rrd").stat().st_size > 1000


def test_cli_rejects_an_unknown_variant(capsys):
    from imuflow.cli import main

    assert main(["experiment", "paper", "--variants", "paper/C", "--quiet"]) == 2
    assert "unknown variant" in capsys.readouterr().err

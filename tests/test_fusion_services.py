"""The fusion services in multi-process pipelines (real `imuflow run` processes, real Zenoh):
source_sim -> gnss_fusion -> nav_eval on the paper's flight with its GNSS outage; bad GNSS
fixes injected through the service; allan_monitor identifying the simulated IMU, publishing its
prior first, warning when the angle random walk doubles, and gnss_fusion taking its model.

References are independent of the services under test: the simulator's error parameters
(imuflow/sim/gnss.py GnssParams.paper(), imuflow/sim/imu_params.py ImuErrorParams.paper()), and
errors recomputed here from the recorded topics (truth against fixes and against the fused
track), not nav_eval's own numbers.
"""

import json
import math
import os
import re

import numpy as np
import pytest

from conftest import REPO, PipelineRun
from imuflow.io.mcap_io import iter_messages
from imuflow.msg.codec import codec
from imuflow.sim.gnss import GnssParams
from imuflow.sim.imu_params import ImuErrorParams

R_EARTH = 6_371_000.0   # m: a spherical Earth is ample for errors of metres
PRIOR = REPO / "recordings" / "paper-static" / "allan_model.json"


def recorded(path):
    """{"node/output": [Message, ...]} of the non-empty data messages in an MCAP file."""
    out = {}
    for topic, schema, _, data, _, _ in iter_messages(path):
        msg = codec(schema).decode(data)
        if len(msg) or schema == "AllanModel":
            out.setdefault("/".join(topic.split("/")[-2:]), []).append(msg)
    return out


def cat(msgs, *names):
    return [np.concatenate([m[n] for m in msgs]) for n in names]


def horizontal_error(t, lat, lon, truth):
    """Horizontal distance (m) of (lat, lon) deg at times t from the truth interpolated there."""
    tt, tlat, tlon = truth
    la, lo = np.interp(t, tt, tlat), np.interp(t, tt, tlon)
    dn = np.radians(lat - la) * R_EARTH
    de = np.radians(lon - lo) * R_EARTH * np.cos(np.radians(la))
    return np.hypot(dn, de)


def pythonpath(folder):
    return {"PYTHONPATH": f"{folder}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


# ---------------------------------------------------------------------------------------------
# (a) the paper's flight, shortened to 160 s so that its 120-150 s outage is inside


def test_paper_flight_fused_below_gnss_error_outage_detected_no_divergence(pipeline_run):
    pipe = {"name": "fa", "rerun": {"enabled": False},
            "record": {"path": "run/topics.mcap", "topics": ["**/gnss", "**/truth", "**/nav"]},
            "nodes": [
                {"id": "sim", "service": "source_sim",
                 "params": {"scenario": "paper", "duration_s": 160.0, "seed": 3, "truth_decimation": 10}},
                {"id": "ins", "service": "gnss_fusion", "inputs": {"imu": "sim/imu", "gnss": "sim/gnss"}},
                {"id": "eval", "service": "nav_eval", "inputs": {"nav": "ins/nav", "truth": "sim/truth"}}]}
    run = pipeline_run(pipe)
    with run:
        code, out = run.wait(timeout=900)   # as fast as it runs: over 300 s at load 12
    assert code == 0, out
    rep = json.loads((run.run_dir / "nav_eval.json").read_text())
    got = recorded(run.run_dir / "topics.mcap")
    truth = cat(got["sim/truth"], "sensor_time_ns", "lat_deg", "lon_deg")
    t_fix, flat, flon = cat(got["sim/gnss"], "sensor_time_ns", "lat_deg", "lon_deg")
    t_nav, lat, lon = cat(got["ins/nav"], "sensor_time_ns", "lat_deg", "lon_deg")
    std = np.concatenate([m["std"] for m in got["ins/nav"]]).reshape(-1, 15)

    # the GNSS error: nominal from the simulator's sigmas (white + Gauss-Markov per axis) and
    # as realised in this run at the fixes after the 10 s nav_eval leaves out for convergence
    h_acc = GnssParams.paper().accuracies[0]            # per horizontal axis, m
    nominal = h_acc * math.sqrt(2.0)                    # horizontal RMS, m (3.16 m)
    late = t_fix > t_fix[0] + 10e9
    realised = math.sqrt(np.mean(horizontal_error(t_fix[late], flat[late], flon[late], truth) ** 2))
    rms = rep["rms_horizontal_gnss_m"]
    print(f"\nfused RMS while GNSS valid {rms:.2f} m; GNSS RMS realised {realised:.2f} m, nominal "
          f"{nominal:.2f} m; outages {rep['outages']}")
    assert rms < nominal and rms < realised, (rms, nominal, realised)

    # nav_eval's RMS agrees with one recomputed here from the recorded track (valid rows only)
    e_nav = horizontal_error(t_nav, lat, lon, truth)
    t_rel = (t_nav - t_fix[0]) / 1e9
    valid = (t_rel > 10) & ~((t_rel > 120) & (t_rel < 151.5))
    assert abs(math.sqrt(np.mean(e_nav[valid] ** 2)) - rms) < 0.05 * rms

    # the outage: one, flagged from the last fix before 120 s plus outage_s (1.5 s), to the
    # first fix at 150 s
    assert len(rep["outages"]) == 1, rep["outages"]
    o = rep["outages"][0]
    assert 120.0 <= o["start_s"] <= 121.6 and 149.0 <= o["end_s"] <= 150.5, o

    # no divergence: through the outage the error stays inside the filter's own growing
    # 3-sigma (with a 2x margin: the cross terms are not sent, and the covariance of a
    # 30 s free-inertial run is only approximately linear), and once GNSS is back the
    # error returns within the GNSS's 3-sigma horizontal radius by the end of the run
    inside = (t_rel > 121) & (t_rel <= 150)
    sig_h = np.hypot(std[:, 0], std[:, 1])
    assert np.all(e_nav[inside] < 2 * 3 * sig_h[inside] + 3 * nominal), \
        (e_nav[inside].max(), sig_h[inside].max())
    assert rep["max_horizontal_m"] < 150.0
    assert e_nav[t_rel > 157].max() < 3 * nominal, e_nav[t_rel > 157]
    assert np.all(np.isfinite(lat[t_rel > 1])) and np.all(np.isfinite(std[t_rel > 1]))


# ---------------------------------------------------------------------------------------------
# plugin sources built on the simulator library (as a user's own stage would be)

PLUGIN = '''
import math
import numpy as np
from imuflow.msg.gnss import gnss_arrays
from imuflow.msg.imu import ACCEL, GYRO, imu_arrays
from imuflow.msg.nav import truth_arrays
from imuflow.sim.scenario import Simulator

JUMP_M = 1000.0


class SimWithFaults:
    """The simulator, with faults injected into chosen GNSS fixes and the gyro white noise
    raised from a chosen time."""

    MANIFEST = {
        "name": "sim_with_faults", "summary": "simulator with GNSS faults and a noise step",
        "source": True,
        "outputs": {"imu": {"schema": "ImuBatch"}, "gnss": {"schema": "GnssFix"},
                    "truth": {"schema": "NavState"}},
        "params": {
            "scenario": {"type": "str", "default": "straight"},
            "duration_s": {"type": "float", "default": 0.0},
            "seed": {"type": "int", "default": 1},
            "faults": {"type": "list", "default": [],
                       "help": "[[t_s, kind], ...]: kind fix_type, accuracy, jump or nan, on the "
                               "first fix at or after t_s"},
            "arw_factor": {"type": "float", "default": 1.0,
                           "help": "gyro angle random walk multiplied by this from arw_from_s"},
            "arw_from_s": {"type": "float", "default": 0.0},
        },
    }

    def __init__(self, node):
        p = node.params
        cfg = {"scenario": p["scenario"], "seed": p["seed"], "truth_decimation": 10}
        if p["duration_s"]:
            cfg["duration_s"] = p["duration_s"]
        self.node = node
        self.sim = Simulator(cfg)
        self.rate = self.sim.config.rate_hz
        self.faults = sorted((float(t), k) for t, k in p["faults"])
        # extra white noise making the total N factor x the simulated one
        n = np.asarray(self.sim.config.imu.gyro.white_noise)          # (3,) rad/sqrt(s)
        self.extra = n * math.sqrt(max(p["arw_factor"] ** 2 - 1.0, 0.0)) * math.sqrt(self.rate)
        self.rng = np.random.default_rng(12345)

    def run(self):
        node, p = self.node, self.node.params
        t0 = None
        for chunk in self.sim.chunks(1.0):
            if node.stopping:
                break
            imu = chunk["imu"]
            t = imu["t_ns"]
            t0 = int(t[0]) if t0 is None else t0
            gyro = imu["gyro"].copy()
            later = (t - t0) / 1e9 >= p["arw_from_s"]
            if p["arw_factor"] != 1.0 and later.any():
                gyro[later] += self.rng.normal(0.0, self.extra, (int(later.sum()), 3))
            done = chunk["t_end_ns"] - 1
            node.send("imu", imu_arrays(t, gyro, imu["accel"]),
                      {"sensor_id": "sim", "frame": "FRD", "nominal_rate_hz": self.rate}, done)
            fixes = {k: np.array(v, copy=True) for k, v in chunk["gnss"].items()}
            for i in range(len(fixes["t_ns"])):
                if self.faults and (fixes["t_ns"][i] - t0) / 1e9 >= self.faults[0][0]:
                    kind = self.faults.pop(0)[1]
                    if kind == "fix_type":
                        fixes["fix_type"][i] = 2
                    elif kind == "accuracy":
                        fixes["h_acc_m"][i] = 5000.0
                    elif kind == "jump":
                        fixes["lat_deg"][i] += math.degrees(JUMP_M / 6_371_000.0)
                    elif kind == "nan":
                        fixes["lat_deg"][i] = math.nan
                    node.log.info("fault %s on the fix at %.1f s", kind, (fixes["t_ns"][i] - t0) / 1e9)
            node.send("gnss", gnss_arrays(fixes) if len(fixes["t_ns"]) else None,
                      {"sensor_id": "sim"}, done)
            if len(chunk["truth"]["t_ns"]):
                node.send("truth", truth_arrays(chunk["truth"]), {"kind": "truth"})
'''


# ---------------------------------------------------------------------------------------------
# (b) bad fixes through the service


def test_bad_fixes_are_skipped_counted_and_a_jump_is_gated(pipeline_run, tmp_path):
    (tmp_path / "fusionplugins.py").write_text(PLUGIN)
    faults = [[40, "fix_type"], [50, "accuracy"], [60, "jump"], [70, "nan"]]
    pipe = {"name": "fb", "rerun": {"enabled": False},
            "record": {"path": "run/topics.mcap", "topics": ["**/truth", "**/nav"]},
            "nodes": [
                {"id": "sim", "service": "fusionplugins:SimWithFaults",
                 "params": {"scenario": "straight", "faults": faults}},   # 120 s at 300 m/s
                {"id": "ins", "service": "gnss_fusion", "inputs": {"imu": "sim/imu", "gnss": "sim/gnss"}}]}
    run = pipeline_run(pipe, env=pythonpath(tmp_path))
    with run:
        code, out = run.wait(timeout=900)   # as fast as it runs: over 300 s at load 12
    assert code == 0, out
    ins = run.summary()["nodes"]["ins"]
    c = ins["counters"]
    assert c["fix_skipped_fix_type"] == 1 and c["ekf_fixes_skipped_fix_type"] == 1, c
    assert c["fix_skipped_accuracy"] == 1 and c["ekf_fixes_skipped_accuracy"] == 1, c
    assert c["fix_skipped_nan"] == 1 and c["ekf_fixes_skipped_nan"] == 1, c
    assert c["ekf_fixes_rejected_gate"] == 1, c          # the 1 km jump, and only it
    # every other fix used (or spent on the alignment, or arriving before it)
    others = (c["ekf_fixes_used"] + c.get("ekf_fixes_used_for_alignment", 0)
              + c.get("ekf_fixes_before_alignment", 0))
    assert others + 4 == c["ekf_fixes_received"], {k: v for k, v in c.items() if "fix" in k}
    warned = " ".join(ins["warnings"])
    for what in ("skipped fix type", "skipped accuracy", "skipped nan"):
        assert what in warned, ins["warnings"]
    # the jump did not pull the track: the fused error stays at the GNSS level throughout
    got = recorded(run.run_dir / "topics.mcap")
    truth = cat(got["sim/truth"], "sensor_time_ns", "lat_deg", "lon_deg")
    t_nav, lat, lon = cat(got["ins/nav"], "sensor_time_ns", "lat_deg", "lon_deg")
    ok = np.isfinite(lat)
    err = horizontal_error(t_nav[ok], lat[ok], lon[ok], truth)
    settled = (t_nav[ok] - t_nav[0]) / 1e9 > 10
    assert err[settled].max() < 3 * GnssParams().accuracies[0] * math.sqrt(2), err[settled].max()


# ---------------------------------------------------------------------------------------------
# (c) allan_monitor on static data, and gnss_fusion using its model


def gyro_n_true():
    return np.asarray(ImuErrorParams.paper().gyro.white_noise)   # (3,) rad/sqrt(s)


@pytest.fixture(scope="module")
def static_run(tmp_path_factory):
    """20 min of the paper's IMU at rest -> allan_monitor (told it is static) -> its model into
    gnss_fusion; run once for the tests below."""
    pipe = {"name": "fc", "rerun": {"enabled": False},
            "record": {"path": "run/topics.mcap", "topics": ["**/model"]},
            "nodes": [
                {"id": "sim", "service": "source_sim",
                 "params": {"scenario": "static", "duration_s": 1200.0, "rate_hz": 100.0,
                            "speed": 0.0, "truth_decimation": 100}},
                {"id": "allan", "service": "allan_monitor", "inputs": {"imu": "sim/imu"},
                 "params": {"assume_static": True, "update_interval_s": 60.0}},
                {"id": "ins", "service": "gnss_fusion",
                 "inputs": {"imu": "sim/imu", "gnss": "sim/gnss", "noise": "allan/model"},
                 "params": {"align": "static"}}]}
    run = PipelineRun(tmp_path_factory.mktemp("static"), pipe)
    with run:
        code, out = run.wait(timeout=900)   # as fast as it runs: over 300 s at load 12
    assert code == 0, out
    models = recorded(run.run_dir / "topics.mcap")["allan/model"]
    return run, models


def test_allan_monitor_identifies_the_simulated_arw_and_the_fusion_uses_its_model(static_run):
    run, models = static_run
    assert len(models) >= 15, len(models)                 # one a minute after the first 60 s
    last = models[-1].fields
    assert last.sensor_id == "live" and last.static_data and last.samples >= 119_000
    for ax, n_true in zip(last.axes[:3], gyro_n_true()):
        assert ax.axis.startswith("gyro") and ax.n.valid and ax.n.unit == "rad/sqrt(s)"
        # the deviation itself: at tau = 0.01 s white noise is 99.8 % of the gyro's Allan
        # variance, so ADEV = N / sqrt(tau) there, inside its confidence interval (x3)
        i = int(np.argmin(np.abs(np.asarray(ax.tau_s) - 0.01)))
        want = n_true / math.sqrt(ax.tau_s[i])
        half = (ax.adev_hi[i] - ax.adev_lo[i]) / 2
        assert abs(ax.adev[i] - want) < 3 * half + 0.002 * want, (ax.axis, ax.adev[i], want, half)
        # the identified N within 3 % of the simulated one (its stated 68 % bounds are tighter than
        # the fit's bias over 0.01-2.56 s: a known shortfall reported on issue 5)
        assert abs(ax.n.value / n_true - 1) < 0.03, (ax.axis, ax.n.value, n_true)
    s = run.summary()["nodes"]
    assert not [w for w in s["allan"]["warnings"] if "baseline" in w], s["allan"]["warnings"]
    # the fusion took the models: its status names the newest, with the ARW from it
    info = s["ins"]["info"]["noise_model"]
    m = re.match(r"Allan model #(\d+) \((\d+) samples\): gyro ARW ([0-9.e+-]+) rad/sqrt\(s\)", info)
    assert m, info
    assert int(m.group(1)) == len(models) and int(m.group(2)) == last.samples, (info, len(models))
    assert abs(float(m.group(3)) / np.mean([ax.n.value for ax in last.axes[:3]]) - 1) < 0.01, info
    assert "Allan model #1" in (run.run_dir / "logs" / "ins.log").read_text()


def test_allan_monitor_publishes_its_prior_first_and_warns_when_the_arw_doubles(pipeline_run, tmp_path):
    (tmp_path / "fusionplugins.py").write_text(PLUGIN)
    prior = json.loads(PRIOR.read_text())
    prior = prior.get("result", prior)
    pipe = {"name": "fd", "rerun": {"enabled": False},
            "record": {"path": "run/topics.mcap", "topics": ["**/model"]},
            "nodes": [
                {"id": "sim", "service": "fusionplugins:SimWithFaults",
                 "params": {"scenario": "static", "duration_s": 600.0, "arw_factor": 2.0,
                            "arw_from_s": 400.0}},
                {"id": "allan", "service": "allan_monitor", "inputs": {"imu": "sim/imu"},
                 # the baseline from the first 300 s; departures judged on 60 s windows against
                 # it at tau <= 1 s: a doubled ARW doubles the ADEV there, so warn above 1.5x
                 "params": {"assume_static": True, "prior": str(PRIOR), "baseline_s": 300.0,
                            "recent_s": 60.0, "departure_factor": 1.5, "update_interval_s": 10.0}}]}
    run = pipeline_run(pipe, env=pythonpath(tmp_path))
    with run:
        code, out = run.wait(timeout=900)   # as fast as it runs: over 300 s at load 12
    assert code == 0, out
    models = recorded(run.run_dir / "topics.mcap")["allan/model"]
    first = models[0].fields
    assert first.sensor_id == "prior" and first.samples == prior["n_samples"], first.sensor_id
    assert [ax.n.value for ax in first.axes] == [a["terms"]["N"]["value"] for a in prior["axes"]]
    # 600 s of live data never outweighs a 7 h prior: it stays the only model published
    assert len(models) == 1
    warnings = run.summary()["nodes"]["allan"]["warnings"]
    departed = {w.split(":")[0] for w in warnings if "x its baseline" in w}
    assert departed == {"gyro_x", "gyro_y", "gyro_z"}, warnings      # the accel did not change
    for w in warnings:
        if "x its baseline" in w:
            # at the reference tau (0.64 s) white noise is ~87 % of the Allan variance of the
            # paper's gyro (N^2/tau against (0.664 B)^2), so a doubled N raises the ADEV there
            # by at most sqrt((4 x 0.87 + 0.13) / 1) = 1.9; the first window that warns may
            # straddle the change
            ratio = float(re.search(r"is ([0-9.]+) x its baseline", w).group(1))
            assert 1.5 < ratio < 2.1, w

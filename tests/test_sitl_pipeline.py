"""pipelines/sitl-tlog.yaml end to end: a real ArduPilot SITL telemetry log through
source_mavlink -> gnss_fusion -> nav_eval, the fused track checked against the simulator's own
truth (SIMSTATE) and against the GNSS fixes' error on the same reference, computed here from the
recorded topics (not by nav_eval); nav_eval's difference from the autopilot's own estimate
(GLOBAL_POSITION_INT) checked against the same computation."""

import json
import math

import numpy as np
import pytest
import yaml

from conftest import REPO, SHARED_DATA, concat, recorded_topics

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"
pytestmark = pytest.mark.skipif(not TLOG.exists(), reason=f"reference log {TLOG} not present "
                                "(it lives in ../shared/data beside the checkout)")

R_EARTH = 6_371_000.0   # m; a spherical Earth is ample for errors of metres over 1 km


def horizontal_error(t, lat, lon, t_ref, lat_ref, lon_ref, max_gap_s=0.5):
    """Horizontal distance (m) of (lat, lon) deg at times t from the reference linearly
    interpolated to t; NaN where the reference has no sample within max_gap_s on each side."""
    j = np.clip(np.searchsorted(t_ref, t), 1, len(t_ref) - 1)
    ok = ((t - t_ref[j - 1]) <= max_gap_s * 1e9) & ((t_ref[j] - t) <= max_gap_s * 1e9) \
        & (t >= t_ref[0]) & (t <= t_ref[-1]) & np.isfinite(lat)
    la = np.interp(t, t_ref, lat_ref)
    lo = np.interp(t, t_ref, lon_ref)
    dn = np.radians(lat - la) * R_EARTH
    de = np.radians(lon - lo) * R_EARTH * np.cos(np.radians(la))
    return np.where(ok, np.hypot(dn, de), np.nan)


def test_sitl_log_fused_against_simstate_does_not_diverge(pipeline_run):
    pipe = yaml.safe_load((REPO / "pipelines" / "sitl-tlog.yaml").read_text())
    pipe["rerun"] = {"enabled": False}
    pipe["record"] = {"path": "run/topics.mcap", "topics": ["**"]}
    pipe["nodes"][0]["params"]["url"] = str(TLOG)
    run = pipeline_run(pipe)
    with run:
        code, out = run.wait(timeout=300)
    assert code == 0, out
    s = run.summary()
    ins = s["nodes"]["ins"]["counters"]
    # GPS_RAW_INT here states no accuracy (h_acc 0): every fix gets the stated default ...
    assert ins["fix_default_h_acc"] == ins["ekf_fixes_received"] == 799, ins
    # ... and is used: none skipped (no fix arrives too late for the roll-back), at most a
    # couple rejected by the gate after the log's 3.4 s IMU dropout
    skipped = sum(v for k, v in ins.items() if k.startswith("ekf_fixes_skipped"))
    assert skipped == 0 and ins["ekf_fixes_used"] >= 790, ins

    rep = json.loads((run.run_dir / "nav_eval.json").read_text())
    assert rep["vertical"].startswith("not compared")           # SIMSTATE has no altitude
    assert math.isnan(rep["rms_ned_gnss_m"][2])

    got = recorded_topics(run.run_dir / "topics.mcap")
    t_ref, lat_ref, lon_ref = concat(got["mav/truth"], "sensor_time_ns", "lat_deg", "lon_deg")
    t_nav, lat, lon = concat(got["ins/nav"], "sensor_time_ns", "lat_deg", "lon_deg")
    t_fix, flat, flon = concat(got["mav/gnss"], "sensor_time_ns", "lat_deg", "lon_deg")
    e_nav = horizontal_error(t_nav, lat, lon, t_ref, lat_ref, lon_ref)
    e_fix = horizontal_error(t_fix, flat, flon, t_ref, lat_ref, lon_ref)
    last = t_nav[np.isfinite(e_nav)] > t_nav[-1] - 20e9
    e_nav, e_fix = e_nav[np.isfinite(e_nav)], e_fix[np.isfinite(e_fix)]
    # nav rows at the IMU samples (~3.8 Hz, below output_rate_hz) where a reference is near
    assert e_nav.size > 600 and e_fix.size > 600, (e_nav.size, e_fix.size)
    rms_nav = math.sqrt(np.mean(e_nav ** 2))
    rms_fix = math.sqrt(np.mean(e_fix ** 2))
    print(f"\nSITL vs SIMSTATE: fused RMS {rms_nav:.2f} m (max {e_nav.max():.1f} m, last 20 s "
          f"max {e_nav[last].max():.1f} m), GNSS RMS {rms_fix:.2f} m; nav_eval: RMS while "
          f"GNSS valid {rep['rms_horizontal_gnss_m']:.2f} m, max {rep['max_horizontal_m']:.1f} m")
    # does not diverge:
    # - over the whole log no worse than the GNSS fixes themselves by more than a factor 2;
    assert rms_nav < 2.0 * rms_fix, (rms_nav, rms_fix)
    # - the worst error bounded by the log's longest IMU dropout (4.0 s) run free-inertial with
    #   telemetry-rate samples of a manoeuvring vehicle (acceleration errors up to ~3 m/s^2:
    #   0.5 * 3 * 4^2 = 24 m) plus the GNSS's own 3-sigma (~10 m): 50 m;
    assert e_nav.max() < 50.0, e_nav.max()
    # - at the end (GNSS present) back within the GNSS's 3-sigma horizontal radius,
    #   3 x 2.42 m x sqrt(2) = 10.3 m
    assert e_nav[last].max() < 10.3, e_nav[last].max()
    # nav_eval (interpolating the reference its own way, leaving out flagged outages and
    # the first 10 s) agrees with this computation
    assert rep["rms_horizontal_gnss_m"] < 1.2 * rms_nav + 0.5
    # the autopilot's own estimate: compared as a difference, labelled so, horizontally (its
    # altitude is MSL), and close to what the recorded topics give
    d = rep["reference"]
    assert rep["label"] == "error against the truth"
    assert d["compared_with"] == "reference" and d["label"] == "difference from the autopilot's estimate"
    assert d["vertical"].startswith("not compared")
    t_ap, lat_ap, lon_ap = concat(got["mav/reference"], "sensor_time_ns", "lat_deg", "lon_deg")
    e_ap = horizontal_error(t_nav, lat, lon, t_ap, lat_ap, lon_ap)
    rms_ap = math.sqrt(np.nanmean(e_ap ** 2))
    print(f"difference from the autopilot's estimate: RMS {rms_ap:.2f} m; nav_eval (GNSS valid) "
          f"{d['rms_horizontal_gnss_m']:.2f} m")
    assert d["rms_horizontal_gnss_m"] < 1.2 * rms_ap + 0.5
    assert s["nodes"]["eval"]["info"]["reference_summary"].startswith(
        "difference from the autopilot's estimate")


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


def first_aligned_after_first_fix(got):
    """Seconds from the first 3D fix to the first finite navigation row of a run's topics."""
    t_fix, fix_type = concat(got["mav/gnss"], "sensor_time_ns", "fix_type")
    t_nav, lat = concat(got["ins/nav"], "sensor_time_ns", "lat_deg")
    return (t_nav[np.isfinite(lat)][0] - t_fix[fix_type >= 3][0]) / 1e9


def test_sitl_log_aligns_by_itself_and_follows_simstate(pipeline_run):
    """No heading and no noise block in the pipeline: the filter aligns from the
    magnetometer within 10 s of the first 3D fix, uses at least 95 % of the fixes and stays
    within 5 m RMS of the simulator's truth."""
    pipe = yaml.safe_load((REPO / "pipelines" / "sitl-tlog.yaml").read_text())
    ins_params = next(n for n in pipe["nodes"] if n["id"] == "ins").get("params", {})
    assert not {"heading_deg", "noise", "noise_preset", "align"} & set(ins_params), ins_params
    pipe["rerun"] = {"enabled": False}
    pipe["record"] = {"path": "run/topics.mcap", "topics": ["**"]}
    pipe["nodes"][0]["params"]["url"] = str(TLOG)
    run = pipeline_run(pipe)
    with run:
        code, out = run.wait(timeout=300)
    assert code == 0, out
    s = run.summary()
    node = s["nodes"]["ins"]
    ins, info = node["counters"], node["info"]
    # GPS_RAW_INT here states no accuracy (h_acc 0, vel_acc 0) but its DOP: every fix gets
    # uere_m x HDOP (VDOP) and the default speed accuracy, and has no vertical velocity:
    # measured horizontally
    assert ins["fix_h_acc_from_hdop"] == ins["fix_v_acc_from_vdop"] == ins["fix_default_s_acc"] \
        == ins["fix_velocity_2d"] == ins["ekf_fixes_received"] == 799, ins
    assert "fix_default_h_acc" not in ins, ins
    assert info["alignment"].startswith("aligned (mag chosen by auto)"), info
    assert "snapshots" in info["imu_sampling"] and "mean sea level" in info["alt_datum"], info
    skipped = sum(v for k, v in ins.items() if k.startswith("ekf_fixes_skipped"))
    assert skipped == 0 and ins["ekf_fixes_used"] >= 0.95 * 799, ins

    rep = json.loads((run.run_dir / "nav_eval.json").read_text())
    assert rep["vertical"].startswith("not compared")           # SIMSTATE has no altitude
    assert rep["rms_ned_gnss_m"][2] is None                    # strict JSON: not compared

    got = recorded_topics(run.run_dir / "topics.mcap")
    delay = first_aligned_after_first_fix(got)
    t_ref, lat_ref, lon_ref = concat(got["mav/truth"], "sensor_time_ns", "lat_deg", "lon_deg")
    t_nav, lat, lon = concat(got["ins/nav"], "sensor_time_ns", "lat_deg", "lon_deg")
    t_fix, flat, flon = concat(got["mav/gnss"], "sensor_time_ns", "lat_deg", "lon_deg")
    e_nav = horizontal_error(t_nav, lat, lon, t_ref, lat_ref, lon_ref)
    e_fix = horizontal_error(t_fix, flat, flon, t_ref, lat_ref, lon_ref)
    e_nav, e_fix = e_nav[np.isfinite(e_nav)], e_fix[np.isfinite(e_fix)]
    assert e_nav.size > 600 and e_fix.size > 600, (e_nav.size, e_fix.size)
    rms_nav = math.sqrt(np.mean(e_nav ** 2))
    rms_fix = math.sqrt(np.mean(e_fix ** 2))
    print(f"\nSITL vs SIMSTATE: aligned {delay:.1f} s after the first 3D fix, fixes used "
          f"{ins['ekf_fixes_used']} of 799; fused RMS {rms_nav:.2f} m (max {e_nav.max():.1f} m), "
          f"GNSS RMS {rms_fix:.2f} m; nav_eval: RMS while GNSS valid "
          f"{rep['rms_horizontal_gnss_m']:.2f} m")
    assert 0 <= delay <= 10.0, delay
    assert rms_nav <= 5.0, (rms_nav, rms_fix)
    # the worst error: the log's IMU dropouts (up to 4.0 s of a manoeuvring vehicle) are
    # integrated with the motion not seen, so the fixes within and after them are taken; the
    # GNSS's own 3-sigma radius is 3 x 2.42 m x sqrt(2) = 10.3 m
    assert e_nav.max() < 15.0, e_nav.max()
    # nav_eval (interpolating the reference its own way, leaving out flagged outages and
    # the first 10 s) agrees with this computation
    assert rep["rms_horizontal_gnss_m"] < 1.2 * rms_nav + 0.5
    # the autopilot's own estimate: compared as a difference, labelled so, close to what the
    # recorded topics give, and vertically too: its altitude is above mean sea level, as the
    # fused heights are here (GPS_RAW_INT without alt_ellipsoid), so like is compared with like
    d = rep["reference"]
    assert rep["label"] == "error against the truth"
    assert d["compared_with"] == "reference" and d["label"] == "difference from the autopilot's estimate"
    assert "vertical" not in d and math.isfinite(d["rms_ned_gnss_m"][2]), d
    t_ap, lat_ap, lon_ap = concat(got["mav/reference"], "sensor_time_ns", "lat_deg", "lon_deg")
    e_ap = horizontal_error(t_nav, lat, lon, t_ap, lat_ap, lon_ap)
    rms_ap = math.sqrt(np.nanmean(e_ap ** 2))
    print(f"difference from the autopilot's estimate: RMS {rms_ap:.2f} m; nav_eval (GNSS valid) "
          f"{d['rms_horizontal_gnss_m']:.2f} m horizontal, {d['rms_ned_gnss_m'][2]:.2f} m down")
    assert d["rms_horizontal_gnss_m"] < 1.2 * rms_ap + 0.5
    assert s["nodes"]["eval"]["info"]["reference_summary"].startswith(
        "difference from the autopilot's estimate")


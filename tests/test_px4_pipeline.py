"""pipelines/px4-ulog.yaml end to end: the shared PX4 SITL ULog through source_ulog ->
gnss_fusion -> nav_eval twice (against the simulator's truth and against EKF2), real
`imuflow run` processes over Zenoh; the fused track checked against the truth and the GNSS
fixes computed here from the recorded topics and pyulog, not by nav_eval."""

import json
import math

import numpy as np
import pytest
import yaml
from pyulog import ULog

from conftest import REPO, SHARED_DATA, concat, recorded_topics

ULG = SHARED_DATA / "px4" / "sample_logging_tagged_and_default_params.ulg"
pytestmark = pytest.mark.skipif(not ULG.exists(), reason=f"reference log {ULG} not present "
                                "(it lives in ../shared/data beside the checkout)")

R_EARTH = 6_371_000.0   # m; a sphere is ample for centimetres over metres


def horizontal_m(lat, lon, lat_ref, lon_ref):
    dn = np.radians(lat - lat_ref) * R_EARTH
    de = np.radians(lon - lon_ref) * R_EARTH * np.cos(np.radians(lat_ref))
    return np.hypot(dn, de)


def yaw_of(w, x, y, z):
    """Heading (rad) of body-to-NED quaternions [w, x, y, z]: the yaw of Z-Y-X Euler angles."""
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def run_px4_pipeline(pipeline_run, log):
    """pipelines/px4-ulog.yaml on ``log``, every topic recorded; (run, summary nodes)."""
    pipe = yaml.safe_load((REPO / "pipelines" / "px4-ulog.yaml").read_text())
    pipe["record"] = {"path": "run/topics.mcap", "topics": ["**"]}
    pipe["nodes"][0]["params"]["path"] = str(log)
    run = pipeline_run(pipe, "--no-rerun")
    with run:
        code, out = run.wait(timeout=300)
    assert code == 0, out
    return run, run.summary()["nodes"]


def test_the_px4_sitl_log_fused_matches_the_truth_and_ekf2(pipeline_run):
    run, nodes = run_px4_pipeline(pipeline_run, ULG)
    src, ins = nodes["px4"]["counters"], nodes["ins"]["counters"]
    gps = ULog(str(ULG), ["vehicle_gps_position"]).get_dataset("vehicle_gps_position").data
    fix = gps["fix_type"]
    assert src["sent_imu"] == 2028 and src["sent_gnss"] == len(fix) == 190
    # fixes without a position (fix_type 0/1) and 2D fixes are skipped, every 3D fix is used
    assert ins["ekf_fixes_skipped_nan"] == int(np.sum(fix < 2))
    assert ins["ekf_fixes_skipped_fix_type"] == int(np.sum(fix == 2))
    assert ins["ekf_fixes_used"] + ins["ekf_fixes_used_for_alignment"] == int(np.sum(fix >= 3))

    got = recorded_topics(run.run_dir / "topics.mcap")
    assert sum(len(m) for m in got["px4/mag"]) == src["sent_mag"] == 159
    assert {m.fields.kind for m in got["px4/truth"]} == {"truth"}
    assert {m.fields.kind for m in got["px4/reference"]} == {"reference"}
    t, lat, lon, vel_d, qw = concat(got["ins/nav"], "sensor_time_ns", "lat_deg", "lon_deg",
                                 "vel_d", "quat_w")
    # the heading from the log's own magnetometer with the WMM declination (align: auto, the
    # vehicle standing still), against the simulator's attitude
    assert nodes["ins"]["info"]["alignment"].startswith("aligned (mag chosen by auto)"), nodes["ins"]
    yaw, yaw_truth = (np.degrees(yaw_of(*concat(got[topic], "quat_w", "quat_x", "quat_y", "quat_z")))
                      for topic in ("ins/nav", "px4/truth"))
    first = np.flatnonzero(np.isfinite(lat))[0]
    assert abs((yaw[first] - yaw_truth[0] + 180.0) % 360.0 - 180.0) < 2.0, (yaw[first], yaw_truth[0])
    aligned = np.isfinite(lat)
    t_align = t[aligned][0]
    first_3d = int(gps["timestamp"][fix >= 3][0]) * 1000
    assert first_3d <= t_align < first_3d + 200_000_000
    # after the alignment every row is a finite navigation solution
    assert aligned[t >= t_align].all() and np.isfinite(vel_d[aligned]).all()
    assert np.isfinite(qw[aligned]).all()

    # against the simulator's truth (interpolated here) and the fixes' own error
    tt, tlat, tlon = concat(got["px4/truth"], "sensor_time_ns", "lat_deg", "lon_deg")
    inside = aligned & (t <= tt[-1])
    e_nav = horizontal_m(lat[inside], lon[inside], np.interp(t[inside], tt, tlat),
                         np.interp(t[inside], tt, tlon))
    tf, flat, flon = concat(got["px4/gnss"], "sensor_time_ns", "lat_deg", "lon_deg")
    f3 = (tf >= first_3d) & (tf <= tt[-1])
    e_fix = horizontal_m(flat[f3], flon[f3], np.interp(tf[f3], tt, tlat),
                         np.interp(tf[f3], tt, tlon))
    rms_nav, rms_fix = math.sqrt(np.mean(e_nav ** 2)), math.sqrt(np.mean(e_fix ** 2))
    eph = gps["eph"][fix >= 3]
    print(f"\nPX4 SITL: aligned at {t_align / 1e9:.3f} s (first 3D fix {first_3d / 1e9:.3f} s); "
          f"fused vs truth RMS {rms_nav * 100:.1f} cm (max {e_nav.max() * 100:.1f} cm), GNSS "
          f"vs truth {rms_fix * 100:.1f} cm, stated eph {eph.min():.2f}-{eph.max():.2f} m")
    # the filter does not add error to the fixes' beyond its own noise: within twice theirs
    # plus a centimetre, and far inside their stated 1-sigma
    assert rms_nav < 2 * rms_fix + 0.01, (rms_nav, rms_fix)
    assert e_nav.max() < eph.min()

    rep = json.loads((run.run_dir / "nav_eval.json").read_text())
    assert rep["vertical"].startswith("not compared")          # the SITL truth has no altitude
    assert rep["rms_horizontal_gnss_m"] == pytest.approx(rms_nav, rel=0.5, abs=0.005)
    ekf2 = json.loads((run.run_dir / "nav_eval_ekf2.json").read_text())
    # EKF2 has a global origin only from 10.0 s: the difference over its last second, in 3D
    assert ekf2["first_estimate_s"] >= 10.0 and math.isfinite(ekf2["rms_3d_gnss_m"])
    assert ekf2["max_3d_m"] < eph.min()
    # named for what they are: an error against the truth, a difference from EKF2
    assert rep["label"] == "error against the truth"
    assert ekf2["compared_with"] == "reference"
    assert ekf2["label"] == "difference from the autopilot's estimate"


SMALL = SHARED_DATA / "px4" / "sample_log_small.ulg"


def tilt_compensated_heading_deg(f, m, declination_deg):
    """Heading (deg) of a still FRD body from its mean specific force ``f`` and field ``m``:
    roll and pitch from the specific force, the field levelled, plus the declination."""
    roll, pitch = math.atan2(-f[1], -f[2]), math.atan2(f[0], math.hypot(f[1], f[2]))
    xh = m[0] * math.cos(pitch) + (m[1] * math.sin(roll) + m[2] * math.cos(roll)) * math.sin(pitch)
    yh = m[1] * math.cos(roll) - m[2] * math.sin(roll)
    return math.degrees(math.atan2(-yh, xh)) + declination_deg


@pytest.mark.skipif(not SMALL.exists(), reason=f"reference log {SMALL} not present")
def test_the_real_cubeorange_log_navigates_on_its_fixes_and_says_ekf2_had_no_position(pipeline_run):
    """A real PX4 vehicle on the ground (6.5 s): aligned from levelling and its magnetometer,
    finite navigation from the alignment to the end, within 3 m of the receiver's fixes; EKF2
    never had a horizontal position in this log (vehicle_local_position xy_valid false), so
    the evaluation says that instead of comparing."""
    from pygeomag import GeoMag

    run, nodes = run_px4_pipeline(pipeline_run, SMALL)
    log = ULog(str(SMALL), ["sensor_combined", "vehicle_gps_position", "vehicle_magnetometer",
                            "vehicle_local_position"])
    sc, gps, mag, lpos = (log.get_dataset(n).data for n in ("sensor_combined", "vehicle_gps_position",
                                                             "vehicle_magnetometer",
                                                             "vehicle_local_position"))
    src = nodes["px4"]["counters"]
    assert (src["sent_imu"], src["sent_gnss"], src["sent_mag"]) == \
        (len(sc["timestamp"]), len(gps["timestamp"]), len(mag["timestamp"]))
    assert nodes["ins"]["info"]["alignment"].startswith("aligned (mag chosen by auto)"), nodes["ins"]

    got = recorded_topics(run.run_dir / "topics.mcap")
    t, lat, lon, qw, qx, qy, qz = concat(got["ins/nav"], "sensor_time_ns", "lat_deg", "lon_deg",
                                         "quat_w", "quat_x", "quat_y", "quat_z")
    aligned = np.isfinite(lat)
    t_align = t[aligned][0]
    assert t_align - sc["timestamp"][0] * 1000 < 2_000_000_000      # about 1 s of levelling
    assert aligned[t >= t_align].all() and t[-1] >= sc["timestamp"][-1] * 1000 - 200_000_000
    # the heading: a tilt-compensated compass computed here over the same first second
    t0 = sc["timestamp"][0]
    f = [sc[f"accelerometer_m_s2[{i}]"][sc["timestamp"] < t0 + 1_000_000].mean() for i in range(3)]
    m = [mag[f"magnetometer_ga[{i}]"][mag["timestamp"] < t0 + 1_000_000].mean() for i in range(3)]
    year = int(nodes["ins"]["info"]["alignment"].split("WMM ")[1][:4])
    decl = GeoMag().calculate(glat=gps["lat"][0] / 1e7, glon=gps["lon"][0] / 1e7,
                              alt=gps["alt"][0] / 1e6, time=year + 0.5,
                              allow_date_outside_lifespan=True).d
    expected = tilt_compensated_heading_deg(f, m, decl)
    yaw = math.degrees(yaw_of(qw[aligned][0], qx[aligned][0], qy[aligned][0], qz[aligned][0]))
    assert abs((yaw - expected + 180.0) % 360.0 - 180.0) < 2.0, (yaw, expected)
    # the still vehicle's track against its receiver's fixes (stated eph 2.5-3.3 m)
    tg = gps["timestamp"] * 1000
    e = horizontal_m(lat[aligned], lon[aligned], np.interp(t[aligned], tg, gps["lat"] / 1e7),
                     np.interp(t[aligned], tg, gps["lon"] / 1e7))
    print(f"\nPX4 CubeOrange: aligned at {t_align / 1e9:.3f} s, heading {yaw:.1f} deg (compass "
          f"{expected:.1f} deg); fused vs fixes RMS {math.sqrt(np.mean(e ** 2)):.2f} m, max "
          f"{e.max():.2f} m")
    assert e.max() < 3.0
    # EKF2 had no horizontal position: said, not compared
    assert not lpos["xy_valid"].any()
    assert not (run.run_dir / "nav_eval_ekf2.json").exists()
    (why,) = [w for w in nodes["eval_ekf2"]["warnings"] if w.startswith("nothing to evaluate")]
    assert "the reference carried no position" in why, why
    assert "no truth or reference received" in nodes["eval"]["warnings"][-1]

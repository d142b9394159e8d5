"""pipelines/mavlink-live.yaml end to end over real UDP: the emulator's level flight and turn,
and the shared SITL log replayed live, each aligned by the fusion on its own; the live replay
agrees with the same log read from the file (the stages in-process, as the file pipeline
runs them)."""

import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from conftest import REPO, SHARED_DATA, concat, recorded_topics
from test_sitl_pipeline import first_aligned_after_first_fix, horizontal_error
from test_source_mavlink import free_udp_port

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"


def live_pipeline(port, **ins_params):
    pipe = yaml.safe_load((REPO / "pipelines" / "mavlink-live.yaml").read_text())
    pipe["rerun"] = {"enabled": False}
    pipe["record"] = {"path": "run/topics.mcap", "topics": ["**"]}
    nodes = {n["id"]: n for n in pipe["nodes"]}
    nodes["mav"]["params"]["url"] = f"udpin:127.0.0.1:{port}"
    nodes["ins"]["params"].update(ins_params)
    return pipe


def fly(pipeline_run, emulator_args, **ins_params):
    """Run mavlink-live.yaml while the emulator sends; the recorded topics and the summary."""
    port = free_udp_port()
    run = pipeline_run(live_pipeline(port, **ins_params))
    with run:
        run.wait_status("mav", lambda st: st.state == "running", what="the MAVLink source")
        emu = subprocess.run([sys.executable, "-m", "imuflow", "mavlink-emulate", "--udp-out",
                              f"127.0.0.1:{port}", *emulator_args],
                             capture_output=True, text=True, timeout=300)
        assert emu.returncode == 0, emu.stderr
        run.wait_status("ins", lambda st: st.counters.get("aligned", 0) == 1, timeout=60,
                        what="the fusion aligned")
        run.proc.send_signal(2)   # SIGINT: stop the live source, drain
        code, out = run.wait()
    assert code == 0, out
    return recorded_topics(run.run_dir / "topics.mcap"), run.summary()


@pytest.mark.parametrize("scenario", ["level", "turn"])
def test_emulated_flight_aligns_within_15_s(pipeline_run, scenario):
    got, summary = fly(pipeline_run, ["--scenario", scenario, "--duration", "30", "--speed", "3"])
    info = summary["nodes"]["ins"]["info"]
    assert info["alignment"].startswith("aligned (gnss_velocity chosen by auto)"), info
    t_imu = concat(got["mav/imu"], "sensor_time_ns")[0]
    t_nav, lat, lon, alt = concat(got["ins/nav"], "sensor_time_ns", "lat_deg", "lon_deg", "alt_m")
    finite = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt)
    assert finite.any()
    first = (t_nav[finite][0] - t_imu[0]) / 1e9
    print(f"\n{scenario}: first finite row {first:.1f} s after the first IMU sample; {info['summary']}")
    assert first <= 15.0
    assert finite[np.argmax(finite):].all()      # finite from then on
    # it follows the GNSS track: the emulator's fixes have 1.5 m 1-sigma
    t_fix, flat, flon = concat(got["mav/gnss"], "sensor_time_ns", "lat_deg", "lon_deg")
    e = horizontal_error(t_nav[finite], lat[finite], lon[finite], t_fix, flat, flon)
    assert np.sqrt(np.nanmean(e ** 2)) < 3.0


@pytest.mark.skipif(not TLOG.exists(), reason=f"reference log {TLOG} not present (it lives in "
                    "../shared/data beside the checkout)")
def test_sitl_log_replayed_live_aligns_and_agrees_with_the_file(pipeline_run):
    from imuflow.ins.strapdown import NavSolution
    from imuflow.stages import harness
    from imuflow.stages.fusion import Fusion
    from imuflow.stages.source_mavlink import MavlinkSource

    # the receiver states no accuracy: the same default as pipelines/sitl-tlog.yaml
    # at 20 times the log's pace the live batches are cut otherwise than the file's (the
    # fusion's rows do not depend on it: test_stage_fusion.py)
    got, summary = fly(pipeline_run, ["--tlog", str(TLOG), "--speed", "20"])
    ins = summary["nodes"]["ins"]
    assert ins["info"]["alignment"].startswith("aligned (mag chosen by auto)"), ins["info"]
    delay = first_aligned_after_first_fix(got)
    used = ins["counters"]["ekf_fixes_used"] / ins["counters"]["ekf_fixes_received"]
    t_ref, lat_ref, lon_ref = concat(got["mav/truth"], "sensor_time_ns", "lat_deg", "lon_deg")
    t_nav, lat, lon = concat(got["ins/nav"], "sensor_time_ns", "lat_deg", "lon_deg")
    e = horizontal_error(t_nav, lat, lon, t_ref, lat_ref, lon_ref)
    rms_live = math.sqrt(np.nanmean(e ** 2))

    # the file path: the same stages, in-process, on the file
    src = MavlinkSource.from_params({"url": str(TLOG)})
    fr = harness.StageRun(Fusion, {}, wired=["imu", "gnss", "mag"])
    rows = []
    for b in src.batches():
        for name in ("mag", "gnss", "imu"):
            if name in b.outputs and (out := fr.feed(name, b.outputs[name])) is not None:
                rows.append(out.solution)
    for name in ("imu", "gnss", "mag"):
        fr.end(name)
    if (out := fr.finish()) is not None:
        rows.append(out.solution)
    f = NavSolution.concatenate(rows)
    ok = np.isfinite(f.lat_rad)
    d = horizontal_error(t_nav, lat, lon, f.t_ns[ok], np.degrees(f.lat_rad[ok]),
                         np.degrees(f.lon_rad[ok]))
    rms_diff = math.sqrt(np.nanmean(d ** 2))
    print(f"\nlive SITL replay: aligned {delay:.1f} s after the first 3D fix, fixes used "
          f"{100 * used:.1f} %, RMS vs SIMSTATE {rms_live:.2f} m; live vs file RMS {rms_diff:.2f} m")
    assert 0 <= delay <= 10.0 and used >= 0.95 and rms_live <= 5.0, (summary["nodes"]["mav"], ins)
    assert np.count_nonzero(np.isfinite(d)) > 600 and rms_diff <= 0.5

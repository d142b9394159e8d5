"""The fusion stage in-process (imuflow/stages/fusion.py): the rows it outputs against the
library's filter driven directly by the test; the hold of IMU for GNSS whatever the
interleaving; defaults for fixes without accuracy; outage flags; the noise-model wait."""

import math

import numpy as np
import pytest

from imuflow.imu import ImuSamples
from imuflow.ins import ekf, noise
from imuflow.ins.measurements import GnssMeasurement
from imuflow.msg.flags import NavFlag
from imuflow.stages import Fusion, ParamError, harness
from imuflow.stages.harness import Streams

from conftest import SHARED_DATA


@pytest.fixture(scope="module")
def flight():
    from imuflow.sim.scenario import Simulator

    d = Simulator({"scenario": "paper", "seed": 2, "duration_s": 40.0,
                   "gnss": {"base": "paper", "outages_s": [[20.0, 30.0]]}}).run()
    i = d["imu"]
    return ImuSamples(i["t_ns"], i["gyro"], i["accel"], rate_hz=100.0), d["gnss"]


def direct(imu, gnss, params):
    """The reference: the library's Ekf built and fed by the test (every fix, then the IMU),
    decimated at the output rate as the stage documents."""
    nz = noise.datasheet()
    cfg = ekf.EkfConfig(gate_probability=params.get("gate_probability", 0.9999), cov_interval_s=0.01,
                        max_delay_s=5.0, align="gnss_velocity", heading_rad=0.0,
                        gnss_error_tau_s=params.get("gnss_error_tau_s", 300.0),
                        gnss_error_share=params.get("gnss_error_share", 0.8))
    f = ekf.Ekf(nz, sigma=ekf.InitialSigma(att_rad=tuple(np.radians([0.5, 0.5, 2.0]))), config=cfg)
    for i in range(len(gnss["t_ns"])):
        h, v = float(gnss["h_acc_m"][i]), float(gnss["v_acc_m"][i])
        # the stage's s_acc_split: s_acc the RMS of (sh, sh, sh v / h)
        sh = float(gnss["s_acc_mps"][i]) * math.sqrt(3 / (2 + (v / h) ** 2))
        f.add_gnss(GnssMeasurement(int(gnss["t_ns"][i]), math.radians(gnss["lat_deg"][i]),
                                   math.radians(gnss["lon_deg"][i]), float(gnss["alt_m"][i]), (h, h, v),
                                   gnss["vel_ned"][i], (sh, sh, sh * v / h), int(gnss["fix_type"][i])))
    sol = f.process(imu.t_ns, imu.gyro, imu.accel)
    marks = np.arange(sol.t_ns[0], sol.t_ns[-1] + 1, 100_000_000)
    return sol.take(np.unique(np.searchsorted(sol.t_ns, marks)))


def rows(run):
    outs = run.outputs["nav"]
    return (np.concatenate([o.solution.t_ns for o in outs]), np.concatenate([o.solution.lat_rad for o in outs]),
            np.concatenate([o.flags for o in outs]))


def chunks(imu, gnss, seconds):
    """The flight as a simulator sends it: IMU and the fixes of each span interleaved."""
    out = []
    for k in range(0, len(imu), int(seconds * 100)):
        s = slice(k, k + int(seconds * 100))
        t0, t1 = imu.t_ns[s][0], imu.t_ns[s][-1]
        sel = (gnss["t_ns"] >= t0) & (gnss["t_ns"] <= t1)
        out.append(("gnss", {key: v[sel] for key, v in gnss.items()}))
        out.append(("imu", imu.with_samples(imu.t_ns[s], imu.x[s])))
    return out


def streamed(imu, gnss, seconds):
    """The stage run on :func:`chunks`, each span's fixes advancing the GNSS watermark."""
    streams = Streams({"imu", "gnss"})
    run = harness.StageRun(Fusion.from_params(streams=streams))
    for name, batch in chunks(imu, gnss, seconds):
        if name == "gnss" and len(batch["t_ns"]):
            streams.advance("gnss", batch["t_ns"][-1])
        run.feed(name, batch)
    streams.end("gnss")
    run.finish()
    return run


def test_rows_equal_the_filter_driven_directly_whatever_the_batches(flight):
    imu, gnss = flight
    ref = direct(imu, gnss, {})
    offline = harness.run(Fusion, [("gnss", gnss), ("imu", imu)])
    t, lat, _ = rows(offline)
    assert np.array_equal(t, ref.t_ns)
    np.testing.assert_array_equal(lat, ref.lat_rad)
    # streamed with a watermark (the fixes of each span sent with it): the same rows
    run = streamed(imu, gnss, 0.7)
    t2, lat2, _ = rows(run)
    assert np.array_equal(t2, t)
    np.testing.assert_allclose(lat2, lat, rtol=0, atol=1e-12)   # 1e-12 rad = 6 um


def test_rows_are_flagged_in_the_outage(flight):
    imu, gnss = flight
    t, _, flags = rows(harness.run(Fusion, [("gnss", gnss), ("imu", imu)]))
    rel = (t - imu.t_ns[0]) / 1e9
    out = (flags & NavFlag.GNSS_OUTAGE) != 0
    assert out[(rel > 22.0) & (rel < 29.0)].all()        # > outage_s without a fix
    assert not out[(rel > 12.0) & (rel < 19.0)].any()


def test_a_fix_without_accuracy_gets_the_default_and_is_counted(flight):
    imu, gnss = flight
    bare = {k: gnss[k] for k in ("t_ns", "lat_deg", "lon_deg", "alt_m", "vel_ned")}   # no accuracy
    run = harness.run(Fusion, [("gnss", bare), ("imu", imu)], {"default_h_acc_m": 2.0})
    n = len(gnss["t_ns"])
    assert run.report.counters["fix_default_h_acc"] == n == run.report.counters["fix_default_v_acc"]
    assert run.stage.ekf.stats["fixes_used"] > 0.8 * n - 10



def test_skipped_fixes_are_all_counted_and_warned_at_powers_of_two(flight):
    """A receiver without a fix for a while (NaN positions, as the shared PX4 log's first
    9 s): every fix counted, the warnings at the 1st, 2nd, 4th, 8th... only."""
    imu, gnss = flight
    n = 20
    nan = dict(gnss, lat_deg=np.array(gnss["lat_deg"], dtype=float))
    nan["lat_deg"][:n] = np.nan
    run = harness.run(Fusion, [("gnss", nan), ("imu", imu)])
    assert run.report.counters["fix_skipped_nan"] == n
    warned = [w.message for w in run.report.warnings if "skipped nan" in w.message]
    assert len(warned) == 5, warned      # 1, 2, 4, 8, 16 of 20
    assert warned[-1].split("(")[1].startswith("16 so far"), warned[-1]


def test_a_fix_with_only_its_dop_gets_uere_times_dop(flight):
    """GPS_RAW_INT with h_acc 0 but eph/epv: 1-sigma = uere_m x HDOP horizontally, x VDOP
    vertically; the same rows as the fixes stating that accuracy themselves."""
    imu, gnss = flight
    n = len(gnss["t_ns"])
    bare = {k: gnss[k] for k in ("t_ns", "lat_deg", "lon_deg", "alt_m", "vel_ned", "s_acc_mps")}
    dop = dict(bare, hdop=np.full(n, 1.21), vdop=np.full(n, 2.0))
    stated = dict(bare, h_acc_m=np.full(n, 1.5 * 1.21), v_acc_m=np.full(n, 1.5 * 2.0))
    by_dop = harness.run(Fusion, [("gnss", dop), ("imu", imu)], {"uere_m": 1.5})
    by_acc = harness.run(Fusion, [("gnss", stated), ("imu", imu)], {"uere_m": 1.5})
    c = by_dop.report.counters
    assert c["fix_h_acc_from_hdop"] == c["fix_v_acc_from_vdop"] == n and "fix_default_h_acc" not in c
    assert np.array_equal(rows(by_dop)[1], rows(by_acc)[1], equal_nan=True)

def test_imu_waits_for_the_first_noise_model_and_takes_it(flight):
    imu, gnss = flight
    model = {"n_samples": 10, "axes": [
        {"axis": f"{s}_{a}", "terms": {"N": {"value": n, "valid": True}, "B": {"value": 0.0, "valid": False},
                                        "K": {"value": 0.0, "valid": False}}}
        for s, n in (("gyro", 2e-4), ("accel", 3e-3)) for a in "xyz"]}
    streams = Streams({"imu", "gnss", "noise"})
    stage = Fusion.from_params(streams=streams)
    streams.end("gnss")
    assert stage.process(gnss, "gnss") is None
    assert stage.process(imu.with_samples(imu.t_ns[:500], imu.x[:500]), "imu") is None   # held
    out = stage.process(model, "noise")
    assert out is not None and len(out.solution) > 0                                   # released
    np.testing.assert_allclose(stage.noise.gyro_arw, 2e-4)
    np.testing.assert_allclose(stage.noise.accel_vrw, 3e-3)
    # a B not identified keeps the preset's bias instability
    np.testing.assert_allclose(stage.noise.gyro_bias_instability, noise.datasheet().gyro_bias_instability)
    assert "Allan model #1" in stage.report.info["noise_model"]


def test_without_a_model_the_configured_noise_model_is_stated():
    stage = Fusion.from_params({"noise_preset": "datasheet", "noise": {"gyro_arw": 1.5e-4}})
    info = stage.report.info["noise_model"]
    assert info.startswith("configured: preset datasheet with params.noise"), info
    assert f"gyro ARW {1.5e-4:.3g} rad/sqrt(s)" in info
    assert f"accel VRW {np.mean(noise.datasheet().accel_vrw):.3g}" in info


def test_an_unknown_noise_field_names_the_param():
    with pytest.raises(ParamError) as e:
        Fusion.from_params({"noise": {"gyro_arw": 1e-3, "gyro_wobble": 2.0}})
    assert e.value.field == "noise" and "gyro_wobble" in e.value.message


@pytest.mark.parametrize("field, value", [("bias_components", [3]), ("bias_components", [0, 1]),
                                          ("bias_components", [3, 1.5]), ("bias_fit_range_s", [10, 1]),
                                          ("bias_fit_range_s", [0, 100])])
def test_a_bad_bias_model_param_names_the_param(field, value):
    with pytest.raises(ParamError) as e:
        Fusion.from_params({field: value})
    assert e.value.field == field and repr(value) in e.value.message


def test_one_speed_accuracy_is_split_as_the_position_accuracy_is():
    # s_acc the RMS of the three axes' sigmas, vertical / horizontal = v_acc / h_acc: the
    # simulated receiver's 0.1, 0.1, 0.2 m/s give s_acc = sqrt(0.06 / 3), h 1, v 2
    fixes = {"t_ns": np.array([0]), "lat_deg": np.array([40.0]), "lon_deg": np.array([120.0]),
             "alt_m": np.array([10.0]), "vel_ned": np.array([[1.0, 2.0, 0.5]]),
             "h_acc_m": np.array([1.0]), "v_acc_m": np.array([2.0]),
             "s_acc_mps": np.array([math.sqrt(0.06 / 3)])}
    m = Fusion.from_params()._measurements(fixes)[0]
    np.testing.assert_allclose(m.vel_std_mps, [0.1, 0.1, 0.2], rtol=1e-12)
    m = Fusion.from_params({"s_acc_split": False})._measurements(fixes)[0]
    np.testing.assert_allclose(m.vel_std_mps, math.sqrt(0.06 / 3), rtol=1e-12)


def test_an_allan_model_with_b_gives_the_filter_its_gauss_markov_sum(flight):
    imu, gnss = flight
    model = {"n_samples": 10, "axes": [
        {"axis": f"{s}_{a}", "terms": {"N": {"value": n, "valid": True}, "B": {"value": b, "valid": True}}}
        for s, n, b in (("gyro", 2e-4, 4e-4), ("accel", 3e-3, 3e-3)) for a in "xyz"]}
    run = harness.run(Fusion, [("gnss", gnss), ("noise", model), ("imu", imu)], {"bias_components": [3, 2]})
    f = run.stage
    # 3 receiver-error states, 2 more gyro and 1 more accelerometer processes per axis
    assert f.ekf.k == 15 + 3 + 6 + 3 and f.ekf.gnss_error_state == 15
    assert f.noise.gyro_bias_extra.shape == (2, 4) and f.noise.accel_bias_extra.shape == (1, 4)
    assert all(o.std.shape[1] == 15 for o in run.outputs["nav"])


def static_vehicle(yaw_deg=140.4, seconds=20.0, rate=50.0):
    """IMU, fixes without velocity and the WMM field of a vehicle at rest (the emulator's
    kinematic model), facing ``yaw_deg``."""
    from pygeomag import GeoMag
    from scipy.spatial.transform import Rotation

    from imuflow.imu import MagSamples
    from imuflow.io.emulator import static_scenario
    from imuflow.ins import magnetic

    sc = static_scenario(duration_s=seconds, rate_hz=rate, yaw_deg=yaw_deg)
    i, g = sc["imu"], sc["gnss"]
    imu = ImuSamples(i["t_ns"], i["gyro"], i["accel"], rate_hz=rate)
    fixes = {k: g[k] for k in ("t_ns", "lat_deg", "lon_deg", "alt_m", "h_acc_m", "v_acc_m", "fix_type")}
    year = magnetic.decimal_year(__import__("time").time())
    r = GeoMag().calculate(glat=g["lat_deg"][0], glon=g["lon_deg"][0], alt=g["alt_m"][0] / 1e3,
                           time=year)
    b = Rotation.from_euler("z", yaw_deg, degrees=True).inv().apply(np.array([r.x, r.y, r.z]) * 1e-9)
    mag = MagSamples(i["t_ns"], np.tile(b, (len(imu), 1)), rate)
    return imu, fixes, mag


def test_a_run_that_never_aligns_says_why_and_fuses_nothing():
    imu, fixes, _ = static_vehicle()
    run = harness.run(Fusion, [("gnss", fixes), ("imu", imu)])
    summary = run.report.info["summary"]
    assert summary.startswith("not aligned: ") and "IMU samples fused" not in summary
    assert "no fix with velocity" in summary or "below the 5 m/s" in summary
    assert "no magnetometer wired" in summary and "no navigation output" in summary
    assert run.report.counters["aligned"] == 0
    assert any(w.message.startswith("not aligned") for w in run.report.warnings)
    t, lat, flags = rows(run)
    assert np.isnan(lat).all() and np.all(flags & NavFlag.ALIGNING)


def test_a_vehicle_at_rest_aligns_from_the_magnetometer():
    imu, fixes, mag = static_vehicle(yaw_deg=140.4)
    run = harness.run(Fusion, [("mag", mag), ("gnss", fixes), ("imu", imu)])
    info = run.report.info
    assert info["alignment"].startswith("aligned (mag chosen by auto)"), info
    assert float(info["aligned_at_s"]) < 2.5          # the first fix with 0.9 s of IMU
    sol = run.outputs["nav"][-1].solution
    yaw = np.degrees(sol.euler[-1, 2])
    assert abs(yaw - 140.4) < 0.5
    flags = run.outputs["nav"][-1].flags
    assert flags[0] & NavFlag.ALIGNING and not flags[-1] & NavFlag.ALIGNING



@pytest.mark.skipif(not (SHARED_DATA / "px4" / "sample_log_small.ulg").exists(),
                    reason="needs ../shared/data (the PX4 CubeOrange ULog)")
@pytest.mark.parametrize("mag_late_by", [0, 3, 12])
def test_the_alignment_waits_for_a_magnetometer_that_arrives_after_the_imu(mag_late_by):
    """On its own key the field can come batches after the IMU of its time (through Zenoh, as
    fast as a file is read): the fusion holds the IMU to the field's watermark before it
    aligns, so the alignment is the one of the field sent first. Without that, the first
    fixes found no field and auto started the in-flight bank (seen in CI: 1.2 s later, 1.2 deg
    off)."""
    from imuflow.stages.source_ulog import UlogSource

    batches = list(UlogSource.from_params(
        {"path": str(SHARED_DATA / "px4" / "sample_log_small.ulg")}).batches())

    def fuse(order):
        run = harness.StageRun(Fusion, {}, wired=["imu", "gnss", "mag"])
        for name, k in order:
            run.streams.advance(name, batches[k].watermark_ns)
            if name in batches[k].outputs:
                run.feed(name, batches[k].outputs[name])
        for name in ("imu", "gnss", "mag"):
            run.end(name)
        run.finish()
        return run.report.info

    n = len(batches)
    first = [(name, k) for k in range(n) for name in ("mag", "gnss", "imu")]
    late = [(name, k) for k in range(n) for name in ("imu", "gnss")]
    for k in range(n):                       # the field of batch k after the IMU of k + late_by
        late.insert(late.index(("gnss", min(k + mag_late_by, n - 1))) + 1, ("mag", k))
    ref, got = fuse(first), fuse(late)
    assert ref["alignment"].startswith("aligned (mag chosen by auto)"), ref
    assert (got["alignment"], got["aligned_at_s"]) == (ref["alignment"], ref["aligned_at_s"])


TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"


@pytest.mark.skipif(not TLOG.exists(), reason="needs ../shared/data (the ArduPilot SITL tlog)")
def test_a_telemetry_stream_with_dropouts_gives_the_same_rows_whatever_the_batches():
    """The SITL tlog's 4 Hz snapshots with 0.5-3.4 s dropouts and fixes inside them: cut into
    batches of 1-5 samples (a live link) or fed whole (a file), the rows are the same. They
    were not: the dropout rule took the newest rate estimate, a fix inside a dropout held the
    newest buffered sample, and a gap was integrated before the fixes within it when it began
    a batch; over a live link one run in three rejected 56-376 fixes."""
    from imuflow.imu import MagSamples
    from imuflow.stages.source_mavlink import MavlinkSource

    parts = {"imu": [], "gnss": [], "mag": []}
    for b in MavlinkSource.from_params({"url": str(TLOG)}).batches():
        for name in parts:
            if name in b.outputs:
                parts[name].append(b.outputs[name])
    imu = ImuSamples(*(np.concatenate([getattr(x, f) for x in parts["imu"]]) for f in
                       ("t_ns", "gyro", "accel")), rate_hz=parts["imu"][0].rate_hz)
    mag = MagSamples(*(np.concatenate([getattr(x, f) for x in parts["mag"]]) for f in ("t_ns", "field")))
    fixes = {k: np.concatenate([x[k] for x in parts["gnss"]]) for k, v in parts["gnss"][0].items()
             if isinstance(v, np.ndarray)}

    def fuse(sizes):
        run = harness.StageRun(Fusion, {}, wired=["imu", "gnss", "mag"])
        run.feed("mag", mag)
        run.feed("gnss", fixes)
        i = 0
        for n in sizes:
            run.feed("imu", imu.take(slice(i, i + n)))
            i += n
        for name in ("imu", "gnss", "mag"):
            run.end(name)
        run.finish()
        sol = [o.solution for o in run.outputs["nav"]]
        return np.concatenate([x.lat_rad for x in sol]), np.concatenate([x.lon_rad for x in sol]), \
            run.report.counters

    lat, lon, whole = fuse([len(imu)])
    assert whole["ekf_fixes_used"] >= 790 and not whole.get("ekf_fixes_rejected_gate")
    rng = np.random.default_rng(4)
    sizes = rng.integers(1, 6, len(imu))
    lat_b, lon_b, cut = fuse(sizes[np.cumsum(sizes) <= len(imu) + 5])
    assert cut["ekf_fixes_used"] == whole["ekf_fixes_used"] and not cut.get("ekf_fixes_rejected_gate")
    assert np.nanmax(np.abs(lat_b - lat)) * 6.4e6 < 1e-3 and np.nanmax(np.abs(lon_b - lon)) * 6.4e6 < 1e-3

def test_receiver_fixes_without_vertical_velocity_are_used(flight):
    """GPS_RAW_INT-like: no vertical velocity, no speed accuracy: the course aligns the
    filter and each fix updates the position and the horizontal velocity."""
    imu, gnss = flight
    g = dict(gnss)
    g["vel_ned"] = gnss["vel_ned"].copy()
    g["vel_ned"][:, 2] = np.nan
    g["s_acc_mps"] = np.full(len(g["t_ns"]), np.nan)
    run = harness.run(Fusion, [("gnss", g), ("imu", imu)])
    c = run.report.counters
    n = len(g["t_ns"])
    assert c["fix_velocity_2d"] == c["fix_default_s_acc"] == n
    assert run.report.info["alignment"].startswith("aligned (gnss_velocity chosen by auto)")
    assert c["ekf_fixes_used"] >= n - 12          # the outage's fixes are absent, not rejected
    full = harness.run(Fusion, [("gnss", gnss), ("imu", imu)])
    a, b = rows(run)[1], rows(full)[1]
    ok = np.isfinite(a) & np.isfinite(b)
    assert ok.sum() > 300 and np.max(np.abs(a[ok] - b[ok])) * 6.4e6 < 10.0   # m


def test_msl_heights_make_msl_rows():
    imu, fixes, mag = static_vehicle()
    msl = dict(fixes, alt_msl_m=fixes["alt_m"])
    del msl["alt_m"]
    run = harness.run(Fusion, [("mag", mag), ("gnss", msl), ("imu", imu)])
    assert "mean sea level" in run.report.info["alt_datum"]
    assert run.outputs["nav"][-1].solution.alt_datum == "msl"


def test_a_telemetry_rate_imu_gets_the_noise_of_the_unseen_motion(flight):
    imu, gnss = flight
    keep = np.arange(0, len(imu), 25)           # 4 Hz snapshots of the 100 Hz flight
    slow = ImuSamples(imu.t_ns[keep], imu.gyro[keep], imu.accel[keep], rate_hz=4.0)
    run = harness.run(Fusion, [("gnss", gnss), ("imu", slow)])
    assert run.report.info["imu_sampling"].startswith("IMU at 4.0 Hz (at or below "
                                                      "snapshot_rate_hz 50): snapshots")
    assert len(run.stage.ekf._unseen) > 10
    fast = harness.run(Fusion, [("gnss", gnss), ("imu", imu)])
    assert "imu_sampling" not in fast.report.info and not fast.stage.ekf._unseen


def test_align_attitude_takes_the_autopilots_attitude_input():
    from imuflow.ins.attitude import euler_to_quat
    from imuflow.ins.strapdown import NavSolution

    imu, fixes, _ = static_vehicle(yaw_deg=-72.0)
    t = imu.t_ns[::5]
    n = len(t)
    att = NavSolution(t, np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan),
                      np.full((n, 3), np.nan), euler_to_quat(np.zeros(n), np.zeros(n),
                                                             np.full(n, np.radians(-72.0))))
    run = harness.run(Fusion, [("attitude", att), ("gnss", fixes), ("imu", imu)],
                      {"align": "attitude"})
    assert run.report.info["alignment"] == ("aligned (attitude): the autopilot's attitude "
                                            "estimate")
    assert abs(np.degrees(run.outputs["nav"][-1].solution.euler[-1, 2]) + 72.0) < 0.5


def test_a_long_flight_keeps_the_fix_table_and_the_innovation_records_bounded():
    """Flat memory (issue 17): over 600 s with fixes at 1 Hz the stage forgets the fixes no
    row can need and keeps only the newest innovation records, and the outage flags stay
    those of every fix (recomputed here from the fixes sent: rows more than outage_s after
    the last fix)."""
    from imuflow.sim.scenario import Simulator

    d = Simulator({"scenario": "paper", "seed": 3, "duration_s": 600.0,
                   "gnss": {"base": "paper", "outages_s": [[500.0, 530.0]]}}).run()
    i = d["imu"]
    imu, gnss = ImuSamples(i["t_ns"], i["gyro"], i["accel"], rate_hz=100.0), d["gnss"]
    run = streamed(imu, gnss, 5.0)
    stage = run.stage
    t, _, flags = rows(run)
    assert len(gnss["t_ns"]) > 550 and len(stage._fixes) < 100, len(stage._fixes)
    assert stage.ekf.innovations.maxlen == 10_000
    fixes = np.sort(gnss["t_ns"])
    j = np.searchsorted(fixes, t, side="right") - 1
    since = np.where(j >= 0, t - fixes[np.maximum(j, 0)], np.iinfo(np.int64).max)
    expect = since > int(stage.params.outage_s * 1e9)
    # from the first fix used as a measurement on (the one that aligns the filter is not one)
    aligned = ((flags & NavFlag.ALIGNING) == 0) & (t > t[0] + 3_000_000_000)
    assert aligned.sum() > 5500 and expect[aligned].sum() > 250
    assert np.array_equal(((flags & NavFlag.GNSS_OUTAGE) != 0)[aligned], expect[aligned])

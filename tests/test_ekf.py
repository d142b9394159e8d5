"""GNSS/INS error-state Kalman filter: closed forms, consistency, bad input, timing, alignment.

The IMU and GNSS errors come from the small generator of ``ins_reference`` (white noise,
constant bias, random walk; white GNSS noise), independent of imuflow.sim's error models.

Monte Carlo consistency runs ``IMUFLOW_MC_RUNS`` runs (default 20, the fast configuration:
50 Hz IMU, 120 s); ``IMUFLOW_MC_RUNS=50 pytest tests/test_ekf.py -k nees`` runs the 50 of
issue 6, as does ``python benchmarks/bench_ins.py --mc 50``.
"""

import math
import os

import numpy as np
import pytest

from ins_reference import gnss_fix, imu_with_errors, perturbed_start

from imuflow.ins import earth, evaluate
from imuflow.ins.ekf import EkfConfig, Ekf, InitialSigma
from imuflow.ins.imu_noise import ImuNoise
from imuflow.ins.measurements import GnssMeasurement
from imuflow.sim.trajectory import from_segments

D2R = math.pi / 180

MC_SEGMENTS = [
    {"kind": "straight", "duration_s": 20}, {"kind": "turn", "duration_s": 20, "angle_deg": 90},
    {"kind": "straight", "duration_s": 20}, {"kind": "turn", "duration_s": 20, "angle_deg": -90},
    {"kind": "accelerate", "duration_s": 20, "accel_mps2": 1.0},
    {"kind": "straight", "duration_s": 20},
]
MC_START = {"lat_deg": 40, "lon_deg": 120, "alt_m": 500, "speed_mps": 100, "heading_deg": 0}
MC_OUTAGE = (80.0, 100.0)  # s, GNSS lost
MC_NOISE = ImuNoise(gyro_arw=0.2 * D2R / 60, accel_vrw=0.05 / 60,
                    gyro_bias_init=10 * D2R / 3600, accel_bias_init=2e-3 * 9.80665,
                    gyro_bias_tau_s=math.inf, accel_bias_tau_s=math.inf,
                    gyro_rrw=1 * D2R / 3600 / 60, accel_rw=1e-5)
MC_SIGMA = InitialSigma(pos_m=1.0, vel_mps=0.1, att_rad=(0.2 * D2R, 0.2 * D2R, 1.0 * D2R))


def monte_carlo(runs, rate_hz=50.0, seed0=0):
    """Per-epoch (1 Hz) NEES of the 15-state error, horizontal errors, GNSS errors, and the
    normalised final bias errors for ``runs`` runs of the MC scenario."""
    tr = from_segments(MC_SEGMENTS, MC_START, rate_hz)
    step = int(round(rate_hz))
    epochs = np.arange(step, len(tr), step)
    nees = np.empty((runs, epochs.size))
    hor = np.empty((runs, epochs.size))
    gerr, bias_z = [], []
    for r in range(runs):
        rng = np.random.default_rng(seed0 + r)
        gyro, accel, bg, ba = imu_with_errors(tr, MC_NOISE, rng)
        ekf = Ekf(MC_NOISE, initial=perturbed_start(tr, MC_SIGMA, rng), sigma=MC_SIGMA)
        last = 1
        for k, i in enumerate(epochs):
            if not (MC_OUTAGE[0] < tr.t_s[i] <= MC_OUTAGE[1]):
                fix = gnss_fix(tr, i, rng)
                rm, rn = earth.radii(tr.lat_rad[i])
                gerr.append(math.hypot((fix.lat_rad - tr.lat_rad[i]) * (rm + tr.alt_m[i]),
                                       (fix.lon_rad - tr.lon_rad[i]) * (rn + tr.alt_m[i])
                                       * math.cos(tr.lat_rad[i])))
                ekf.add_gnss(fix)
            sol = ekf.process(tr.t_ns[last:i + 1], gyro[last:i + 1], accel[last:i + 1])
            x = evaluate.error_state(sol, tr.slice(last, i + 1), bg[last:i + 1],
                                     ba[last:i + 1])[-1]
            last = i + 1
            P = ekf.covariance
            nees[r, k] = x @ np.linalg.solve(P, x)
            hor[r, k] = math.hypot(x[0], x[1])
        bias_z.append(np.abs(x[9:15]) / np.sqrt(np.diag(P)[9:15]))
    return tr.t_s[epochs], nees, hor, np.array(gerr), np.array(bias_z)


# --------------------------------------------------------------------------------------
# closed forms of free-inertial error growth


@pytest.fixture(scope="module")
def static30():
    return from_segments([{"kind": "static", "duration_s": 30}],
                         {"lat_deg": 40, "lon_deg": 120, "alt_m": 100}, 100.0)


TINY = 1e-12


def _free_ekf(tr, noise, sigma):
    ekf = Ekf(noise, initial=tr.state(0), sigma=sigma)
    ekf.process(tr.t_ns, tr.gyro, tr.accel)
    return ekf


def test_covariance_growth_from_gyro_and_accel_bias_matches_closed_forms(static30):
    tr, T = static30, 30.0
    g = float(earth.gravity(tr.lat_rad[0], tr.alt_m[0]))
    nz = ImuNoise(gyro_bias_tau_s=math.inf, accel_bias_tau_s=math.inf)
    sg = InitialSigma(pos_m=TINY, vel_mps=TINY, att_rad=TINY, gyro_bias=(1e-4, TINY, TINY),
                      accel_bias=TINY)
    sd = np.sqrt(np.diag(_free_ekf(tr, nz, sg).covariance))
    assert sd[1] == pytest.approx(g * 1e-4 * T**3 / 6, rel=0.03)  # gyro x -> east
    sa = InitialSigma(pos_m=TINY, vel_mps=TINY, att_rad=TINY, gyro_bias=TINY,
                      accel_bias=(0.01, TINY, 0.01))
    sd = np.sqrt(np.diag(_free_ekf(tr, nz, sa).covariance))
    assert sd[0] == pytest.approx(0.01 * T**2 / 2, rel=0.03)
    assert sd[2] == pytest.approx(0.01 * T**2 / 2, rel=0.03)


def test_covariance_growth_from_white_noise_matches_closed_forms(static30):
    tr, T = static30, 30.0
    g = float(earth.gravity(tr.lat_rad[0], tr.alt_m[0]))
    N, V = 1e-3, 1e-2
    sig = InitialSigma(pos_m=TINY, vel_mps=TINY, att_rad=TINY, gyro_bias=TINY, accel_bias=TINY)
    sd = np.sqrt(np.diag(_free_ekf(tr, ImuNoise(gyro_arw=N), sig).covariance))
    assert sd[0] == pytest.approx(g * N * T**2.5 / math.sqrt(20), rel=0.03)  # ARW
    sd = np.sqrt(np.diag(_free_ekf(tr, ImuNoise(accel_vrw=V), sig).covariance))
    assert sd[0] == pytest.approx(V * T**1.5 / math.sqrt(3), rel=0.03)  # VRW
    assert sd[2] == pytest.approx(V * T**1.5 / math.sqrt(3), rel=0.03)


def test_free_inertial_error_from_a_known_state_matches_closed_forms(static30):
    # the filter without fixes is a free inertial: a gyro bias b gives g b t^3 / 6
    tr, T, b = static30, 30.0, 1e-4
    g = float(earth.gravity(tr.lat_rad[0], tr.alt_m[0]))
    gyro = tr.gyro.copy()
    gyro[:, 0] += b
    accel = tr.accel.copy()
    accel[:, 1] += 0.01
    ekf = Ekf(ImuNoise(), initial=tr.state(0))
    sol = ekf.process(tr.t_ns, gyro, accel)
    e = evaluate.compare(sol, tr).ned[-1]
    assert e[1] == pytest.approx(g * b * T**3 / 6 + 0.01 * T**2 / 2, rel=0.10)
    assert ekf.stats["fixes_used"] == 0


# --------------------------------------------------------------------------------------
# consistency


@pytest.fixture(scope="module")
def mc():
    runs = int(os.environ.get("IMUFLOW_MC_RUNS", "20"))
    return runs, monte_carlo(runs)


def test_average_nees_inside_chi2_bounds(mc):
    runs, (t, nees, _hor, _g, _b) = mc
    lo, hi = evaluate.nees_bounds(15, runs, 0.95)
    avg = nees.mean(axis=0)
    inside = np.mean((avg > lo) & (avg < hi))
    # 95 % of epochs expected; successive epochs are correlated, so allow some slack
    assert inside >= 0.85, (inside, avg)
    lo_all, hi_all = evaluate.nees_bounds(15, runs * 10, 0.95)  # ~10 independent epochs
    assert lo_all < avg.mean() < hi_all


def test_bias_estimates_within_2_sigma_after_convergence(mc):
    _runs, (_t, _n, _h, _g, bias_z) = mc
    assert np.mean(bias_z < 2.0) >= 0.88  # 95.4 % expected


def test_horizontal_rms_with_gnss_below_gnss_error(mc):
    _runs, (t, _n, hor, gerr, _b) = mc
    valid = (t > 10) & ~((t > MC_OUTAGE[0]) & (t <= MC_OUTAGE[1]))
    rms_nav = math.sqrt(np.mean(hor[:, valid] ** 2))
    rms_gnss = math.sqrt(np.mean(gerr**2))
    assert rms_nav < 0.6 * rms_gnss, (rms_nav, rms_gnss)


# --------------------------------------------------------------------------------------
# bad input, timing, streaming


@pytest.fixture(scope="module")
def flight():
    tr = from_segments([{"kind": "straight", "duration_s": 10},
                        {"kind": "turn", "duration_s": 20, "angle_deg": 90},
                        {"kind": "straight", "duration_s": 30}],
                       {"lat_deg": 40, "lon_deg": 120, "alt_m": 500, "speed_mps": 50}, 100.0)
    rng = np.random.default_rng(11)
    gyro, accel, bg, ba = imu_with_errors(tr, MC_NOISE, rng)
    fixes = [gnss_fix(tr, i, rng) for i in range(100, len(tr), 100)]
    return tr, gyro, accel, fixes


def _ekf(tr, **cfg):
    return Ekf(MC_NOISE, initial=tr.state(0), sigma=MC_SIGMA, config=EkfConfig(**cfg))


def test_fixes_below_3d_and_absurd_accuracy_are_skipped_and_counted(flight):
    tr, gyro, accel, fixes = flight
    ekf = _ekf(tr)
    f = fixes[0]
    assert ekf.add_gnss(GnssMeasurement(f.t_ns, f.lat_rad, f.lon_rad, f.alt_m, 2.0, fix_type=2)) \
        == "skipped_fix_type"
    assert ekf.add_gnss(GnssMeasurement(f.t_ns, f.lat_rad, f.lon_rad, f.alt_m, 0.0)) \
        == "skipped_accuracy"
    assert ekf.add_gnss(GnssMeasurement(f.t_ns, f.lat_rad, f.lon_rad, f.alt_m, 5e3)) \
        == "skipped_accuracy"
    assert ekf.add_gnss(GnssMeasurement(f.t_ns, np.nan, f.lon_rad, f.alt_m, 2.0)) == "skipped_nan"
    assert ekf.add_gnss(GnssMeasurement(f.t_ns, f.lat_rad, f.lon_rad, f.alt_m, np.nan)) \
        == "skipped_nan"
    ekf.process(tr.t_ns, gyro, accel)
    st = ekf.stats
    assert st["fixes_skipped_fix_type"] == 1 and st["fixes_skipped_accuracy"] == 2
    assert st["fixes_skipped_nan"] == 2 and st["fixes_used"] == 0 and st["fixes_received"] == 5


def test_1km_jump_is_rejected_by_the_gate(flight):
    tr, gyro, accel, fixes = flight
    ekf = _ekf(tr)
    rm, _ = earth.radii(40 * D2R)
    for k, f in enumerate(fixes):
        if k == 30:
            f = GnssMeasurement(f.t_ns, f.lat_rad + 1000.0 / rm, f.lon_rad, f.alt_m,
                                f.pos_std_m, f.vel_ned, f.vel_std_mps)
        ekf.add_gnss(f)
    sol = ekf.process(tr.t_ns, gyro, accel)
    assert ekf.stats["fixes_rejected_gate"] == 1
    assert ekf.stats["fixes_used"] == len(fixes) - 1
    rejected = [r for r in ekf.innovations if r["accepted"] is False]
    assert len(rejected) == 1 and abs(rejected[0]["innovation"][0]) > 900
    err = evaluate.compare(sol, tr)
    assert np.nanmax(err.horizontal[3000:]) < 5.0  # never pulled towards the jump


def test_persistent_offset_resets_after_consecutive_rejections(flight):
    tr, gyro, accel, fixes = flight
    ekf = _ekf(tr, reset_after_rejections=5)
    rm, _ = earth.radii(40 * D2R)
    for k, f in enumerate(fixes):
        if k >= 20:  # the receiver jumps 1 km north for good
            f = GnssMeasurement(f.t_ns, f.lat_rad + 1000.0 / rm, f.lon_rad, f.alt_m, f.pos_std_m)
        ekf.add_gnss(f)
    sol = ekf.process(tr.t_ns, gyro, accel)
    assert ekf.stats["fixes_rejected_gate"] == 4 and ekf.stats["resets_from_gnss"] == 1
    assert evaluate.compare(sol, tr).ned[-1, 0] == pytest.approx(1000.0, abs=10.0)
    assert any(e[1] == "reset" for e in ekf.events)


def test_nan_and_out_of_order_imu_samples_are_skipped_and_counted(flight):
    tr, gyro, accel, fixes = flight
    g, a, t = gyro.copy(), accel.copy(), tr.t_ns.copy()
    g[500, 1] = np.nan
    a[700] = np.inf
    t[900] = t[898]  # backwards
    ekf = _ekf(tr)
    for f in fixes:
        ekf.add_gnss(f)
    sol = ekf.process(t, g, a)
    st = ekf.stats
    assert st["imu_nan"] == 2 and st["imu_time_backwards"] == 1
    assert st["imu_time_repeated"] == 1  # row 0 repeats the initial state's time
    assert np.all(np.isnan(sol.lat_rad[[500, 700, 900]]))
    assert np.all(np.isfinite(sol.lat_rad[1:500]))
    assert evaluate.compare(sol, tr).horizontal[-1] < 5.0


@pytest.mark.parametrize("mode", ["propagate", "reset"])
def test_imu_gap(flight, mode):
    tr, gyro, accel, fixes = flight
    keep = np.ones(len(tr), bool)
    keep[2000:2100] = False  # 1 s without IMU
    ekf = _ekf(tr, on_imu_gap=mode)
    for f in fixes:
        ekf.add_gnss(f)
    sol = ekf.process(tr.t_ns[keep], gyro[keep], accel[keep])
    assert ekf.stats["imu_gaps"] == 1
    assert any(e[1] == "imu_gap" for e in ekf.events)
    if mode == "reset":
        assert ekf.stats["resets_imu_gap"] == 1 and ekf.stats["resets_from_gnss"] == 1
    assert evaluate.compare(sol, _sub(tr, keep)).horizontal[-1] < 5.0


def _sub(tr, keep):
    from imuflow.sim.trajectory import Trajectory

    return Trajectory(tr.t_ns[keep], tr.lat_rad[keep], tr.lon_rad[keep], tr.alt_m[keep],
                      tr.vel_ned[keep], tr.quat[keep], tr.gyro[keep], tr.accel[keep], tr.rate_hz)


def test_streaming_batches_equal_offline(flight):
    tr, gyro, accel, fixes = flight
    a = _ekf(tr)
    whole = a.run(tr.t_ns, gyro, accel, fixes)
    b = _ekf(tr)
    for f in fixes:
        b.add_gnss(f)
    cuts = np.sort(np.random.default_rng(5).choice(np.arange(1, len(tr)), 60, replace=False))
    parts = [b.process(tr.t_ns[i:j], gyro[i:j], accel[i:j])
             for i, j in zip(np.r_[0, cuts], np.r_[cuts, len(tr)])]
    for name in ("lat_rad", "lon_rad", "alt_m", "vel_ned", "quat", "p_diag", "gyro_bias"):
        np.testing.assert_array_equal(np.concatenate([getattr(p, name) for p in parts]),
                                      getattr(whole, name), err_msg=name)


def test_increment_input_equals_rate_input(flight):
    tr, gyro, accel, fixes = flight
    rate = _ekf(tr).run(tr.t_ns[1:], gyro[1:], accel[1:], fixes)
    inc = _ekf(tr, input="increment").run(tr.t_ns[1:], gyro[1:] * 0.01, accel[1:] * 0.01, fixes)
    np.testing.assert_allclose(inc.lat_rad, rate.lat_rad, rtol=0, atol=1e-13)
    np.testing.assert_allclose(inc.gyro_bias, rate.gyro_bias, rtol=1e-6, atol=1e-12)


def test_late_fix_is_applied_at_its_own_time(flight):
    tr, gyro, accel, fixes = flight
    on_time = _ekf(tr)
    ref = on_time.run(tr.t_ns, gyro, accel, fixes)
    late = _ekf(tr)
    # each fix arrives 0.35 s after its time of validity, with IMU batches of 0.1 s
    pending = list(fixes)
    for i in range(0, len(tr), 10):
        late.process(tr.t_ns[i:i + 10], gyro[i:i + 10], accel[i:i + 10])
        while pending and pending[0].t_ns + 350_000_000 <= tr.t_ns[min(i + 9, len(tr) - 1)]:
            assert late.add_gnss(pending.pop(0)) == "replayed"
    for f in pending:
        late.add_gnss(f)
    st, rs = late.state, ref.state(-1)
    assert st.lat_rad == pytest.approx(rs.lat_rad, abs=1e-14)
    np.testing.assert_allclose(st.vel_ned, rs.vel_ned, atol=1e-10)
    np.testing.assert_allclose(late.covariance, on_time.covariance, rtol=1e-9, atol=1e-18)
    assert late.stats["fixes_used"] == len(fixes)
    assert late.stats["fixes_late_replayed"] == len(fixes) - len(pending)
    # a fix older than max_delay_s is skipped and counted
    f = fixes[5]
    assert late.add_gnss(f) == "skipped_too_late"
    assert late.stats["fixes_skipped_too_late"] == 1


def test_fix_between_imu_samples_uses_its_own_time(flight):
    # a fix 5 ms after an IMU sample: the prediction moves along the velocity, so the
    # innovation stays at the noise level although the vehicle moves 0.25 m in 5 ms
    tr, gyro, accel, _ = flight
    ekf = _ekf(tr)
    i = 1000
    lat, lon, alt = tr.lat_rad[i], tr.lon_rad[i], tr.alt_m[i]
    rm, rn = earth.radii(lat)
    v = 0.5 * (tr.vel_ned[i] + tr.vel_ned[i + 1])
    fix = GnssMeasurement(int(tr.t_ns[i]) + 5_000_000, lat + v[0] * 0.005 / (rm + alt),
                          lon + v[1] * 0.005 / ((rn + alt) * math.cos(lat)), alt - v[2] * 0.005,
                          0.01)
    ekf.add_gnss(fix)
    ekf.process(tr.t_ns[:2000], tr.gyro[:2000], tr.accel[:2000])
    assert np.max(np.abs(ekf.innovations[-1]["innovation"])) < 0.01


def test_lever_arm_is_compensated():
    tr = from_segments([{"kind": "turn", "duration_s": 30, "rate_dps": 6},
                        {"kind": "turn", "duration_s": 30, "rate_dps": -6}],
                       {"lat_deg": 40, "alt_m": 500, "speed_mps": 40}, 100.0)
    lever = np.array([2.0, 0.5, -1.5])
    res = {}
    for use in (True, False):
        rng = np.random.default_rng(3)
        gyro, accel, _, _ = imu_with_errors(tr, MC_NOISE, rng)
        ekf = Ekf(MC_NOISE, initial=tr.state(0), sigma=MC_SIGMA,
                  config=EkfConfig(lever_arm_m=lever if use else (0, 0, 0), use_velocity=False))
        for i in range(100, len(tr), 100):
            ekf.add_gnss(gnss_fix(tr, i, rng, std=np.array([0.3, 0.3, 0.5]), lever=lever))
        sol = ekf.process(tr.t_ns, gyro, accel)
        res[use] = evaluate.compare(sol, tr).ned[2000:]
    assert np.sqrt(np.mean(res[True] ** 2)) < 0.5
    # uncompensated, the antenna's 1.5 m height above the IMU leaks into the height
    assert np.mean(res[False][:, 2]) == pytest.approx(-1.5, abs=0.3)


def test_scale_factor_states_estimate_a_gyro_scale_error():
    tr = from_segments([{"kind": "turn", "duration_s": 20, "rate_dps": 12},
                        {"kind": "turn", "duration_s": 20, "rate_dps": -12}] * 3,
                       {"lat_deg": 40, "alt_m": 500, "speed_mps": 30}, 100.0)
    rng = np.random.default_rng(8)
    nz = ImuNoise(gyro_arw=0.1 * D2R / 60, accel_vrw=0.03 / 60, gyro_bias_init=5 * D2R / 3600,
                  accel_bias_init=0.005, gyro_bias_tau_s=math.inf, accel_bias_tau_s=math.inf,
                  gyro_scale_std=0.01, accel_scale_std=0.002)
    gyro, accel, _, _ = imu_with_errors(tr, nz, rng)
    gyro[:, 2] *= 1.006  # +0.6 % on z
    ekf = Ekf(nz, initial=tr.state(0), sigma=MC_SIGMA, config=EkfConfig(scale_factors=True))
    for i in range(100, len(tr), 100):
        ekf.add_gnss(gnss_fix(tr, i, rng, std=np.array([0.5, 0.5, 1.0]), vstd=0.05))
    ekf.process(tr.t_ns, gyro, accel)
    sd = math.sqrt(ekf.covariance[17, 17])
    assert ekf.k == 21 and sd < 0.003
    assert abs(ekf.scale_factors[2] - 0.006) < 3 * sd


# --------------------------------------------------------------------------------------
# alignment


@pytest.mark.parametrize("mode", ["gnss", "gnss_velocity"])
def test_filter_aligns_itself_from_gnss(flight, mode):
    tr, gyro, accel, fixes = flight
    cfg = EkfConfig(align=mode, heading_rad=0.0 if mode == "gnss" else None)
    ekf = Ekf(MC_NOISE, config=cfg, sigma=MC_SIGMA)
    assert not ekf.initialized
    sol = ekf.run(tr.t_ns, gyro, accel, fixes)
    assert ekf.initialized and ekf.stats["fixes_used_for_alignment"] == 1
    assert np.all(np.isnan(sol.lat_rad[:100])) and np.all(np.isfinite(sol.lat_rad[101:]))
    err = evaluate.compare(sol, tr)
    assert np.linalg.norm(err.att[101]) < 2 * D2R
    assert err.horizontal[-1] < 5.0


def test_filter_aligns_itself_when_static():
    tr = from_segments([{"kind": "static", "duration_s": 20}], {"lat_deg": 45, "heading_deg": 70},
                       100.0)
    rng = np.random.default_rng(9)
    nz = ImuNoise(gyro_arw=0.002 * D2R / 60, accel_vrw=1e-4, gyro_bias_init=0.005 * D2R / 3600,
                  accel_bias_init=1e-4, gyro_bias_tau_s=math.inf, accel_bias_tau_s=math.inf)
    gyro, accel, _, _ = imu_with_errors(tr, nz, rng)
    ekf = Ekf(nz, config=EkfConfig(align="static", align_window_s=10.0))
    sol = ekf.run(tr.t_ns, gyro, accel, [gnss_fix(tr, i, rng) for i in range(100, len(tr), 100)])
    assert ekf.initialized
    assert abs(evaluate.compare(sol, tr).att[-1, 2]) < 1 * D2R


# --------------------------------------------------------------------------------------
# a real log: ArduPilot QuadPlane in SITL, telemetry-rate IMU, SIMSTATE as reference

TLOG = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "mavlink",
                    "vtol-quadplane-sitl.tlog")


def read_sitl_tlog(path=TLOG):
    """SCALED_IMU2 (boot time), GPS_RAW_INT fixes (position only: no vertical velocity, no
    accuracy in the log; 1-sigma = 2 m x HDOP), SIMSTATE (log time mapped to boot time)."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    rows = {"SCALED_IMU2": [], "GPS_RAW_INT": [], "SIMSTATE": []}
    while (msg := m.recv_match(type=list(rows))) is not None:
        rows[msg.get_type()].append(msg)
    imu = rows["SCALED_IMU2"]
    t_imu = np.array([x.time_boot_ms for x in imu], dtype=np.int64) * 1_000_000
    gyro = np.array([[x.xgyro, x.ygyro, x.zgyro] for x in imu]) * 1e-3  # mrad/s
    accel = np.array([[x.xacc, x.yacc, x.zacc] for x in imu]) * 1e-3 * 9.80665  # mg
    offset = np.median([x._timestamp * 1e9 - x.time_boot_ms * 1e6 for x in imu])
    fixes = []
    for x in rows["GPS_RAW_INT"]:
        sd = 2.0 * max(x.eph / 100.0, 1.0)
        fixes.append(GnssMeasurement(int(x.time_usec * 1000), x.lat * 1e-7 * D2R,
                                     x.lon * 1e-7 * D2R, x.alt * 1e-3, (sd, sd, 2 * sd), None,
                                     None, x.fix_type))
    ss = rows["SIMSTATE"]
    t_ref = np.array([x._timestamp * 1e9 - offset for x in ss]).astype(np.int64)
    ref = np.array([[x.lat * 1e-7 * D2R, x.lng * 1e-7 * D2R, x.yaw] for x in ss])
    return t_imu, gyro, accel, fixes, t_ref, ref


def fuse_sitl_tlog(path=TLOG):
    """Fuse the log; horizontal errors against SIMSTATE where a SIMSTATE sample lies within
    50 ms (the reference has telemetry gaps of up to 4 s; nothing is interpolated across).

    Process noise is large on purpose: the IMU arrives at about 4 Hz as instantaneous
    samples, so the mean-rate assumption of the mechanization fails in manoeuvres."""
    t_imu, gyro, accel, fixes, t_ref, ref = read_sitl_tlog(path)
    yaw0 = ref[np.searchsorted(t_ref, fixes[0].t_ns), 2]  # heading given from the reference
    nz = ImuNoise(gyro_arw=0.05, accel_vrw=1.0, gyro_bias_init=0.01, accel_bias_init=0.2,
                  gyro_bias_tau_s=math.inf, accel_bias_tau_s=math.inf, gyro_rrw=1e-4,
                  accel_rw=1e-3)
    ekf = Ekf(nz, sigma=InitialSigma(pos_m=5, vel_mps=1.0, att_rad=(0.05, 0.05, 0.1)),
              config=EkfConfig(align="gnss", heading_rad=yaw0, max_imu_gap_s=1.0))
    sol = ekf.run(t_imu, gyro, accel, fixes)

    def near_errors(t, lat, lon, vel=None):
        j = np.clip(np.searchsorted(t_ref, t), 1, len(t_ref) - 1)
        j = np.where(np.abs(t_ref[j - 1] - t) < np.abs(t_ref[j] - t), j - 1, j)
        ok = (np.abs(t_ref[j] - t) < 50_000_000) & np.isfinite(lat)
        rm, rn = earth.radii(ref[j[ok], 0])
        dt = (t_ref[j[ok]] - t[ok]) * 1e-9
        mv = np.zeros((ok.sum(), 3)) if vel is None else vel[ok]
        dn = (lat[ok] - ref[j[ok], 0]) * rm + mv[:, 0] * dt
        de = (lon[ok] - ref[j[ok], 1]) * rn * np.cos(ref[j[ok], 0]) + mv[:, 1] * dt
        return np.hypot(dn, de)

    nav_err = near_errors(sol.t_ns, sol.lat_rad, sol.lon_rad, sol.vel_ned)
    tf = np.array([f.t_ns for f in fixes])
    gnss_err = near_errors(tf, np.array([f.lat_rad for f in fixes]),
                           np.array([f.lon_rad for f in fixes]))
    return ekf, sol, nav_err, gnss_err


@pytest.mark.skipif(not os.path.exists(TLOG), reason="../shared/data/mavlink/"
                    "vtol-quadplane-sitl.tlog is not present (reference data beside the checkout)")
def test_real_sitl_log_does_not_diverge():
    ekf, sol, nav_err, gnss_err = fuse_sitl_tlog()
    assert ekf.initialized and np.all(np.isfinite(sol.lat_rad[10:]))
    assert nav_err.size > 50
    # bounded: no worse than the GNSS itself by more than a factor 2 (the reference is
    # telemetry-rate and its time is the log's arrival time)
    assert math.sqrt(np.mean(nav_err**2)) < 2.0 * math.sqrt(np.mean(gnss_err**2))
    assert nav_err[-20:].max() < 20.0
    assert ekf.stats["resets_from_gnss"] <= 2


def _horizontal_only(f):
    return GnssMeasurement(f.t_ns, f.lat_rad, f.lon_rad, f.alt_m, f.pos_std_m,
                           np.array([f.vel_ned[0], f.vel_ned[1], np.nan]), f.vel_std_mps)


def test_a_fix_without_vertical_velocity_is_a_five_component_measurement(flight):
    tr, gyro, accel, fixes = flight
    ekf = _ekf(tr)
    for f in fixes:
        ekf.add_gnss(_horizontal_only(f))
    sol = ekf.process(tr.t_ns, gyro, accel)
    assert ekf.stats["fixes_used"] == len(fixes)
    assert {r["dof"] for r in ekf.innovations} == {5}
    err = evaluate.compare(sol, tr)
    assert np.nanmax(err.horizontal[1000:]) < 5.0 and np.nanmax(np.abs(err.vel[1000:, :2])) < 0.5


def _snapshots(flight, step=25):
    """The flight's IMU as 4 Hz snapshots, its fixes, and a filter told of the unseen motion."""
    tr, gyro, accel, fixes = flight
    keep = np.arange(0, len(tr), step)
    ekf = _ekf(tr)
    ekf.set_unseen_motion(0, [0.01, 0.01, 0.01], [0.3, 0.3, 0.3], step / 100.0)
    return ekf, tr.t_ns[keep], gyro[keep], accel[keep], fixes


def test_unseen_motion_replays_the_same_whether_fixes_come_first_or_late(flight):
    """A roll-back replays each sample with the noise of its time: fixes queued before the
    IMU and fixes arriving 1 s late give the same state and covariance."""
    a, t, g, f, fixes = _snapshots(flight)
    for fx in fixes:
        a.add_gnss(fx)
    a.process(t, g, f)
    b, *_ = _snapshots(flight)
    b.set_unseen_motion(t[len(t) // 2], [0.01, 0.01, 0.01], [0.3, 0.3, 0.3], 0.25)
    a.set_unseen_motion(t[len(t) // 2], [0.01, 0.01, 0.01], [0.3, 0.3, 0.3], 0.25)
    k = 0
    for i in range(0, len(t), 4):
        b.process(t[i:i + 4], g[i:i + 4], f[i:i + 4])
        while k < len(fixes) and fixes[k].t_ns <= t[min(i + 3, len(t) - 1)] - 1_000_000_000:
            b.add_gnss(fixes[k])
            k += 1
    for fx in fixes[k:]:
        b.add_gnss(fx)
    assert b.stats["fixes_late_replayed"] > 50
    assert b.stats["fixes_used"] == a.stats["fixes_used"] == len(fixes)
    np.testing.assert_allclose(b.state.as_vector(), a.state.as_vector(), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.covariance, a.covariance, rtol=1e-6, atol=1e-12)


def test_a_fix_inside_a_dropout_sees_the_covariance_of_the_motion_not_seen(flight):
    """Samples missing for 3 s: the unseen motion grows as T^3, so the fix in the dropout
    is weighed with it (its innovation sigma larger than with a plain gap)."""
    def innovation_sigma(unseen):
        tr, gyro, accel, fixes = flight
        keep = np.arange(0, len(tr), 25)
        keep = keep[(tr.t_ns[keep] < 20e9) | (tr.t_ns[keep] > 23e9)]
        ekf = _ekf(tr)
        if unseen:
            ekf.set_unseen_motion(0, [0.01, 0.01, 0.01], [0.3, 0.3, 0.3], 0.25)
        for fx in fixes:
            ekf.add_gnss(fx)
        ekf.process(tr.t_ns[keep], gyro[keep], accel[keep])
        rec = next(r for r in ekf.innovations if r["t_ns"] == 22_000_000_000)
        return rec["std"][0]

    plain, unseen = innovation_sigma(False), innovation_sigma(True)
    # the fixes of 21 s and 22 s, 1.25 s and 1 s after a sample: the unseen motion's
    # densities times 5 and 4 give the position about 1 m more of 1-sigma than the sensor's
    # noise alone (the fix's own 2 m dominates the plain case)
    assert math.sqrt(unseen ** 2 - plain ** 2) > 1.0


# --------------------------------------------------------------------------------------
# extra Gauss-Markov states: a bias instability as a sum of processes, the receiver's
# correlated error


def test_outage_drift_variance_of_a_gauss_markov_sum_matches_its_quadrature(static30):
    # a gyro bias about east made of three Gauss-Markov processes (stationary from the start)
    # moves the north position by g int_0^T (T - r)^2 / 2 b(r) dr: its variance by quadrature
    # of the summed autocovariance sum s_k^2 exp(-|r1 - r2| / tau_k)
    tr, T = static30, 30.0
    g = float(earth.gravity(tr.lat_rad[0], tr.alt_m[0]))
    comps = [(0.8, 2e-4), (18.0, 1.5e-4), (400.0, 1e-4)]
    ey = lambda s: (0.0, s, 0.0)  # noqa: E731
    nz = ImuNoise(gyro_bias_instability=ey(comps[2][1]), gyro_bias_tau_s=comps[2][0],
                  gyro_bias_extra=[(t, ey(s)) for t, s in comps[:2]])
    sg = InitialSigma(pos_m=TINY, vel_mps=TINY, att_rad=TINY, accel_bias=TINY)
    ekf = _free_ekf(tr, nz, sg)
    assert ekf.k == 15 + 6
    n = 600
    r = (np.arange(n) + 0.5) * T / n
    w = g * (T - r) ** 2 / 2 * T / n
    d = np.abs(r[:, None] - r[None, :])
    ref = sum(w @ (s * s * np.exp(-d / t)) @ w for t, s in comps)
    assert ekf.covariance[0, 0] == pytest.approx(ref, rel=0.03)


def _receiver_run(gnss_params, cfg, runs=20, rate_hz=50.0):
    """Mean NEES of the 6 position and velocity states over ``runs`` runs and the epochs
    after 10 s of a 60 s flight (a turn), IMU with white noise (known to the filter), GNSS
    from the simulator's receiver model (imuflow.sim.gnss) with per-axis accuracies."""
    from imuflow.sim.gnss import simulate_gnss

    tr = from_segments([{"kind": "straight", "duration_s": 20},
                        {"kind": "turn", "duration_s": 20, "angle_deg": 90},
                        {"kind": "straight", "duration_s": 20}], MC_START, rate_hz)
    noise = ImuNoise(gyro_arw=0.2 * D2R / 60, accel_vrw=0.05 / 60)
    sigma = InitialSigma(pos_m=3.0, vel_mps=0.1, att_rad=(0.2 * D2R, 0.2 * D2R, 1.0 * D2R),
                         gyro_bias=TINY, accel_bias=TINY)
    ps = np.hypot(gnss_params.white_sigma_ned_m, gnss_params.gm_sigma_ned_m)
    step = int(round(rate_hz))
    epochs = np.arange(10 * step, len(tr), step)
    nees = np.empty((runs, epochs.size))
    for run in range(runs):
        rng = np.random.default_rng(100 + run)
        gyro, accel, bg, ba = imu_with_errors(tr, noise, rng)
        fx = simulate_gnss(tr.t_ns, tr.lat_rad, tr.lon_rad, tr.alt_m, tr.vel_ned, gnss_params,
                           seed=run)
        ekf = Ekf(noise, initial=perturbed_start(tr, sigma, rng), sigma=sigma, config=cfg)
        ekf.add_gnss_batch(fx["t_ns"], np.radians(fx["lat_deg"]), np.radians(fx["lon_deg"]),
                           fx["alt_m"], ps, fx["vel_ned"], gnss_params.vel_sigma_ned_mps)
        sol = ekf.process(tr.t_ns, gyro, accel)
        x = evaluate.error_state(sol.take(epochs), _sub(tr, epochs), bg[epochs], ba[epochs])[:, :6]
        sd = np.sqrt(sol.p_diag[epochs, :6])
        nees[run] = np.sum((x / sd) ** 2, axis=1)
    return nees.mean()


@pytest.mark.parametrize("receiver, filter_cfg, inside", [
    ("white", {}, True),
    ("correlated", {"gnss_error_tau_s": 300.0, "gnss_error_share": 0.8}, True),
    ("correlated", {}, False),     # the correlated error taken as white: over-confident
])
def test_nees_is_consistent_with_a_white_and_a_correlated_receiver(receiver, filter_cfg, inside):
    from imuflow.sim.gnss import GnssParams

    p = GnssParams(white_sigma_ned_m=(1.5, 1.5, 3.0), gm_sigma_ned_m=0.0) if receiver == "white" \
        else GnssParams()     # white 1/1/2 m + Gauss-Markov 2/2/4 m, 300 s: share 0.8
    runs = 20
    mean = _receiver_run(p, EkfConfig(**filter_cfg), runs)
    # the receiver's correlated error is nearly constant over the flight: about one
    # independent sample per run, hence the bounds of the runs alone, at 99 %
    lo, hi = evaluate.nees_bounds(6, runs, 0.99)
    assert (lo < mean < hi) == inside, (mean, lo, hi)


def test_a_noise_model_with_more_components_keeps_the_state_and_late_fixes_still_replay(flight):
    import dataclasses

    tr, gyro, accel, fixes = flight
    cfg = dict(gnss_error_tau_s=300.0, gnss_error_share=0.5)
    half = len(tr) // 2
    ekf = _ekf(tr, **cfg)
    for f in fixes:
        if f.t_ns <= tr.t_ns[half]:
            ekf.add_gnss(f)
    ekf.process(tr.t_ns[:half], gyro[:half], accel[:half])
    P0 = ekf.covariance
    assert ekf.k == 18
    more = dataclasses.replace(MC_NOISE, gyro_bias_extra=[(5.0, 1e-4), (50.0, 1e-4)])
    ekf.set_noise(more)
    assert ekf.k == 24
    P1 = ekf.covariance
    np.testing.assert_array_equal(P1[:18, :18], P0)       # the receiver's states kept too
    np.testing.assert_allclose(np.diag(P1)[18:], 1e-8)    # the new ones at their stationary variance
    assert not P1[:18, 18:].any()
    # a fix 1 s late rolls back to a checkpoint made before the change
    late = [f for f in fixes if f.t_ns > tr.t_ns[half]]
    sol = ekf.process(tr.t_ns[half:half + 200], gyro[half:half + 200], accel[half:half + 200])
    assert sol.p_diag.shape[1] == 24
    assert ekf.add_gnss(late[0]) == "replayed"
    ekf.process(tr.t_ns[half + 200:], gyro[half + 200:], accel[half + 200:])
    assert np.all(np.isfinite(ekf.covariance)) and ekf.stats["fixes_rejected_gate"] == 0

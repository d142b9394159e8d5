"""Diagnostics of one flight: the fusion's state errors when GNSS is lost, which part of that
state drives the outage error, and the heading and receiver checks over several seeds.
"""

from __future__ import annotations

import math

import numpy as np

from imuflow.experiment.chains import node_params, run_chain, truth_solution
from imuflow.experiment.environments import ENVIRONMENTS, OUTAGE_S
from imuflow.experiment.free_inertial import free_inertial, sensor_errors_at


def imu_error_adev(t_ns, x, truth, tau_s=1.0, rate_hz=None):
    """Allan deviation at ``tau_s`` of the error of the IMU a fusion was fed: ``x`` (n, 6)
    at ``t_ns`` minus the simulator's error-free rates and specific forces (truth, linearly
    interpolated at ``t_ns``), overlapping estimator (:func:`imuflow.allan.deviation.oadev`).

    Returns ``{"gyro": [x, y, z] rad/s, "accel": [x, y, z] m/s^2}``.
    """
    from imuflow.allan.deviation import oadev

    tt = (np.asarray(truth["t_ns"]) - truth["t_ns"][0]) * 1e-9
    t = (np.asarray(t_ns) - truth["t_ns"][0]) * 1e-9
    ok = (t >= tt[0]) & (t <= tt[-1])
    true = np.column_stack([np.interp(t[ok], tt, truth[k][:, i]) for k in ("gyro", "accel") for i in range(3)])
    err = x[ok] - true
    fs = rate_hz or 1.0 / float(np.median(np.diff(t[ok])))
    dev = oadev(err, fs, [tau_s]).dev.reshape(-1, 6)[0]
    return {"gyro": dev[:3].tolist(), "accel": dev[3:].tolist()}


def state_errors_at(sol, truth, t_s):
    """The fusion's errors at ``t_s`` (s from the start), estimate minus truth: ``gyro_bias``
    (rad/s), ``accel_bias`` (m/s^2), ``att`` (NED rotation vector, rad), ``vel`` (m/s)."""
    from imuflow.ins import evaluate
    from imuflow.ins.strapdown import NavSolution

    tt = truth["t_ns"]
    target = tt[0] + int(round(t_s * 1e9))
    i = int(np.searchsorted(sol.t_ns, target))
    j = int(np.searchsorted(tt, sol.t_ns[min(i, len(sol.t_ns) - 1)]))
    if i >= len(sol.t_ns) or j >= len(tt) or not np.isfinite(sol.lat_rad[i]):
        return None
    one = NavSolution(sol.t_ns[i:i + 1], sol.lat_rad[i:i + 1], sol.lon_rad[i:i + 1], sol.alt_m[i:i + 1],
                      sol.vel_ned[i:i + 1], sol.quat[i:i + 1])
    e = evaluate.compare(one, truth_solution(truth))
    return {"gyro_bias": (sol.gyro_bias[i] - truth["gyro_bias"][j]).tolist(),
            "accel_bias": (sol.accel_bias[i] - truth["accel_bias"][j]).tolist(),
            "att": e.att[0].tolist(), "vel": e.vel[0].tolist()}


def decompose_outage(sol, imu_t, imu, truth, sim, t_start_s=OUTAGE_S[0], t_end_s=OUTAGE_S[1]):
    """Which part of the fusion's state at the outage start drives the error at its end.

    Free-inertial runs over the outage on the IMU the fusion saw (N, E, D error at the end, m):

    - ``bias_estimates``: from the true navigation state, the IMU corrected by the filter's
      bias estimates at the start (what the estimated biases alone cost);
    - ``nav_state``: from the filter's navigation state (position, velocity, attitude
      including heading), the IMU corrected by the true sensor errors at the start (what the
      navigation state alone costs);
    - ``fusion``: from the filter's state with its own bias estimates: the fusion itself.
    """
    from imuflow.ins.strapdown import InsState

    tt = truth["t_ns"]
    i = int(np.searchsorted(sol.t_ns, tt[0] + int(round(t_start_s * 1e9))))
    if i >= len(sol.t_ns) or not np.isfinite(sol.lat_rad[i]):
        return None
    est = InsState(int(sol.t_ns[i]), float(sol.lat_rad[i]), float(sol.lon_rad[i]), float(sol.alt_m[i]),
                   sol.vel_ned[i].copy(), sol.quat[i].copy())
    bias_est = (sol.gyro_bias[i], sol.accel_bias[i])
    true_err = sensor_errors_at(sim, truth, imu_t, t_start_s)
    g, a = imu[:, :3], imu[:, 3:]
    return {"bias_estimates": free_inertial(imu_t, g, a, truth, t_start_s, t_end_s, bias_est).tolist(),
            "nav_state": free_inertial(imu_t, g, a, truth, t_start_s, t_end_s, true_err, start=est).tolist(),
            "fusion": free_inertial(imu_t, g, a, truth, t_start_s, t_end_s, bias_est, start=est).tolist()}


def heading_check(seeds, chain="A"):
    """The paper's IMU with and without the vertical gyro's turn-on bias: RMS heading error
    and x/y gyro-bias error at the outage start (deg, deg/s) and mean horizontal error at its
    end (m), to tell whether the (unobservable) heading matters for the outage."""
    from imuflow.sim.scenario import Simulator
    from imuflow.units import DEG, DEG_PER_S

    cases = {"paper": "paper",
             "paper, no vertical turn-on bias": {"base": "paper", "gyro": {"turn_on_bias_sigma_deg_per_s": [0.3, 0.3, 0.0]}}}
    out = {}
    for name, imu in cases.items():
        hd, bxy, hor = [], [], []
        for seed in seeds:
            d = Simulator({"scenario": "paper", "seed": int(seed), "imu": imu}).run()
            i = d["imu"]
            x = np.column_stack([i["gyro"], i["accel"]])
            _, _, fusion, _, _, s = run_chain(chain, i["t_ns"], x, d["gnss"], truth_solution(d["truth"]))
            st = state_errors_at(fusion.full_rate, d["truth"], OUTAGE_S[0])
            if st is None or s["outage"] is None:
                continue
            hd.append(st["att"][2] / DEG)
            bxy.append(np.array(st["gyro_bias"][:2]) / DEG_PER_S)
            hor.append(s["outage"]["horizontal_m"])
        out[name] = {"heading_deg": float(np.sqrt(np.mean(np.square(hd)))),
                     "gyro_bias_xy_deg_s": np.sqrt(np.mean(np.square(bxy), axis=0)).tolist(),
                     "outage_horizontal_m": float(np.mean(hor)), "seeds": len(hor)}
    return out


RECEIVERS = {
    "default": {"base": "paper"},
    "white": {"base": "paper", "gm_sigma_ned_m": [0.0, 0.0, 0.0],
              "white_sigma_ned_m": [math.sqrt(5.0), math.sqrt(5.0), math.sqrt(20.0)]},
}
"""GNSS receivers for :func:`gnss_check`: the simulator's default (white 1/1/2 m plus a 300 s
Gauss-Markov 2/2/4 m) and one with the same stated accuracy, all of it white."""

RECEIVER_FUSION = {"default": {}, "white": {"gnss_error_share": 0.0}}
"""The fusion params over the node's for each receiver: the filter is told the white one's
error is white (``gnss_error_share`` 0), the default one's is the node's (its default 0.8)."""


def gnss_check(seeds, env="paper", chain="A"):
    """The same flights with each receiver of :data:`RECEIVERS` (the fusion told its error model,
    :data:`RECEIVER_FUSION`): the fixes' own error, the fused error while GNSS is valid, the
    mean NEES and the outage-end horizontal error (means over ``seeds``)."""
    from imuflow.sim.scenario import Simulator

    out = {}
    for name, gn in RECEIVERS.items():
        rows = []
        for seed in seeds:
            d = Simulator({"scenario": "paper", "seed": int(seed), "imu": ENVIRONMENTS[env]["imu"],
                           "gnss": gn}).run()
            imu = d["imu"]
            x = np.column_stack([imu["gyro"], imu["accel"]])
            s = run_chain(chain, imu["t_ns"], x, d["gnss"], truth_solution(d["truth"]),
                          fusion_params=RECEIVER_FUSION[name])[-1]
            rows.append([_gnss_error(d["gnss"], d["truth"])["horizontal_rms_m"], s["rms_horizontal_gnss_m"],
                         s["mean_nees"], s["outage"]["horizontal_m"] if s["outage"] else math.nan])
        m = np.nanmean(np.array(rows), axis=0)
        out[name] = {"fix_horizontal_rms_m": float(m[0]), "fused_horizontal_rms_m": float(m[1]),
                     "mean_nees": float(m[2]), "outage_horizontal_m": float(m[3]), "seeds": len(rows)}
    return out


def _gnss_error(gnss, truth, outage=OUTAGE_S):
    """Horizontal and vertical RMS error of the fixes themselves (against truth), m."""
    from imuflow.ins.earth import radii

    tt = truth["t_ns"]
    j = np.clip(np.searchsorted(tt, gnss["t_ns"]), 0, len(tt) - 1)
    lat = truth["lat_rad"][j]
    rm, rn = radii(lat)
    alt = truth["alt_m"][j]
    dn = (np.radians(gnss["lat_deg"]) - lat) * (rm + alt)
    de = (np.radians(gnss["lon_deg"]) - truth["lon_rad"][j]) * (rn + alt) * np.cos(lat)
    dd = -(gnss["alt_m"] - alt)
    rel = (gnss["t_ns"] - tt[0]) / 1e9
    ok = rel >= node_params("eval_pre")["settle_s"]
    if not ok.any():
        return {"horizontal_rms_m": math.nan, "down_rms_m": math.nan}
    return {"horizontal_rms_m": float(np.sqrt(np.mean(dn[ok] ** 2 + de[ok] ** 2))),
            "down_rms_m": float(np.sqrt(np.mean(dd[ok] ** 2)))}

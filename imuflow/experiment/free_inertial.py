"""Free-inertial references for the outage: strapdown runs from the true state, and their
closed forms from the IMU error model (what the navigation error over 30 s without GNSS must be
when the filter is left out).
"""

from __future__ import annotations

import math

import numpy as np

from imuflow.experiment.chains import truth_solution
from imuflow.experiment.environments import FS_HZ, OUTAGE_S


def free_inertial(imu_t, gyro, accel, truth, t_start_s=OUTAGE_S[0], t_end_s=OUTAGE_S[1],
                  correction=None, start=None):
    """Strapdown from the true state at ``t_start_s`` to ``t_end_s`` (no GNSS, no filter).

    Parameters
    ----------
    imu_t, gyro, accel : the IMU record (ns, rad/s, m/s^2)
    truth : dict of the simulator's truth
    correction : (gyro (n,3), accel (n,3)) or (gyro (3,), accel (3,)) or None
        Subtracted from the IMU first (e.g. the sensor errors known at the start).
    start : InsState, optional
        Start from this state (at its own time) instead of the truth.

    Returns
    -------
    ndarray (3,)
        North, east, down position error at ``t_end_s``, m.
    """
    from imuflow.ins import evaluate
    from imuflow.ins.strapdown import InsState, Strapdown

    tt = truth["t_ns"]
    ta = tt[0] + int(round(t_start_s * 1e9))
    tb = tt[0] + int(round(t_end_s * 1e9))
    i = int(np.searchsorted(tt, ta))
    st = start if start is not None else InsState(
        int(tt[i]), float(truth["lat_rad"][i]), float(truth["lon_rad"][i]), float(truth["alt_m"][i]),
        truth["vel_ned"][i].copy(), truth["quat"][i].copy())
    sel = (imu_t > st.t_ns) & (imu_t <= tb)
    g, a = gyro[sel], accel[sel]
    if correction is not None:
        cg, ca = (np.asarray(c, float) for c in correction)
        g = g - (cg[sel] if cg.ndim == 2 else cg)
        a = a - (ca[sel] if ca.ndim == 2 else ca)
    sol = Strapdown(st).process(imu_t[sel], g, a)
    last = sol.state(-1)
    from imuflow.ins.strapdown import NavSolution

    one = NavSolution(np.array([last.t_ns]), np.array([last.lat_rad]), np.array([last.lon_rad]),
                      np.array([last.alt_m]), last.vel_ned[None], last.quat[None])
    return evaluate.compare(one, truth_solution(truth)).ned[0]


def sensor_errors_at(sim, truth, imu_t, t_start_s=OUTAGE_S[0]):
    """The slowly varying sensor errors frozen at ``t_start_s``: scale factor and misalignment
    on the true input (``(M - I) u``) plus the true bias at that instant; (gyro, accel) at the
    IMU times (rad/s, m/s^2)."""
    real = sim.imu_model.realization
    tt = truth["t_ns"]
    i = int(np.searchsorted(tt, tt[0] + int(round(t_start_s * 1e9))))
    out = []
    for key, mat in (("gyro", real["gyro_matrix"]), ("accel", real["accel_matrix"])):
        u = np.column_stack([np.interp(imu_t, tt, truth[key][:, k]) for k in range(3)])
        out.append(u @ (mat - np.eye(3)).T + truth[f"{key}_bias"][i])
    return out[0], out[1]


def _aliased_density(sensor, fs_hz):
    """One-sided PSD near 0 Hz, after sampling at ``fs_hz`` without an anti-alias filter, of
    a triad's random vibration: the sum of the PSD at the multiples of ``fs_hz`` (both sides
    of each fold), SI^2/Hz; 0 without random vibration."""
    rv = sensor.vibration.random
    if rv is None:
        return 0.0
    k = np.arange(1, int(rv.f_max_hz / fs_hz) + 2) * fs_hz
    eps = 1e-6 * fs_hz
    return float(np.sum(rv.psd_at(k - eps) + rv.psd_at(k + eps)))


def _quad_var(weights, cov):
    return float(weights @ cov @ weights)


def free_inertial_closed_form(imu_params=None, T=OUTAGE_S[1] - OUTAGE_S[0], t_before=OUTAGE_S[0],
                              lat_deg=40.0, alt_m=5000.0, fs_hz=FS_HZ, n=600):
    """1-sigma position error of a free-inertial run over ``T`` s from a perfect state, from
    the IMU error model alone (level, unaccelerated flight, over a time << the Schuler period).

    North error: g times the triple integral of the east-axis (pitch) gyro error plus the
    double integral of the north accelerometer error; east alike; down: the double integral
    of the vertical accelerometer error (gyro errors do not reach it to first order). With a
    weight ``w(r)`` = (T - r)^2 / 2 (gyro) or (T - r) (accelerometer), the variance of
    ``int w e`` is ``w^T C w`` for the error's covariance ``C``; closed forms (g^2 N^2 T^5/20,
    N^2 T^3/3, g b T^3/6, g^2 K^2 T^7/252, ...) hold for the white, constant and random-walk
    parts, and the bias instability uses the simulator's definition (a sum of Gauss-Markov
    processes, :func:`imuflow.sim.imu_errors.fit_bias_instability`) by quadrature on ``n``
    points.

    Two cases:

    - ``sensor_known``: the state and the sensor errors (bias, scale factor) are exact at the
      start: only white noise, rate random walk and the bias-instability *change* act;
    - ``sensor_unknown``: the state is exact but nothing is known of the sensor (no filter at
      all): the turn-on bias, the bias instability and random walk accumulated over
      ``t_before`` s, and the accelerometer scale factor on gravity add.

    Returns
    -------
    dict
        ``{case: {"ned_m": [sN, sE, sD], "horizontal_rms_m": sqrt(sN^2 + sE^2), "terms":
        {name: [sN, sE, sD]}}}``.
    """
    from imuflow.ins.earth import gravity
    from imuflow.sim.bias_instability import fit_bias_instability
    from imuflow.sim.imu_params import ImuErrorParams

    p = imu_params if imu_params is not None else ImuErrorParams.paper()
    g = float(gravity(math.radians(lat_deg), alt_m))
    r = (np.arange(n) + 0.5) * T / n
    dr = T / n
    w_gyro = g * (T - r) ** 2 / 2.0 * dr        # rate error -> horizontal position (times g)
    w_acc = (T - r) * dr                        # specific-force error -> position
    rr1, rr2 = np.meshgrid(r, r, indexing="ij")
    mn = np.minimum(rr1, rr2)

    def gm_cov(sensor, known):
        tau_min, tau_max = sensor.bias_instability_tau_s
        tc, var, _ = fit_bias_instability(tau_min, tau_max, 1.0 / fs_hz)
        c = np.zeros_like(rr1)
        for tci, vi in zip(tc, var):
            e = np.exp(-np.abs(rr1 - rr2) / tci)
            if known:   # b(r) - b(0): cov e^{-|r1-r2|/tc} - e^{-r1/tc} - e^{-r2/tc} + 1
                e = e - np.exp(-rr1 / tci) - np.exp(-rr2 / tci) + 1.0
            c += vi * e
        return c       # for B = 1

    cases = {}
    for case, known in (("sensor_known", True), ("sensor_unknown", False)):
        terms = {}
        for sensor, w, axes in ((p.gyro, w_gyro, (1, 0, None)), (p.accel, w_acc, (0, 1, 2))):
            # axes: the sensor axis driving north, east, down (FRD body heading north: the
            # pitch gyro is y, the roll gyro x; accelerometer x north, y east, z down)
            name = "gyro" if sensor is p.gyro else "accel"
            cgm = gm_cov(sensor, known) if np.any(sensor.bias_instability > 0) else None
            for term in ("white", "bias_instability", "random_walk", "turn_on", "scale_factor"):
                vals = []
                for k in axes:
                    if k is None:
                        vals.append(0.0)
                        continue
                    if term == "white":
                        v = sensor.white_noise[k] ** 2 * float(w @ w) / dr
                    elif term == "bias_instability":
                        v = 0.0 if cgm is None else sensor.bias_instability[k] ** 2 * _quad_var(w, cgm)
                    elif term == "random_walk":
                        cov = mn if known else mn + t_before
                        v = sensor.random_walk[k] ** 2 * _quad_var(w, cov)
                    elif term == "turn_on":
                        v = 0.0 if known else (sensor.turn_on_bias_sigma[k] ** 2 + sensor.bias[k] ** 2) * w.sum() ** 2
                    else:   # scale factor on the true input: gravity on the vertical accelerometer
                        u = g if (name == "accel" and k == 2) else 0.0
                        v = 0.0 if known else (sensor.scale_factor_sigma[k] ** 2 + sensor.scale_factor[k] ** 2) * (u * w.sum()) ** 2
                    vals.append(v)
                terms[f"{name}_{term}"] = vals
        for sensor, w, axes, name in ((p.gyro, w_gyro, (1, 0, None), "gyro"),
                                      (p.accel, w_acc, (0, 1, 2), "accel")):
            s0 = _aliased_density(sensor, fs_hz)
            if s0 > 0:
                # random vibration folded onto 0 Hz acts as white noise of density N^2 = S/2
                ax_scale = sensor.vibration.random.axes
                terms[f"{name}_vibration_aliased"] = [
                    0.0 if k is None else s0 / 2.0 * ax_scale[k] ** 2 * float(w @ w) / dr for k in axes]
        tot = np.sqrt(np.sum([v for v in terms.values()], axis=0))
        cases[case] = {"ned_m": tot.tolist(), "horizontal_rms_m": float(math.hypot(tot[0], tot[1])),
                       "terms": {k: np.sqrt(v).tolist() for k, v in terms.items() if np.any(np.asarray(v) > 0)}}
    return cases

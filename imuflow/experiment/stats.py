"""Statistics over seeds of the paper's experiment (Ma, Zheng & Wu 2007, section 5).

Provides

- :data:`PAPER_FIG7`: the paper's own figures of section 5 (direct, pre-processed), and
  :data:`METRICS`: the quantities compared with them;
- :func:`per_seed`, :func:`aggregate`: per-variant statistics over seeds (mean, standard
  deviation with ddof = 1, RMS) of the horizontal RMS error while GNSS is valid and the
  latitude (north), longitude (east) and altitude errors at the end of the 120-150 s outage;
- :func:`paired`: the paired difference B - A over the same seeds, with its standard error
  (of any metric of :func:`per_seed`);
- :func:`free_inertial_summary`: the free-inertial runs (RMS over seeds) beside their closed
  forms, per IMU environment;
- :func:`state_at_outage`: the fusion's errors at the outage start and the decomposition of
  the outage error (RMS over seeds);
- :func:`pct_change`: a relative change in per cent.

Units: m, s; deg, deg/s and mg in :func:`state_at_outage`.
"""

from __future__ import annotations

import math

import numpy as np

from imuflow.experiment import environments as E
from imuflow.experiment import free_inertial as FI

PAPER_FIG7 = {
    "gnss_h": (10.0, 8.0), "lat": (200.0, 50.0), "lon": (300.0, 50.0), "alt": (200.0, 50.0),
    "hor": (math.hypot(200.0, 300.0), math.hypot(50.0, 50.0)),
}
"""The paper's section 5 figures (m): (direct, pre-processed). ``hor`` is derived here from
its latitude and longitude figures; the paper does not print it."""

METRICS = {
    "gnss_h": "horizontal RMS error while GNSS is valid",
    "lat": "latitude (north) error at the outage end",
    "lon": "longitude (east) error at the outage end",
    "alt": "altitude error at the outage end",
    "hor": "horizontal error at the outage end",
}


def pct_change(new, old):
    """``100 (new - old) / old``; NaN when ``old`` is 0."""
    return 100.0 * (new - old) / old if old else math.nan


def per_seed(results, variant):
    """Per-seed metric arrays of one variant: gnss_h, lat, lon, alt (absolute, m), hor,
    sigma (filter 1-sigma N, E, D at the outage end, (n, 3)), ned (signed, (n, 3)), nees,
    rejected."""
    rows = [r["runs"][variant] for r in results if variant in r["runs"]]
    ned = np.array([x["outage"]["ned_m"] if x["outage"] else [np.nan] * 3 for x in rows], float)
    sig = np.array([x["outage"]["sigma_ned_m"] if x["outage"] else [np.nan] * 3 for x in rows], float)
    return {"gnss_h": np.array([x["rms_horizontal_gnss_m"] for x in rows], float),
            "lat": np.abs(ned[:, 0]), "lon": np.abs(ned[:, 1]), "alt": np.abs(ned[:, 2]),
            "hor": np.hypot(ned[:, 0], ned[:, 1]), "ned": ned, "sigma": sig,
            "nees": np.array([x["mean_nees"] for x in rows], float),
            "rejected": np.array([x["fixes_rejected"] for x in rows], float),
            "adev_gyro": _adev(rows, "gyro"), "adev_accel": _adev(rows, "accel")}


def _adev(rows, sensor):
    """Per seed: the RMS over the three axes of the 1 s Allan deviation of the error of the IMU
    the fusion was fed (``adev_1s``; rad/s or m/s^2), NaN where a run has none."""
    return np.array([math.sqrt(np.mean(np.square(x["adev_1s"][sensor]))) if x.get("adev_1s")
                     else math.nan for x in rows], float)


def _stats(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"mean": math.nan, "std": math.nan, "rms": math.nan, "n": 0}
    return {"mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
            "rms": float(np.sqrt(np.mean(x ** 2))), "n": int(x.size)}


def aggregate(results, variants):
    """``{variant: {metric: stats}}`` with stats ``mean, std, rms, n``, the metrics
    :data:`METRICS` and ``adev_gyro`` / ``adev_accel`` (the 1 s Allan deviation of the fed IMU's
    error, RMS over the axes; rad/s, m/s^2); also ``ned_rms``
    (RMS over seeds of the signed N, E, D errors), ``sigma_rms`` (RMS of the filter's
    1-sigma), ``nees`` and ``rejected`` means."""
    out = {}
    for v in variants:
        p = per_seed(results, v)
        a = {m: _stats(p[m]) for m in (*METRICS, "adev_gyro", "adev_accel")}
        a["ned_rms"] = np.sqrt(np.nanmean(p["ned"] ** 2, axis=0)).tolist()
        a["sigma_rms"] = np.sqrt(np.nanmean(p["sigma"] ** 2, axis=0)).tolist()
        a["nees"] = float(np.nanmean(p["nees"]))
        a["rejected"] = float(np.nanmean(p["rejected"]))
        out[v] = a
    return out


def paired(results, va, vb, metric):
    """Paired difference B - A over the seeds both have: mean, standard error, and the count
    of seeds where B is lower."""
    a, b = per_seed(results, va)[metric], per_seed(results, vb)[metric]
    d = b - a
    d = d[np.isfinite(d)]
    n = d.size
    se = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"mean": float(d.mean()) if n else math.nan, "se": se,
            "b_lower": int(np.sum(d < 0)), "n": n}


def free_inertial_summary(results, envs):
    """Per environment: RMS over seeds (N, E, D) of the free-inertial runs and the closed
    forms for the environment's IMU model."""
    from imuflow.sim.imu_params import ImuErrorParams

    out = {}
    for env in envs:
        fr = [r["env"][env].get("free_inertial_ned_m") for r in results if env in r["env"]]
        fr = [f for f in fr if f]
        if not fr:
            continue
        runs = {k: np.sqrt(np.mean(np.array([f[k] for f in fr]) ** 2, axis=0)).tolist()
                for k in fr[0]}
        cf = FI.free_inertial_closed_form(ImuErrorParams.from_dict(E.ENVIRONMENTS[env]["imu"]))
        gn = [r["env"][env]["gnss"] for r in results if env in r["env"]]
        out[env] = {"runs": runs, "closed_form": cf, "n": len(fr),
                    "gnss_fix_horizontal_rms_m": float(np.sqrt(np.mean([g["horizontal_rms_m"] ** 2 for g in gn]))),
                    "gnss_fix_down_rms_m": float(np.sqrt(np.mean([g["down_rms_m"] ** 2 for g in gn])))}
    return out


def state_at_outage(results, variants):
    """RMS over seeds of the fusion's errors at 120 s and of the decomposition runs.

    Returns ``{variant: {"heading_deg", "tilt_deg" (N, E), "gyro_bias_deg_s" (x, y, z),
    "accel_bias_mg", "vel_mps" (N, E, D), and the horizontal RMS (m) of the decomposition
    runs "bias_estimates", "nav_state", "fusion" (:func:`imuflow.experiment.diagnostics.decompose_outage`)}}``.
    """
    from imuflow.units import DEG, DEG_PER_S, MG

    out = {}
    for v in variants:
        rows = [r["runs"][v] for r in results if v in r["runs"]]
        st = [x["at_outage_start"] for x in rows if x.get("at_outage_start")]
        dc = [x["decomposition"] for x in rows if x.get("decomposition")]
        if not st:
            continue

        def rms(key, scale):
            a = np.array([x[key] for x in st], float) / scale
            return np.sqrt(np.mean(a ** 2, axis=0)).tolist()

        d = {"heading_deg": rms("att", DEG)[2], "tilt_deg": rms("att", DEG)[:2],
             "gyro_bias_deg_s": rms("gyro_bias", DEG_PER_S), "accel_bias_mg": rms("accel_bias", MG),
             "vel_mps": rms("vel", 1.0)}
        for k in ("bias_estimates", "nav_state", "fusion"):
            if dc:
                a = np.array([x[k] for x in dc], float)
                d[k] = float(np.sqrt(np.mean(a[:, 0] ** 2 + a[:, 1] ** 2)))
        out[v] = d
    return out

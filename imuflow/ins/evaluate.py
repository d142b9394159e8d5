"""Navigation accuracy against truth: errors, NEES, and a run summary.

Provides
--------
- :func:`compare`: north/east/down, horizontal and 3D position errors, velocity and attitude
  errors of a navigation solution against a truth (interpolated to the solution's times).
- :func:`error_state`: the filter's error state (sign conventions of
  :mod:`imuflow.ins.error_model`) from a solution, the truth and the true sensor biases, for
  NEES.
- :func:`nees`, :func:`nees_bounds`: normalised estimation error squared and the two-sided
  chi-square bounds of its average over Monte Carlo runs (Bar-Shalom, Li and Kirubarajan,
  "Estimation with Applications to Tracking and Navigation", 2001, section 5.4.2).
- :func:`outage_intervals`, :func:`outages_from_fixes`, :func:`summarize`,
  :func:`format_summary`: RMS error while GNSS is valid, the error at the end of each
  outage, maxima.

Units: m, m/s, rad; times int64 ns. Attitude error: the rotation vector (NED, rad) of
``C_nav C_truth^T``; position error: nav minus truth in local NED metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .attitude import quat_conjugate, quat_multiply, quat_normalize, quat_to_rotvec
from .earth import radii

__all__ = ["NavErrors", "compare", "error_state", "nees", "nees_bounds",
           "outage_intervals", "outages_from_fixes", "summarize", "format_summary"]


@dataclass
class NavErrors:
    """Errors of a navigation solution (nav minus truth).

    Attributes
    ----------
    t_ns : ndarray int64 (n,)
    ned : ndarray (n, 3)
        Position error north, east, down, m.
    horizontal, d3 : ndarray (n,)
        Horizontal and 3D position error, m.
    vel : ndarray (n, 3)
        Velocity error NED, m/s.
    att : ndarray (n, 3)
        Attitude error, rotation vector in NED, rad (``C_nav = exp([att x]) C_truth``).
    """

    t_ns: np.ndarray
    ned: np.ndarray
    horizontal: np.ndarray
    d3: np.ndarray
    vel: np.ndarray
    att: np.ndarray

    @staticmethod
    def concatenate(parts) -> "NavErrors":
        """Join errors in time order."""
        parts = list(parts)
        return NavErrors(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in parts[0].__dict__})


def _interp_truth(truth, t):
    tt = np.asarray(truth.t_ns)
    if tt.shape == t.shape and np.array_equal(tt, t):
        return truth.lat_rad, truth.lon_rad, truth.alt_m, truth.vel_ned, truth.quat
    if t.size and (t.min() < tt[0] or t.max() > tt[-1]):
        raise ValueError("truth must cover the solution's times")
    x = (t - tt[0]).astype(float)
    xp = (tt - tt[0]).astype(float)
    lat = np.interp(x, xp, truth.lat_rad)
    lon = np.interp(x, xp, np.unwrap(truth.lon_rad))
    alt = np.interp(x, xp, truth.alt_m)
    vel = np.stack([np.interp(x, xp, truth.vel_ned[:, i]) for i in range(3)], -1)
    # normalised linear interpolation of quaternions (nlerp) with sign continuity
    q = np.array(truth.quat, dtype=float)
    flip = np.cumsum(np.concatenate([[0], (np.sum(q[1:] * q[:-1], axis=1) < 0)])) % 2 == 1
    q[flip] *= -1
    quat = quat_normalize(np.stack([np.interp(x, xp, q[:, i]) for i in range(4)], -1))
    return lat, lon, alt, vel, quat


def compare(nav, truth) -> NavErrors:
    """Errors of ``nav`` against ``truth``.

    Parameters
    ----------
    nav : NavSolution-like
        Has ``t_ns, lat_rad, lon_rad, alt_m, vel_ned, quat``.
    truth : Trajectory-like
        Same fields; interpolated to ``nav.t_ns`` when the times differ.

    Rows where the solution is NaN stay NaN.
    """
    t = np.asarray(nav.t_ns, dtype=np.int64)
    lat, lon, alt, vel, quat = _interp_truth(truth, t)
    rm, rn = radii(lat)
    dlon = np.angle(np.exp(1j * (np.asarray(nav.lon_rad) - lon)))
    ned = np.stack([(nav.lat_rad - lat) * (rm + alt),
                    dlon * (rn + alt) * np.cos(lat),
                    -(nav.alt_m - alt)], -1)
    dv = np.asarray(nav.vel_ned) - vel
    qn = np.asarray(nav.quat, dtype=float)
    bad = ~np.all(np.isfinite(qn), axis=1)
    qn = np.where(bad[:, None], np.array([1.0, 0, 0, 0]), qn)
    att = quat_to_rotvec(quat_multiply(qn, quat_conjugate(quat)))
    att[bad] = np.nan
    return NavErrors(t, ned, np.hypot(ned[:, 0], ned[:, 1]), np.linalg.norm(ned, axis=1), dv, att)


def error_state(nav, truth, gyro_bias_true=None, accel_bias_true=None, k=15):
    """Error state (n, k) in the filter's convention (see :mod:`imuflow.ins.error_model`).

    ``[dr (nav - truth, NED m), dv (nav - truth), psi, bg_true - bg_est, ba_true - ba_est]``
    with ``C_est = (I - [psi x]) C_true``, i.e. ``psi = -att`` of :func:`compare`.

    Parameters
    ----------
    nav : NavSolution
        With ``gyro_bias`` and ``accel_bias`` when k > 9.
    truth : Trajectory-like
    gyro_bias_true, accel_bias_true : array (3,) or (n, 3)
        True sensor biases, rad/s and m/s^2.
    k : {9, 15}
        Number of states.
    """
    if k not in (9, 15):
        raise ValueError("k must be 9 or 15")
    e = compare(nav, truth)
    parts = [e.ned, e.vel, -e.att]
    if k == 15:
        if gyro_bias_true is None or accel_bias_true is None or nav.gyro_bias is None:
            raise ValueError("k=15 needs gyro_bias_true, accel_bias_true and nav biases")
        n = len(e.t_ns)
        parts.append(np.broadcast_to(gyro_bias_true, (n, 3)) - nav.gyro_bias)
        parts.append(np.broadcast_to(accel_bias_true, (n, 3)) - nav.accel_bias)
    return np.concatenate(parts, axis=1)


def nees(err, cov):
    """Normalised estimation error squared ``e^T P^-1 e`` for each row.

    Parameters
    ----------
    err : array (n, k)
    cov : array (n, k, k) or (k, k)
    """
    err = np.asarray(err, dtype=float)
    cov = np.asarray(cov, dtype=float)
    if err.ndim == 1:
        err = err[None]
    cov = np.broadcast_to(cov, err.shape + (err.shape[1],))
    x = np.linalg.solve(cov, err[..., None])[..., 0]
    return np.sum(err * x, axis=-1)


def nees_bounds(dof, runs, probability=0.95):
    """Two-sided bounds of the average NEES over ``runs`` independent runs of ``dof`` states.

    ``runs * mean`` is chi-square with ``runs * dof`` degrees of freedom.
    """
    from scipy.stats import chi2

    a = (1.0 - probability) / 2.0
    n = runs * dof
    return chi2.ppf(a, n) / runs, chi2.ppf(1.0 - a, n) / runs


def outage_intervals(t_ns, in_outage):
    """``[(start_ns, end_ns)]`` of the runs of rows flagged ``in_outage`` that begin after
    the first row (a run at the very start is a filter waiting for its first fix, not an
    outage); each from the last unflagged row before it to its last flagged row."""
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(in_outage).astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        if a == 0:
            continue
        out.append((int(t_ns[a - 1]), int(t_ns[b - 1])))
    return out


def outages_from_fixes(fix_t_ns, nominal_interval_s=1.0, factor=1.5, t_end_ns=None):
    """GNSS outages as ``[(start_ns, end_ns), ...]``: intervals between used fixes longer
    than ``factor * nominal_interval_s``, and after the last fix up to ``t_end_ns``."""
    t = np.sort(np.asarray(fix_t_ns, dtype=np.int64))
    lim = int(factor * nominal_interval_s * 1e9)
    out = [(int(a), int(b)) for a, b in zip(t[:-1], t[1:]) if b - a > lim]
    if t_end_ns is not None and t.size and t_end_ns - t[-1] > lim:
        out.append((int(t[-1]), int(t_end_ns)))
    return out


def summarize(errors: NavErrors, outages=(), nees_values=None, settle_s=0.0):
    """Run summary.

    Parameters
    ----------
    errors : NavErrors
    outages : list of (start_ns, end_ns)
        GNSS outage intervals; the rest counts as "GNSS valid".
    nees_values : array (n,), optional
        Per-sample NEES, averaged in the summary.
    settle_s : float
        Seconds at the start left out of the GNSS-valid RMS (filter convergence).

    Returns
    -------
    dict
        ``rms_horizontal_gnss_m``, ``rms_3d_gnss_m``, ``rms_ned_gnss_m`` (3,),
        ``max_horizontal_m``, ``max_3d_m``, ``outages``: list of dicts with ``start_s``,
        ``end_s``, ``ned_m``, ``horizontal_m``, ``d3_m`` at the end of the outage, and
        ``mean_nees`` when given.
    """
    t = errors.t_ns
    ok = np.all(np.isfinite(errors.ned), axis=1)
    valid = ok & (t >= t[0] + int(settle_s * 1e9))
    for a, b in outages:
        valid &= ~((t > a) & (t <= b))
    rel = (t - t[0]) * 1e-9

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")

    res = {
        "rms_horizontal_gnss_m": rms(errors.horizontal[valid]),
        "rms_3d_gnss_m": rms(errors.d3[valid]),
        "rms_ned_gnss_m": [rms(errors.ned[valid, i]) for i in range(3)],
        "max_horizontal_m": float(np.nanmax(errors.horizontal)) if ok.any() else float("nan"),
        "max_3d_m": float(np.nanmax(errors.d3)) if ok.any() else float("nan"),
        "outages": [],
    }
    for a, b in outages:
        inside = np.flatnonzero(ok & (t <= b) & (t > a))
        if not inside.size:
            continue
        i = inside[-1]
        res["outages"].append({
            "start_s": float((a - t[0]) * 1e-9), "end_s": float(rel[i]),
            "ned_m": [float(v) for v in errors.ned[i]],
            "horizontal_m": float(errors.horizontal[i]), "d3_m": float(errors.d3[i]),
        })
    if nees_values is not None:
        res["mean_nees"] = float(np.nanmean(nees_values))
    return res


def format_summary(s) -> str:
    """Printable text of :func:`summarize`'s result."""
    lines = [
        f"RMS while GNSS valid: horizontal {s['rms_horizontal_gnss_m']:.2f} m, "
        f"3D {s['rms_3d_gnss_m']:.2f} m (N/E/D "
        + "/".join(f"{v:.2f}" for v in s["rms_ned_gnss_m"]) + " m)",
        f"maximum: horizontal {s['max_horizontal_m']:.2f} m, 3D {s['max_3d_m']:.2f} m",
    ]
    for o in s["outages"]:
        lines.append(
            f"outage {o['start_s']:.1f}-{o['end_s']:.1f} s, error at its end: N/E/D "
            + "/".join(f"{v:.2f}" for v in o["ned_m"])
            + f" m, horizontal {o['horizontal_m']:.2f} m, 3D {o['d3_m']:.2f} m")
    if "mean_nees" in s:
        lines.append(f"mean NEES {s['mean_nees']:.2f}")
    return "\n".join(lines)

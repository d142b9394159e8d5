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
  outage, maxima; :class:`RunningSummary` the same over rows that stream in, in bounded
  memory.

Units: m, m/s, rad; times int64 ns. Attitude error: the rotation vector (NED, rad) of
``C_nav C_truth^T``; position error: nav minus truth in local NED metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .attitude import quat_conjugate, quat_multiply, quat_normalize, quat_to_rotvec
from .earth import radii

__all__ = ["NavErrors", "compare", "error_state", "nees", "nees_bounds",
           "outage_intervals", "outages_from_fixes", "summarize", "format_summary",
           "RunningSummary"]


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


class RunningSummary:
    """:func:`summarize` of rows that arrive in time order, in memory bounded by the number of
    outages, not the number of rows: a flight of any length.

    :meth:`add` takes each block of compared rows (their errors, the filter's 1-sigma and
    whether each is flagged in a GNSS outage); :meth:`result` gives what :func:`summarize`
    gives on all of them at once, with the outages of :func:`outage_intervals` and the NEES of
    the states ``nees_cols`` (0-2 position N/E/D, 3-5 velocity N/E/D). ``horizontal_only``
    gives the summary of the errors with the down error set to 0 and the 3D error to the
    horizontal one (a basis without a usable height); both views are kept, as which one
    applies is known only at the end.
    """

    VIEWS = ("full", "horizontal")
    NEES_COLS = ((0, 1), (0, 1, 2), (0, 1, 3, 4, 5), (0, 1, 2, 3, 4, 5))

    def __init__(self, settle_s: float = 0.0):
        self.settle_ns = int(settle_s * 1e9)
        self.t0: int | None = None
        self._prev_t: int | None = None
        self._initial = True         # still in a run of flagged rows at the very start
        self._run: dict | None = None    # the outage being read (rows flagged, not initial)
        self._outages: list[dict] = []
        self._acc = {v: {"n": 0, "h2": 0.0, "d2": 0.0, "ned2": np.zeros(3), "max_h": -np.inf,
                         "max_d": -np.inf, "any_ok": False} for v in self.VIEWS}
        self._nees = {cols: [0.0, 0] for cols in self.NEES_COLS}

    @staticmethod
    def _view(errors: "NavErrors", view: str):
        if view == "full":
            return errors.ned, errors.d3
        ned = errors.ned.copy()
        ned[:, 2] = 0.0
        return ned, errors.horizontal

    def add(self, errors: "NavErrors", std, in_outage) -> None:
        t = np.asarray(errors.t_ns, dtype=np.int64)
        n = len(t)
        if not n:
            return
        if self.t0 is None:
            self.t0 = int(t[0])
        flagged = np.asarray(in_outage, dtype=bool)
        member = flagged.copy()
        if self._initial:
            k = int(np.argmin(flagged)) if not flagged.all() else n
            member[:k] = False
            self._initial = k == n
        after_settle = t >= self.t0 + self.settle_ns
        views = {v: self._view(errors, v) for v in self.VIEWS}
        for v, (ned, d3) in views.items():
            a = self._acc[v]
            ok = np.all(np.isfinite(ned), axis=1)
            valid = ok & after_settle & ~member
            a["n"] += int(valid.sum())
            a["h2"] += float(np.sum(np.square(errors.horizontal[valid])))
            a["d2"] += float(np.sum(np.square(d3[valid])))
            a["ned2"] += np.sum(np.square(ned[valid]), axis=0)
            a["any_ok"] |= bool(ok.any())
            with np.errstate(invalid="ignore"):
                if np.isfinite(errors.horizontal).any():
                    a["max_h"] = max(a["max_h"], float(np.nanmax(errors.horizontal)))
                if np.isfinite(d3).any():
                    a["max_d"] = max(a["max_d"], float(np.nanmax(d3)))
        # outages: runs of member rows, each from the row before it to its last row
        edges = np.flatnonzero(np.diff(np.concatenate([[0], member.astype(np.int8), [0]])))
        for i, j in zip(edges[::2], edges[1::2]):
            if not (i == 0 and self._run is not None):
                self._close_run()
                self._run = {"start_ns": int(t[i - 1]) if i else self._prev_t,
                             "last": {v: None for v in self.VIEWS}}
            for v, (ned, d3) in views.items():
                inside = np.flatnonzero(np.all(np.isfinite(ned[i:j]), axis=1))
                if inside.size:
                    r = i + int(inside[-1])
                    self._run["last"][v] = (int(t[r]), [float(x) for x in ned[r]],
                                            float(errors.horizontal[r]), float(d3[r]))
            if j < n:
                self._close_run()
        if not member[-1]:
            self._close_run()
        e6 = np.column_stack([errors.ned, errors.vel])
        sd = np.asarray(std)[:, :6]
        with np.errstate(invalid="ignore", divide="ignore"):
            z2 = (e6 / sd) ** 2
        for cols, acc in self._nees.items():
            nees = np.sum(z2[:, list(cols)], axis=1)
            keep = ~np.isnan(nees)
            acc[0] += float(np.sum(nees[keep]))
            acc[1] += int(keep.sum())
        self._prev_t = int(t[-1])

    def _close_run(self) -> None:
        if self._run is not None:
            self._outages.append(self._run)
            self._run = None

    def result(self, horizontal_only: bool = False, nees_cols=(0, 1, 2, 3, 4, 5)) -> dict | None:
        """The summary (keys of :func:`summarize`, ``mean_nees`` included); None before any row."""
        if self.t0 is None:
            return None
        v = "horizontal" if horizontal_only else "full"
        a = self._acc[v]

        def rms(total):
            return float(np.sqrt(total / a["n"])) if a["n"] else float("nan")

        res = {
            "rms_horizontal_gnss_m": rms(a["h2"]),
            "rms_3d_gnss_m": rms(a["d2"]),
            "rms_ned_gnss_m": [rms(x) for x in a["ned2"]],
            "max_horizontal_m": a["max_h"] if a["any_ok"] else float("nan"),
            "max_3d_m": a["max_d"] if a["any_ok"] else float("nan"),
            "outages": [],
        }
        runs = self._outages + ([self._run] if self._run is not None else [])
        for run in runs:
            last = run["last"][v]
            if last is None:
                continue
            t, ned, h, d3 = last
            res["outages"].append({"start_s": float((run["start_ns"] - self.t0) * 1e-9),
                                   "end_s": float((t - self.t0) * 1e-9), "ned_m": list(ned),
                                   "horizontal_m": h, "d3_m": d3})
        total, count = self._nees[tuple(nees_cols)]
        res["mean_nees"] = total / count if count else float("nan")
        return res


def format_summary(s) -> str:
    """Printable text of :func:`summarize`'s result; horizontal only, with the reason, where
    the vertical was not compared (``s["vertical"]``: a truth without heights, another datum)."""
    flat = "vertical" in s

    def ned(v):
        return ("N/E " + "/".join(f"{x:.2f}" for x in v[:2])) if flat else \
            ("N/E/D " + "/".join(f"{x:.2f}" for x in v))

    def d3(v):
        return "" if flat else f", 3D {v:.2f} m"

    lines = [f"RMS while GNSS valid: horizontal {s['rms_horizontal_gnss_m']:.2f} m"
             f"{d3(s['rms_3d_gnss_m'])} ({ned(s['rms_ned_gnss_m'])} m)",
             f"maximum: horizontal {s['max_horizontal_m']:.2f} m{d3(s['max_3d_m'])}"]
    if flat:
        lines.append(f"vertical {s['vertical']}")
    for o in s["outages"]:
        lines.append(f"outage {o['start_s']:.1f}-{o['end_s']:.1f} s, error at its end: "
                     f"{ned(o['ned_m'])} m, horizontal {o['horizontal_m']:.2f} m{d3(o['d3_m'])}")
    if "mean_nees" in s:
        lines.append(f"mean NEES {s['mean_nees']:.2f}")
    return "\n".join(lines)

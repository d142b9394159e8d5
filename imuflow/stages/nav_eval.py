"""The navigation evaluation stage: errors of estimated rows against a truth (the simulator)
or a reference (MAVLink SIMSTATE), streamed, with an end-of-run summary.

Errors are :func:`imuflow.ins.evaluate.compare` (position N/E/D, horizontal, 3D, velocity,
attitude; the truth interpolated to each row), NEES with the diagonal of the covariance (the
rows carry no cross terms) over the position and, where the truth has them, velocity states
(Bar-Shalom et al. 2001, 5.4.2). A row is compared once a truth sample at or after it has
arrived; rows farther than ``max_truth_gap_s`` from any truth sample, and rows before the
filter has aligned (NaN), are counted and left out. A truth without altitude (SIMSTATE) is
compared horizontally only, and so is an estimate whose heights are above another datum than
the truth's (MSL against the ellipsoid, :mod:`imuflow.ins.datum`; no geoid model is carried):
like is compared with like. The summary (:func:`imuflow.ins.evaluate.summarize`) gives the RMS
while GNSS is valid after ``settle_s``, and the error at the end of each outage (runs of rows
flagged ``GNSS_OUTAGE``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuflow.ins import evaluate
from imuflow.ins.rows import NavRows
from imuflow.ins.strapdown import NavSolution
from imuflow.msg.flags import NavFlag
from imuflow.stages.base import Report, stage_params

__all__ = ["NavEval", "NavEvalParams", "Evaluated"]


@dataclass(frozen=True)
class NavEvalParams:
    """The ``nav_eval`` service's params (services/nav_eval/service.yaml)."""

    settle_s: float
    max_truth_gap_s: float


@dataclass
class Evaluated:
    """Rows compared in one call: their errors and the filter's 1-sigma (n, 15)."""

    errors: evaluate.NavErrors
    std: np.ndarray
    flags: np.ndarray

    def __len__(self) -> int:
        return len(self.errors.t_ns)


class NavEval:
    """Errors of navigation rows against a truth (see the module docstring).

    ``process(rows, "nav")`` takes :class:`~imuflow.ins.rows.NavRows`,
    ``process(solution, "truth")`` a :class:`~imuflow.ins.strapdown.NavSolution`; both return
    the rows compared in that call (:class:`Evaluated`) or None; :meth:`finish` returns the
    summary dict (None when nothing could be compared).
    """

    INPUTS = ("nav", "truth")
    OUTPUTS = ()

    def __init__(self, params: NavEvalParams, report=None):
        self.params = params
        self.report = report if report is not None else Report()
        self.truth_has_alt = False
        self.truth_has_vel = False
        self.datum_mismatch: str | None = None   # why heights are not compared
        self.evaluated: list[Evaluated] = []
        self._truth: list[NavSolution] = []
        self._nav: list[NavRows] = []         # rows not compared yet
        self._last_nav_ns = -(1 << 62)

    @classmethod
    def from_params(cls, params=None, report=None) -> "NavEval":
        return cls(stage_params(NavEvalParams, "nav_eval", params), report)

    def process(self, batch, input: str = "nav") -> Evaluated | None:
        if not len(batch):
            return None
        if input == "truth":
            if not self._take_truth(batch):
                return None
        elif input == "nav":
            self._nav.append(batch)
        else:
            raise ValueError(f"unknown input {input!r}; inputs: {', '.join(self.INPUTS)}")
        return self._compare()

    def _take_truth(self, sol: NavSolution) -> bool:
        if not np.isfinite(sol.lat_rad).any():
            self.report.count("truth_without_position", len(sol))
            return False
        self.truth_has_alt |= bool(np.isfinite(sol.alt_m).any())
        self.truth_has_vel |= bool(np.isfinite(sol.vel_ned).any())
        if not np.isfinite(sol.alt_m).any():
            # no altitude (SIMSTATE): height 0 in the radii of curvature only, a relative
            # error of h / 6.4e6 in the horizontal error; the vertical is not compared
            sol.alt_m = np.zeros(len(sol))
        self._truth.append(sol)
        return True

    def _compare(self, final: bool = False) -> Evaluated | None:
        if not self._truth or not self._nav:
            return None
        truth = NavSolution.concatenate(self._truth)
        self._truth = [truth]
        t_end = truth.t_ns[-1]
        keep, done = [], []
        for rows in self._nav:
            t = rows.solution.t_ns
            ready = t <= t_end
            if not ready.all() and not final:
                keep.append(rows.take(~ready))
            idx = np.flatnonzero(ready & (t >= truth.t_ns[0]))
            skipped = int(ready.sum()) - idx.size
            if skipped:
                self.report.count("nav_before_truth", skipped)
            if idx.size:
                self._last_nav_ns = int(t[idx[-1]])
                e = self._one(rows.take(idx), truth)
                if e is not None:
                    done.append(e)
        self._nav = keep
        # truth older than the rows still to come is no longer needed (rows come in order)
        t_min = min((r.solution.t_ns[0] for r in keep), default=self._last_nav_ns)
        k = int(np.searchsorted(truth.t_ns, t_min)) - 1
        if k > 0:
            self._truth = [truth.take(slice(k, None))]
        if not done:
            return None
        return Evaluated(evaluate.NavErrors.concatenate([d.errors for d in done]),
                         np.concatenate([d.std for d in done]), np.concatenate([d.flags for d in done]))

    def _one(self, rows: NavRows, truth: NavSolution) -> Evaluated | None:
        t = rows.solution.t_ns
        j = np.clip(np.searchsorted(truth.t_ns, t), 1, len(truth.t_ns) - 1)
        gap = np.minimum(np.abs(truth.t_ns[j] - t), np.abs(truth.t_ns[j - 1] - t))
        near = gap <= self.params.max_truth_gap_s * 1e9
        if not near.all():
            self.report.count("nav_without_truth", int((~near).sum()))
            rows = rows.take(near)
        sol = rows.solution
        aligned = np.isfinite(sol.lat_rad) & np.isfinite(sol.lon_rad)
        if not aligned.all():       # the filter publishes NaN until it has aligned
            self.report.count("nav_not_aligned", int((~aligned).sum()))
            rows = rows.take(aligned)
        if not len(rows):
            return None
        err = evaluate.compare(rows.solution, truth)
        if self.truth_has_alt and rows.solution.alt_datum != truth.alt_datum:
            self.datum_mismatch = (f"not compared: the estimate's heights are above "
                                   f"{rows.solution.alt_datum}, the truth's above "
                                   f"{truth.alt_datum}")
        if not self.truth_has_alt or self.datum_mismatch:
            err.ned[:, 2] = np.nan
            err.d3[:] = np.nan
        e = Evaluated(err, rows.std, rows.flags)
        self.evaluated.append(e)
        return e

    def finish(self) -> dict | None:
        """Compare what is left; the summary (see :func:`imuflow.ins.evaluate.summarize`),
        with outage times in absolute sensor time as the user knows the scenario."""
        self._compare(final=True)
        if not self.evaluated:
            self.report.warn("nothing to evaluate: no estimate overlapped the truth")
            return None
        err = evaluate.NavErrors.concatenate([e.errors for e in self.evaluated])
        std = np.concatenate([e.std for e in self.evaluated])
        flags = np.concatenate([e.flags for e in self.evaluated])
        outages = evaluate.outage_intervals(err.t_ns, (flags & NavFlag.GNSS_OUTAGE) != 0)
        horizontal_only = not self.truth_has_alt or self.datum_mismatch is not None
        if horizontal_only:
            # a reference without altitude (MAVLink SIMSTATE): compare horizontally only
            ned = err.ned.copy()
            ned[:, 2] = 0.0
            err = evaluate.NavErrors(err.t_ns, ned, err.horizontal, err.horizontal, err.vel, err.att)
        cols = [0, 1] + ([2] if not horizontal_only else []) + ([3, 4, 5] if self.truth_has_vel else [])
        e6 = np.column_stack([err.ned, err.vel])
        with np.errstate(invalid="ignore", divide="ignore"):
            nees = np.sum((e6[:, cols] / std[:, cols]) ** 2, axis=1)
        s = evaluate.summarize(err, outages, nees, self.params.settle_s)
        if horizontal_only:
            s["rms_3d_gnss_m"] = s["max_3d_m"] = float("nan")
            s["rms_ned_gnss_m"][2] = float("nan")
            for o in s["outages"]:
                o["ned_m"][2] = o["d3_m"] = float("nan")
            s["vertical"] = self.datum_mismatch or "not compared: the reference has no altitude"
        t0 = err.t_ns[0] / 1e9
        for o in s["outages"]:
            o["start_s"] += t0
            o["end_s"] += t0
        s["first_estimate_s"] = t0
        s["nees_states"] = (" ".join(["pN", "pE", "pD", "vN", "vE", "vD"][c] for c in cols)
                            + f" ({len(cols)}), diagonal covariance")
        info = self.report.info
        info["summary"] = evaluate.format_summary(s).replace("\n", "; ")
        for i, o in enumerate(s["outages"]):
            info[f"outage_{i}_ned_m"] = ",".join(f"{v:.3f}" for v in o["ned_m"])
        info["rms_horizontal_gnss_m"] = f"{s['rms_horizontal_gnss_m']:.3f}"
        return s

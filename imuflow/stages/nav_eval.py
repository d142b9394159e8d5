"""The navigation evaluation stage: estimated rows compared with a *truth* (a simulator's,
MAVLink SIMSTATE, a ULog's ground-truth topics) and with a *reference* (another estimator's
solution: the autopilot's own, MAVLink GLOBAL_POSITION_INT, PX4 EKF2's outputs), streamed,
with an end-of-run summary.

Against a truth the comparison gives the estimate's errors. A reference is itself an estimate
with errors of its own, so against it the comparison gives *differences*, and the stage says
so in its summary (``compared_with``, ``label``), its status and its views, never "error".
Which one a batch is comes from the ``NavState`` ``kind`` the sender stated (``truth`` or
``reference``), whatever input it arrived on. The summary is the truth's where one was
compared, otherwise the reference's; with both, the reference's difference is added under
``reference``.

Each comparison is :func:`imuflow.ins.evaluate.compare` (position N/E/D, horizontal, 3D,
velocity, attitude; the truth or reference interpolated to each row), with NEES from the
diagonal of the covariance (the rows carry no cross terms) over the position and, where the
truth has them, velocity states (Bar-Shalom et al. 2001, 5.4.2). A row is compared once a
sample at or after it has arrived; rows farther than ``max_truth_gap_s`` from any sample, and
rows before the filter has aligned (NaN), are counted and left out. What the truth or reference
does not carry is not compared: a height (SIMSTATE has none) leaves the vertical out, an
attitude (GLOBAL_POSITION_INT) the attitude, a velocity (SIMSTATE) the velocity. Heights are
compared only in the same datum (each NavState states its own, :mod:`imuflow.ins.datum`; no
geoid model is carried): an estimate above the ellipsoid against GLOBAL_POSITION_INT's MSL
altitude, or the other way round, is compared horizontally only, like with like. The summary
(:func:`imuflow.ins.evaluate.summarize`) gives the RMS while GNSS is valid after ``settle_s``,
and the value at the end of each outage (runs of rows flagged ``GNSS_OUTAGE``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuflow.ins import evaluate
from imuflow.ins.rows import NavRows
from imuflow.ins.strapdown import NavSolution
from imuflow.msg.flags import NavFlag
from imuflow.stages.base import Report, stage_params

__all__ = ["NavEval", "NavEvalParams", "Evaluated", "LABELS"]

LABELS = {"truth": "error against the truth",
          "reference": "difference from the autopilot's estimate"}
"""What a comparison with each kind of basis is called."""

RECENT_NS = 30_000_000_000
"""Rows kept for a truth or reference that has not started yet (its first samples may arrive
after rows they cover), ns of sensor time."""


@dataclass(frozen=True)
class NavEvalParams:
    """The ``nav_eval`` service's params (services/nav_eval/service.yaml)."""

    settle_s: float
    max_truth_gap_s: float


@dataclass
class Evaluated:
    """Rows compared in one call against one basis (``kind`` ``"truth"``: errors;
    ``"reference"``: differences) and the filter's 1-sigma (n, 15)."""

    errors: evaluate.NavErrors
    std: np.ndarray
    flags: np.ndarray
    kind: str = "truth"

    def __len__(self) -> int:
        return len(self.errors.t_ns)


class _Basis:
    """One thing the rows are compared with: its samples, the rows waiting for it, the rows
    compared, and its counters (``nav_before_<kind>``, ``nav_without_<kind>``,
    ``<kind>_without_position``)."""

    def __init__(self, kind: str, params: NavEvalParams, report, keep_rows: bool = False):
        self.kind, self.params, self.report = kind, params, report
        self.keep_rows = keep_rows
        self.running = evaluate.RunningSummary(params.settle_s)   # the summary, streamed
        self.has_alt = False
        self.has_vel = False
        self.datum_mismatch: str | None = None   # why heights are not compared
        self.samples: list[NavSolution] = []
        self.pending: list[NavRows] = []        # rows not compared yet
        self.evaluated: list[Evaluated] = []    # only with keep_rows (memory grows with the run)
        self._last_nav_ns = -(1 << 62)
        self._not_aligned = "nav_not_aligned" if kind == "truth" else f"nav_not_aligned_{kind}"

    def take(self, sol: NavSolution) -> bool:
        if not np.isfinite(sol.lat_rad).any():
            self.report.count(f"{self.kind}_without_position", len(sol))
            return False
        self.has_alt |= bool(np.isfinite(sol.alt_m).any())
        self.has_vel |= bool(np.isfinite(sol.vel_ned).any())
        if not np.isfinite(sol.alt_m).any():
            # no height: height 0 in the radii of curvature only, a
            # relative error of h / 6.4e6 in the horizontal; the vertical is not compared
            sol.alt_m = np.zeros(len(sol))
        self.samples.append(sol)
        return True

    def compare(self, final: bool = False) -> Evaluated | None:
        if not self.samples or not self.pending:
            return None
        truth = NavSolution.concatenate(self.samples)
        self.samples = [truth]
        t_end = truth.t_ns[-1]
        keep, done = [], []
        for rows in self.pending:
            t = rows.solution.t_ns
            ready = t <= t_end
            if not ready.all() and not final:
                keep.append(rows.take(~ready))
            idx = np.flatnonzero(ready & (t >= truth.t_ns[0]))
            skipped = int(ready.sum()) - idx.size
            if skipped:
                self.report.count(f"nav_before_{self.kind}", skipped)
            if idx.size:
                self._last_nav_ns = int(t[idx[-1]])
                e = self._one(rows.take(idx), truth)
                if e is not None:
                    done.append(e)
        self.pending = keep
        # samples older than the rows still to come are no longer needed (rows come in order)
        t_min = min((r.solution.t_ns[0] for r in keep), default=self._last_nav_ns)
        k = int(np.searchsorted(truth.t_ns, t_min)) - 1
        if k > 0:
            self.samples = [truth.take(slice(k, None))]
        if not done:
            return None
        return Evaluated(evaluate.NavErrors.concatenate([d.errors for d in done]),
                         np.concatenate([d.std for d in done]),
                         np.concatenate([d.flags for d in done]), self.kind)

    def _one(self, rows: NavRows, truth: NavSolution) -> Evaluated | None:
        t = rows.solution.t_ns
        j = np.clip(np.searchsorted(truth.t_ns, t), 1, len(truth.t_ns) - 1)
        gap = np.minimum(np.abs(truth.t_ns[j] - t), np.abs(truth.t_ns[j - 1] - t))
        near = gap <= self.params.max_truth_gap_s * 1e9
        if not near.all():
            self.report.count(f"nav_without_{self.kind}", int((~near).sum()))
            rows = rows.take(near)
        sol = rows.solution
        aligned = np.isfinite(sol.lat_rad) & np.isfinite(sol.lon_rad)
        if not aligned.all():       # the filter publishes NaN until it has aligned
            self.report.count(self._not_aligned, int((~aligned).sum()))
            rows = rows.take(aligned)
        if not len(rows):
            return None
        err = evaluate.compare(rows.solution, truth)
        if self.has_alt and rows.solution.alt_datum != truth.alt_datum:
            self.datum_mismatch = (f"not compared: the estimate's heights are above "
                                   f"{rows.solution.alt_datum}, the {self.kind}'s above "
                                   f"{truth.alt_datum}")
        if not self.has_alt or self.datum_mismatch:
            err.ned[:, 2] = np.nan
            err.d3[:] = np.nan
        e = Evaluated(err, rows.std, rows.flags, self.kind)
        self.running.add(err, rows.std, (rows.flags & NavFlag.GNSS_OUTAGE) != 0)
        if self.keep_rows:
            self.evaluated.append(e)
        return e

    @property
    def compared(self) -> bool:
        return self.running.t0 is not None

    def summary(self) -> dict | None:
        """The summary of what was compared (None if nothing), outage times in absolute
        sensor time as the user knows the scenario."""
        if not self.compared:
            return None
        # no height (SIMSTATE), or heights above another datum: horizontal only
        horizontal_only = not self.has_alt or self.datum_mismatch is not None
        cols = [0, 1] + ([2] if not horizontal_only else []) + ([3, 4, 5] if self.has_vel else [])
        s = self.running.result(horizontal_only, cols)
        if horizontal_only:
            s["rms_3d_gnss_m"] = s["max_3d_m"] = float("nan")
            s["rms_ned_gnss_m"][2] = float("nan")
            for o in s["outages"]:
                o["ned_m"][2] = o["d3_m"] = float("nan")
            s["vertical"] = self.datum_mismatch or f"not compared: the {self.kind} has no height"
        t0 = self.running.t0 / 1e9
        for o in s["outages"]:
            o["start_s"] += t0
            o["end_s"] += t0
        s["first_estimate_s"] = t0
        s["nees_states"] = (" ".join(["pN", "pE", "pD", "vN", "vE", "vD"][c] for c in cols)
                            + f" ({len(cols)}), diagonal covariance")
        s["compared_with"] = self.kind
        s["label"] = LABELS[self.kind]
        return s


class NavEval:
    """Navigation rows compared with a truth and/or a reference (see the module docstring).

    ``process(rows, "nav")`` takes :class:`~imuflow.ins.rows.NavRows`, ``process(solution,
    "truth")`` and ``process(solution, "reference")`` a
    :class:`~imuflow.ins.strapdown.NavSolution` (``kind``, the sender's NavState kind, wins
    over the input's name); each returns the rows compared in that call, a tuple of
    :class:`Evaluated` (one per basis), or None; :meth:`finish` returns the summary dict
    (None when nothing could be compared).

    ``keep_rows`` keeps every compared row in :attr:`evaluated` (offline analysis); without
    it the stage's memory does not grow with the run (the summary is a
    :class:`~imuflow.ins.evaluate.RunningSummary`).

    Attributes
    ----------
    bases : dict
        ``"truth"`` and/or ``"reference"``: what has been received to compare with.
    """

    INPUTS = ("nav", "truth", "reference")
    OUTPUTS = ()

    def __init__(self, params: NavEvalParams, report=None, keep_rows: bool = False):
        self.params = params
        self.keep_rows = keep_rows
        self.report = report if report is not None else Report()
        self.bases: dict[str, _Basis] = {}
        self._recent: list[NavRows] = []
        self._renamed: set = set()

    @classmethod
    def from_params(cls, params=None, report=None, keep_rows: bool = False) -> "NavEval":
        return cls(stage_params(NavEvalParams, "nav_eval", params), report, keep_rows)

    @property
    def evaluated(self) -> list[Evaluated]:
        """The rows compared with the summary's basis (the truth if any was compared); kept
        only with ``keep_rows`` (the summary itself is streamed, in bounded memory)."""
        b = self._primary()
        return b.evaluated if b is not None else []

    def process(self, batch, input: str = "nav", kind: str | None = None):
        if input not in self.INPUTS:
            raise ValueError(f"unknown input {input!r}; inputs: {', '.join(self.INPUTS)}")
        if not len(batch):
            return None
        if input == "nav":
            self._take_rows(batch)
        elif not self._take_basis(batch, input, kind):
            return None
        done = tuple(e for e in (b.compare() for b in self.bases.values()) if e is not None)
        return done or None

    def _take_rows(self, rows: NavRows) -> None:
        for b in self.bases.values():
            b.pending.append(rows)
        self._recent.append(rows)
        newest = int(rows.solution.t_ns[-1])
        while self._recent and self._recent[0].solution.t_ns[-1] < newest - RECENT_NS:
            old = self._recent.pop(0)
            if not self.bases:
                self.report.count("nav_before_truth_or_reference", len(old))

    def _take_basis(self, sol: NavSolution, input: str, kind: str | None) -> bool:
        what = kind if kind in LABELS else input
        if what != input and input not in self._renamed:
            self._renamed.add(input)
            self.report.note(f"input {input} carries NavState kind {kind!r}: compared as the "
                             f"{LABELS[what]}")
        b = self.bases.get(what)
        if b is None:
            b = _Basis(what, self.params, self.report, self.keep_rows)
            if not b.take(sol):
                return False
            b.pending = list(self._recent)
            self.bases[what] = b
            return True
        return b.take(sol)

    def _primary(self) -> _Basis | None:
        for kind in LABELS:
            b = self.bases.get(kind)
            if b is not None and b.compared:
                return b
        return None

    def finish(self) -> dict | None:
        """Compare what is left; the summary (module docstring; see
        :func:`imuflow.ins.evaluate.summarize` for its keys)."""
        for b in self.bases.values():
            b.compare(final=True)
        primary = self._primary()
        if primary is None:
            self.report.warn("nothing to evaluate: " + self._why_nothing())
            return None
        s = primary.summary()
        self._describe(s, "")
        other = self.bases.get("reference")
        if primary.kind == "truth" and other is not None and other.compared:
            s["reference"] = other.summary()
            self._describe(s["reference"], "reference_")
        return s

    def _why_nothing(self) -> str:
        """Why no row was compared, in the user's words."""
        c = self.report.counters
        blind = [f"the {k} carried no position ({c[f'{k}_without_position']} samples: an "
                 f"autopilot estimate before it had one, or attitude only)"
                 for k in LABELS if c.get(f"{k}_without_position") and k not in self.bases]
        if blind:
            return "; ".join(blind)
        if not self.bases:
            return "no truth or reference received"
        return "no estimate overlapped a truth or a reference"

    def _describe(self, s: dict, prefix: str) -> None:
        """The status lines of a summary; a reference's in words of differences."""
        info = self.report.info
        text = evaluate.format_summary(s).replace("\n", "; ")
        if s["compared_with"] == "truth":
            info["summary"] = text
            info["rms_horizontal_gnss_m"] = f"{s['rms_horizontal_gnss_m']:.3f}"
            for i, o in enumerate(s["outages"]):
                info[f"outage_{i}_ned_m"] = ",".join(f"{v:.3f}" for v in o["ned_m"])
            return
        info[f"{prefix}summary"] = (f"{LABELS['reference']} (itself an estimate, not the "
                                    f"truth): "
                                    + text.replace("error at its end", "difference at its end"))
        info["difference_rms_horizontal_gnss_m"] = f"{s['rms_horizontal_gnss_m']:.3f}"
        for i, o in enumerate(s["outages"]):
            info[f"difference_outage_{i}_ned_m"] = ",".join(f"{v:.3f}" for v in o["ned_m"])

"""In-flight alignment with an unknown heading: a bank of filters that differ only in their
initial heading, weighed by how well each predicts the GNSS fixes.

The idea of PX4's EKF-GSF yaw estimator (Riseborough, "EKF-GSF yaw estimator", PX4
ecl/EKF2, 2020): a Gaussian sum of ``K`` filters whose initial headings are spread over the
circle, each with a 1-sigma of half their spacing so that one of them starts within its
linear range. Each member is the full error-state filter (:class:`imuflow.ins.ekf.Ekf`,
made by the caller, gate off); after every fix its weight is multiplied by the likelihood
of its innovation, ``N(y; 0, S)`` (Bar-Shalom, Li and Kirubarajan 2001, section 11.6.2,
the static multiple-model estimator; ``S`` taken diagonal, as the records hold it). Once
the heading is observable (horizontal accelerations: a turn, a speed change) one member
predicts better and the weight gathers on the members near the true heading; the bank has
converged when, after ``min_fixes``, the 1-sigma of the Gaussian sum's heading (the spread of
the members' headings about their weighted circular mean, and their own 1-sigma) is below
``max_heading_std_rad`` (PX4's test on the yaw variance of the sum). The filter then takes
the member of highest weight. Until then the vehicle is not aligned.

Provides :class:`HeadingBank`.
"""

from __future__ import annotations

import math

import numpy as np

from .error_model import ATT

__all__ = ["HeadingBank"]


class HeadingBank:
    """The bank (module docstring).

    Parameters
    ----------
    make : callable ``make(yaw_rad, yaw_std_rad) -> Ekf``
        A member started at the alignment fix with that heading (the caller's roll, pitch,
        position and velocity; the gate off).
    n : number of members (headings ``-pi + 2 pi k / n``)
    min_fixes : fixes each member must have taken before the bank may converge
    max_heading_std_rad : the Gaussian sum's heading 1-sigma at convergence, rad
    """

    def __init__(self, make, n=12, min_fixes=5, max_heading_std_rad=math.radians(10.0)):
        self.yaws = -math.pi + 2 * math.pi * np.arange(n) / n
        self.filters = [make(float(y), math.pi / n) for y in self.yaws]
        self.log_w = np.zeros(n)
        self.fixes = 0
        self.min_fixes = int(min_fixes)
        self.max_std = float(max_heading_std_rad)
        self._seen = [0] * n        # innovation records already weighed, per member

    def process(self, t, g, a) -> None:
        """IMU samples into every member."""
        for f in self.filters:
            f.process(t, g, a)
        self._weigh()

    def add_gnss(self, fix) -> None:
        """A fix into every member."""
        for f in self.filters:
            f.add_gnss(fix)
        self.fixes += 1
        self._weigh()

    def _weigh(self) -> None:
        for k, f in enumerate(self.filters):
            recs = [r for r in f.innovations if r["index"] >= self._seen[k]]
            for r in recs:
                std = np.asarray(r["std"], float)
                self.log_w[k] += -0.5 * float(r["nis"]) - float(np.sum(np.log(std)))
            if recs:
                self._seen[k] = max(r["index"] for r in recs) + 1
        self.log_w -= self.log_w.max()

    @property
    def weights(self) -> np.ndarray:
        w = np.exp(self.log_w)
        return w / w.sum()

    @property
    def best(self) -> int:
        return int(np.argmax(self.log_w))

    def heading_of(self, k: int) -> tuple[float, float]:
        """(heading, its 1-sigma) of member ``k`` now, rad."""
        f = self.filters[k]
        yaw = float(f.state.euler[2])
        return yaw, math.sqrt(max(float(f.covariance[ATT + 2, ATT + 2]), 0.0))

    def mixture(self) -> tuple[float, float]:
        """(heading, 1-sigma) of the Gaussian sum, rad: the weighted circular mean, and the
        root of the weighted mean of each member's squared offset from it plus its own
        variance."""
        w = self.weights
        h = np.array([self.heading_of(k) for k in range(len(self.filters))])
        mean = math.atan2(float(w @ np.sin(h[:, 0])), float(w @ np.cos(h[:, 0])))
        off = np.angle(np.exp(1j * (h[:, 0] - mean)))
        return mean, math.sqrt(float(w @ (off ** 2 + h[:, 1] ** 2)))

    @property
    def converged(self) -> bool:
        return self.fixes >= self.min_fixes and self.mixture()[1] <= self.max_std

    def describe(self) -> str:
        mean, std = self.mixture()
        return (f"{len(self.filters)} heading hypotheses after {self.fixes} fixes: "
                f"{math.degrees(mean):.0f} deg, 1-sigma {math.degrees(std):.1f} deg (best weight "
                f"{self.weights[self.best]:.2f})")

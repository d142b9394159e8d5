"""Navigation rows as a filter publishes them: states, their 1-sigma, and flags.

The library's side of the ``NavState`` message (``schemas/imuflow/v1/nav.proto``; adapters in
:mod:`imuflow.msg.nav`): what the fusion outputs and the evaluation takes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuflow.ins.error_model import N_STATES_BIAS
from imuflow.ins.strapdown import NavSolution

__all__ = ["NavRows", "N_ERROR_STATES"]

N_ERROR_STATES = N_STATES_BIAS
"""Error states whose 1-sigma a row carries (the filter's 15 without scale factors): position
N/E/D (m), velocity N/E/D (m/s), attitude (rad), gyro bias (rad/s), accelerometer bias
(m/s^2), in the order of :data:`imuflow.ins.error_model.STATE_NAMES`."""


@dataclass
class NavRows:
    """A batch of navigation rows.

    Attributes
    ----------
    solution : NavSolution
        Position, velocity, attitude, estimated biases at each row.
    std : ndarray (n, 15)
        1-sigma of the error states (NaN when unknown), see :data:`N_ERROR_STATES`.
    flags : ndarray (n,) uint32
        :class:`imuflow.msg.flags.NavFlag` bits.
    """

    solution: NavSolution
    std: np.ndarray
    flags: np.ndarray

    def __len__(self) -> int:
        return len(self.solution)

    def take(self, idx) -> "NavRows":
        """The rows ``idx`` (indices, a boolean mask or a slice)."""
        return NavRows(self.solution.take(idx), self.std[idx], self.flags[idx])

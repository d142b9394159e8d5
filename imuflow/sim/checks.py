"""Checks at the door for the simulator's parameters: per-axis triples and YAML key sets.

Shared by the IMU error parameters (:mod:`imuflow.sim.imu_params`, :mod:`imuflow.sim.vibration`),
the GNSS parameters (:mod:`imuflow.sim.gnss`) and the scenario configuration
(:mod:`imuflow.sim.scenario`), so that a mistake in any section is reported the same way: what
was given, where, and what is accepted.
"""

from __future__ import annotations

import numpy as np

__all__ = ["axis3", "check_keys"]


def axis3(value, name, *, nonneg=True, allow_inf=False):
    """Return ``value`` (a number or 3 numbers) as a float array of shape (3,).

    Parameters
    ----------
    value : float or array_like (3,)
        One number for all three axes, or one per axis (x, y, z), in the unit of the field.
    name : str
        The field, for the error message.
    nonneg : bool
        Refuse negative values (sigmas, densities).
    allow_inf : bool
        Accept +-inf (a range with no clipping); NaN is always refused.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a number or a list of 3 numbers (x, y, z), got {value!r}")
    bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
    if np.any(bad) or (nonneg and np.any(arr < 0)):
        raise ValueError(f"{name} must be {'>= 0' if nonneg else 'a number'} on every axis, got {value!r}")
    return arr


def check_keys(d, accepted, where):
    """Refuse a ``d`` that is not a mapping or has keys outside ``accepted``, naming the
    section ``where`` and listing the accepted keys."""
    if not isinstance(d, dict):
        raise ValueError(f"{where} must be a mapping with keys {', '.join(accepted)}; got {d!r}")
    unknown = [k for k in d if k not in accepted]
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(map(repr, unknown))} in {where}; accepted keys: "
                         f"{', '.join(accepted)}")

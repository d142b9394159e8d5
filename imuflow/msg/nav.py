"""``NavState`` messages <-> the INS library's :class:`~imuflow.ins.strapdown.NavSolution`.

The message is a batch of navigation rows (``kind`` says whose: ``estimate`` a filter's,
``truth`` a simulator's, ``reference`` another estimator's, e.g. the autopilot's); latitude
and longitude travel in degrees, so radians become degrees here and nowhere else. ``std`` holds the 1-sigma of the filter's 15 error states per row, ``flags``
:class:`imuflow.msg.flags.NavFlag` bits.
"""

from __future__ import annotations

import numpy as np

from imuflow.ins.datum import fix_table_altitude
from imuflow.ins.rows import N_ERROR_STATES
from imuflow.ins.strapdown import NavSolution
from imuflow.msg.gnss import DATUMS

_DATUM_NAMES = {v: k for k, v in DATUMS.items()}



def _triple(a: dict, prefix: str, n: int, names: str = "xyz"):
    cols = [a.get(f"{prefix}{k}") for k in names]
    if any(c is None or c.size != n for c in cols):
        return None
    return np.column_stack(cols)


def _column(a: dict, name: str, n: int) -> np.ndarray:
    c = a.get(name)
    return np.asarray(c, dtype=float) if c is not None and c.size == n else np.full(n, np.nan)


def nav_fields(sol: NavSolution, kind: str) -> dict:
    """The NavState fields of ``sol``: its ``kind`` and height datum."""
    fields = {"kind": kind}
    if sol.alt_datum != "ellipsoid":
        fields["alt_datum"] = DATUMS[sol.alt_datum]
    return fields


def datum_of(msg) -> str:
    """The height datum (:data:`imuflow.ins.datum.DATUMS`) of a decoded NavState."""
    return _DATUM_NAMES.get(msg.fields.alt_datum, "ellipsoid")


def solution_from_arrays(a: dict, alt_datum: str = "ellipsoid") -> NavSolution:
    """A NavSolution from NavState arrays (``lat_deg``..., ``quat_w``..., optional biases)
    and the message's height datum; what the message does not carry (a reference's attitude,
    velocity or height) is NaN."""
    n = len(a["sensor_time_ns"])
    quat = _triple(a, "quat_", n, "wxyz")
    vel = _triple(a, "vel_", n, "ned")
    return NavSolution(t_ns=np.asarray(a["sensor_time_ns"], dtype=np.int64),
                       lat_rad=np.radians(_column(a, "lat_deg", n)),
                       lon_rad=np.radians(_column(a, "lon_deg", n)), alt_m=_column(a, "alt_m", n),
                       vel_ned=vel if vel is not None else np.full((n, 3), np.nan),
                       quat=quat if quat is not None else np.full((n, 4), np.nan),
                       gyro_bias=_triple(a, "gyro_bias_", n), accel_bias=_triple(a, "accel_bias_", n),
                       alt_datum=alt_datum)


def std_from_arrays(a: dict, n: int) -> np.ndarray:
    """The (n, 15) 1-sigma of a NavState's arrays (NaN when it carries none)."""
    return a["std"].reshape(-1, N_ERROR_STATES) if a["std"].size else np.full((n, N_ERROR_STATES), np.nan)


def flags_from_arrays(a: dict, n: int) -> np.ndarray:
    """The (n,) NavFlag bits of a NavState's arrays (0 when it carries none)."""
    return a["flags"] if a["flags"].size else np.zeros(n, np.uint32)


def nav_arrays(sol: NavSolution, std: np.ndarray | None = None, flags=None) -> dict:
    """NavState arrays of every row of ``sol``, with (n, 15) ``std`` and (n,) ``flags``."""
    v, q = sol.vel_ned, sol.quat
    out = {"sensor_time_ns": sol.t_ns, "lat_deg": np.degrees(sol.lat_rad),
           "lon_deg": np.degrees(sol.lon_rad), "alt_m": sol.alt_m,
           "vel_n": v[:, 0], "vel_e": v[:, 1], "vel_d": v[:, 2],
           "quat_w": q[:, 0], "quat_x": q[:, 1], "quat_y": q[:, 2], "quat_z": q[:, 3]}
    for name in ("gyro_bias", "accel_bias"):
        b = getattr(sol, name)
        if b is not None:
            b = np.broadcast_to(b, (len(sol), 3))
            for i, ax in enumerate("xyz"):
                out[f"{name}_{ax}"] = b[:, i]
    if std is not None:
        out["std"] = np.asarray(std).reshape(-1)
    if flags is not None:
        out["flags"] = flags
    return out


def truth_arrays(truth: dict) -> dict:
    """NavState arrays of the simulator's truth dict (``t_ns``, ``lat_rad``, ``lon_rad``,
    ``alt_m``, ``vel_ned``, ``quat``, optional ``gyro_bias`` / ``accel_bias``)."""
    sol = NavSolution(truth["t_ns"], truth["lat_rad"], truth["lon_rad"], truth["alt_m"],
                      truth["vel_ned"], truth["quat"], truth.get("gyro_bias"), truth.get("accel_bias"))
    return nav_arrays(sol)


def reference_parts(b: dict, kind: str) -> tuple[dict, dict]:
    """``(fields, arrays)`` of the NavState of a MAVLink reference batch
    (:mod:`imuflow.io.mavlink`) of the given ``kind``: the attitude ``quat``, the position and
    the NED velocity, each where the message carried it (SIMSTATE: attitude and position, no
    height; GLOBAL_POSITION_INT: position with its MSL altitude, and velocity). The height is
    above the ellipsoid where the batch gives one, else above mean sea level, and the fields
    state which (the rules of :func:`imuflow.ins.datum.fix_table_altitude`)."""
    out = {"sensor_time_ns": b["t_ns"]}
    fields = {"kind": kind}
    q = b["quat"]
    if np.isfinite(q).any():
        out.update(quat_w=q[:, 0], quat_x=q[:, 1], quat_y=q[:, 2], quat_z=q[:, 3])
    if "lat_deg" in b and np.isfinite(b["lat_deg"]).any():
        alt, datum, _ = fix_table_altitude({"alt_ellipsoid_m": b["alt_m"],
                                            "alt_msl_m": b.get("alt_msl_m", np.full(len(b["alt_m"]), np.nan))})
        out.update(lat_deg=b["lat_deg"], lon_deg=b["lon_deg"], alt_m=alt)
        if datum != "ellipsoid":
            fields["alt_datum"] = DATUMS[datum]
    v = b.get("vel_ned")
    if v is not None and np.isfinite(v).any():
        out.update(vel_n=v[:, 0], vel_e=v[:, 1], vel_d=v[:, 2])
    return fields, out

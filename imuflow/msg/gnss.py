"""``GnssFix`` messages <-> the fix table the library's sources produce (SI, degrees for
latitude and longitude as the schema).

A *fix table* is a dict of equal-length columns, the form of the simulator
(:mod:`imuflow.sim.gnss`) and of the MAVLink decoder: ``t_ns`` (n,) int64 time of validity;
``lat_deg``, ``lon_deg`` (n,) degrees; ``alt_m`` (n,) m above the WGS-84 ellipsoid;
``vel_ned`` (n, 3) m/s; ``h_acc_m``, ``v_acc_m`` (n,) 1-sigma m; ``s_acc_mps`` (n,) 1-sigma
m/s; ``fix_type``, ``num_sats`` (n,) int; beside the columns, optionally ``sensor_id``
(str) and ``fallback`` (bool). Only ``t_ns`` and the position are always there: a column the message does not carry is absent from the table (``vel_ned`` needs all
three components), so that a consumer can tell "not sent" from a NaN the sender put in.
"""

from __future__ import annotations

import numpy as np

_COLUMNS = ("h_acc_m", "v_acc_m", "s_acc_mps")
_INT_COLUMNS = ("fix_type", "num_sats")


def gnss_arrays(fixes: dict) -> dict:
    """Array dict of a GnssFix message from a fix table (columns it lacks are left out)."""
    out = {"sensor_time_ns": fixes["t_ns"], "lat_deg": fixes["lat_deg"], "lon_deg": fixes["lon_deg"],
           "alt_m": fixes["alt_m"]}
    if "vel_ned" in fixes:
        v = np.asarray(fixes["vel_ned"], dtype=np.float64).reshape(-1, 3)
        out.update(vel_n=v[:, 0], vel_e=v[:, 1], vel_d=v[:, 2])
    for name in _COLUMNS:
        if name in fixes:
            out[name] = fixes[name]
    for name in _INT_COLUMNS:
        if name in fixes:
            out[name] = np.asarray(fixes[name]).astype(np.int32)
    return out


def message_parts(fixes: dict) -> tuple[dict, dict | None]:
    """``(fields, arrays)`` of the GnssFix for a fix table; ``arrays`` None for an empty one
    (a message that only advances the watermark). The table's ``sensor_id`` and ``fallback``
    (a fused solution standing in for a receiver) are the message's fields."""
    fields = {"sensor_id": fixes.get("sensor_id", "")}
    if fixes.get("fallback"):
        fields["fallback"] = True
    return fields, gnss_arrays(fixes) if len(fixes["t_ns"]) else None


def fixes_from_message(msg) -> dict:
    """The fix table of a decoded GnssFix message (columns it does not carry left out)."""
    a = msg.arrays
    n = a["sensor_time_ns"].size
    out = {"t_ns": a["sensor_time_ns"]}
    for name in ("lat_deg", "lon_deg", "alt_m"):
        out[name] = a[name] if a[name].size == n else np.full(n, np.nan)
    if all(a[k].size == n for k in ("vel_n", "vel_e", "vel_d")):
        out["vel_ned"] = np.column_stack([a["vel_n"], a["vel_e"], a["vel_d"]])
    for name in ("h_acc_m", "v_acc_m", "s_acc_mps", "fix_type", "num_sats"):
        if a[name].size == n:
            out[name] = a[name]
    return out

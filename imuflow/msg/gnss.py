"""``GnssFix`` messages <-> the fix table the library's sources produce (SI, degrees for
latitude and longitude as the schema).

A *fix table* is a dict of equal-length columns, the form of the simulator
(:mod:`imuflow.sim.gnss`) and of the MAVLink decoder: ``t_ns`` (n,) int64 time of validity;
``lat_deg``, ``lon_deg`` (n,) degrees; the height (below); ``vel_ned`` (n, 3) m/s (a
component the receiver does not give is NaN: GPS_RAW_INT has no vertical velocity);
``h_acc_m``, ``v_acc_m`` (n,) 1-sigma m; ``s_acc_mps`` (n,) 1-sigma m/s; ``hdop``, ``vdop``
(n,) dilutions of precision (NaN where unknown); ``fix_type``,
``num_sats`` (n,) int; beside the columns, optionally ``sensor_id`` (str) and ``fallback``
(bool). Only ``t_ns`` and the position are always there: a column the message does not carry
is absent from the table (``vel_ned`` needs all three components), so that a consumer can
tell "not sent" from a NaN the sender put in.

The height, and what it is measured from (the rules of
:func:`imuflow.ins.datum.fix_table_altitude`):

- a table with ``alt_datum`` (``"ellipsoid"`` or ``"msl"``, beside the columns) has
  ``alt_m`` above that datum and, optionally, ``geoid_height_m`` (n,) (ellipsoidal minus MSL
  height, NaN where unknown): the form :func:`fixes_from_message` returns;
- a source that knows the datum per fix gives ``alt_ellipsoid_m`` and/or ``alt_msl_m``
  (NaN where the fix lacks it: MAVLink GPS_RAW_INT with ``alt_ellipsoid`` 0, DataFlash GPS
  (MSL only), PX4 ULog): the message states the ellipsoid when every fix has an ellipsoidal
  height, else MSL, with the geoid height where both are known. An MSL height is never
  labelled ellipsoidal;
- otherwise ``alt_m`` is above the ellipsoid (the simulator).
"""

from __future__ import annotations

import numpy as np

from imuflow.ins.datum import fix_table_altitude
from imuflow.v1 import common_pb2

_COLUMNS = ("h_acc_m", "v_acc_m", "s_acc_mps", "hdop", "vdop")
_INT_COLUMNS = ("fix_type", "num_sats")

DATUMS = {"ellipsoid": common_pb2.ALT_ELLIPSOID, "msl": common_pb2.ALT_MSL}
"""Datum name (:data:`imuflow.ins.datum.DATUMS`) -> the schema's ``AltitudeDatum``."""
_DATUM_NAMES = {v: k for k, v in DATUMS.items()}


def gnss_arrays(fixes: dict) -> dict:
    """Array dict of a GnssFix message from a fix table (columns it lacks are left out)."""
    alt, _, geoid = fix_table_altitude(fixes)
    out = {"sensor_time_ns": fixes["t_ns"], "lat_deg": fixes["lat_deg"], "lon_deg": fixes["lon_deg"],
           "alt_m": alt}
    if geoid is not None:
        out["geoid_height_m"] = geoid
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
    (a message that only advances the watermark). The table's ``sensor_id``, ``fallback``
    (a fused solution standing in for a receiver) and height datum are the message's fields."""
    fields = {"sensor_id": fixes.get("sensor_id", "")}
    if fixes.get("fallback"):
        fields["fallback"] = True
    if not len(fixes["t_ns"]):
        return fields, None
    datum = fix_table_altitude(fixes)[1]
    if datum != "ellipsoid":
        fields["alt_datum"] = DATUMS[datum]
    return fields, gnss_arrays(fixes)


def fixes_from_message(msg) -> dict:
    """The fix table of a decoded GnssFix message (columns it does not carry left out), with
    its ``alt_datum``."""
    a = msg.arrays
    n = a["sensor_time_ns"].size
    out = {"t_ns": a["sensor_time_ns"],
           "alt_datum": _DATUM_NAMES.get(msg.fields.alt_datum, "ellipsoid")}
    for name in ("lat_deg", "lon_deg", "alt_m"):
        out[name] = a[name] if a[name].size == n else np.full(n, np.nan)
    if all(a[k].size == n for k in ("vel_n", "vel_e", "vel_d")):
        out["vel_ned"] = np.column_stack([a["vel_n"], a["vel_e"], a["vel_d"]])
    for name in ("h_acc_m", "v_acc_m", "s_acc_mps", "hdop", "vdop", "fix_type", "num_sats",
                 "geoid_height_m"):
        if a[name].size == n:
            out[name] = a[name]
    return out

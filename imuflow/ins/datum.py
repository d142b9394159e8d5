"""Height datums: which surface a GNSS height is measured from, and one datum for a run.

A height is above the WGS-84 ellipsoid (``"ellipsoid"``, what a receiver computes) or above
mean sea level (``"msl"``, the geoid, what many receivers and autopilots log); the two differ
by the geoid height ``N = h_ellipsoid - H_msl`` (-107 m to +85 m on the Earth; about +20 m in
Canberra; NIMA TR8350.2, 2000, chapter 6). No geoid model is carried: a conversion uses the
``N`` a source gives beside its fix.

Provides
--------
- :data:`DATUMS`;
- :func:`fix_table_altitude`: the height of a fix table and its datum (the rules of
  :mod:`imuflow.msg.gnss`, which puts them on the wire);
- :class:`DatumKeeper`: one datum for a whole run: the first fix's, later fixes converted
  with their (or the last known) geoid height, and the height dropped, counted, where it
  cannot be converted.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DATUMS", "fix_table_altitude", "DatumKeeper"]

DATUMS = ("ellipsoid", "msl")


def fix_table_altitude(fixes: dict) -> tuple[np.ndarray, str, np.ndarray | None]:
    """``(alt_m, datum, geoid_height_m or None)`` of a fix table.

    - with ``alt_datum`` beside the columns: ``alt_m`` above it, ``geoid_height_m`` if given;
    - with ``alt_ellipsoid_m`` and/or ``alt_msl_m`` (NaN where a fix lacks one): the
      ellipsoid when every fix with a height has an ellipsoidal one, else MSL (an MSL height
      is never labelled ellipsoidal), with ``N`` where both are known;
    - otherwise ``alt_m`` above the ellipsoid (the simulator).
    """
    if "alt_datum" in fixes:
        if fixes["alt_datum"] not in DATUMS:
            raise ValueError(f"alt_datum {fixes['alt_datum']!r}: accepted {', '.join(DATUMS)}")
        return np.asarray(fixes["alt_m"], float), fixes["alt_datum"], fixes.get("geoid_height_m")
    ell, msl = fixes.get("alt_ellipsoid_m"), fixes.get("alt_msl_m")
    if ell is None and msl is None:
        return np.asarray(fixes["alt_m"], float), "ellipsoid", None
    ell = np.asarray(ell if ell is not None else np.full(len(msl), np.nan), float)
    msl = np.asarray(msl if msl is not None else np.full(len(ell), np.nan), float)
    geoid = ell - msl
    geoid = geoid if np.isfinite(geoid).any() else None
    # a fix with neither height (no position fix) does not decide the datum
    if np.all(np.isfinite(ell) | ~np.isfinite(msl)):
        return ell, "ellipsoid", geoid
    return msl, "msl", geoid


class DatumKeeper:
    """Heights of a stream of fix tables in one datum: the first table's.

    Attributes
    ----------
    datum : str or None
        The run's datum (None before the first table).
    geoid_m : float
        The last geoid height known, m (NaN: none yet).
    dropped : int
        Heights that could not be converted (another datum and no geoid height known).
    """

    def __init__(self):
        self.datum: str | None = None
        self.geoid_m = float("nan")
        self.dropped = 0

    def heights(self, fixes: dict) -> np.ndarray:
        """The heights (n,) m of ``fixes`` in :attr:`datum`; NaN where not convertible."""
        alt, datum, geoid = fix_table_altitude(fixes)
        if self.datum is None and len(alt):
            self.datum = datum
        n_geoid = np.full(len(alt), self.geoid_m)
        if geoid is not None:
            geoid = np.asarray(geoid, float)
            known = np.isfinite(geoid)
            if known.any():
                self.geoid_m = float(geoid[known][-1])
            # each fix takes its own N, else the latest one known before it
            n_geoid = np.where(known, geoid, n_geoid)
        if datum == self.datum or not len(alt):
            return alt
        out = alt + n_geoid if datum == "msl" else alt - n_geoid
        self.dropped += int(np.count_nonzero(np.isfinite(alt) & ~np.isfinite(out)))
        return out

"""IMU samples from delimited text (CSV, TSV): columns found by their common names, units
stated or recognised, read in bounded memory.

A file is a header line naming the columns, then one sample per line. Lines starting with
``#`` (anywhere) and blank lines are skipped. The delimiter is the header's: a tab, a comma, a
semicolon, else white space. Column names are matched without case, spaces, dots, dashes or
underscores, and a unit in brackets or after the name is read off it:

=======  ===================================================================================
what     names (x shown; y and z alike)
=======  ===================================================================================
time     ``time``, ``t``, ``timestamp``, ``stamp``, ``sensor_time``, with a unit suffix or
         bracket: ``t_s``, ``time_ms``, ``timestamp_us``, ``t_ns``, ``time [s]``
gyro     ``gyro_x``, ``gyr_x``, ``gx``, ``wx``, ``omega_x``, ``angular_velocity_x``,
         ``rate_x``
accel    ``accel_x``, ``acc_x``, ``ax``, ``accelerometer_x``, ``acceleration_x``,
         ``linear_acceleration_x``, ``f_x``
=======  ===================================================================================

Units: gyro rad/s unless a column or ``gyro_unit`` says deg/s; accelerometer m/s^2 unless a
column or ``accel_unit`` says g (standard gravity, :data:`imuflow.units.G`). Time: the unit a
name or ``time_unit`` states, else recognised from the values (:func:`time_unit_of`: Unix
epoch times by their size, others by the median interval, the unit that puts the rate between
10 Hz and 10 kHz); without a time column the samples are ``1 / rate_hz`` apart from 0.
Body frame FRD (imuflow's) is assumed: no axis is rotated.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imuflow import units
from imuflow.errors import UserInputError

__all__ = ["CsvOptions", "CsvColumns", "read_header", "iter_csv", "time_unit_of",
           "TIME_UNITS", "GYRO_UNITS", "ACCEL_UNITS", "SUFFIXES"]

SUFFIXES = (".csv", ".tsv", ".txt")
TIME_UNITS = {"s": units.S, "ms": units.MS, "us": units.US, "ns": 1}
"""Time unit -> ns per unit."""
GYRO_UNITS = {"rad/s": 1.0, "deg/s": units.DEG_PER_S}
ACCEL_UNITS = {"m/s^2": 1.0, "g": units.G}

_TIME_NAMES = ("time", "t", "timestamp", "stamp", "sensortime")
_UNIT_WORDS = {"s": "s", "sec": "s", "secs": "s", "seconds": "s", "ms": "ms", "msec": "ms",
               "us": "us", "usec": "us", "µs": "us", "ns": "ns", "nsec": "ns"}
_GYRO_BASES = ("gyro", "gyr", "g", "w", "omega", "angularvelocity", "rate")
_ACCEL_BASES = ("accel", "acc", "a", "accelerometer", "acceleration", "linearacceleration", "f")
_RATE_UNITS = {"rad/s": "rad/s", "rads": "rad/s", "deg/s": "deg/s", "degs": "deg/s",
               "dps": "deg/s"}
_ACC_UNITS = {"m/s^2": "m/s^2", "m/s2": "m/s^2", "ms2": "m/s^2", "ms^2": "m/s^2",
              "m/s/s": "m/s^2", "g": "g"}


@dataclass(frozen=True)
class CsvOptions:
    """What the user states about a text file (None: read from the header or the values).

    Attributes
    ----------
    gyro_unit : {"rad/s", "deg/s"} or None
    accel_unit : {"m/s^2", "g"} or None
    time_unit : {"s", "ms", "us", "ns"} or None
    rate_hz : float or None
        Sample rate, Hz: the times of a file without a time column.
    """

    gyro_unit: str | None = None
    accel_unit: str | None = None
    time_unit: str | None = None
    rate_hz: float | None = None

    def __post_init__(self):
        for name, value, accepted in (("gyro_unit", self.gyro_unit, GYRO_UNITS),
                                      ("accel_unit", self.accel_unit, ACCEL_UNITS),
                                      ("time_unit", self.time_unit, TIME_UNITS)):
            if value is not None and value not in accepted:
                raise UserInputError(f"{name} {value!r} unknown; accepted: {', '.join(accepted)}")
        if self.rate_hz is not None and not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise UserInputError(f"rate {self.rate_hz!r} Hz: accepted a positive rate")


@dataclass
class CsvColumns:
    """Where the samples are in a file and in which units (:func:`read_header`)."""

    delimiter: str | None        # None: white space
    names: list
    time: int | None             # column index
    time_unit: str | None        # stated by the name; None: recognise from the values
    gyro: tuple
    accel: tuple
    gyro_unit: str
    accel_unit: str
    header_line: int             # 1-based line number of the header


def _key(name: str) -> tuple[str, str | None]:
    """A column name without case and separators, and the unit it states (or None)."""
    name = name.strip().strip('"\'').lower()
    unit = None
    m = re.search(r"[\[(]([^\])]*)[\])]\s*$", name)
    if m:
        unit = m.group(1).strip().replace(" ", "")
        name = name[:m.start()]
    key = re.sub(r"[\s._\-]+", "", name)
    return key, unit


def _axis_column(keys, bases, axis):
    for i, (k, unit) in enumerate(keys):
        for b in bases:
            if k == b + axis:
                return i, unit
            for word, u in (("rads", "rad/s"), ("degs", "deg/s"), ("dps", "deg/s"),
                            ("ms2", "m/s^2"), ("g", "g")):
                if k == b + axis + word:
                    return i, u
    return None, None


def _time_column(keys):
    for i, (k, unit) in enumerate(keys):
        if k in _TIME_NAMES:
            return i, _UNIT_WORDS.get(unit or "", None) if unit else None
        for base in _TIME_NAMES:
            if k.startswith(base) and k[len(base):] in _UNIT_WORDS:
                return i, _UNIT_WORDS[k[len(base):]]
    return None, None


def _split(line: str, delimiter):
    return [c for c in (line.split(delimiter) if delimiter else line.split())]


def read_header(path: str | Path, opts: CsvOptions = CsvOptions()) -> CsvColumns:
    """Find the header of a text file and the columns of time, gyro and accelerometer.

    Raises
    ------
    UserInputError
        No header, or a column missing: the message lists the names found and accepted.
    """
    path = Path(path)
    with open(path, encoding="utf-8", errors="replace") as f:
        for line_no, line in enumerate(f, 1):
            if line.strip() and not line.lstrip().startswith("#"):
                break
        else:
            raise UserInputError(f"{path}: no header line (only comments or blank lines)")
    delimiter = "\t" if "\t" in line else "," if "," in line else ";" if ";" in line else None
    names = [n.strip() for n in _split(line.rstrip("\r\n"), delimiter)]
    keys = [_key(n) for n in names]
    gyro, gunits, accel, aunits = [], [], [], []
    for axis in "xyz":
        i, u = _axis_column(keys, _GYRO_BASES, axis)
        gyro.append(i)
        gunits.append(_RATE_UNITS.get(u or "", u))
        i, u = _axis_column(keys, _ACCEL_BASES, axis)
        accel.append(i)
        aunits.append(_ACC_UNITS.get(u or "", u))
    t, t_unit = _time_column(keys)
    missing = [f"gyro_{a}" for a, i in zip("xyz", gyro) if i is None] + \
              [f"accel_{a}" for a, i in zip("xyz", accel) if i is None]
    if missing:
        raise UserInputError(
            f"{path}: line {line_no} names no column for {', '.join(missing)}; columns found: "
            f"{', '.join(names) or 'none'}; accepted names: gyro_x / gyr_x / gx / wx / "
            f"angular_velocity_x, accel_x / acc_x / ax / linear_acceleration_x (y, z alike) and "
            f"a time column time / t / timestamp (t_s, t_ms, t_us, t_ns) or --rate HZ")
    if t is None and opts.rate_hz is None:
        raise UserInputError(f"{path}: no time column (time, t, timestamp, t_s, t_ms, t_us, "
                             f"t_ns; columns found: {', '.join(names)}): give the sample rate "
                             f"with --rate HZ")
    gyro_unit = opts.gyro_unit or _one_unit(path, "gyro", gunits, GYRO_UNITS)
    accel_unit = opts.accel_unit or _one_unit(path, "accelerometer", aunits, ACCEL_UNITS)
    return CsvColumns(delimiter, names, t, opts.time_unit or t_unit, tuple(gyro), tuple(accel),
                      gyro_unit, accel_unit, line_no)


def _one_unit(path, what, stated, accepted):
    known = {u for u in stated if u is not None}
    bad = known - set(accepted)
    if bad:
        raise UserInputError(f"{path}: {what} unit {', '.join(sorted(bad))} unknown; accepted: "
                             f"{', '.join(accepted)}")
    if len(known) > 1:
        raise UserInputError(f"{path}: the {what} columns state different units "
                             f"({', '.join(sorted(known))})")
    return known.pop() if known else next(iter(accepted))


def time_unit_of(t) -> tuple[str, str]:
    """Recognise the unit of a time column from its values: (unit, why).

    Unix epoch times (2001-2100: every value) are told by their size in s, ms, us or ns; other times by the
    median interval, taking the unit that puts the sample rate between 10 Hz and 10 kHz
    (intervals of 1e-4..0.1 in s, 0.1..100 in ms, 100..1e5 in us, 1e5..1e8 in ns).

    Raises
    ------
    UserInputError
        An interval outside every range, or fewer than two distinct times.
    """
    t = np.asarray(t, dtype=np.float64)
    lo, hi = (float(t.min()), float(t.max())) if t.size else (0.0, 0.0)
    for unit, scale in (("s", 1.0), ("ms", 1e3), ("us", 1e6), ("ns", 1e9)):
        if 1e9 * scale <= lo and hi <= 4.1e9 * scale:
            return unit, f"Unix epoch times ({lo:.6g} ..)"
    d = np.diff(t)
    d = d[d > 0]
    if not d.size:
        raise UserInputError("fewer than two distinct times: cannot tell the unit of the time "
                             "column")
    step = float(np.median(d))
    for unit, lo, hi in (("s", 1e-4, 0.1), ("ms", 0.1, 100.0), ("us", 100.0, 1e5),
                         ("ns", 1e5, 1e8)):
        if lo <= step <= hi:
            rate = 1e9 / (step * TIME_UNITS[unit])
            return unit, f"median interval {step:.6g} -> {rate:.4g} Hz"
    raise UserInputError(f"median time interval {step:.6g}: no unit gives a rate between 10 Hz "
                         f"and 10 kHz; state it (--time-unit s|ms|us|ns)")


def iter_csv(path: str | Path, opts: CsvOptions = CsvOptions(), chunk: int = 100_000,
             notes: list | None = None):
    """Yield ``(t_ns, gyro (n, 3) rad/s, accel (n, 3) m/s^2)`` chunks of a text file.

    ``notes`` receives what was recognised rather than stated (the time unit), as sentences.
    """
    path = Path(path)
    cols = read_header(path, opts)
    use = list(cols.gyro) + list(cols.accel)
    g_scale = GYRO_UNITS[cols.gyro_unit]
    a_scale = ACCEL_UNITS[cols.accel_unit]
    t_unit = cols.time_unit
    done = 0
    with open(path, encoding="utf-8", errors="replace") as f:
        for _ in range(cols.header_line):
            f.readline()
        line_no = cols.header_line
        while True:
            lines, first = [], None
            while len(lines) < chunk:
                ln = f.readline()
                if not ln:
                    break
                line_no += 1
                s = ln.strip()
                if s and not s.startswith("#"):
                    if first is None:
                        first = line_no
                    lines.append(ln)
            if not lines:
                return
            try:
                x = np.loadtxt(lines, delimiter=cols.delimiter, usecols=use, ndmin=2)
                t = None if cols.time is None else _times(
                    np.loadtxt(lines, delimiter=cols.delimiter, usecols=[cols.time], dtype=str,
                               ndmin=1))
            except ValueError as e:
                raise UserInputError(f"{path}: lines {first}-{line_no}: {e}") from None
            if t is None:
                t_ns = np.round((done + np.arange(len(x))) * (1e9 / opts.rate_hz)).astype(np.int64)
            else:
                if t_unit is None:
                    ok = np.isfinite(t) if t.dtype.kind == "f" else np.ones(len(t), bool)
                    t_unit, why = time_unit_of(t[ok] if ok.any() else t)
                    if notes is not None:
                        notes.append(f"time column {cols.names[cols.time]!r} read as {t_unit} "
                                     f"({why}); say --time-unit otherwise")
                keep = _representable(t, t_unit)
                if not keep.all():
                    # a time that is no number, or beyond int64 ns (year 2262): the row is
                    # skipped and said, its neighbours are read
                    bad = np.flatnonzero(~keep)
                    if notes is not None:
                        notes.append(f"{path}: {bad.size} row(s) in lines {first}-{line_no} "
                                     f"skipped: their time ({t[bad[0]]!r} first) is not a "
                                     f"number or is beyond the int64 ns range")
                    t, x = t[keep], x[keep]
                t_ns = _to_ns(t, t_unit)
            done += len(x)
            yield t_ns, x[:, 0:3] * g_scale, x[:, 3:6] * a_scale
            if len(lines) < chunk:
                return


def _times(text):
    """A time column's text as int64 when every value is a whole number (exact up to ns of
    Unix time, which a float64 is not), else float64."""
    try:
        return text.astype(np.int64)
    except ValueError:
        return text.astype(np.float64)


def _representable(t, unit) -> np.ndarray:
    """True where time ``t`` in ``unit`` is a finite number of int64 nanoseconds."""
    limit = (2**63 - 1) // TIME_UNITS[unit]
    if t.dtype.kind == "i":
        return np.abs(t) <= limit
    with np.errstate(invalid="ignore"):
        return np.isfinite(t) & (np.abs(t) < limit * 0.999)


def _to_ns(t, unit):
    if t.dtype.kind == "i":
        return t * np.int64(TIME_UNITS[unit])
    return np.round(t * TIME_UNITS[unit]).astype(np.int64)

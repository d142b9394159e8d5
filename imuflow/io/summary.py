"""What a file holds, stream by stream (``imuflow info``, after ``ros2 bag info`` and
``mcap info``): message and sample counts, the rate and its spread, the span, the gaps and
the units, for every format :mod:`imuflow.io.readers` reads.

The rate is 1 / the median interval between samples; its spread the 5th and 95th
percentiles of 1 / interval. A gap is an interval longer than 1.5 nominal periods, a step
back an interval of 0 or less (the breaks of :func:`imuflow.dsp.timing.find_breaks`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from imuflow.dsp.timing import find_breaks
from imuflow.io.readers import LogReader, Stream

__all__ = ["StreamSummary", "FileSummary", "summarise", "SOURCE_UNITS"]

KIND_UNITS = {"imu": "gyro rad/s, accel m/s^2, body FRD",
              "gnss": "lat/lon deg, alt m above the WGS-84 ellipsoid, 1-sigma accuracies m",
              "nav": "lat/lon deg, alt m (ellipsoid), velocity NED m/s, attitude body FRD to NED",
              "mag": "T, body FRD", "noise": "Allan noise terms, SI", "other": "-"}
"""Units of the values the reader gives, by kind."""

SOURCE_UNITS = {
    "RAW_IMU": "mG, mrad/s (ArduPilot scaled)", "SCALED_IMU": "mG, mrad/s",
    "SCALED_IMU2": "mG, mrad/s", "SCALED_IMU3": "mG, mrad/s", "HIGHRES_IMU": "m/s^2, rad/s",
    "IMU": "rad/s, m/s^2", "IMU2": "rad/s, m/s^2", "IMU3": "rad/s, m/s^2",
    "GPS_RAW_INT": "1e-7 deg, mm, cm/s", "GPS2_RAW": "1e-7 deg, mm, cm/s",
    "GLOBAL_POSITION_INT": "1e-7 deg, mm MSL, cm/s", "GPS": "deg, m MSL, m/s",
    "ATTITUDE": "rad", "ATT": "deg", "AHRS2": "rad", "AHR2": "deg", "SIMSTATE": "rad, m/s^2",
    "sensor_msgs/msg/Imu": "rad/s, m/s^2, body FLU", "sensor_msgs/msg/NavSatFix": "deg, m",
    "ImuBatch": "rad/s, m/s^2, FRD", "GnssFix": "deg, m", "NavState": "deg, m, m/s",
    "sensor_combined": "rad/s, m/s^2", "vehicle_imu": "rad, m/s per interval",
    "sensor_gyro": "rad/s", "vehicle_gps_position": "1e-7 deg or deg, mm or m",
    "sensor_gps": "1e-7 deg or deg, mm or m", "vehicle_magnetometer": "gauss",
    "sensor_mag": "gauss", "vehicle_local_position": "m NED, rad",
    "vehicle_global_position": "deg, m MSL",
}
"""Units in the file, by source message (converted to SI on reading)."""


@dataclass
class StreamSummary:
    """One stream: counts, times (ns), rate (Hz) and spread, gaps, units."""

    stream: Stream
    samples: int = 0
    t_first_ns: int | None = None
    t_last_ns: int | None = None
    rate_hz: float = math.nan
    rate_p5_hz: float = math.nan
    rate_p95_hz: float = math.nan
    gaps: int = 0
    longest_gap_s: float = 0.0
    steps_back: int = 0
    units: str = ""

    @property
    def messages(self) -> int:
        return self.samples if self.stream.messages is None else self.stream.messages

    @property
    def duration_s(self) -> float:
        if self.t_first_ns is None:
            return math.nan
        return (self.t_last_ns - self.t_first_ns) / 1e9

    def to_dict(self) -> dict:
        def num(v):
            return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v

        return {"name": self.stream.name, "kind": self.stream.kind, "source": self.stream.source,
                "messages": self.messages, "samples": self.samples,
                "t_first_ns": self.t_first_ns, "t_last_ns": self.t_last_ns,
                "duration_s": num(self.duration_s), "rate_hz": num(self.rate_hz),
                "rate_p5_hz": num(self.rate_p5_hz), "rate_p95_hz": num(self.rate_p95_hz),
                "gaps": self.gaps, "longest_gap_s": self.longest_gap_s,
                "steps_back": self.steps_back, "units": self.units}


@dataclass
class FileSummary:
    """A file: its format, size, streams, and what the reader noticed."""

    path: str
    format: str
    size_bytes: int
    streams: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    @property
    def span_ns(self):
        ts = [(s.t_first_ns, s.t_last_ns) for s in self.streams if s.t_first_ns is not None]
        if not ts:
            return None
        return min(a for a, _ in ts), max(b for _, b in ts)

    def to_dict(self) -> dict:
        span = self.span_ns
        return {"path": self.path, "format": self.format, "size_bytes": self.size_bytes,
                "t_first_ns": span[0] if span else None, "t_last_ns": span[1] if span else None,
                "streams": [s.to_dict() for s in self.streams], "notes": self.notes,
                "warnings": self.warnings}

    def text(self) -> str:
        """The ``imuflow info`` table."""
        from imuflow.io.readers import FORMATS

        span = self.span_ns
        lines = [f"File:      {self.path}",
                 f"Format:    {FORMATS[self.format]}",
                 f"Size:      {self.size_bytes:,} bytes"]
        if span:
            lines.append(f"Duration:  {(span[1] - span[0]) / 1e9:.3f} s (sensor time "
                         f"{span[0] / 1e9:.3f} .. {span[1] / 1e9:.3f} s)")
        lines.append(f"Streams:   {len(self.streams)}")
        head = (f"  {'stream':<24} {'kind':<5} {'source':<26} {'messages':>9} {'samples':>9} "
                f"{'rate Hz':>9} {'p5..p95 Hz':>17} {'span s':>9} {'gaps':>5} {'longest s':>9}")
        lines.append(head)
        for s in self.streams:
            rate = f"{s.rate_hz:9.4g}" if math.isfinite(s.rate_hz) else f"{'-':>9}"
            spread = (f"{s.rate_p5_hz:.4g}..{s.rate_p95_hz:.4g}"
                      if math.isfinite(s.rate_p5_hz) else "-")
            span_s = f"{s.duration_s:9.3f}" if math.isfinite(s.duration_s) else f"{'-':>9}"
            gaps = f"{s.gaps}" + (f"+{s.steps_back} back" if s.steps_back else "")
            lines.append(f"  {s.stream.name:<24} {s.stream.kind:<5} {s.stream.source[:26]:<26} "
                         f"{s.messages:>9} {s.samples:>9} {rate} {spread:>17} {span_s} "
                         f"{gaps:>5} {s.longest_gap_s:>9.3f}")
        lines.append("Units:")
        for s in self.streams:
            lines.append(f"  {s.stream.name:<24} {s.units}")
        for n in self.notes:
            lines.append(f"note: {n}")
        for w in self.warnings:
            lines.append(f"warning: {w}")
        return "\n".join(lines)


def _times(kind, value) -> np.ndarray:
    if kind == "gnss":
        return np.asarray(value["t_ns"], dtype=np.int64)
    if kind == "nav":
        return value.solution.t_ns
    if kind == "noise":
        return np.array([value.get("sensor_time_ns", 0)], dtype=np.int64)
    return value.t_ns


def _units(stream: Stream) -> str:
    first = stream.source.split("[")[0].split("+")[0].split(" ")[-1].strip()
    src = SOURCE_UNITS.get(first, SOURCE_UNITS.get(stream.source))
    base = KIND_UNITS[stream.kind]
    if stream.source.startswith("columns"):
        return f"{base}; in the file: {stream.source}"
    return f"{base}; in the file: {src}" if src else base


def summarise(reader: LogReader) -> FileSummary:
    """Read every stream of ``reader`` once and summarise it."""
    import os

    times: dict[str, list] = {}
    samples: dict[str, int] = {}
    for name, kind, value in reader.values():
        t = _times(kind, value)
        times.setdefault(name, []).append(t)
        samples[name] = samples.get(name, 0) + len(t)
    out = []
    for s in reader.streams():
        summ = StreamSummary(s, samples.get(s.name, 0), units=_units(s))
        if s.name in times:
            _timing(summ, np.concatenate(times[s.name]))
        out.append(summ)
    size = sum(f.stat().st_size for f in reader.path.rglob("*") if f.is_file()) \
        if reader.path.is_dir() else os.path.getsize(reader.path)
    return FileSummary(str(reader.path), reader.format, size, out, list(reader.notes),
                       list(reader.warnings))


def _timing(s: StreamSummary, t: np.ndarray) -> None:
    if not t.size:
        return
    s.t_first_ns, s.t_last_ns = int(t.min()), int(t.max())
    d = np.diff(t)
    pos = d[d > 0]
    if not pos.size:
        return
    s.rate_hz = 1e9 / float(np.median(pos))
    p5, p95 = np.percentile(1e9 / pos, [5, 95])
    s.rate_p5_hz, s.rate_p95_hz = float(p5), float(p95)
    idx, dt = find_breaks(t, s.rate_hz)
    back = dt <= 0
    s.steps_back = int(back.sum())
    gaps = dt[~back]
    gaps = gaps[gaps > 1.5e9 / s.rate_hz]
    s.gaps = int(gaps.size)
    s.longest_gap_s = float(gaps.max()) / 1e9 if gaps.size else 0.0

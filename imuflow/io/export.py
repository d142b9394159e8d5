"""Exports of any file imuflow reads (:mod:`imuflow.io.readers`): a ROS 2 bag, CSV, or an
imuflow MCAP recording.

ROS 2 (:func:`export_ros2`): every IMU stream becomes ``sensor_msgs/msg/Imu`` (one message per
sample, FRD converted to FLU), every GNSS stream ``sensor_msgs/msg/NavSatFix``, every
navigation stream (the fusion's estimate, a truth, an autopilot's reference with a position)
``nav_msgs/msg/Odometry`` on its topic and ``NavSatFix`` on ``<topic>/fix``. Stamps and bag
times are the samples' sensor times: the source's clock. Covariances come from the data:

- IMU: the white noise of a known noise model, per sample ``N^2 f`` for a density N
  (rad/sqrt(s), m/s/sqrt(s)) at the rate f (the discrete variance of white noise; IEEE Std
  952-1997, Annex C), from ``noise`` (a model written by ``imuflow allan --json``) or else the
  latest ``AllanModel`` the recording holds before the sample; without one they are unknown
  (all zeros, REP 145) and the report says so;
- GNSS: the receiver's 1-sigma accuracies (:func:`imuflow.io.ros2_out.navsat_cdr`);
- navigation: the filter's 1-sigma error states (:func:`imuflow.io.ros2_out.odometry_cdr`), in the
  local ENU frame about the first position exported (kept in the MCAP metadata record
  ``imuflow_export``).

A ROS 2 time cannot be negative nor pass 2^31 s: a sample outside is dropped and counted (a
pipeline recording whose prefilter is older than its first-samples rule, a log with a clock
before its epoch). Rows without a position (an attitude-only reference) are not navigation
fixes: counted, not exported. Topic names: an imuflow key ``imuflow/<pipeline>/<node>/<out>``
becomes ``/<node>/<out>``; other streams ``/<name>``.

CSV (:func:`export_csv`): one stream, ``t_ns`` then the SI columns, with ``#`` comment lines
saying what and in which units; read back by :mod:`imuflow.io.csv_imu`.

MCAP (:func:`export_mcap`): every stream imuflow converts as imuflow messages
(:class:`imuflow.io.mcap_io.ValueWriter`), for replay and the offline verbs.

Every export writes to ``OUT.part`` and renames it at the end: a failed export leaves no
file.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imuflow.errors import UserInputError
from imuflow.io import ros2_out
from imuflow.io.readers import LogReader

__all__ = ["ExportReport", "export_ros2", "export_csv", "export_mcap", "ros_topic",
           "imuflow_topic", "imu_variances"]


@dataclass
class ExportReport:
    """What an export wrote: messages per output topic, and what it dropped or assumed."""

    out: Path
    counts: dict = field(default_factory=dict)       # output topic -> messages
    dropped: dict = field(default_factory=dict)      # reason -> samples
    notes: list = field(default_factory=list)

    def drop(self, reason: str, n: int) -> None:
        if n:
            self.dropped[reason] = self.dropped.get(reason, 0) + int(n)

    def lines(self) -> list[str]:
        out = [f"{t}: {n} messages" for t, n in self.counts.items()]
        out += [f"dropped {n} samples: {why}" for why, n in self.dropped.items()]
        out += [f"note: {n}" for n in self.notes]
        return out


def ros_topic(name: str) -> str:
    """The ROS 2 topic of a stream: ``imuflow/<pipeline>/a/b`` -> ``/a/b``, ``x`` -> ``/x``."""
    parts = name.split("/")
    if len(parts) > 2 and parts[0] == "imuflow":
        return "/" + "/".join(parts[2:])
    return name if name.startswith("/") else "/" + name


def imuflow_topic(name: str, pipeline: str) -> str:
    """The imuflow key of a stream: kept if it is one, ``/node/out`` ->
    ``imuflow/<pipeline>/node/out``, anything else ``imuflow/<pipeline>/log/<name>``."""
    if name.startswith("imuflow/"):
        return name
    parts = [p for p in name.split("/") if p]
    if len(parts) >= 2:
        return f"imuflow/{pipeline}/{parts[0]}/{'_'.join(parts[1:])}"
    return f"imuflow/{pipeline}/log/{parts[0] if parts else 'stream'}"


def pipeline_name(path: Path) -> str:
    """A pipeline name from a file name (letters, digits, ``-`` and ``_``)."""
    stem = path.name if path.is_dir() else path.stem
    return re.sub(r"[^A-Za-z0-9_-]+", "_", stem) or "log"


def imu_variances(model: dict | None, rate_hz: float):
    """Per-sample gyro and accel variances (3,) each of a noise model at ``rate_hz``: N^2 f
    per axis (module docstring); None for a sensor whose N is not known on all three axes."""
    if model is None or not rate_hz > 0:
        return None, None
    n = {}
    for ax in model.get("axes", []):
        term = ax.get("terms", {}).get("N", {})
        v = term.get("value")
        if v is not None and term.get("valid", True) and np.isfinite(v):
            n[ax["axis"]] = float(v)
    out = []
    for sensor in ("gyro", "accel"):
        names = [f"{sensor}_{a}" for a in "xyz"]
        out.append(np.array([n[k] ** 2 * rate_hz for k in names])
                   if all(k in n for k in names) else None)
    return out[0], out[1]


def _in_stamp_range(t_ns, report: ExportReport, what: str) -> np.ndarray:
    t = np.asarray(t_ns, dtype=np.int64)
    ok = (t >= 0) & (t <= ros2_out.STAMP_MAX_NS)
    report.drop(f"{what}: time before 0 or after 2^31 s (a ROS 2 stamp cannot hold it)",
                int((~ok).sum()))
    return ok


def export_ros2(reader: LogReader, out, streams=None, noise: dict | None = None) -> ExportReport:
    """Write the streams of ``reader`` (all it converts, or ``streams``) as a ROS 2 bag
    (:class:`imuflow.io.rosbag2.BagWriter`: ``OUT.mcap`` one file, else a bag folder)."""
    from imuflow.io.rosbag2 import BagWriter

    names = _check_streams(reader, streams, ("imu", "gnss", "nav", "noise"))
    report = ExportReport(Path(out))
    writer = BagWriter(out)
    model = noise
    origin = None
    unknown_noise: set[str] = set()
    try:
        for name, kind, value in reader.values(names):
            topic = ros_topic(name)
            if kind == "noise":
                model = noise or value
                continue
            if kind == "imu":
                ok = _in_stamp_range(value.t_ns, report, topic)
                g_var, a_var = imu_variances(model, value.rate_hz)
                if g_var is None or a_var is None:
                    unknown_noise.add(topic)
                t = value.t_ns[ok]
                msgs = ros2_out.imu_cdr(t, value.gyro[ok], value.accel[ok],
                                    value.sensor_id or "imu_link", g_var, a_var)
                writer.write(topic, ros2_out.IMU_TYPE, msgs, t)
            elif kind == "gnss":
                ok = _in_stamp_range(value["t_ns"], report, topic)
                t = np.asarray(value["t_ns"])[ok]

                def col(k):
                    return None if k not in value else np.asarray(value[k])[ok]

                msgs = ros2_out.navsat_cdr(t, col("lat_deg"), col("lon_deg"), col("alt_m"),
                                       col("h_acc_m"), col("v_acc_m"), col("fix_type"),
                                       value.get("sensor_id") or "gnss")
                writer.write(topic, ros2_out.NAVSATFIX_TYPE, msgs, t)
            elif kind == "nav":
                origin = _write_nav(writer, topic, value, origin, report)
        for topic in sorted(unknown_noise):
            report.notes.append(f"{topic}: no noise model known (give --noise FILE from "
                                f"imuflow allan --json, or record the allan node): IMU "
                                f"covariances unknown (zeros, REP 145)")
        if not writer.counts:
            raise UserInputError(f"{reader.path}: nothing to export: no sample with a time a "
                                 f"ROS 2 stamp holds; {reader.stream_list()}")
        if origin is not None:
            writer.add_metadata("imuflow_export", {
                "odometry_frame": "map: local ENU about the origin",
                "origin_lat_deg": repr(float(np.degrees(origin[0]))),
                "origin_lon_deg": repr(float(np.degrees(origin[1]))),
                "origin_alt_m": repr(float(origin[2]))})
        writer.add_metadata("imuflow_source", {"path": str(reader.path),
                                               "format": reader.format})
    except BaseException:
        writer.abort()
        raise
    report.counts = dict(writer.counts)
    writer.close()
    return report


def _write_nav(writer, topic, value, origin, report):
    """Odometry and NavSatFix of navigation rows with a position; returns the ENU origin."""
    sol = value.solution
    has_pos = np.isfinite(sol.lat_rad) & np.isfinite(sol.lon_rad) & np.isfinite(sol.alt_m) & \
        np.isfinite(sol.quat).all(axis=1)
    report.drop(f"{topic}: navigation rows without a position or attitude", int((~has_pos).sum()))
    ok = has_pos & _in_stamp_range(sol.t_ns, report, topic)
    if not ok.any():
        return origin
    sol = sol.take(ok)
    std = None if value.std is None else value.std[ok]
    vel_ok = np.isfinite(sol.vel_ned).all(axis=1)
    if not vel_ok.all():
        report.drop(f"{topic}: velocity unknown, written as 0 (twist covariance -1)",
                    int((~vel_ok).sum()))
        sol.vel_ned = np.where(vel_ok[:, None], sol.vel_ned, 0.0)
    if origin is None:
        origin = (float(sol.lat_rad[0]), float(sol.lon_rad[0]), float(sol.alt_m[0]))
    writer.write(topic, ros2_out.ODOMETRY_TYPE, ros2_out.odometry_cdr(sol, std, origin), sol.t_ns)
    h = v = None
    if std is not None:
        h = np.sqrt((std[:, 0] ** 2 + std[:, 1] ** 2) / 2)
        v = std[:, 2]
    writer.write(f"{topic}/fix", ros2_out.NAVSATFIX_TYPE,
                 ros2_out.navsat_cdr(sol.t_ns, np.degrees(sol.lat_rad), np.degrees(sol.lon_rad),
                                 sol.alt_m, h, v, None, "base_link"), sol.t_ns)
    return origin


def _check_streams(reader: LogReader, streams, kinds) -> list[str]:
    """The stream names to export: ``streams`` checked, or every stream of ``kinds``."""
    have = reader.streams()
    if streams:
        names = []
        for s in streams:
            match = next((x for x in have if s == x.name or s in x.aliases), None)
            if match is None:
                raise UserInputError(f"{reader.path}: no stream {s!r}; {reader.stream_list()}")
            names.append(match.name)
        return names
    names = [s.name for s in have if s.kind in kinds]
    if not any(s.kind != "noise" for s in have if s.name in names):
        raise UserInputError(f"{reader.path}: no stream to export (IMU, GNSS or navigation); "
                             f"{reader.stream_list()}")
    return names


def _part(out: Path) -> Path:
    out = Path(out)
    if out.is_dir():
        raise UserInputError(f"{out}: is a folder; give a file name")
    out.parent.mkdir(parents=True, exist_ok=True)
    return out.with_name(out.name + ".part")


def export_csv(reader: LogReader, out, stream: str | None = None) -> ExportReport:
    """Write one IMU or GNSS stream as CSV (module docstring)."""
    out = Path(out)
    if stream is None:
        name = reader.resolve(None, "imu")
    else:
        name = next((s.name for s in reader.streams() if stream in (s.name, *s.aliases)), None)
        if name is None:
            raise UserInputError(f"{reader.path}: no stream {stream!r}; {reader.stream_list()}")
    kind = next(s.kind for s in reader.streams() if s.name == name)
    if kind not in ("imu", "gnss"):
        raise UserInputError(f"{reader.path}: stream {name!r} is {kind}; CSV export writes an "
                             f"IMU or a GNSS stream")
    tmp = _part(out)
    report = ExportReport(out)
    n = 0
    try:
        with open(tmp, "w") as f:
            f.write(f"# imuflow export csv of {reader.path} ({reader.format}), stream {name}\n")
            if kind == "imu":
                f.write("# t_ns: sensor time, ns; gyro rad/s, accel m/s^2 (specific force), "
                        "body FRD\n")
                f.write("t_ns,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n")
            else:
                f.write("# t_ns: time of validity, ns; lat/lon deg, alt m above the WGS-84 "
                        "ellipsoid, 1-sigma accuracies m (empty: unknown)\n")
                f.write("t_ns,lat_deg,lon_deg,alt_m,h_acc_m,v_acc_m,fix_type\n")
            for _, _, value in reader.values([name]):
                if kind == "imu":
                    body = np.column_stack([value.gyro, value.accel])
                    t = value.t_ns
                else:
                    t = value["t_ns"]
                    m = len(t)
                    body = np.column_stack([np.asarray(value.get(k, np.full(m, np.nan)), float)
                                            for k in ("lat_deg", "lon_deg", "alt_m", "h_acc_m",
                                                      "v_acc_m", "fix_type")])
                cells = np.char.mod("%.17g", body)
                cells[~np.isfinite(body)] = ""
                np.savetxt(f, np.column_stack([np.asarray(t, np.int64).astype(str), cells]),
                           fmt="%s", delimiter=",")
                n += len(t)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    report.counts[name] = n
    return report


def export_mcap(reader: LogReader, out, streams=None) -> ExportReport:
    """Write every stream imuflow converts (or ``streams``) as an imuflow MCAP recording."""
    from imuflow.io.mcap_io import McapRecorder, ValueWriter

    out = Path(out)
    names = _check_streams(reader, streams, ("imu", "gnss", "nav", "mag", "noise"))
    tmp = _part(out)
    report = ExportReport(out)
    pipeline = pipeline_name(reader.path)
    rec = McapRecorder(tmp)
    vw = ValueWriter(rec, node=reader.format)
    try:
        for name, kind, value in reader.values(names):
            vw.write(imuflow_topic(name, pipeline), kind, value)
        rec.close()
        if not vw.seq:
            raise UserInputError(f"{reader.path}: nothing to export; {reader.stream_list()}")
        os.replace(tmp, out)
    except BaseException:
        rec.close()
        tmp.unlink(missing_ok=True)
        raise
    report.counts = dict(vw.seq)
    return report

"""IMU samples from any file imuflow reads, as chunks ``(t_ns, gyro (n,3) rad/s, accel (n,3) m/s^2)``.

For offline tools (``imuflow allan``, ``filter``, ``denoise``) that stream a file in bounded
memory. Formats, by extension: ``.mcap`` (an imuflow ImuBatch topic, or a ROS 2
``sensor_msgs/msg/Imu`` topic, FLU converted to FRD), ``.tlog`` and ``.bin`` (MAVLink and
ArduPilot DataFlash: IMU instance 0 unless ``topic`` names another stream, e.g. ``imu1``), and
``.csv``: a header line naming the columns ``t_s`` or ``t_ns``, ``gyro_x``, ``gyro_y``,
``gyro_z`` (rad/s) and ``accel_x``, ``accel_y``, ``accel_z`` (m/s^2), comma separated.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imuflow.errors import UserInputError

CSV_COLUMNS = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")


def estimate_samples(path: str | Path) -> int | None:
    """The number of IMU samples when it is cheap to know (CSV: its lines), else None."""
    path = Path(path)
    if path.suffix.lower() == ".csv":
        with open(path) as f:
            return max(0, sum(1 for _ in f) - 1)
    return None


def iter_imu_chunks(path: str | Path, topic: str | None = None, chunk: int = 100_000):
    """Yield ``(t_ns, gyro, accel)`` chunks of the IMU in ``path`` (see the module docstring)."""
    path = Path(path)
    if not path.exists():
        raise UserInputError(f"{path}: no such file")
    ext = path.suffix.lower()
    if ext == ".mcap":
        yield from _mcap(path, topic)
    elif ext in (".tlog", ".bin"):
        from imuflow.io import mavlink

        reader = mavlink.read_tlog if ext == ".tlog" else mavlink.read_dataflash
        stream = topic or "imu0"
        for batches in reader(path):
            b = batches.get(stream)
            if b is not None and len(b["t_ns"]):
                yield b["t_ns"], b["gyro"], b["accel"]
    elif ext == ".csv":
        yield from _csv(path, chunk)
    else:
        raise UserInputError(f"{path}: unknown file type {ext!r}; accepted: .mcap, .tlog, .bin, .csv")


def _mcap(path, topic):
    from imuflow.io import ros2
    from imuflow.io.replay import ReplayPlan
    from imuflow.msg.codec import codec

    plan = ReplayPlan.from_file(str(path), imu_topic=topic or "auto")
    if "imu" not in plan.topic_of:
        raise UserInputError(f"{path}: no IMU topic (ImuBatch or sensor_msgs/msg/Imu); topics: "
                             f"{', '.join(plan.topics)}")
    want = plan.topic_of["imu"]
    from imuflow.io.mcap_io import iter_messages

    ros = []
    for t, schema, enc, data, _, _ in iter_messages(path, [want]):
        if schema == ros2.IMU_TYPE:
            ros.append(ros2.imu_sample(plan.decode(t, data)))
            if len(ros) >= 10000:
                yield _ros_chunk(ros)
                ros = []
        else:
            m = codec(schema).decode(data)
            if len(m):
                yield (m["sensor_time_ns"], m.stack("gyro_x", "gyro_y", "gyro_z"),
                       m.stack("accel_x", "accel_y", "accel_z"))
    if ros:
        yield _ros_chunk(ros)


def _ros_chunk(samples):
    return (np.array([s[0] for s in samples], dtype=np.int64), np.array([s[1] for s in samples]),
            np.array([s[2] for s in samples]))


def _csv(path, chunk):
    with open(path) as f:
        header = [h.strip() for h in f.readline().split(",")]
        missing = [c for c in CSV_COLUMNS if c not in header]
        tcol = "t_ns" if "t_ns" in header else "t_s" if "t_s" in header else None
        if missing or tcol is None:
            raise UserInputError(f"{path}: the header must name t_s or t_ns and "
                                 f"{', '.join(CSV_COLUMNS)}; missing "
                                 f"{', '.join(missing + ([] if tcol else ['t_s/t_ns']))}")
        idx = [header.index(c) for c in (tcol,) + CSV_COLUMNS]
        line_no = 1
        while True:
            lines = [f.readline() for _ in range(chunk)]
            lines = [ln for ln in lines if ln.strip()]
            if not lines:
                return
            try:
                a = np.loadtxt(lines, delimiter=",", usecols=idx, ndmin=2)
            except ValueError as e:
                raise UserInputError(f"{path}: bad number after line {line_no}: {e}") from None
            line_no += len(lines)
            t = a[:, 0].astype(np.int64) if tcol == "t_ns" else np.round(a[:, 0] * 1e9).astype(np.int64)
            yield t, a[:, 1:4], a[:, 4:7]

"""ROS 2 bags written by rosbags itself (an independent writer), for the readers' tests."""

from pathlib import Path

import numpy as np

RATE_HZ = 200.0


def typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def imu_msg(ts, t_ns, gyro_flu, accel_flu, frame="imu"):
    Imu = ts.types["sensor_msgs/msg/Imu"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    return Imu(header=Header(stamp=Time(sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9)),
                             frame_id=frame),
               orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
               orientation_covariance=np.zeros(9),
               angular_velocity=Vector3(x=float(gyro_flu[0]), y=float(gyro_flu[1]), z=float(gyro_flu[2])),
               angular_velocity_covariance=np.zeros(9),
               linear_acceleration=Vector3(x=float(accel_flu[0]), y=float(accel_flu[1]),
                                           z=float(accel_flu[2])),
               linear_acceleration_covariance=np.zeros(9))


def fix_msg(ts, t_ns, lat, lon, alt, h_acc=2.0, v_acc=3.0):
    Fix = ts.types["sensor_msgs/msg/NavSatFix"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Status = ts.types["sensor_msgs/msg/NavSatStatus"]
    cov = np.diag([h_acc ** 2, h_acc ** 2, v_acc ** 2]).ravel()
    return Fix(header=Header(stamp=Time(sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9)),
                             frame_id="gps"),
               status=Status(status=0, service=1), latitude=lat, longitude=lon, altitude=alt,
               position_covariance=cov, position_covariance_type=2)


def samples(n=400, seed=5):
    """(t_ns, gyro FLU, accel FLU): 200 Hz, white noise, at rest z up."""
    rng = np.random.default_rng(seed)
    t = 1_700_000_000_000_000_000 + np.arange(n) * int(1e9 / RATE_HZ)
    gyro = rng.normal(0, 0.01, (n, 3)) + [0.01, 0.02, 0.03]
    accel = rng.normal(0, 0.02, (n, 3)) + [0.0, 0.0, 9.81]
    return t, gyro, accel


def write_bag(path, storage="mcap", n=400):
    """A bag folder written by rosbags (``storage``: mcap or sqlite3): /imu/data at 200 Hz and
    /fix at 1 Hz; returns (path, t_ns, gyro FLU, accel FLU, fix times)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = typestore()
    t, gyro, accel = samples(n)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    fixes = []
    with Writer(Path(path), version=9, storage_plugin=plugin) as w:
        ci = w.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=ts)
        cf = w.add_connection("/fix", "sensor_msgs/msg/NavSatFix", typestore=ts)
        for i in range(n):
            w.write(ci, int(t[i]), ts.serialize_cdr(imu_msg(ts, t[i], gyro[i], accel[i]),
                                                    "sensor_msgs/msg/Imu"))
            if i % int(RATE_HZ) == 0:
                fixes.append(int(t[i]))
                w.write(cf, int(t[i]), ts.serialize_cdr(fix_msg(ts, t[i], 40.0, 120.0, 50.0),
                                                        "sensor_msgs/msg/NavSatFix"))
    return Path(path), t, gyro, accel, fixes

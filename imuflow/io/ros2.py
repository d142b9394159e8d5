"""ROS 2 ``sensor_msgs/msg/Imu`` and ``sensor_msgs/msg/NavSatFix`` in MCAP, without ROS.

Read on replay (a ROS 2 bag recorded with the MCAP storage plugin) and written by
``imuflow export ros2`` so that ROS 2 tools and Foxglove plot imuflow recordings.

Frames: ROS body frames follow REP 103 (x forward, y left, z up: FLU); imuflow's body frame is
FRD. FLU -> FRD is ``(x, y, z) -> (x, -y, -z)`` for both angular rate and specific force, and
the same map back. ROS ``NavSatFix.altitude`` is above the WGS-84 ellipsoid, as imuflow's
``alt_m``. Position covariance (m^2, ENU diagonal) <-> accuracies: ``h_acc = sqrt((c_ee +
c_nn) / 2)``, ``v_acc = sqrt(c_uu)``.
"""

from __future__ import annotations

import numpy as np

IMU_MSGDEF = """std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z"""

NAVSATFIX_MSGDEF = """std_msgs/Header header
sensor_msgs/NavSatStatus status
float64 latitude
float64 longitude
float64 altitude
float64[9] position_covariance
uint8 position_covariance_type
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: sensor_msgs/NavSatStatus
int8 status
uint16 service"""

IMU_TYPE = "sensor_msgs/msg/Imu"
NAVSATFIX_TYPE = "sensor_msgs/msg/NavSatFix"
FLU_TO_FRD = np.array([1.0, -1.0, -1.0])
# NavSatStatus.status: -1 no fix, 0 fix, 1 SBAS, 2 GBAS  <->  GnssFix.fix_type
_STATUS_TO_FIX = {-1: 0, 0: 3, 1: 4, 2: 6}
_FIX_TO_STATUS = {0: -1, 1: -1, 2: 0, 3: 0, 4: 1, 5: 2, 6: 2}


def stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class RosDecodeError(ValueError):
    """A ROS message without a field imuflow needs."""


def imu_sample(msg) -> tuple[int, np.ndarray, np.ndarray]:
    """(t_ns, gyro FRD rad/s, accel FRD m/s^2) of one decoded ``sensor_msgs/msg/Imu``."""
    try:
        t = stamp_ns(msg.header)
        w, a = msg.angular_velocity, msg.linear_acceleration
        gyro = np.array([w.x, w.y, w.z], dtype=np.float64) * FLU_TO_FRD
        accel = np.array([a.x, a.y, a.z], dtype=np.float64) * FLU_TO_FRD
    except AttributeError as e:
        raise RosDecodeError(f"{IMU_TYPE} without a needed field: {e}") from None
    return t, gyro, accel


def navsat_sample(msg) -> dict:
    """One decoded ``sensor_msgs/msg/NavSatFix`` as GnssFix array values."""
    try:
        cov = list(msg.position_covariance)
        known = int(msg.position_covariance_type) > 0 and len(cov) == 9
        return {
            "sensor_time_ns": stamp_ns(msg.header),
            "lat_deg": float(msg.latitude), "lon_deg": float(msg.longitude),
            "alt_m": float(msg.altitude),
            "h_acc_m": float(np.sqrt((cov[0] + cov[4]) / 2)) if known else float("nan"),
            "v_acc_m": float(np.sqrt(cov[8])) if known else float("nan"),
            "fix_type": _STATUS_TO_FIX.get(int(msg.status.status), 0),
        }
    except AttributeError as e:
        raise RosDecodeError(f"{NAVSATFIX_TYPE} without a needed field: {e}") from None


def _stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


def imu_messages(t_ns, gyro, accel, frame_id: str = "imu_link"):
    """Yield ROS ``Imu`` message dicts (FLU) for each sample; orientation unknown (cov[0]=-1)."""
    g = np.asarray(gyro) * FLU_TO_FRD
    a = np.asarray(accel) * FLU_TO_FRD
    unknown = [-1.0] + [0.0] * 8
    zeros = [0.0] * 9
    for i in range(len(t_ns)):
        yield {"header": {"stamp": _stamp(int(t_ns[i])), "frame_id": frame_id},
               "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
               "orientation_covariance": unknown,
               "angular_velocity": {"x": g[i, 0], "y": g[i, 1], "z": g[i, 2]},
               "angular_velocity_covariance": zeros,
               "linear_acceleration": {"x": a[i, 0], "y": a[i, 1], "z": a[i, 2]},
               "linear_acceleration_covariance": zeros}


def navsat_messages(arrays: dict, frame_id: str = "gnss"):
    """Yield ROS ``NavSatFix`` message dicts from GnssFix arrays."""
    n = len(arrays["sensor_time_ns"])
    h = arrays.get("h_acc_m")
    v = arrays.get("v_acc_m")
    fix = arrays.get("fix_type")
    for i in range(n):
        known = h is not None and len(h) and np.isfinite(h[i])
        hv = float(h[i]) ** 2 if known else 0.0
        vv = float(v[i]) ** 2 if known and v is not None and len(v) else 0.0
        yield {"header": {"stamp": _stamp(int(arrays["sensor_time_ns"][i])), "frame_id": frame_id},
               "status": {"status": _FIX_TO_STATUS.get(int(fix[i]) if fix is not None and len(fix) else 3, 0),
                          "service": 1},
               "latitude": float(arrays["lat_deg"][i]), "longitude": float(arrays["lon_deg"][i]),
               "altitude": float(arrays["alt_m"][i]),
               "position_covariance": [hv, 0, 0, 0, hv, 0, 0, 0, vv],
               "position_covariance_type": 2 if known else 0}

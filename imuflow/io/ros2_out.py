"""ROS 2 messages written by imuflow: ``sensor_msgs/msg/Imu``, ``sensor_msgs/msg/NavSatFix`` and
``nav_msgs/msg/Odometry`` as CDR bytes, whole batches at once (:mod:`imuflow.io.cdr`), for
``imuflow export ros2`` (:mod:`imuflow.io.export`).

Frames: imuflow's body FRD and navigation NED become ROS's body FLU and local ENU (REP 103):
FLU -> FRD is ``(x, y, z) -> (x, -y, -z)``, NED -> ENU ``(n, e, d) -> (e, n, -d)``. Odometry
follows REP 105: the pose in a local ENU frame (``map``) about an origin, the twist in the
body FLU frame (``base_link``). Covariances the data do not give are "not provided" (-1 on
the diagonal, the REP 145 convention) or unknown (zeros), as each docstring says. What is
read (replay, the readers) is :mod:`imuflow.io.ros2`.
"""

from __future__ import annotations

import numpy as np

from imuflow.io.cdr import CdrLayout
from imuflow.io.ros2 import (_FIX_TO_STATUS, FLU_TO_FRD, IMU_MSGDEF, IMU_TYPE, NAVSATFIX_MSGDEF,
                             NAVSATFIX_TYPE)

__all__ = ["ODOMETRY_TYPE", "ODOMETRY_MSGDEF", "MSGDEFS", "STAMP_MAX_NS", "imu_cdr",
           "navsat_cdr", "enu_pose", "odometry_cdr", "IMU_TYPE", "NAVSATFIX_TYPE"]

ODOMETRY_TYPE = "nav_msgs/msg/Odometry"

_FIELDS = {
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
}
"""The fields of each message a definition below depends on."""


def _msgdef(fields: str, uses) -> str:
    """A ``ros2msg`` schema as rosbag2 stores it: the message's fields, then each message it
    uses after a line of 80 ``=`` and ``MSG: <type>``."""
    return fields + "".join(f"\n{'=' * 80}\nMSG: {name}\n{_FIELDS[name]}" for name in uses)


ODOMETRY_MSGDEF = _msgdef(
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
    "geometry_msgs/TwistWithCovariance twist",
    ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
     "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
     "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3"])

MSGDEFS = {IMU_TYPE: IMU_MSGDEF, NAVSATFIX_TYPE: NAVSATFIX_MSGDEF, ODOMETRY_TYPE: ODOMETRY_MSGDEF}
"""ROS 2 message definitions (the ``ros2msg`` schema text rosbag2 stores) by type."""

STAMP_MAX_NS = (2**31 - 1) * 1_000_000_000
"""``builtin_interfaces/Time.sec`` is an int32: the last time a stamp can hold, ns."""
# NED <-> ENU and FRD <-> FLU as quaternions [w, x, y, z]: both are rotations by 180 degrees,
# about (x + y)/sqrt(2) and about x
_Q_ENU_NED = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])
_Q_FRD_FLU = np.array([0.0, 1.0, 0.0, 0.0])
_NOT_PROVIDED = -1.0   # REP 145: a covariance whose first element is -1 is "not provided"


def _header(frame_id: str):
    return [("sec", "i4"), ("nanosec", "u4"), ("frame_id", "string", frame_id)]


def _stamps(t_ns) -> dict:
    t = np.asarray(t_ns, dtype=np.int64)
    if t.size and (t.min() < 0 or t.max() > STAMP_MAX_NS):
        raise ValueError("a ROS 2 stamp holds 0 .. 2^31 s: drop the times outside first")
    return {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000}


def _diag9(var) -> np.ndarray:
    """(n, 9) row-major 3x3 covariances with ``var`` (n, 3) on the diagonal."""
    var = np.asarray(var, dtype=np.float64)
    out = np.zeros((var.shape[0], 9))
    out[:, [0, 4, 8]] = var
    return out


def imu_cdr(t_ns, gyro, accel, frame_id: str = "imu_link", gyro_var=None, accel_var=None):
    """CDR ``sensor_msgs/msg/Imu`` messages, one per sample, FRD converted to FLU.

    Parameters
    ----------
    t_ns : (n,) int64, stamps, ns (0 .. :data:`STAMP_MAX_NS`)
    gyro, accel : (n, 3), rad/s and m/s^2, body FRD
    gyro_var, accel_var : (3,) or (n, 3), optional
        Per-sample variances of each axis ((rad/s)^2, (m/s^2)^2); None: unknown, all zeros
        (REP 145). The orientation is not provided (covariance[0] = -1).
    """
    n = len(t_ns)
    layout = CdrLayout(_header(frame_id) + [
        ("orientation", "f8", 4), ("orientation_covariance", "f8", 9),
        ("angular_velocity", "f8", 3), ("angular_velocity_covariance", "f8", 9),
        ("linear_acceleration", "f8", 3), ("linear_acceleration_covariance", "f8", 9)])
    unknown = np.zeros(9)
    unknown[0] = _NOT_PROVIDED

    def cov(var):
        return 0.0 if var is None else _diag9(np.broadcast_to(var, (n, 3)))

    return layout.encode(n, **_stamps(t_ns), orientation=[0.0, 0.0, 0.0, 1.0],
                         orientation_covariance=unknown,
                         angular_velocity=np.asarray(gyro) * FLU_TO_FRD,
                         angular_velocity_covariance=cov(gyro_var),
                         linear_acceleration=np.asarray(accel) * FLU_TO_FRD,
                         linear_acceleration_covariance=cov(accel_var))


def navsat_cdr(t_ns, lat_deg, lon_deg, alt_m, h_std_m=None, v_std_m=None, fix_type=None,
               frame_id: str = "gnss"):
    """CDR ``sensor_msgs/msg/NavSatFix`` messages.

    Covariance ENU diagonal from the 1-sigma accuracies (m): ``DIAGONAL_KNOWN`` where both are
    finite, ``APPROXIMATED`` (vertical taken as the horizontal) with only the horizontal one,
    ``UNKNOWN`` (zeros) without. ``fix_type`` (GnssFix's) becomes ``status.status``.
    """
    n = len(t_ns)
    nan = np.full(n, np.nan)
    h = nan if h_std_m is None else np.asarray(h_std_m, dtype=np.float64)
    v = nan if v_std_m is None else np.asarray(v_std_m, dtype=np.float64)
    has_h, has_v = np.isfinite(h), np.isfinite(v)
    v = np.where(has_v, v, h)
    var = np.column_stack([h * h, h * h, v * v])
    cov_type = np.where(has_h & has_v, 2, np.where(has_h, 1, 0)).astype(np.uint8)
    cov = np.where(has_h[:, None], _diag9(np.nan_to_num(var)), 0.0)
    status = (np.zeros(n, np.int8) if fix_type is None else
              np.vectorize(lambda f: _FIX_TO_STATUS.get(int(f), -1), otypes=[np.int8])(fix_type)
              if n else np.zeros(0, np.int8))
    layout = CdrLayout(_header(frame_id) + [
        ("status", "i1"), ("service", "u2"), ("latitude", "f8"), ("longitude", "f8"),
        ("altitude", "f8"), ("position_covariance", "f8", 9),
        ("position_covariance_type", "u1")])
    return layout.encode(n, **_stamps(t_ns), status=status, service=1, latitude=lat_deg,
                         longitude=lon_deg, altitude=alt_m, position_covariance=cov,
                         position_covariance_type=cov_type)


def enu_pose(sol, origin_rad):
    """Local ENU position (n, 3) m about ``origin_rad`` (lat, lon, alt) and the attitude as a
    quaternion [w, x, y, z] rotating body FLU to ENU (REP 103/105), of a NavSolution."""
    from imuflow.ins.attitude import quat_multiply
    from imuflow.ins.earth import lla_to_ned

    ned = lla_to_ned(sol.lat_rad, sol.lon_rad, sol.alt_m, *origin_rad)
    enu = np.column_stack([ned[:, 1], ned[:, 0], -ned[:, 2]])
    q = quat_multiply(quat_multiply(_Q_ENU_NED, sol.quat), _Q_FRD_FLU)
    return enu, q


def odometry_cdr(sol, std, origin_rad, frame_id: str = "map", child_frame_id: str = "base_link"):
    """CDR ``nav_msgs/msg/Odometry`` of navigation rows (REP 105: pose in the local ENU frame
    ``frame_id`` about ``origin_rad``, twist in the body FLU frame ``child_frame_id``).

    Parameters
    ----------
    sol : NavSolution (n rows, finite positions)
    std : (n, 15) or None
        The filter's 1-sigma error states (NavState ``std``: NED position m, velocity m/s,
        attitude rad, ...). The pose covariance takes position and attitude (NED -> ENU), the
        twist covariance the velocity rotated into the body (C_b = R^T C_n R). Without ``std``
        (truth, a reference) every variance is not provided (-1 on the diagonal). The
        angular rate is not part of a navigation state: zero, its variances -1.
    """
    from imuflow.ins.attitude import quat_to_dcm

    n = len(sol)
    enu, q = enu_pose(sol, origin_rad)
    r_nb = quat_to_dcm(sol.quat).reshape(n, 3, 3)              # body FRD -> NED
    flip = np.array([1.0, -1.0, -1.0])
    vel_frd = np.einsum("nji,nj->ni", r_nb, sol.vel_ned)
    pose_cov = np.zeros((n, 6, 6))
    twist_cov = np.zeros((n, 6, 6))
    i3 = np.arange(3)
    if std is None:
        pose_cov[:, np.arange(6), np.arange(6)] = _NOT_PROVIDED
        twist_cov[:, i3, i3] = _NOT_PROVIDED
    else:
        var = np.asarray(std, dtype=np.float64)[:, :9] ** 2
        pose_cov[:, i3, i3] = var[:, [1, 0, 2]]                # n, e, d -> e, n, u
        pose_cov[:, i3 + 3, i3 + 3] = var[:, [7, 6, 8]]
        c_n = np.zeros((n, 3, 3))
        c_n[:, i3, i3] = var[:, 3:6]
        c_b = np.einsum("nji,njk,nkl->nil", r_nb, c_n, r_nb)
        twist_cov[:, :3, :3] = c_b * flip[:, None] * flip[None, :]
    twist_cov[:, i3 + 3, i3 + 3] = _NOT_PROVIDED
    layout = CdrLayout(_header(frame_id) + [
        ("child_frame_id", "string", child_frame_id), ("position", "f8", 3),
        ("orientation", "f8", 4), ("pose_covariance", "f8", 36), ("linear", "f8", 3),
        ("angular", "f8", 3), ("twist_covariance", "f8", 36)])
    return layout.encode(n, **_stamps(sol.t_ns), position=enu, orientation=q[:, [1, 2, 3, 0]],
                         pose_covariance=pose_cov.reshape(n, 36), linear=vel_frd * flip,
                         angular=0.0, twist_covariance=twist_cov.reshape(n, 36))

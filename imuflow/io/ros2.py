"""ROS 2 ``sensor_msgs/msg/Imu``, ``sensor_msgs/msg/NavSatFix``,
``sensor_msgs/msg/MagneticField`` and the receiver's ``fix_velocity``
(``geometry_msgs/msg/TwistWithCovarianceStamped``) in MCAP, without ROS.

Read on replay (a ROS 2 bag recorded with the MCAP storage plugin) and written by
``imuflow export ros2`` so that ROS 2 tools and Foxglove plot imuflow recordings.

Frames: ROS body frames follow REP 103 (x forward, y left, z up: FLU); imuflow's body frame is
FRD. FLU -> FRD is ``(x, y, z) -> (x, -y, -z)`` for angular rate, specific force and magnetic
field (``MagneticField.magnetic_field`` is in tesla), and the same map back. ROS
``NavSatFix.altitude`` is above the WGS-84 ellipsoid, as imuflow's ``alt_m``. Position covariance (m^2, ENU diagonal) <-> accuracies: ``h_acc = sqrt((c_ee +
c_nn) / 2)``, ``v_acc = sqrt(c_uu)``.

A receiver's velocity (``fix_velocity``, as the ``ublox_gps`` driver publishes it beside
``fix``) is in the local ENU frame by REP 103/105 (x east, y north, z up); a bag whose
``frame_id`` names NED (``ned``, ``*_ned``) is read as NED, and ``frame`` can say either.
ENU -> NED is ``(e, n, u) -> (n, e, -u)``. Its covariance (6 x 6, row-major, linear block
first; all zero when unknown, REP 145's convention, or -1 in the first element) gives the
speed accuracy ``s_acc = sqrt((c_xx + c_yy) / 2)``. :class:`FixVelocity` attaches each
velocity to the fix of the nearest stamp within :data:`VELOCITY_MAX_GAP_NS`.
"""

from __future__ import annotations

import re
from collections import deque

import numpy as np

# ROS 2 message definitions as ros2 bag writes them: the message's fields, then each type it
# uses after a line of 80 '=' (the concatenated .msg format of mcap-ros2 and rosbag2)
_SEP = "=" * 80
_HEADER = f"""{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""
_VECTOR3 = f"""{_SEP}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z"""

IMU_MSGDEF = f"""std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
{_HEADER}
{_SEP}
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
{_VECTOR3}"""

NAVSATFIX_MSGDEF = f"""std_msgs/Header header
sensor_msgs/NavSatStatus status
float64 latitude
float64 longitude
float64 altitude
float64[9] position_covariance
uint8 position_covariance_type
{_HEADER}
{_SEP}
MSG: sensor_msgs/NavSatStatus
int8 status
uint16 service"""

MAGNETIC_FIELD_MSGDEF = f"""std_msgs/Header header
geometry_msgs/Vector3 magnetic_field
float64[9] magnetic_field_covariance
{_HEADER}
{_VECTOR3}"""

TWIST_COV_MSGDEF = f"""std_msgs/Header header
geometry_msgs/TwistWithCovariance twist
{_HEADER}
{_SEP}
MSG: geometry_msgs/TwistWithCovariance
geometry_msgs/Twist twist
float64[36] covariance
{_SEP}
MSG: geometry_msgs/Twist
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
{_VECTOR3}"""

IMU_TYPE = "sensor_msgs/msg/Imu"
MAGNETIC_FIELD_TYPE = "sensor_msgs/msg/MagneticField"
NAVSATFIX_TYPE = "sensor_msgs/msg/NavSatFix"
TWIST_COV_TYPE = "geometry_msgs/msg/TwistWithCovarianceStamped"
VELOCITY_FRAMES = ("auto", "enu", "ned")
VELOCITY_MAX_GAP_NS = 50_000_000
"""A velocity belongs to a fix whose stamp is within this (ns): ublox_gps stamps both from one
navigation solution; the next solution of a 10 Hz receiver is 100 ms away."""
_NED_NAME = re.compile(r"(^|[^a-z])ned($|[^a-z])")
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


def mag_sample(msg) -> tuple[int, np.ndarray]:
    """(t_ns, field FRD T) of one decoded ``sensor_msgs/msg/MagneticField``."""
    try:
        m = msg.magnetic_field
        return stamp_ns(msg.header), np.array([m.x, m.y, m.z], dtype=np.float64) * FLU_TO_FRD
    except AttributeError as e:
        raise RosDecodeError(f"{MAGNETIC_FIELD_TYPE} without a needed field: {e}") from None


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


def velocity_frame(frame_id: str, frame: str = "auto") -> str:
    """``"enu"`` or ``"ned"``: ``frame`` unless ``"auto"``, then NED where ``frame_id`` names
    it (``ned``, ``gps_ned``), else ENU (REP 103/105)."""
    if frame not in VELOCITY_FRAMES:
        raise ValueError(f"velocity frame must be one of {', '.join(VELOCITY_FRAMES)}, got {frame!r}")
    if frame != "auto":
        return frame
    return "ned" if _NED_NAME.search(frame_id.lower()) else "enu"


def velocity_sample(msg, frame: str = "auto") -> tuple[int, np.ndarray, float, str]:
    """(t_ns, NED velocity (3,) m/s, 1-sigma horizontal speed accuracy m/s or NaN, the frame
    read) of one decoded ``geometry_msgs/msg/TwistWithCovarianceStamped``."""
    try:
        t = stamp_ns(msg.header)
        which = velocity_frame(str(msg.header.frame_id), frame)
        v = msg.twist.twist.linear
        x, y, z = float(v.x), float(v.y), float(v.z)
        cov = list(msg.twist.covariance)
    except AttributeError as e:
        raise RosDecodeError(f"{TWIST_COV_TYPE} without a needed field: {e}") from None
    vel = np.array([y, x, -z] if which == "enu" else [x, y, z])
    known = len(cov) == 36 and cov[0] != -1.0 and (cov[0] > 0 or cov[7] > 0)
    s_acc = float(np.sqrt((cov[0] + cov[7]) / 2)) if known else float("nan")
    return t, vel, s_acc, which


class FixVelocity:
    """Attaches receiver velocities to fixes by stamp, in a stream where either may come first.

    :meth:`fix` and :meth:`velocity` take them as they are read and return the fixes now
    complete, in stamp order: a fix is complete once a velocity at or after its stamp has
    arrived (the nearest within ``max_gap_ns`` is attached: ``vel_ned`` and ``s_acc_mps``),
    or once fixes ``hold_ns`` newer have come without one (sent without a velocity);
    :meth:`flush` returns the rest at the end.

    Attributes
    ----------
    attached, without : int
        Fixes sent with a velocity, and without one.
    """

    def __init__(self, max_gap_ns: int = VELOCITY_MAX_GAP_NS, hold_ns: int = 1_000_000_000):
        self.max_gap_ns, self.hold_ns = int(max_gap_ns), int(hold_ns)
        self._held: deque = deque()       # fix tables of one row, in arrival order
        self._vel: deque = deque()        # (t_ns, vel (3,), s_acc), in arrival order
        self._newest_vel: int | None = None
        self._newest_fix: int | None = None
        self.attached = self.without = 0

    def fix(self, table: dict) -> list[dict]:
        t = int(table["t_ns"][0])
        self._newest_fix = t if self._newest_fix is None else max(self._newest_fix, t)
        self._held.append(table)
        return self._release()

    def velocity(self, t_ns: int, vel_ned: np.ndarray, s_acc: float) -> list[dict]:
        self._newest_vel = t_ns if self._newest_vel is None else max(self._newest_vel, t_ns)
        self._vel.append((int(t_ns), vel_ned, s_acc))
        return self._release()

    def flush(self) -> list[dict]:
        out = self._release(final=True)
        self._vel.clear()
        return out

    def _release(self, final: bool = False) -> list[dict]:
        out = []
        while self._held:
            f = self._held[0]
            t = int(f["t_ns"][0])
            seen = self._newest_vel is not None and self._newest_vel >= t
            if not (seen or final or self._newest_fix - t > self.hold_ns):
                break
            self._held.popleft()
            out.append(self._attach(f, t))
        # velocities older than every fix still to come can go
        oldest = int(self._held[0]["t_ns"][0]) if self._held else self._newest_fix
        while len(self._vel) > 1 and oldest is not None and \
                self._vel[0][0] < oldest - self.max_gap_ns:
            self._vel.popleft()
        return out

    def _attach(self, f: dict, t: int) -> dict:
        best = min(self._vel, key=lambda v: abs(v[0] - t), default=None)
        if best is None or abs(best[0] - t) > self.max_gap_ns:
            self.without += 1
            return f
        self.attached += 1
        return dict(f, vel_ned=np.asarray(best[1], dtype=np.float64).reshape(1, 3),
                    s_acc_mps=np.array([best[2]]))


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


def velocity_messages(t_ns, vel_ned, s_acc=None, frame_id: str = "gps"):
    """Yield ROS ``TwistWithCovarianceStamped`` message dicts (ENU) of NED velocities (n, 3)
    m/s, with the speed accuracy (n,) m/s as the horizontal variances (zero: unknown)."""
    v = np.asarray(vel_ned, dtype=np.float64).reshape(-1, 3)
    for i in range(len(t_ns)):
        var = float(s_acc[i]) ** 2 if s_acc is not None and np.isfinite(s_acc[i]) else 0.0
        cov = [0.0] * 36
        cov[0] = cov[7] = var
        yield {"header": {"stamp": _stamp(int(t_ns[i])), "frame_id": frame_id},
               "twist": {"twist": {"linear": {"x": v[i, 1], "y": v[i, 0], "z": -v[i, 2]},
                                   "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
                         "covariance": cov}}

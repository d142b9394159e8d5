"""Vectorised CDR (imuflow/io/cdr.py and the layouts of imuflow/io/ros2_out.py): byte for byte
what rosbags' own serialiser writes for the same messages."""

import numpy as np

from imuflow.io import ros2_out
from imuflow.io.cdr import CdrLayout

from bag_helpers import fix_msg, imu_msg, typestore


def test_imu_messages_equal_rosbags_serialisation():
    ts = typestore()
    rng = np.random.default_rng(1)
    t = np.array([0, 1_500_000_001, 1_700_000_000_123_456_789])
    gyro_frd, accel_frd = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    ours = ros2_out.imu_cdr(t, gyro_frd, accel_frd, "imu_link")
    for i in range(3):
        ref = imu_msg(ts, t[i], gyro_frd[i] * [1, -1, -1], accel_frd[i] * [1, -1, -1], "imu_link")
        ref.orientation_covariance[0] = -1.0
        assert ours[i] == bytes(ts.serialize_cdr(ref, "sensor_msgs/msg/Imu"))


def test_navsatfix_messages_equal_rosbags_serialisation():
    ts = typestore()
    t = np.array([3_000_000_000, 4_000_000_000])
    ours = ros2_out.navsat_cdr(t, [40.0, 41.0], [120.0, 121.0], [5.0, 6.0], [2.0, 2.0], [3.0, 3.0],
                           [3, 3], "gps")
    for i in range(2):
        ref = fix_msg(ts, t[i], [40.0, 41.0][i], [120.0, 121.0][i], [5.0, 6.0][i])
        assert ours[i] == bytes(ts.serialize_cdr(ref, "sensor_msgs/msg/NavSatFix"))


def test_alignment_after_a_string_of_any_length():
    # a uint8 then a double after strings of 0..8 characters: the double aligned to 8
    ts = typestore()
    for frame in ("", "a", "ab", "abc", "abcd", "abcdefg", "abcdefgh"):
        layout = CdrLayout([("sec", "i4"), ("nanosec", "u4"), ("frame_id", "string", frame),
                            ("status", "i1"), ("service", "u2"), ("latitude", "f8"),
                            ("longitude", "f8"), ("altitude", "f8"),
                            ("position_covariance", "f8", 9), ("position_covariance_type", "u1")])
        data = layout.encode(1, sec=1, nanosec=2, status=0, service=1, latitude=1.5,
                             longitude=2.5, altitude=3.5, position_covariance=np.arange(9.0),
                             position_covariance_type=1)[0]
        msg = ts.deserialize_cdr(data, "sensor_msgs/msg/NavSatFix")
        assert msg.header.frame_id == frame and msg.latitude == 1.5 and msg.altitude == 3.5
        assert msg.position_covariance.tolist() == list(range(9))

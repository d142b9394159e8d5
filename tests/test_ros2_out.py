"""ROS 2 messages written (imuflow/io/ros2_out.py): FRD/NED to FLU/ENU (REP 103, 105) against scipy's
rotations, covariances from the data, stamps that cannot go negative."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imuflow.ins.strapdown import NavSolution
from imuflow.io import ros2_out

from bag_helpers import typestore

P_ENU_NED = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
S_FLU_FRD = np.diag([1.0, -1, -1])


def nav(n=4, seed=2):
    rng = np.random.default_rng(seed)
    eul = rng.uniform(-1, 1, (n, 3)) * [3.0, 0.5, 0.5]              # yaw, pitch, roll
    rot = Rotation.from_euler("ZYX", eul)                              # body FRD -> NED
    q_xyzw = rot.as_quat()
    q = np.column_stack([q_xyzw[:, 3], q_xyzw[:, :3]])
    lat0, lon0 = np.radians(40.0), np.radians(120.0)
    sol = NavSolution(np.arange(n) * 100_000_000 + 10**9, lat0 + np.arange(n) * 1e-6,
                      np.full(n, lon0), np.full(n, 50.0), rng.normal(0, 20, (n, 3)), q)
    std = np.abs(rng.normal(0, 1, (n, 15))) + 0.1
    return sol, std, rot, (lat0, lon0, 50.0)


def test_odometry_pose_and_twist_follow_rep_103_and_105():
    sol, std, rot, origin = nav()
    ts = typestore()
    msgs = [ts.deserialize_cdr(m, "nav_msgs/msg/Odometry")
            for m in ros2_out.odometry_cdr(sol, std, origin)]
    a = 6378137.0
    e2 = 6.69437999014e-3
    lat = origin[0]
    meridian = a * (1 - e2) / (1 - e2 * np.sin(lat) ** 2) ** 1.5
    for i, m in enumerate(msgs):
        q = m.pose.pose.orientation
        r_enu_flu = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
        r_nb = rot[i].as_matrix()
        np.testing.assert_allclose(r_enu_flu, P_ENU_NED @ r_nb @ S_FLU_FRD, atol=1e-12)
        # north offset of i micro-radians of latitude: the meridian arc (a cm-level check)
        assert abs(m.pose.pose.position.y - (meridian + 50.0) * i * 1e-6) < 1e-3
        assert abs(m.pose.pose.position.x) < 1e-6
        v = m.twist.twist.linear
        np.testing.assert_allclose([v.x, v.y, v.z], S_FLU_FRD @ r_nb.T @ sol.vel_ned[i], atol=1e-9)
        pose_cov = m.pose.covariance.reshape(6, 6)
        np.testing.assert_allclose(np.diag(pose_cov)[:3], std[i, [1, 0, 2]] ** 2)
        np.testing.assert_allclose(np.diag(pose_cov)[3:], std[i, [7, 6, 8]] ** 2)
        c_ned = np.diag(std[i, 3:6] ** 2)
        twist_cov = m.twist.covariance.reshape(6, 6)
        np.testing.assert_allclose(twist_cov[:3, :3],
                                   S_FLU_FRD @ r_nb.T @ c_ned @ r_nb @ S_FLU_FRD, atol=1e-12)
        assert np.all(np.diag(twist_cov)[3:] == -1.0)          # angular rate: not provided
        assert m.header.frame_id == "map" and m.child_frame_id == "base_link"


def test_without_a_filter_covariance_the_pose_says_not_provided():
    sol, _, _, origin = nav(1)
    m = typestore().deserialize_cdr(ros2_out.odometry_cdr(sol, None, origin)[0], "nav_msgs/msg/Odometry")
    assert np.all(np.diag(m.pose.covariance.reshape(6, 6)) == -1.0)


def test_imu_covariance_is_the_given_variances_on_the_diagonal():
    ts = typestore()
    var_g, var_a = np.array([1e-6, 2e-6, 3e-6]), np.array([1e-4, 2e-4, 3e-4])
    m = ts.deserialize_cdr(ros2_out.imu_cdr([5], np.zeros((1, 3)), np.zeros((1, 3)), "imu",
                                        var_g, var_a)[0], "sensor_msgs/msg/Imu")
    np.testing.assert_array_equal(m.angular_velocity_covariance, np.diag(var_g).ravel())
    np.testing.assert_array_equal(m.linear_acceleration_covariance, np.diag(var_a).ravel())
    assert m.orientation_covariance[0] == -1.0


def test_a_negative_stamp_is_refused_not_wrapped():
    with pytest.raises(ValueError, match="drop the times outside first"):
        ros2_out.imu_cdr([-1], np.zeros((1, 3)), np.zeros((1, 3)))

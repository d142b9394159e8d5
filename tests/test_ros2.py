"""imuflow.io.ros2: a receiver's fix_velocity (geometry_msgs/msg/TwistWithCovarianceStamped)
read as NED from ENU (REP 103/105) or from a frame named NED, its speed accuracy, and its
pairing with the fixes by stamp whichever comes first. Messages are built as the decoder
gives them (attribute access) and written and read back with mcap-ros2 for the message
definition."""

from types import SimpleNamespace as NS

import numpy as np
import pytest

from imuflow.io import ros2


def twist(t_ns, x, y, z, frame_id="gps", cov=None):
    return NS(header=NS(stamp=NS(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=frame_id),
              twist=NS(twist=NS(linear=NS(x=x, y=y, z=z), angular=NS(x=0, y=0, z=0)),
                       covariance=cov if cov is not None else [0.0] * 36))


def fix(t_ns):
    return {"t_ns": np.array([t_ns]), "lat_deg": np.array([40.0]), "lon_deg": np.array([120.0]),
            "alt_m": np.array([10.0]), "sensor_id": "/ublox/fix"}


def test_an_enu_velocity_becomes_ned_and_its_covariance_the_speed_accuracy():
    cov = [0.0] * 36
    cov[0], cov[7], cov[14] = 0.04, 0.09, 0.25          # east, north, up variances, m^2/s^2
    t, vel, s_acc, frame = ros2.velocity_sample(twist(5 * 10**9 + 7, 4.0, 3.0, 1.0, cov=cov))
    # ENU (east 4, north 3, up 1) is NED (north 3, east 4, down -1)
    assert t == 5 * 10**9 + 7 and frame == "enu"
    np.testing.assert_array_equal(vel, [3.0, 4.0, -1.0])
    assert s_acc == pytest.approx(np.sqrt((0.04 + 0.09) / 2))


def test_a_frame_named_ned_is_read_as_ned_and_an_unknown_covariance_gives_no_accuracy():
    for frame_id in ("ned", "gps_ned", "NED_frame"):
        _, vel, s_acc, frame = ros2.velocity_sample(twist(0, 3.0, 4.0, -1.0, frame_id))
        assert frame == "ned" and vel.tolist() == [3.0, 4.0, -1.0] and np.isnan(s_acc)
    assert ros2.velocity_frame("gps_link") == "enu" and ros2.velocity_frame("planned") == "enu"
    assert ros2.velocity_frame("ned", "enu") == "enu"                # the user's word wins
    unknown = [-1.0] + [0.0] * 35
    assert np.isnan(ros2.velocity_sample(twist(0, 1, 1, 1, cov=unknown))[2])


def test_velocities_are_attached_to_their_fixes_in_stamp_order_whichever_comes_first():
    pair = ros2.FixVelocity()
    out = []
    out += pair.velocity(1_000_000_000, np.array([1.0, 0, 0]), 0.1)   # before its fix
    out += pair.fix(fix(1_000_000_000))
    out += pair.fix(fix(1_200_000_000))                               # its velocity comes after
    out += pair.fix(fix(1_400_000_000))                               # none within 50 ms
    out += pair.velocity(1_210_000_000, np.array([2.0, 0, 0]), 0.2)
    out += pair.velocity(1_600_000_000, np.array([3.0, 0, 0]), 0.3)
    out += pair.flush()
    assert [int(f["t_ns"][0]) for f in out] == [1_000_000_000, 1_200_000_000, 1_400_000_000]
    np.testing.assert_array_equal(out[0]["vel_ned"], [[1.0, 0, 0]])
    np.testing.assert_array_equal(out[1]["vel_ned"], [[2.0, 0, 0]])
    assert out[1]["s_acc_mps"].tolist() == [0.2] and "vel_ned" not in out[2]
    assert pair.attached == 2 and pair.without == 1


def test_a_fix_waits_no_longer_than_the_hold_for_a_velocity_that_never_comes():
    pair = ros2.FixVelocity(hold_ns=1_000_000_000)
    assert pair.fix(fix(0)) == []
    assert pair.fix(fix(500_000_000)) == []
    (late,) = pair.fix(fix(1_100_000_000))           # 1.1 s newer: the first goes without
    assert int(late["t_ns"][0]) == 0 and "vel_ned" not in late


def test_the_velocity_message_definition_round_trips_through_mcap_ros2(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2.writer import Writer

    vel = np.array([[3.0, 4.0, -1.0], [0.5, -0.25, 0.125]])
    path = tmp_path / "v.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        sch = w.register_msgdef(ros2.TWIST_COV_TYPE, ros2.TWIST_COV_MSGDEF)
        for i, m in enumerate(ros2.velocity_messages([10, 20], vel, np.array([0.3, np.nan]))):
            w.write_message("/fix_velocity", sch, m, log_time=i, publish_time=i)
        w.finish()
    with open(path, "rb") as f:
        got = [ros2.velocity_sample(m) for _, _, _, m in
               make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    np.testing.assert_array_equal([g[1] for g in got], vel)
    assert got[0][2] == pytest.approx(0.3) and np.isnan(got[1][2])

"""The message adapters (imuflow/msg): library values to wire bytes and back, checked with the
protobuf library itself; the flags are the schema's."""

import numpy as np

from imuflow.imu import ImuSamples
from imuflow.ins.strapdown import NavSolution
from imuflow.msg import gnss as gnss_msg
from imuflow.msg import imu as imu_msg
from imuflow.msg import nav as nav_msg
from imuflow.msg.codec import Header, codec
from imuflow.msg.flags import NavFlag, SampleFlag
from imuflow.v1 import gnss_pb2, imu_pb2, nav_pb2


def test_flags_are_the_schemas_enums():
    assert int(SampleFlag.CLIPPED) == imu_pb2.SAMPLE_CLIPPED
    assert int(SampleFlag.AFTER_GAP) == imu_pb2.SAMPLE_AFTER_GAP
    assert int(NavFlag.GNSS_OUTAGE) == nav_pb2.NAV_GNSS_OUTAGE


def test_imu_samples_survive_the_wire():
    rng = np.random.default_rng(0)
    t = np.arange(7, dtype=np.int64) * 5_000_000
    s = ImuSamples(t, rng.normal(size=(7, 3)), rng.normal(size=(7, 3)), 200.0, "mav:1", "FRD",
                   arrival_ns=t + 9, flags=np.arange(7, dtype=np.uint32))
    fields, arrays = imu_msg.message_parts(s)
    data = codec("ImuBatch").encode(Header(seq=1), fields, arrays)
    ref = imu_pb2.ImuBatch.FromString(data)
    assert ref.sensor_id == "mav:1" and ref.nominal_rate_hz == 200.0 and list(ref.gyro_z) == s.gyro[:, 2].tolist()
    back = imu_msg.samples_from_message(codec("ImuBatch").decode(data))
    for name in ("t_ns", "gyro", "accel", "arrival_ns", "flags"):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name))
    assert back.temperature_c is None and back.rate_hz == 200.0


def test_a_fix_table_without_velocity_or_accuracy_stays_without():
    fixes = {"t_ns": np.array([1, 2], np.int64), "lat_deg": np.array([40.0, 40.1]),
             "lon_deg": np.array([120.0, 120.1]), "alt_m": np.array([5.0, 6.0]), "sensor_id": "gps",
             "fallback": True}
    fields, arrays = gnss_msg.message_parts(fixes)
    ref = gnss_pb2.GnssFix.FromString(codec("GnssFix").encode(Header(), fields, arrays))
    assert ref.fallback and ref.sensor_id == "gps" and not ref.vel_n and not ref.h_acc_m
    back = gnss_msg.fixes_from_message(codec("GnssFix").decode(ref.SerializeToString()))
    assert "vel_ned" not in back and "h_acc_m" not in back
    np.testing.assert_array_equal(back["lat_deg"], fixes["lat_deg"])
    assert gnss_msg.message_parts({**fixes, "t_ns": fixes["t_ns"][:0]})[1] is None


def test_a_fix_table_states_its_height_datum_and_never_msl_as_ellipsoidal():
    from imuflow.v1 import common_pb2

    fixes = {"t_ns": np.array([1, 2], np.int64), "lat_deg": np.array([40.0, 40.1]),
             "lon_deg": np.array([120.0, 120.1]), "alt_m": np.array([620.0, 601.0]),
             "alt_msl_m": np.array([600.0, 601.0]), "alt_ellipsoid_m": np.array([620.0, np.nan])}
    fields, arrays = gnss_msg.message_parts(fixes)
    ref = gnss_pb2.GnssFix.FromString(codec("GnssFix").encode(Header(), fields, arrays))
    assert ref.alt_datum == common_pb2.ALT_MSL and list(ref.alt_m) == [600.0, 601.0]
    assert ref.geoid_height_m[0] == 20.0 and np.isnan(ref.geoid_height_m[1])
    back = gnss_msg.fixes_from_message(codec("GnssFix").decode(ref.SerializeToString()))
    assert back["alt_datum"] == "msl" and back["geoid_height_m"][0] == 20.0
    # the table from the message makes the same message again
    assert gnss_msg.message_parts(back)[0]["alt_datum"] == common_pb2.ALT_MSL
    # every fix ellipsoidal: the ellipsoid, the default (not written)
    ell = dict(fixes, alt_ellipsoid_m=np.array([620.0, 621.0]))
    fields, arrays = gnss_msg.message_parts(ell)
    assert "alt_datum" not in fields and arrays["alt_m"].tolist() == [620.0, 621.0]


def test_navigation_rows_state_their_height_datum():
    n = 2
    sol = NavSolution(np.arange(n, dtype=np.int64), np.zeros(n), np.zeros(n), np.full(n, 600.0),
                      np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1)), alt_datum="msl")
    data = codec("NavState").encode(Header(), nav_msg.nav_fields(sol, "estimate"), nav_msg.nav_arrays(sol))
    msg = codec("NavState").decode(data)
    assert nav_msg.datum_of(msg) == "msl"
    assert nav_msg.solution_from_arrays(msg.arrays, nav_msg.datum_of(msg)).alt_datum == "msl"
    plain = codec("NavState").decode(codec("NavState").encode(Header(), {"kind": "truth"},
                                                              nav_msg.nav_arrays(sol)))
    assert nav_msg.datum_of(plain) == "ellipsoid"


def test_the_autopilots_position_estimate_travels_above_mean_sea_level_without_attitude():
    """A MAVLink GLOBAL_POSITION_INT batch (MSL altitude, velocity, no attitude) and a
    SIMSTATE batch (attitude, no height): each NavState carries what its message gave and
    states the datum of the height it carries."""
    from imuflow.v1 import common_pb2

    n, nan = 2, np.full(2, np.nan)
    gpi = {"t_ns": np.array([1, 2], np.int64), "quat": np.full((n, 4), np.nan),
           "lat_deg": np.array([-35.1, -35.2]), "lon_deg": np.array([149.1, 149.2]),
           "alt_m": nan, "alt_msl_m": np.array([584.0, 585.0]),
           "vel_ned": np.array([[1.0, 2.0, -0.5], [1.5, 2.5, 0.0]])}
    fields, arrays = nav_msg.reference_parts(gpi, "reference")
    ref = nav_pb2.NavState.FromString(codec("NavState").encode(Header(), fields, arrays))
    assert ref.kind == "reference" and ref.alt_datum == common_pb2.ALT_MSL
    assert list(ref.alt_m) == [584.0, 585.0] and list(ref.vel_d) == [-0.5, 0.0] and not ref.quat_w
    msg = codec("NavState").decode(ref.SerializeToString())
    sol = nav_msg.solution_from_arrays(msg.arrays, nav_msg.datum_of(msg))
    assert sol.alt_datum == "msl" and np.isnan(sol.quat).all()

    sim = {"t_ns": gpi["t_ns"], "quat": np.tile([1.0, 0, 0, 0], (n, 1)), "lat_deg": gpi["lat_deg"],
           "lon_deg": gpi["lon_deg"], "alt_m": nan, "alt_msl_m": nan, "vel_ned": np.full((n, 3), np.nan)}
    fields, arrays = nav_msg.reference_parts(sim, "truth")
    assert fields == {"kind": "truth"} and "vel_n" not in arrays
    msg = codec("NavState").decode(codec("NavState").encode(Header(), fields, arrays))
    sol = nav_msg.solution_from_arrays(msg.arrays, nav_msg.datum_of(msg))
    assert np.isnan(sol.alt_m).all() and np.isnan(sol.vel_ned).all() and sol.quat[0, 0] == 1.0


def test_navigation_rows_travel_in_degrees():
    n = 3
    sol = NavSolution(np.arange(n, dtype=np.int64), np.radians([40.0, 40.5, 41.0]),
                      np.radians([120.0] * n), np.full(n, 100.0), np.ones((n, 3)),
                      np.tile([1.0, 0, 0, 0], (n, 1)), np.full((n, 3), 1e-4), np.zeros((n, 3)))
    std = np.arange(n * 15, dtype=float).reshape(n, 15)
    arrays = nav_msg.nav_arrays(sol, std, np.array([0, 1, 0], np.uint32))
    ref = nav_pb2.NavState.FromString(codec("NavState").encode(Header(), {"kind": "estimate"}, arrays))
    np.testing.assert_allclose(ref.lat_deg, [40.0, 40.5, 41.0])
    msg = codec("NavState").decode(ref.SerializeToString())
    back = nav_msg.solution_from_arrays(msg.arrays)
    np.testing.assert_allclose(back.lat_rad, sol.lat_rad, rtol=1e-15)
    np.testing.assert_array_equal(nav_msg.std_from_arrays(msg.arrays, n), std)
    np.testing.assert_array_equal(back.gyro_bias, sol.gyro_bias)


def test_magnetometer_samples_survive_the_wire():
    from imuflow.imu import MagSamples
    from imuflow.msg import mag as mag_msg
    from imuflow.v1 import mag_pb2

    t = np.arange(4, dtype=np.int64) * 10_000_000
    s = MagSamples(t, np.array([[2e-5, 1e-6, 4e-5]] * 4), 100.0, "mag0")
    fields, arrays = mag_msg.message_parts(s)
    data = codec("MagBatch").encode(Header(), fields, arrays)
    ref = mag_pb2.MagBatch.FromString(data)
    assert list(ref.mag_z) == [4e-5] * 4 and ref.sensor_id == "mag0"
    back = mag_msg.samples_from_message(codec("MagBatch").decode(data))
    np.testing.assert_array_equal(back.field, s.field)
    assert back.rate_hz == 100.0 and back.flags is None

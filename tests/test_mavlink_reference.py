"""imuflow.io.mavlink.reference: ATTITUDE, ATTITUDE_QUATERNION, AHRS2, SIMSTATE and
GLOBAL_POSITION_INT streams.

References: scipy.spatial.transform.Rotation for the attitude forms, the simulator truth of
the real SITL log, and pymavlink's own reading of that log's GLOBAL_POSITION_INT.
"""

from __future__ import annotations

import numpy as np
import pytest
from mavlink_helpers import TLOG, Sender, mavutil, needs_tlog, tlog_batches  # noqa: F401
from scipy.spatial.transform import Rotation

from imuflow.ins import attitude
from imuflow.io import mavlink as mv


@needs_tlog
def test_reference_quaternion_matches_scipy(tlog_batches):
    _, _, b = tlog_batches
    ref = b["ref_attitude"]
    e = ref["euler"]
    q_sp = Rotation.from_euler("ZYX", e[:, ::-1]).as_quat()  # scalar last, body -> NED
    q = ref["quat"]
    q_sp_wxyz = np.column_stack([q_sp[:, 3], q_sp[:, :3]])
    sign = np.sign(np.sum(q * q_sp_wxyz, axis=1))[:, None]
    np.testing.assert_allclose(q, sign * q_sp_wxyz, atol=1e-12)
    np.testing.assert_allclose(attitude.quat_to_euler(q), e, atol=1e-9)


@needs_tlog
def test_tlog_simstate_truth_position(tlog_batches):
    _, _, b = tlog_batches
    assert abs(b["ref_simstate"]["lat_deg"][0] - (-35.363)) < 1e-3


def test_quaternion_from_euler_keeps_the_half_angle_sign():
    # inverted flight near yaw = pi: the half-angle product has w < 0; the stream keeps it, as
    # scipy's non-canonical quaternion of the same angles does
    dec = mv.MavlinkDecoder()
    snd = Sender()
    euler = np.array([[3.0, -1.0, 3.0], [0.1, 0.2, -0.3]])
    for k, (r, p, y) in enumerate(euler):
        dec.feed_bytes(snd.pack(snd.mav.attitude_encode(1000 + 100 * k, r, p, y, 0.1, 0.2, 0.3)),
                       arrival_ns=0)
    b = dec.drain(final=True)["ref_attitude"]
    e32 = euler.astype(np.float32).astype(np.float64)        # the message carries float32
    ref = Rotation.from_euler("ZYX", e32[:, ::-1]).as_quat(canonical=False, scalar_first=True)
    np.testing.assert_allclose(b["quat"], ref, atol=1e-15)
    assert b["quat"][0, 0] < 0
    np.testing.assert_array_equal(b["euler"], e32)
    np.testing.assert_allclose(b["gyro"][0], [0.1, 0.2, 0.3], rtol=1e-7)


def test_attitude_quaternion_is_normalised_and_a_zero_one_dropped():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    q = np.array([-0.5, 1.0, 2.0, -1.5])                     # not unit, w < 0
    dec.feed_bytes(snd.pack(snd.mav.attitude_quaternion_encode(1000, *q, 0, 0, 0, [0, 0, 0, 0])),
                   arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.attitude_quaternion_encode(1100, 0, 0, 0, 0, 0, 0, 0,
                                                               [0, 0, 0, 0])), arrival_ns=0)
    b = dec.drain(final=True)["ref_attitude_quaternion"]
    assert len(b["t_ns"]) == 1 and dec.counters["nan"] == 1
    np.testing.assert_allclose(b["quat"][0], q / np.linalg.norm(q), rtol=1e-15)   # sign kept
    ypr = Rotation.from_quat(q, scalar_first=True).as_euler("ZYX")
    np.testing.assert_allclose(b["euler"][0], ypr[::-1], atol=1e-12)


def test_ahrs2_without_position_has_nan_lat_lon():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    dec.feed_bytes(snd.pack(snd.mav.attitude_encode(5000, 0, 0, 0, 0, 0, 0)), arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.ahrs2_encode(0.1, 0.2, 0.3, 584.0, 0, 0)), arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.ahrs2_encode(0.1, 0.2, 0.3, 584.0, -353632620, 1491652370)),
                   arrival_ns=10_000_000)
    b = dec.drain(final=True)["ref_ahrs2"]
    assert np.isnan(b["lat_deg"][0]) and np.isnan(b["alt_msl_m"][0])  # lat, lng 0, 0: none
    assert b["lat_deg"][1] == pytest.approx(-35.363262)
    # AHRS2's altitude is above mean sea level: not a height above the ellipsoid
    assert b["alt_msl_m"][1] == pytest.approx(584.0) and np.isnan(b["alt_m"]).all()
    assert np.isnan(b["gyro"]).all() and np.isnan(b["accel"]).all()    # AHRS2 gives neither


def test_global_position_int_is_the_autopilots_position_estimate_and_still_a_fallback():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    # lat/lon 1e-7 deg, alt mm MSL, relative_alt mm, vx/vy/vz cm/s NED, hdg cdeg
    dec.feed_bytes(snd.pack(snd.mav.global_position_int_encode(2000, 0, 0, 0, 0, 0, 0, 0, 65535)),
                   arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.global_position_int_encode(
        2100, -353632620, 1491652370, 584120, 1200, 150, -230, 45, 27000)), arrival_ns=0)
    b = dec.drain(final=True)
    ref, info = b["ref_global_position_int"], dec.streams["ref_global_position_int"]
    assert info.kind == "reference" and "autopilot's position" in info.label and not info.truth
    assert np.isnan(ref["lat_deg"][0]) and np.isnan(ref["vel_ned"][0]).all()   # no estimate yet
    assert ref["lat_deg"][1] == pytest.approx(-35.363262, abs=1e-9)
    assert ref["lon_deg"][1] == pytest.approx(149.165237, abs=1e-9)
    assert ref["alt_msl_m"][1] == pytest.approx(584.12) and np.isnan(ref["alt_m"]).all()
    np.testing.assert_allclose(ref["vel_ned"][1], [1.50, -2.30, 0.45])
    assert ref["euler"][1, 2] == pytest.approx(np.radians(270.0) - 2 * np.pi)     # heading
    assert np.isnan(ref["quat"]).all() and np.isnan(ref["euler"][:, :2]).all()     # no attitude
    np.testing.assert_array_equal(ref["t_ns"], [2_000_000_000, 2_100_000_000])
    # without a receiver message the same message is also the labelled GNSS fallback
    assert len(b["gnss_fallback"]["t_ns"]) == 2


@needs_tlog
def test_tlog_global_position_int_matches_pymavlink(tlog_batches):
    m = mavutil.mavlink_connection(str(TLOG), dialect="ardupilotmega")
    rows = []
    while (msg := m.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        rows.append((msg.time_boot_ms, msg.lat, msg.lon, msg.vx))
    m.close()
    _, _, b = tlog_batches
    ref = b["ref_global_position_int"]
    ms, lat, lon, vx = (np.array(c) for c in zip(*rows))
    # one sample per message, in time order (the log repeats no time)
    order = np.argsort(ms, kind="stable")
    assert np.all(np.diff(ms[order]) > 0) and len(ref["t_ns"]) == len(rows) == 807
    np.testing.assert_allclose(ref["lat_deg"], lat[order] * 1e-7, atol=1e-12)
    np.testing.assert_allclose(ref["lon_deg"], lon[order] * 1e-7, atol=1e-12)
    np.testing.assert_allclose(ref["vel_ned"][:, 0], vx[order] * 1e-2, atol=1e-12)


"""imuflow.io.mavlink.imu: HIGHRES_IMU, SCALED_IMU/2/3 and RAW_IMU into SI imu streams.

References: pymavlink's reading of the real SITL log, the simulator's truth carried in that
log (SIMSTATE), and the unit definitions of the MAVLink common message set (mG, mrad/s, cdegC)
applied by hand to messages packed with pymavlink's encoder.
"""

from __future__ import annotations

import numpy as np
import pytest
from mavlink_helpers import Sender, first_message, needs_tlog, raw_imu, tlog_batches  # noqa: F401
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from imuflow import units
from imuflow.io import mavlink as mv

MG = 9.80665e-3   # m/s^2 per milli-g (standard gravity)


# ---------------------------------------------------------------------------- the real log
@needs_tlog
def test_tlog_imu_units_gravity_frd_against_simulator_truth(tlog_batches):
    _, _, b = tlog_batches
    imu0, imu1, sim = b["imu0"], b["imu1"], b["ref_simstate"]
    # at rest at the start: gravity about 9.8 m/s^2, pointing up in FRD (specific force -z)
    for imu in (imu0, imu1):
        norm = np.linalg.norm(imu["accel"][:5], axis=1)
        assert np.all(np.abs(norm - 9.8) < 0.15), norm
        assert np.all(imu["accel"][:5, 2] < -9.5)
    # the simulator's truth (SIMSTATE, already SI) agrees with the converted mG and mrad/s
    t_sim = sim["t_ns"][:5]
    j = np.searchsorted(imu0["t_ns"], t_sim).clip(0, len(imu0["t_ns"]) - 1)
    assert np.abs(imu0["accel"][j] - sim["accel"][:5]).max() < 0.1
    # the yaw rate (-0.23 rad/s) stands out of the sensor noise (about 0.01 rad/s)
    assert np.abs(imu0["gyro"][j] - sim["gyro"][:5])[:, 2].max() < 0.005
    assert np.abs(imu0["gyro"][j] - sim["gyro"][:5]).max() < 0.03


@needs_tlog
def test_tlog_raw_imu_equals_pymavlink_fields_times_documented_scale(tlog_batches):
    _, _, b = tlog_batches
    raw = first_message("RAW_IMU")
    imu0 = b["imu0"]
    # ArduPilot's GCS_MAVLink sends accel * 1000 / GRAVITY_MSS (9.80665) and gyro * 1000
    np.testing.assert_allclose(imu0["accel"][0], np.array([raw.xacc, raw.yacc, raw.zacc]) * MG,
                               rtol=1e-12)
    np.testing.assert_allclose(imu0["gyro"][0], np.array([raw.xgyro, raw.ygyro, raw.zgyro]) * 1e-3,
                               rtol=1e-12)
    assert imu0["t_ns"][0] == raw.time_usec * 1000
    assert imu0["arrival_ns"][0] == round(raw._timestamp * 1e6) * 1000


# ---------------------------------------------------------------------------- every IMU message
def test_every_imu_message_is_read_in_its_own_units_and_instance():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    dec.feed_bytes(snd.heartbeat(), arrival_ns=0)        # ArduPilot: RAW_IMU in mG, mrad/s
    acc_mg, gyr_mrad = (10, -20, -1000), (10, -20, 30)
    dec.feed_bytes(snd.pack(snd.mav.highres_imu_encode(
        1_000_000, 0.1, -0.2, -9.8, 0.01, -0.02, 0.03, 0, 0, 0, 0, 0, 0, 25.0, 0x3F, 1)),
        arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.scaled_imu3_encode(1000, *acc_mg, *gyr_mrad, 0, 0, 0, 2500)),
                   arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.raw_imu_encode(1_000_000, *acc_mg, *gyr_mrad, 0, 0, 0, 0, 0)),
                   arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.raw_imu_encode(1_010_000, *acc_mg, *gyr_mrad, 0, 0, 0, 1, 0)),
                   arrival_ns=0)                           # instance 1 is HIGHRES_IMU's
    b = dec.drain(final=True)
    np.testing.assert_allclose(b["imu1"]["accel"][0], [0.1, -0.2, -9.8], rtol=1e-7)  # float32
    np.testing.assert_allclose(b["imu1"]["gyro"][0], [0.01, -0.02, 0.03], rtol=1e-7)
    assert b["imu1"]["temperature_c"][0] == pytest.approx(25.0)
    for name in ("imu2", "imu0"):                        # SCALED_IMU3, RAW_IMU from ArduPilot
        np.testing.assert_allclose(b[name]["accel"][0], np.array(acc_mg) * MG, rtol=1e-15)
        np.testing.assert_allclose(b[name]["gyro"][0], np.array(gyr_mrad) * 1e-3, rtol=1e-15)
    assert b["imu2"]["temperature_c"][0] == pytest.approx(25.0)    # 2500 cdegC
    assert np.isnan(b["imu0"]["temperature_c"][0])                 # 0: no sensor
    info = dec.streams
    assert (info["imu1"].source, info["imu1"].sensor_id) == \
        ("HIGHRES_IMU", "mavlink:1:HIGHRES_IMU[1]")
    assert (info["imu2"].source, info["imu2"].sensor_id) == ("SCALED_IMU3", "mavlink:1:SCALED_IMU3")
    assert (info["imu0"].source, info["imu0"].sensor_id) == ("RAW_IMU", "mavlink:1:RAW_IMU")
    assert dec.counters["superseded"] == 1


def test_a_better_message_takes_over_an_instance():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    dec.feed_bytes(snd.heartbeat(), arrival_ns=0)
    dec.feed_bytes(raw_imu(snd, 1_000_000), arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.highres_imu_encode(
        1_010_000, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 25.0, 0x3F, 0)), arrival_ns=0)
    dec.feed_bytes(raw_imu(snd, 1_020_000), arrival_ns=0)
    b = dec.drain(final=True)["imu0"]
    assert len(b["t_ns"]) == 2 and dec.counters["superseded"] == 1
    assert dec.streams["imu0"].source == "HIGHRES_IMU"
    assert dec.streams["imu0"].sensor_id == "mavlink:1:HIGHRES_IMU"


def test_highres_fields_updated_without_all_axes_is_stale():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    for k, updated in enumerate((0x3F, 0x07, 0x103F)):  # all axes; accel only; all + temperature
        dec.feed_bytes(snd.pack(snd.mav.highres_imu_encode(
            1_000_000 + 10_000 * k, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 25.0, updated, 0)),
            arrival_ns=0)
    f = dec.drain(final=True)["imu0"]["flags"]
    assert [bool(x & mv.FLAG_STALE) for x in f] == [False, True, False]


def test_the_magnetometer_of_each_message_in_tesla_and_absent_when_zero():
    """xmag..zmag: milligauss in RAW_IMU / SCALED_IMU* (1 mG = 1e-7 T), gauss in HIGHRES_IMU
    (its fields_updated bits 6-8 say whether it was sent); all zero is ArduPilot's "no
    compass"."""
    dec = mv.MavlinkDecoder()
    snd = Sender()
    dec.feed_bytes(snd.heartbeat(), arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.raw_imu_encode(1_000_000, 0, 0, -1000, 0, 0, 0,
                                                   -146, -160, -541, 0, 0)), arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.raw_imu_encode(1_010_000, 0, 0, -1000, 0, 0, 0, 0, 0, 0, 0, 0)),
                   arrival_ns=0)
    dec.feed_bytes(snd.pack(snd.mav.scaled_imu2_encode(1000, 0, 0, -1000, 0, 0, 0, 200, 50, -500, 0)),
                   arrival_ns=0)
    for k, updated in enumerate((0x1FF, 0x3F)):
        dec.feed_bytes(snd.pack(snd.mav.highres_imu_encode(
            1_000_000 + 10_000 * k, 0, 0, -9.8, 0, 0, 0, 0.2, 0.05, -0.5, 0, 0, 0, 25.0, updated, 2)),
            arrival_ns=0)
    b = dec.drain(final=True)
    np.testing.assert_allclose(b["imu0"]["mag"][0], np.array([-146, -160, -541]) * 1e-7, rtol=1e-15)
    assert np.isnan(b["imu0"]["mag"][1]).all()
    np.testing.assert_allclose(b["imu1"]["mag"][0], [20e-6, 5e-6, -50e-6], rtol=1e-15)
    np.testing.assert_allclose(b["imu2"]["mag"][0], [20e-6, 5e-6, -50e-6], rtol=1e-7)  # float32
    assert np.isnan(b["imu2"]["mag"][1]).all()
    assert dec.counters["mag_absent"] == 2


@needs_tlog
def test_tlog_magnetometer_is_the_earths_field(tlog_batches):
    _, _, b = tlog_batches
    strength = np.linalg.norm(b["imu0"]["mag"], axis=1)
    assert np.all((strength > 50e-6) & (strength < 65e-6))     # Canberra: 58 uT (WMM)


# ---------------------------------------------------------------------------- values and faults
def test_clipping_flagged_and_nan_dropped_with_count():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    g = units.G
    rows = [(0.0, 0.0, -g, 0.0, 0.0, 0.0),            # fine
            (16 * g, 0.0, -g, 0.0, 0.0, 0.0),          # accel at 16 g full scale
            (0.0, 0.0, -g, 0.0, 0.0, 35.0),            # gyro beyond 2000 deg/s (34.9 rad/s)
            (float("nan"), 0.0, -g, 0.0, 0.0, 0.0),    # NaN: dropped
            (0.0, float("inf"), -g, 0.0, 0.0, 0.0)]    # Inf: dropped
    for k, (ax, ay, az, gx, gy, gz) in enumerate(rows):
        dec.feed_bytes(snd.pack(snd.mav.highres_imu_encode(1_000_000 + 10_000 * k, ax, ay, az, gx,
                                                           gy, gz, 0, 0, 0, 0, 0, 0, 25.0, 0x103F, 0)),
                       arrival_ns=0)
    # an int16 at its extreme in SCALED_IMU (32.767 g): the message's own range is exhausted
    dec.feed_bytes(snd.pack(snd.mav.scaled_imu_encode(2000, 32767, 0, -1000, 0, 0, 0, 0, 0, 0, 0)),
                   arrival_ns=0)
    b = dec.drain(final=True)["imu0"]
    f = b["flags"]
    assert not f[0] & mv.FLAG_CLIPPED
    assert f[1] & mv.FLAG_CLIPPED_ACCEL and f[1] & mv.FLAG_CLIPPED
    assert f[2] & mv.FLAG_CLIPPED_GYRO
    c = dec.counters
    assert c["nan"] == 2
    # SCALED_IMU for instance 0 is lower priority than HIGHRES_IMU: superseded, not mixed in
    assert c["superseded"] == 1 and len(f) == 3
    assert c["clipped"] == 2
    assert b["temperature_c"][0] == pytest.approx(25.0)


def test_scaled_imu_int16_extreme_is_clipped():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    dec.feed_bytes(snd.pack(snd.mav.scaled_imu_encode(2000, 32767, 0, -1000, 0, 0, 0, 0, 0, 0, 2550)),
                   arrival_ns=0)
    b = dec.drain(final=True)["imu0"]
    assert b["flags"][0] & mv.FLAG_CLIPPED_ACCEL
    assert b["accel"][0, 0] == pytest.approx(32.767 * units.G)
    assert b["temperature_c"][0] == pytest.approx(25.5)   # cdegC


def test_px4_raw_imu_is_not_converted_without_a_scale():
    for scale in (None, (1e-4, 1e-3)):
        dec = mv.MavlinkDecoder(raw_imu_scale=scale)
        snd = Sender()
        dec.feed_bytes(snd.heartbeat(mavlink2.MAV_AUTOPILOT_PX4), arrival_ns=0)
        dec.feed_bytes(snd.pack(snd.mav.raw_imu_encode(1000, 100, 0, -2000, 30, 0, 0, 0, 0, 0, 0, 0)),
                       arrival_ns=0)
        b = dec.drain(final=True)
        if scale is None:
            assert "imu0" not in b and dec.counters["unconvertible"] == 1
        else:
            np.testing.assert_allclose(b["imu0"]["accel"][0], [0.1, 0.0, -2.0])
            np.testing.assert_allclose(b["imu0"]["gyro"][0], [3e-3, 0.0, 0.0])
        assert dec.vehicle["autopilot"] == "px4"


def test_raw_imu_before_the_heartbeat_waits_for_it():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    dec.feed_bytes(raw_imu(snd, 1_000_000, z=-1000), arrival_ns=0)
    assert "imu0" not in dec.drain()                  # autopilot unknown: held
    dec.feed_bytes(snd.heartbeat(), arrival_ns=0)     # ArduPilot: RAW_IMU is mG
    b = dec.drain()["imu0"]
    assert b["accel"][0, 2] == pytest.approx(-units.G)

"""imuflow.io.mavlink.decoder: source locking, the vehicle clock, reordering, fault counters.

References: pymavlink's own tlog reader (message counts) and messages packed with pymavlink's
encoder (mavlink_helpers.Sender).
"""

from __future__ import annotations

import numpy as np
import pytest
from mavlink_helpers import (TLOG, S, Sender, needs_tlog, raw_imu, scaled_imu2,  # noqa: F401
                             tlog_batches, tlog_counts)
from pymavlink import mavutil

from imuflow.io import mavlink as mv


# ---------------------------------------------------------------------------- the real log
@needs_tlog
def test_tlog_sample_counts_equal_what_pymavlink_reads(tlog_counts, tlog_batches):
    dec, _, b = tlog_batches
    # the counts the data README states, as pymavlink reads them
    assert tlog_counts["RAW_IMU"] == 795 and tlog_counts["SCALED_IMU2"] == 796
    assert tlog_counts["GPS_RAW_INT"] == 799
    expect = {"imu0": "RAW_IMU", "imu1": "SCALED_IMU2", "gnss0": "GPS_RAW_INT",
              "ref_attitude": "ATTITUDE", "ref_ahrs2": "AHRS2", "ref_simstate": "SIMSTATE"}
    for stream, mtype in expect.items():
        assert len(b[stream]["t_ns"]) == tlog_counts[mtype], stream
        assert dec.streams[stream].source == mtype
        assert (np.diff(b[stream]["t_ns"]) > 0).all(), f"{stream} time not increasing"
    assert dec.counters["decoded"] == sum(tlog_counts.values())
    assert dec.counters["bad_crc"] == dec.counters["garbage_bytes"] == 0
    assert dec.counters["backwards_time"] == dec.counters["duplicates"] == 0
    assert dec.streams["ref_simstate"].truth
    assert dec.vehicle["autopilot"] == "ardupilot"


@needs_tlog
def test_feeding_mavutil_message_objects_equals_read_tlog(tlog_batches):
    _, _, whole = tlog_batches
    dec = mv.MavlinkDecoder(reorder_window_s=5.0)
    m = mavutil.mavlink_connection(str(TLOG), dialect="ardupilotmega")
    try:
        while (msg := m.recv_match()) is not None:
            dec.feed(msg)                 # arrival time from msg._timestamp (the tlog's)
    finally:
        m.close()
    b = dec.drain(final=True)
    assert b.keys() == whole.keys()
    for name in whole:
        for k in whole[name]:
            np.testing.assert_array_equal(b[name][k], whole[name][k], err_msg=f"{name}.{k}")


# ---------------------------------------------------------------------------- time handling
def test_time_boot_ms_uint32_wrap_is_unwrapped():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    start = 2**32 - 120
    for k in range(6):                                   # 2^32-120 ... crosses 2^32 ... +130
        dec.feed_bytes(scaled_imu2(snd, (start + 50 * k) & 0xFFFFFFFF), arrival_ns=k * S)
    b = dec.drain(final=True)["imu1"]
    np.testing.assert_array_equal(np.diff(b["t_ns"]), 50_000_000)
    assert b["t_ns"][0] == start * 1_000_000
    assert dec.counters["clock_wraps"] == 1 and dec.counters["reboots"] == 0


def test_reboot_continues_the_time_axis_with_the_arrival_gap():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    dec.feed_bytes(snd.heartbeat(), arrival_ns=0)
    for k, (us, arr) in enumerate([(100_000_000, 10 * S), (100_250_000, 10 * S + S // 4),
                                   (3_000_000, 20 * S + S // 4), (3_250_000, 20 * S + S // 2)]):
        dec.feed_bytes(raw_imu(snd, us), arrival_ns=arr)
    b = dec.drain(final=True)["imu0"]
    t = b["t_ns"]
    assert dec.counters["reboots"] == 1
    assert t[2] - t[1] == 10 * S                       # the arrival gap across the reboot
    assert t[3] - t[2] == 250_000_000                  # then the new boot's own clock
    assert b["flags"][2] & mv.FLAG_REBOOT and b["flags"][2] & mv.FLAG_AFTER_GAP
    assert not b["flags"][3] & mv.FLAG_REBOOT


def test_late_and_repeated_times_are_dropped_and_counted():
    dec = mv.MavlinkDecoder(reorder_window_s=0.0)
    snd = Sender()
    for ms in (1000, 1100, 1100, 1050, 1200):
        dec.feed_bytes(scaled_imu2(snd, ms), arrival_ns=0)
        dec.drain()
    dec.feed_bytes(scaled_imu2(snd, 1000), arrival_ns=0)   # older than what was emitted
    dec.drain(final=True)
    c = dec.counters
    assert c["duplicates"] == 1 and c["backwards_time"] == 2
    assert c["samples_imu"] == 3


def test_reorder_window_puts_a_late_burst_back_in_order():
    dec = mv.MavlinkDecoder(reorder_window_s=1.0)
    snd = Sender()
    out = []
    for ms in (1000, 1200, 1100, 1150, 3000, 3100):
        dec.feed_bytes(scaled_imu2(snd, ms), arrival_ns=0)
        d = dec.drain()
        if "imu1" in d:
            out.append(d["imu1"]["t_ns"])
    out.append(dec.drain(final=True)["imu1"]["t_ns"])
    t = np.concatenate(out) // 1_000_000
    np.testing.assert_array_equal(t, [1000, 1100, 1150, 1200, 3000, 3100])
    assert dec.counters["backwards_time"] == 0


def test_untimed_messages_get_the_latest_vehicle_time_plus_arrival_delta():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    dec.feed_bytes(snd.pack(snd.mav.attitude_encode(5000, 0.1, 0.2, 0.3, 0, 0, 0)), arrival_ns=S)
    dec.feed_bytes(snd.pack(snd.mav.simstate_encode(0.1, 0.2, 0.3, 0, 0, -9.8, 0, 0, 0,
                                                    -353632620, 1491652370)),
                   arrival_ns=S + 7_000_000)
    b = dec.drain(final=True)
    assert b["ref_simstate"]["t_ns"][0] == 5_007_000_000
    assert b["ref_simstate"]["flags"][0] & mv.FLAG_TIME_INFERRED
    assert b["ref_simstate"]["lat_deg"][0] == pytest.approx(-35.363262)


# ---------------------------------------------------------------------------- faults and sources
def test_unknown_message_ids_and_unused_types_are_counted():
    dec = mv.MavlinkDecoder()
    # a MAVLink 2 frame with message id 60000, not in the dialect (CRC cannot be checked)
    frame = bytes([0xFD, 2, 0, 0, 7, 1, 1]) + (60000).to_bytes(3, "little") + b"\x01\x02" + b"\0\0"
    dec.feed_bytes(frame, arrival_ns=0)
    snd = Sender()
    dec.feed_bytes(snd.pack(snd.mav.vfr_hud_encode(1, 2, 3, 4, 5, 6)), arrival_ns=0)
    c = dec.counters
    assert c["unknown_types"] == 1 and c["ignored"] == 1 and c["decoded"] == 2


def test_garbage_and_bad_crc_bytes_are_counted_and_good_packets_decode():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    good = [scaled_imu2(snd, 1000 + 10 * k) for k in range(10)]
    bad = bytearray(scaled_imu2(snd, 5000))
    bad[-1] ^= 0xFF                                      # corrupt the CRC
    garbage = bytes(range(1, 40))                        # 39 bytes, no 0xFD/0xFE in them
    stream = b"".join(good[:5]) + garbage + bytes(bad) + b"".join(good[5:])
    for i in range(0, len(stream), 7):                   # arbitrary splits
        dec.feed_bytes(stream[i:i + 7], arrival_ns=0)
    c = dec.counters
    assert c["garbage_bytes"] == len(garbage) and c["bad_crc"] == 1
    assert len(dec.drain(final=True)["imu1"]["t_ns"]) == 10


def test_messages_from_another_system_are_counted_not_mixed():
    dec = mv.MavlinkDecoder()
    a, b_ = Sender(1, 1), Sender(2, 1)
    dec.feed_bytes(scaled_imu2(a, 1000), arrival_ns=0)
    dec.feed_bytes(scaled_imu2(b_, 1010), arrival_ns=0)
    assert dec.counters["other_source"] == 1
    assert len(dec.drain(final=True)["imu1"]["t_ns"]) == 1


def test_decoder_rejects_bad_settings_with_a_plain_message():
    with pytest.raises(ValueError, match="autopilot must be"):
        mv.MavlinkDecoder(autopilot="betaflight")
    with pytest.raises(ValueError, match="raw_imu_scale"):
        mv.MavlinkDecoder(raw_imu_scale=(0, 1))


# ------------------------------------------------------------- bad input from the link
def highres(snd, us, z=-9.8):
    return snd.pack(snd.mav.highres_imu_encode(us, 0, 0, z, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))


@pytest.mark.parametrize("bad_us", [2**64 - 1, 2**63, 7_258_118_400 * 10**6 + 1])
def test_a_packet_with_an_impossible_time_is_dropped_and_counted_not_fatal(bad_us):
    """Issue 17, item 1: one HIGHRES_IMU (or GPS_RAW_INT) with time_usec = 2^64 - 1 raised
    OverflowError and ended the live source; now that packet is dropped (``bad_time``)."""
    snd = Sender()
    frames = [snd.heartbeat(), highres(snd, 1_000_000), highres(snd, bad_us)]
    frames += [highres(snd, 1_000_000 + 20_000 * k) for k in range(1, 20)]
    frames += [snd.pack(snd.mav.gps_raw_int_encode(bad_us, 3, 400000000, 1200000000, 50000, 100,
                                                   150, 0, 0, 10))]
    dec = mv.MavlinkDecoder()
    dec.feed_bytes(b"".join(frames), 1_700_000_000_000_000_000)
    out = dec.drain(True)
    assert len(out["imu0"]["t_ns"]) == 20 and "gnss0" not in out
    assert dec.counters["bad_time"] == 2

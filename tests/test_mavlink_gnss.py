"""imuflow.io.mavlink.gnss: GPS_RAW_INT, GPS2_RAW and the GLOBAL_POSITION_INT fallback.

References: pymavlink's reading of the real SITL log (the data README's first fix near
35.363 S, 149.165 E, about 584 m MSL) and the unit definitions of the MAVLink common message
set applied by hand to messages packed with pymavlink's encoder.
"""

from __future__ import annotations

import numpy as np
import pytest
from mavlink_helpers import Sender, first_message, needs_tlog, tlog_batches  # noqa: F401

from imuflow.io import mavlink as mv


@needs_tlog
def test_tlog_first_fix_and_units(tlog_batches):
    _, _, b = tlog_batches
    g = b["gnss0"]
    assert abs(g["lat_deg"][0] - (-35.363)) < 1e-3 and abs(g["lon_deg"][0] - 149.165) < 1e-3
    assert 500 < g["alt_msl_m"][0] < 700          # SITL's Canberra field, ~584 m MSL
    assert g["fix_type"][0] >= 3 and g["num_sats"][0] == 10
    assert abs(g["hdop"][0] - 1.21) < 1e-9         # eph 121 = HDOP * 100
    assert np.isnan(g["h_acc_m"][0])               # h_acc 0 = unknown
    speed = np.hypot(g["vel_ned"][:, 0], g["vel_ned"][:, 1])
    assert np.nanmax(speed) > 10                   # it flies


@needs_tlog
def test_tlog_gps_equals_pymavlink_fields_times_documented_scale(tlog_batches):
    _, _, b = tlog_batches
    gps = first_message("GPS_RAW_INT")
    assert b["gnss0"]["lat_deg"][0] == pytest.approx(gps.lat * 1e-7, abs=1e-12)
    assert b["gnss0"]["alt_msl_m"][0] == pytest.approx(gps.alt / 1000.0)


def _gps(snd, us, fix, ell_mm=0, cog_cdeg=9000, inst=0):
    args = (us, fix, -353632620, 1491652370, 584000, 121, 200, 500, cog_cdeg, 12)
    if inst == 0:
        return snd.pack(snd.mav.gps_raw_int_encode(*args, ell_mm, 1500, 3000, 300, 0, 0))
    return snd.pack(snd.mav.gps2_raw_encode(*args, 0, 0, 0, ell_mm, 1500, 3000, 300, 0))


def test_gps2_raw_is_gnss1_and_no_fix_blanks_the_position():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    dec.feed_bytes(_gps(snd, 1_000_000, fix=1), arrival_ns=0)                 # no fix
    dec.feed_bytes(_gps(snd, 1_200_000, fix=3, ell_mm=600_000), arrival_ns=0)
    dec.feed_bytes(_gps(snd, 1_100_000, fix=6, inst=1), arrival_ns=0)
    b = dec.drain(final=True)
    g0, g1 = b["gnss0"], b["gnss1"]
    assert np.isnan(g0["lat_deg"][0]) and g0["flags"][0] & mv.FLAG_NO_FIX
    assert dec.counters["no_fix"] == 1
    assert g0["lat_deg"][1] == pytest.approx(-35.363262, abs=1e-12)
    assert g0["alt_m"][1] == pytest.approx(600.0) and g0["alt_msl_m"][1] == pytest.approx(584.0)
    assert not g0["flags"][1] & mv.FLAG_ALT_MSL                            # ellipsoid height given
    assert np.isnan(g0["alt_ellipsoid_m"][0]) and g0["alt_ellipsoid_m"][1] == pytest.approx(600.0)
    assert g0["v_acc_m"][1] == pytest.approx(3.0) and g0["vdop"][1] == pytest.approx(2.0)
    assert dec.streams["gnss1"].source == "GPS2_RAW" and g1["fix_type"][0] == 6


def test_global_position_int_is_a_labelled_fallback_only_without_gps():
    dec = mv.MavlinkDecoder()
    snd = Sender()
    gpi = snd.mav.global_position_int_encode(1000, -353632620, 1491652370, 584000, 10000,
                                             100, -200, 50, 0)
    dec.feed_bytes(snd.pack(gpi), arrival_ns=0)
    b = dec.drain(final=True)["gnss_fallback"]
    info = dec.streams["gnss_fallback"]
    assert info.fallback and "not a GNSS receiver fix" in info.label
    assert b["flags"][0] & mv.FLAG_FALLBACK and b["fix_type"][0] == -1
    np.testing.assert_allclose(b["vel_ned"][0], [1.0, -2.0, 0.5])
    dec.feed_bytes(snd.pack(snd.mav.gps_raw_int_encode(1_100_000, 3, -353632620, 1491652370,
                                                       584000, 121, 200, 500, 9000, 12, 0,
                                                       1500, 3000, 300, 0, 0)), arrival_ns=0)
    gpi.time_boot_ms = 1200
    dec.feed_bytes(snd.pack(gpi), arrival_ns=0)
    b = dec.drain(final=True)
    assert "gnss_fallback" not in b and dec.counters["fallback_suppressed"] == 1
    g = b["gnss0"]
    assert g["h_acc_m"][0] == pytest.approx(1.5) and g["s_acc_mps"][0] == pytest.approx(0.3)
    np.testing.assert_allclose(g["vel_ned"][0, :2], [0.0, 5.0], atol=1e-12)   # cog 90 deg
    assert np.isnan(g["vel_ned"][0, 2]) and g["flags"][0] & mv.FLAG_ALT_MSL

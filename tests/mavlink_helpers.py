"""Shared pieces of the imuflow.io.mavlink tests: the real SITL log, and a MAVLink sender.

References are independent of the code under test: pymavlink's own readers (mavutil for the
tlog), and messages packed with pymavlink's encoder as a vehicle would send them.
"""

from __future__ import annotations

import hashlib
import os

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from conftest import SHARED_DATA  # noqa: E402
from imuflow.io import mavlink as mv  # noqa: E402

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"
needs_tlog = pytest.mark.skipif(not TLOG.is_file(), reason=f"shared SITL log absent: {TLOG} "
                                "(a fresh clone has no ../shared/data)")
S = 1_000_000_000


def first_message(mtype: str):
    """The first message of type ``mtype`` in the SITL log, as pymavlink reads it."""
    m = mavutil.mavlink_connection(str(TLOG), dialect="ardupilotmega")
    try:
        return m.recv_match(type=mtype)
    finally:
        m.close()


@pytest.fixture(scope="module")
def tlog_counts():
    """Message counts as pymavlink reads the file itself."""
    counts = {}
    m = mavutil.mavlink_connection(str(TLOG), dialect="ardupilotmega")
    try:
        while True:
            msg = m.recv_match()
            if msg is None:
                break
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    finally:
        m.close()
    return counts


@pytest.fixture(scope="module")
def tlog_batches():
    """(decoder, the batches read_tlog yielded, those batches joined) of the SITL log."""
    dec = mv.MavlinkDecoder(reorder_window_s=5.0)
    parts = list(mv.read_tlog(TLOG, decoder=dec))
    return dec, parts, mv.concat_batches(parts)


class Sender:
    """Packs messages as a vehicle would (pymavlink's encoder), with sequence numbers."""

    def __init__(self, sysid=1, compid=1):
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)

    def pack(self, msg) -> bytes:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def heartbeat(self, autopilot=mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA):
        return self.pack(self.mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, autopilot, 0, 0, 4))


def scaled_imu2(snd: Sender, ms: int, z: int = -1000) -> bytes:
    return snd.pack(snd.mav.scaled_imu2_encode(ms, 0, 0, z, 0, 0, 0, 0, 0, 0, 0))


def raw_imu(snd: Sender, us: int, z: int = -1000) -> bytes:
    return snd.pack(snd.mav.raw_imu_encode(us, 0, 0, z, 0, 0, 0, 0, 0, 0, 0, 0))


def gps_only_tlog(path):
    """A .tlog of a vehicle that sends GPS_RAW_INT (20 fixes at 5 Hz) but no IMU message."""
    import struct

    snd = Sender()
    frames = [snd.heartbeat()] + [snd.pack(snd.mav.gps_raw_int_encode(
        k * 200_000, 3, 400000000, 1200000000, 50000, 100, 150, 0, 0, 10)) for k in range(20)]
    path.write_bytes(b"".join(struct.pack(">Q", 1_700_000_000_000_000 + k * 200_000) + f
                              for k, f in enumerate(frames)))
    return path


def signed_sender(key: bytes, timestamp: int, sysid=1, compid=1, link_id=0) -> Sender:
    """A :class:`Sender` whose packets pymavlink signs with ``key`` (32 bytes), starting at
    signing ``timestamp`` (10 us units since 2015-01-01) on link ``link_id``."""
    snd = Sender(sysid, compid)
    sg = snd.mav.signing
    sg.secret_key, sg.sign_outgoing, sg.timestamp, sg.link_id = key, True, timestamp, link_id
    return snd


def signing_now() -> int:
    """The MAVLink 2 signing clock now: 10 us units since 2015-01-01 00:00 UTC."""
    import time

    return int((time.time() - 1_420_070_400) * 100_000)


def highres_imu(snd: Sender, us: int, az: float = -9.80665) -> bytes:
    return snd.pack(snd.mav.highres_imu_encode(us, 0, 0, az, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))


def imu_frames_signed_with_a_forgery(key: bytes, n: int) -> list[bytes]:
    """A HIGHRES_IMU signed with another key and a timestamp 30 years ahead (the vehicle's
    stream: system 1, component 1, link 0), then the vehicle's HEARTBEAT and ``n``
    HIGHRES_IMU signed with ``key``, 20 ms apart."""
    forger = signed_sender(hashlib.sha256(b"not the key").digest(), signing_now() + 30 * 365 * 86_400 * 100_000)
    vehicle = signed_sender(key, signing_now())
    return ([forger.pack(forger.mav.highres_imu_encode(1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)),
             vehicle.heartbeat()] + [highres_imu(vehicle, 1_000_000 + 20_000 * k) for k in range(n)])

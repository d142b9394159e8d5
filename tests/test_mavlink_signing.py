"""MAVLink 2 signing that one forged packet cannot lock out (issue 17, item 3).

Real bytes over a real UDP socket into :class:`~imuflow.io.mavlink.MavlinkLink`. The packets
are signed by pymavlink's own encoder (the reference for the signature); the forged one is
signed with another key and a timestamp far in the future, for the vehicle's own stream
(same system, component and link id), as an attacker who has heard the vehicle would send it.
"""

from __future__ import annotations

import hashlib
import socket
import time

from mavlink_helpers import (highres_imu, imu_frames_signed_with_a_forgery, mavlink2,
                             signed_sender, signing_now)

from imuflow.io import mavlink as mv

KEY = hashlib.sha256(b"vehicle key").digest()


def send_and_pump(link, frames, until, timeout=60.0):
    """Send the frames to the link's port in chunks (a loaded machine's socket buffer is
    small), reading between chunks, then read until ``until()``."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for i in range(0, len(frames), 50):
            for f in frames[i:i + 50]:
                s.sendto(f, link.address)
            link.poll(0.01)
    deadline = time.monotonic() + timeout
    while not until():
        assert time.monotonic() < deadline, link.status()
        link.poll(0.1)


def test_the_attack_locks_out_pymavlinks_own_check():
    """The bytes of the attack do what issue 17 says to an unpatched pymavlink 2.4.50 parser:
    the forged timestamp is kept and every genuine packet after it refused (if pymavlink is
    fixed one day this test says so)."""
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    mav.signing.secret_key = KEY
    mav.signing.timestamp = signing_now()
    frames = imu_frames_signed_with_a_forgery(KEY, 100)
    got = [m for m in mav.parse_buffer(b"".join(frames)) or () if m.get_type() != "BAD_DATA"]
    assert got == [] and mav.signing.badsig_count == len(frames)


def test_one_forged_packet_does_not_lock_out_the_genuine_ones():
    frames = imu_frames_signed_with_a_forgery(KEY, 1100)
    with mv.MavlinkLink("udpin:127.0.0.1:0", signing_key=KEY.hex(), request_streams=False,
                        heartbeat_hz=0, decoder=mv.MavlinkDecoder()) as link:
        send_and_pump(link, frames, lambda: link.counters["good_signatures"] >= 1101)
        batches = link.drain(final=True)
        c = link.counters
    assert c["bad_signatures"] == 1 and c["replayed_signatures"] == 0
    assert c["good_signatures"] == 1101 and c["samples_imu"] == 1100
    assert len(batches["imu0"]["t_ns"]) == 1100
    assert link.last_forged_source == (1, 1)


def test_a_replayed_genuine_packet_is_refused_and_counted_as_replayed():
    vehicle = signed_sender(KEY, signing_now())
    frames = [vehicle.heartbeat()] + [highres_imu(vehicle, 1_000_000 + 20_000 * k) for k in range(10)]
    with mv.MavlinkLink("udpin:127.0.0.1:0", signing_key=KEY, request_streams=False,
                        heartbeat_hz=0, decoder=mv.MavlinkDecoder()) as link:
        send_and_pump(link, frames, lambda: link.counters["good_signatures"] >= 11)
        send_and_pump(link, frames[3:5], lambda: link.counters["replayed_signatures"] >= 2)
        link.drain(final=True)
        c = link.counters
    assert c["replayed_signatures"] == 2 and c["bad_signatures"] == 0 and c["samples_imu"] == 10

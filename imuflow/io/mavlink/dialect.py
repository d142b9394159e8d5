"""The MAVLink dialect imuflow speaks: MAVLink 2 framing, ArduPilot's ``ardupilotmega`` set.

``ardupilotmega`` is the common message set (mavlink.io/en/messages/common.html) plus
ArduPilot's extras, among them SIMSTATE and AHRS2, which imuflow reads as references.
Importing this module sets ``MAVLINK20=1`` before pymavlink's ``mavutil`` is first imported,
so that every connection frames MAVLink 2.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # before any mavutil import: MAVLink 2 framing and dialects

from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

DIALECT = "ardupilotmega"  # SIMSTATE and AHRS2 are ArduPilot extras, not in "common"

AUTOPILOTS = {mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot", mavlink2.MAV_AUTOPILOT_PX4: "px4"}

# HEARTBEAT types that are not the vehicle: never locked onto, never asked for streams
_NOT_A_VEHICLE = frozenset({mavlink2.MAV_TYPE_GCS, mavlink2.MAV_TYPE_GIMBAL, mavlink2.MAV_TYPE_ADSB,
                            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER})


def message_id(name: str) -> int:
    """The MAVLink message id of the message type ``name`` (e.g. ``"RAW_IMU"`` -> 27)."""
    cls = getattr(mavlink2, f"MAVLink_{name.lower()}_message", None)
    if cls is None:
        raise ValueError(f"unknown MAVLink message {name!r} (dialect {DIALECT})")
    return cls.id


def is_vehicle_heartbeat(m) -> bool:
    """True for a HEARTBEAT sent by a vehicle (not a ground station, gimbal, ADS-B or companion)."""
    return m.type not in _NOT_A_VEHICLE and m.autopilot != mavlink2.MAV_AUTOPILOT_INVALID

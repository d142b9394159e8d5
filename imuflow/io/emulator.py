"""A MAVLink 2 vehicle emulator over UDP or TCP: the live peer for tests and for users without
a vehicle (no autopilot simulator runs on these machines).

It either flies a scenario given as plain arrays (IMU, GNSS, attitude; :func:`static_scenario`,
:func:`level_scenario` and :func:`turn_scenario` build small ones, and any simulator's output
in the same layout can be passed), or replays a ``.tlog`` at its recorded pace times a speed factor. It sends
HEARTBEAT at 1 Hz of vehicle time, the IMU as HIGHRES_IMU (SI floats), RAW_IMU or SCALED_IMU
(ArduPilot's mG and mrad/s), GPS_RAW_INT, ATTITUDE, GLOBAL_POSITION_INT (the autopilot's
position estimate: here the scenario's own position, a perfect estimator) and, as an ArduPilot
SITL does, SIMSTATE (the truth). It answers stream requests like ArduPilot: MAV_CMD_SET_MESSAGE_INTERVAL in a
COMMAND_LONG gets a COMMAND_ACK (ACCEPTED, or DENIED for a message it cannot produce, or
UNSUPPORTED with ``message_interval=False`` to exercise a ground station's fallback), and
REQUEST_DATA_STREAM switches ArduPilot's stream groups (RAW_SENSORS, EXTENDED_STATUS,
POSITION, EXTRA1, EXTRA3) on or off at a rate. Requested intervals decimate the scenario by
vehicle time; a replay keeps the recording's rates (a request switches a message on, or off
with interval -1).

Transports: ``udpout:HOST:PORT`` (sends to a ground station listening there, like SITL's
``--out``) or ``tcpin:HOST:PORT`` (listens, like SITL's port 5760; port 0 picks a free one,
reported on stdout). Optional MAVLink 2 signing.

Faults, at a set vehicle time: a radio dropout (``pause``: silent and deaf for a while), a TCP
server that goes away (``drop``: the connection and the listening socket closed, reopened on
the same port after a while, the ground station expected to connect again), and an autopilot
reboot (``reboot``: silent for the boot time, then the vehicle clock restarts from 0, packet
sequence numbers from 0, and stream requests are forgotten, as ArduPilot forgets
SET_MESSAGE_INTERVAL at a reboot). The command line (:func:`main`) prints one
JSON line when ready (``{"event": "ready", ...}``) and one summary line at the end
(``{"event": "done", "sent": {...}, "received": {...}, ...}``), so a test or script can check
what was sent against what arrived.

Scenario layout (the decoder's batch keys, SI units; sensor time int64 ns since boot)::

    {"imu": {"t_ns", "gyro" (n,3) rad/s, "accel" (n,3) m/s^2, ["temperature_c"]},
     "gnss": {"t_ns", "lat_deg", "lon_deg", "alt_m", ["vel_ned" (m,3) m/s, "h_acc_m",
              "v_acc_m", "s_acc_mps", "fix_type", "num_sats"]},
     "attitude": {"t_ns", "euler" (k,3) rad or "quat" (k,4) [w,x,y,z] body to NED,
                  ["lat_deg", "lon_deg", "alt_m"] (truth position for SIMSTATE)}}

``gnss`` and ``attitude`` are optional.
"""

from __future__ import annotations

import argparse
import json
import math
import select
import sys
import time
from pathlib import Path

import numpy as np

from imuflow import units
from imuflow.ins.attitude import euler_to_dcm, quat_to_euler
from imuflow.io.mavlink import iter_tlog_frames, setup_signing
from imuflow.io.mavlink.dialect import DIALECT, mavlink2
from imuflow.io.mavlink.endpoint import host_port, parse_endpoint

EARTH_RATE = 7.292115e-5    # rad/s, WGS-84
EARTH_RADIUS = 6378137.0    # m, WGS-84 equatorial (enough for a few km of test flight)
CANBERRA_SITL = (-35.363262, 149.165237, 584.0)  # ArduPilot SITL's default home

# ArduPilot's REQUEST_DATA_STREAM groups (GCS_MAVLink), restricted to what this emulator sends
DATA_STREAM_GROUPS = {
    mavlink2.MAV_DATA_STREAM_RAW_SENSORS: ("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3",
                                           "HIGHRES_IMU"),
    mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS: ("GPS_RAW_INT", "GPS2_RAW", "SYS_STATUS"),
    mavlink2.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mavlink2.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE", "SIMSTATE", "AHRS2"),
    mavlink2.MAV_DATA_STREAM_EXTRA3: ("AHRS", "SYSTEM_TIME", "VIBRATION", "AHRS3"),
}
IMU_CHOICES = {"highres": "HIGHRES_IMU", "raw": "RAW_IMU", "scaled": "SCALED_IMU"}
AUTOPILOT_CHOICES = {"ardupilot": mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                     "px4": mavlink2.MAV_AUTOPILOT_PX4}


def _name_of(msg_id: int) -> str:
    cls = mavlink2.mavlink_map.get(msg_id)
    return cls.msgname if cls is not None else f"UNKNOWN_{msg_id}"


def _id_of(name: str) -> int:
    cls = getattr(mavlink2, f"MAVLink_{name.lower()}_message", None)
    if cls is None:
        raise ValueError(f"unknown MAVLink message type {name!r}")
    return cls.id


# ====================================================================== scenarios
def _times(duration_s: float, rate_hz: float, t0_s: float) -> np.ndarray:
    n = int(math.floor(duration_s * rate_hz + 1e-9))
    return (np.round((t0_s + np.arange(n) / rate_hz) * units.S)).astype(np.int64)


def _check_rates(**kw):
    for k, v in kw.items():
        if not (isinstance(v, (int, float)) and v > 0):
            raise ValueError(f"{k} must be a number > 0, got {v!r}")


def level_scenario(duration_s: float = 10.0, rate_hz: float = 50.0, gnss_rate_hz: float = 5.0,
                   attitude_rate_hz: float = 10.0, speed_mps: float = 20.0,
                   heading_deg: float = 0.0, lat_deg: float = CANBERRA_SITL[0],
                   lon_deg: float = CANBERRA_SITL[1], alt_m: float = CANBERRA_SITL[2] + 100.0,
                   gyro_noise_rad_s: float = 1e-3, accel_noise_mps2: float = 1e-2,
                   seed: int = 0, t0_s: float = 1.0) -> dict:
    """Straight, level flight at constant speed and heading (``speed_mps`` 0 gives a static run).

    A small kinematic model, not a simulator: the gyro measures Earth rate plus transport rate
    in the body frame, the accelerometer the specific force of level unaccelerated flight
    (0, 0, -g) with g the standard gravity; white noise of the given standard deviations is
    added (seeded). GNSS positions follow the flat-Earth-radius track; accuracies are fixed
    (1.5 m horizontal, 3 m vertical, 0.3 m/s).

    Parameters
    ----------
    duration_s : length, s;  rate_hz, gnss_rate_hz, attitude_rate_hz : sample rates, Hz
    speed_mps : ground speed, m/s;  heading_deg : course, deg from north
    lat_deg, lon_deg : start, deg;  alt_m : height, m
    gyro_noise_rad_s, accel_noise_mps2 : white-noise standard deviation per sample
    seed : random seed;  t0_s : vehicle boot time of the first sample, s

    Returns
    -------
    a scenario dict (module docstring) for :class:`VehicleEmulator`
    """
    _check_rates(duration_s=duration_s, rate_hz=rate_hz, gnss_rate_hz=gnss_rate_hz,
                 attitude_rate_hz=attitude_rate_hz)
    if speed_mps < 0:
        raise ValueError(f"speed_mps must be >= 0, got {speed_mps!r}")
    rng = np.random.default_rng(seed)
    psi = heading_deg * units.DEG
    lat0 = lat_deg * units.DEG
    vn, ve = speed_mps * math.cos(psi), speed_mps * math.sin(psi)

    def position(t_ns):
        t = t_ns / units.S - t0_s
        lat = lat0 + vn * t / EARTH_RADIUS
        lon = lon_deg * units.DEG + ve * t / (EARTH_RADIUS * np.cos(lat))
        return lat / units.DEG, lon / units.DEG

    t_imu = _times(duration_s, rate_hz, t0_s)
    lat_i, _ = position(t_imu)
    phi = lat_i * units.DEG
    # angular rate of the navigation frame: Earth rate + transport rate (NED), then to body
    w_ned = np.stack([EARTH_RATE * np.cos(phi) + ve / EARTH_RADIUS,
                      np.full_like(phi, -vn / EARTH_RADIUS),
                      -EARTH_RATE * np.sin(phi) - ve * np.tan(phi) / EARTH_RADIUS], axis=1)
    c, s = math.cos(psi), math.sin(psi)
    gyro = np.stack([c * w_ned[:, 0] + s * w_ned[:, 1], -s * w_ned[:, 0] + c * w_ned[:, 1],
                     w_ned[:, 2]], axis=1)
    accel = np.zeros_like(gyro)
    accel[:, 2] = -units.G
    gyro += rng.normal(0.0, gyro_noise_rad_s, gyro.shape)
    accel += rng.normal(0.0, accel_noise_mps2, accel.shape)
    imu = {"t_ns": t_imu, "gyro": gyro, "accel": accel,
           "temperature_c": np.full(len(t_imu), 35.0)}
    t_g = _times(duration_s, gnss_rate_hz, t0_s)
    lat_g, lon_g = position(t_g)
    m = len(t_g)
    gnss = {"t_ns": t_g, "lat_deg": lat_g, "lon_deg": lon_g, "alt_m": np.full(m, float(alt_m)),
            "vel_ned": np.tile([vn, ve, 0.0], (m, 1)), "h_acc_m": np.full(m, 1.5),
            "v_acc_m": np.full(m, 3.0), "s_acc_mps": np.full(m, 0.3),
            "fix_type": np.full(m, 3, np.int8), "num_sats": np.full(m, 12, np.int16)}
    t_a = _times(duration_s, attitude_rate_hz, t0_s)
    lat_a, lon_a = position(t_a)
    k = len(t_a)
    att = {"t_ns": t_a, "euler": np.tile([0.0, 0.0, psi], (k, 1)), "lat_deg": lat_a,
           "lon_deg": lon_a, "alt_m": np.full(k, float(alt_m))}
    return {"imu": imu, "gnss": gnss, "attitude": att}


def turn_scenario(duration_s: float = 60.0, rate_hz: float = 50.0, gnss_rate_hz: float = 5.0,
                  attitude_rate_hz: float = 10.0, speed_mps: float = 20.0,
                  turn_rate_deg_s: float = 3.0, heading_deg: float = 0.0,
                  lat_deg: float = CANBERRA_SITL[0], lon_deg: float = CANBERRA_SITL[1],
                  alt_m: float = CANBERRA_SITL[2] + 100.0, gyro_noise_rad_s: float = 1e-3,
                  accel_noise_mps2: float = 1e-2, seed: int = 0, t0_s: float = 1.0) -> dict:
    """A coordinated level turn at constant speed and turn rate: a circle of radius
    ``speed / turn rate``, banked by ``atan(speed * turn rate / g)``.

    The same small kinematic model as :func:`level_scenario`: the gyro measures the turn rate
    about the vertical plus Earth and transport rate, rotated into the banked body; the
    accelerometer the specific force of a coordinated turn, ``(0, 0, -g / cos(bank))`` (the
    centripetal acceleration balances the bank); white noise added (seeded); GNSS with the
    same fixed accuracies.

    Parameters
    ----------
    duration_s : length, s;  rate_hz, gnss_rate_hz, attitude_rate_hz : sample rates, Hz
    speed_mps : ground speed, m/s;  turn_rate_deg_s : heading rate, deg/s (positive: right)
    heading_deg : course at the start, deg from north
    lat_deg, lon_deg : start, deg;  alt_m : height, m
    gyro_noise_rad_s, accel_noise_mps2 : white-noise standard deviation per sample
    seed : random seed;  t0_s : vehicle boot time of the first sample, s

    Returns
    -------
    a scenario dict (module docstring) for :class:`VehicleEmulator`
    """
    _check_rates(duration_s=duration_s, rate_hz=rate_hz, gnss_rate_hz=gnss_rate_hz,
                 attitude_rate_hz=attitude_rate_hz, speed_mps=speed_mps)
    rng = np.random.default_rng(seed)
    w = turn_rate_deg_s * units.DEG
    if w == 0:
        raise ValueError("turn_rate_deg_s must not be 0 (level_scenario flies straight)")
    psi0 = heading_deg * units.DEG
    bank = math.atan(speed_mps * w / units.G)
    lat0 = lat_deg * units.DEG

    def state(t_ns):
        t = t_ns / units.S - t0_s
        psi = psi0 + w * t
        north = speed_mps / w * (np.sin(psi) - math.sin(psi0))
        east = -speed_mps / w * (np.cos(psi) - math.cos(psi0))
        lat = lat0 + north / EARTH_RADIUS
        lon = lon_deg * units.DEG + east / (EARTH_RADIUS * np.cos(lat))
        return psi, lat, lon, speed_mps * np.cos(psi), speed_mps * np.sin(psi)

    t_imu = _times(duration_s, rate_hz, t0_s)
    psi, lat, _, vn, ve = state(t_imu)
    w_ned = np.stack([EARTH_RATE * np.cos(lat) + ve / EARTH_RADIUS, -vn / EARTH_RADIUS,
                      -EARTH_RATE * np.sin(lat) - ve * np.tan(lat) / EARTH_RADIUS + w], axis=1)
    c_bn = euler_to_dcm(np.full(len(t_imu), bank), np.zeros(len(t_imu)), psi)  # body -> NED
    gyro = np.einsum("nji,nj->ni", c_bn, w_ned)
    accel = np.zeros_like(gyro)
    accel[:, 2] = -units.G / math.cos(bank)
    gyro += rng.normal(0.0, gyro_noise_rad_s, gyro.shape)
    accel += rng.normal(0.0, accel_noise_mps2, accel.shape)
    imu = {"t_ns": t_imu, "gyro": gyro, "accel": accel,
           "temperature_c": np.full(len(t_imu), 35.0)}
    t_g = _times(duration_s, gnss_rate_hz, t0_s)
    _, lat_g, lon_g, vn_g, ve_g = state(t_g)
    m = len(t_g)
    gnss = {"t_ns": t_g, "lat_deg": lat_g / units.DEG, "lon_deg": lon_g / units.DEG,
            "alt_m": np.full(m, float(alt_m)),
            "vel_ned": np.column_stack([vn_g, ve_g, np.zeros(m)]), "h_acc_m": np.full(m, 1.5),
            "v_acc_m": np.full(m, 3.0), "s_acc_mps": np.full(m, 0.3),
            "fix_type": np.full(m, 3, np.int8), "num_sats": np.full(m, 12, np.int16)}
    t_a = _times(duration_s, attitude_rate_hz, t0_s)
    psi_a, lat_a, lon_a, _, _ = state(t_a)
    k = len(t_a)
    att = {"t_ns": t_a, "euler": np.column_stack([np.full(k, bank), np.zeros(k),
                                                  np.arctan2(np.sin(psi_a), np.cos(psi_a))]),
           "lat_deg": lat_a / units.DEG, "lon_deg": lon_a / units.DEG,
           "alt_m": np.full(k, float(alt_m))}
    return {"imu": imu, "gnss": gnss, "attitude": att}


def static_scenario(duration_s: float = 10.0, rate_hz: float = 50.0, gnss_rate_hz: float = 5.0,
                    attitude_rate_hz: float = 10.0, lat_deg: float = CANBERRA_SITL[0],
                    lon_deg: float = CANBERRA_SITL[1], alt_m: float = CANBERRA_SITL[2],
                    yaw_deg: float = 0.0, gyro_noise_rad_s: float = 1e-3,
                    accel_noise_mps2: float = 1e-2, seed: int = 0, t0_s: float = 1.0) -> dict:
    """A vehicle at rest, level, facing ``yaw_deg``: :func:`level_scenario` at zero speed."""
    return level_scenario(duration_s, rate_hz, gnss_rate_hz, attitude_rate_hz, speed_mps=0.0,
                          heading_deg=yaw_deg, lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m,
                          gyro_noise_rad_s=gyro_noise_rad_s, accel_noise_mps2=accel_noise_mps2,
                          seed=seed, t0_s=t0_s)


def check_scenario(sc: dict) -> dict:
    """Validate a scenario dict (module docstring) and return it with arrays normalised."""
    if not isinstance(sc, dict) or "imu" not in sc:
        raise ValueError("scenario must be a dict with an 'imu' entry (and optionally 'gnss', "
                         "'attitude'); see imuflow.io.emulator's docstring")
    out = {}
    need = {"imu": ("t_ns", "gyro", "accel"), "gnss": ("t_ns", "lat_deg", "lon_deg", "alt_m"),
            "attitude": ("t_ns",)}
    for part, keys in need.items():
        if part not in sc or sc[part] is None:
            continue
        d = {k: np.asarray(v) for k, v in sc[part].items()}
        for k in keys:
            if k not in d:
                raise ValueError(f"scenario['{part}'] needs '{k}'")
        t = d["t_ns"]
        if t.ndim != 1 or not np.issubdtype(t.dtype, np.integer):
            raise ValueError(f"scenario['{part}']['t_ns'] must be a 1-D integer array of ns")
        if len(t) > 1 and not (np.diff(t) > 0).all():
            raise ValueError(f"scenario['{part}']['t_ns'] must strictly increase")
        n = len(t)
        for k, v in d.items():
            if len(v) != n:
                raise ValueError(f"scenario['{part}']['{k}'] has {len(v)} rows, t_ns has {n}")
        if part == "imu":
            for k in ("gyro", "accel"):
                if d[k].shape != (n, 3):
                    raise ValueError(f"scenario['imu']['{k}'] must be (n, 3), got {d[k].shape}")
        if part == "attitude":
            if "euler" not in d and "quat" not in d:
                raise ValueError("scenario['attitude'] needs 'euler' (n,3) rad or 'quat' (n,4)")
            if "euler" not in d:
                d["euler"] = quat_to_euler(d["quat"])
        out[part] = d
    return out


# ====================================================================== emulator
class VehicleEmulator:
    """One emulated vehicle on one link.

    Parameters
    ----------
    link : ``udpout:HOST:PORT`` or ``tcpin:HOST:PORT``
    scenario : scenario dict (module docstring); or
    tlog : a ``.tlog`` to replay (exactly one of the two)
    speed : pace factor on vehicle/recorded time (2 = twice real time); 0 = as fast as possible
    imu_message : ``HIGHRES_IMU``, ``RAW_IMU`` or ``SCALED_IMU`` (scenario mode)
    autopilot : ``"ardupilot"`` or ``"px4"`` (the HEARTBEAT's autopilot; SIMSTATE only for
        ArduPilot)
    system_id, component_id : MAVLink ids of the vehicle
    wait_request : send only HEARTBEAT until a stream request arrives (ArduPilot on a serial
        port with SRx rates 0); the scenario or recording starts at the first request
    message_interval : answer SET_MESSAGE_INTERVAL (else COMMAND_ACK UNSUPPORTED)
    command_ack : answer COMMAND_LONG at all (False: ignore it silently, as old firmware does)
    signing_key : MAVLink 2 signing key; outgoing packets signed, unsigned incoming refused
    replay_types : replay only these message types (tlog mode)
    skip_systems : do not replay packets from these system ids (ground stations' own packets)
    pause : (start_s, length_s) of vehicle time during which nothing is sent or heard (a radio
        dropout)
    drop : tcpin: (start_s, length_s) of vehicle time: the TCP server closes at start_s and
        listens again on the same port after length_s (what was due meanwhile is not sent)
    reboot : scenario: (start_s, length_s): the autopilot reboots at start_s, silent for
        length_s, then its clock restarts (vehicle time = length_s at the first message)
    duration_s : stop after this much vehicle/recorded time, s
    connect_timeout_s : tcpin: wait this long for the ground station; wait_request: this long
        for a request, s
    """

    def __init__(self, link: str, *, scenario: dict | None = None, tlog: str | Path | None = None,
                 speed: float = 1.0, imu_message: str = "HIGHRES_IMU", autopilot: str = "ardupilot",
                 system_id: int = 1, component_id: int = 1, wait_request: bool = False,
                 message_interval: bool = True, command_ack: bool = True,
                 signing_key: bytes | str | None = None,
                 replay_types=None, skip_systems=(255,), pause: tuple[float, float] | None = None,
                 drop: tuple[float, float] | None = None,
                 reboot: tuple[float, float] | None = None,
                 duration_s: float | None = None, connect_timeout_s: float = 30.0, log=None):
        if (scenario is None) == (tlog is None):
            raise ValueError("give exactly one of scenario= or tlog=")
        if not (speed >= 0):
            raise ValueError(f"speed must be >= 0 (0: as fast as possible), got {speed!r}")
        if imu_message not in ("HIGHRES_IMU", "RAW_IMU", "SCALED_IMU"):
            raise ValueError("imu_message must be HIGHRES_IMU, RAW_IMU or SCALED_IMU")
        if autopilot not in AUTOPILOT_CHOICES:
            raise ValueError(f"autopilot must be one of {sorted(AUTOPILOT_CHOICES)}")
        if not link.startswith(("udpout:", "tcpin:")):
            raise ValueError(f"link must be udpout:HOST:PORT or tcpin:HOST:PORT, got {link!r}")
        self.kind = "udp" if parse_endpoint(link).scheme == "udpout" else "tcp"
        self.scenario = check_scenario(scenario) if scenario is not None else None
        self.tlog = Path(tlog) if tlog is not None else None
        if self.tlog is not None and not self.tlog.is_file():
            raise ValueError(f"tlog file not found: {self.tlog}")
        self.speed = float(speed)
        self.imu_message = imu_message
        self.autopilot = autopilot
        self.sysid, self.compid = int(system_id), int(component_id)
        self.wait_request = wait_request
        self.message_interval = message_interval
        self.command_ack = command_ack
        self.replay_ids = None if not replay_types else {_id_of(n) for n in replay_types}
        self.skip_systems = set(skip_systems or ())
        self.pause_ns = _window_ns(pause)
        self.drop_ns = _window_ns(drop)
        self.reboot_ns = _window_ns(reboot)
        if self.drop_ns is not None and self.kind != "tcp":
            raise ValueError("drop is a TCP server fault: use it with tcpin:HOST:PORT")
        if self.reboot_ns is not None and self.scenario is None:
            raise ValueError("reboot needs a scenario (a replayed tlog keeps its own clock)")
        self.boot_ns = 0            # scenario time of the last boot (vehicle time 0)
        self._fault = {"drop": 0, "reboot": 0}   # 0 before, 1 during, 2 after
        self.stall_s = 0.0          # wall time spent waiting for a reconnecting client
        self.duration_ns = None if duration_s is None else int(duration_s * units.S)
        self.connect_timeout = float(connect_timeout_s)
        self.log = log or (lambda s: print(s, file=sys.stderr, flush=True))
        self.link = link
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(link, source_system=self.sysid,
                                               source_component=self.compid, dialect=DIALECT)
        self.mav = self.conn.mav
        self.mav.robust_parsing = True
        if self.kind == "tcp":
            self.conn.write = self._tcp_write   # block instead of dropping when the socket is full
        self.signing = signing_key is not None
        if self.signing:
            setup_signing(self.conn, signing_key)
        self._parser = mavlink2.MAVLink(None)   # to re-pack replayed MAVLink 1 / signed frames
        if self.scenario is not None:
            names = {imu_message, "HEARTBEAT"}
            if "gnss" in self.scenario:
                names.add("GPS_RAW_INT")
            if "attitude" in self.scenario:
                names.add("ATTITUDE")
                if "lat_deg" in self.scenario["attitude"]:
                    names.add("GLOBAL_POSITION_INT")
                if autopilot == "ardupilot":
                    names.add("SIMSTATE")
            self.available = {_id_of(n) for n in names}
        else:
            self.available = None   # a recording: anything may be in it
        self.interval: dict[int, int] = {}   # msg id -> -1 off, 0 every sample, >0 ns
        self.default_interval = -1 if wait_request else 0
        self.last_sent: dict[int, int] = {}
        self.started = not wait_request
        self.sent: dict[str, int] = {}
        self.received: dict[str, int] = {}
        self.stats = {"ignored_commands": 0, "message_interval_requests": 0, "acks_accepted": 0, "acks_denied": 0,
                      "acks_unsupported": 0, "data_stream_requests": 0, "paused_packets": 0,
                      "unsent": 0, "decimated": 0, "skipped_systems": 0, "dropped_packets": 0,
                      "tcp_drops": 0, "reboot_packets": 0, "reboots": 0}
        self.client_gone = False

    # ---------------------------------------------------------------- transport
    @property
    def port(self) -> int:
        """The local port (tcpin: the listening port, useful with port 0)."""
        sock = self.conn.listen if self.kind == "tcp" else self.conn.port
        return sock.getsockname()[1]

    def _tcp_write(self, buf) -> None:
        sock = self.conn.port
        if sock is None:
            self.stats["unsent"] += 1
            return
        view = memoryview(bytes(buf))
        while view:
            try:
                n = sock.send(view)
                view = view[n:]
            except BlockingIOError:
                select.select([], [sock], [], 1.0)
            except OSError:
                self.client_gone = True
                self.stats["unsent"] += 1
                return

    def _fd(self):
        if self.kind == "tcp":
            return self.conn.port if self.conn.port is not None else self.conn.listen
        return self.conn.port

    def _wait(self, timeout: float) -> None:
        if timeout > 0:
            try:
                select.select([self._fd()], [], [], timeout)
            except (OSError, ValueError):
                time.sleep(min(timeout, 0.01))

    def _count(self, name: str) -> None:
        self.sent[name] = self.sent.get(name, 0) + 1

    # ---------------------------------------------------------------- incoming
    def _incoming(self, listen: bool = True) -> None:
        for _ in range(1000):
            try:
                m = self.conn.recv_msg()
            except OSError:
                return
            if m is None:
                return
            t = m.get_type()
            if t == "BAD_DATA" or not listen:
                continue
            self.received[t] = self.received.get(t, 0) + 1
            if t == "COMMAND_LONG" and m.target_system in (0, self.sysid):
                self._on_command(m)
            elif t == "REQUEST_DATA_STREAM" and m.target_system in (0, self.sysid):
                self._on_data_stream(m)

    def _ack(self, m, result: int) -> None:
        self.mav.command_ack_send(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())

    def _on_command(self, m) -> None:
        if not self.command_ack:
            self.stats["ignored_commands"] += 1
            return
        if m.command != mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._ack(m, mavlink2.MAV_RESULT_UNSUPPORTED)
            self.stats["acks_unsupported"] += 1
            return
        self.stats["message_interval_requests"] += 1
        if not self.message_interval:
            self._ack(m, mavlink2.MAV_RESULT_UNSUPPORTED)
            self.stats["acks_unsupported"] += 1
            return
        mid = int(round(m.param1))
        if self.available is not None and mid not in self.available:
            self._ack(m, mavlink2.MAV_RESULT_DENIED)
            self.stats["acks_denied"] += 1
            return
        us = m.param2
        self.interval[mid] = -1 if us < 0 else 0 if us == 0 else int(us * units.US)
        self._ack(m, mavlink2.MAV_RESULT_ACCEPTED)
        self.stats["acks_accepted"] += 1
        self._start()

    def _on_data_stream(self, m) -> None:
        self.stats["data_stream_requests"] += 1
        groups = DATA_STREAM_GROUPS.keys() if m.req_stream_id == mavlink2.MAV_DATA_STREAM_ALL \
            else [m.req_stream_id]
        for g in groups:
            for name in DATA_STREAM_GROUPS.get(g, ()):
                mid = _id_of(name)
                if not m.start_stop or m.req_message_rate <= 0:
                    self.interval[mid] = -1
                else:
                    self.interval[mid] = int(units.S / m.req_message_rate)
        self._start()

    def _start(self) -> None:
        if not self.started:
            self.started = True
            self.log("emulator: stream request received, starting")

    # ---------------------------------------------------------------- sending
    def _wanted(self, mid: int, t_ns: int) -> bool:
        iv = self.interval.get(mid, self.default_interval)
        if iv < 0:
            return False
        if iv > 0:
            last = self.last_sent.get(mid)
            if last is not None and t_ns - last < 0.95 * iv:
                self.stats["decimated"] += 1
                return False
        self.last_sent[mid] = t_ns
        return True

    def _heartbeat(self) -> None:
        mtype = mavlink2.MAV_TYPE_QUADROTOR
        self.mav.heartbeat_send(mtype, AUTOPILOT_CHOICES[self.autopilot],
                                mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                mavlink2.MAV_STATE_ACTIVE)
        self._count("HEARTBEAT")

    def _events(self):
        """(t_ns, kind, index) of the scenario in time order, plus 1 Hz heartbeats."""
        sc = self.scenario
        parts = [(sc["imu"]["t_ns"], 0)]
        if "gnss" in sc:
            parts.append((sc["gnss"]["t_ns"], 1))
        if "attitude" in sc:
            parts.append((sc["attitude"]["t_ns"], 2))
        t0 = int(sc["imu"]["t_ns"][0]) if len(sc["imu"]["t_ns"]) else 0
        t_end = max(int(p[0][-1]) for p in parts if len(p[0])) if any(len(p[0]) for p in parts) \
            else t0
        hb = np.arange(t0, t_end + 1, units.S, dtype=np.int64)
        parts.append((hb, 3))
        t = np.concatenate([p[0] for p in parts])
        kind = np.concatenate([np.full(len(p[0]), p[1], np.int8) for p in parts])
        idx = np.concatenate([np.arange(len(p[0])) for p in parts])
        # heartbeat first at equal times, then imu, gnss, attitude
        order = np.lexsort((np.where(kind == 3, -1, kind), t))
        for j in order:
            yield int(t[j]), int(kind[j]), int(idx[j])

    def _send_scenario(self, kind: int, i: int, t_ns: int) -> None:
        sc = self.scenario
        vt = t_ns - self.boot_ns        # the vehicle's clock: since its last (re)boot
        if kind == 3:
            self._heartbeat()
            return
        if kind == 0:
            mid = _id_of(self.imu_message)
            if not self._wanted(mid, vt):
                return
            d = sc["imu"]
            g, a = d["gyro"][i], d["accel"][i]
            temp = float(d["temperature_c"][i]) if "temperature_c" in d else float("nan")
            if self.imu_message == "HIGHRES_IMU":
                self.mav.highres_imu_send(vt // units.US, a[0], a[1], a[2], g[0], g[1], g[2],
                                          0.0, 0.0, 0.0, 0.0, 0.0, 0.0, temp, 0x103F, 0)
            else:
                gi = [int(np.clip(round(x / units.MRAD_PER_S), -32768, 32767)) for x in g]
                ai = [int(np.clip(round(x / units.MG), -32768, 32767)) for x in a]
                ct = 0 if math.isnan(temp) else int(round(temp / units.CENTI)) or 1
                if self.imu_message == "RAW_IMU":
                    self.mav.raw_imu_send(vt // units.US, ai[0], ai[1], ai[2], gi[0], gi[1],
                                          gi[2], 0, 0, 0, 0, ct)
                else:
                    self.mav.scaled_imu_send((vt // units.MS) & 0xFFFFFFFF, ai[0], ai[1], ai[2],
                                             gi[0], gi[1], gi[2], 0, 0, 0, ct)
            self._count(self.imu_message)
        elif kind == 1:
            if not self._wanted(mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, vt):
                return
            d = sc["gnss"]
            vel = d["vel_ned"][i] if "vel_ned" in d else (np.nan, np.nan, np.nan)
            spd = math.hypot(vel[0], vel[1])
            cog = (math.degrees(math.atan2(vel[1], vel[0])) % 360.0) if spd > 0 else 0.0
            def acc(key, scale):
                v = d[key][i] if key in d else np.nan
                return 0 if not np.isfinite(v) else int(round(v / scale))
            fix = int(d["fix_type"][i]) if "fix_type" in d else 3
            sats = int(d["num_sats"][i]) if "num_sats" in d else 255
            lat = int(round(d["lat_deg"][i] / units.DEG_E7_TO_DEG))
            lon = int(round(d["lon_deg"][i] / units.DEG_E7_TO_DEG))
            alt = int(round(d["alt_m"][i] / units.MM))
            self.mav.gps_raw_int_send(vt // units.US, fix, lat, lon, alt, 121, 200,
                                      int(round(spd / units.CM)) if np.isfinite(spd) else 0xFFFF,
                                      int(round(cog * 100)) % 36000, sats, alt,
                                      acc("h_acc_m", units.MM), acc("v_acc_m", units.MM),
                                      acc("s_acc_mps", units.MM), 0, 0)
            self._count("GPS_RAW_INT")
        elif kind == 2:
            d = sc["attitude"]
            e = d["euler"][i]
            imu = sc["imu"]
            j = min(int(np.searchsorted(imu["t_ns"], t_ns)), len(imu["t_ns"]) - 1)
            g, a = imu["gyro"][j], imu["accel"][j]
            if self._wanted(mavlink2.MAVLINK_MSG_ID_ATTITUDE, vt):
                self.mav.attitude_send((vt // units.MS) & 0xFFFFFFFF, e[0], e[1], e[2],
                                       g[0], g[1], g[2])
                self._count("ATTITUDE")
            if "lat_deg" in d and self._wanted(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, vt):
                self._global_position(d, i, t_ns, vt, e[2])
            if self.autopilot == "ardupilot" and self._wanted(mavlink2.MAVLINK_MSG_ID_SIMSTATE, vt):
                lat = int(round(d["lat_deg"][i] / units.DEG_E7_TO_DEG)) if "lat_deg" in d else 0
                lon = int(round(d["lon_deg"][i] / units.DEG_E7_TO_DEG)) if "lon_deg" in d else 0
                self.mav.simstate_send(e[0], e[1], e[2], a[0], a[1], a[2], g[0], g[1], g[2],
                                       lat, lon)
                self._count("SIMSTATE")

    def _global_position(self, d: dict, i: int, t_ns: int, vt: int, yaw: float) -> None:
        """GLOBAL_POSITION_INT: the scenario's position and the GNSS velocity nearest in time
        (1e-7 deg, mm MSL, cm/s NED, heading cdeg)."""
        vel = (0.0, 0.0, 0.0)
        g = self.scenario.get("gnss")
        if g is not None and "vel_ned" in g and len(g["t_ns"]):
            j = min(int(np.searchsorted(g["t_ns"], t_ns)), len(g["t_ns"]) - 1)
            vel = np.nan_to_num(g["vel_ned"][j])
        alt = d["alt_m"][i] if "alt_m" in d else 0.0
        cm = [int(round(v / units.CM)) for v in vel]
        self.mav.global_position_int_send(
            (vt // units.MS) & 0xFFFFFFFF, int(round(d["lat_deg"][i] / units.DEG_E7_TO_DEG)),
            int(round(d["lon_deg"][i] / units.DEG_E7_TO_DEG)), int(round(alt / units.MM)), 0,
            cm[0], cm[1], cm[2], int(round(math.degrees(yaw) * 100)) % 36000)
        self._count("GLOBAL_POSITION_INT")

    def _send_frame(self, frame: bytes, t_ns: int) -> None:
        v2 = frame[0] == 0xFD
        if v2:
            mid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
            src = frame[5]
        else:
            mid, src = frame[5], frame[3]
        if src in self.skip_systems:
            self.stats["skipped_systems"] += 1
            return
        if self.replay_ids is not None and mid not in self.replay_ids:
            return
        # a recording keeps its own rates: a request switches a message on or off (interval
        # -1); decimating by arrival time would drop the bursts radios deliver
        if mid != mavlink2.MAVLINK_MSG_ID_HEARTBEAT and \
                self.interval.get(mid, self.default_interval) < 0:
            return
        if v2 and not self.signing:
            self.conn.write(frame)   # verbatim: original ids, sequence and CRC
        else:
            try:
                m = self._parser.decode(bytearray(frame))
            except mavlink2.MAVError:
                self.stats["unsent"] += 1
                return
            mav = self.mav
            keep = (mav.srcSystem, mav.srcComponent, mav.seq)
            mav.srcSystem, mav.srcComponent, mav.seq = m.get_srcSystem(), m.get_srcComponent(), \
                m.get_seq()
            try:
                self.conn.write(m.pack(mav))
            finally:
                mav.srcSystem, mav.srcComponent, mav.seq = keep
        self._count(_name_of(mid))

    # ---------------------------------------------------------------- main loop
    def _wait_client(self) -> bool:
        deadline = time.monotonic() + self.connect_timeout
        while self.conn.port is None:
            if time.monotonic() > deadline:
                return False
            self.conn.recv()          # accepts a pending connection
            if self.conn.port is None:
                self._wait(0.05)
        return True

    def _wait_for_request(self) -> bool:
        deadline = time.monotonic() + self.connect_timeout
        next_hb = 0.0
        while not self.started:
            now = time.monotonic()
            if now > deadline or self.client_gone:
                return False
            if now >= next_hb:
                self._heartbeat()
                next_hb = now + 1.0
            self._incoming()
            if not self.started:
                self._wait(min(0.05, max(next_hb - time.monotonic(), 0.001)))
        return True

    def run(self) -> dict:
        """Send the scenario or the recording; return the summary (what was sent and heard)."""
        t_wall0 = time.monotonic()
        reason = "finished"
        if self.kind == "tcp" and not self._wait_client():
            return self._summary("no ground station connected", t_wall0)
        if self.wait_request and not self._wait_for_request():
            return self._summary("no stream request", t_wall0)
        if self.scenario is not None:
            events = ((t, k, i, None) for t, k, i in self._events())
        else:
            events = ((ts * units.US, 4, 0, fr) for ts, fr in iter_tlog_frames(self.tlog))
        start_t = None
        wall0 = time.monotonic()
        n = 0
        for t_ns, kind, i, frame in events:
            if start_t is None:
                start_t = t_ns
            rel = t_ns - start_t
            if self.duration_ns is not None and rel > self.duration_ns:
                break
            if self.speed > 0:
                due = wall0 + rel / units.S / self.speed
                while True:
                    self._incoming(listen=not self._paused(rel))
                    now = time.monotonic()
                    if now >= due:
                        break
                    self._wait(min(due - now, 0.05))
            else:
                n += 1
                if n % 256 == 0:
                    self._incoming()
            if self.client_gone:
                reason = "ground station disconnected"
                break
            if self._paused(rel):
                self.stats["paused_packets"] += 1
                continue
            if self.drop_ns is not None:
                down = self._dropped(rel)
                wall0 += self.stall_s       # the wait for the client is not vehicle time
                self.stall_s = 0.0
                if self.client_gone:
                    reason = "ground station did not come back after the drop"
                    break
                if down:
                    continue
            if self.reboot_ns is not None and self._rebooting(rel, start_t):
                continue
            if frame is not None:
                self._send_frame(frame, t_ns)
            else:
                self._send_scenario(kind, i, t_ns)
        self._incoming()
        return self._summary(reason, t_wall0)

    def _paused(self, rel_ns: int) -> bool:
        return self.pause_ns is not None and self.pause_ns[0] <= rel_ns < self.pause_ns[1]

    def _phase(self, name: str, window: tuple[int, int], rel_ns: int) -> int:
        """Advance fault ``name`` to its phase at ``rel_ns``; returns the new phase if it
        changed (1: started, 2: ended), else 0."""
        now = 0 if rel_ns < window[0] else 1 if rel_ns < window[1] else 2
        if now <= self._fault[name]:
            return 0
        self._fault[name] = now
        return now

    def _dropped(self, rel_ns: int) -> bool:
        """The TCP server's drop: True while it is down (the event is not sent)."""
        change = self._phase("drop", self.drop_ns, rel_ns)
        if change and not self.stats["tcp_drops"]:
            self.stats["tcp_drops"] += 1
            self.log("emulator: TCP server closing")
            self._listen_addr = self.conn.listen.getsockname()   # the port chosen for port 0
            for sock in (self.conn.port, self.conn.listen):
                if sock is not None:
                    sock.close()
            self.conn.port = None
        if change == 2:
            self.log("emulator: TCP server listening again")
            self._listen_again()
        if self._fault["drop"] == 1:
            self.stats["dropped_packets"] += 1
            return True
        return False

    def _listen_again(self) -> None:
        """Listen on the same address again and wait for the ground station to reconnect."""
        import socket as _socket

        lst = _socket.socket(_socket.AF_INET, _socket.SOCK_STREAM)
        lst.setsockopt(_socket.SOL_SOCKET, _socket.SO_REUSEADDR, 1)
        lst.bind(self._listen_addr)
        lst.listen(1)
        lst.setblocking(False)
        self.conn.listen = lst
        self.conn.fd = lst.fileno()
        t0 = time.monotonic()
        if not self._wait_client():
            self.client_gone = True
        self.stall_s += time.monotonic() - t0

    def _rebooting(self, rel_ns: int, start_t: int) -> bool:
        """The autopilot's reboot: True while it boots (silent, deaf); at its end the clock,
        the sequence numbers and the stream requests start again."""
        change = self._phase("reboot", self.reboot_ns, rel_ns)
        if change and not self.stats["reboots"]:
            self.stats["reboots"] += 1
            self.log("emulator: rebooting")
        if change == 2:
            self.boot_ns = start_t + self.reboot_ns[0]
            self.mav.seq = 0
            self.interval.clear()
            self.last_sent.clear()
            self.log("emulator: booted")
        if self._fault["reboot"] == 1:
            self.stats["reboot_packets"] += 1
            return True
        return False

    def _summary(self, reason: str, t_wall0: float) -> dict:
        sg = self.mav.signing
        return {"event": "done", "reason": reason, "sent": dict(self.sent),
                "sent_total": sum(self.sent.values()), "received": dict(self.received),
                "stats": dict(self.stats), "wall_s": time.monotonic() - t_wall0,
                "signing": {"enabled": self.signing, "good": sg.goodsig_count,
                            "bad": sg.badsig_count, "rejected": sg.reject_count}}

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:
            pass


def _window_ns(window) -> tuple[int, int] | None:
    """(start, end) ns of a (start_s, length_s) fault window, or None."""
    if not window:
        return None
    start, length = float(window[0]), float(window[1])
    if not (start >= 0 and length > 0):
        raise ValueError(f"a fault window needs start >= 0 s and length > 0 s, got {window!r}")
    return int(start * units.S), int((start + length) * units.S)


# ====================================================================== command line
def _hostport(value: str, default_host: str | None = None) -> tuple[str, int]:
    hp = host_port(value, default_host)
    if hp is None:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT{' or PORT' if default_host else ''}, "
                                         f"got {value!r}")
    return hp


FAULTS = (
    ("pause", 1.0, "go silent at S s of vehicle time (a radio dropout)", "length of the silence"),
    ("drop", 2.0, "--tcp-listen: close the TCP server at S s of vehicle time, and listen again "
                  "on the same port after --drop-for", "how long the TCP server stays away"),
    ("reboot", 2.0, "scenario: reboot the autopilot at S s of vehicle time (its clock restarts "
                    "from 0, stream requests are forgotten)",
     "boot time during which the vehicle is silent"),
)
"""The command line's faults: (name, default length s, help of --NAME-at, of --NAME-for)."""


def build_parser(prog: str = "imuflow mavlink-emulate") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog,
        description="Emulate a MAVLink 2 vehicle over UDP or TCP: fly a small built-in scenario "
                    "or replay a .tlog, and answer stream requests (SET_MESSAGE_INTERVAL with "
                    "COMMAND_ACK, REQUEST_DATA_STREAM) as ArduPilot does. Prints a JSON line "
                    "when ready and a JSON summary of what was sent and received at the end.",
        epilog="examples:\n"
               "  %(prog)s --udp-out 127.0.0.1:14550 --scenario level --rate 100 --duration 60\n"
               "  %(prog)s --tcp-listen 5760 --tlog flight.tlog --speed 10\n"
               "  %(prog)s --udp-out 127.0.0.1:14550 --wait-request --no-message-interval\n"
               "then point a ground station (or `source_mavlink`) at udpin:127.0.0.1:14550 or "
               "tcp:127.0.0.1:5760.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    link = p.add_mutually_exclusive_group(required=True)
    link.add_argument("--udp-out", metavar="HOST:PORT", type=_hostport,
                      help="send to a ground station listening on HOST:PORT (it replies to us)")
    link.add_argument("--tcp-listen", metavar="[HOST:]PORT",
                      type=lambda v: _hostport(v, "127.0.0.1"),
                      help="listen for one ground station on TCP (host default 127.0.0.1; port 0 "
                           "picks a free port, reported in the ready line)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--tlog", metavar="FILE", help="replay this MAVLink .tlog")
    src.add_argument("--scenario", choices=("static", "level", "turn"), default="static",
                     help="built-in scenario: at rest, straight level flight, or a coordinated "
                          "level turn (default static)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="pace factor on vehicle/recorded time; 0 = as fast as possible (default 1)")
    p.add_argument("--rate", type=float, default=50.0, metavar="HZ",
                   help="scenario IMU rate, Hz (default 50)")
    p.add_argument("--gnss-rate", type=float, default=5.0, metavar="HZ",
                   help="scenario GNSS rate, Hz (default 5)")
    p.add_argument("--attitude-rate", type=float, default=10.0, metavar="HZ",
                   help="scenario ATTITUDE/SIMSTATE rate, Hz (default 10)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="scenario length, or stop the replay after S s of recording "
                        "(scenario default 10)")
    p.add_argument("--airspeed", type=float, default=20.0, metavar="M/S",
                   help="level scenario ground speed, m/s (default 20)")
    p.add_argument("--heading", type=float, default=0.0, metavar="DEG",
                   help="scenario heading, deg from north (default 0)")
    p.add_argument("--turn-rate", type=float, default=3.0, metavar="DEG/S",
                   help="turn scenario heading rate, deg/s (default 3)")
    p.add_argument("--seed", type=int, default=0, help="scenario noise seed (default 0)")
    p.add_argument("--imu", choices=sorted(IMU_CHOICES), default="highres",
                   help="IMU message: highres = HIGHRES_IMU (SI floats), raw = RAW_IMU and "
                        "scaled = SCALED_IMU (ArduPilot units mG, mrad/s) (default highres)")
    p.add_argument("--autopilot", choices=sorted(AUTOPILOT_CHOICES), default="ardupilot",
                   help="autopilot in the HEARTBEAT (SIMSTATE only for ardupilot; default ardupilot)")
    p.add_argument("--system-id", type=int, default=1, help="vehicle MAVLink system id (default 1)")
    p.add_argument("--component-id", type=int, default=1, help="component id (default 1)")
    p.add_argument("--wait-request", action="store_true",
                   help="send only HEARTBEAT until a stream request arrives")
    p.add_argument("--no-message-interval", action="store_true",
                   help="answer SET_MESSAGE_INTERVAL with MAV_RESULT_UNSUPPORTED (a ground "
                        "station must fall back to REQUEST_DATA_STREAM)")
    p.add_argument("--no-command-ack", action="store_true",
                   help="ignore COMMAND_LONG silently (no COMMAND_ACK), as old firmware does")
    p.add_argument("--types", metavar="LIST", default=None,
                   help="tlog replay: only these comma-separated message types")
    p.add_argument("--signing-key", metavar="KEY", default=None,
                   help="MAVLink 2 signing key: 64 hex digits or a passphrase (SHA-256)")
    # the faults, each at a vehicle time and for a while
    for fault, length, what, lasting in FAULTS:
        p.add_argument(f"--{fault}-at", type=float, default=None, metavar="S", help=what)
        p.add_argument(f"--{fault}-for", type=float, default=length, metavar="S",
                       help=f"{lasting}, s (default {length:g})")
    p.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                   help="wait this long for a TCP client or a stream request, s (default 30)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Command-line entry for ``imuflow mavlink-emulate``; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        if args.udp_out:
            link = f"udpout:{args.udp_out[0]}:{args.udp_out[1]}"
        else:
            link = f"tcpin:{args.tcp_listen[0]}:{args.tcp_listen[1]}"
        scenario = None
        if not args.tlog:
            dur = 10.0 if args.duration is None else args.duration
            make = {"static": static_scenario, "level": level_scenario,
                    "turn": turn_scenario}[args.scenario]
            kw = dict(duration_s=dur, rate_hz=args.rate, gnss_rate_hz=args.gnss_rate,
                      attitude_rate_hz=args.attitude_rate, seed=args.seed)
            if args.scenario == "turn":
                kw.update(speed_mps=args.airspeed, heading_deg=args.heading,
                          turn_rate_deg_s=args.turn_rate)
            elif args.scenario == "level":
                kw.update(speed_mps=args.airspeed, heading_deg=args.heading)
            else:
                kw.update(yaw_deg=args.heading)
            scenario = make(**kw)
        emu = VehicleEmulator(
            link, scenario=scenario, tlog=args.tlog, speed=args.speed,
            imu_message=IMU_CHOICES[args.imu], autopilot=args.autopilot,
            system_id=args.system_id, component_id=args.component_id,
            wait_request=args.wait_request, message_interval=not args.no_message_interval,
            command_ack=not args.no_command_ack,
            signing_key=args.signing_key,
            replay_types=[s.strip() for s in args.types.split(",") if s.strip()] if args.types else None,
            **{f: None if getattr(args, f"{f}_at") is None else
               (getattr(args, f"{f}_at"), getattr(args, f"{f}_for")) for f, *_ in FAULTS},
            duration_s=args.duration if args.tlog else None,
            connect_timeout_s=args.connect_timeout)
    except (ValueError, OSError) as e:
        print(f"imuflow mavlink-emulate: error: {e}", file=sys.stderr)
        return 2
    try:
        ready = {"event": "ready", "link": link, "port": emu.port if emu.kind == "tcp" else None,
                 "source": str(args.tlog) if args.tlog else args.scenario}
        print(json.dumps(ready), flush=True)
        summary = emu.run()
    except KeyboardInterrupt:
        summary = emu._summary("interrupted", time.monotonic())
    finally:
        emu.close()
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

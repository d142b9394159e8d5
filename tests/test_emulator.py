"""The MAVLink vehicle emulator against the live MavlinkLink: real processes, real sockets.

Each emulator is a separate process (``python -m imuflow.io.emulator``) that prints a JSON
"ready" line and a JSON summary of what it sent and heard. The link listens on a port the OS
chose (port 0); synchronisation is on packets and on the emulator's exit, with generous
timeouts, never on sleeps. Every process is reaped at the end.
"""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from imuflow.io import emulator as emu_mod  # noqa: E402
from imuflow.io import mavlink as mv  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
TLOG = REPO.parent / "shared" / "data" / "mavlink" / "vtol-quadplane-sitl.tlog"
needs_tlog = pytest.mark.skipif(not TLOG.is_file(), reason=f"shared SITL log absent: {TLOG} "
                                "(a fresh clone has no ../shared/data)")
TIMEOUT = 60.0   # generous: two shared cores


class Emulator:
    def __init__(self, *args: str):
        self.args = [sys.executable, "-m", "imuflow.io.emulator", *args]
        self.proc = subprocess.Popen(self.args, cwd=REPO, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[dict] = []

    def _line(self, timeout: float) -> dict | None:
        r, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not r:
            return None
        line = self.proc.stdout.readline()
        return json.loads(line) if line.strip() else None

    def ready(self, timeout: float = TIMEOUT) -> dict:
        msg = self._line(timeout)
        assert msg and msg["event"] == "ready", f"emulator not ready: {self.stderr()}"
        return msg

    def done(self) -> bool:
        return self.proc.poll() is not None

    def summary(self, timeout: float = TIMEOUT) -> dict:
        self.proc.wait(timeout)
        out = self.proc.stdout.read()
        lines = [json.loads(x) for x in out.splitlines() if x.strip()]
        assert lines and lines[-1]["event"] == "done", f"no summary: {out!r} {self.stderr()}"
        return lines[-1]

    def stderr(self) -> str:
        if self.proc.poll() is None:
            return "(running)"
        return self.proc.stderr.read() if self.proc.stderr else ""

    def reap(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(30)
        for f in (self.proc.stdout, self.proc.stderr):
            if f:
                f.close()


@pytest.fixture
def emulators():
    made: list[Emulator] = []

    def start(*args):
        e = Emulator(*args)
        made.append(e)
        return e

    yield start
    for e in made:
        e.reap()


@pytest.fixture
def links():
    made: list[mv.MavlinkLink] = []

    def open_(*args, **kw):
        link = mv.MavlinkLink(*args, **kw)
        made.append(link)
        return link

    yield open_
    for link in made:
        link.close()


def pump(link: mv.MavlinkLink, until, timeout: float = TIMEOUT, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while not until():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}; status {link.status()}")
        link.poll(0.1)


def run_to_end(link, emu: Emulator, parts: list | None = None, timeout: float = TIMEOUT) -> dict:
    """Pump the link until the emulator has finished and every packet it sent has arrived."""
    def collect():
        d = link.drain()
        if d and parts is not None:
            parts.append(d)

    deadline = time.monotonic() + timeout
    while not emu.done():
        assert time.monotonic() < deadline, "emulator did not finish"
        link.poll(0.1)
        collect()
    summary = emu.summary()
    sent = {k: v for k, v in summary["sent"].items()}

    def arrived():
        got = link.decoder.message_counts
        return all(got.get(k, 0) >= n for k, n in sent.items())

    pump(link, arrived, timeout=20.0, what=f"all sent packets {sent}")
    collect()
    if parts is not None:
        d = link.drain(final=True)
        if d:
            parts.append(d)
    return summary


def udp_link(links, **kw) -> tuple[mv.MavlinkLink, int]:
    link = links("udpin:127.0.0.1:0", **kw)
    return link, link.address[1]


def file_counts() -> dict[str, int]:
    counts = {}
    m = mavutil.mavlink_connection(str(TLOG), dialect="ardupilotmega")
    try:
        while (msg := m.recv_match()) is not None:
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    finally:
        m.close()
    return counts


# ---------------------------------------------------------------------------- scenario over UDP
def test_udp_scenario_counts_and_values_match_what_was_sent(emulators, links):
    link, port = udp_link(links, request_streams=False)
    emu = emulators("--udp-out", f"127.0.0.1:{port}", "--scenario", "level", "--rate", "100",
                    "--duration", "2", "--speed", "4", "--seed", "7")
    emu.ready()
    parts = []
    summary = run_to_end(link, emu, parts)
    b = mv.concat_batches(parts)
    sent = summary["sent"]
    assert len(b["imu0"]["t_ns"]) == sent["HIGHRES_IMU"] == 200
    assert len(b["gnss0"]["t_ns"]) == sent["GPS_RAW_INT"] == 10
    assert len(b["ref_attitude"]["t_ns"]) == sent["ATTITUDE"] == 20
    assert len(b["ref_simstate"]["t_ns"]) == sent["SIMSTATE"] == 20
    assert link.decoder.message_counts["HEARTBEAT"] == sent["HEARTBEAT"]
    assert summary["received"].get("HEARTBEAT", 0) >= 1      # our ground-station heartbeat
    # the same scenario built here: values survive the wire (HIGHRES_IMU floats are float32)
    sc = emu_mod.level_scenario(duration_s=2, rate_hz=100, speed_mps=20.0, seed=7)
    np.testing.assert_array_equal(b["imu0"]["t_ns"], sc["imu"]["t_ns"])
    np.testing.assert_allclose(b["imu0"]["gyro"], sc["imu"]["gyro"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(b["imu0"]["accel"], sc["imu"]["accel"], rtol=1e-6)
    np.testing.assert_allclose(b["gnss0"]["lat_deg"], sc["gnss"]["lat_deg"], atol=1e-7)
    np.testing.assert_allclose(b["gnss0"]["vel_ned"][:, :2], sc["gnss"]["vel_ned"][:, :2], atol=0.01)
    np.testing.assert_allclose(b["gnss0"]["h_acc_m"], 1.5)
    c = link.counters
    assert c["bad_crc"] == c["garbage_bytes"] == c["lost_packets"] == 0


def test_stream_request_handshake_is_answered_and_sets_the_rate(emulators, links):
    link, port = udp_link(links, rate_hz=25.0)
    emu = emulators("--udp-out", f"127.0.0.1:{port}", "--scenario", "static", "--rate", "100",
                    "--duration", "2", "--speed", "4", "--wait-request")
    emu.ready()
    parts = []
    summary = run_to_end(link, emu, parts)
    req = link.status()["stream_request"]
    assert req["method"] == "SET_MESSAGE_INTERVAL" and req["state"] == "done"
    assert set(req["accepted"]) == {"HIGHRES_IMU", "GPS_RAW_INT", "ATTITUDE", "SIMSTATE",
                                    "GLOBAL_POSITION_INT"}
    assert req["rejected"]["RAW_IMU"] == mavlink2.MAV_RESULT_DENIED
    st = summary["stats"]
    assert st["message_interval_requests"] == len(mv.DEFAULT_MESSAGES)
    assert st["acks_accepted"] == 5
    b = mv.concat_batches(parts)
    assert len(b["imu0"]["t_ns"]) == summary["sent"]["HIGHRES_IMU"]
    assert 40 <= summary["sent"]["HIGHRES_IMU"] <= 51          # 100 Hz decimated to 25 Hz
    assert np.median(np.diff(b["imu0"]["t_ns"])) == 40_000_000


def test_no_set_message_interval_falls_back_to_request_data_stream(emulators, links):
    link, port = udp_link(links, rate_hz=50.0)
    emu = emulators("--udp-out", f"127.0.0.1:{port}", "--scenario", "static", "--rate", "100",
                    "--duration", "2", "--speed", "2", "--wait-request", "--no-message-interval")
    emu.ready()
    parts = []
    summary = run_to_end(link, emu, parts)
    req = link.status()["stream_request"]
    assert req["method"] == "REQUEST_DATA_STREAM"
    assert summary["stats"]["acks_unsupported"] == 1
    assert summary["stats"]["data_stream_requests"] >= 5
    b = mv.concat_batches(parts)
    assert len(b["imu0"]["t_ns"]) == summary["sent"]["HIGHRES_IMU"] > 0
    assert np.median(np.diff(b["imu0"]["t_ns"])) == 20_000_000    # RAW_SENSORS at 50 Hz


def test_no_command_ack_at_all_falls_back_after_the_ack_timeout(emulators, links):
    link, port = udp_link(links, rate_hz=50.0, ack_timeout_s=0.2, ack_retries=1)
    emu = emulators("--udp-out", f"127.0.0.1:{port}", "--scenario", "static", "--rate", "50",
                    "--duration", "2", "--speed", "2", "--wait-request", "--no-command-ack")
    emu.ready()
    parts = []
    summary = run_to_end(link, emu, parts)
    req = link.status()["stream_request"]
    assert req["method"] == "REQUEST_DATA_STREAM" and req["unanswered"] == ["HIGHRES_IMU"]
    assert summary["stats"]["ignored_commands"] == 2          # the request and one resend
    assert len(mv.concat_batches(parts)["imu0"]["t_ns"]) == summary["sent"]["HIGHRES_IMU"] > 0


# ---------------------------------------------------------------------------- tlog replay
@needs_tlog
def test_tlog_replay_over_udp_gives_the_file_sample_counts(emulators, links):
    expect = file_counts()
    link, port = udp_link(links, decoder=mv.MavlinkDecoder(reorder_window_s=5.0))
    emu = emulators("--udp-out", f"127.0.0.1:{port}", "--tlog", str(TLOG), "--speed", "100",
                    "--types", "RAW_IMU,SCALED_IMU2,GPS_RAW_INT,ATTITUDE,HEARTBEAT")
    emu.ready()
    parts = []
    run_to_end(link, emu, parts)
    b = mv.concat_batches(parts)
    assert len(b["imu0"]["t_ns"]) == expect["RAW_IMU"] == 795
    assert len(b["imu1"]["t_ns"]) == expect["SCALED_IMU2"] == 796
    assert len(b["gnss0"]["t_ns"]) == expect["GPS_RAW_INT"] == 799
    assert len(b["ref_attitude"]["t_ns"]) == expect["ATTITUDE"]
    assert abs(np.linalg.norm(b["imu0"]["accel"][0]) - 9.8) < 0.15
    assert link.counters["backwards_time"] == 0


@needs_tlog
def test_tlog_replay_over_tcp_delivers_every_message(emulators, links):
    expect = file_counts()
    emu = emulators("--tcp-listen", "0", "--tlog", str(TLOG), "--speed", "0")
    port = emu.ready()["port"]
    link = links(f"tcp:127.0.0.1:{port}", decoder=mv.MavlinkDecoder(reorder_window_s=5.0))
    parts = []
    summary = run_to_end(link, emu, parts)
    got = dict(link.decoder.message_counts)
    st = summary["stats"]
    answers = st["acks_accepted"] + st["acks_denied"] + st["acks_unsupported"]
    assert answers == len(mv.DEFAULT_MESSAGES)     # our stream requests, each acknowledged
    # every message of the file arrived, plus the emulator's answers to our requests
    assert got == dict(expect, COMMAND_ACK=expect.get("COMMAND_ACK", 0) + answers)
    b = mv.concat_batches(parts)
    for stream, mtype in (("imu0", "RAW_IMU"), ("imu1", "SCALED_IMU2"), ("gnss0", "GPS_RAW_INT"),
                          ("ref_attitude", "ATTITUDE")):
        assert len(b[stream]["t_ns"]) == expect[mtype], stream
    # AHRS2 and SIMSTATE carry no time: it is inferred from the latest timed message plus the
    # arrival-time difference. Replayed as fast as possible, a TCP read delivers many packets at
    # one arrival time, and where the log lost the ATTITUDE before one (sequence gap) two get
    # the same time: the later is dropped as a duplicate, and counted.
    # the emulator hung up at the end: seen, reported, and no busy loop on the dead socket
    pump(link, lambda: any(e == "tcp connection closed by the vehicle"
                           for _, e in link.status()["events"]), timeout=20, what="tcp close")
    t0 = time.process_time()
    link.poll(0.3)
    assert time.process_time() - t0 < 0.15
    untimed = len(b["ref_ahrs2"]["t_ns"]) + len(b["ref_simstate"]["t_ns"])
    assert untimed + link.counters["duplicates"] == expect["AHRS2"] + expect["SIMSTATE"]
    assert link.counters["duplicates"] <= 4


# ---------------------------------------------------------------------------- faults on the wire
def test_garbage_and_corrupt_crc_in_a_udp_stream_are_counted(links):
    link, port = udp_link(links, request_streams=False, heartbeat_hz=0)
    snd = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)

    def packet(ms):
        buf = bytes(snd.scaled_imu2_encode(ms, 0, 0, -1000, 0, 0, 0, 0, 0, 0, 0).pack(snd))
        snd.seq = (snd.seq + 1) % 256
        return buf

    garbage = bytes(range(20, 33))            # 13 bytes without a MAVLink start byte
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        dest = ("127.0.0.1", port)
        good = 0
        for k in range(40):
            ms = 1000 + 20 * k
            if k % 8 == 3:                    # a corrupted CRC
                bad = bytearray(packet(ms))
                bad[-2] ^= 0x5A
                sock.sendto(bytes(bad), dest)
            elif k % 8 == 5:                  # garbage alone in a datagram
                sock.sendto(garbage, dest)
            elif k % 8 == 6:                  # garbage then a good packet in one datagram
                sock.sendto(garbage[:5] + packet(ms), dest)
                good += 1
            else:
                sock.sendto(packet(ms), dest)
                good += 1
    finally:
        sock.close()
    pump(link, lambda: link.decoder.message_counts.get("SCALED_IMU2", 0) >= good and
         link.counters["bad_crc"] >= 5 and link.counters["garbage_bytes"] >= 5 * 13 + 5 * 5,
         what="all datagrams")
    c = link.counters
    assert c["bad_crc"] == 5
    assert c["garbage_bytes"] == 5 * 13 + 5 * 5
    assert c["receive_errors"] == 5 + 5 + 5    # pymavlink's own count: one per bad run
    b = link.drain(final=True)["imu1"]
    assert len(b["t_ns"]) == good == 30
    assert np.all(np.abs(b["accel"][:, 2] + 9.80665) < 1e-9)


def test_signing_accepts_signed_and_refuses_unsigned(emulators, links):
    key = "imuflow test key"
    # 1. both sides share the key: everything decodes, signatures checked
    link, port = udp_link(links, signing_key=key)
    emu = emulators("--udp-out", f"127.0.0.1:{port}", "--scenario", "static", "--rate", "50",
                    "--duration", "1", "--speed", "4", "--signing-key", key)
    emu.ready()
    parts = []
    summary = run_to_end(link, emu, parts)
    c = link.counters
    assert c["good_signatures"] >= summary["sent_total"]
    assert c["unsigned_rejected"] == c["bad_signatures"] == 0
    assert len(mv.concat_batches(parts)["imu0"]["t_ns"]) == summary["sent"]["HIGHRES_IMU"]
    assert summary["signing"]["good"] >= 1          # the emulator verified our heartbeat
    # 2. an unsigned vehicle: every packet refused and counted, nothing decoded
    link2, port2 = udp_link(links, signing_key=key)
    emu2 = emulators("--udp-out", f"127.0.0.1:{port2}", "--scenario", "static", "--rate", "50",
                     "--duration", "1", "--speed", "4")
    emu2.ready()
    emu2.proc.wait(TIMEOUT)
    s2 = emu2.summary()
    pump(link2, lambda: link2.counters["unsigned_rejected"] >= s2["sent_total"], timeout=20,
         what="refused packets")
    assert link2.counters["unsigned_rejected"] == s2["sent_total"]
    assert link2.counters["signature_rejected"] == s2["sent_total"]
    assert link2.drain(final=True) == {} and link2.packets == 0
    # 3. the wrong key: bad signatures
    link3, port3 = udp_link(links, signing_key=key)
    emu3 = emulators("--udp-out", f"127.0.0.1:{port3}", "--scenario", "static", "--rate", "50",
                     "--duration", "1", "--speed", "4", "--signing-key", "another key")
    emu3.ready()
    emu3.proc.wait(TIMEOUT)
    s3 = emu3.summary()
    pump(link3, lambda: link3.counters["bad_signatures"] >= s3["sent_total"], timeout=20,
         what="bad signatures")
    assert link3.counters["bad_signatures"] == s3["sent_total"] and link3.packets == 0


def test_link_lost_after_timeout_and_recovered_when_packets_return(emulators, links):
    link, port = udp_link(links, link_timeout_s=0.4)
    emu = emulators("--udp-out", f"127.0.0.1:{port}", "--scenario", "static", "--rate", "50",
                    "--duration", "2.4", "--speed", "1", "--pause-at", "0.8", "--pause-for", "1.0")
    emu.ready()
    summary = run_to_end(link, emu)
    st = link.status()
    events = [e for _, e in st["events"]]
    lost = [i for i, e in enumerate(events) if e.startswith("link lost")]
    back = [i for i, e in enumerate(events) if e == "link recovered"]
    assert lost and back and lost[0] < back[0]
    assert st["recovered_count"] == 1 and st["lost_count"] >= 1
    assert st["stream_request"]["rounds"] == 2                 # streams requested again
    assert summary["stats"]["message_interval_requests"] == 2 * len(mv.DEFAULT_MESSAGES)
    assert summary["stats"]["paused_packets"] > 0


def test_a_tcp_server_that_closes_and_comes_back_is_reconnected(emulators, links):
    emu = emulators("--tcp-listen", "0", "--scenario", "static", "--rate", "50", "--duration", "6",
                    "--speed", "1", "--drop-at", "2", "--drop-for", "1.5")
    port = emu.ready()["port"]
    link = links(f"tcp:127.0.0.1:{port}")
    parts = []
    summary = run_to_end(link, emu, parts)
    assert summary["reason"] == "finished" and summary["stats"]["tcp_drops"] == 1
    st = link.status()
    events = [e for _, e in st["events"]]
    i_lost = events.index("link lost: tcp connection closed")
    assert events.index("tcp reconnected") > i_lost and events.index("link recovered") > i_lost
    assert st["reconnect_count"] == 1 and st["recovered_count"] == 1
    assert st["stream_request"]["rounds"] == 2                 # streams requested again
    # every packet sent arrived, before the drop and after it; the sensor time runs on
    b = mv.concat_batches(parts)["imu0"]
    assert len(b["t_ns"]) == summary["sent"]["HIGHRES_IMU"] > 200
    assert summary["stats"]["dropped_packets"] > 0
    gap = np.diff(b["t_ns"]).max()
    assert 1.4e9 <= gap <= 1.6e9 and np.all(np.diff(b["t_ns"]) > 0)
    assert np.count_nonzero(b["flags"] & mv.FLAG_AFTER_GAP) == 1


def test_a_reboot_restarts_the_vehicle_clock_and_the_stream_requests(emulators, links):
    link, port = udp_link(links)
    emu = emulators("--udp-out", f"127.0.0.1:{port}", "--scenario", "static", "--rate", "50",
                    "--duration", "12", "--speed", "2", "--reboot-at", "7", "--reboot-for", "1")
    emu.ready()
    parts = []
    summary = run_to_end(link, emu, parts)
    assert summary["stats"]["reboots"] == 1
    assert link.decoder.reboots == 1
    before, after, t_out = link.decoder.last_reboot
    # the last HIGHRES_IMU before the reboot at 8 s of vehicle time (boot at 1 s + 7 s), the
    # first after it 1 s into the new boot; the time axis goes on from the old one
    assert before == 7_980_000_000 and after == 1_000_000_000
    b = mv.concat_batches(parts)["imu0"]
    assert len(b["t_ns"]) == summary["sent"]["HIGHRES_IMU"]
    assert np.all(np.diff(b["t_ns"]) > 0)
    (first,) = np.flatnonzero(b["flags"] & mv.FLAG_REBOOT)
    assert b["t_ns"][first] == t_out and b["flags"][first] & mv.FLAG_AFTER_GAP
    # an autopilot forgets SET_MESSAGE_INTERVAL at a reboot: the link asked again
    assert summary["stats"]["message_interval_requests"] == 2 * len(mv.DEFAULT_MESSAGES)
    assert "vehicle rebooted: its boot time went back" in [e for _, e in link.status()["events"]]


# ---------------------------------------------------------------------------- command line
def test_emulator_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as e:
        emu_mod.main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--udp-out", "--tcp-listen", "--tlog", "--speed", "--scenario", "--rate",
                "--duration", "--wait-request", "--signing-key", "--drop-at", "--reboot-at",
                "examples:"):
        assert opt in out


def test_emulator_bad_arguments_are_refused_clearly(capsys):
    with pytest.raises(SystemExit) as e:
        emu_mod.main(["--scenario", "level"])          # no link
    assert e.value.code == 2
    assert emu_mod.main(["--udp-out", "127.0.0.1:9", "--tlog", "/nonexistent/x.tlog"]) == 2
    assert "tlog file not found" in capsys.readouterr().err
    with pytest.raises(ValueError, match="scenario\\['imu'\\]\\['gyro'\\] must be"):
        emu_mod.check_scenario({"imu": {"t_ns": np.arange(3), "gyro": np.zeros((3, 2)),
                                        "accel": np.zeros((3, 3))}})


def test_turn_scenario_is_a_coordinated_level_turn():
    """Against the kinematics of a coordinated turn: the specific force along body z of
    magnitude g / cos(bank), the body rate the turn rate about the vertical (Earth and
    transport rate aside), the fixes on a circle of radius v / w with the course tangent."""
    from imuflow import units
    from imuflow.ins.attitude import euler_to_dcm

    v, w_deg = 20.0, 6.0
    w = np.radians(w_deg)
    sc = emu_mod.turn_scenario(duration_s=30.0, rate_hz=50.0, speed_mps=v, turn_rate_deg_s=w_deg,
                               gyro_noise_rad_s=0.0, accel_noise_mps2=0.0)
    bank = np.arctan(v * w / units.G)
    f = sc["imu"]["accel"]
    np.testing.assert_allclose(f[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(f[:, 2], -units.G / np.cos(bank))
    att = sc["attitude"]["euler"]
    np.testing.assert_allclose(att[:, 0], bank)
    c = euler_to_dcm(att[:, 0], att[:, 1], att[:, 2])             # body -> NED
    j = np.searchsorted(sc["imu"]["t_ns"], sc["attitude"]["t_ns"])
    w_ned = np.einsum("nij,nj->ni", c, sc["imu"]["gyro"][j])
    np.testing.assert_allclose(w_ned[:, 2], w, atol=1e-4)          # Earth + transport < 1e-4
    np.testing.assert_allclose(w_ned[:, :2], 0.0, atol=1e-4)
    g = sc["gnss"]
    north = np.radians(g["lat_deg"] - g["lat_deg"][0]) * emu_mod.EARTH_RADIUS
    east = np.radians(g["lon_deg"] - g["lon_deg"][0]) * emu_mod.EARTH_RADIUS * np.cos(np.radians(g["lat_deg"]))
    r = v / w
    np.testing.assert_allclose(np.hypot(north, east - r), r, rtol=1e-4)   # centre r to the east
    course = np.arctan2(g["vel_ned"][:, 1], g["vel_ned"][:, 0])
    np.testing.assert_allclose(np.cos(course - att[::2, 2][: len(course)]), 1.0, atol=1e-9)

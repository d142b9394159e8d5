"""source_mavlink in a pipeline: the real SITL log from a file, and live over real UDP and TCP
from the emulator process; counts equal what pymavlink reads from the file directly; the faults
of a live link (a TCP server that closes and comes back, a 3 s radio silence, an autopilot
reboot) are survived, counted and warned about once each, and the run ends cleanly."""

import json
import os
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO, SHARED_DATA
from imuflow.io.mcap_io import iter_messages
from imuflow.msg.codec import codec

TLOG = SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog"
needs_tlog = pytest.mark.skipif(not TLOG.exists(), reason=f"reference log {TLOG} not present "
                                "(it lives in ../shared/data beside the checkout)")
BIN = SHARED_DATA / "ardupilot" / "test.BIN"
needs_bin = pytest.mark.skipif(not BIN.exists(), reason=f"DataFlash log {BIN} not present "
                               "(it lives in ../shared/data beside the checkout)")
DATAFLASH_OUTPUTS = {"IMU": "imu", "IMU2": "imu1", "GPS": "gnss", "ATT": "attitude"}


def direct_counts():
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(TLOG), dialect="ardupilotmega")
    counts = {}
    while (msg := m.recv_match()) is not None:
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    return counts


def recorded(path):
    out = {}
    for topic, schema, _, data, _, _ in iter_messages(path):
        msg = codec(schema).decode(data)
        out.setdefault(topic.rsplit("/", 1)[1], []).append(msg)
    return out


def mav_pipeline(url):
    return {"name": "m", "rerun": {"enabled": False}, "record": {"path": "run/topics.mcap"},
            "nodes": [{"id": "mav", "service": "source_mavlink",
                       "params": {"url": url, "reorder_window_s": 5.0}}]}


def check_counts(got, want):
    n = lambda k: sum(len(m) for m in got.get(k, []))  # noqa: E731
    assert n("imu") == want["RAW_IMU"]
    assert n("imu1") == want["SCALED_IMU2"]
    assert n("gnss") == want["GPS_RAW_INT"]
    assert n("truth") == want["SIMSTATE"]
    assert n("reference") == want["GLOBAL_POSITION_INT"]
    assert {m.fields.kind for m in got["truth"]} == {"truth"}
    assert {m.fields.kind for m in got["reference"] + got["attitude"]} == {"reference"}
    assert n("attitude") == want["ATTITUDE"]
    accel = np.concatenate([m.stack("accel_x", "accel_y", "accel_z") for m in got["imu"]])
    g = np.linalg.norm(accel[:20], axis=1)          # at rest before take-off
    assert np.all(np.abs(g - 9.8) < 0.3), g
    fix = got["gnss"][0]
    assert abs(fix["lat_deg"][0] + 35.363) < 0.01 and abs(fix["lon_deg"][0] - 149.165) < 0.01


@needs_tlog
def test_tlog_file_through_the_pipeline(pipeline_run):
    run = pipeline_run(mav_pipeline(str(TLOG)))
    with run:
        code, out = run.wait()
    assert code == 0, out
    check_counts(recorded(run.tmp / "run" / "topics.mcap"), direct_counts())


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@needs_tlog
def test_emulator_replaying_the_log_over_udp_to_the_live_source(pipeline_run):
    port = free_udp_port()
    run = pipeline_run(mav_pipeline(f"udpin:127.0.0.1:{port}"))
    with run:
        run.wait_status("mav", lambda st: st.state == "running", what="the MAVLink source")
        emu = subprocess.run([sys.executable, "-m", "imuflow", "mavlink-emulate", "--udp-out",
                              f"127.0.0.1:{port}", "--tlog", str(TLOG), "--speed", "20"],
                             capture_output=True, text=True, timeout=300)
        assert emu.returncode == 0, emu.stderr
        # the emulator has sent everything; the source may still be reading its socket (on a
        # loaded machine a stop at 20,000 of 23,894 cut 5 IMU messages off): stop once every
        # message of the log is decoded
        want = direct_counts()
        run.wait_status("mav", lambda st: st.counters.get("mav_decoded", 0) >= sum(want.values()),
                        what="every message of the replay decoded")
        run.proc.send_signal(signal.SIGINT)
        code, out = run.wait()
    assert code == 0, out
    check_counts(recorded(run.tmp / "run" / "topics.mcap"), want)


# ---------------------------------------------------------------------------- DataFlash
def dfreader_counts():
    """Messages of each DataFlash type in test.BIN as pymavlink's DFReader reads them."""
    from pymavlink import mavutil

    counts = {}
    for mtype in DATAFLASH_OUTPUTS:
        m = mavutil.mavlink_connection(str(BIN))
        n = 0
        while m.recv_match(type=mtype) is not None:
            n += 1
        m.close()
        counts[mtype] = n
    return counts


@needs_bin
def test_dataflash_log_in_process_gives_the_dfreader_counts():
    from imuflow.stages import MavlinkSource, harness

    want = dfreader_counts()
    run = harness.run_source(MavlinkSource, {"url": str(BIN)})
    for mtype, output in DATAFLASH_OUTPUTS.items():
        got = sum(len(b) if hasattr(b, "gyro") else len(b["t_ns"]) for b in run.outputs[output])
        assert got == want[mtype] > 0, (mtype, got, want)


@needs_bin
def test_dataflash_log_through_the_pipeline_gives_the_dfreader_counts(pipeline_run):
    want = dfreader_counts()
    run = pipeline_run(mav_pipeline(str(BIN)))
    with run:
        code, out = run.wait()
    assert code == 0, out
    got = recorded(run.tmp / "run" / "topics.mcap")
    for mtype, output in DATAFLASH_OUTPUTS.items():
        assert sum(len(m) for m in got.get(output, [])) == want[mtype] > 0, (mtype, want)


# ---------------------------------------------------------------------------- live link faults
def live_pipeline(url, **params):
    """The source, the fusion and the evaluation, as pipelines/mavlink-live.yaml wires them
    (aligned at the first fix with the scenario's heading: GPS_RAW_INT gives no down velocity,
    so the default alignment on the GNSS velocity would wait for ever)."""
    return {"name": "live", "rerun": {"enabled": False},
            "nodes": [{"id": "mav", "service": "source_mavlink", "params": {"url": url, **params}},
                      {"id": "ins", "service": "gnss_fusion",
                       "inputs": {"imu": "mav/imu", "gnss": "mav/gnss"},
                       "params": {"gnss_wait_s": 0.0, "align": "gnss", "heading_deg": 0.0}},
                      {"id": "eval", "service": "nav_eval",
                       "inputs": {"nav": "ins/nav", "truth": "mav/truth",
                                  "reference": "mav/reference"}}]}


def emulator(*args):
    return subprocess.Popen([sys.executable, "-m", "imuflow.io.emulator", *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish_live(run, emu, lost):
    """Wait for the emulator's end, for every packet it sent to be decoded and for the link
    loss at its end to be seen (``lost`` losses in all), then stop the run (Ctrl-C); returns
    (exit code, output, the emulator's summary, the run summary)."""
    try:
        out, err = emu.communicate(timeout=300)
    finally:
        if emu.poll() is None:
            emu.kill()
            emu.communicate()
    done = json.loads(out.splitlines()[-1])
    assert done["event"] == "done" and done["reason"] == "finished", (out, err)
    sent = done["sent_total"]
    run.wait_status("mav", lambda st: st.counters.get("mav_decoded", 0) >= sent and
                    st.counters.get("link_lost", 0) >= lost, what=f"{sent} packets, {lost} losses")
    run.proc.send_signal(signal.SIGINT)
    code, output = run.wait()
    return code, output, done, run.summary()


def warnings_with(node, text):
    return [w for w in node["warnings"] if text in w]


def test_a_tcp_server_that_closes_and_comes_back_is_survived_and_the_run_ends_cleanly(pipeline_run):
    emu = emulator("--tcp-listen", "0", "--scenario", "level", "--rate", "50", "--duration", "20",
                   "--drop-at", "6", "--drop-for", "2", "--connect-timeout", "120")
    try:
        port = json.loads(emu.stdout.readline())["port"]
        run = pipeline_run(live_pipeline(f"tcp:127.0.0.1:{port}"))
        with run:
            code, out, done, s = finish_live(run, emu, lost=2)   # the drop, and the end
    finally:
        if emu.poll() is None:
            emu.kill()
    assert code == 0, out
    assert {n: v["state"] for n, v in s["nodes"].items()} == dict.fromkeys(("mav", "ins", "eval"),
                                                                          "finished"), s["nodes"]
    mav = s["nodes"]["mav"]
    assert done["stats"]["tcp_drops"] == 1 and done["stats"]["dropped_packets"] > 0
    assert mav["counters"]["reconnects"] == 1 and mav["counters"]["link_lost"] == 2
    assert mav["counters"]["mav_samples_imu"] == done["sent"]["HIGHRES_IMU"]
    # one warning per event: lost (twice: the drop and the end), recovered once
    assert len(warnings_with(mav, "lost (tcp connection closed)")) == 2, mav["warnings"]
    (back,) = warnings_with(mav, "recovered")
    assert "TCP connection made again" in back
    # every fix sent reached the fusion, before the drop and after it
    assert s["nodes"]["ins"]["counters"]["ekf_fixes_received"] == done["sent"]["GPS_RAW_INT"]


def test_a_3_s_udp_silence_and_an_autopilot_reboot_are_survived_and_evaluated(pipeline_run):
    port = free_udp_port()
    run = pipeline_run(live_pipeline(f"udpin:127.0.0.1:{port}", link_timeout_s=1.5))
    emu = None
    try:
        with run:
            run.wait_status("mav", lambda st: st.state == "running", what="the MAVLink source")
            # silent for 3 s from 6 s, rebooting (silent 0.3 s, below the link timeout) at 14 s
            emu = emulator("--udp-out", f"127.0.0.1:{port}", "--scenario", "level", "--rate", "50",
                           "--duration", "24", "--pause-at", "6", "--pause-for", "3",
                           "--reboot-at", "14", "--reboot-for", "0.3")
            code, out, done, s = finish_live(run, emu, lost=2)   # the silence, and the end
    finally:
        if emu is not None and emu.poll() is None:
            emu.kill()
    assert code == 0, out
    assert all(v["state"] == "finished" for v in s["nodes"].values()), s["nodes"]
    mav = s["nodes"]["mav"]
    c = mav["counters"]
    assert done["stats"]["reboots"] == 1 and done["stats"]["paused_packets"] > 0
    assert c["reboots"] == 1 and c["link_lost"] == 2 and c["reconnects"] == 0
    assert c["mav_samples_imu"] == done["sent"]["HIGHRES_IMU"]
    assert len(warnings_with(mav, "lost (no packet for 1.5 s)")) == 2, mav["warnings"]
    assert len(warnings_with(mav, "recovered")) == 1, mav["warnings"]
    (boot,) = warnings_with(mav, "the autopilot rebooted")
    assert "boot time went back" in boot and "flagged REBOOT" in boot
    # the emulated SITL sends its truth and the autopilot's estimate: both compared, each named
    rep = json.loads((run.run_dir / "nav_eval.json").read_text())
    assert rep["compared_with"] == "truth" and rep["label"] == "error against the truth"
    assert rep["reference"]["label"] == "difference from the autopilot's estimate"
    info = s["nodes"]["eval"]["info"]
    assert info["reference_summary"].startswith("difference from the autopilot's estimate")


# ---------------------------------------------------------------------------- live source in-process
class LiveSource:
    """The live source stage listening on a free loopback UDP port, read in a thread of this
    process as a node would (its outputs collected); packets are real UDP datagrams."""

    def __init__(self, **params):
        import threading

        from imuflow.stages.source_mavlink import MavlinkSource

        self.port = free_udp_port()
        self.src = MavlinkSource.from_params({"url": f"udpin:127.0.0.1:{self.port}",
                                              "link_timeout_s": 60.0, **params})
        self.outputs: dict[str, list] = {}
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        for b in self.src.batches():
            for name, value in b.outputs.items():
                self.outputs.setdefault(name, []).append(value)

    def send(self, frames):
        import time

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for i in range(0, len(frames), 50):
                for f in frames[i:i + 50]:
                    s.sendto(f, ("127.0.0.1", self.port))
                time.sleep(0.02)     # let the reader empty the socket buffer

    def samples(self, output: str) -> int:
        return sum(len(v) for v in self.outputs.get(output, []))

    def wait(self, until, what: str, timeout: float = 60.0):
        from conftest import wait_for

        wait_for(until, timeout, what)

    def stop(self):
        self.src.stop()
        self.thread.join(30)
        assert not self.thread.is_alive(), "the source did not end"
        return self.src.report

    def warnings(self, text: str) -> list[str]:
        return [w.message for w in self.src.report.warnings if text in w.message]


def imu_frames(snd, n, t0_us=1_000_000):
    from mavlink_helpers import highres_imu

    return [highres_imu(snd, t0_us + 20_000 * k) for k in range(n)]


def test_a_packet_with_time_usec_2_64_minus_1_over_udp_does_not_stop_the_live_source():
    """Issue 17, item 1, through a real UDP socket into the live source stage: the packet
    is counted (mav_bad_time) and the samples around it arrive."""
    from mavlink_helpers import Sender

    live = LiveSource()
    snd = Sender()
    frames = [snd.heartbeat()] + [snd.pack(snd.mav.highres_imu_encode(
        2**64 - 1 if k == 5 else 1_000_000 + 20_000 * k, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        for k in range(40)]
    live.send(frames)
    # the packets after the bad one keep coming out (the last 0.25 s are held for reordering
    # until the end)
    live.wait(lambda: live.samples("imu") >= 20, "the samples after the bad one")
    live.stop()
    assert live.src.decoder.counters["bad_time"] == 1 and live.src.decoder.counters["samples_imu"] == 39
    assert live.samples("imu") == 39


def test_four_impossible_times_3_s_apart_are_counted_and_the_source_keeps_running():
    """Issue 17, item 1 as reported: four HIGHRES_IMU with time_usec 2^64-1, 3 s apart (wall
    clock), between genuine ones; the source reads on after each and ends when asked."""
    import time

    from mavlink_helpers import Sender

    live = LiveSource()
    snd = Sender()
    live.send([snd.heartbeat()])
    for burst in range(4):
        t0 = 1_000_000 + burst * 3_000_000
        live.send(imu_frames(snd, 10, t0) + [snd.pack(snd.mav.highres_imu_encode(
            2**64 - 1, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))] + imu_frames(snd, 10, t0 + 200_000))
        live.wait(lambda: live.src.decoder.counters["bad_time"] == burst + 1, f"bad packet {burst + 1}")
        assert live.thread.is_alive(), f"the source ended at bad packet {burst + 1}"
        if burst < 3:
            time.sleep(3.0)
    live.wait(lambda: live.samples("imu") >= 60, "the samples of the first three bursts")
    rep = live.stop()
    assert rep.counters["mav_bad_time"] == 4 and live.samples("imu") == 80
    assert "impossible times 4 (dropped)" in rep.info["summary"]


def test_one_forged_signed_packet_does_not_lock_the_live_source_out():
    """Issue 17, item 3: a packet signed with another key and a far-future timestamp for the
    vehicle's own stream, then genuine signed IMU: all kept, the forgery counted and warned."""
    import hashlib

    from mavlink_helpers import imu_frames_signed_with_a_forgery

    key = hashlib.sha256(b"vehicle key").digest()
    live = LiveSource(signing_key=key.hex())
    live.send(imu_frames_signed_with_a_forgery(key, 300))
    live.wait(lambda: live.src.link.counters["good_signatures"] >= 301, "the genuine packets")
    rep = live.stop()
    assert live.samples("imu") == 300
    assert rep.counters["mav_bad_signatures"] == 1 and rep.counters["mav_good_signatures"] == 301
    assert "forged signatures 1 (refused)" in rep.info["summary"]
    (w,) = live.warnings("forged signature")
    assert "naming system 1 component 1" in w and "genuine packets are still accepted" in w


def attacker_first(attacker_imu: int = 0):
    """An attacker's (system 66) HEARTBEAT first, with ``attacker_imu`` HIGHRES_IMU, then the
    vehicle's (system 1) HEARTBEAT and 750 HIGHRES_IMU."""
    from mavlink_helpers import Sender

    attacker, vehicle = Sender(66, 1), Sender(1, 1)
    return ([attacker.heartbeat()] + imu_frames(attacker, attacker_imu, 50_000_000) +
            [vehicle.heartbeat()] + imu_frames(vehicle, 750))


def test_with_system_id_the_source_follows_its_vehicle_after_an_attackers_heartbeat():
    """Issue 17, item 4: system_id set, the attacker's heartbeat first changes nothing; its
    IMU messages are counted and warned about, naming it."""
    live = LiveSource(system_id=1)
    live.send(attacker_first(attacker_imu=10))
    live.wait(lambda: live.src.link.counters["samples_imu"] >= 700, "the vehicle's IMU")
    rep = live.stop()
    assert live.samples("imu") == 750
    assert live.src.link.target == (1, 1)           # streams asked of the vehicle only
    assert rep.counters["mav_other_source_sensor"] == 10
    assert rep.counters["mav_other_source"] == 11   # its heartbeat and its IMU
    assert rep.info["vehicle"] == "MAVLink system 1 component 1 (system_id)"
    (w,) = live.warnings("MAVLink system 66 component 1 sends HIGHRES_IMU")
    assert "follows system 1 " in w and "(system_id)" in w   # heard by then or not yet


def test_without_system_id_another_systems_imu_is_warned_about_and_counted_never_silently_lost():
    """Issue 17, item 4 as reported: without system_id the attacker's heartbeat first is
    followed; the vehicle's 750 IMU messages are not used, and the source says so, naming it."""
    live = LiveSource()
    live.send(attacker_first())
    live.wait(lambda: live.src.report.counters.get("mav_other_source_sensor", 0) >= 750,
              "the vehicle's IMU counted")
    rep = live.stop()
    assert live.samples("imu") == 0
    assert rep.counters["mav_other_source_sensor"] == 750
    assert rep.info["vehicle"].startswith("MAVLink system 66 component 1 (the first to send; "
                                          "no system_id set")
    assert rep.info["other_sources"] == "system 1 component 1: 750 HIGHRES_IMU"
    assert "IMU/GNSS from other systems 750 (not used)" in rep.info["summary"]
    (w,) = live.warnings("MAVLink system 1 component 1 sends HIGHRES_IMU")
    assert "follows system 66 component 1" in w


def test_listening_on_every_interface_is_said_by_name_and_warned_about():
    """The default listens on loopback; udpin:0.0.0.0 is what the pipeline names, warned."""
    from imuflow.manifest import builtin_manifest
    from imuflow.stages.source_mavlink import MavlinkSource

    assert builtin_manifest("source_mavlink").params["url"].default == "udpin:127.0.0.1:14550"
    src = MavlinkSource.from_params({"url": "udpin:0.0.0.0:0"})
    try:
        (w,) = [w.message for w in src.report.warnings]
        assert "listens on every network interface" in w and "without a signing key" in w
    finally:
        src.link.close()
    quiet = MavlinkSource.from_params({"url": "udpin:127.0.0.1:0"})
    quiet.link.close()
    assert quiet.report.warnings == []


def test_the_signing_key_is_in_no_query_status_log_or_file_of_the_run(pipeline_run):
    """Issue 17, item 3: the key is a secret param (manifest ``secret: true``): the params
    queryable and the run folder's pipeline.json say <redacted>; no status, log or file of
    the run holds it, in the pipeline's form or as the derived 32-byte key."""
    import hashlib

    from mavlink_helpers import imu_frames_signed_with_a_forgery

    from imuflow.manifest import REDACTED
    from imuflow.runtime import transport

    key = "correct horse battery staple"
    derived = hashlib.sha256(key.encode()).digest()
    port = free_udp_port()
    run = pipeline_run({"name": "sec", "rerun": {"enabled": False},
                        "record": {"path": "run/topics.mcap"},
                        "nodes": [{"id": "mav", "service": "source_mavlink",
                                   "params": {"url": f"udpin:127.0.0.1:{port}", "signing_key": key,
                                              "system_id": 1}}]})
    with run:
        # the link's socket is open once the source has looked at it
        run.wait_status("mav", lambda st: "link" in st.info, what="the MAVLink link open")
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for f in imu_frames_signed_with_a_forgery(derived, 50):
                s.sendto(f, ("127.0.0.1", port))
        st = run.wait_status("mav", lambda st: st.counters.get("mav_good_signatures", 0) >= 51,
                             what="the signed packets")
        replies = list(run.session.get(transport.control_key("sec", "mav", "params"), timeout=10))
        run.proc.send_signal(signal.SIGINT)
        code, out = run.wait()
    assert code == 0, out
    (reply,) = replies
    params = json.loads(reply.ok.payload.to_bytes())
    assert params["signing_key"] == REDACTED and params["url"] == f"udpin:127.0.0.1:{port}"
    pipeline = json.loads((run.run_dir / "pipeline.json").read_text())
    assert pipeline["nodes"]["mav"]["params"]["signing_key"] == REDACTED
    assert st.counters["mav_bad_signatures"] == 1 and any("forged" in w for w in st.warnings)
    secrets = (key.encode(), derived, derived.hex().encode())
    files = [f for f in run.run_dir.rglob("*") if f.is_file()]
    assert any(f.name == "mav.log" for f in files) and any(f.name == "summary.json" for f in files)
    for f in files:
        data = f.read_bytes()
        assert not any(x in data for x in secrets), f
    assert not any(x in out.encode() for x in secrets)
    assert not any(x in st.SerializeToString() for x in secrets)


def test_a_wrong_signing_key_value_is_refused_without_showing_it(tmp_path):
    from imuflow.runtime.graph import PipelineError, load

    p = tmp_path / "p.yaml"
    p.write_text("name: t\nnodes:\n  - id: mav\n    service: source_mavlink\n"
                 "    params: {url: 'udpin:127.0.0.1:14550', signing_key: 31415926535}\n")
    with pytest.raises(PipelineError) as e:
        load(p)
    assert "signing_key" in str(e.value) and "<redacted>" in str(e.value)
    assert "31415926535" not in str(e.value)


def test_a_signing_key_file_is_read_only_when_its_owner_alone_may_read_it(tmp_path):
    """The key kept out of the pipeline file: signing_key_file, mode 0600 (as ssh asks of a
    private key); one readable by others is refused by field, saying what to do."""
    import hashlib

    from imuflow.stages.base import ParamError
    from imuflow.stages.source_mavlink import MavlinkSource

    path = tmp_path / "vehicle.key"
    path.write_text("my passphrase\n")
    path.chmod(0o644)
    params = {"url": "udpin:127.0.0.1:0", "signing_key_file": str(path)}
    with pytest.raises(ParamError) as e:
        MavlinkSource.from_params(params)
    assert e.value.field == "signing_key_file" and "mode 644" in e.value.message
    assert f"chmod 600 {path}" in e.value.message
    assert [f for f, _ in MavlinkSource.check(params)] == ["signing_key_file"]
    path.chmod(0o600)
    src = MavlinkSource.from_params(params)
    try:    # MAVProxy's `signing setup` rule: a passphrase's key is its SHA-256
        assert src.link.mav.signing.secret_key == hashlib.sha256(b"my passphrase").digest()
    finally:
        src.link.close()
    with pytest.raises(ParamError) as e:
        MavlinkSource.from_params(dict(params, signing_key="another"))
    assert e.value.field == "signing_key_file" and "not both" in e.value.message

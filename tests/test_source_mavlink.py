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
        run.wait_status("mav", lambda st: st.counters.get("mav_decoded", 0) >= 20000,
                        what="the replay decoded")
        run.proc.send_signal(signal.SIGINT)
        code, out = run.wait()
    assert code == 0, out
    check_counts(recorded(run.tmp / "run" / "topics.mcap"), direct_counts())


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



def test_a_packet_with_time_usec_2_64_minus_1_over_udp_does_not_stop_the_live_source():
    """Issue 17, item 1, through a real UDP socket into the live source stage: the packet
    is counted (mav_bad_time) and the samples around it arrive."""
    import threading
    import time

    from mavlink_helpers import Sender

    from imuflow.stages.source_mavlink import MavlinkSource

    port = free_udp_port()
    src = MavlinkSource.from_params({"url": f"udpin:127.0.0.1:{port}", "link_timeout_s": 60.0})
    got = []

    def read():
        for b in src.batches():
            if "imu" in b.outputs:
                got.append(len(b.outputs["imu"]))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    snd = Sender()
    frames = [snd.heartbeat()] + [snd.pack(snd.mav.highres_imu_encode(
        2**64 - 1 if k == 5 else 1_000_000 + 20_000 * k, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        for k in range(40)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for f in frames:
            s.sendto(f, ("127.0.0.1", port))
    deadline = time.monotonic() + 60
    # the packets after the bad one keep coming out (the last 0.25 s are held for reordering
    # until the end)
    while time.monotonic() < deadline and sum(got) < 20:
        time.sleep(0.05)
    src.stop()
    reader.join(30)
    assert not reader.is_alive()
    assert src.decoder.counters["bad_time"] == 1 and src.decoder.counters["samples_imu"] == 39
    assert sum(got) == 39

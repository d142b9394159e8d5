"""A radio link between a vehicle and its ground station (issue 14): narrow (57.6 kbit/s, the
kernel's tbf), lossy (10 % loss, 200 ms delay: tests/link_relay.py, netem being absent), cut
and restored, cut for good. Hosts are network namespaces (tests/netns.py, tests/link_lab.py).

What is asserted in every case: the vehicle's own pipeline loses nothing and keeps its
latency; the ground counts every message it did not get (received + counted = sent); no part
hangs (each run has a wall-clock bound).

Latency on this machine: two cores shared by several workers (load 5-11 while these ran), so
one healthy run's p99 of the vehicle's batch latency ranged from 25 ms to 385 ms between runs
of the same pipeline. The issue's "p99 within 1 ms of the unshaped run" cannot be told from that
noise; the tests run the healthy link at the same time as the narrow or lossy one (the same
load on both), compare the medians (p50) within LATENCY_TOL_MS, and print both p99s.
benchmarks/bench_link.py has the figures (60 s per case on a quiet machine).

LATENCY_TOL_MS is what tells a vehicle that waits on its radio link (a stream of about 30
kbit/s that blocked on a 57.6 kbit/s or lossy link backs up by seconds; the lossy link alone
delays 200 ms each way) from one slowed by the machine's load. It was 10 ms, then 100 ms after
the lossy case's vehicle p50 was 45 ms against 3.6 ms healthy in the full suite on 4 workers
(CI, 25 Dec): its worst batches were the first ones, held 1.5-3.4 s while the vehicle's source
waited for the ground's consumers (up to link_wait_s), whose liveliness takes seconds over the
lossy link. That wait is now the link's own thread's (node._LinkSender), the vehicle's
pipeline runs from its first batch (test_the_ground_not_there_...), and with three CPU-bound
processes beside the test the link's vehicle p50 was 2.0-3.1 ms against 2.9-4.4 ms healthy
(p99 11.5-21.2 against 13.4-16.5 ms, three runs of both cases); hence 25 ms.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np

from link_lab import Part, Relay, radio_pipeline, radio_run, side_by_side
from netns import Lab

SENT = 100          # radio_pipeline: 200 Hz, 20 a batch, 10 s: 100 messages of 20 samples
LATENCY_TOL_MS = 25.0    # the module docstring


def counters(summary: dict, node: str) -> dict:
    return summary["nodes"][node]["counters"]


def accounted(c: dict) -> int:
    """What a ground node got plus what it counted as missing."""
    return (c["messages_in"] + c.get("gap_messages", 0) + c.get("missed_before_join", 0) +
            c.get("lost_at_end", 0))


def vehicle_whole(r: dict, sent: int = SENT) -> None:
    """The vehicle ran to its end and lost nothing locally."""
    assert r["codes"]["vehicle"] == 0, r["outputs"]["vehicle"][-3000:]
    v = r["vehicle"]
    assert counters(v, "synth")["messages_out"] == sent and v["nodes"]["synth"]["restarts"] == 0
    assert counters(v, "hop1")["messages_in"] == counters(v, "sink")["messages_in"] == sent
    assert counters(v, "sink")["samples_in"] == 20 * sent
    assert counters(v, "hop1").get("gap_messages", 0) == 0
    rec = next(n for n in v["nodes"] if n.startswith("record"))
    assert counters(v, rec)["messages_in"] == 2 * sent       # synth/imu and hop1/imu, on board


def latency(r: dict, host: str) -> np.ndarray:
    return r["latency_ms"][host]


def healthy_whole(ref: dict) -> None:
    vehicle_whole(ref)
    assert ref["codes"]["ground"] == 0, ref["outputs"]["ground"][-3000:]
    assert counters(ref["ground"], "hop2")["messages_in"] == SENT


def compare_latency(r: dict, ref: dict, what: str) -> None:
    v, h = latency(r, "vehicle"), latency(ref, "vehicle")
    p = {k: np.percentile(x, [50, 99]) for k, x in (("link", v), ("healthy", h))}
    g = latency(r, "ground")
    print(f"{what}: vehicle batch latency p50/p99 {p['link'][0]:.1f}/{p['link'][1]:.1f} ms "
          f"(healthy link in the same test: {p['healthy'][0]:.1f}/{p['healthy'][1]:.1f} ms); "
          f"across the link p50/p99 {np.percentile(g, 50):.0f}/{np.percentile(g, 99):.0f} ms "
          f"({len(g)} of {SENT} batches)")
    assert len(v) == SENT
    assert p["link"][0] <= p["healthy"][0] + LATENCY_TOL_MS, p


def test_the_relay_loses_and_delays_packets(tmp_path):
    """The relay against independent references: the binomial count of datagrams through a
    10 % loss, and each one's delay against the clock (both ends on one machine)."""
    with Lab(["a", "b"], []) as lab:
        relay = Relay(lab, "a", "b", tmp_path, loss=0.10, delay_s=0.2, seed=3)
        try:
            n = 1000
            code = f"""
import socket, struct, time, json
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("10.98.1.2", 9999))
s.settimeout(3.0); got = []
open({str(tmp_path / "listening")!r}, "w").close()
try:
    while True:
        data, _ = s.recvfrom(100)
        got.append(time.time() - struct.unpack("d", data[:8])[0])
except socket.timeout:
    print(json.dumps(got))
"""
            rx = subprocess.Popen([*lab.prefix("b"), sys.executable, "-c", code],
                                  stdout=subprocess.PIPE, text=True)
            t_end = time.monotonic() + 30
            while not (tmp_path / "listening").exists() and time.monotonic() < t_end:
                time.sleep(0.05)
            send = f"""
import socket, struct, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
for i in range({n}):
    s.sendto(struct.pack("d", time.time()) + bytes(40), ("10.98.1.2", 9999)); time.sleep(0.002)
"""
            subprocess.run([*lab.prefix("a"), sys.executable, "-c", send], check=True, timeout=60)
            out, _ = rx.communicate(timeout=60)
            stats = relay.stats()
        finally:
            relay.close()
    delays = np.array(json.loads(out))
    # binomial(1000, 0.9): mean 900, sd 9.5; 5 sd either side
    assert 852 <= len(delays) <= 948, len(delays)
    assert stats["a->b"]["packets"] == n, stats      # the test's datagrams alone on the link
    assert stats["a->b"]["lost"] == n - len(delays)
    assert delays.min() >= 0.2 and np.percentile(delays, 99) < 0.2 + 0.1, \
        (delays.min(), np.percentile(delays, 99))


def test_a_57k6_radio_the_vehicle_goes_on_and_the_ground_counts_every_drop(tmp_path):
    """110 kbit/s of IMU batches into a 57.6 kbit/s link: about half cannot cross. A healthy
    link runs at the same time, for the vehicle's latency under the same load."""
    t0 = time.monotonic()
    r, healthy = side_by_side(tmp_path, "57k6", timeout_s=100)
    assert time.monotonic() - t0 < 120
    healthy_whole(healthy)
    vehicle_whole(r)
    assert r["codes"]["ground"] == 0, r["outputs"]["ground"][-3000:]
    hop = counters(r["ground"], "hop2")
    assert hop["messages_in"] < SENT and hop["gap_messages"] > 0, hop
    assert accounted(hop) == SENT, hop
    assert f"hop2: across the link: received {hop['messages_in']} message(s), counted " \
        f"{hop['gap_messages']} missing" in r["outputs"]["ground"], r["outputs"]["ground"][-2000:]
    compare_latency(r, healthy, "57.6 kbit/s")


def test_a_lossy_radio_the_vehicle_goes_on_and_the_ground_counts_every_drop(tmp_path):
    """10 % of the packets lost each way, 200 ms each way: TCP retransmits, the link's
    throughput falls below the stream's, Zenoh drops at the vehicle, the ground counts. A
    healthy link runs at the same time."""
    t0 = time.monotonic()
    r, healthy = side_by_side(tmp_path, "lossy", timeout_s=100)
    assert time.monotonic() - t0 < 120
    healthy_whole(healthy)
    vehicle_whole(r)
    assert r["codes"]["ground"] == 0, r["outputs"]["ground"][-3000:]
    hop = counters(r["ground"], "hop2")
    assert accounted(hop) == SENT, hop
    relay = r["relay"]
    lost = relay["a->b"]["lost"] / relay["a->b"]["packets"]
    print(f"relay: {relay['a->b']['packets']} packets to the ground, {lost:.1%} lost; ground "
          f"got {hop['messages_in']} of {SENT} messages, counted {hop.get('gap_messages', 0)}")
    assert 0.03 < lost < 0.2, relay
    compare_latency(r, healthy, "10 % loss, 200 ms")


def test_the_ground_not_there_the_vehicle_runs_at_once_and_holds_its_data_for_it(tmp_path):
    """No ground station at all: the vehicle's pipeline does not wait for it (its first batch
    is as prompt as the others; it once waited the whole link_wait_s), and what it sent is held
    for the ground until link_wait_s after the start, with a warning when it is over."""
    wait_s = 12.0
    with Lab(["vehicle", "ground"], [("vehicle", "ground")]) as lab:
        doc = radio_pipeline(lab.addr("vehicle", "ground"), duration_s=3.0, latency_dir=tmp_path)
        doc["hosts"]["vehicle"]["link_wait_s"] = wait_s
        t0 = time.monotonic()
        vehicle = Part(lab, "vehicle", tmp_path / "vehicle", doc)
        try:
            code = vehicle.wait(120)
            took = time.monotonic() - t0
            out = vehicle.output()
        finally:
            vehicle.close()
    assert code == 0, out[-3000:]
    lat = np.load(tmp_path / "vehicle.npy") / 1e6
    print(f"no ground: vehicle batch latency p50/max {np.median(lat):.1f}/{lat.max():.1f} ms, "
          f"run {took:.1f} s (link_wait_s {wait_s:g})")
    assert len(lat) == 30
    assert lat.max() < 3000, lat[:5]        # the old first batch: about link_wait_s
    assert took > wait_s, took              # held for the ground until link_wait_s
    synth = json.loads((tmp_path / "vehicle" / "run" / "summary.json").read_text())["nodes"]["synth"]
    assert any("on host 'ground' yet; sending anyway" in w for w in synth["warnings"]), synth


def test_the_ground_not_there_the_vehicle_stopped_by_its_user_does_not_wait_for_it(tmp_path):
    """Ctrl-C while the vehicle holds its data for a ground that is not there: it stops at
    once (its own recording has everything), not at the end of link_wait_s (60 s here)."""
    with Lab(["vehicle", "ground"], [("vehicle", "ground")]) as lab:
        doc = radio_pipeline(lab.addr("vehicle", "ground"), duration_s=30.0)
        doc["hosts"]["vehicle"]["link_wait_s"] = 60
        vehicle = Part(lab, "vehicle", tmp_path / "vehicle", doc)
        try:
            vehicle.wait_running()
            t0 = time.monotonic()
            vehicle.proc.send_signal(signal.SIGINT)
            code = vehicle.wait(120)
            took = time.monotonic() - t0
            out = vehicle.output()
        finally:
            vehicle.close()
    assert code == 0, out[-3000:]
    assert took < 30, (took, out[-3000:])
    s = json.loads((tmp_path / "vehicle" / "run" / "summary.json").read_text())
    assert s["nodes"]["synth"]["state"] == "finished", s["nodes"]["synth"]
    assert s["nodes"]["sink"]["counters"]["samples_in"] == \
        s["nodes"]["synth"]["counters"]["samples_out"] > 0


def test_the_ground_coming_late_gets_all_the_vehicle_held_for_it(tmp_path):
    """The vehicle starts first; its ground station comes 9 s later (within link_wait_s) over
    a healthy link: the 90 or so messages held for it meanwhile (more than the queue of a
    link that has fallen behind, LINK_QUEUE) all arrive, then the rest; none missing."""
    with Lab(["vehicle", "ground"], [("vehicle", "ground")]) as lab:
        doc = radio_pipeline(lab.addr("vehicle", "ground"), duration_s=20.0)
        doc["hosts"]["vehicle"]["link_wait_s"] = 60
        vehicle = Part(lab, "vehicle", tmp_path / "vehicle", doc)
        ground = None
        try:
            vehicle.wait_running()
            time.sleep(9.0)                  # the scenario: the ground comes 9 s late
            ground = Part(lab, "ground", tmp_path / "ground", doc)
            codes = vehicle.wait(150), ground.wait(150)
            outs = vehicle.output(), ground.output()
        finally:
            vehicle.close()
            if ground is not None:
                ground.close()
    assert codes == (0, 0), (outs[0][-2000:], outs[1][-2000:])
    v = json.loads((tmp_path / "vehicle" / "run" / "summary.json").read_text())["nodes"]
    g = json.loads((tmp_path / "ground" / "run" / "summary.json").read_text())["nodes"]
    sent = v["synth"]["counters"]["messages_out"]
    hop = g["hop2"]["counters"]
    assert sent == 200 and v["synth"]["counters"].get("link_queue_drops", 0) == 0, v["synth"]
    assert hop["messages_in"] == sent and hop.get("gap_messages", 0) == 0, hop
    assert hop.get("missed_before_join", 0) == 0, hop


def wait_delivered(relay: Relay, nbytes: int, timeout_s: float = 60) -> None:
    t_end = time.monotonic() + timeout_s
    while relay.stats()["a->b"]["delivered_bytes"] < nbytes:
        assert time.monotonic() < t_end, "no data across the link"
        time.sleep(0.1)


def test_the_link_cut_and_restored_the_ground_reports_it_and_goes_on(tmp_path):
    """The radio out for 6 s mid-run (every packet dropped): the ground sees its vehicle go
    (Zenoh's lease: 2 s here) and come back, counts what it missed, and ends with the
    vehicle's end-of-stream; the vehicle never notices."""
    def during(lab, relay, vehicle, ground):
        wait_delivered(relay, 40_000)          # a few seconds of data across
        relay.cut()
        time.sleep(6.0)
        relay.restore()

    r = radio_run(tmp_path, "relay", duration_s=20, timeout_s=110, during=during,
                  lease_ms=2000, link_timeout_s=30)
    vehicle_whole(r, sent=200)
    assert r["codes"]["ground"] == 0, r["outputs"]["ground"][-3000:]
    g = r["ground"]["nodes"]["hop2"]
    hop = g["counters"]
    assert hop["link_losses"] == 1 and hop["link_recoveries"] == 1, hop
    assert hop["gap_messages"] > 20 and accounted(hop) == 200, hop      # 6 s at 10 a second
    assert hop.get("link_timeouts", 0) == 0
    assert g["info"]["link_imu"] == "ended"                            # by its end-of-stream
    assert any("is gone" in w for w in g["warnings"]) and \
        any("is back after" in w for w in g["warnings"]), g["warnings"]


def test_the_vehicle_ends_while_the_link_is_down_the_ground_ends_after_link_timeout(tmp_path):
    """The radio cut for good before the vehicle's end: its end-of-stream never arrives. The
    ground ends link_timeout_s after losing its vehicle, says what it got and what it knows
    was lost, and does not hang."""
    t = {}

    def during(lab, relay, vehicle, ground):
        wait_delivered(relay, 40_000)
        relay.cut()
        t["cut"] = time.monotonic()
        ground.proc.wait(90)
        t["ground_end"] = time.monotonic()

    r = radio_run(tmp_path, "relay", duration_s=10, timeout_s=110, during=during,
                  lease_ms=2000, link_timeout_s=4)
    vehicle_whole(r)
    assert r["codes"]["ground"] == 0, r["outputs"]["ground"][-3000:]
    # lease (2 s) + link_timeout_s (4 s) + the ground's own drain and exit
    took = t["ground_end"] - t["cut"]
    assert took < 30, took
    g = r["ground"]["nodes"]["hop2"]
    hop = g["counters"]
    assert hop["link_losses"] == 1 and hop["link_timeouts"] == 1, hop
    assert g["info"]["link_imu"] == "ended: publisher gone", g["info"]
    end = [w for w in g["warnings"] if "the input ends without its end-of-stream" in w]
    assert end, g["warnings"]
    # the vehicle's last status across the link said how many it had sent: every one of
    # those is received or counted; what it sent after (the link down) no ground can know
    assert "its last status across the link" in end[0], end[0]
    assert accounted(hop) <= SENT and hop["messages_in"] > 0, hop
    print(f"ground ended {took:.1f} s after the cut: {end[0]}")
    # and the run's summary says it in the end
    assert "hop2: across the link: received" in r["outputs"]["ground"] and \
        "ended by link_timeout_s" in r["outputs"]["ground"], r["outputs"]["ground"][-2000:]
    assert r["ground"]["nodes"]["gsink"]["state"] == "finished"


def test_the_radio_example_its_decimated_telemetry_fits_57k6_with_tls(tmp_path):
    """pipelines/radio-57k6.yaml as shipped (TLS, passwords, access control, the narrow-link
    settings), its endpoints and certificates made for the namespaces and its simulation cut
    to 10 s, over the veth shaped to 57.6 kbit/s: the decimated telemetry fits the radio, so
    the ground gets every message, in order, and nothing is counted missing."""
    from pathlib import Path

    import yaml

    from imuflow.runtime import certs
    from link_lab import Part, shape, veth_tx_bytes

    doc = yaml.safe_load((Path(__file__).parents[1] / "pipelines" / "radio-57k6.yaml").read_text())
    with Lab(["vehicle", "ground"], [("vehicle", "ground")]) as lab:
        shape(lab, "vehicle", "ground", 57_600)
        v_addr = lab.addr("vehicle", "ground")
        c = tmp_path / "certs"
        certs.make(c, {"vehicle": [v_addr], "ground": []})
        for h, spec in doc["hosts"].items():
            spec["tls"] = {"ca": str(c / "ca.pem"), "cert": str(c / f"{h}.pem"),
                           "key": str(c / f"{h}.key")}
            spec["auth"] = {"user": h, "password_file": str(c / f"{h}.password"),
                            "dictionary_file": str(c / "users.txt")}
        doc["hosts"]["vehicle"]["listen"] = [f"tls/{v_addr}:7447"]
        doc["hosts"]["vehicle"]["link_wait_s"] = 60
        doc["hosts"]["ground"]["connect"] = [f"tls/{v_addr}:7447"]
        sim = next(n for n in doc["nodes"] if n["id"] == "sim")
        sim["params"]["duration_s"] = 10.0
        doc["record"] = {"path": "topics.mcap", "topics": ["**"]}
        ground = Part(lab, "ground", tmp_path / "ground", doc)
        vehicle = Part(lab, "vehicle", tmp_path / "vehicle", doc)
        try:
            codes = {"vehicle": vehicle.wait(110), "ground": ground.wait(60)}
            link_bytes = veth_tx_bytes(lab, "vehicle", "ground")
            outs = {"vehicle": vehicle.output(), "ground": ground.output()}
        finally:
            vehicle.close()
            ground.close()
    assert codes["vehicle"] == 0, outs["vehicle"][-3000:]
    assert codes["ground"] == 0, outs["ground"][-3000:]
    v, g = vehicle.summary(), ground.summary()
    sent = v["nodes"]["tel"]["counters"]
    lpf = v["nodes"]["lpf"]["counters"]["samples_out"]
    assert lpf > 1900 and abs(sent["samples_out"] - lpf / 20) <= 1, (lpf, sent)   # 200 -> 10 Hz
    for n in ("allan", "gsink"):
        got = g["nodes"][n]["counters"]
        assert got["messages_in"] == sent["messages_out"], (n, got, sent)
        assert got["samples_in"] == sent["samples_out"], (n, got, sent)
        assert got.get("gap_messages", 0) == got.get("out_of_order", 0) == 0, got
    # what crossed, everything included (TLS, statuses, liveliness): well within the radio
    wall = v["wall_s"]
    print(f"radio example: {sent['messages_out']} telemetry messages, {sent['samples_out']} "
          f"samples; {link_bytes / wall:,.0f} B/s vehicle -> ground over the run's {wall:.0f} s")
    assert link_bytes / wall < 57_600 / 8 / 2, link_bytes

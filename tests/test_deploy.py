"""Deployment across hosts (issue 14): per-edge QoS, ``hosts:``, and a vehicle and a ground
station in two Linux network namespaces joined by a veth pair."""

from __future__ import annotations

import os

import numpy as np
import pytest
import yaml

from conftest import PipelineRun
from imuflow.io.mcap_io import iter_messages
from imuflow.msg.codec import codec
from imuflow.runtime import deploy
from imuflow.runtime.graph import PipelineError, load
from netns import Lab

PORT = 7447   # each host has its own network namespace: the port is free there


def pipeline(hosts: dict | None = None, duration_s: float = 3.0, **top) -> dict:
    return {"name": "fleet", "record": {"path": "topics.mcap", "topics": ["**"]},
            **({"hosts": hosts} if hosts else {}), **top,
            "nodes": [{"id": "synth", "service": "source_synth",
                       "params": {"rate_hz": 200, "batch": 20, "duration_s": duration_s,
                                  "realtime": True, "seed": 7}},
                      {"id": "hop1", "service": "passthrough", "inputs": {"imu": "synth/imu"}},
                      {"id": "sink", "service": "sink", "inputs": {"imu": "hop1/imu"}}]}


def write(tmp_path, doc: dict):
    path = tmp_path / "pipeline.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def problems(tmp_path, doc: dict, **kw) -> list[str]:
    with pytest.raises(PipelineError) as e:
        load(write(tmp_path, doc), **kw)
    return [f"{x.field}: {x.message}" for x in e.value.errors]


# -- per-edge QoS ----------------------------------------------------------------------------
def test_qos_maps_to_the_zenoh_enums_by_name():
    import zenoh

    q = deploy.Qos("best-effort", "drop", "interactive-high", False).zenoh_args()
    assert q == {"reliability": zenoh.Reliability.BEST_EFFORT,
                 "congestion_control": zenoh.CongestionControl.DROP,
                 "priority": zenoh.Priority.INTERACTIVE_HIGH, "express": False}
    assert deploy.Qos().zenoh_args()["congestion_control"] == zenoh.CongestionControl.BLOCK
    # every priority name is one of Zenoh's classes, each once
    assert len({int(getattr(zenoh.Priority, v)) for v in deploy.PRIORITIES.values()}) == 7


def test_local_edges_block_and_edges_across_hosts_drop_by_default(tmp_path):
    hosts = {"vehicle": {"nodes": ["synth", "hop1"]}, "ground": {"nodes": ["sink"]}}
    pipe = load(write(tmp_path, pipeline(hosts)))
    assert pipe.edge_qos("hop1", "imu").congestion == "block"
    assert pipe.edge_qos("sink", "imu").congestion == "drop"
    assert pipe.edge_qos("sink", "imu", deployed=False).congestion == "block"  # one machine
    doc = pipeline(hosts, qos={"remote": {"priority": "data-low", "congestion": "block"}})
    doc["nodes"][1]["qos"] = {"imu": {"reliability": "best-effort", "express": False}}
    pipe = load(write(tmp_path, doc))
    assert pipe.edge_qos("sink", "imu") == deploy.Qos("reliable", "block", "data-low", False)
    assert pipe.edge_qos("hop1", "imu") == deploy.Qos("best-effort", "block", "data", False)


def test_bad_qos_and_hosts_are_reported_by_field(tmp_path):
    doc = pipeline({"vehicle": {"nodes": ["synth", "hop1", "nobody"],
                                "listen": ["tcp/192.168.1.10:7447"]},
                    "ground": {"nodes": ["hop1"], "connect": ["tls/192.168.1.10:7447"]}},
                   qos={"remote": {"priority": "urgent"}, "radio": {}})
    doc["nodes"][2]["qos"] = {"imu": {"congestion": "maybe", "express": 1}, "gyro": {}}
    got = problems(tmp_path, doc)
    want = ["qos.imu.congestion: got 'maybe'; accepted: block | drop",
            "qos.imu.express: got 1; accepted: true | false",
            "qos.gyro: names no wired input; inputs: imu",
            "hosts.vehicle.nodes: names no node 'nobody'",
            "hosts.vehicle.listen: plain-text remote endpoint(s) tcp/192.168.1.10:7447",
            "hosts.ground.nodes: node 'hop1' is already on host 'vehicle'",
            "hosts.ground.tls: a tls/ endpoint needs tls: {ca, cert, key}",
            "hosts: node(s) sink on no host",
            "qos.remote.priority: got 'urgent'; accepted: real-time",
            "qos.radio: unknown edge kind; accepted: local, remote"]
    for w in want:
        assert any(g.startswith(w) for g in got), (w, got)
    assert len(got) == len(want), got
    assert problems(tmp_path, pipeline({"v": {"nodes": ["synth", "hop1", "sink"]}}),
                    host="ground")[0].startswith("--host: --host names no host of the pipeline")


def test_edges_of_an_output_to_one_host_must_share_a_qos(tmp_path):
    doc = pipeline({"vehicle": {"nodes": ["synth"]}, "ground": {"nodes": ["hop1", "sink"]}})
    doc["nodes"][2]["inputs"] = {"imu": "synth/imu"}
    doc["nodes"][2]["qos"] = {"imu": {"congestion": "block"}}
    got = problems(tmp_path, doc)
    assert len(got) == 1 and "synth/imu reaches hop1.imu (reliable, drop" in got[0] and \
        "sink.imu (reliable, block" in got[0] and "on host ground" in got[0], got


def test_check_shows_hosts_and_the_qos_of_edges_across_them(tmp_path):
    import subprocess
    import sys

    path = write(tmp_path, pipeline({"vehicle": {"nodes": ["synth", "hop1"],
                                                 "listen": ["tcp/10.0.0.1:7447"], "insecure": True},
                                     "ground": {"nodes": ["sink"]}}))
    r = subprocess.run([sys.executable, "-m", "imuflow", "check", str(path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "imu: reliable, drop, priority data" in r.stdout, r.stdout
    assert "host vehicle: synth, hop1; listen tcp/10.0.0.1:7447" in r.stdout
    assert "warning: host vehicle: plain-text remote link(s) tcp/10.0.0.1:7447" in r.stdout


# -- two hosts in network namespaces ---------------------------------------------------------
def imu_arrays(path, topic: str) -> dict[str, np.ndarray]:
    """The concatenated arrays of every ImuBatch recorded on ``topic`` (headers left out)."""
    parts: dict[str, list] = {}
    for t, _, _, data, *_ in iter_messages(path):
        if t == topic:
            msg = codec("ImuBatch").decode(data)
            if not msg.is_eos:
                for k, v in msg.arrays.items():
                    parts.setdefault(k, []).append(np.asarray(v))
    return {k: np.concatenate(v) for k, v in parts.items()}


def in_netns(lab: Lab, host: str, tmp_path, doc: dict, *extra) -> PipelineRun:
    run = PipelineRun(tmp_path / host, doc, "--host", host, "--no-rerun", *extra)
    run.args = [*lab.prefix(host), *run.args]
    return run


def split_hosts(lab: Lab, security: dict | None = None) -> dict:
    v = lab.addr("vehicle", "ground")
    sec = security or {}
    proto = "tls" if sec else "tcp"
    return {"vehicle": {"nodes": ["synth"], "listen": [f"{proto}/{v}:{PORT}"],
                        "insecure": not sec, "link_wait_s": 120, **sec.get("vehicle", {})},
            "ground": {"nodes": ["hop1", "sink"], "connect": [f"{proto}/{v}:{PORT}"],
                       "insecure": not sec, **sec.get("ground", {})}}


def test_vehicle_and_ground_in_two_namespaces_every_sample_arrives(tmp_path, pipeline_run):
    with Lab(["vehicle", "ground"], [("vehicle", "ground")]) as lab:
        doc = pipeline(split_hosts(lab))
        ground = in_netns(lab, "ground", tmp_path, doc)
        vehicle = in_netns(lab, "vehicle", tmp_path, doc)
        with ground:
            with vehicle:     # waits for the ground's subscriber (link_wait_s), then sends
                v_code, v_out = vehicle.wait()
            g_code, g_out = ground.wait()
    assert v_code == 0, v_out
    assert g_code == 0, g_out
    v, g = vehicle.summary(), ground.summary()
    sent = v["nodes"]["synth"]["counters"]
    assert sent["samples_out"] == 600
    hop, sink = g["nodes"]["hop1"]["counters"], g["nodes"]["sink"]["counters"]
    # counted end to end: every message and sample the vehicle sent, none missing or repeated
    assert hop["messages_in"] == sent["messages_out"] == 30, hop
    assert hop["samples_in"] == sink["samples_in"] == 600, (hop, sink)
    assert hop.get("gaps", 0) == hop.get("gap_messages", 0) == hop.get("out_of_order", 0) == 0
    v_rec = next(n for n in v["nodes"] if n.startswith("record"))
    assert v["nodes"][v_rec]["counters"]["messages_in"] == 30   # recorded on the vehicle too
    # and the result equals the single-host run of the same pipeline
    with pipeline_run(pipeline(split_hosts(lab)), "--no-rerun") as one:
        code, out = one.wait()
    assert code == 0, out
    single = imu_arrays(one.summary()["mcap"], "imuflow/fleet/hop1/imu")
    split = imu_arrays(g["mcap"], "imuflow/fleet/hop1/imu")
    assert set(split) == set(single) and len(single["sensor_time_ns"]) == 600
    for k in set(single) - {"arrival_time_ns"}:     # the wall clock of the samples' arrival
        np.testing.assert_array_equal(split[k], single[k], err_msg=k)


# -- security --------------------------------------------------------------------------------
def probe(lab: Lab, host: str, tmp_path, name: str, **spec):
    """tests/zenoh_probe.py on ``host``: a Popen, with its ready and stop files in ``spec``."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    spec = {"ready": str(tmp_path / f"{name}.ready"), "stop": str(tmp_path / "stop"), **spec}
    script = Path(__file__).with_name("zenoh_probe.py")
    return subprocess.Popen([*lab.prefix(host), sys.executable, str(script), json.dumps(spec)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True), spec


def probe_result(proc, timeout=120) -> dict:
    import json

    out, _ = proc.communicate(timeout=timeout)
    return json.loads(out.strip().splitlines()[-1])


def test_tls_auth_and_acl_keep_out_a_host_without_credentials(tmp_path):
    import subprocess

    from conftest import wait_for
    from imuflow.runtime import certs

    with Lab(["vehicle", "ground", "intruder"],
             [("vehicle", "ground"), ("vehicle", "intruder")]) as lab:
        v_addr, v_addr2 = lab.addr("vehicle", "ground"), lab.addr("vehicle", "intruder")
        c = tmp_path / "certs"
        certs.make(c, {"vehicle": [v_addr, v_addr2], "ground": []})

        def sec(h):
            return {"tls": {"ca": str(c / "ca.pem"), "cert": str(c / f"{h}.pem"),
                            "key": str(c / f"{h}.key")},
                    "auth": {"user": h, "password_file": str(c / f"{h}.password"),
                             "dictionary_file": str(c / "users.txt")}}

        hosts = split_hosts(lab, {"vehicle": sec("vehicle"), "ground": sec("ground")})
        hosts["vehicle"]["listen"] = [f"tls/0.0.0.0:{PORT}"]
        doc = pipeline(hosts)
        vehicle = in_netns(lab, "vehicle", tmp_path, doc)
        ground = in_netns(lab, "ground", tmp_path, doc)
        ground_creds = deploy.security_config(load(write(tmp_path, doc)).hosts["ground"],
                                              router=False)
        ca_only = {"transport/link/tls/root_ca_certificate": str(c / "ca.pem")}
        forged = ["imuflow/fleet/synth/imu", "imuflow/fleet/@link/ground/synth/imu"]
        everything = ["imuflow/**", "imuflow/fleet/@link/ground/synth/imu", "imuflow/@lv/**",
                      "imuflow/@status/**"]
        procs = []
        try:
            with vehicle:
                wait_for(lambda: (tmp_path / "vehicle" / "run" / "router.json").exists(),
                         what="the vehicle's router")
                # a plain-text client at the TLS endpoint, and a TLS client without a
                # certificate (mutual TLS): both refused
                plain, _ = probe(lab, "intruder", tmp_path, "plain",
                                 connect=[f"tcp/{v_addr2}:{PORT}"])
                nocert, _ = probe(lab, "intruder", tmp_path, "nocert",
                                  connect=[f"tls/{v_addr2}:{PORT}"], extra=ca_only)
                # a peer without credentials that keeps trying: subscribes, and publishes
                intruder, ispec = probe(lab, "intruder", tmp_path, "peer", mode="peer",
                                        connect=[f"tls/{v_addr2}:{PORT}"], extra=ca_only,
                                        subscribe=everything, publish=forged)
                # the ground's own credentials: it may read the vehicle's status (and its
                # link, as the ground's nodes do), not the vehicle's own keys, and it cannot
                # inject into the vehicle's IMU keys (its link's subscriber would start the
                # vehicle's source before the ground's nodes are there: not subscribed here)
                insider, gspec = probe(lab, "ground", tmp_path, "insider",
                                       connect=[f"tls/{v_addr}:{PORT}"], extra=ground_creds,
                                       subscribe=["imuflow/fleet/synth/imu",
                                                  "imuflow/@status/fleet/*"],
                                       publish=forged)
                procs = [plain, nocert, intruder, insider]
                for s in (ispec, gspec):
                    wait_for(lambda s=s: __import__("os").path.exists(s["ready"]),
                             what=f"probe {s['ready']}")
                with ground:
                    v_code, v_out = vehicle.wait()
                    g_code, g_out = ground.wait()
            (tmp_path / "stop").write_text("stop")
            results = {n: probe_result(p) for n, p in
                       zip(("plain", "nocert", "intruder", "insider"), procs)}
        finally:
            (tmp_path / "stop").write_text("stop")
            for p in procs:
                if p.poll() is None:
                    p.kill()
                p.wait(10)
    assert v_code == 0, v_out
    assert g_code == 0, g_out
    assert not results["plain"]["opened"], results["plain"]
    assert not results["nocert"]["opened"], results["nocert"]
    intr = results["intruder"]
    assert intr["puts"] > 0 and intr["received"] == {}, intr          # tried both, got nothing
    ins = results["insider"]
    assert any(k.startswith("imuflow/@status/fleet/") for k in ins["received"]), ins  # allowed
    assert "imuflow/fleet/synth/imu" not in ins["received"], ins      # not its key to read
    v, g = vehicle.summary(), ground.summary()
    sent = v["nodes"]["synth"]["counters"]["messages_out"]
    rec = next(n for n in v["nodes"] if n.startswith("record"))
    # nothing forged arrived: the vehicle's recorder and the ground count only what synth sent
    assert v["nodes"][rec]["counters"]["messages_in"] == sent == 30, v["nodes"][rec]
    hop = g["nodes"]["hop1"]["counters"]
    assert hop["messages_in"] == 30 and hop["samples_in"] == 600, hop
    assert hop.get("decode_errors", 0) == 0 and hop.get("gaps", 0) == 0, hop


def test_certs_make_a_ca_and_host_certificates_that_openssl_verifies(tmp_path):
    import shutil
    import stat
    import subprocess
    import sys

    from cryptography import x509
    from cryptography.x509.oid import NameOID

    folder = tmp_path / "certs"
    r = subprocess.run([sys.executable, "-m", "imuflow", "certs", str(folder),
                        "--host", "vehicle=10.1.2.3,vehicle.local", "--host", "ground"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    ca = x509.load_pem_x509_certificate((folder / "ca.pem").read_bytes())
    v = x509.load_pem_x509_certificate((folder / "vehicle.pem").read_bytes())
    v.verify_directly_issued_by(ca)
    assert v.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "vehicle"
    san = v.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert [str(a) for a in san.get_values_for_type(x509.IPAddress)] == ["10.1.2.3"]
    assert san.get_values_for_type(x509.DNSName) == ["vehicle", "vehicle.local"]
    if shutil.which("openssl"):
        for h in ("vehicle", "ground"):
            o = subprocess.run(["openssl", "verify", "-CAfile", str(folder / "ca.pem"),
                                str(folder / f"{h}.pem")], capture_output=True, text=True)
            assert o.returncode == 0 and o.stdout.strip().endswith("OK"), o
    for name in ("ca.key", "vehicle.key", "vehicle.password", "users.txt"):
        assert stat.S_IMODE((folder / name).stat().st_mode) == 0o600, name
    users = dict(line.split(":", 1) for line in (folder / "users.txt").read_text().splitlines())
    assert users["vehicle"] == (folder / "vehicle.password").read_text().strip()
    # a new vehicle later: the same authority signs it, the dictionary keeps the others
    r = subprocess.run([sys.executable, "-m", "imuflow", "certs", str(folder), "--host", "uav2"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    x509.load_pem_x509_certificate((folder / "uav2.pem").read_bytes()).verify_directly_issued_by(ca)
    assert x509.load_pem_x509_certificate((folder / "ca.pem").read_bytes()) == ca
    assert set(dict(line.split(":", 1) for line in
                    (folder / "users.txt").read_text().splitlines())) == {"vehicle", "ground", "uav2"}
    bad = subprocess.run([sys.executable, "-m", "imuflow", "certs", str(folder), "--host", "9x"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "a host name starts with a letter" in bad.stderr, bad.stderr
    assert "Traceback" not in bad.stderr


def test_acl_allows_a_peer_only_the_link_keys_of_its_edges(tmp_path):
    doc = pipeline({"vehicle": {"nodes": ["synth"]}, "ground": {"nodes": ["hop1", "sink"]}})
    pipe = load(write(tmp_path, doc))
    pipe.hosts["vehicle"].tls = {"ca": "x", "cert": "y", "key": "z"}
    acl = deploy.acl(pipe, "vehicle")
    assert acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    link = "imuflow/fleet/@link/ground/synth/imu"
    assert rules["ground-sub-in"] == {"id": "ground-sub-in", "permission": "allow",
                                      "flows": ["ingress"], "messages": ["declare_subscriber"],
                                      "key_exprs": [link]}
    assert rules["ground-data-out"]["flows"] == ["egress"] and \
        rules["ground-data-out"]["key_exprs"] == [link]
    # the ground may put nothing into the vehicle: it has no edge to it
    assert not any(r["id"].startswith("ground") and "put" in r["messages"] and
                   "ingress" in r["flows"] and not r["key_exprs"][0].startswith("imuflow/@status")
                   for r in acl["rules"])
    subject = next(s for s in acl["subjects"] if s["id"] == "host-ground")
    assert subject == {"id": "host-ground", "cert_common_names": ["ground"]}



def test_a_hosts_zenoh_settings_are_checked_by_zenoh(tmp_path):
    doc = pipeline({"vehicle": {"nodes": ["synth", "hop1", "sink"],
                                "zenoh_config": {"transport/link/tcp/so_sndbuf": 4096,
                                                 "transport/link/tcp/so_nobuf": 1}}})
    got = problems(tmp_path, doc)
    assert len(got) == 1 and got[0].startswith(
        "hosts.vehicle.zenoh_config.transport/link/tcp/so_nobuf: Zenoh does not take"), got
    doc["hosts"]["vehicle"]["zenoh_config"].pop("transport/link/tcp/so_nobuf")
    pipe = load(write(tmp_path, doc))
    assert deploy.router_config(pipe, "vehicle") == {"transport/link/tcp/so_sndbuf": 4096,
                                                     deploy.DROP_WAIT_KEY: 50_000}


def test_the_ground_killed_and_restarted_mid_run_the_vehicle_goes_on(tmp_path):
    import signal
    import subprocess
    import time

    from conftest import wait_for

    with Lab(["vehicle", "ground"], [("vehicle", "ground")]) as lab:
        doc = pipeline(split_hosts(lab), duration_s=20.0)
        first = in_netns(lab, "ground", tmp_path / "first", doc)
        vehicle = in_netns(lab, "vehicle", tmp_path, doc)
        second = in_netns(lab, "ground", tmp_path / "second", doc)
        mcap = tmp_path / "first" / "ground" / "run" / "topics.mcap"
        with vehicle:
            with first:
                # the ground records what it gets (a chunk a second): it is receiving
                wait_for(lambda: mcap.exists() and mcap.stat().st_size > 4000,
                         what="the first ground's recording")
                pids = subprocess.run(["ip", "netns", "pids", lab.ns["ground"]],
                                      capture_output=True, text=True).stdout.split()
                for pid in pids:                      # the whole ground station, at once
                    try:
                        os.kill(int(pid), signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                first.proc.wait(30)
            t_kill = time.monotonic()
            with second:
                g_code, g_out = second.wait()
            v_code, v_out = vehicle.wait()
    assert v_code == 0, v_out
    assert g_code == 0, g_out
    v, g = vehicle.summary(), second.summary()
    synth = v["nodes"]["synth"]
    assert synth["restarts"] == 0 and synth["counters"]["messages_out"] == 200, synth
    rec = next(n for n in v["nodes"] if n.startswith("record"))
    assert v["nodes"][rec]["counters"]["messages_in"] == 200   # the vehicle never stopped
    hop = g["nodes"]["hop1"]["counters"]
    # the restarted ground reports what it missed; with what it got, that is every message
    assert hop["missed_before_join"] > 0, hop
    assert hop["missed_before_join"] + hop["messages_in"] + hop.get("gap_messages", 0) == 200, hop
    # the first ground's file holds its complete chunks (it was killed): a lower bound of
    # what it got; messages are 0.1 s apart
    got_first = len(imu_arrays(mcap, "imuflow/fleet/hop1/imu").get("sensor_time_ns", ())) // 20
    print(f"restarted ground: the first recorded {got_first} messages, the second's first was "
          f"message {hop['missed_before_join']} of 200: at most "
          f"{(hop['missed_before_join'] - got_first) * 0.1:.1f} s without a ground (its start "
          f"included); {time.monotonic() - t_kill:.1f} s from the kill to its end")


def test_link_timeout_s_is_checked_and_reaches_the_ground_nodes(tmp_path):
    hosts = {"vehicle": {"nodes": ["synth"]},
             "ground": {"nodes": ["hop1", "sink"], "link_timeout_s": 0}}
    got = problems(tmp_path, pipeline(hosts))
    assert got == ["hosts.ground.link_timeout_s: got 0; seconds > 0"], got
    hosts["ground"]["link_timeout_s"] = "soon"
    assert problems(tmp_path, pipeline(hosts)) == \
        ["hosts.ground.link_timeout_s: got 'soon'; seconds > 0"]
    hosts["ground"]["link_timeout_s"] = 7.5
    pipe = load(write(tmp_path, pipeline(hosts)), host="ground")
    assert pipe.hosts["ground"].link_timeout_s == 7.5
    assert load(write(tmp_path, pipeline(hosts))).hosts["vehicle"].link_timeout_s == \
        deploy.LINK_TIMEOUT_S


def test_a_publisher_waits_as_long_as_its_own_host_says(tmp_path):
    """``link_wait_s`` is the publishing host's: a vehicle says how long it waits for the
    ground's consumers (it took the consumers' host's setting, and a ground that started late
    under load joined four vehicles' streams at their 40th to 150th message)."""
    from imuflow.runtime.runner import Runner

    doc = pipeline({"vehicle": {"nodes": ["synth"], "listen": ["tcp/127.0.0.1:7447"],
                                "insecure": True, "link_wait_s": 77},
                    "ground": {"nodes": ["hop1", "sink"], "connect": ["tcp/127.0.0.1:7447"],
                               "insecure": True, "link_wait_s": 5}})
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(doc))
    runner = Runner(load(path, host="vehicle"), out_dir=str(tmp_path / "run"), rerun_mode="off")
    (link,) = runner._qos("synth", "imu")["links"]
    assert link["host"] == "ground" and link["wait_s"] == 77.0
    assert link["consumer_nodes"] == ["hop1"]

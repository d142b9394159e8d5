"""`imuflow status`, `list` and `topic echo|hz` against a running pipeline (real processes)."""

import json
import subprocess
import sys

from test_runtime import chain


def cli(*args):
    return subprocess.run([sys.executable, "-m", "imuflow", *args], capture_output=True, text=True,
                          timeout=600)


def test_status_list_and_topic_tools_see_the_running_nodes(pipeline_run):
    run = pipeline_run(chain(duration_s=0.0, rate=200, batch=10, realtime=True, hops=1))
    with run:
        run.wait_status("sink", lambda st: st.counters["samples_in"] >= 100, what="data at the sink")
        endpoint = json.loads((run.run_dir / "router.json").read_text())["endpoint"]
        r = cli("list", "--connect", endpoint)
        assert r.returncode == 0, r.stderr
        assert {"t/synth", "t/hop1", "t/sink", "t/record"} <= set(r.stdout.split())
        r = cli("status", "--connect", endpoint, "--pipeline", "t")
        assert r.returncode == 0 and "passthrough" in r.stdout and "running" in r.stdout, r.stdout
        r = cli("topic", "echo", "hop1/imu", "--pipeline", "t", "--connect", endpoint, "--count", "2")
        assert r.returncode == 0 and r.stdout.count("<ImuBatch from 'hop1'") == 2, r.stdout
        r = cli("topic", "hz", "imuflow/t/synth/imu", "--connect", endpoint, "--duration", "2.5")
        assert r.returncode == 0 and "samples/s" in r.stdout, r.stdout
        rate = float(r.stdout.strip().splitlines()[-1].split(",")[1].split()[0])
        assert 100 < rate < 300, r.stdout          # the source runs at 200 Hz
        run.proc.send_signal(2)
        code, out = run.wait()
    assert code == 0, out

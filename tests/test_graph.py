"""Pipeline checks: every bad graph is rejected before anything starts, with file, line,
node and field in the message."""

import subprocess
import sys
import textwrap

import pytest

from imuflow.runtime.graph import PipelineError, load, mermaid

GOOD = """\
name: t
nodes:
  - id: synth
    service: source_synth
    params: {rate_hz: 200, duration_s: 1}
  - id: hop
    service: passthrough
    inputs: {imu: synth/imu}
  - id: sink
    service: sink
    inputs: {imu: hop/imu}
"""


def write(tmp_path, text):
    p = tmp_path / "p.yaml"
    p.write_text(textwrap.dedent(text))
    return p


def errors_of(tmp_path, text):
    with pytest.raises(PipelineError) as e:
        load(write(tmp_path, text))
    return [str(x) for x in e.value.errors]


def test_good_pipeline_loads_with_defaults_and_order(tmp_path):
    pipe = load(write(tmp_path, GOOD))
    assert pipe.order() == ["synth", "hop", "sink"]
    assert pipe.nodes["synth"].params["rate_hz"] == 200.0
    assert pipe.nodes["synth"].params["batch"] == 10            # default from the manifest
    assert pipe.key("hop", "imu") == "imuflow/t/hop/imu"
    assert "synth -->|imu → imu<br/>ImuBatch| hop" in mermaid(pipe)


@pytest.mark.parametrize("bad, line, expect", [
    (GOOD.replace("service: passthrough", "service: passthru"), 7, ["node 'hop'", "field 'service'", "unknown service 'passthru'", "passthrough"]),
    (GOOD.replace("rate_hz: 200", "rate_hz: fast"), 5, ["node 'synth'", "field 'params.rate_hz'", "expected float"]),
    (GOOD.replace("rate_hz: 200", "rate: 200"), 5, ["field 'params.rate'", "accepted: rate_hz"]),
    (GOOD.replace("rate_hz: 200", "rate_hz: -1"), 5, ["below the minimum"]),
    (GOOD.replace("inputs: {imu: hop/imu}", "inputs: {imu: hop/out}"), 11, ["node 'sink'", "has no output 'out'", "outputs: imu"]),
    (GOOD.replace("inputs: {imu: hop/imu}", "inputs: {imu: nobody/imu}"), 11, ["no node 'nobody'"]),
    (GOOD.replace("inputs: {imu: hop/imu}", "inputs: {gyro: hop/imu}"), 11, ["has no input 'gyro'", "required input 'imu'"]),
    (GOOD.replace("id: hop", "id: synth"), 6, ["duplicate id"]),
    (GOOD.replace("inputs: {imu: synth/imu}", "inputs: {imu: sink/imu}"), None, ["cycle"]),
    (GOOD + "bogus: 1\n", 12, ["unknown top-level field"]),
    (GOOD.replace("    service: sink\n", "    service: sink\n    restart: sometimes\n"), 11, ["never, on-failure, always"]),
])
def test_bad_pipeline_is_rejected_with_where_and_what(tmp_path, bad, line, expect):
    errs = errors_of(tmp_path, bad)
    text = "\n".join(errs)
    assert "p.yaml" in text
    for e in expect:
        assert e in text, text
    if line is not None:
        assert any(f"p.yaml:{line}:" in e for e in errs), text


def test_schema_mismatch_is_rejected(tmp_path):
    plugin = tmp_path / "gnss_source"
    plugin.mkdir()
    (plugin / "service.yaml").write_text(textwrap.dedent("""\
        name: gnss_source
        summary: test
        entry: node.py:X
        source: true
        outputs: {fix: {schema: GnssFix}}
    """))
    errs = errors_of(tmp_path, GOOD.replace("inputs: {imu: hop/imu}", "inputs: {imu: g/fix}") +
                     "  - id: g\n    service: ./gnss_source\n")
    assert any("takes ImuBatch, but g/fix is GnssFix" in e for e in errs), errs


def test_invalid_yaml_names_the_line(tmp_path):
    errs = errors_of(tmp_path, "name: t\nnodes:\n  - id: [unclosed\n")
    assert "p.yaml:" in errs[0] and "not valid YAML" in errs[0]


def test_cli_check_exits_2_and_starts_nothing(tmp_path):
    p = write(tmp_path, GOOD.replace("rate_hz: 200", "rate_hz: fast"))
    r = subprocess.run([sys.executable, "-m", "imuflow", "run", str(p)], capture_output=True,
                       text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 2
    assert "field 'params.rate_hz'" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "recordings").exists()
    r = subprocess.run([sys.executable, "-m", "imuflow", "check", str(p)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and "expected float" in r.stderr
    good = write(tmp_path, GOOD)
    r = subprocess.run([sys.executable, "-m", "imuflow", "check", str(good)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and "ok" in r.stdout


def test_entry_point_plugin_is_found_by_name(tmp_path):
    """An installed plugin (entry point group imuflow.services) is a service by its name."""
    (tmp_path / "myplug.py").write_text(textwrap.dedent('''\
        class Doubler:
            MANIFEST = {"name": "doubler", "summary": "doubles",
                        "inputs": {"imu": {"schema": "ImuBatch"}},
                        "outputs": {"imu": {"schema": "ImuBatch"}},
                        "params": {"factor": {"type": "float", "default": 2.0}}}
    '''))
    dist = tmp_path / "myplug-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: myplug\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[imuflow.services]\ndoubler = myplug:Doubler\n")
    p = write(tmp_path, GOOD.replace("service: passthrough", "service: doubler"))
    r = subprocess.run([sys.executable, "-m", "imuflow", "check", str(p)], capture_output=True,
                       text=True, timeout=120, env={**__import__("os").environ, "PYTHONPATH": str(tmp_path)})
    assert r.returncode == 0, r.stderr
    assert "doubler" in r.stdout


@pytest.mark.parametrize("field, value", [("timeout_s", -3), ("timeout_s", ".nan"),
                                          ("timeout_s", "soon"), ("watchdog_s", -1),
                                          ("watchdog_s", ".inf"), ("watchdog_s", "true")])
def test_a_timeout_or_watchdog_that_is_not_seconds_is_named(tmp_path, field, value):
    node = "  - {id: s, service: source_synth" + (f", {field}: {value}" if field == "watchdog_s" else "") + "}"
    top = f"{field}: {value}\n" if field == "timeout_s" else ""
    path = tmp_path / "p.yaml"
    path.write_text(f"name: p\n{top}nodes:\n{node}\n")
    with pytest.raises(PipelineError) as e:
        load(path)
    assert field in str(e.value) and "seconds above 0" in str(e.value)


def test_timeout_and_watchdog_reach_the_pipeline(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("name: p\ntimeout_s: 90\ndefaults: {watchdog_s: 10}\nnodes:\n"
                    "  - {id: s, service: source_synth}\n  - {id: k, service: sink, "
                    "inputs: {imu: s/imu}, watchdog_s: 0}\n")
    pipe = load(path)
    assert pipe.timeout_s == 90
    assert pipe.nodes["s"].watchdog_s == 10 and pipe.nodes["k"].watchdog_s == 0

BILLION_LAUGHS = """\
name: t
a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]
b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]
c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]
d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]
e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]
f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]
g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]
h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]
i: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h]
nodes: *i
"""


def test_a_billion_laughs_file_is_refused_at_once(tmp_path):
    # issue 17 finding 13: 9^9 values from a few hundred bytes of aliases hung imuflow check
    import time

    assert len(BILLION_LAUGHS) < 600
    t0 = time.perf_counter()
    errs = errors_of(tmp_path, BILLION_LAUGHS)
    assert time.perf_counter() - t0 < 5
    assert "expands to more than 20000 values" in errs[0] and "aliases" in errs[0]


@pytest.mark.parametrize("text, expect", [
    ("name: t\nnodes: &n [*n]\n", "nests deeper than 64"),        # an alias in its own anchor
    ("[" * 5000 + "]" * 5000, "nests deeper"),
])
def test_a_self_referencing_or_deeply_nested_file_is_a_message(tmp_path, text, expect):
    errs = errors_of(tmp_path, text)
    assert expect in errs[0] and "p.yaml" in errs[0]


def test_a_file_that_is_not_utf8_text_names_the_line(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_bytes(GOOD.encode().replace(b"hop/imu", b"hop/\xffimu"))
    with pytest.raises(PipelineError) as e:
        load(p)
    assert "p.yaml:11" in str(e.value.errors[0]) and "not UTF-8" in str(e.value.errors[0])


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])
def test_nan_and_inf_fail_the_range_checks_of_params(tmp_path, value):
    # issue 17 finding 13: NaN compares false with min and max, so it passed them
    errs = errors_of(tmp_path, GOOD.replace("rate_hz: 200", f"rate_hz: {value}"))
    assert "field 'params.rate_hz'" in errs[0] and "expected a finite float" in errs[0]


def test_nan_is_accepted_where_the_manifest_gives_it_a_meaning(tmp_path):
    from imuflow.manifest import builtin_manifest

    spec = builtin_manifest("gnss_fusion").params["declination_deg"]   # NaN: the WMM's
    assert spec.check(float("nan")) is None and spec.check(float("inf")) is not None


PLUGIN = """\
name: plug
summary: a folder service whose code must not run at check
inputs: {imu: {schema: ImuBatch}}
outputs: {imu: {schema: ImuBatch}}
params: {factor: {type: float, default: 2.0}}
entry: node.py:Plug
check: checks.py:check
"""


def test_check_and_graph_do_not_run_a_service_folders_code(tmp_path):
    # issue 17 finding 13: a pipeline file names any folder; reading it must not execute it
    plugin = tmp_path / "plug"
    plugin.mkdir()
    (plugin / "service.yaml").write_text(PLUGIN)
    marker = tmp_path / "ran"
    (plugin / "checks.py").write_text(
        f"open({str(marker)!r}, 'w').close()\n"
        "def check(params):\n    return [('factor', 'too big')] if params['factor'] > 5 else []\n")
    p = write(tmp_path, GOOD.replace("service: passthrough", "service: ./plug")
              + "    params: {factor: 9.0}\n".replace("    params", "    params", 1) * 0)
    p.write_text(p.read_text().replace("service: ./plug\n", "service: ./plug\n    params: {factor: 9.0}\n"))
    for verb in ("check", "graph"):
        r = subprocess.run([sys.executable, "-m", "imuflow", verb, str(p)], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert not marker.exists(), verb
    assert "check not run (plugin code" in subprocess.run(
        [sys.executable, "-m", "imuflow", "check", str(p)], capture_output=True, text=True,
        timeout=120).stdout
    r = subprocess.run([sys.executable, "-m", "imuflow", "check", "--plugin-code", str(p)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "too big" in r.stderr and marker.exists()
    assert load(p).unchecked == ["hop"]
    with pytest.raises(PipelineError):
        load(p, plugin_code=True)


def test_a_set_value_that_is_not_yaml_is_a_message():
    from imuflow.cli import UserError
    from imuflow.cli.run import parse_set

    with pytest.raises(UserError, match=r"--set 'lpf.passband_hz=\\x00': the value is not a YAML value"):
        parse_set(["lpf.passband_hz=\x00"])


@pytest.mark.parametrize("line, field", [
    ("    max_restarts: abc", "max_restarts"), ("    max_restarts: .nan", "max_restarts"),
    ("    backoff_s: [1]", "backoff_s"), ("    backoff_s: .inf", "backoff_s"),
    ("    params: [1]", "params"), ("    inputs: [x]", "inputs"),
])
def test_a_node_field_of_the_wrong_type_is_a_message_not_a_traceback(tmp_path, line, field):
    # issue 17 finding 13: these raised ValueError / TypeError / AttributeError in check
    errs = errors_of(tmp_path, f"name: t\nnodes:\n  - id: synth\n    service: source_synth\n{line}\n")
    assert f"p.yaml:5: node 'synth', field '{field}'" in errs[0]


def test_defaults_that_are_not_a_mapping_are_a_message(tmp_path):
    errs = errors_of(tmp_path, "name: t\ndefaults: [1]\nnodes:\n  - id: s\n    service: source_synth\n")
    assert "field 'defaults': must be a mapping" in errs[0]

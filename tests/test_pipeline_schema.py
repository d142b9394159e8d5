"""The JSON Schema of pipeline files (imuflow/runtime/pipeline_schema.py, ``imuflow schema``):
the committed copy is current, every shipped pipeline names it and passes it, and it
rejects the mistakes ``imuflow check`` rejects that a schema can express (checked against
``imuflow check`` itself on the same file), validated with the jsonschema library."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import jsonschema
import pytest
import yaml

from conftest import REPO
from imuflow.runtime.graph import PipelineError, load
from imuflow.runtime.pipeline_schema import schema_text

SCHEMA_FILE = REPO / "schemas" / "pipeline.schema.json"
SHIPPED = [REPO / "pipeline.yaml", *sorted((REPO / "pipelines").glob("*.yaml"))]

GOOD = """\
name: t
nodes:
  - id: synth
    service: source_synth
    params: {rate_hz: 200, duration_s: 1}
  - id: hop
    service: passthrough
    inputs: {imu: synth/imu}
  - id: lpf
    service: prefilter
    inputs: {imu: hop/imu}
    params: {passband_hz: 10, method: remez}
  - id: sink
    service: sink
    inputs: {imu: lpf/imu}
"""


@pytest.fixture(scope="module")
def validator():
    schema = json.loads(SCHEMA_FILE.read_text())
    jsonschema.Draft7Validator.check_schema(schema)
    return jsonschema.Draft7Validator(schema)


def test_the_committed_schema_is_what_imuflow_schema_writes(tmp_path):
    out = tmp_path / "s.json"
    r = subprocess.run([sys.executable, "-m", "imuflow", "schema", "-o", str(out)], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert out.read_text() == SCHEMA_FILE.read_text() == schema_text(), \
        "schemas/pipeline.schema.json is stale: run imuflow schema -o schemas/pipeline.schema.json"


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_pipeline_names_the_schema_and_passes_it(validator, path):
    first = path.read_text().splitlines()[0]
    rel = "schemas/pipeline.schema.json" if path.parent == REPO else "../schemas/pipeline.schema.json"
    assert first == f"# yaml-language-server: $schema={rel}"
    assert (path.parent / rel).resolve() == SCHEMA_FILE
    errors = [e.message for e in validator.iter_errors(yaml.safe_load(path.read_text()))]
    assert not errors, errors


MISTAKES = [
    ("unknown service", GOOD.replace("service: passthrough", "service: passthru")),
    ("unknown param", GOOD.replace("rate_hz: 200", "rate: 200")),
    ("wrong param type", GOOD.replace("rate_hz: 200", "rate_hz: fast")),
    ("bool for a number", GOOD.replace("rate_hz: 200", "rate_hz: true")),
    ("below the minimum", GOOD.replace("rate_hz: 200", "rate_hz: -1")),
    ("not one of the choices", GOOD.replace("method: remez", "method: magic")),
    ("missing id", GOOD.replace("  - id: hop\n    service", "  - service")),
    ("bad id", GOOD.replace("id: hop", "id: 9hop")),
    ("missing service", GOOD.replace("    service: passthrough\n", "")),
    ("unknown node field", GOOD.replace("    service: sink\n", "    service: sink\n    colour: red\n")),
    ("unknown input", GOOD.replace("inputs: {imu: lpf/imu}", "inputs: {gyro: lpf/imu}")),
    ("required input not wired", GOOD.replace("    inputs: {imu: lpf/imu}\n", "")),
    ("wire not node/output", GOOD.replace("inputs: {imu: lpf/imu}", "inputs: {imu: lpf}")),
    ("unknown top-level field", GOOD + "bogus: 1\n"),
    ("bad restart policy", GOOD.replace("    service: sink\n", "    service: sink\n    restart: sometimes\n")),
    ("negative max_restarts", GOOD.replace("    service: sink\n", "    service: sink\n    max_restarts: -1\n")),
    ("backoff not seconds", GOOD.replace("    service: sink\n", "    service: sink\n    backoff_s: [1]\n")),
    ("params not a mapping", GOOD.replace("params: {passband_hz: 10, method: remez}", "params: [1]")),
    ("inputs not a mapping", GOOD.replace("inputs: {imu: hop/imu}", "inputs: [x]")),
    ("timeout not above 0", "timeout_s: -3\n" + GOOD),
    ("bad pipeline name", GOOD.replace("name: t", "name: 'a b'")),
    ("unknown record key", "record: {path: x.mcap, colour: red}\n" + GOOD),
    ("record.foxglove not a bool", "record: {path: x.mcap, foxglove: maybe}\n" + GOOD),
    ("unknown zenoh key", "zenoh: {mode: peer, speed: 3}\n" + GOOD),
    ("defaults not a mapping", "defaults: [1]\n" + GOOD),
    ("no nodes", "name: t\nnodes: []\n"),
    ("foxglove port above 65535", GOOD + "  - {id: fox, service: foxglove, inputs: {imu: lpf/imu}, "
                                         "params: {port: 70000}}\n"),
]


@pytest.mark.parametrize("what, text", MISTAKES, ids=[m[0] for m in MISTAKES])
def test_the_schema_rejects_what_imuflow_check_rejects(validator, tmp_path, what, text):
    path = tmp_path / "p.yaml"
    path.write_text(textwrap.dedent(text))
    with pytest.raises(PipelineError):           # the reference: imuflow check's own loader
        load(path)
    errors = list(validator.iter_errors(yaml.safe_load(path.read_text())))
    assert errors, f"{what}: the schema accepts it"


def test_the_schema_accepts_what_imuflow_check_accepts(validator, tmp_path):
    for text in (GOOD, GOOD + "  - {id: fox, service: foxglove, inputs: {a: lpf/imu, b: synth/imu}, "
                              "params: {port: 0, wait_for_client_s: 2.5}}\n",
                 "record: {path: x.mcap, foxglove: true}\ntimeout_s: 60\n" + GOOD):
        path = tmp_path / "p.yaml"
        path.write_text(text)
        load(path)
        errors = [e.message for e in validator.iter_errors(yaml.safe_load(text))]
        assert not errors, errors


def test_the_schema_names_each_params_help_default_and_bounds(validator):
    """What an editor shows on hover and completes: from the prefilter's manifest."""
    from imuflow.manifest import builtin_manifest

    schema = validator.schema
    m = builtin_manifest("prefilter")
    params = schema["definitions"]["service_prefilter"]["properties"]["params"]["properties"]
    assert set(params) == set(m.params)
    for name, p in m.params.items():
        assert p.help in params[name]["description"]
        if p.min is not None:
            assert params[name]["minimum"] == p.min
        if p.choices:
            assert set(p.choices) <= set(params[name]["enum"])

"""A JSON Schema of pipeline files, generated from the service manifests, for YAML editors.

A pipeline file that names it (``# yaml-language-server: $schema=schemas/pipeline.schema.json``
on its first line) gets completion and checking of the top-level sections, the node fields,
each built-in service's params (type, choices, minimum, maximum, help, default) and inputs,
and the form of a wire (``node/output``). What a schema cannot say stays with
``imuflow check`` (:mod:`imuflow.runtime.graph`): that a wired node exists and has that
output of that schema, duplicate ids, cycles, files that must exist, a service's own check.

The schema is JSON Schema draft-07 (what yaml-language-server reads best). ``imuflow schema``
writes it; ``schemas/pipeline.schema.json`` is the committed copy (a test keeps it current).
"""

from __future__ import annotations

import importlib.metadata
import json

from imuflow import manifest as mf
from imuflow.runtime import deploy, fleet, graph

_JSON_TYPES = {"float": "number", "int": "integer", "str": "string", "bool": "boolean",
               "list": "array", "dict": "object"}
ID_PATTERN = graph._ID.pattern
WIRE_PATTERN = r"^[^/]+/[^/]+$"
# a folder path (./x, /x, a/b) or module:Class; a plain name must be a built-in or a plugin
OTHER_SERVICE_PATTERN = r"^(\.|/|[^:]*/|[A-Za-z_][A-Za-z0-9_.]*:[A-Za-z_][A-Za-z0-9_]*$)"


def _describe(text: str, unit: str = "") -> str:
    return f"{text} ({unit})" if unit else text


def param_schema(p: mf.Param) -> dict:
    """The schema of one manifest param (None is accepted where the param is not required,
    as :meth:`imuflow.manifest.Param.check` does)."""
    s: dict = {"description": _describe(p.help, p.unit)}
    if p.type in _JSON_TYPES:
        t = _JSON_TYPES[p.type]
        s["type"] = t if p.required else [t, "null"]
    if p.choices:
        s["enum"] = list(p.choices) + ([] if p.required else [None])
    if p.min is not None:
        s["minimum"] = p.min
    if p.max is not None:
        s["maximum"] = p.max
    if p.default is not None and _jsonable(p.default):   # NaN or inf: a meaning, not JSON
        s["default"] = p.default
    return s


def _jsonable(value) -> bool:
    try:
        json.dumps(value, allow_nan=False)
        return True
    except (TypeError, ValueError):
        return False


def service_schema(m: mf.Manifest) -> dict:
    """What a node of service ``m`` may hold in ``params`` and ``inputs``."""
    params = {name: param_schema(p) for name, p in m.params.items()}
    required = [n for n, p in m.params.items() if p.required and p.default is None]
    pschema: dict = {"type": "object", "properties": params, "additionalProperties": False}
    if required:
        pschema["required"] = required
    wire = {"type": "string", "pattern": WIRE_PATTERN}
    ischema: dict = {"type": "object"}
    if m.dynamic_inputs:
        ischema["additionalProperties"] = dict(wire, description="node/output")
    else:
        ischema["properties"] = {n: dict(wire, description=f"{port.schema}: {port.help}".rstrip(": "))
                                 for n, port in m.inputs.items()}
        ischema["additionalProperties"] = False
    req_inputs = [n for n, port in m.inputs.items() if port.required]
    if req_inputs:
        ischema["required"] = req_inputs
    then: dict = {"properties": {"params": pschema, "inputs": ischema}}
    need = (["params"] if required else []) + (["inputs"] if req_inputs else [])
    if need:
        then["required"] = need
    return then


def pipeline_schema() -> dict:
    """The JSON Schema (a dict) of pipeline files, from the built-in services' manifests and
    the installed plugins' names."""
    builtins = {name: mf.builtin_manifest(name) for name in mf.builtin_services()}
    plugins = sorted(ep.name for ep in importlib.metadata.entry_points(group=mf.ENTRY_POINT_GROUP))
    seconds = {"type": "number", "minimum": 0}
    qos = {"type": "object", "additionalProperties": False, "properties": {
        "reliability": {"enum": list(deploy.RELIABILITY)},
        "congestion": {"enum": list(deploy.CONGESTION)},
        "priority": {"enum": list(deploy.PRIORITIES)},
        "express": {"type": "boolean"}}}
    assert set(qos["properties"]) == set(deploy.QOS_KEYS), "QOS_KEYS and the schema disagree"
    policy = {"enum": list(graph.RESTART_POLICIES), "description": graph.NODE_KEYS["restart"]}
    node_props = {
        "id": {"type": "string", "pattern": ID_PATTERN, "description": graph.NODE_KEYS["id"]},
        "service": {"description": graph.NODE_KEYS["service"], "anyOf": [
            {"enum": sorted(builtins) + plugins},
            {"type": "string", "pattern": OTHER_SERVICE_PATTERN}]},
        "inputs": {"type": "object", "description": graph.NODE_KEYS["inputs"],
                   "additionalProperties": {"type": "string", "pattern": WIRE_PATTERN}},
        "params": {"type": "object", "description": graph.NODE_KEYS["params"]},
        "restart": policy,
        "max_restarts": {"type": "integer", "minimum": 0,
                         "description": graph.NODE_KEYS["max_restarts"]},
        "backoff_s": dict(seconds, description=graph.NODE_KEYS["backoff_s"]),
        "watchdog_s": dict(seconds, description=graph.NODE_KEYS["watchdog_s"]),
        "qos": {"type": "object", "description": graph.NODE_KEYS["qos"],
                "additionalProperties": qos},
        "description": {"type": "string"},
    }
    assert set(node_props) == set(graph.NODE_KEYS), "NODE_KEYS and the schema disagree"
    node = {"type": "object", "required": ["id", "service"], "properties": node_props,
            "additionalProperties": False,
            "allOf": [{"if": {"properties": {"service": {"const": name}}, "required": ["service"]},
                       "then": {"$ref": f"#/definitions/service_{name}"}}
                      for name in sorted(builtins)]}
    strings = {"type": "array", "items": {"type": "string"}}
    host = {
        "nodes": dict(strings, description=deploy.HOST_KEYS["nodes"]),
        "listen": dict(strings, description=deploy.HOST_KEYS["listen"]),
        "connect": dict(strings, description=deploy.HOST_KEYS["connect"]),
        "tls": {"type": "object", "additionalProperties": False, "description": deploy.HOST_KEYS["tls"],
                "properties": {k: {"type": "string"} for k in deploy.TLS_KEYS}},
        "auth": {"type": "object", "additionalProperties": False, "description": deploy.HOST_KEYS["auth"],
                 "properties": {k: {"type": "string"} for k in deploy.AUTH_KEYS}},
        "insecure": {"type": "boolean", "description": deploy.HOST_KEYS["insecure"]},
        "link_wait_s": dict(seconds, description=deploy.HOST_KEYS["link_wait_s"]),
        "link_timeout_s": dict(seconds, description=deploy.HOST_KEYS["link_timeout_s"]),
        "zenoh_config": {"type": "object", "description": deploy.HOST_KEYS["zenoh_config"]},
        "vehicle": {"type": "string", "pattern": ID_PATTERN,
                    "description": fleet.HOST_KEYS["vehicle"]},
    }
    assert set(host) == set(deploy.HOST_KEYS) | set(fleet.HOST_KEYS), \
        "HOST_KEYS and the schema disagree"
    name = {"type": "string", "pattern": ID_PATTERN}
    vehicle = {"type": "object", "additionalProperties": False, "properties": {
        "params": {"type": "object", "description": fleet.VEHICLE_KEYS["params"],
                   "additionalProperties": {"type": "object"}}}}
    assert set(vehicle["properties"]) == set(fleet.VEHICLE_KEYS), "VEHICLE_KEYS and the schema disagree"
    fleet_schema = {"type": "object", "additionalProperties": False,
                    "description": graph.TOP_LEVEL_KEYS["fleet"], "properties": {
                        "vehicles": {"description": fleet.FLEET_KEYS["vehicles"], "anyOf": [
                            {"type": "array", "items": name, "minItems": 1},
                            {"type": "object", "minProperties": 1,
                             "propertyNames": name,
                             "additionalProperties": {"anyOf": [vehicle, {"type": "null"}]}}]},
                        "nodes": dict(strings, description=fleet.FLEET_KEYS["nodes"])}}
    assert set(fleet_schema["properties"]) == set(fleet.FLEET_KEYS), "FLEET_KEYS and the schema disagree"
    top = {
        "name": {"type": "string", "pattern": ID_PATTERN, "description": graph.TOP_LEVEL_KEYS["name"]},
        "description": {"type": "string"},
        "zenoh": {"type": "object", "additionalProperties": False, "properties": {
            "mode": {"enum": ["peer", "client"]}, "connect": strings, "listen": strings,
            "router": {"type": "boolean"}}},
        "rerun": {"type": "object", "additionalProperties": False, "properties": {
            "save": {"type": "string"}, "spawn": {"type": "boolean"},
            "connect": {"type": "string"}, "enabled": {"type": "boolean"}}},
        "record": {"type": "object", "additionalProperties": False, "properties": {
            "path": {"type": "string"}, "topics": strings,
            "rotate_mb": dict(seconds, description="start a new file after this size, MB"),
            "rotate_s": dict(seconds, description="start a new file after this duration, s"),
            "foxglove": {"type": "boolean", "description": "also write Foxglove-schema channels"}}},
        "defaults": {"type": "object", "additionalProperties": False, "properties": {
            "restart": policy, "max_restarts": node_props["max_restarts"],
            "backoff_s": node_props["backoff_s"], "watchdog_s": node_props["watchdog_s"]}},
        "timeout_s": {"type": "number", "exclusiveMinimum": 0,
                      "description": graph.TOP_LEVEL_KEYS["timeout_s"]},
        "qos": {"type": "object", "additionalProperties": False, "description": graph.TOP_LEVEL_KEYS["qos"],
                "properties": {"local": qos, "remote": qos}},
        "hosts": {"type": "object", "description": graph.TOP_LEVEL_KEYS["hosts"],
                  "additionalProperties": {"type": "object", "additionalProperties": False,
                                           "properties": host}},
        "fleet": fleet_schema,
        "nodes": {"type": "array", "minItems": 1, "items": {"$ref": "#/definitions/node"},
                  "description": graph.TOP_LEVEL_KEYS["nodes"]},
    }
    for section, keys in (("zenoh", graph.ZENOH_KEYS), ("rerun", graph.RERUN_KEYS),
                          ("record", graph.RECORD_KEYS)):
        assert set(top[section]["properties"]) == set(keys), f"{section} keys and the schema disagree"
    assert set(top) == set(graph.TOP_LEVEL_KEYS), "TOP_LEVEL_KEYS and the schema disagree"
    definitions = {"node": node}
    definitions.update({f"service_{name}": service_schema(m) for name, m in sorted(builtins.items())})
    return {"$schema": "http://json-schema.org/draft-07/schema#",
            "title": "imuflow pipeline file",
            "description": "generated by `imuflow schema` from the service manifests",
            "type": "object", "required": ["nodes"], "properties": top,
            "additionalProperties": False, "definitions": definitions}


def schema_text() -> str:
    """The schema as the committed file holds it (sorted keys, two-space indent)."""
    return json.dumps(pipeline_schema(), indent=2, sort_keys=True, ensure_ascii=False) + "\n"

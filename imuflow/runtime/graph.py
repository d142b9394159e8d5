"""Pipeline files: load ``pipeline.yaml``, check it against the service manifests.

Every error names the file, the line, the node and the field, and says what is accepted, so
that ``imuflow check`` can reject a bad graph before anything starts. See the README for the
file format; :data:`TOP_LEVEL_KEYS` and :data:`NODE_KEYS` list what is accepted.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from imuflow import manifest as mf

TOP_LEVEL_KEYS = {
    "name": "pipeline name (letters, digits, - and _): the Zenoh key prefix imuflow/<name>/",
    "description": "free text",
    "zenoh": "{mode: peer|client, connect: [endpoints], listen: [endpoints], router: true|false}",
    "rerun": "{save: PATH, spawn: true, connect: URL, enabled: false}",
    "record": "{path: PATH.mcap, topics: [patterns]}",
    "defaults": "{restart: never|on-failure|always, max_restarts: N, backoff_s: S}",
    "nodes": "the list of nodes",
}
NODE_KEYS = {
    "id": "unique node id (letters, digits, - and _)",
    "service": "built-in service name, a folder path, module:Class, or a plugin name",
    "inputs": "{input: node/output}",
    "params": "{param: value} as the service's manifest lists",
    "restart": "never | on-failure | always",
    "max_restarts": "restarts allowed before the node has failed for good",
    "backoff_s": "seconds before the first restart (doubles each time)",
    "description": "free text",
}
RESTART_POLICIES = ("never", "on-failure", "always")
ZENOH_KEYS = ("mode", "connect", "listen", "router")
RERUN_KEYS = ("save", "spawn", "connect", "enabled")
RECORD_KEYS = ("path", "topics", "rotate_mb", "rotate_s")
_ID = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


@dataclass
class GraphError:
    file: str
    line: int | None
    node: str | None
    field: str | None
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else self.file
        who = []
        if self.node:
            who.append(f"node {self.node!r}")
        if self.field:
            who.append(f"field {self.field!r}")
        return f"{where}: {', '.join(who) + ': ' if who else ''}{self.message}"


class PipelineError(ValueError):
    """A pipeline file that failed its checks; ``errors`` lists every problem found."""

    def __init__(self, errors: list[GraphError]):
        self.errors = errors
        super().__init__("\n".join(str(e) for e in errors))


@dataclass
class NodeSpec:
    id: str
    service: str
    manifest: mf.Manifest
    params: dict
    inputs: dict[str, tuple[str, str]]          # input -> (node id, output)
    restart: str = "on-failure"
    max_restarts: int = 3
    backoff_s: float = 0.5
    line: int | None = None
    input_schemas: dict = field(default_factory=dict)  # schemas of dynamic inputs

    @property
    def is_source(self) -> bool:
        return self.manifest.source


@dataclass
class Pipeline:
    name: str
    path: Path
    nodes: dict[str, NodeSpec]
    zenoh: dict = field(default_factory=dict)
    rerun: dict = field(default_factory=dict)
    record: dict | None = None
    description: str = ""

    def key(self, node: str, output: str) -> str:
        """The Zenoh key of a node's output."""
        return f"imuflow/{self.name}/{node}/{output}"

    def consumers(self, node: str, output: str) -> list[tuple[str, str]]:
        """(node id, input) pairs wired to ``node/output``."""
        return [(n.id, i) for n in self.nodes.values() for i, src in n.inputs.items()
                if src == (node, output)]

    def downstream(self, node: str) -> set[str]:
        return {n.id for n in self.nodes.values() for src in n.inputs.values() if src[0] == node}

    def order(self) -> list[str]:
        """Node ids in topological order (sources first)."""
        done: list[str] = []
        seen: set[str] = set()

        def visit(nid):
            if nid in seen:
                return
            seen.add(nid)
            for src, _ in self.nodes[nid].inputs.values():
                if src in self.nodes:
                    visit(src)
            done.append(nid)

        for nid in self.nodes:
            visit(nid)
        return done


class _Loader:
    """YAML to Python objects, remembering the line of every mapping key and item."""

    def __init__(self, text: str, file: str):
        self.file = file
        self.lines: dict[tuple, int] = {}
        self.root = yaml.compose(text)

    def build(self, node=None, path=()):
        node = self.root if node is None else node
        self.lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            out = {}
            for k, v in node.value:
                key = yaml.safe_load(yaml.serialize(k)) if not isinstance(k, yaml.ScalarNode) else k.value
                self.lines[path + (key,)] = k.start_mark.line + 1
                out[key] = self.build(v, path + (key,))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.build(v, path + (i,)) for i, v in enumerate(node.value)]
        return yaml.safe_load(yaml.serialize(node))

    def line(self, *path) -> int | None:
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get((), None)


def load(path: str | Path, overrides: dict | None = None, only: list[str] | None = None) -> Pipeline:
    """Load and check a pipeline file; raise :class:`PipelineError` listing every problem.

    Parameters
    ----------
    path : path of the YAML file
    overrides : {node_id: {param: value}} applied over the file (``imuflow run --set``)
    only : restrict to these node ids (``--only``); their inputs from other nodes are then
        expected on the shared Zenoh network and are not checked for presence.
    """
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise PipelineError([GraphError(file, None, None, None, f"cannot read: {e.strerror}")]) from None
    try:
        loader = _Loader(text, file)
        raw = loader.build() if loader.root is not None else None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise PipelineError([GraphError(file, mark.line + 1 if mark else None, None, None,
                                        f"not valid YAML: {getattr(e, 'problem', e)}")]) from None
    return check(raw, loader, file, path.parent, overrides or {}, only)


def check(raw, loader: _Loader, file: str, base_dir: Path, overrides: dict,
          only: list[str] | None) -> Pipeline:
    errors: list[GraphError] = []

    def err(message, *path, node=None, fld=None):
        errors.append(GraphError(file, loader.line(*path), node, fld, message))

    if not isinstance(raw, dict):
        raise PipelineError([GraphError(file, 1, None, None, "a pipeline file is a mapping with "
                                        "'name' and 'nodes'")])
    for key in raw:
        if key not in TOP_LEVEL_KEYS:
            err(f"unknown top-level field; accepted: {', '.join(TOP_LEVEL_KEYS)}", key, fld=key)
    name = raw.get("name", Path(file).stem)
    if not isinstance(name, str) or not _ID.match(name):
        err("the pipeline name must start with a letter and hold only letters, digits, - and _",
            "name", fld="name")
        name = "pipeline"
    for section, keys in (("zenoh", ZENOH_KEYS), ("rerun", RERUN_KEYS), ("record", RECORD_KEYS)):
        value = raw.get(section)
        if value is None:
            continue
        if not isinstance(value, dict):
            err(f"must be a mapping with keys {', '.join(keys)}", section, fld=section)
            continue
        for k in value:
            if k not in keys:
                err(f"unknown key; accepted: {', '.join(keys)}", section, k, fld=f"{section}.{k}")
    defaults = raw.get("defaults") or {}
    nodes_raw = raw.get("nodes")
    if not isinstance(nodes_raw, list) or not nodes_raw:
        err("'nodes' must be a non-empty list of nodes", "nodes", fld="nodes")
        raise PipelineError(errors)

    nodes: dict[str, NodeSpec] = {}
    for i, nraw in enumerate(nodes_raw):
        p = ("nodes", i)
        if not isinstance(nraw, dict):
            err("each node is a mapping with at least 'id' and 'service'", *p)
            continue
        nid = nraw.get("id")
        if not isinstance(nid, str) or not _ID.match(nid):
            err("a node needs an 'id' that starts with a letter and holds only letters, digits, "
                "- and _", *p, "id", fld="id")
            continue
        if nid in nodes:
            err(f"duplicate id: {nid!r} is already the id of the node on line {nodes[nid].line}",
                *p, "id", node=nid, fld="id")
            continue
        for k in nraw:
            if k not in NODE_KEYS:
                err(f"unknown field; accepted: {', '.join(NODE_KEYS)}", *p, k, node=nid, fld=k)
        service = nraw.get("service")
        try:
            manifest = mf.resolve(service, base_dir)
        except mf.ManifestError as e:
            err(str(e), *p, "service", node=nid, fld="service")
            continue
        params = manifest.defaults()
        given = dict(nraw.get("params") or {})
        given.update(overrides.get(nid, {}))
        for pname, value in given.items():
            spec = manifest.params.get(pname)
            if spec is None:
                err(f"unknown param for service {manifest.name!r}; accepted: "
                    f"{', '.join(manifest.params) or 'none'}", *p, "params", pname, node=nid,
                    fld=f"params.{pname}")
                continue
            problem = spec.check(value)
            if problem:
                err(problem, *p, "params", pname, node=nid, fld=f"params.{pname}")
            params[pname] = float(value) if spec.type == "float" and isinstance(value, int) else value
        for pname, spec in manifest.params.items():
            if spec.required and params.get(pname) is None:
                err(f"required param missing: {spec.accepted()} — {spec.help}", *p, node=nid,
                    fld=f"params.{pname}")
        inputs = {}
        for iname, src in (nraw.get("inputs") or {}).items():
            if iname not in manifest.inputs and not manifest.dynamic_inputs:
                err(f"service {manifest.name!r} has no input {iname!r}; inputs: "
                    f"{', '.join(manifest.inputs) or 'none'}", *p, "inputs", iname, node=nid,
                    fld=f"inputs.{iname}")
                continue
            if not isinstance(src, str) or src.count("/") != 1:
                err(f"an input is wired as 'node/output', got {src!r}", *p, "inputs", iname,
                    node=nid, fld=f"inputs.{iname}")
                continue
            inputs[iname] = tuple(src.split("/"))
        restart = nraw.get("restart", defaults.get("restart", "on-failure"))
        if restart not in RESTART_POLICIES:
            err(f"got {restart!r}; accepted: {', '.join(RESTART_POLICIES)}", *p, "restart",
                node=nid, fld="restart")
        spec = NodeSpec(nid, service, manifest, params, inputs, restart,
                        int(nraw.get("max_restarts", defaults.get("max_restarts", 3))),
                        float(nraw.get("backoff_s", defaults.get("backoff_s", 0.5))),
                        loader.line(*p))
        nodes[nid] = spec
        for iname, port in manifest.inputs.items():
            if port.required and iname not in inputs:
                err(f"required input {iname!r} ({port.schema}) is not wired", *p, node=nid,
                    fld=f"inputs.{iname}")
        checker = mf.param_checker(manifest)
        if checker is not None:
            try:
                for fld, message in checker(params):
                    err(message, *p, "params", fld, node=nid, fld=f"params.{fld}")
            except Exception as e:  # a service's checker must not crash the check
                err(f"the service's parameter check failed: {e}", *p, node=nid)

    # wiring: sources exist, schemas agree
    for i, spec in enumerate(nodes.values()):
        idx = next(j for j, n in enumerate(nodes_raw) if isinstance(n, dict) and n.get("id") == spec.id)
        for iname, (src_node, src_out) in spec.inputs.items():
            path = ("nodes", idx, "inputs", iname)
            if src_node not in nodes:
                if only is None:
                    err(f"wired to {src_node}/{src_out}, but there is no node {src_node!r}; nodes: "
                        f"{', '.join(nodes)}", *path, node=spec.id, fld=f"inputs.{iname}")
                continue
            outs = nodes[src_node].manifest.outputs
            if src_out not in outs:
                err(f"node {src_node!r} ({nodes[src_node].manifest.name}) has no output "
                    f"{src_out!r}; outputs: {', '.join(outs) or 'none'}", *path, node=spec.id,
                    fld=f"inputs.{iname}")
                continue
            want = spec.manifest.inputs.get(iname)
            if want is not None and outs[src_out].schema != want.schema:
                err(f"input {iname!r} takes {want.schema}, but {src_node}/{src_out} is "
                    f"{outs[src_out].schema}", *path, node=spec.id, fld=f"inputs.{iname}")
    cycle = _find_cycle(nodes)
    if cycle:
        err("the graph has a cycle: " + " -> ".join(cycle), "nodes", fld="inputs")
    if errors:
        raise PipelineError(errors)
    pipe = Pipeline(name, Path(file), nodes, raw.get("zenoh") or {}, raw.get("rerun") or {},
                    raw.get("record"), raw.get("description", ""))
    if only:
        missing = [n for n in only if n not in nodes]
        if missing:
            raise PipelineError([GraphError(file, None, n, None, f"--only names an unknown node; "
                                            f"nodes: {', '.join(nodes)}") for n in missing])
        pipe.nodes = {k: v for k, v in nodes.items() if k in only}
    return pipe


def _find_cycle(nodes: dict[str, NodeSpec]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(nid):
        state[nid] = 1
        stack.append(nid)
        for src, _ in nodes[nid].inputs.values():
            if src not in nodes:
                continue
            if state.get(src) == 1:
                return stack[stack.index(src):] + [src]
            if src not in state:
                found = visit(src)
                if found:
                    return found
        state[nid] = 2
        stack.pop()
        return None

    for nid in nodes:
        if nid not in state:
            found = visit(nid)
            if found:
                return list(reversed(found))
    return None


def mermaid(pipe: Pipeline) -> str:
    """The graph as a Mermaid flowchart (edges labelled with output -> input and schema)."""
    lines = ["flowchart LR"]
    for n in pipe.nodes.values():
        shape = ("([", "])") if n.is_source else ("[", "]")
        lines.append(f'    {n.id}{shape[0]}"{n.id}<br/><small>{n.manifest.name}</small>"{shape[1]}')
    for n in pipe.nodes.values():
        for iname, (src, out) in n.inputs.items():
            schema = n.manifest.inputs[iname].schema if iname in n.manifest.inputs else ""
            lines.append(f"    {src} -->|{out} → {iname}<br/>{schema}| {n.id}")
    return "\n".join(lines) + "\n"

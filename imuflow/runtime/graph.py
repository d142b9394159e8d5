"""Pipeline files: load ``pipeline.yaml``, check it against the service manifests.

Every error names the file, the line, the node and the field, and says what is accepted, so
that ``imuflow check`` can reject a bad graph before anything starts. See the README for the
file format; :data:`TOP_LEVEL_KEYS` and :data:`NODE_KEYS` list what is accepted.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from imuflow import manifest as mf
from imuflow.runtime.watchdog import WATCHDOG_S

TOP_LEVEL_KEYS = {
    "name": "pipeline name (letters, digits, - and _): the Zenoh key prefix imuflow/<name>/",
    "description": "free text",
    "zenoh": "{mode: peer|client, connect: [endpoints], listen: [endpoints], router: true|false}",
    "rerun": "{save: PATH, spawn: true, connect: URL, enabled: false}",
    "record": "{path: PATH.mcap, topics: [patterns], foxglove: true|false}",
    "defaults": "{restart: never|on-failure|always, max_restarts: N, backoff_s: S, "
                "watchdog_s: S}",
    "timeout_s": "wall-clock seconds after which the whole run is stopped and counts as failed",
    "qos": "{local: {QoS}, remote: {QoS}}: the default QoS of local edges and of edges that "
           "cross hosts (runtime/deploy.py)",
    "hosts": "{host: {nodes: [ids], listen: [endpoints], connect: [endpoints], tls: {...}, "
             "auth: {...}}}: the parts of a split pipeline (imuflow run --host HOST)",
    "fleet": "{vehicles: [names] or {name: {params: {node: {...}}}}, nodes: [ids]}: the nodes "
             "run once per vehicle, keys imuflow/<name>/<vehicle>/<node>/<output> "
             "(runtime/fleet.py)",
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
    "watchdog_s": "seconds of silence (no status) or of input taken by nobody after which the "
                  "node is reported hung and restarted by its policy (0: no watchdog)",
    "qos": "{input: {reliability, congestion, priority, express}}: the QoS of an input's edge",
    "description": "free text",
}
RESTART_POLICIES = ("never", "on-failure", "always")
ZENOH_KEYS = ("mode", "connect", "listen", "router")
RERUN_KEYS = ("save", "spawn", "connect", "enabled")
RECORD_KEYS = ("path", "topics", "rotate_mb", "rotate_s", "foxglove")
_ID = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")
MAX_FILE_BYTES = 1 << 20
"""Largest pipeline file read (a pipeline is a few kB; this bounds the parser's work)."""
MAX_VALUES = 20_000
"""Most values (mappings, lists, scalars) a pipeline file may expand to: YAML aliases reuse
a node, so a few hundred bytes of nested aliases ("billion laughs") would otherwise expand to
billions of values while the file is built and hang ``imuflow check``."""
MAX_DEPTH = 64
"""Deepest nesting of mappings and lists (an alias inside its own anchor never ends)."""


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
    watchdog_s: float = WATCHDOG_S
    input_schemas: dict = field(default_factory=dict)  # schemas of dynamic inputs
    qos: dict = field(default_factory=dict)            # input -> QoS fields given (deploy.Qos)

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
    only: list[str] | None = None   # ``--only``: the rest of the graph runs elsewhere
    unchecked: list[str] = field(default_factory=list)  # nodes whose folder's own check
    #                                                     was not run (plugin code not loaded)
    timeout_s: float | None = None  # the whole run's wall-clock limit
    hosts: dict = field(default_factory=dict)       # host -> deploy.HostSpec
    host: str | None = None                         # ``--host``: the part run here
    graph: dict = field(default_factory=dict)       # every node of the file (``nodes``: this part)
    qos_defaults: dict = field(default_factory=dict)  # "local"/"remote" -> deploy.Qos
    fleet: object = None                            # fleet.FleetSpec (``fleet:``) or None

    def host_of(self, node: str) -> str | None:
        """The host a node runs on (None without ``hosts``)."""
        return next((h.name for h in self.hosts.values() if node in h.nodes), self.host)

    def edge_qos(self, node: str, input: str, deployed: bool = True):
        """The :class:`~imuflow.runtime.deploy.Qos` of ``node``'s input ``input``; an edge
        between two hosts is of the remote kind when ``deployed`` (False: the whole graph runs
        on one machine)."""
        from imuflow.runtime import deploy

        spec = self.nodes.get(node) or self.graph[node]
        src = spec.inputs[input][0]
        kind = "remote" if deployed and self.host_of(src) != self.host_of(node) else "local"
        base = self.qos_defaults.get(kind) or deploy.DEFAULT_QOS[kind]
        return deploy.merged(base, spec.qos.get(input, {}))

    def key(self, node: str, output: str) -> str:
        """The Zenoh key of a node's output."""
        from imuflow.runtime.fleet import node_path
        from imuflow.runtime.transport import data_key

        return data_key(self.name, node_path(node), output)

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
        self.values = 0
        self.root = yaml.compose(text)
        self._scalars = yaml.constructor.SafeConstructor()

    def build(self, node=None, path=()):
        node = self.root if node is None else node
        self.values += 1
        if self.values > MAX_VALUES or len(path) > MAX_DEPTH:
            what = (f"it expands to more than {MAX_VALUES} values" if self.values > MAX_VALUES
                    else f"it nests deeper than {MAX_DEPTH} levels")
            raise PipelineError([GraphError(
                self.file, node.start_mark.line + 1, None, None,
                f"{what} (YAML aliases '*name' that repeat an anchor '&name', or an alias inside "
                f"its own anchor); a pipeline file is a few nodes: write the values out")])
        self.lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            out = {}
            for k, v in node.value:
                key = self._scalars.construct_object(k, deep=True) if not isinstance(k, yaml.ScalarNode) else k.value
                self.lines[path + (key,)] = k.start_mark.line + 1
                out[key] = self.build(v, path + (key,))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.build(v, path + (i,)) for i, v in enumerate(node.value)]
        return self._scalars.construct_object(node, deep=True)

    def line(self, *path) -> int | None:
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get((), None)


def load(path: str | Path, overrides: dict | None = None, only: list[str] | None = None,
         plugin_code: bool = False, host: str | None = None) -> Pipeline:
    """Load and check a pipeline file; raise :class:`PipelineError` listing every problem.

    Parameters
    ----------
    path : path of the YAML file
    overrides : {node_id: {param: value}} applied over the file (``imuflow run --set``)
    only : restrict to these node ids (``--only``); their inputs from other nodes are then
        expected on the shared Zenoh network and are not checked for presence.
    plugin_code : import the code of service folders outside ``services/`` (their stage's or
        ``check:`` function's parameter check); False (``imuflow check``, ``graph``) checks
        their manifests only and lists those nodes in :attr:`Pipeline.unchecked`: a pipeline
        file can name any folder, and reading it must not run that folder's code.
    host : run only this host's part of a pipeline with ``hosts:`` (``--host``)
    """
    path = Path(path)
    file = str(path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise PipelineError([GraphError(file, None, None, None, f"{size} bytes: not a pipeline "
                                            f"file (at most {MAX_FILE_BYTES} bytes read)")])
        text = path.read_bytes().decode("utf-8")
    except OSError as e:
        raise PipelineError([GraphError(file, None, None, None, f"cannot read: {e.strerror}")]) from None
    except UnicodeDecodeError as e:
        line = text_line(path.read_bytes(), e.start)
        raise PipelineError([GraphError(file, line, None, None, f"not UTF-8 text (byte {e.start} "
                                        f"is 0x{e.object[e.start]:02x}); a pipeline file is "
                                        f"YAML text")]) from None
    try:
        loader = _Loader(text, file)
        raw = loader.build() if loader.root is not None else None
    except RecursionError:
        raise PipelineError([GraphError(file, None, None, None, f"not a pipeline file: it nests "
                                        f"deeper than the YAML reader goes (at most {MAX_DEPTH} "
                                        f"levels are accepted)")]) from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise PipelineError([GraphError(file, mark.line + 1 if mark else None, None, None,
                                        f"not valid YAML: {getattr(e, 'problem', e)}")]) from None
    return check(raw, loader, file, path.parent, overrides or {}, only, plugin_code, host)


def text_line(data: bytes, offset: int) -> int:
    """The 1-based line of byte ``offset`` of ``data``."""
    return data.count(b"\n", 0, offset) + 1


class _Errors:
    """The problems found so far, each located by its YAML path (file, line, node, field)."""

    def __init__(self, file: str, loader: _Loader):
        self.file = file
        self.loader = loader
        self.errors: list[GraphError] = []

    def __call__(self, message, *path, node=None, fld=None):
        self.errors.append(GraphError(self.file, self.loader.line(*path), node, fld, message))


def check(raw, loader: _Loader, file: str, base_dir: Path, overrides: dict,
          only: list[str] | None, plugin_code: bool = False, host: str | None = None) -> Pipeline:
    """Check a parsed pipeline file against the service manifests.

    Every problem is collected (top-level fields, each node, the wiring, cycles) and raised
    together as one :class:`PipelineError`, in that order; only a file that is not a mapping
    or has no nodes stops the check early.

    Parameters
    ----------
    raw : the YAML document as Python objects
    loader : the :class:`_Loader` that built ``raw`` (for line numbers)
    file : the file name in the messages
    base_dir : folder that relative service paths are resolved against
    overrides, only, plugin_code, host : as :func:`load`
    """
    err = _Errors(file, loader)
    unchecked: list[str] = []
    if not isinstance(raw, dict):
        raise PipelineError([GraphError(file, 1, None, None, "a pipeline file is a mapping with "
                                        "'name' and 'nodes'")])
    from imuflow.runtime import fleet as fl

    overrides, vehicle_overrides = fl.split_overrides(raw.get("fleet"), overrides)
    name = _check_top_level(raw, file, err)
    defaults = raw.get("defaults") or {}
    if not isinstance(defaults, dict):
        err("must be a mapping with keys restart, max_restarts, backoff_s", "defaults",
            fld="defaults")
        defaults = {}
    nodes_raw = raw.get("nodes")
    if not isinstance(nodes_raw, list) or not nodes_raw:
        err("'nodes' must be a non-empty list of nodes", "nodes", fld="nodes")
        raise PipelineError(err.errors)
    nodes: dict[str, NodeSpec] = {}
    for i, nraw in enumerate(nodes_raw):
        spec = _check_node(nraw, ("nodes", i), nodes, defaults, base_dir, overrides, err,
                           unchecked if not plugin_code else None)
        if spec is not None:
            nodes[spec.id] = spec
    for nid in overrides:
        if nid not in nodes and not any(isinstance(n, dict) and n.get("id") == nid for n in nodes_raw):
            err(f"--set names no node {nid!r}; nodes: {', '.join(nodes)}", node=nid, fld="--set")
    _check_wiring(nodes, nodes_raw, only, err)
    cycle = _find_cycle(nodes)
    if cycle:
        err("the graph has a cycle: " + " -> ".join(cycle), "nodes", fld="inputs")
    from imuflow.runtime import deploy

    fleet = fl.check_fleet(raw.get("fleet"), nodes, err)
    raw_hosts = raw.get("hosts")
    if fleet is not None:
        for v, vp in vehicle_overrides.items():
            for n, params in vp.items():
                if n not in fleet.per_vehicle:
                    err(f"--set {v}.{n}: names no per-vehicle node {n!r}; per-vehicle nodes: "
                        f"{', '.join(fleet.per_vehicle)}", node=f"{v}.{n}", fld="--set")
                    continue
                fleet.params.setdefault(v, {}).setdefault(n, {}).update(params)

        def instance_params(spec, given, vehicle):
            i = next(j for j, n in enumerate(nodes_raw) if isinstance(n, dict) and
                     n.get("id") == spec.id)
            p = ("fleet", "vehicles", vehicle, "params", spec.id)
            base = dict(nodes_raw[i].get("params") or {}) if \
                isinstance(nodes_raw[i].get("params"), dict) else {}
            base.update(overrides.get(spec.id, {}))
            base.update(given)

            def vehicle_err(message, *path, node=None, fld=None):
                # at the vehicle's line (fleet.vehicles.V.params.NODE.PARAM); a problem of the
                # node's own params is reported once, with the node
                if any(e.node == spec.id and e.field == fld and e.message == message
                       for e in err.errors):
                    return
                pname = path[-1] if len(path) >= 2 and path[-2] == "params" else None
                err(message, *p, *((pname,) if pname in given else ()), node=node, fld=fld)

            iid = f"{vehicle}.{spec.id}"
            params = _check_params(spec.manifest, base, (), iid, vehicle_err, base_dir,
                                   set(overrides.get(spec.id, {})))
            if spec.id not in unchecked:
                _run_service_check(spec.manifest, params, (), iid, vehicle_err)
            return params

        nodes = fl.expand(fleet, nodes, instance_params)
        unchecked[:] = [u for t in unchecked for u in
                        (fleet.instances(t) if t in fleet.per_vehicle else [t])]
        raw_hosts = fl.expand_hosts(raw_hosts, fleet, list(nodes), err)
    elif isinstance(raw_hosts, dict):
        for h, spec in raw_hosts.items():
            if isinstance(spec, dict) and "vehicle" in spec:
                err("vehicle: names a vehicle of the fleet: the pipeline has no fleet: section",
                    "hosts", h, "vehicle", fld=f"hosts.{h}.vehicle")
                raw_hosts = {**raw_hosts, h: {k: v for k, v in spec.items() if k != "vehicle"}}
    hosts = deploy.check_hosts(raw_hosts, list(nodes), base_dir, err)
    qos_defaults = _check_qos_defaults(raw.get("qos"), err)
    if host is not None and host not in hosts:
        err(f"--host names no host of the pipeline; hosts: {', '.join(hosts) or 'none (no hosts:)'}",
            "hosts", fld="--host")
    if host is not None and only:
        err("give --host or --only, not both", fld="--only")
    if err.errors:
        raise PipelineError(err.errors)
    pipe = Pipeline(name, Path(file), nodes, raw.get("zenoh") or {}, raw.get("rerun") or {},
                    raw.get("record"), raw.get("description", ""), unchecked=unchecked,
                    timeout_s=raw.get("timeout_s"), hosts=hosts, host=host, graph=dict(nodes),
                    qos_defaults=qos_defaults, fleet=fleet)
    _check_edge_qos(pipe, err)
    if err.errors:
        raise PipelineError(err.errors)
    if host is not None:
        only = hosts[host].nodes
    if only:
        pipe.nodes = _only(nodes, only, file)
        pipe.only = list(only)
    return pipe


def _check_top_level(raw: dict, file: str, err: _Errors) -> str:
    """The top-level fields, the name and the zenoh, rerun and record sections; returns the
    pipeline name ("pipeline" if it is not valid, the file's stem if not given)."""
    for key in raw:
        if key not in TOP_LEVEL_KEYS:
            err(f"unknown top-level field; accepted: {', '.join(TOP_LEVEL_KEYS)}", key, fld=key)
    name = raw.get("name", Path(file).stem)
    if not isinstance(name, str) or not _ID.match(name):
        err("the pipeline name must start with a letter and hold only letters, digits, - and _",
            "name", fld="name")
        name = "pipeline"
    timeout = raw.get("timeout_s")
    if timeout is not None and not _seconds(timeout):
        err(f"got {timeout!r}; a number of seconds above 0", "timeout_s", fld="timeout_s")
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
        if section == "record" and not isinstance(value.get("foxglove", False), bool):
            err(f"got {value['foxglove']!r}; accepted: true or false", section, "foxglove",
                fld="record.foxglove")
    return name


def _seconds(value, zero: bool = False) -> bool:
    """A finite number of seconds above 0 (or 0 where ``zero``); not a bool, NaN or inf."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and \
        math.isfinite(value) and (value > 0 or (zero and value == 0))


def _check_node(nraw, p: tuple, nodes: dict[str, NodeSpec], defaults: dict, base_dir: Path,
                overrides: dict, err: _Errors, unchecked: list | None = None) -> NodeSpec | None:
    """One entry of ``nodes`` at YAML path ``p``: id, fields, service, params (file, then
    ``overrides``), inputs, restart policy, required inputs and the service's own check
    (for a plugin folder only if ``unchecked`` is None, else its id is added there).
    Returns None if the node cannot be built (bad id, duplicate id, unknown service)."""
    if not isinstance(nraw, dict):
        err("each node is a mapping with at least 'id' and 'service'", *p)
        return None
    nid = nraw.get("id")
    if not isinstance(nid, str) or not _ID.match(nid):
        err("a node needs an 'id' that starts with a letter and holds only letters, digits, "
            "- and _", *p, "id", fld="id")
        return None
    if nid in nodes:
        err(f"duplicate id: {nid!r} is already the id of the node on line {nodes[nid].line}",
            *p, "id", node=nid, fld="id")
        return None
    for k in nraw:
        if k not in NODE_KEYS:
            err(f"unknown field; accepted: {', '.join(NODE_KEYS)}", *p, k, node=nid, fld=k)
    service = nraw.get("service")
    try:
        manifest = mf.resolve(service, base_dir)
    except mf.ManifestError as e:
        err(str(e), *p, "service", node=nid, fld="service")
        return None
    given = _mapping(nraw, "params", p, nid, err)
    given.update(overrides.get(nid, {}))
    params = _check_params(manifest, given, p, nid, err, base_dir, set(overrides.get(nid, {})))
    inputs = _check_inputs(manifest, _mapping(nraw, "inputs", p, nid, err), p, nid, err)
    restart = nraw.get("restart", defaults.get("restart", "on-failure"))
    if not isinstance(restart, str) or restart not in RESTART_POLICIES:
        err(f"got {restart!r}; accepted: {', '.join(RESTART_POLICIES)}", *p, "restart",
            node=nid, fld="restart")
    max_restarts = nraw.get("max_restarts", defaults.get("max_restarts", 3))
    if isinstance(max_restarts, bool) or not isinstance(max_restarts, int) or max_restarts < 0:
        err(f"got {max_restarts!r}; accepted: a whole number >= 0", *p, "max_restarts",
            node=nid, fld="max_restarts")
        max_restarts = 3
    backoff_s = nraw.get("backoff_s", defaults.get("backoff_s", 0.5))
    if not _seconds(backoff_s, zero=True):
        err(f"got {backoff_s!r}; accepted: seconds >= 0", *p, "backoff_s", node=nid,
            fld="backoff_s")
        backoff_s = 0.5
    watchdog_s = nraw.get("watchdog_s", defaults.get("watchdog_s", WATCHDOG_S))
    if not _seconds(watchdog_s, zero=True):
        err(f"got {watchdog_s!r}; a number of seconds above 0, or 0 for no watchdog", *p,
            "watchdog_s", node=nid, fld="watchdog_s")
        watchdog_s = WATCHDOG_S
    spec = NodeSpec(nid, service, manifest, params, inputs, restart, int(max_restarts),
                    float(backoff_s), err.loader.line(*p), watchdog_s=float(watchdog_s),
                    qos=_check_node_qos(nraw.get("qos"), inputs, p, nid, err))
    for iname, port in manifest.inputs.items():
        if port.required and iname not in inputs:
            err(f"required input {iname!r} ({port.schema}) is not wired", *p, node=nid,
                fld=f"inputs.{iname}")
    if unchecked is not None and mf.is_plugin_folder(manifest):
        if manifest.stage or manifest.check:
            unchecked.append(nid)
    else:
        _run_service_check(manifest, params, p, nid, err)
    return spec


def _check_node_qos(value, inputs: dict, p: tuple, nid: str, err: _Errors) -> dict:
    """A node's ``qos: {input: {...}}``: each key a wired input, each value a QoS mapping."""
    from imuflow.runtime import deploy

    if value is None:
        return {}
    if not isinstance(value, dict):
        err(f"must be a mapping ({NODE_KEYS['qos']})", *p, "qos", node=nid, fld="qos")
        return {}
    out = {}
    for iname, q in value.items():
        if iname not in inputs:
            err(f"names no wired input; inputs: {', '.join(inputs) or 'none'}", *p, "qos", iname,
                node=nid, fld=f"qos.{iname}")
            continue
        fields, problems = deploy.check_qos(q, f"qos.{iname}")
        for sub, message in problems:
            err(message, *p, "qos", iname, *sub, node=nid,
                fld=".".join(("qos", iname, *map(str, sub))))
        out[iname] = fields
    return out


def _check_qos_defaults(value, err: _Errors) -> dict:
    """The top-level ``qos: {local: {...}, remote: {...}}`` over deploy.DEFAULT_QOS."""
    from imuflow.runtime import deploy

    if value is None:
        return {}
    if not isinstance(value, dict):
        err(f"must be a mapping ({TOP_LEVEL_KEYS['qos']})", "qos", fld="qos")
        return {}
    out = {}
    for kind, q in value.items():
        if kind not in deploy.DEFAULT_QOS:
            err("unknown edge kind; accepted: local, remote", "qos", kind, fld=f"qos.{kind}")
            continue
        fields, problems = deploy.check_qos(q, f"qos.{kind}")
        for sub, message in problems:
            err(message, "qos", kind, *sub, fld=".".join(("qos", kind, *map(str, sub))))
        out[kind] = deploy.merged(deploy.DEFAULT_QOS[kind], fields)
    return out


def _check_edge_qos(pipe: Pipeline, err: _Errors) -> None:
    """One publisher carries an output to all its subscribers on one host: the edges of an
    output to one host must share one QoS."""
    seen: dict[tuple, tuple] = {}
    for n in pipe.graph.values():
        for iname, (src, out) in n.inputs.items():
            if src not in pipe.graph:
                continue
            key = (src, out, pipe.host_of(n.id))
            q = pipe.edge_qos(n.id, iname)
            if key in seen and seen[key][1] != q:
                other, oq = seen[key]
                where = f" on host {key[2]}" if key[2] else ""
                err(f"{src}/{out} reaches {other} ({oq.text()}) and {n.id}.{iname} ({q.text()})"
                    f"{where} with different QoS; one publisher carries an output to a host: "
                    f"give them the same qos", "nodes", node=n.id, fld=f"qos.{iname}")
            seen.setdefault(key, (f"{n.id}.{iname}", q))


def _mapping(nraw: dict, key: str, p: tuple, nid: str, err: _Errors) -> dict:
    """The node's ``key`` (params, inputs) as a dict; anything but a mapping is an error."""
    value = nraw.get(key) or {}
    if not isinstance(value, dict):
        err(f"must be a mapping ({NODE_KEYS[key]}), got {type(value).__name__} {value!r}",
            *p, key, node=nid, fld=key)
        return {}
    return dict(value)


def _check_params(manifest: mf.Manifest, given: dict, p: tuple, nid: str, err: _Errors,
                  base_dir: Path, from_cli: set = frozenset()) -> dict:
    """The manifest's defaults with the ``given`` params over them, each checked against its
    spec (an int given for a float param becomes a float); required params must be there. A
    param that names a file (``file: in|out`` in the manifest) is taken relative to the
    pipeline file's folder, or, given on the command line (``from_cli``: ``--set``), to the
    current folder, as a shell path is; one to read must exist."""
    params = manifest.defaults()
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
        value = params.get(pname)
        if spec.names_file(value):
            base, base_name = (Path.cwd(), "the current folder") if pname in from_cli else \
                (base_dir, "the pipeline file")
            path = (base / value) if not Path(value).is_absolute() else Path(value)
            params[pname] = str(path.resolve())
            if spec.file == "in" and not path.exists():        # a file, or a bag folder
                where = "" if Path(value).is_absolute() else f" (relative to {base_name}: {path.resolve()})"
                err(f"no such file: {value}{where}", *p, "params", pname, node=nid,
                    fld=f"params.{pname}")
    return params


def _check_inputs(manifest: mf.Manifest, given: dict, p: tuple, nid: str,
                  err: _Errors) -> dict[str, tuple[str, str]]:
    """The node's ``inputs``: names the service has (any, for dynamic inputs), each wired as
    ``node/output``; returns {input: (node id, output)} of the well-formed ones."""
    inputs = {}
    for iname, src in given.items():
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
    return inputs


def _run_service_check(manifest: mf.Manifest, params: dict, p: tuple, nid: str,
                       err: _Errors) -> None:
    """The service's own parameter check (``check`` in its manifest), if it has one."""
    checker = mf.param_checker(manifest)
    if checker is not None:
        try:
            for fld, message in checker(params):
                err(message, *p, "params", fld, node=nid, fld=f"params.{fld}")
        except Exception as e:  # a service's checker must not crash the check
            err(f"the service's parameter check failed: {e}", *p, node=nid)


def _check_wiring(nodes: dict[str, NodeSpec], nodes_raw: list, only: list[str] | None,
                  err: _Errors) -> None:
    """Every wired input names an existing node (unless ``--only``: then inputs from other
    nodes come over the network), an output it has, and the schema the input takes."""
    for spec in nodes.values():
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


def _only(nodes: dict[str, NodeSpec], only: list[str], file: str) -> dict[str, NodeSpec]:
    """The nodes that ``--only`` names; every name must be a node of the file."""
    missing = [n for n in only if n not in nodes]
    if missing:
        raise PipelineError([GraphError(file, None, n, None, f"--only names an unknown node; "
                                        f"nodes: {', '.join(nodes)}") for n in missing])
    return {k: v for k, v in nodes.items() if k in only}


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

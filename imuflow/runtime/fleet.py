"""A fleet: several vehicles and one ground station from one pipeline file (issue 14).

A pipeline with ``fleet:`` names its vehicles; the nodes it lists under ``fleet.nodes``
(default: every node) are *per vehicle*: each is instantiated once per vehicle with the id
``<vehicle>.<node>``, its inputs from other per-vehicle nodes wired to the same vehicle's
instances, its params the node's with the vehicle's own over them::

    name: survey                        # the fleet's name
    fleet:
      vehicles:                         # or a list: [uav1, uav2]
        uav1: {params: {imu: {seed: 1}}}
        uav2: {params: {imu: {seed: 2}}}
      nodes: [imu, lpf, sink]           # per vehicle (default: every node)
    hosts:
      uav1: {nodes: [imu], listen: [...]}   # a host named after a vehicle is that vehicle's
      uav2: {nodes: [imu], listen: [...]}
      ground: {nodes: [lpf, sink], connect: [...]}  # a host of no vehicle: every vehicle's

Keys carry the vehicle's name: the output ``imu`` of node ``lpf`` of vehicle ``uav1`` is on
``imuflow/survey/uav1/lpf/imu`` (:func:`node_path`); a node that is not per vehicle keeps
``imuflow/survey/<node>/<output>``, and a pipeline without ``fleet:`` keeps today's keys
(node ids have no dot). Liveliness, status and control keys use the node id
(``imuflow/@lv/survey/uav1.lpf``); Rerun entity paths the node path (``/uav1/lpf/...``), so
each vehicle is its own entity tree in one recording.

A host's ``nodes`` list node ids of the file: on a vehicle's host (named after the vehicle, or
with ``vehicle: NAME``) a per-vehicle node means that vehicle's instance; on any other host
(the ground station) it means every vehicle's instance. An instance id (``uav1.lpf``) may be
given too, to put one vehicle's stage elsewhere.

``--set uav1.imu.seed=5`` sets one vehicle's param; ``--set imu.seed=5`` every vehicle's.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

SEP = "."
"""Between the vehicle's name and the node's in an instance id (node ids hold no dot)."""
FLEET_KEYS = {"vehicles": "the vehicles: a list of names, or {name: {params: {node: {param: "
                          "value}}}}",
              "nodes": "the node ids instantiated once per vehicle, as <vehicle>.<node> "
                       "(default: every node)"}
VEHICLE_KEYS = {"params": "{node: {param: value}}: this vehicle's params over the node's"}
HOST_KEYS = {"vehicle": "the vehicle this host is (default: the vehicle of the host's name); "
                        "its per-vehicle nodes are that vehicle's"}
_ID = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


@dataclass
class FleetSpec:
    vehicles: list[str]
    per_vehicle: list[str]                      # template node ids instantiated per vehicle
    params: dict = field(default_factory=dict)  # vehicle -> {node: {param: value}} given
    host_vehicle: dict = field(default_factory=dict)  # host -> the vehicle it is

    def instance(self, vehicle: str, node: str) -> str:
        return f"{vehicle}{SEP}{node}"

    def instances(self, node: str) -> list[str]:
        return [self.instance(v, node) for v in self.vehicles]

    def nodes_of(self, vehicle: str, node_ids) -> list[str]:
        return [n for n in node_ids if vehicle_of(n) == vehicle]


def node_path(node_id: str) -> str:
    """The key and entity path of a node: ``uav1/lpf`` for ``uav1.lpf``, else the id."""
    return node_id.replace(SEP, "/", 1)


def vehicle_of(node_id: str) -> str | None:
    """The vehicle of an instance id (``uav1`` of ``uav1.lpf``), None for other nodes."""
    return node_id.split(SEP, 1)[0] if SEP in node_id else None


def template_of(node_id: str) -> str:
    return node_id.split(SEP, 1)[1] if SEP in node_id else node_id


def vehicle_names(raw) -> list[str]:
    """The vehicle names a ``fleet`` section gives, unchecked (for ``--set`` before the check)."""
    if not isinstance(raw, dict):
        return []
    v = raw.get("vehicles")
    return [x for x in (v if isinstance(v, list) else v if isinstance(v, dict) else [])
            if isinstance(x, str)]


def split_overrides(raw, overrides: dict) -> tuple[dict, dict]:
    """``--set`` overrides into (per node, per vehicle ``{vehicle: {node: {param: value}}}``):
    ``uav1.imu.seed`` parses as node ``uav1``, param ``imu.seed``."""
    names = set(vehicle_names(raw))
    nodes, vehicles = {}, {}
    for nid, params in overrides.items():
        if nid in names:
            for k, v in params.items():
                node, _, param = k.partition(".")
                vehicles.setdefault(nid, {}).setdefault(node, {})[param] = v
        else:
            nodes[nid] = params
    return nodes, vehicles


def check_fleet(raw, nodes: dict, err) -> FleetSpec | None:
    """The ``fleet`` section against the template nodes; ``err(message, *path, node=, fld=)``."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        err(f"must be a mapping with keys {', '.join(FLEET_KEYS)}", "fleet", fld="fleet")
        return None
    for k in raw:
        if k not in FLEET_KEYS:
            err(f"unknown key; accepted: {', '.join(FLEET_KEYS)}", "fleet", k, fld=f"fleet.{k}")
    given = raw.get("vehicles")
    if isinstance(given, list):
        given = {v: None for v in given} if all(isinstance(v, str) for v in given) else given
    if not isinstance(given, dict) or not given:
        err("a non-empty list of vehicle names, or a mapping {name: {params: {...}}}",
            "fleet", "vehicles", fld="fleet.vehicles")
        return None
    vehicles, params = [], {}
    for name, spec in given.items():
        p = ("fleet", "vehicles", name)
        if not isinstance(name, str) or not _ID.match(name):
            err(f"vehicle name {name!r}: starts with a letter and holds only letters, digits, - "
                "and _", *p, fld="fleet.vehicles")
            continue
        if name in nodes:
            err(f"vehicle name {name!r} is also a node id: give the vehicle another name (its "
                "keys and Rerun tree would mix with the node's)", *p, fld="fleet.vehicles")
            continue
        vehicles.append(name)
        if spec is None:
            continue
        if not isinstance(spec, dict):
            err(f"must be a mapping with keys {', '.join(VEHICLE_KEYS)}", *p,
                fld=f"fleet.vehicles.{name}")
            continue
        for k in spec:
            if k not in VEHICLE_KEYS:
                err(f"unknown key; accepted: {', '.join(VEHICLE_KEYS)}", *p, k,
                    fld=f"fleet.vehicles.{name}.{k}")
        vp = spec.get("params") or {}
        if not isinstance(vp, dict) or not all(isinstance(v, dict) for v in vp.values()):
            err("must be a mapping {node: {param: value}}", *p, "params",
                fld=f"fleet.vehicles.{name}.params")
            continue
        params[name] = vp
    per = raw.get("nodes")
    if per is None:
        per = list(nodes)
    elif not isinstance(per, list) or not per or not all(isinstance(n, str) for n in per):
        err("a non-empty list of the node ids that run once per vehicle", "fleet", "nodes",
            fld="fleet.nodes")
        per = []
    else:
        for n in per:
            if n not in nodes:
                err(f"names no node {n!r}; nodes: {', '.join(nodes)}", "fleet", "nodes",
                    fld="fleet.nodes")
        per = [n for n in nodes if n in per]
    for v, vp in params.items():
        for n in vp:
            if n not in per:
                err(f"names no per-vehicle node {n!r}; per-vehicle nodes: {', '.join(per)}",
                    "fleet", "vehicles", v, "params", n, fld=f"fleet.vehicles.{v}.params.{n}")
    for n in nodes.values():
        if n.id in per:
            continue
        for iname, (src, out) in n.inputs.items():
            if src in per:
                err(f"node {n.id!r} is not per vehicle but takes {src}/{out} of the per-vehicle "
                    f"node {src!r}: list {n.id!r} in fleet.nodes too", "fleet", "nodes",
                    node=n.id, fld=f"inputs.{iname}")
    return FleetSpec(vehicles, per, params)


def expand(fleet: FleetSpec, nodes: dict, check_params) -> dict:
    """The graph with every per-vehicle node instantiated per vehicle (in the file's order).
    ``check_params(spec, given, vehicle)`` returns an instance's params (the node's with the
    vehicle's over them), reporting problems by field."""
    out = {}
    for nid, spec in nodes.items():
        if nid not in fleet.per_vehicle:
            out[nid] = spec
            continue
        for v in fleet.vehicles:
            given = fleet.params.get(v, {}).get(nid)
            inputs = {i: (fleet.instance(v, src) if src in fleet.per_vehicle else src, o)
                      for i, (src, o) in spec.inputs.items()}
            params = check_params(spec, given, v) if given else dict(spec.params)
            iid = fleet.instance(v, nid)
            out[iid] = replace(spec, id=iid, inputs=inputs, params=params,
                               qos=dict(spec.qos), input_schemas=dict(spec.input_schemas))
    return out


def expand_hosts(raw, fleet: FleetSpec, node_ids: list[str], err):
    """The ``hosts`` section with each host's ``nodes`` as instance ids and ``vehicle``
    taken out (into :attr:`FleetSpec.host_vehicle`), for :func:`deploy.check_hosts`."""
    if not isinstance(raw, dict):
        return raw
    out = {}
    for host, h in raw.items():
        if not isinstance(h, dict):
            out[host] = h
            continue
        h = dict(h)
        vehicle = h.pop("vehicle", None)
        if vehicle is not None and vehicle not in fleet.vehicles:
            err(f"names no vehicle {vehicle!r}; vehicles: {', '.join(fleet.vehicles)}", "hosts",
                host, "vehicle", fld=f"hosts.{host}.vehicle")
            vehicle = None
        if vehicle is None and host in fleet.vehicles:
            vehicle = host
        if vehicle is not None:
            fleet.host_vehicle[host] = vehicle
        nodes = h.get("nodes")
        if isinstance(nodes, list):
            names = []
            for n in nodes:
                if n in fleet.per_vehicle:
                    names += [fleet.instance(vehicle, n)] if vehicle else fleet.instances(n)
                else:
                    names.append(n)       # a shared node, an instance id, or a mistake
            h["nodes"] = names
        out[host] = h
    return out

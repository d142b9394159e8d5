"""Deployment across hosts: per-edge quality of service, ``hosts:`` and the Zenoh security of
the links that leave a machine (issue 14).

Quality of service
    Each edge (a node's input wired to ``node/output``) has a :class:`Qos`: ``reliability``
    (reliable | best-effort), ``congestion`` (block | drop), ``priority`` (Zenoh's eight
    classes, by name) and ``express`` (send at once, not batched). The default depends on the
    edge's kind (:data:`DEFAULT_QOS`): a *local* edge blocks (backpressure, nothing lost), an
    edge that *crosses hosts* drops when the link's queue is full, so that a slow radio link
    never stalls the vehicle's own pipeline; the receiving node counts every lost message from
    the sequence numbers (``gaps``, ``gap_messages`` in its status). A node puts on a link from
    a thread of its own behind a queue of ``LINK_QUEUE`` messages that drops the oldest
    (``link_queue_drops``); Zenoh drops the message being put when its queue stays full for
    ``wait_before_drop`` (:data:`DROP_WAIT_S`): the newest, not the oldest. A pipeline's ``qos: {local: {...}, remote: {...}}`` changes the defaults; a node's
    ``qos: {input: {...}}`` sets one edge.

    One publisher carries one output to every subscriber, so the edges of an output to one host
    share one QoS. An output consumed on another host gets a second publisher, on the *link key*
    ``imuflow/<pipeline>/@link/<host>/<node>/<output>`` (:func:`link_key`), with that host's
    QoS: local subscribers never see the link's traffic and the link never holds up a local edge.

Hosts
    ``hosts: {vehicle: {nodes: [...], listen: [...], connect: [...], tls: {...}, auth: {...}}}``
    splits a pipeline into parts, one per host; ``imuflow run pipeline.yaml --host vehicle``
    starts one part, whose router listens and connects where its entry says (see
    :func:`router_config`). Without ``--host`` the whole graph runs on one machine.

Links that fail
    An input fed from another host follows its publisher's liveliness and status (the node
    runtime, ``_RemoteLink``): a lost link (Zenoh's lease) is warned about and counted
    (``link_losses``, ``link_recoveries``), and ``link_timeout_s`` (of the consuming host)
    after the publisher went the input ends without its end-of-stream (``link_timeouts``,
    ``lost_at_end`` from the publisher's last ``sent_<output>``), so a ground whose vehicle is
    gone never waits forever. docs/DEPLOY.md section 6 says what is lost where.

Security
    A host with ``tls: {ca, cert, key}`` uses Zenoh's TLS transport with mutual certificates
    (``transport/link/tls``: ``root_ca_certificate``, ``listen_certificate``,
    ``listen_private_key``, ``connect_certificate``, ``connect_private_key``, ``enable_mtls``);
    ``auth: {user, password_file, dictionary_file}`` adds Zenoh's user/password authentication
    (``transport/auth/usrpwd``); and the router enforces access control generated from the graph
    (:func:`acl`): a peer host may subscribe to the link keys of the edges to it, publish only
    on the link keys of its own edges, see liveliness and status, and query the status of the
    nodes; everything else is denied. Processes on the machine itself (the private Unix socket, or ``lo``) are
    allowed everything. A remote endpoint that is not ``tls/`` is refused unless the host says
    ``insecure: true`` (and then warned about). ``imuflow certs`` makes the certificates and
    passwords.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

RELIABILITY = ("reliable", "best-effort")
CONGESTION = ("block", "drop")
PRIORITIES = {"real-time": "REAL_TIME", "interactive-high": "INTERACTIVE_HIGH",
              "interactive-low": "INTERACTIVE_LOW", "data-high": "DATA_HIGH", "data": "DATA",
              "data-low": "DATA_LOW", "background": "BACKGROUND"}
QOS_KEYS = {"reliability": "reliable | best-effort", "congestion": "block | drop",
            "priority": " | ".join(PRIORITIES), "express": "true | false"}
HOST_KEYS = {"nodes": "the node ids that run on this host",
             "listen": "Zenoh endpoints this host's router listens on (tls/ADDR:PORT)",
             "connect": "Zenoh endpoints of other hosts' routers to connect to",
             "tls": "{ca: PEM, cert: PEM, key: PEM}: mutual TLS on the links that leave the host",
             "auth": "{user: NAME, password_file: PATH, dictionary_file: PATH}: user/password",
             "insecure": "true: allow plain-text (tcp/udp) remote links (warned about)",
             "link_wait_s": "seconds this host holds, at start, what its nodes send to consumers "
                            "on other hosts until they are there, before it sends anyway "
                            "(default 10; its own pipeline does not wait)",
             "link_timeout_s": "seconds this host's nodes wait for a publisher on another host "
                               "that has gone (its liveliness lost) before they end that input "
                               "without its end-of-stream (default 30)",
             "zenoh_config": "{path: value}: more Zenoh settings of this host's router, e.g. "
                             "transport/link/tcp/so_sndbuf for a narrow radio link"}
TLS_KEYS = ("ca", "cert", "key")
AUTH_KEYS = ("user", "password_file", "dictionary_file")
LINK_WAIT_S = 10.0
LINK_TIMEOUT_S = 30.0
DROP_WAIT_S = 0.05
"""How long a queue stays full before Zenoh drops a DROP message, on a host's router and nodes
(Zenoh's default, 1 ms, dropped on healthy links of a busy 2-core machine, at the hops inside
a host: congestion control applies at every hop a message takes)."""
DROP_WAIT_KEY = "transport/link/tx/queue/congestion_control/drop/wait_before_drop"


@dataclass(frozen=True)
class Qos:
    reliability: str = "reliable"
    congestion: str = "block"
    priority: str = "data"
    express: bool = True

    def zenoh_args(self) -> dict:
        """Keyword arguments of ``Session.declare_publisher``."""
        import zenoh

        return {"reliability": zenoh.Reliability.RELIABLE if self.reliability == "reliable"
                else zenoh.Reliability.BEST_EFFORT,
                "congestion_control": zenoh.CongestionControl.BLOCK if self.congestion == "block"
                else zenoh.CongestionControl.DROP,
                "priority": getattr(zenoh.Priority, PRIORITIES[self.priority]),
                "express": bool(self.express)}

    def text(self) -> str:
        return (f"{self.reliability}, {self.congestion}, priority {self.priority}"
                f"{', express' if self.express else ''}")


DEFAULT_QOS = {"local": Qos(), "remote": Qos(congestion="drop", express=False)}
"""The QoS of an edge by kind: local edges block; an edge that crosses hosts drops."""


@dataclass
class HostSpec:
    name: str
    nodes: list[str]
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    tls: dict | None = None          # ca, cert, key: absolute paths
    auth: dict | None = None         # user, password_file, dictionary_file: absolute paths
    insecure: bool = False
    link_wait_s: float = LINK_WAIT_S
    link_timeout_s: float = LINK_TIMEOUT_S
    zenoh_config: dict = field(default_factory=dict)


def link_key(pipeline: str, host: str, node: str, output: str) -> str:
    """The key of ``node/output``'s copy for the subscribers on ``host``."""
    return f"imuflow/{pipeline}/@link/{host}/{node}/{output}"


def check_qos(value, where: str) -> tuple[dict, list[tuple[tuple, str]]]:
    """A ``qos`` mapping's fields; returns (the fields given, [(sub-path, message)])."""
    problems = []
    if not isinstance(value, dict):
        return {}, [((), f"{where} must be a mapping with keys {', '.join(QOS_KEYS)}")]
    out = {}
    for k, v in value.items():
        if k not in QOS_KEYS:
            problems.append(((k,), f"unknown QoS field; accepted: {', '.join(QOS_KEYS)}"))
        elif k == "express":
            if not isinstance(v, bool):
                problems.append(((k,), f"got {v!r}; accepted: true | false"))
            else:
                out[k] = v
        elif k == "reliability" and v not in RELIABILITY or \
                k == "congestion" and v not in CONGESTION or \
                k == "priority" and v not in PRIORITIES:
            problems.append(((k,), f"got {v!r}; accepted: {QOS_KEYS[k]}"))
        else:
            out[k] = v
    return out, problems


def is_remote_endpoint(endpoint: str) -> bool:
    """True for an endpoint that leaves the machine (:func:`transport.is_local_endpoint`)."""
    from imuflow.runtime.transport import is_local_endpoint

    return not is_local_endpoint(endpoint)


def check_hosts(raw, node_ids: list[str], base_dir: Path, err) -> dict[str, HostSpec]:
    """The ``hosts`` section: each node on exactly one host, endpoints, TLS files, auth files.
    ``err(message, *yaml_path, fld=...)`` collects problems (graph.py's ``_Errors``)."""
    if raw is None:
        return {}
    if not isinstance(raw, dict) or not raw:
        err("must be a mapping {host: {nodes: [...], listen: [...], connect: [...]}}", "hosts",
            fld="hosts")
        return {}
    import re

    ident = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")
    hosts: dict[str, HostSpec] = {}
    where: dict[str, str] = {}
    for name, h in raw.items():
        p = ("hosts", name)
        if not isinstance(name, str) or not ident.match(name):
            err("a host name starts with a letter and holds only letters, digits, - and _", *p,
                fld="hosts")
            continue
        if not isinstance(h, dict):
            err(f"must be a mapping with keys {', '.join(HOST_KEYS)}", *p, fld=f"hosts.{name}")
            continue
        for k in h:
            if k not in HOST_KEYS:
                err(f"unknown key; accepted: {', '.join(HOST_KEYS)}", *p, k,
                    fld=f"hosts.{name}.{k}")
        nodes = h.get("nodes") or []
        if not isinstance(nodes, list) or not all(isinstance(n, str) for n in nodes):
            err("a list of node ids", *p, "nodes", fld=f"hosts.{name}.nodes")
            nodes = []
        for n in nodes:
            if n not in node_ids:
                err(f"names no node {n!r}; nodes: {', '.join(node_ids)}", *p, "nodes",
                    fld=f"hosts.{name}.nodes")
            elif n in where:
                err(f"node {n!r} is already on host {where[n]!r}; a node runs on one host", *p,
                    "nodes", fld=f"hosts.{name}.nodes")
            else:
                where[n] = name
        spec = HostSpec(name, list(nodes))
        for k in ("listen", "connect"):
            v = h.get(k) or []
            if not isinstance(v, list) or not all(isinstance(e, str) and "/" in e for e in v):
                err("a list of Zenoh endpoints such as tls/192.168.1.10:7447", *p, k,
                    fld=f"hosts.{name}.{k}")
                v = []
            setattr(spec, k, list(v))
        spec.insecure = h.get("insecure", False)
        if not isinstance(spec.insecure, bool):
            err(f"got {spec.insecure!r}; accepted: true | false", *p, "insecure",
                fld=f"hosts.{name}.insecure")
            spec.insecure = False
        wait = h.get("link_wait_s", LINK_WAIT_S)
        if isinstance(wait, bool) or not isinstance(wait, (int, float)) or not 0 <= wait < 1e6:
            err(f"got {wait!r}; seconds >= 0", *p, "link_wait_s", fld=f"hosts.{name}.link_wait_s")
        else:
            spec.link_wait_s = float(wait)
        timeout = h.get("link_timeout_s", LINK_TIMEOUT_S)
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or \
                not 0 < timeout < 1e6:
            err(f"got {timeout!r}; seconds > 0", *p, "link_timeout_s",
                fld=f"hosts.{name}.link_timeout_s")
        else:
            spec.link_timeout_s = float(timeout)
        spec.zenoh_config = _zenoh_config(h.get("zenoh_config"), err, *p, "zenoh_config",
                                          fld=f"hosts.{name}.zenoh_config")
        spec.tls = _files(h.get("tls"), TLS_KEYS, TLS_KEYS, base_dir, err, *p, "tls",
                          fld=f"hosts.{name}.tls")
        spec.auth = _files(h.get("auth"), AUTH_KEYS, ("user", "password_file"), base_dir, err,
                           *p, "auth", fld=f"hosts.{name}.auth", plain=("user",))
        plain = [e for e in spec.listen + spec.connect
                 if is_remote_endpoint(e) and not e.startswith("tls/")]
        if plain and not spec.insecure:
            err(f"plain-text remote endpoint(s) {', '.join(plain)}: use tls/ with "
                f"tls: {{ca, cert, key}} (imuflow certs), or say insecure: true", *p,
                fld=f"hosts.{name}.listen" if plain[0] in spec.listen else f"hosts.{name}.connect")
        if any(e.startswith("tls/") for e in spec.listen + spec.connect) and spec.tls is None:
            err("a tls/ endpoint needs tls: {ca, cert, key} (imuflow certs makes them)", *p,
                fld=f"hosts.{name}.tls")
        hosts[name] = spec
    missing = [n for n in node_ids if n not in where]
    if hosts and missing:
        err(f"node(s) {', '.join(missing)} on no host: list each node under one host's nodes",
            "hosts", fld="hosts")
    return hosts


def _zenoh_config(value, err, *p, fld) -> dict:
    """Extra Zenoh settings, each tried on a Zenoh config (its own check of path and value)."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        err("must be a mapping {zenoh config path: value}", *p, fld=fld)
        return {}
    import zenoh

    out = {}
    for k, v in value.items():
        try:
            zenoh.Config().insert_json5(str(k), json.dumps(v))
            out[str(k)] = v
        except Exception as e:
            err(f"Zenoh does not take {k}: {json.dumps(v)} ({e})", *p, k, fld=f"{fld}.{k}")
    return out


def _files(value, keys, required, base_dir: Path, err, *p, fld, plain=()):
    if value is None:
        return None
    if not isinstance(value, dict):
        err(f"must be a mapping with keys {', '.join(keys)}", *p, fld=fld)
        return None
    out = {}
    for k in value:
        if k not in keys:
            err(f"unknown key; accepted: {', '.join(keys)}", *p, k, fld=f"{fld}.{k}")
    for k in keys:
        v = value.get(k)
        if v is None:
            if k in required:
                err(f"missing {k!r}", *p, fld=f"{fld}.{k}")
            continue
        if not isinstance(v, str):
            err(f"got {v!r}; a {'name' if k in plain else 'file path'}", *p, k, fld=f"{fld}.{k}")
            continue
        if k in plain:
            out[k] = v
            continue
        path = Path(v) if Path(v).is_absolute() else (base_dir / v)
        if not path.is_file():
            err(f"no such file: {v} ({path.resolve()})", *p, k, fld=f"{fld}.{k}")
        out[k] = str(path.resolve())
    return out


# -- Zenoh configuration of a host's router ---------------------------------------------------
def security_config(host: HostSpec, router: bool) -> dict:
    """Zenoh config entries (path -> value) for TLS and user/password of ``host``'s sessions.
    The router gets the password dictionary (it checks who connects); every session of the
    host presents the host's own user and password."""
    out: dict = {DROP_WAIT_KEY: int(DROP_WAIT_S * 1e6)}
    if host.tls:
        t = "transport/link/tls/"
        out[t + "root_ca_certificate"] = host.tls["ca"]
        out[t + "listen_certificate"] = host.tls["cert"]
        out[t + "listen_private_key"] = host.tls["key"]
        out[t + "connect_certificate"] = host.tls["cert"]
        out[t + "connect_private_key"] = host.tls["key"]
        out[t + "enable_mtls"] = True
    if host.auth:
        a = "transport/auth/usrpwd/"
        out[a + "user"] = host.auth["user"]
        out[a + "password"] = Path(host.auth["password_file"]).read_text().strip()
        if router and host.auth.get("dictionary_file"):
            out[a + "dictionary_file"] = host.auth["dictionary_file"]
    return out


def _edges(pipe) -> list[tuple[str, str, str, str]]:
    """(publisher host, consumer host, node, output) of every edge that crosses hosts."""
    host_of = {n: h.name for h in pipe.hosts.values() for n in h.nodes}
    out = set()
    for n in pipe.graph.values():
        for src, o in n.inputs.values():
            if src in host_of and host_of[src] != host_of[n.id]:
                out.add((host_of[src], host_of[n.id], src, o))
    return sorted(out)


def acl(pipe, host: str) -> dict:
    """The ``access_control`` section of ``host``'s router, generated from the graph.

    Per peer host P (a subject by its certificate's common name; without TLS, any remote
    link), with the flows seen from this router: P may declare subscribers on the
    link keys of edges from here to P and receive their data; P may put data only on the link
    keys of edges from P to here, and its router may subscribe to those here; both see each
    other's liveliness and status and may query status and params. Local processes (the run's private Unix socket, or
    ``lo``) may do anything. Everything else is denied (``default_permission: deny``).
    """
    from imuflow.runtime import transport

    me = pipe.hosts[host]
    name = pipe.name
    rules, subjects, policies = [], [], []
    # the host's own nodes: on the run's private Unix socket (or loopback where zenoh.listen
    # puts them there); two subjects, since the attributes of one subject must all match
    subjects += [{"id": "local", "interfaces": ["lo"]},
                 {"id": "local-unix", "link_protocols": ["unixsock-stream"]}]
    rules.append({"id": "local-all", "permission": "allow", "flows": ["ingress", "egress"],
                  "messages": ["put", "delete", "declare_subscriber", "query", "reply",
                               "declare_queryable", "liveliness_token",
                               "declare_liveliness_subscriber", "liveliness_query"],
                  # a chunk that starts with @ is verbatim: ** does not match it
                  "key_exprs": ["**", "imuflow/@lv/**", "imuflow/@status/**", "imuflow/@ctl/**",
                                "imuflow/*/@link/**"]})
    policies.append({"id": "local", "rules": ["local-all"], "subjects": ["local", "local-unix"]})
    edges = _edges(pipe)
    for peer in pipe.hosts:
        if peer == host:
            continue
        out_keys = [link_key(name, c, n, o) for p, c, n, o in edges if p == host and c == peer]
        in_keys = [link_key(name, c, n, o) for p, c, n, o in edges if p == peer and c == host]
        if not out_keys and not in_keys:
            continue
        # mutual TLS tells both ends the other's certificate name; a user name is known only
        # to the end that accepted the link (user/password authenticates the side that opens
        # it), so without TLS every remote link counts as the peer host
        subject = {"id": f"host-{peer}"}
        if me.tls:
            subject["cert_common_names"] = [peer]
        else:
            subject["link_protocols"] = ["tcp", "udp", "quic", "tls"]
        subjects.append(subject)
        ids = []

        def rule(rid, flows, messages, keys):
            if keys:
                rules.append({"id": f"{peer}-{rid}", "permission": "allow", "flows": flows,
                              "messages": messages, "key_exprs": sorted(set(keys))})
                ids.append(f"{peer}-{rid}")

        # data from here to the peer: its subscription comes in, the data go out
        rule("sub-in", ["ingress"], ["declare_subscriber"], out_keys)
        rule("data-out", ["egress"], ["put"], out_keys)
        # data from the peer to here: our subscription goes out, its data come in
        rule("sub-out", ["egress"], ["declare_subscriber"], in_keys)
        rule("data-in", ["ingress"], ["put"], in_keys)
        lv = transport.liveliness_key(name, "*")
        st = transport.status_key(name, "*")
        ctl = [transport.control_key(name, "*", w) for w in ("status", "params")]
        rule("meta", ["ingress", "egress"], ["liveliness_token", "declare_liveliness_subscriber",
                                             "liveliness_query", "reply"], [lv])
        rule("status", ["ingress", "egress"], ["put", "declare_subscriber"], [st])
        rule("control", ["ingress", "egress"], ["query", "reply", "declare_queryable"], ctl)
        policies.append({"id": f"host-{peer}", "rules": ids, "subjects": [f"host-{peer}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def router_config(pipe, host: str) -> dict:
    """Everything ``host``'s router adds to the plain loopback one: config path -> value."""
    me = pipe.hosts[host]
    out = dict(me.zenoh_config)
    out.update(security_config(me, router=True))
    if me.tls or me.auth:
        out["access_control"] = acl(pipe, host)
    return out


def warnings(pipe, host: str) -> list[str]:
    me = pipe.hosts[host]
    plain = [e for e in me.listen + me.connect if is_remote_endpoint(e) and not e.startswith("tls/")]
    out = []
    if plain:
        out.append(f"host {host}: plain-text remote link(s) {', '.join(plain)} (insecure: true): "
                   "anyone on the network can read and inject data")
    if any(map(is_remote_endpoint, me.listen + me.connect)) and not me.auth and not me.tls:
        out.append(f"host {host}: no tls and no auth: no access control on its router")
    return out


def qos_dict(q: Qos) -> dict:
    return asdict(q)


def qos_from(d: dict | None) -> Qos:
    return Qos(**d) if d else Qos()


def merged(base: Qos, fields: dict) -> Qos:
    return replace(base, **fields)


def dumps_config(entries: dict) -> list[tuple[str, str]]:
    """(path, JSON5 value) pairs for ``zenoh.Config.insert_json5``."""
    return [(k, json.dumps(v)) for k, v in entries.items()]

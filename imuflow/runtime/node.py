"""The node runtime: what every stage process gets, so that a service is only about its job.

A :class:`Node` owns the process's Zenoh session and gives the service

- typed inputs: :meth:`Node.events` yields ``(input, Message)`` until every input has sent
  end-of-stream (or the node is asked to stop), counting sequence gaps, sensor-time gaps,
  decode errors and publisher restarts on the way;
- typed outputs: :meth:`Node.send` encodes with the schema's codec, numbers the messages and
  puts them with the edge's QoS (default: reliable, congestion control BLOCK), after waiting for
  the subscribers that the graph says exist (a message put before a route exists is lost); an
  output consumed on another host is also put on that host's link key with the link's QoS
  (:mod:`imuflow.runtime.deploy`; default: DROP, so a slow link never stalls this host);
- validated ``params``, a ``log`` (the process's log file), a Rerun handle (``rr``) already
  attached to the run's recording, and ``plot`` for batch logging with ``rr.send_columns``;
- what a stage reports (:mod:`imuflow.stages.base`): ``count``, ``info``, ``warn`` and
  ``note``, and for a stage that merges inputs ``wired``, ``watermark`` and ``input_ended``;
- a liveliness token, a status queryable and a params queryable, a status published each second
  and a final status at exit;
- clean shutdown: end-of-stream on every output, Rerun flushed and disconnected, session closed.

A service is a class with ``__init__(self, node)`` and either ``run(self)`` (sources) or
``on_message(self, input, msg)`` and optionally ``on_end(self)``; or a function ``main(node)``.
The built-in services are adapters around a stage object of :mod:`imuflow.stages`: decode,
call the stage, encode, draw.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import queue
import signal
import sys
import threading
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from imuflow.errors import EXIT_USER_ERROR, UserInputError
from imuflow.manifest import redact
from imuflow.runtime.eos import eos_is_genuine, eos_tag
from imuflow.runtime import transport
from imuflow.msg.codec import SCHEMA_VERSION, CodecError, Header, Message, codec
from imuflow.msg.imu import ACCEL, GYRO

STATUS_PERIOD_S = 1.0
QUEUE_DEPTH = 256          # messages buffered per node before the Zenoh thread waits (backpressure)
MATCH_TIMEOUT_S = 60.0     # how long a publisher waits for the subscribers the graph promises
RUNNER_EOS_SEQ = 2 ** 63   # sequence number of an end-of-stream the runner sends for a node
LINGER_TIMEOUT_S = 120.0   # how long a finished node waits for its consumers before closing
LINGER_POLL_S = 0.5        # at least this often it asks which consumers are still running


@dataclass
class NodeConfig:
    """Everything a node process needs, handed over by the runner as JSON."""

    pipeline: str
    node: str
    service: str
    params: dict
    inputs: dict            # input -> {"key": ..., "schema": ...}
    outputs: dict           # output -> {"key": ..., "schema": ..., "consumers": int,
    #                         "qos": {...}, "links": [{"host", "key", "qos", "wait_s"}]}
    run_id: str = "run"
    run_dir: str = "."
    zenoh_mode: str = "client"
    zenoh_connect: list = field(default_factory=list)
    zenoh_listen: list | None = None
    rerun: dict = field(default_factory=lambda: {"mode": "off"})  # mode: save|connect|off
    incarnation: int = 0
    source: bool = False
    entry: object = None     # resolved Python entry: "path/file.py:Name" or "module:Name"
    service_name: str = ""
    secrets: list = field(default_factory=list)   # params never shown (manifest ``secret``)
    eos_key: str = ""        # the run's end-of-stream key (imuflow.runtime.eos); never shown
    zenoh_extra: dict = field(default_factory=dict)  # more Zenoh config (path -> value): auth
    deployed: bool = False   # one part of a pipeline split by hosts (--host)
    host: str = ""           # the host of a split pipeline this node runs on (``hosts:``)

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> "NodeConfig":
        return cls(**json.loads(text))


@dataclass
class _InputState:
    name: str
    key: str
    schema: str
    ended: bool = False
    last_seq: dict = field(default_factory=dict)      # publisher node -> (incarnation, seq)
    last_t_ns: int | None = None
    watermark_ns: int = 0         # sensor time up to which the input is complete (0: unknown)
    replayed_until_ns: int | None = None  # a restarted publisher's resent past ends here
    replayed: int = 0             # samples of that past dropped so far
    subscriber: object = None
    verify_eos: bool = False      # the publisher signs its end-of-stream (same runner)


@dataclass
class _RemoteLink:
    """What an input fed from another host knows of its publisher (``inputs[name]["remote"]``):
    whether its liveliness token is there, when that changed, when data last came, and how
    many messages it says it has sent (its status' ``sent_<output>``)."""

    input: str
    host: str
    node: str
    output: str
    timeout_s: float
    seen: bool = False            # the token was there once
    up: bool = False
    t_change: float = 0.0         # time.monotonic() of the last change of ``up``
    t_data: float | None = None   # time.monotonic() of the last message
    silent: bool = False          # no data for timeout_s while the token is there
    sent: int | None = None       # messages the publisher has sent on the output (its status)
    events: list = field(default_factory=list)   # "lost" / "back", for the main thread
    subs: list = field(default_factory=list)


LINK_CHECK_S = 0.2   # how often the main thread looks at its remote inputs' links
LINK_QUEUE = 64      # messages a node holds for a link to another host before dropping the oldest
LINK_START_BYTES = 64 * 2 ** 20
"""Bytes a node holds for a link while it waits, at start, for the other host's consumers
(up to the host's ``link_wait_s``): what the ground gets from the first message on. Beyond
it the oldest is dropped, as on a link that has fallen behind."""


class _LinkSender:
    """The puts of one output onto its link to another host, in a thread of their own: a put
    on a full link waits (Zenoh's wait_before_drop) before it drops, and that wait must not
    delay this host's own pipeline. So does the wait at start for the other host's consumers
    (up to ``link_wait_s`` after the node's start): the host's own pipeline runs meanwhile, and
    what it sends is held (up to :data:`LINK_START_BYTES`) and sent once they are there or the
    wait is over. After that the queue keeps the newest :data:`LINK_QUEUE` messages: when the
    link falls that far behind, the oldest is dropped (counted here, and on the other host by
    the sequence numbers)."""

    def __init__(self, node: "Node", output: str, link: dict, pub):
        import collections

        self.node, self.output, self.link, self.pub = node, output, link, pub
        self.q: collections.deque = collections.deque()
        self.cv = threading.Condition()
        self.busy = True          # until the start wait is over
        self.started = False      # the start wait is over
        self.held_bytes = 0
        threading.Thread(target=self._run, daemon=True,
                         name=f"link-{link['host']}-{link['key']}").start()

    def put(self, payload: bytes, eos: bool = False) -> None:
        with self.cv:
            while self.q and (len(self.q) >= LINK_QUEUE if self.started
                              else self.held_bytes + len(payload) > LINK_START_BYTES):
                self.held_bytes -= len(self.q.popleft()[0])
                self.node.count("link_queue_drops")
            self.q.append((payload, eos))
            self.held_bytes += len(payload)
            self.cv.notify_all()

    def idle(self) -> bool:
        with self.cv:
            return not self.q and not self.busy

    def wait_started(self) -> None:
        """Until the start wait is over (at most ``link_wait_s`` after the node's start), or
        the node is asked to stop."""
        with self.cv:
            while not self.started and not self.node.stopping:
                self.cv.wait(0.2)

    def _run(self) -> None:
        try:
            self.node._wait_link(self.output, self.link, self.pub)
        except Exception as e:     # the session closing
            self.node.log.debug("link wait on %s ended: %s", self.link["key"], e)
        with self.cv:
            self.started = True
            self.cv.notify_all()
        while True:
            with self.cv:
                while not self.q:
                    self.busy = False
                    self.cv.wait()
                payload, _ = self.q.popleft()
                self.held_bytes -= len(payload)
                self.busy = True
            try:
                # the end-of-stream too: the same publisher keeps it behind the data (a higher
                # priority overtook the last batch)
                self.pub.put(payload)
            except Exception as e:     # the session closing
                self.node.log.debug("link put on %s failed: %s", self.link["key"], e)


class Node:
    """The runtime handle given to a service (see the module docstring)."""

    def __init__(self, config: NodeConfig):
        self.config = config
        self.id = config.node
        self.pipeline = config.pipeline
        self.params = dict(config.params)
        self.log = logging.getLogger(f"imuflow.{self.id}")
        self.counters: dict[str, int] = {k: 0 for k in (
            "messages_in", "messages_out", "samples_in", "samples_out", "gaps", "gap_samples",
            "time_gaps", "time_backwards", "drops", "decode_errors", "publisher_restarts")}
        self.counters["restarts"] = config.incarnation
        self.info: dict[str, str] = {}
        if config.host:
            self.info["host"] = config.host
        # inputs that come from another host (imuflow list shows them as the vehicle's links)
        links = [f"{n}<-{s['from']}" for n, s in config.inputs.items() if s.get("link")]
        if links:
            self.info["link_inputs"] = ", ".join(links)
        self._sent_t_ns: int | None = None
        self._status_text: str | None = None
        self.warnings: list[str] = []
        self.state = "starting"
        self.last_error = ""
        self.stopping = False
        self._started = time.monotonic_ns()
        self._queue: queue.Queue = queue.Queue(maxsize=QUEUE_DEPTH)
        self._seq: dict[str, int] = {}
        self._samples_out: dict[str, int] = {}
        self._matched: set[str] = set()
        self._link_eos: list = []   # (_LinkSender, end-of-stream) sent on each link
        self._closed = False
        self._named: set[str] = set()          # Rerun entities whose series names are logged
        self._proc_s: list[float] = []         # recent per-batch processing times, s
        # what the main thread waits for inside the runtime ("" while in the service's code):
        # the runner's watchdog tells a stage held up by its neighbours from a stuck one
        self.waiting_for = ""
        self.rr = None
        self._rrd = None      # the file sink's parts (rerun_sink.PartedSave) when saving
        self._init_rerun()
        listen = config.zenoh_listen
        if listen is None and config.zenoh_mode == "peer":
            listen = ["tcp/127.0.0.1:0"]  # peers reach each other directly, not via the router
        self.session = transport.open_session(config.zenoh_mode, config.zenoh_connect, listen,
                                              config.zenoh_extra)
        import zenoh

        from imuflow.runtime.deploy import qos_from

        self._zenoh = zenoh
        self._publishers = {}
        self._links: dict[str, list] = {}    # output -> [(link spec, publisher)]
        for out, spec in config.outputs.items():
            self._publishers[out] = self.session.declare_publisher(
                spec["key"], **qos_from(spec.get("qos")).zenoh_args())
            self._links[out] = [(link, _LinkSender(self, out, link, self.session.declare_publisher(
                link["key"], **qos_from(link["qos"]).zenoh_args())))
                for link in spec.get("links", ())]
            self._seq[out] = 0
            self._samples_out[out] = 0
        self._inputs: dict[str, _InputState] = {}
        for name, spec in config.inputs.items():
            st = _InputState(name, spec["key"], spec["schema"],
                             verify_eos=bool(spec.get("verify_eos")))
            st.subscriber = self.session.declare_subscriber(
                spec["key"], self._make_callback(name))
            self._inputs[name] = st
        self._remote: dict[str, _RemoteLink] = {}
        self._link_lock = threading.Lock()
        self._next_link_check = 0.0
        for name, spec in config.inputs.items():
            if spec.get("remote"):
                self._watch_remote(name, spec["remote"])
        # a status reaches the other hosts too: blocking there, on a narrow radio link, held
        # up the host's router and with it every node's status to the runner (whose watchdog
        # then killed them all); a status dropped there is replaced a second later
        self._status_pub = self.session.declare_publisher(
            transport.status_key(self.pipeline, self.id),
            congestion_control=zenoh.CongestionControl.DROP if config.deployed
            else zenoh.CongestionControl.BLOCK)
        self._queryables = [
            self.session.declare_queryable(transport.control_key(self.pipeline, self.id, "status"),
                                           self._answer_status),
            self.session.declare_queryable(transport.control_key(self.pipeline, self.id, "params"),
                                           self._answer_params),
        ]
        # declared last: whoever sees the token may rely on the subscribers above
        self._token = self.session.liveliness().declare_token(
            transport.liveliness_key(self.pipeline, self.id))
        self._status_thread = threading.Thread(target=self._status_loop, daemon=True)
        self._status_thread.start()
        self.state = "running"

    # -- Rerun ----------------------------------------------------------------------------
    def _init_rerun(self) -> None:
        mode = self.config.rerun.get("mode", "off")
        if mode == "off" or os.environ.get("RERUN", "").lower() == "off":
            return
        import rerun as rr

        rr.init(f"imuflow-{self.pipeline}", recording_id=self.config.run_id, spawn=False,
                send_properties=False)
        if mode == "save":
            from imuflow.runtime.rerun_sink import PartedSave

            path = self.config.rerun["path"]
            os.makedirs(os.path.dirname(path), exist_ok=True)
            self._rrd = PartedSave(rr, path)    # bounded memory in Rerun's sink (PART_CHUNKS)
        elif mode == "connect":
            rr.connect_grpc(self.config.rerun["url"])
        self.rr = rr

    def entity(self, path: str) -> str:
        """The Rerun entity path of this node: ``/<node_id>/<path>``; a fleet's node
        ``uav1.lpf`` logs under ``/uav1/lpf/<path>`` (runtime/fleet.py)."""
        from imuflow.runtime.fleet import node_path

        return f"/{node_path(self.id)}/{path}".rstrip("/")

    def plot(self, path: str, t_ns: np.ndarray, values: np.ndarray, names: list[str] | None = None,
             colors: list | None = None):
        """Log a batch of scalar series under ``/<node>/<path>`` on the ``sensor_time`` timeline.

        Parameters
        ----------
        t_ns : (n,) int64 sensor times, ns
        values : (n,) or (n, k) values; each column is one series
        names : optional series names (logged once, statically, with ``colors``: one RGB per
            series; by default x/y/z red/green/blue for three series)
        """
        rr = self.rr
        if rr is None or len(t_ns) == 0:
            return
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 1:
            values = values[:, None]
        entity = self.entity(path)
        if names and entity not in self._named:
            self._named.add(entity)
            if colors is None and len(names) == 3:
                from imuflow.runtime.figure import AXIS_COLORS
                colors = AXIS_COLORS
            rr.log(entity, rr.SeriesLines(names=list(names), colors=colors), static=True)
        n, k = values.shape
        rr.send_columns(
            entity,
            indexes=[rr.TimeColumn("sensor_time", duration=np.asarray(t_ns).astype("timedelta64[ns]"))],
            columns=rr.Scalars.columns(scalars=values.reshape(-1)).partition([k] * n))
        if self._rrd is not None:
            self._rrd.count()     # one chunk

    def plot_imu(self, samples, prefix: str = "") -> None:
        """Log an :class:`~imuflow.imu.ImuSamples` batch as ``<prefix>gyro`` and
        ``<prefix>accel`` series."""
        self.plot(f"{prefix}gyro", samples.t_ns, samples.gyro, names=[n.replace("_", " ") for n in GYRO])
        self.plot(f"{prefix}accel", samples.t_ns, samples.accel, names=[n.replace("_", " ") for n in ACCEL])

    # -- status ---------------------------------------------------------------------------
    def processing_time(self, seconds: float) -> None:
        """Record the time a service spent on one batch (reported as p50/p99/max in status)."""
        t = self._proc_s
        t.append(seconds)
        if len(t) >= 2000:
            del t[:1000]

    def _proc_info(self) -> None:
        t = self._proc_s
        if t:
            a = np.asarray(t) * 1e3
            self.info["proc_ms_p50"] = f"{np.percentile(a, 50):.3f}"
            self.info["proc_ms_p99"] = f"{np.percentile(a, 99):.3f}"
            self.info["proc_ms_max"] = f"{a.max():.3f}"

    def count(self, name: str, k: int = 1) -> None:
        """Add ``k`` to a status counter (created at 0)."""
        self.counters[name] = self.counters.get(name, 0) + int(k)

    def warn(self, message: str, t_ns: int | None = None) -> None:
        """A warning a user should see: log file, status, and the Rerun status log, at sensor
        time ``t_ns`` (default: the newest sample received)."""
        self.log.warning(message)
        self.warnings.append(message)
        del self.warnings[:-20]
        self._text_log(message, "WARN", t_ns)

    def note(self, message: str, t_ns: int | None = None) -> None:
        """An event for the log file and the Rerun status log that is not a warning."""
        self.log.info(message)
        self._text_log(message, "INFO", t_ns)

    def _text_log(self, message: str, level: str, t_ns: int | None) -> None:
        if self.rr is None:
            return
        if t_ns is None:
            t_ns = self._newest_t_ns()
        if t_ns is not None:
            self.rr.set_time("sensor_time", duration=np.timedelta64(int(t_ns), "ns"))
        self.rr.log(self.entity("log"), self.rr.TextLog(message, level=level))
        if t_ns is not None:
            self.rr.reset_time()

    def _newest_t_ns(self) -> int | None:
        """The newest sensor time this node has received (or, a source, sent)."""
        return max([st.last_t_ns for st in self._inputs.values() if st.last_t_ns is not None]
                   + ([self._sent_t_ns] if self._sent_t_ns is not None else []), default=None)

    def status_markdown(self, final: bool = False) -> str:
        """The node's status as the Rerun status panel shows it (Markdown, wrapped by the
        viewer): state, the alignment (a filter's; said in words when it has not aligned),
        facts, counters and the latest warnings."""
        lines = [f"### {self.id} ({self.config.service_name}): {self.state}"]
        info = dict(self.info)
        if "alignment" in info:
            aligned = int(self.counters.get("aligned", 0)) > 0
            if not aligned:
                lines[0] += ", NOT ALIGNED"
            at = f" at {info.pop('aligned_at_s')} s" if "aligned_at_s" in info else ""
            head = f"ALIGNED{at}" if aligned else "NOT ALIGNED"
            lines.append(f"**Alignment: {head}**: {info.pop('alignment')}")
        if self.waiting_for:
            lines.append(f"**Waiting for:** {self.waiting_for}")
        if self.last_error:
            lines.append(f"**Error:** {self.last_error}")
        skip = ("proc_ms_p50", "proc_ms_p99", "proc_ms_max")
        facts = [f"- **{k}**: {v}" for k, v in info.items() if k not in skip]
        if facts:
            lines += ["", "**Facts**", *facts]
        counters = {k: int(v) for k, v in self.counters.items() if k != "aligned" and v}
        if counters:
            lines += ["", "**Counters** (those not 0)", "", "| counter | value |", "|---|---:|",
                      *(f"| {k} | {v} |" for k, v in sorted(counters.items()))]
        if self.warnings:
            lines += ["", f"**Warnings** ({len(self.warnings)} latest)",
                      *(f"- {w}" for w in self.warnings[-5:][::-1])]
        return "\n".join(lines)

    def _status_document(self, final: bool = False) -> None:
        """Log :meth:`status_markdown` to ``/<node>/status`` when it has changed, at the newest
        sensor time (a document without that time would not show on the sensor-time timeline)."""
        if self.rr is None:
            return
        t_ns = self._newest_t_ns()
        if t_ns is None:
            return
        text = self.status_markdown(final)
        if text == self._status_text:
            return
        self._status_text = text
        rr = self.rr
        rr.set_time("sensor_time", duration=np.timedelta64(int(t_ns), "ns"))
        rr.log(self.entity("status"), rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))
        rr.reset_time()

    def status(self, final: bool = False):
        from imuflow.v1 import status_pb2

        self._proc_info()
        st = status_pb2.NodeStatus(
            pipeline=self.pipeline, node=self.id, service=self.config.service_name,
            state=self.state, uptime_ns=time.monotonic_ns() - self._started,
            warnings=self.warnings[-10:], last_error=self.last_error, final=final)
        st.header.CopyFrom(Header(schema_version=SCHEMA_VERSION, node=self.id,
                                  incarnation=self.config.incarnation,
                                  publish_time_ns=time.time_ns()))
        for k, v in list(self.counters.items()):
            st.counters[k] = int(v)
        st.counters["inputs_pending"] = self.inputs_pending()
        for out, links in self._links.items():
            if links:   # what a consumer on another host compares with what it got
                st.counters[f"sent_{out}"] = self._seq[out]
        for k, v in list(self.info.items()):
            st.info[k] = str(v)
        if self.waiting_for:
            st.info["waiting_for"] = self.waiting_for
        return st

    def inputs_pending(self) -> int:
        """Messages received and waiting in the input queue (the node is behind its inputs)."""
        return self._queue.qsize()

    def _publish_status(self, final: bool = False) -> None:
        try:
            self._status_document(final)
        except Exception as e:  # recording closing
            self.log.debug("status document not logged: %s", e)
        try:
            self._status_pub.put(self.status(final).SerializeToString())
        except Exception as e:  # session closing
            self.log.debug("status not published: %s", e)

    def _status_loop(self) -> None:
        while not self._closed:
            time.sleep(STATUS_PERIOD_S)
            if not self._closed:
                self._publish_status()

    def _answer_status(self, query) -> None:
        query.reply(query.key_expr, self.status().SerializeToString())

    def _answer_params(self, query) -> None:
        query.reply(query.key_expr, json.dumps(redact(self.params, self.config.secrets)))

    # -- inputs ---------------------------------------------------------------------------
    def _make_callback(self, name: str):
        q = self._queue

        def on_sample(sample):
            q.put((name, sample.payload.to_bytes()))
        return on_sample

    def events(self, poll_s: float = 0.2):
        """Yield ``(input_name, Message)`` for every data message, in arrival order.

        Ends when every input has sent end-of-stream, or when the node is asked to stop.
        Messages that cannot be decoded are counted (``decode_errors``) and skipped.
        """
        while not self.stopping and not all(s.ended for s in self._inputs.values()):
            if self._remote and time.monotonic() >= self._next_link_check:
                self._check_links()
            try:
                name, payload = self._queue.get(timeout=min(poll_s, LINK_CHECK_S))
            except queue.Empty:
                continue
            if self._inputs[name].ended:
                continue      # ended by its link's timeout: what comes late is not counted
            msg = self.receive(name, payload)
            if msg is not None:
                yield name, msg
        self.state = "draining"

    def receive(self, name: str, payload: bytes) -> Message | None:
        """Decode and account one payload of input ``name``; None for EOS or a bad message."""
        st = self._inputs[name]
        try:
            msg = codec(st.schema).decode(payload)
        except CodecError as e:
            self.count("decode_errors")
            self.warn(f"input {name!r} ({st.key}): {e}; message skipped")
            return None
        h = msg.header
        if h.schema_version > SCHEMA_VERSION:
            self.count("newer_schema")
        prev = st.last_seq.get(h.node)
        link = self._remote.get(name)
        if link is not None:
            link.t_data = time.monotonic()
            if link.silent:
                link.silent = False
                self.note(f"input {name!r}: data from {link.node!r} on host {link.host!r} again")
            if prev is not None and prev[0] == h.incarnation and h.seq < prev[1] and \
                    h.seq < RUNNER_EOS_SEQ and link.seen:
                # the other host's part was started again: a new stream, not a reordering
                self.count("publisher_restarts")
                self.warn(f"input {name!r}: {h.node!r} on host {link.host!r} started its stream "
                          f"again (message {h.seq} after {prev[1]})")
                prev = None
                st.last_seq.pop(h.node, None)
        if msg.is_eos and st.verify_eos and \
                not eos_is_genuine(self.config.eos_key, st.key, h.incarnation, h.eos.tag):
            self.count("forged_eos")
            n = self.counters["forged_eos"]
            if n & (n - 1) == 0:   # the 1st, 2nd, 4th, 8th, ...: a flood does not flood the log
                self.warn(f"input {name!r} ({st.key}): an end-of-stream claiming to be from "
                          f"{h.node!r} without this run's tag was ignored ({n} so far): it did "
                          "not come from the publisher")
            return None
        if msg.is_eos and h.seq >= RUNNER_EOS_SEQ:
            prev = None  # an end-of-stream the runner sent on a dead or finished node's behalf
        elif prev is None and h.seq > 0:
            # joined a stream under way (a ground station started or restarted mid-run)
            self.count("missed_before_join", h.seq)
            self.warn(f"input {name!r}: joined {h.node!r}'s stream at message {h.seq}; "
                      f"{h.seq} message(s) sent before were not received")
        if prev is not None:
            inc, seq = prev
            if h.incarnation != inc:
                self.count("publisher_restarts")
                self.warn(f"input {name!r}: publisher {h.node!r} restarted "
                          f"(incarnation {inc} -> {h.incarnation})")
                # a restarted source (a file, the simulator) sends its past again
                st.replayed_until_ns = st.last_t_ns
            elif h.seq != seq + 1:
                missing = h.seq - seq - 1
                if missing > 0:
                    self.count("gaps")
                    self.count("gap_messages", missing)
                    self.warn(f"input {name!r}: {missing} message(s) missing from {h.node!r} "
                              f"(seq {seq} -> {h.seq})")
                else:
                    self.count("out_of_order")
        st.last_seq[h.node] = (h.incarnation, h.seq)
        if h.watermark_ns > st.watermark_ns:
            st.watermark_ns = h.watermark_ns
        if msg.is_eos:
            st.ended = True
            st.watermark_ns = 2 ** 63 - 1
            if link is not None:
                self.info[f"link_{name}"] = "ended"
            self.log.info("input %r: end of stream from %r (%s)", name, h.node, h.eos.reason)
            return None
        n = len(msg)
        if n and st.replayed_until_ns is not None and "sensor_time_ns" in msg.arrays:
            if int(msg.arrays["sensor_time_ns"][-1]) <= st.replayed_until_ns:
                self.count("replayed_messages")
                self.count("replayed_samples", n)
                st.replayed += n
                return None
            if st.replayed:
                self.warn(f"input {name!r}: dropped {st.replayed} sample(s) the restarted "
                          f"publisher {h.node!r} sent again (up to t="
                          f"{st.replayed_until_ns / 1e9:.3f} s, already received)")
            st.replayed_until_ns, st.replayed = None, 0  # a batch across the point passes whole
        self.count("messages_in")
        self.count("samples_in", n)
        self.count("bytes_in", len(payload))
        if n and "sensor_time_ns" in msg.arrays:
            self._check_time(st, msg)
        return msg

    def _check_time(self, st: _InputState, msg: Message) -> None:
        """Between batches: a sensor-time gap (more than 1.5 nominal periods: samples lost,
        counted) or time going backwards; changes of rate are the stages' business."""
        from imuflow.dsp.timing import interval_break, missing_samples

        t = msg.arrays["sensor_time_ns"]
        rate = getattr(msg.fields, "nominal_rate_hz", 0.0)
        if st.last_t_ns is not None:
            dt = int(t[0]) - st.last_t_ns
            why = interval_break(dt, rate or None)
            if why == "backwards":
                self.count("time_backwards")
            elif why == "gap":
                lost = int(missing_samples(dt, rate))
                self.count("time_gaps")
                self.count("gap_samples", lost)
                self.warn(f"input {st.name!r}: sensor-time gap of {dt / 1e6:.1f} ms "
                          f"(~{lost} samples at {rate:g} Hz) before t={int(t[0]) / 1e9:.3f} s")
        st.last_t_ns = int(t[-1])

    # -- inputs from another host ---------------------------------------------------------
    def _watch_remote(self, name: str, spec: dict) -> None:
        """Follow the liveliness token and the status of ``name``'s publisher on another host:
        a lost link shows as the token going away (Zenoh's lease), a vehicle that ended with
        its end-of-stream lost on the link as a token that never comes back."""
        import zenoh

        link = _RemoteLink(name, spec["host"], spec["node"], spec["output"],
                           float(spec.get("timeout_s", 30.0)))
        link.t_change = time.monotonic()
        self._remote[name] = link

        def on_token(sample):
            now = time.monotonic()
            with self._link_lock:
                if sample.kind == zenoh.SampleKind.PUT and not link.up:
                    if link.seen:
                        link.events.append(("back", now - link.t_change))
                    link.seen, link.up, link.t_change = True, True, now
                elif sample.kind == zenoh.SampleKind.DELETE and link.up:
                    link.up, link.t_change = False, now
                    link.events.append(("lost", 0.0))

        def on_status(sample):
            from imuflow.v1 import status_pb2

            try:
                st = status_pb2.NodeStatus.FromString(sample.payload.to_bytes())
            except Exception:
                return
            n = st.counters.get(f"sent_{link.output}")
            if n is not None:
                with self._link_lock:
                    link.sent = max(link.sent or 0, int(n))

        link.subs = [self.session.liveliness().declare_subscriber(spec["token"], on_token,
                                                                  history=True),
                     self.session.declare_subscriber(spec["status"], on_status)]

    def _check_links(self) -> None:
        """In the main thread: report links lost and back, data silent, and end an input whose
        publisher has been gone for its ``timeout_s`` (its end-of-stream was lost with the
        link, or it will not come back): a split run's ground part never waits forever."""
        now = time.monotonic()
        self._next_link_check = now + LINK_CHECK_S
        for name, link in self._remote.items():
            st = self._inputs[name]
            with self._link_lock:
                events, link.events = link.events, []
                up, t_change, sent = link.up, link.t_change, link.sent
            where = f"input {name!r}: {link.node!r} on host {link.host!r}"
            for what, gone_s in events:
                if st.ended:
                    break
                if what == "lost":
                    self.count("link_losses")
                    self.warn(f"{where} is gone (the link is lost or that host stopped); "
                              f"waiting up to {link.timeout_s:g} s for it")
                else:
                    self.count("link_recoveries")
                    self.warn(f"{where} is back after {gone_s:.1f} s; what was sent meanwhile "
                              "is counted as missing")
            if st.ended:
                self.info[f"link_{name}"] = "ended"
                continue
            if not link.seen:
                self.info[f"link_{name}"] = "waiting for the other host"
            elif up:
                if link.t_data is not None and now - link.t_data > link.timeout_s and \
                        not link.silent:
                    link.silent = True
                    self.count("link_stalls")
                    self.warn(f"{where}: no data for {now - link.t_data:.0f} s while it is "
                              "there (a stalled link?)")
                self.info[f"link_{name}"] = "silent" if link.silent else "up"
            elif now - t_change > link.timeout_s:
                self._end_lost_input(st, link, sent, now - t_change)
            else:
                self.info[f"link_{name}"] = f"lost {now - t_change:.0f} s ago"

    def _end_lost_input(self, st: _InputState, link: _RemoteLink, sent: int | None,
                        gone_s: float) -> None:
        prev = st.last_seq.get(link.node)
        got_to = prev[1] + 1 if prev is not None else 0   # messages up to the last received
        tail = sent - got_to if sent is not None and sent > got_to else 0
        self.count("link_timeouts")
        if tail:
            self.count("lost_at_end", tail)
        if sent is None:
            said = "how many it sent is unknown (no status of it came across)"
        elif tail:
            said = (f"its last status across the link said it had sent {sent} message(s): "
                    f"{tail} after the last one received are lost (counted as lost_at_end), "
                    "and what it sent after that status is unknown")
        else:
            said = (f"its last status across the link (sent {sent}) is older than the last "
                    "message received: what it sent after that message is unknown")
        self.warn(f"input {st.name!r}: {link.node!r} on host {link.host!r} gone for "
                  f"{gone_s:.0f} s (link_timeout_s {link.timeout_s:g}); the input ends without "
                  f"its end-of-stream, lost with the link. Received {self.counters['messages_in']} "
                  f"message(s) up to message {got_to}; {said}")
        st.ended = True
        st.watermark_ns = 2 ** 63 - 1
        self.info[f"link_{st.name}"] = "ended: publisher gone"

    # -- outputs --------------------------------------------------------------------------
    def _wait_matched(self, output: str) -> None:
        if output in self._matched:
            return
        self._matched.add(output)
        if self.config.outputs[output].get("consumers"):
            deadline = time.monotonic() + MATCH_TIMEOUT_S
            with self._waiting(f"subscriber of output {output!r}"):
                self._wait_for(self._publishers[output], f"subscriber of output {output!r}",
                               deadline)
            # "matching" means one subscriber: the recorder's may be there before a consumer
            # node's (a part of a split run gets its input from another host as soon as it
            # subscribes, before its own consumers are up); every consumer's token says its
            # subscriber is declared
            with self._waiting(f"consumers of output {output!r}"):
                self._wait_live(set(self.config.outputs[output].get("consumer_nodes", ())),
                                f"output {output!r}", deadline)

    def _wait_link(self, output: str, link: dict, pub) -> None:
        """In a link's sender thread: wait for the subscribers of ``output`` on the other host
        and its consumers' liveliness, until ``link_wait_s`` after the node's start (another
        host may be unreachable: its subscribers get what arrives once it is there)."""
        deadline = self._started / 1e9 + float(link.get("wait_s", 0.0))
        where = f"output {output!r} on host {link['host']!r}"
        self._wait_for(pub, f"subscriber of {where}", deadline)
        # there too the first subscriber may be the other host's recorder, up before the
        # consumers (a ground station starting under load lost its first 150 messages)
        self._wait_live(set(link.get("consumer_nodes", ())), where, deadline)

    @contextlib.contextmanager
    def _waiting(self, what: str):
        """The main thread waits inside the runtime for ``what``: its status says so (the
        runner's watchdog tells a stage held up by its neighbours from a stuck one)."""
        self.waiting_for = what
        try:
            yield
        finally:
            self.waiting_for = ""

    def _wait_live(self, want: set[str], where: str, deadline: float) -> None:
        """Wait until the nodes ``want`` (consumers of ``where``) have their liveliness
        tokens, or until ``deadline`` (monotonic s): a consumer's token says its subscriber
        is declared."""
        want = want - {self.id}
        while want:
            alive = self._alive_nodes(timeout_s=1.0)
            if want <= alive:
                return
            if time.monotonic() > deadline:
                self.warn(f"consumer(s) {', '.join(sorted(want - alive))} of {where} "
                          "not there yet; sending anyway")
                return
            time.sleep(0.01)

    def _alive_nodes(self, timeout_s: float) -> set[str]:
        """The ids of the pipeline's nodes whose liveliness token is there now (a query)."""
        prefix = transport.liveliness_key(self.pipeline, "")
        return {str(r.ok.key_expr)[len(prefix):]
                for r in self.session.liveliness().get(prefix + "*", timeout=timeout_s)
                if r.ok is not None}

    def _wait_for(self, pub, what: str, deadline: float) -> None:
        """Wait until ``pub`` has a subscriber, or until ``deadline`` (monotonic s)."""
        while not pub.matching_status.matching:
            if time.monotonic() > deadline:
                self.warn(f"no {what} yet; sending anyway")
                return
            time.sleep(0.002)

    def wired(self, input_name: str) -> bool:
        """True if ``input_name`` is connected in the graph."""
        return input_name in self._inputs

    def input_ended(self, input_name: str) -> bool:
        """True once ``input_name`` has sent its end-of-stream."""
        return self._inputs[input_name].ended

    def watermark(self, input_name: str) -> int:
        """Sensor time (ns) up to which ``input_name`` is complete; 0 if its sender never said."""
        return self._inputs[input_name].watermark_ns

    def header(self, output: str, watermark_ns: int = 0) -> Header:
        return Header(schema_version=SCHEMA_VERSION, seq=self._seq[output], node=self.id,
                      incarnation=self.config.incarnation, publish_time_ns=time.time_ns(),
                      watermark_ns=watermark_ns)

    def send(self, output: str, arrays: dict | None = None, fields: dict | None = None,
             watermark_ns: int | None = None) -> None:
        """Encode and publish one message on ``output``.

        Parameters
        ----------
        arrays : array fields by name (``sensor_time_ns``, ``gyro_x``, ...)
        fields : other fields (``sensor_id``, ``nominal_rate_hz``, ...)
        watermark_ns : the output is complete up to this sensor time (see Header); only a
            source that knows it (a simulator, a file) should state it. An empty ``arrays``
            with a watermark just advances it.
        """
        spec = self.config.outputs[output]
        payload = codec(spec["schema"]).encode(self.header(output, watermark_ns or 0), fields, arrays)
        n = len(arrays.get("sensor_time_ns", ())) if arrays else 0
        if n:
            self._sent_t_ns = max(self._sent_t_ns or 0, int(np.max(arrays["sensor_time_ns"])))
        self.send_bytes(output, payload, n)

    def send_bytes(self, output: str, payload: bytes, samples: int = 0) -> None:
        """Publish already-encoded bytes (their header must come from :meth:`header`)."""
        self._wait_matched(output)
        # a put blocks while a consumer is slow (BLOCK congestion control): backpressure
        self.waiting_for = f"consumers of output {output!r} (backpressure)"
        self._publishers[output].put(payload)
        for _, sender in self._links[output]:
            sender.put(payload)   # the link's QoS: with DROP a full link loses it, counted there
        self.waiting_for = ""
        self._seq[output] += 1
        self._samples_out[output] += samples
        self.count("messages_out")
        self.count("samples_out", samples)
        self.count("bytes_out", len(payload))

    def forward(self, output: str, msg: Message, arrays: dict | None = None, **fields) -> None:
        """Send ``msg``'s non-array fields on ``output`` with new ``arrays`` (default: its own)
        and the ``fields`` given. A message passed on unchanged is sent as received with this
        node's header (no encoding); so change a field by naming it here, not in ``msg.fields``
        in place (an array replaced in ``msg.arrays`` is seen, and encoded)."""
        spec = self.config.outputs[output]
        if arrays is None and not fields:
            # passed on unchanged: the received bytes with this node's header
            payload = codec(spec["schema"]).with_header(msg, self.header(output))
            if payload is not None:
                self.send_bytes(output, payload, len(msg.arrays.get("sensor_time_ns", ())))
                return
        f = type(msg.fields)()
        f.CopyFrom(msg.fields)
        f.ClearField("header")
        for k, v in fields.items():
            setattr(f, k, v)
        c = codec(spec["schema"])
        arrays = msg.arrays if arrays is None else arrays
        h = self.header(output)
        payload = c.encode(h, None, arrays)
        payload = f.SerializeToString() + payload
        n = len(arrays.get("sensor_time_ns", ()))
        self.send_bytes(output, payload, n)

    # -- end ------------------------------------------------------------------------------
    def finish(self, reason: str = "finished") -> None:
        """End-of-stream on every output, final status, Rerun flushed, session closed."""
        if self._closed:
            return
        for out, spec in self.config.outputs.items():
            try:
                self._wait_matched(out)
                tag = eos_tag(self.config.eos_key, spec["key"], self.config.incarnation)
                payload = codec(spec["schema"]).encode_eos(
                    self.header(out), reason, self._seq[out], self._samples_out[out], tag=tag)
                self._publishers[out].put(payload)
                for _, sender in self._links[out]:
                    # not blocking: on a full radio link a blocked put held up the host's
                    # router and this node's status; dropped, it is sent again while this
                    # node lingers for the other host's consumers (_linger)
                    self._link_eos.append((sender, payload))
                    sender.put(payload, eos=True)
            except Exception as e:
                self.log.error("end-of-stream on %r not sent: %s", out, e)
        # what is held for another host until its consumers are there (link_wait_s): a run
        # shorter than that would end before the other host has had it (not when asked to
        # stop: the host's own recording has it)
        with self._waiting("consumers on other hosts (link_wait_s)"):
            for out in self._links.values():
                for _, sender in out:
                    sender.wait_started()
        self.state = "finished" if reason in ("finished", "stopped") else "failed"
        self._publish_status(final=True)
        self._closed = True
        self._linger()
        if self.rr is not None:
            try:
                self.rr.disconnect()
            except Exception as e:
                self.log.error("Rerun flush failed: %s", e)
        try:
            self._token.undeclare()
            self.session.close()
        except Exception:
            pass


    def _close_session(self) -> None:
        """After a failure: close the session, so that the final status put just before
        leaves the process (exiting at once can lose it), without the end-of-stream."""
        self._closed = True
        try:
            self._token.undeclare()
            self.session.close()
        except Exception:
            pass

    def _linger(self, timeout_s: float = LINGER_TIMEOUT_S) -> None:
        """Keep the session open until every consumer of this node's outputs has finished.

        A put returns once the message is queued, and payloads of 3 KiB and more travel in
        shared memory owned by this process: closing the session (or exiting) at once can lose
        the last batches and the end-of-stream. A consumer's liveliness token vanishes only
        after it has taken every end-of-stream it waits for, so waiting for that is exact.

        The tokens alive are asked of the network (a liveliness query) each time a token goes
        away, and at least every :data:`LINGER_POLL_S`: the answer is the state now. Adding up
        the events of a liveliness subscriber instead can hang: a history sample or a query
        reply about a consumer may arrive after that consumer's deletion and bring it back.
        """
        consumers = {c for spec in self.config.outputs.values() for c in spec.get("consumer_nodes", ())}
        # and those on other hosts that are there now (what a link still carries is lost if
        # this process ends; an unreachable host has no token, and is not waited for)
        consumers |= {c for spec in self.config.outputs.values() for link in spec.get("links", ())
                      for c in link.get("consumer_nodes", ())}
        consumers.discard(self.id)
        if not consumers:
            return
        import zenoh

        prefix = transport.liveliness_key(self.pipeline, "")
        changed = threading.Event()

        def on_token(sample):
            if sample.kind == zenoh.SampleKind.DELETE:
                changed.set()

        def running() -> set[str]:
            return self._alive_nodes(timeout_s=LINGER_POLL_S * 4) & consumers

        sub = self.session.liveliness().declare_subscriber(prefix + "*", on_token)
        deadline = time.monotonic() + timeout_s
        try:
            while True:
                changed.clear()
                left = running()
                if not left:
                    return
                if time.monotonic() > deadline:
                    self.log.warning("consumers %s still running after %.0f s; closing anyway",
                                     ", ".join(sorted(left)), timeout_s)
                    return
                changed.wait(LINGER_POLL_S)
                for sender, payload in self._link_eos:   # in case the link dropped it
                    if sender.idle():
                        sender.put(payload, eos=True)
        finally:
            sub.undeclare()


def _load_entry(config: NodeConfig):
    from imuflow import manifest as mf

    entry = config.entry
    file_part, _, attr = entry.partition(":")
    if file_part.endswith(".py"):
        import importlib.util
        from pathlib import Path

        path = Path(file_part)
        m = mf.Manifest(config.service_name, "", entry, path.parent)
        return mf.load_callable(m, f"{path.name}:{attr}")
    import importlib

    return getattr(importlib.import_module(file_part), attr)


def run_service(config: NodeConfig) -> int:
    """Run one node to its end in this process; the exit code for the runner."""
    stop_signals = {"count": 0}
    node: Node | None = None

    def on_term(signum, frame):
        stop_signals["count"] += 1
        if node is not None:
            node.stopping = True
            node.log.info("stop requested (signal %d)", signum)
        if stop_signals["count"] > 2:
            raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the runner coordinates Ctrl-C
    logging.basicConfig(level=os.environ.get("IMUFLOW_LOG_LEVEL", "INFO"), stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", force=True)
    try:
        node = Node(config)
        if stop_signals["count"]:
            # asked to stop while the node was being built (its liveliness token, declared
            # inside Node(), lets the runner signal before ``node`` is assigned)
            node.stopping = True
        target = _load_entry(config)
        if isinstance(target, type):
            service = target(node)
            if config.source:
                service.run()
            else:
                for name, msg in node.events():
                    try:
                        service.on_message(name, msg)
                    except CodecError as e:   # decodes, but its arrays do not make a batch
                        node.count("decode_errors")
                        node.warn(f"input {name!r}: {e}; message skipped")
                if hasattr(service, "on_end"):
                    service.on_end()
        else:
            target(node)
        node.finish("stopped" if node.stopping else "finished")
        return 0
    except UserInputError as e:
        logging.getLogger(f"imuflow.{config.node}").error("%s", e)
        if node is not None:
            node.last_error = str(e)
            node.state = "failed"
            node._publish_status(final=True)
            node._close_session()
        return EXIT_USER_ERROR
    except Exception as e:
        msg = "".join(traceback.format_exception(e))
        logging.getLogger(f"imuflow.{config.node}").error("node failed:\n%s", msg)
        if node is not None:
            node.last_error = f"{type(e).__name__}: {e}"
            node.state = "failed"
            # no end-of-stream here: the runner decides between restart and giving up
            node._publish_status(final=True)
            if node.rr is not None:
                try:
                    node.rr.disconnect()
                except Exception:
                    pass
            node._close_session()
        return 1


class LogStream:
    """A node's stdout or stderr on its log file, written a line at a time. A write that fails
    (a full disk) loses that text, counted in ``lost_bytes``, and never raises into the node:
    a log that cannot be written must not stop the data."""

    def __init__(self, fd: int):
        self.fd = fd
        self.lost_bytes = 0

    def write(self, text: str) -> int:
        data = text.encode(errors="replace")
        try:
            while data:
                data = data[os.write(self.fd, data):]
        except OSError:
            self.lost_bytes += len(data)
        return len(text)

    def flush(self) -> None:
        pass

    def fileno(self) -> int:
        return self.fd

    def isatty(self) -> bool:
        return False


def child_main(config_json: str, log_path: str | None = None) -> None:
    """Entry of a node process started by the runner (forkserver child or subprocess)."""
    from imuflow.runtime.lifeline import end_after_orphaned, end_with_parent, name_process

    end_with_parent()        # stops (SIGTERM: as on Ctrl-C) if its fork server or runner dies
    end_after_orphaned()     # and is ended if that stop takes longer than ORPHAN_GRACE_S
    if log_path:
        fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        sys.stdout = LogStream(1)
        sys.stderr = LogStream(2)
    config = NodeConfig.from_json(config_json)
    name_process(config.node)   # `top` and `ps -o comm` show the node, not "python"
    profile_dir = os.environ.get("IMUFLOW_PROFILE_DIR")
    if profile_dir:
        code = _profiled(config, Path(profile_dir) / f"{config.node}.{config.incarnation}.prof")
    else:
        code = run_service(config)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _profiled(config: NodeConfig, path: Path) -> int:
    """:func:`run_service` under cProfile, the statistics written to ``path``
    (``IMUFLOW_PROFILE_DIR``; read them with ``python -m pstats``). The clock is the main
    thread's CPU time (the stage's own work, decoding and accounting; not Zenoh's threads, nor
    the time it waits or is preempted: a wall clock blames whatever a busy machine interrupts)."""
    import cProfile

    prof = cProfile.Profile(time.thread_time)
    try:
        return prof.runcall(run_service, config)
    finally:
        path.parent.mkdir(parents=True, exist_ok=True)
        prof.dump_stats(str(path))


if __name__ == "__main__":  # python -m imuflow.runtime.node '<config json>'
    child_main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)

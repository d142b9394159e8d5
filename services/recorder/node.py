"""Recorder: the received bytes of every wired topic into one MCAP file; with ``foxglove``
also each topic in Foxglove schemas and the nodes' status log (imuflow/io/foxglove_out.py)."""

from collections import deque
from pathlib import Path

from imuflow.errors import UserInputError
from imuflow.io.foxglove_out import FoxgloveTopics, StatusLog
from imuflow.io.mcap_io import McapRecorder
from imuflow.runtime import transport
from imuflow.v1 import status_pb2


class Recorder:
    def __init__(self, node):
        self.node = node
        p = node.params
        path = Path(p["path"])
        if node.config.incarnation:
            # a restarted recorder must not overwrite what its earlier run recorded
            path = path.with_name(f"{path.stem}.restart{node.config.incarnation}{path.suffix}")
            node.warn(f"restarted: recording goes on in {path} (the earlier file is kept)")
        self.path = path
        self.rec = McapRecorder(path, p["rotate_mb"], p["rotate_s"])
        self.keys = {name: spec["key"] for name, spec in node.config.inputs.items()}
        self.schemas = {name: spec["schema"] for name, spec in node.config.inputs.items()}
        node.info["path"] = str(path)
        self._said = False
        self.fox = None
        if p["foxglove"]:
            self.fox = FoxgloveTopics({n: (self.keys[n], self.schemas[n]) for n in self.keys})
            self.status_log, self.logs = StatusLog(), deque()
            self.statuses = node.session.declare_subscriber(
                transport.status_key(node.pipeline), self.on_status)
        self._check()

    def on_status(self, sample):       # a Zenoh thread: written by the main thread
        status = status_pb2.NodeStatus.FromString(sample.payload.to_bytes())
        self.logs.extend(self.fox.log(self.status_log.update(status)))

    def on_message(self, name, msg):
        h = msg.header
        ok = self.rec.write(self.keys[name], self.schemas[name], msg.raw,
                            publish_time_ns=h.publish_time_ns, sequence=h.seq)
        if self.fox is not None:
            ok &= self._write_fox(self.fox.convert(name, msg))
        if not ok:
            self._check()

    def _write_fox(self, outs: list) -> bool:
        outs = outs + [self.logs.popleft() for _ in range(len(self.logs))]
        return all([self.rec.write_foreign(o.topic, o.schema, o.data, o.log_time_ns) for o in outs])

    def _check(self) -> None:
        """Say once that the recording failed; the counter follows every lost message."""
        if self.rec.error is None:
            return
        self.node.counters["messages_not_recorded"] = self.rec.lost
        if not self._said:
            self._said = True
            self.node.warn(f"recording to {self.path} failed: {_why(self.rec.error)}; "
                           f"the file holds the {self.rec.messages} messages before it (readable up "
                           "to its last complete chunk), later ones are counted as not recorded; "
                           "the rest of the pipeline goes on")

    def on_end(self):
        if self.fox is not None:
            self.statuses.undeclare()
            self._write_fox([])
        self.rec.close()
        self._check()
        files = ", ".join(map(str, self.rec.files))
        self.node.info["summary"] = f"recorded {self.rec.messages} messages to {files}"
        if self.rec.error is not None:
            raise UserInputError(f"recording to {self.path} failed ({_why(self.rec.error)}): "
                                 f"{self.rec.messages} messages recorded, {self.rec.lost} not")


def _why(error: OSError) -> str:
    return error.strerror or str(error)

"""Foxglove bridge: decode each wired topic, convert it to Foxglove schemas
(imuflow/io/foxglove_out.py) and serve it on the foxglove-sdk WebSocket server, with the
pipeline's node statuses as the /log topic."""

import time

from imuflow.errors import UserInputError
from imuflow.io.foxglove_out import FoxgloveTopics, LiveServer, StatusLog
from imuflow.runtime import transport
from imuflow.v1 import status_pb2


class FoxgloveBridge:
    def __init__(self, node):
        self.node = node
        p = node.params
        self.topics = FoxgloveTopics({name: (spec["key"], spec["schema"])
                                      for name, spec in node.config.inputs.items()})
        try:
            self.server = LiveServer(self.topics.topics(), port=p["port"],
                                     name=f"imuflow {node.pipeline}")
        except RuntimeError as e:  # FoxgloveError: the port is taken, or not ours to bind
            raise UserInputError(f"param port: cannot serve on 127.0.0.1:{p['port']} ({e}); "
                                 "choose another port, or 0 for a free one") from None
        node.info["url"] = self.server.url
        node.note(f"Foxglove: open connection {self.server.url} "
                  f"({len(self.topics.topics())} topics)")
        self.status_log = StatusLog()
        self.statuses = node.session.declare_subscriber(
            transport.status_key(node.pipeline), self.on_status)
        self._wait_for_client(p["wait_for_client_s"])

    def _wait_for_client(self, limit_s: float) -> None:
        if limit_s <= 0:
            return
        self.node.waiting_for = "a Foxglove client"
        deadline = time.monotonic() + limit_s
        while not self.server.subscribed() and time.monotonic() < deadline:
            time.sleep(0.05)
        self.node.waiting_for = ""
        if not self.server.subscribed():
            self.node.warn(f"no Foxglove client subscribed within {limit_s:g} s; serving anyway")

    def on_status(self, sample):
        try:
            status = status_pb2.NodeStatus.FromString(sample.payload.to_bytes())
        except Exception:          # not a status: nothing to show
            return
        self.server.send(self.topics.log(self.status_log.update(status)))

    def on_message(self, name, msg):
        out = self.topics.convert(name, msg)
        self.server.send(out)
        self.node.count("foxglove_messages", len(out))

    def on_end(self):
        time.sleep(self.node.params["linger_s"])
        self.statuses.undeclare()
        self.server.close()

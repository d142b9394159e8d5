"""MCAP replay service: the replay stage (imuflow/stages/source_mcap.py); imuflow recordings
passed on as recorded, ROS 2 Imu/NavSatFix converted and batched; pause, resume and step
taken on the node's ``play`` control key."""

import json

from imuflow.msg import gnss as gnss_msg
from imuflow.msg import imu as imu_msg
from imuflow.msg import mag as mag_msg
from imuflow.msg.codec import Message
from imuflow.runtime import transport
from imuflow.stages.source_mcap import McapReplay

COMMANDS = ("pause", "resume", "toggle", "step", "state")


class McapSource:
    def __init__(self, node):
        self.node = node
        self.stage = McapReplay.from_params(node.params, report=node)
        for line in self.stage.plan_text():
            node.log.info(line)
        self.republishers = {}
        self.control = node.session.declare_queryable(
            transport.control_key(node.pipeline, node.id, "play"), self.on_control)

    def on_control(self, query):
        """``pause``, ``resume``, ``toggle``, ``step [N]`` or ``state``: answers the state."""
        words = (query.payload.to_string() if query.payload else "state").split()
        cmd = words[0] if words else "state"
        if cmd == "step":
            self.stage.step(int(words[1]) if len(words) > 1 and words[1].isdigit() else 1)
        elif cmd in COMMANDS and cmd != "state":
            getattr(self.stage, cmd)()
        answer = dict(self.stage.state(), ok=cmd in COMMANDS,
                      accepted=" | ".join(COMMANDS) if cmd not in COMMANDS else "")
        query.reply(query.key_expr, json.dumps(answer))

    def run(self):
        node = self.node
        for b in self.stage.batches():
            for output, value in b.outputs.items():
                if output == "republish":
                    self.republish(*value)
                elif output == "clock":
                    node.send("clock", None, {"time_ns": value[0], "paused": value[1],
                                              "speed": float(node.params["speed"])})
                elif isinstance(value, Message):
                    node.forward(output, value)
                elif output == "gnss":
                    fields, arrays = gnss_msg.message_parts(value)
                    node.send(output, arrays, fields)
                elif output == "mag":
                    fields, arrays = mag_msg.message_parts(value)
                    node.send(output, arrays, fields)
                else:
                    fields, arrays = imu_msg.message_parts(value)
                    node.send(output, arrays, fields)
            if node.stopping:
                self.stage.stop()
        self.stage.finish()
        c = node.counters
        node.info["summary"] = (f"replayed {c['messages_out']} messages ({c['samples_out']} "
                                f"samples) from {node.params['path']}")

    def republish(self, key, data):
        """A recorded imuflow message back on its recorded key (or its remap)."""
        import zenoh

        pub = self.republishers.get(key)
        if pub is None:
            pub = self.republishers[key] = self.node.session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK)
        pub.put(data)

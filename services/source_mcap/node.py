"""MCAP replay service: the replay stage (imuflow/stages/source_mcap.py); imuflow recordings
passed on as recorded, ROS 2 Imu/NavSatFix converted and batched."""

from imuflow.msg import gnss as gnss_msg
from imuflow.msg import imu as imu_msg
from imuflow.msg import mag as mag_msg
from imuflow.msg.codec import Message
from imuflow.stages.source_mcap import McapReplay


class McapSource:
    def __init__(self, node):
        self.node = node
        self.stage = McapReplay.from_params(node.params, report=node)
        for line in self.stage.plan_text():
            node.log.info(line)
        self.republishers = {}

    def run(self):
        node = self.node
        for b in self.stage.batches():
            for output, value in b.outputs.items():
                if output == "republish":
                    self.republish(*value)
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

    def republish(self, topic, data):
        """A recorded imuflow message back on its recorded key."""
        import zenoh

        pub = self.republishers.get(topic)
        if pub is None:
            pub = self.republishers[topic] = self.node.session.declare_publisher(
                topic, congestion_control=zenoh.CongestionControl.BLOCK)
        pub.put(data)

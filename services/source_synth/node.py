"""Synthetic IMU source service: a static sensor with white noise (imuflow/stages/source_synth.py),
for exercising the runtime."""

from imuflow.msg import imu as imu_msg
from imuflow.stages.source_synth import SynthSource as Stage


class SynthSource:
    def __init__(self, node):
        self.node = node
        self.stage = Stage.from_params(node.params, report=node)

    def run(self):
        for b in self.stage.batches():
            fields, arrays = imu_msg.message_parts(b.outputs["imu"])
            self.node.send("imu", arrays, fields)
            if self.node.stopping:
                self.stage.stop()
        self.stage.finish()

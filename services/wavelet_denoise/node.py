"""Wavelet de-noising service: IMU batches through the de-noising stage
(imuflow/stages/denoise.py), at true sample times."""

import time

from imuflow.msg import imu as imu_msg
from imuflow.stages.denoise import Denoise

from .views import DenoiseViews


class WaveletDenoise:
    def __init__(self, node):
        self.node = node
        self.stage = Denoise.from_params(node.params, report=node)
        self.views = DenoiseViews(node)

    def on_message(self, name, msg):
        t0 = time.perf_counter()
        self.send(self.stage.process(imu_msg.samples_from_message(msg)))
        self.node.processing_time(time.perf_counter() - t0)

    def send(self, out):
        if out is not None and len(out):
            fields, arrays = imu_msg.message_parts(out)
            self.node.send("imu", arrays, fields)
            self.views.draw(out, self.stage.removed)

    def on_end(self):
        self.send(self.stage.finish())

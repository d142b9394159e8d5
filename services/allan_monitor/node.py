"""Allan monitor service: the Allan monitor stage (imuflow/stages/allan_monitor.py) on IMU
batches; publishes the noise model (the prior first, when one is given)."""

import time

from imuflow.msg import imu as imu_msg
from imuflow.msg.allan import model_fields
from imuflow.stages.allan_monitor import AllanMonitor

from .views import AllanViews


class AllanMonitorNode:
    def __init__(self, node):
        self.node = node
        self.stage = AllanMonitor.from_params(node.params, report=node)
        # behind while batches wait: then the fits keep to max_fit_share of the wall time
        self.stage.behind = lambda: node.inputs_pending() > 0
        self.views = AllanViews(node)
        self.publish(self.stage.start())   # before any IMU: the fusion waits for a model

    def on_message(self, name, msg):
        t0 = time.perf_counter()
        drawn = self.stage.result
        self.publish(self.stage.process(imu_msg.samples_from_message(msg)))
        if self.stage.result is not drawn:
            self.views.draw(self.stage.result)
        self.node.processing_time(time.perf_counter() - t0)

    def publish(self, model):
        if model is not None:
            self.node.send("model", None, model_fields(model, model["origin"]))

    def on_end(self):
        self.publish(self.stage.finish())
        if self.stage.result is not None:
            self.views.draw(self.stage.result)

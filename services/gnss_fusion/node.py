"""GNSS/INS fusion service: the fusion stage (imuflow/stages/fusion.py) fed with IMU batches,
GNSS fixes, Allan models, the magnetometer and the autopilot's attitude; publishes navigation
rows."""

import time

from imuflow.msg import allan as allan_msg
from imuflow.msg import gnss as gnss_msg
from imuflow.msg import imu as imu_msg
from imuflow.msg import mag as mag_msg
from imuflow.msg import nav as nav_msg
from imuflow.stages.fusion import Fusion

from .views import FusionViews

DECODE = {"imu": imu_msg.samples_from_message, "gnss": gnss_msg.fixes_from_message,
          "noise": lambda msg: allan_msg.model_dict(msg.fields),
          "mag": mag_msg.samples_from_message,
          "attitude": lambda msg: nav_msg.solution_from_arrays(msg.arrays)}


class GnssFusion:
    def __init__(self, node):
        self.node = node
        # the node tells the stage which inputs are wired and how far each is complete
        self.stage = Fusion.from_params(node.params, report=node, streams=node)
        self.views = FusionViews(node)

    def on_message(self, name, msg):
        t0 = time.perf_counter()
        value = DECODE[name](msg)
        self.send(self.stage.process(value, name))
        if name == "gnss":
            self.views.fixes(value)
        self.node.processing_time(time.perf_counter() - t0)

    def send(self, out):
        if out is None:
            return
        self.node.send("nav", nav_msg.nav_arrays(out.solution, out.std, out.flags),
                       nav_msg.nav_fields(out.solution, "estimate"))
        self.views.draw(out)

    def on_end(self):
        self.send(self.stage.finish())
        self.views.finish()

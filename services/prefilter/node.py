"""Prefilter service: IMU batches through the prefilter stage (imuflow/stages/prefilter.py);
with ``notch_mode: dynamic`` its notches follow the ``peaks`` or ``rotor`` input."""

from imuflow.msg import vibration as vibration_msg
from imuflow.runtime.adapters import ImuFilterService
from imuflow.stages.prefilter import Prefilter as Stage

from .views import PrefilterViews

DECODE = {"peaks": vibration_msg.lines_from_message, "rotor": vibration_msg.rotor_from_message}


class Prefilter(ImuFilterService):
    STAGE = Stage
    VIEWS = PrefilterViews

    def on_message(self, name, msg):
        if name == "imu":
            return super().on_message(name, msg)
        self.stage.process(DECODE[name](msg), name)

"""Decimate service: sensor-rate IMU batches through the decimate stage
(imuflow/stages/decimate.py), out at the output rate."""

from imuflow.runtime.adapters import ImuFilterService
from imuflow.stages.decimate import Decimate as Stage

from .views import DecimateViews


class Decimate(ImuFilterService):
    STAGE = Stage
    VIEWS = DecimateViews

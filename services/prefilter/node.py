"""Prefilter service: IMU batches through the prefilter stage (imuflow/stages/prefilter.py)."""

from imuflow.runtime.adapters import ImuFilterService
from imuflow.stages.prefilter import Prefilter as Stage

from .views import PrefilterViews


class Prefilter(ImuFilterService):
    STAGE = Stage
    VIEWS = PrefilterViews

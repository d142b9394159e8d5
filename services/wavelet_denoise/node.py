"""Wavelet de-noising service: IMU batches through the de-noising stage
(imuflow/stages/denoise.py), at true sample times."""

from imuflow.runtime.adapters import ImuFilterService
from imuflow.stages.denoise import Denoise

from .views import DenoiseViews


class WaveletDenoise(ImuFilterService):
    STAGE = Denoise
    VIEWS = DenoiseViews

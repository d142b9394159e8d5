"""Spectrum service: the live spectrum stage (imuflow/stages/spectrum.py) on an IMU stream.

It reports in its status ``info`` (also in the run summary) ``band_edge_hz`` (JSON
``{axis: Hz or null}``) and ``peaks`` (JSON ``{axis: [[f_hz, amplitude], ...]}``, strongest
first, amplitude of the equivalent sinusoid in rad/s or m/s^2), and the counters
``spectrum_resets`` and ``repaired_samples``. It publishes nothing: there is no ``Spectrum``
schema yet, so the prefilter cannot follow the peaks live (its ``notch_hz`` is fixed); put what
this service reports into ``notch_hz`` or ``passband_hz``. Rerun views: :mod:`.views`.
"""

import time

from imuflow.msg import imu as imu_msg
from imuflow.stages.spectrum import Spectrum as Stage

from .views import SpectrumViews


class Spectrum:
    def __init__(self, node):
        self.node = node
        self.stage = Stage.from_params(node.params, report=node)
        self.views = SpectrumViews(node)

    def on_message(self, name, msg):
        t0 = time.perf_counter()
        if len(msg):
            self.views.draw(self.stage.process(imu_msg.samples_from_message(msg)))
        self.node.processing_time(time.perf_counter() - t0)

    def on_end(self):
        self.views.draw(self.stage.finish())
        self.views.flush()

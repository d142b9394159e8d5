"""Spectrum service: the live spectrum stage (imuflow/stages/spectrum.py) on an IMU stream.

It reports in its status ``info`` (also in the run summary) ``band_edge_hz`` (JSON
``{axis: Hz or null}``) and ``peaks`` (JSON ``{axis: [[f_hz, amplitude], ...]}``, strongest
first, amplitude of the equivalent sinusoid in rad/s or m/s^2), and the counters
``spectrum_resets`` and ``repaired_samples``; the vibration metrics: ``vibration_m_s2`` (JSON
``{x, y, z}``: ArduPilot's level per accelerometer axis), ``dominant_lines`` (JSON ``{gyro,
accel}``: each one's strongest line, ``{channel, f_hz, amplitude}`` or null) and the counter
``accel_clipping``. Each report's lines are also published on
``peaks`` (``SpectrumPeaks``: a row per line with its axis, frequency and amplitude), which the
prefilter's dynamic notches follow (``notch_mode: dynamic``). Rerun views: :mod:`.views`.
"""

import time

from imuflow.msg import imu as imu_msg
from imuflow.msg import vibration as vibration_msg
from imuflow.stages.spectrum import Spectrum as Stage

from .views import SpectrumViews


class Spectrum:
    def __init__(self, node):
        self.node = node
        self.stage = Stage.from_params(node.params, report=node)
        self.views = SpectrumViews(node)
        self.sensor_id = ""

    def on_message(self, name, msg):
        t0 = time.perf_counter()
        if len(msg):
            samples = imu_msg.samples_from_message(msg)
            self.sensor_id = samples.sensor_id
            self.send(self.stage.process(samples))
        self.node.processing_time(time.perf_counter() - t0)

    def send(self, update):
        for report in update.reports:
            fields, arrays = vibration_msg.lines_parts(report.lines(), self.sensor_id)
            self.node.send("peaks", arrays, fields)
        self.views.draw(update)

    def on_end(self):
        self.send(self.stage.finish())
        self.views.flush()

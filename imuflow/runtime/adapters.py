"""Service adapters shared by built-in services: the node side of a stage, for the stages
whose shape repeats (an IMU stream in, an IMU stream out).

A service folder's ``node.py`` names its stage and its views and inherits the rest::

    class Prefilter(ImuFilterService):
        STAGE = stages.Prefilter
        VIEWS = PrefilterViews
"""

from __future__ import annotations

import time

from imuflow.msg import imu as imu_msg


class ImuFilterService:
    """Decode each ImuBatch, let the stage process it, encode and send what it outputs on
    ``imu``, draw it (``VIEWS(node).draw(stage, out)``); at the end send what ``finish``
    returns. The stage reports to the node (counters, info, warnings)."""

    STAGE = None
    VIEWS = None

    def __init__(self, node):
        self.node = node
        self.stage = self.STAGE.from_params(node.params, report=node)
        self.views = self.VIEWS(node)

    def on_message(self, name, msg):
        t0 = time.perf_counter()
        self.send(self.stage.process(imu_msg.samples_from_message(msg)))
        self.node.processing_time(time.perf_counter() - t0)

    def send(self, out):
        if out is not None and len(out):
            fields, arrays = imu_msg.message_parts(out)
            self.node.send("imu", arrays, fields)
        self.views.draw(self.stage, out)

    def on_end(self):
        self.send(self.stage.finish())


class EveryNthBatch:
    """Views that plot an IMU service's output every ``log_every``-th non-empty batch
    (0: never); a subclass's ``draw`` calls :meth:`plot`."""

    def __init__(self, node):
        self.node = node
        self.every = node.params["log_every"]
        self.batches = 0

    def plot(self, out) -> None:
        if out is None or not len(out):
            return
        self.batches += 1
        if self.every and self.batches % self.every == 0:
            self.node.plot_imu(out)

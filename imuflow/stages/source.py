"""What the source stages share: the batches they yield, a stop, and pacing against the wall
clock.

A source stage's ``batches()`` yields :class:`SourceBatch` es (outputs by name, and the sensor
time up to which every output is complete where the source knows it); ``stop()`` ends it at
its next step; ``finish()`` puts its summary in the report. The service around it only
encodes and sends. Output values are library values: IMU :class:`~imuflow.imu.ImuSamples`,
GNSS a fix table (:mod:`imuflow.msg.gnss`) with ``sensor_id`` and ``fallback`` beside the
columns, magnetometer :class:`~imuflow.imu.MagSamples`, truth (and a ULog's EKF2 reference) a
:class:`~imuflow.ins.strapdown.NavSolution`, a MAVLink reference the decoder's batch dict, a
recorded imuflow message a :class:`imuflow.msg.codec.Message`.

The sources: :mod:`~imuflow.stages.source_sim` (the flight simulator),
:mod:`~imuflow.stages.source_mavlink` (a live link or a ``.tlog`` / DataFlash ``.bin``),
:mod:`~imuflow.stages.source_mcap` (imuflow recordings and ROS 2 bags, as ``ros2 bag play``),
:mod:`~imuflow.stages.source_ulog` (PX4 ULog flight logs),
:mod:`~imuflow.stages.source_synth` (a static IMU with white noise).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

__all__ = ["SourceBatch", "Source", "Pacer"]


@dataclass
class SourceBatch:
    """Outputs of a source for one step; ``watermark_ns``: every output is complete up to
    this sensor time (0: the source cannot say)."""

    outputs: dict = field(default_factory=dict)
    watermark_ns: int = 0


class Source:
    """Base of the source stages: :meth:`stop` ends :meth:`batches` at its next step."""

    OUTPUTS: tuple = ()
    stopping = False

    def stop(self) -> None:
        self.stopping = True

    def batches(self):
        raise NotImplementedError

    def finish(self) -> None:
        """End of the run: the summary to the report."""


class Pacer:
    """Paces a replay against the wall clock: ``speed`` 1 is real time, 2 twice as fast, 0 as
    fast as the consumer takes it."""

    def __init__(self, speed: float, clock=time.monotonic, sleep=time.sleep):
        self.speed = float(speed)
        self.clock, self.sleep = clock, sleep
        self._wall0 = clock()
        self._t0: int | None = None

    def wait_until(self, t_ns: int, start_ns: int | None = None) -> None:
        """Sleep until sensor time ``t_ns`` is due. The first call sets the sensor time that
        corresponds to the start: ``start_ns``, or ``t_ns`` itself."""
        delay = self.delay(t_ns, start_ns)
        if delay > 0:
            self.sleep(delay)

    def delay(self, t_ns: int, start_ns: int | None = None) -> float:
        """Seconds until sensor time ``t_ns`` is due (<= 0: due now); the first call sets
        the start as :meth:`wait_until`."""
        if self.speed <= 0:
            return 0.0
        if self._t0 is None:
            self._t0 = int(t_ns if start_ns is None else start_ns)
        return self._wall0 + (int(t_ns) - self._t0) / 1e9 / self.speed - self.clock()

    def now_ns(self) -> int | None:
        """The sensor time due now (None before the start, or at speed 0)."""
        if self._t0 is None or self.speed <= 0:
            return None
        return int(self._t0 + (self.clock() - self._wall0) * self.speed * 1e9)

    def anchor(self, t_ns: int) -> None:
        """Make sensor time ``t_ns`` due now (after a pause, or steps taken unpaced)."""
        self._t0 = int(t_ns)
        self._wall0 = self.clock()

"""The stream handling shared by the IMU stages that delay or re-block samples (prefilter,
de-noiser): one per-stream filter rebuilt when the nominal rate changes, restarted at a gap
in sensor time, output at true sample times, arrival times carried over.

Such a stage emits samples later than it takes them, and maybe in other batch sizes. The
arrival time of each sample rides with it through the filter (a tag of
:class:`~imuflow.dsp.timing.TimedStream`), so that end-to-end latency stays measurable
downstream: each output sample has the arrival time of the input sample it corresponds to.
"""

from __future__ import annotations

import numpy as np

from imuflow.dsp.timing import TimedStream
from imuflow.imu import ImuSamples
from imuflow.stages.base import Report


class RetimedImuStage:
    """Base of a six-channel IMU stage around :class:`~imuflow.dsp.timing.TimedStream`.

    Subclasses provide ``_build(rate_hz) -> filter`` (the object TimedStream wraps),
    ``_stream_rate(samples)`` (the rate to run at, or None: no gap check), the counter and
    text of a restart at a break in sensor time (``RESET_COUNTER``, ``RESET_TEXT``) and what a
    change of rate does (``RATE_CHANGE_TEXT``). On a change of rate the old filter's remaining
    samples come first in the batch returned.
    """

    RESET_COUNTER = "resets"
    RESET_TEXT = "state reset"
    RATE_CHANGE_TEXT = "flushed and reset"

    def __init__(self, report=None):
        self.report = report if report is not None else Report()
        self.rate: float | None = None
        self.stream: TimedStream | None = None
        self.filter = None
        self._like: ImuSamples | None = None          # the stream's fields, for the output

    # -- subclass hooks -------------------------------------------------------------------
    DROP_BEFORE_START = False
    """Drop the output samples timed before the first input of their segment (TimedStream)."""

    def _build(self, rate_hz):
        raise NotImplementedError

    def _stream_rate(self, samples: ImuSamples):
        return samples.rate_hz or None

    def _on_rate_change(self, old, new) -> ImuSamples | None:
        """The stream changed rate: flush what the old filter holds (returned)."""
        self.report.warn(f"sample rate changed {_hz(old)} -> {_hz(new)} Hz: {self.RATE_CHANGE_TEXT}")
        return self.flush()

    # -- the stream -----------------------------------------------------------------------
    def process(self, samples: ImuSamples) -> ImuSamples:
        """Filter one batch; returns the samples emitted now (maybe none), at true times."""
        rate = self._stream_rate(samples)
        head = None
        if self.stream is None or rate != self.rate:
            if self.stream is not None:
                head = self._on_rate_change(self.rate, rate)
            self.filter = self._build(rate)
            self.stream = TimedStream(self.filter, rate, drop_before_start=self.DROP_BEFORE_START)
            self.rate = rate
        self._like = samples
        n = len(samples)
        a = samples.arrival_ns
        breaks, dropped = self.stream.n_breaks, self.stream.n_dropped
        t, y, arrival = self.stream.process(samples.t_ns, samples.x,
                                            a if a is not None else np.zeros(n, np.int64))
        if self.stream.n_breaks != breaks:
            self.report.count(self.RESET_COUNTER, self.stream.n_breaks - breaks)
            b = self.stream.last_break
            self.report.warn(f"{self.RESET_TEXT} at a {b['reason']} in sensor time "
                             f"(t={b['t_ns'] / 1e9:.3f} s)", t_ns=b["t_ns"])
        self._count_dropped(dropped)
        out = self._emit(t, y, arrival)
        return out if head is None or not len(head) else _join(head, out)

    def _count_dropped(self, before: int) -> None:
        if self.stream.n_dropped != before:
            self.report.count("dropped_before_start", self.stream.n_dropped - before)

    def _emit(self, t, y, a) -> ImuSamples:
        # a batch mixing samples with and without an arrival time states no latency
        return self._like.with_samples(t, y, arrival_ns=a if a.all() else None)

    def flush(self) -> ImuSamples | None:
        """End of the stream (or of a rate): what the filter still holds, with its times."""
        if self.stream is None:
            return None
        dropped = self.stream.n_dropped
        t, y, a = self.stream.flush(tags=True)
        self._count_dropped(dropped)
        return self._emit(t, y.reshape(-1, 6), a)

    def finish(self) -> ImuSamples | None:
        """End of stream: see :meth:`flush`; the summary goes to the report."""
        out = self.flush()
        self.report.counters["repaired_samples"] = int(getattr(self.filter, "n_replaced", 0))
        return out


def _hz(rate) -> str:
    return "unknown" if rate is None else f"{rate:g}"


def _join(a: ImuSamples, b: ImuSamples) -> ImuSamples:
    if not len(b):
        return a
    arrival = None if a.arrival_ns is None or b.arrival_ns is None else \
        np.concatenate([a.arrival_ns, b.arrival_ns])
    return b.with_samples(np.concatenate([a.t_ns, b.t_ns]), np.concatenate([a.x, b.x]),
                          arrival_ns=arrival)

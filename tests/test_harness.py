"""The in-process harness (imuflow/stages/harness.py): scripted inputs end after their last
batch, outputs and counters are captured, a built stage keeps its own report."""

import numpy as np

from imuflow.imu import ImuSamples
from imuflow.stages import Prefilter, Report, harness
from imuflow.stages.harness import COMPLETE, Streams


class Recorder:
    """A two-input stage that notes what the streams said at each batch."""

    INPUTS = ("a", "b")
    OUTPUTS = ("out",)

    def __init__(self, streams, report=None):
        self.streams, self.report, self.seen = streams, report or Report(), []

    @classmethod
    def from_params(cls, params=None, report=None, streams=None):
        return cls(streams, report)

    def process(self, batch, input):
        self.seen.append((input, self.streams.input_ended("a"), self.streams.watermark("a"),
                          self.streams.wired("b")))
        return [batch]

    def finish(self):
        return None


def test_each_input_ends_right_after_its_last_batch():
    run = harness.run(Recorder, [("a", 1), ("b", 2), ("a", 3), ("b", 4)])
    assert run.stage.seen == [("a", False, 0, True), ("b", False, 0, True), ("a", False, 0, True),
                              ("b", True, COMPLETE, True)]
    assert run.outputs["out"] == [[1], [2], [3], [4]]
    assert run.report.counters["batches_in"] == 4


def test_streams_advance_and_end():
    s = Streams({"gnss"})
    assert s.wired("gnss") and not s.wired("noise") and s.watermark("gnss") == 0
    s.advance("gnss", 5)
    s.advance("gnss", 3)
    assert s.watermark("gnss") == 5
    s.end("gnss")
    assert s.input_ended("gnss") and s.watermark("gnss") == COMPLETE


def test_a_built_stage_keeps_its_report_and_empty_outputs_are_not_kept():
    report = Report()
    stage = Prefilter.from_params(report=report)
    run = harness.StageRun(stage)
    t = np.arange(500, dtype=np.int64) * 10_000_000
    assert run.feed("imu", ImuSamples(t, np.zeros((500, 3)), np.zeros((500, 3)), rate_hz=100.0)) is not None
    run.finish()                                  # a FIR flush emits nothing
    assert run.report is report and len(run.outputs["imu"]) == 1
    # out: all but the first (N-1)/2, timed before the start and dropped
    dropped = report.counters["dropped_before_start"]
    assert dropped > 0 and report.counters["samples_in"] == 500
    assert report.counters["samples_out"] == 500 - dropped

"""Running stages in-process, as a pipeline node would, without Zenoh or Rerun.

What dora's ``MockNode`` is to a dora node: scripted inputs, captured outputs, the report of
counters and warnings. The CLI verbs (``imuflow filter``, ``denoise``), the experiment, the
benchmarks and the unit tests drive stages through it, so they run exactly what a service
runs::

    from imuflow.stages import Prefilter, harness
    run = harness.run(Prefilter, [("imu", batch1), ("imu", batch2)], {"passband_hz": 8.0})
    run.outputs["imu"]        # the output batches, in order
    run.report.warnings       # what a user would have been told

An input of a script ends right after its last batch (as an end-of-stream follows a
sender's last message), which a stage that merges inputs (the fusion) sees through
:class:`Streams`.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field

from imuflow.stages.base import Report

__all__ = ["Streams", "StageRun", "run", "run_source"]

COMPLETE = 2 ** 63 - 1
"""Watermark of an input that has ended: complete at every sensor time."""


class Streams:
    """Which inputs of a stage are wired, how far each is complete, which have ended: the
    node's side of :attr:`imuflow.stages.fusion.Fusion.streams`.

    Parameters
    ----------
    wired : names of the inputs that are connected
    """

    def __init__(self, wired=()):
        self._wired = set(wired)
        self._ended: set[str] = set()
        self._watermark: dict[str, int] = {}

    def wired(self, name: str) -> bool:
        return name in self._wired

    def watermark(self, name: str) -> int:
        """Sensor time (ns) up to which ``name`` is complete; 0 if unknown."""
        return COMPLETE if name in self._ended else self._watermark.get(name, 0)

    def input_ended(self, name: str) -> bool:
        return name in self._ended

    def advance(self, name: str, t_ns: int) -> None:
        """``name`` is complete up to sensor time ``t_ns``."""
        self._watermark[name] = max(self._watermark.get(name, 0), int(t_ns))

    def end(self, name: str) -> None:
        self._ended.add(name)


def _build(stage, params, report, streams):
    """A stage object from a stage class and params (an object is used as it is)."""
    if not inspect.isclass(stage):
        return stage
    kw = {"report": report}
    if "streams" in inspect.signature(stage.from_params).parameters:
        kw["streams"] = streams
    return stage.from_params(params, **kw)


def _output_name(stage) -> str:
    outs = getattr(stage, "OUTPUTS", ())
    return outs[0] if outs else "result"


class StageRun:
    """A processing stage driven batch by batch (see the module docstring).

    Parameters
    ----------
    stage : a stage class (built with ``params``, a fresh :class:`Report` and :class:`Streams`)
        or an object already built (its own report and streams are used)
    params : dict, optional
    wired : the inputs that are connected (default: those the script will feed, or the
        stage's first input)

    Attributes
    ----------
    stage, report, streams
    outputs : dict[str, list]
        Values the stage returned, under its output's name (``"result"`` for a stage without
        a published output, e.g. what the evaluation compared).
    final : the value :meth:`finish` returned
    """

    def __init__(self, stage, params=None, wired=None):
        inputs = stage.INPUTS
        streams = Streams(inputs[:1] if wired is None else wired)
        self.stage = _build(stage, params, Report(), streams)
        self.streams = getattr(self.stage, "streams", streams)
        self.report = self.stage.report
        self.name = _output_name(self.stage)
        self.outputs: dict[str, list] = {self.name: []}
        self.final = None
        start = getattr(self.stage, "start", None)
        if start is not None:
            self._keep(start())

    def _keep(self, value):
        if value is None or (hasattr(value, "__len__") and not len(value)):
            return value            # nothing emitted
        self.outputs[self.name].append(value)
        self.report.count("batches_out")
        self.report.count("samples_out", _samples(value))
        return value

    def feed(self, input: str, batch):
        """Hand ``batch`` to input ``input``; returns what the stage output (or None)."""
        self.report.count("batches_in")
        self.report.count("samples_in", _samples(batch))
        if len(self.stage.INPUTS) > 1:
            return self._keep(self.stage.process(batch, input))
        return self._keep(self.stage.process(batch))

    def end(self, input: str) -> None:
        """Input ``input`` has sent its last batch."""
        self.streams.end(input)

    def finish(self):
        self.final = self.stage.finish()
        if self.name != "result":
            self._keep(self.final)
        return self.final


def _samples(value) -> int:
    try:
        return len(value)
    except TypeError:
        return 0


def run(stage, script=(), params=None) -> StageRun:
    """Drive ``stage`` through ``script`` (``(input, batch)`` pairs in order) to its end.

    Every input of the script is wired; each ends right after its last batch. Returns the
    :class:`StageRun` (outputs, report, final value).
    """
    script = list(script)
    names = [name for name, _ in script]
    last = {name: i for i, name in enumerate(names)}
    r = StageRun(stage, params, wired=set(names) or None)
    for i, (name, batch) in enumerate(script):
        r.feed(name, batch)
        if last[name] == i:
            r.end(name)
    r.finish()
    return r


@dataclass
class SourceRun:
    """Everything a source produced, by output, with its report."""

    stage: object
    report: Report
    outputs: dict = field(default_factory=dict)
    watermarks: list = field(default_factory=list)


def run_source(source, params=None) -> SourceRun:
    """Drive a source stage (class or object) to its end, collecting every output."""
    report = Report()
    src = _build(source, params, report, None)
    r = SourceRun(src, src.report, {name: [] for name in src.OUTPUTS})
    for b in src.batches():
        for name, value in b.outputs.items():
            r.outputs.setdefault(name, []).append(value)
        r.watermarks.append(b.watermark_ns)
    src.finish()
    return r

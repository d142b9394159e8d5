"""A PX4 ULog flight log as a source stage, through :mod:`imuflow.io.ulog`: ``imu``/``imu1``/
``imu2``, ``gnss``, ``mag``, ``rotor`` (esc_status), ``reference`` (EKF2's estimate) and
``truth`` (SITL ground truth). ``imu_topic: fastest`` sends the IMU topic with the highest
sample rate (the sensor FIFO's 1-8 kHz where the log has it) at that rate.

The log is read whole when the stage is built (pyulog's way; see the reader's docstring for
memory), then sent in time order across topics in batches of ``batch_s`` of sensor time, each
with a watermark: the file holds nothing more up to that time, so a consumer that merges
inputs (the fusion) can release its IMU exactly when the GNSS up to the same time is in.
Every IMU sample is stamped with the wall clock when its batch is sent (its arrival in the
pipeline), so that latency downstream is the pipeline's, not the age of the log.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from imuflow.imu import ImuSamples, RotorSpeed
from imuflow.io.ulog import IMU_TOPICS, UlogError, check_ulog_file, read_ulog
from imuflow.stages.base import Checked, ParamError, Report, stage_params
from imuflow.stages.source import Pacer, Source, SourceBatch

__all__ = ["UlogSource", "UlogParams"]


@dataclass(frozen=True)
class UlogParams:
    """The ``source_ulog`` service's params (services/source_ulog/service.yaml)."""

    path: str
    speed: float
    imu_topic: str
    batch_s: float


class UlogSource(Checked, Source):
    """A PX4 ULog as ``imu``/``imu1``/``imu2``, ``gnss``, ``mag``, ``reference`` and ``truth``
    outputs (module docstring).

    Values: :class:`~imuflow.imu.ImuSamples`, a fix table, :class:`~imuflow.imu.MagSamples`
    and :class:`~imuflow.ins.strapdown.NavSolution` (the service sends ``reference`` and
    ``truth`` with those kinds). Every batch carries ``gnss`` when the log has a receiver, an
    empty table when no fix falls in it, so that its watermark reaches the fusion.

    Attributes
    ----------
    log : imuflow.io.ulog.UlogRead
        What was read (topics, counts, warnings; ``describe()``).
    """

    OUTPUTS = ("imu", "imu1", "imu2", "gnss", "mag", "rotor", "reference", "truth")

    def __init__(self, params: UlogParams, report=None):
        self.params = p = params
        self.report = report if report is not None else Report()
        try:
            self.log = read_ulog(p.path, p.imu_topic)
        except UlogError as e:
            raise ParamError("path", str(e)) from None
        log = self.log
        if p.imu_topic not in ("auto", "fastest") and "imu" not in log.imu:
            names = {n for t in IMU_TOPICS for n in t.split("+")}
            have = sorted({t.name for t in log.topics} & names)
            raise ParamError("imu_topic", f"{p.path} has no {p.imu_topic} data; IMU topics in "
                                          f"it: {', '.join(have) or 'none'}; accepted: auto, "
                                          f"fastest, {', '.join(IMU_TOPICS)}")
        self.series = log.outputs()
        if not self.series:
            raise UlogError(f"{p.path}: nothing to send: no IMU, GNSS, magnetometer or "
                            f"navigation data could be read"
                            + (f" ({'; '.join(log.warnings)})" if log.warnings else ""))
        for k, v in log.counters.items():
            self.report.count(f"ulog_{k}", v)
        if not log.complete:
            self.report.count("truncated_files")
        for w in log.warnings:
            self.report.warn(f"{p.path}: {w}")
        for t_ns, text in log.messages:
            self.report.note(f"PX4: {text}", t_ns=t_ns)
        self.report.info["log"] = log.describe()[0]
        for out in self.series:
            self.report.info[f"source_{out}"] = log.source_of[out]
        if log.rates_hz:
            self.report.info["imu_topic_rates_hz"] = ", ".join(
                f"{t} {hz:.1f}" for t, hz in log.rates_hz.items())
        self.sent = {out: 0 for out in self.series}

    @classmethod
    def from_params(cls, params=None, report=None) -> "UlogSource":
        return cls(stage_params(UlogParams, "source_ulog", params), report)

    @classmethod
    def validate(cls, params=None) -> None:
        """What ``imuflow check`` verifies without reading the log: the file is a ULog."""
        p = stage_params(UlogParams, "source_ulog", params)
        try:
            check_ulog_file(p.path)
        except UlogError as e:
            raise ParamError("path", str(e)) from None

    def describe_log(self) -> list[str]:
        """What the log holds and which topic feeds which output (UlogRead.describe)."""
        return self.log.describe()

    def batches(self):
        t_first, t_last = self.log.span_ns
        step = int(round(self.params.batch_s * 1e9))
        edges = np.arange(t_first, t_last + step + 1, step, dtype=np.int64)
        cuts = {out: np.searchsorted(_times(v), edges, side="left")
                for out, v in self.series.items()}
        pacer = Pacer(self.params.speed)
        for k in range(len(edges) - 1):
            if self.stopping:
                break
            out = {}
            for name, value in self.series.items():
                i0, i1 = cuts[name][k], cuts[name][k + 1]
                # the fusion holds IMU for the fixes and, before it aligns, for the field: an
                # empty batch still says (by its watermark) that none is coming
                if i1 > i0 or name in ("gnss", "mag"):
                    out[name] = _rows(value, int(i0), int(i1))
                    self.sent[name] += int(i1 - i0)
            if not any(len(_times(v)) for v in out.values()):
                continue            # nothing in this stretch: the next watermark covers it
            pacer.wait_until(int(edges[k + 1]), start_ns=t_first)
            now = time.time_ns()        # sent now: the replay's arrival, not the log's clock
            for name, value in out.items():
                if isinstance(value, ImuSamples):
                    value.arrival_ns = np.full(len(value), now, dtype=np.int64)
            yield SourceBatch(out, int(edges[k + 1]) - 1)

    def finish(self) -> None:
        log, c = self.log, self.report.counters
        for out, n in self.sent.items():
            c[f"sent_{out}"] = n
        what = ", ".join(f"{out} {n} from {log.source_of[out]}" for out, n in self.sent.items())
        end = "complete" if log.complete else f"cut short at byte {log.stopped_at_byte}"
        self.report.info["summary"] = f"{self.params.path} ({log.system}, {end}): {what}"


def _times(value) -> np.ndarray:
    return value["t_ns"] if isinstance(value, dict) else value.t_ns


def _rows(value, i0: int, i1: int):
    """Rows ``i0:i1`` of an output value (its kind's own type)."""
    s = slice(i0, i1)
    if isinstance(value, RotorSpeed):
        return RotorSpeed(value.t_ns[s], value.f_hz[s], value.source)
    if not isinstance(value, dict):
        return value.take(s)       # ImuSamples, MagSamples, NavSolution
    return {k: (v[s] if isinstance(v, np.ndarray) else v) for k, v in value.items()}

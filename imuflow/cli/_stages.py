"""Shared by ``imuflow filter`` and ``imuflow denoise``: a service's params as command-line
options, and a recording rewritten through that service's stage.

The offline verbs run the very stage objects the services run (:mod:`imuflow.stages`,
driven by :class:`imuflow.stages.harness.StageRun`), and encode their output with the same
adapters (:mod:`imuflow.msg.imu`). So a recording filtered offline holds what the live stage
would have sent: the same resets at gaps and rate changes, the same NaN holding, the same
timestamps.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from imuflow.cli import UserError
from imuflow.stages.base import Report

SKIP_PARAMS = ("log_every", "block_s")   # Rerun pacing and check-only hints: not offline options


def manifest(service: str):
    from imuflow.manifest import builtin_manifest

    return builtin_manifest(service)


def option(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_param_options(parser, m, only=None, skip=SKIP_PARAMS, title=None):
    """One option per manifest param, with its type, default, unit and help."""
    group = parser.add_argument_group(title or f"{m.name} parameters (as the {m.name} service)")
    for p in m.params.values():
        if p.name in skip or (only is not None and p.name not in only):
            continue
        unit = f" [{p.unit}]" if p.unit else ""
        kw = {"dest": p.name, "default": p.default,
              "help": f"{p.help}{unit} (default: {p.default!r})".replace("%", "%%")}
        if p.type == "bool":
            kw["action"] = argparse.BooleanOptionalAction
            kw["help"] = f"{p.help}{unit}"
        elif p.type == "list":
            kw.update(nargs="+", type=float, metavar={"Hz": "HZ"}.get(p.unit, "X"))
        else:
            kw["type"] = {"float": float, "int": int, "str": str}.get(p.type, str)
            if p.choices:
                kw["choices"] = p.choices
            if not p.choices:
                kw["metavar"] = {"Hz": "HZ", "dB": "DB", "s": "S"}.get(
                    p.unit, {"int": "N", "float": "X"}.get(p.type, "NAME"))
        group.add_argument(option(p.name), **kw)
    return group


def params_from_args(args, m, skip=SKIP_PARAMS) -> dict:
    """The service params from the parsed options, checked like ``imuflow check`` does:
    type and range from the manifest, then the stage's own check; UserError names the
    option."""
    from imuflow.manifest import param_checker

    params = m.defaults()
    for p in m.params.values():
        if p.name in skip or not hasattr(args, p.name):
            continue
        value = getattr(args, p.name)
        if p.type == "float" and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        problem = p.check(value)
        if problem:
            raise UserError(f"{option(p.name)}: {problem}")
        params[p.name] = value
    checker = param_checker(m)
    if checker is not None:
        problems = list(checker(params))
        if problems:
            raise UserError("; ".join(f"{option(f)}: {msg}" for f, msg in problems))
    return params


def first_rate(reader, topics=None) -> float | None:
    """Nominal rate (Hz) of the first IMU chunk that states one, of ``topics`` (all IMU
    streams if None) of a reader of :mod:`imuflow.io.readers`; None if there is none."""
    from imuflow.errors import UserInputError

    try:
        names = [s.name for s in reader.streams() if s.kind == "imu"
                 and (topics is None or s.name in topics)]
        for _, kind, value in reader.values(names):
            if kind == "imu" and value.rate_hz > 0:
                return float(value.rate_hz)
    except (OSError, UserInputError):
        return None
    return None


def _message_count(path: Path) -> int:
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            s = make_reader(f).get_summary()
        return int(s.statistics.message_count) if s is not None and s.statistics else 0
    except Exception:
        return 0


class PrintingReport(Report):
    """A stage report that also prints each warning at once, prefixed with the topic."""

    def __init__(self, prefix: str):
        super().__init__()
        self.prefix = prefix

    def warn(self, message: str, t_ns=None) -> None:
        super().warn(message, t_ns)
        print(f"imuflow: warning: {self.prefix}{message}", file=sys.stderr)


class _TopicWriter:
    """Writes a stage's output batches on one topic, numbered, at the input's log times."""

    def __init__(self, rec, topic: str):
        self.rec, self.topic = rec, topic
        self.seq = 0
        self.header = None
        self.log_ns = self.pub_ns = 0

    def take(self, msg, log_ns: int, pub_ns: int) -> None:
        self.header, self.log_ns, self.pub_ns = msg.header, log_ns, pub_ns

    def write(self, out) -> None:
        from imuflow.msg import imu as imu_msg
        from imuflow.msg.codec import SCHEMA_VERSION, Header, codec

        if out is None or not len(out):
            return
        h = Header(schema_version=SCHEMA_VERSION, seq=self.seq, node=self.header.node,
                   incarnation=self.header.incarnation, publish_time_ns=self.header.publish_time_ns)
        fields, arrays = imu_msg.message_parts(out)
        self.rec.write(self.topic, "ImuBatch", codec("ImuBatch").encode(h, fields, arrays),
                       log_time_ns=self.log_ns, publish_time_ns=self.pub_ns, sequence=self.seq)
        self.seq += 1


def rewrite(reader, out_path, stage_cls, params: dict, topics=None, quiet: bool = False,
            label: str = ""):
    """Run every IMU stream of ``reader`` (or those in ``topics``) through a stage of
    ``stage_cls`` (one per stream) and write ``out_path``, an imuflow MCAP recording.

    An imuflow recording keeps its topic names: the processed ImuBatch topics replace the
    originals and every other imuflow topic is copied byte for byte. Any other file (a ROS 2
    bag, a flight log, CSV) is written as :func:`imuflow.io.export.export_mcap` writes it,
    its IMU streams processed.

    Returns
    -------
    dict topic -> StageRun (its report: counters, info, warnings), and the number of copied
    messages.
    """
    out_path = Path(out_path)
    if out_path.exists() and out_path.resolve() == reader.path.resolve():
        raise UserError(f"{out_path}: the output must not be the input")
    if reader.format == "mcap" and any(s.source == "ImuBatch" for s in reader.streams()):
        return _rewrite_recording(reader.path, out_path, stage_cls, params, topics, quiet, label)
    return _rewrite_values(reader, out_path, stage_cls, params, topics, quiet, label)


def _new_run(stage_cls, params, topic):
    from imuflow.stages.harness import StageRun

    return StageRun(stage_cls.from_params(params, report=PrintingReport(f"{topic}: ")))


def _rewrite_values(reader, out_path, stage_cls, params, topics, quiet, label):
    """A file that is not an imuflow recording, through the stage (see :func:`rewrite`)."""
    from imuflow.io.export import imuflow_topic, pipeline_name
    from imuflow.io.mcap_io import McapRecorder, ValueWriter
    from imuflow.progress import Progress
    from imuflow.stages.base import ParamError

    imu = [s.name for s in reader.streams() if s.kind == "imu"]
    if topics is not None:
        for t in topics:
            reader.resolve(t, "imu")
        imu = [reader.resolve(t, "imu") for t in topics]
    if not imu:
        raise UserError(f"{reader.path}: no IMU stream to process; {reader.stream_list()}")
    tmp = out_path.with_name(out_path.name + ".part")
    rec = McapRecorder(tmp)
    vw = ValueWriter(rec, node=reader.format)
    pipeline = pipeline_name(reader.path)
    runs: dict = {}
    copied = 0
    bar = Progress(reader.estimate_samples() or 0, "samples", label or stage_cls.__name__,
                   quiet or not reader.estimate_samples())
    try:
        for name, kind, value in reader.values():
            topic = imuflow_topic(name, pipeline)
            if name not in imu:
                vw.write(topic, kind, value)
                copied += 1
                continue
            bar.update(len(value))
            run = runs.get(topic)
            if run is None:
                run = runs[topic] = _new_run(stage_cls, params, topic)
            try:
                out = run.feed("imu", value)
            except ParamError as e:   # e.g. a design infeasible at this stream's rate
                raise UserError(f"{reader.path}: {name}: {e}") from None
            if out is not None and len(out):
                vw.write(topic, "imu", out)
        for topic, run in runs.items():
            out = run.finish()
            if out is not None and len(out):
                vw.write(topic, "imu", out)
        rec.close()
        if not runs:
            raise UserError(f"{reader.path}: the IMU streams hold no sample; "
                            f"{reader.stream_list()}")
    except BaseException:
        rec.close()
        tmp.unlink(missing_ok=True)
        raise
    bar.close()
    os.replace(tmp, out_path)
    return runs, copied


def _rewrite_recording(in_path, out_path, stage_cls, params, topics, quiet, label):
    """An imuflow recording through the stage, other topics byte for byte (:func:`rewrite`)."""
    from imuflow.io.mcap_io import McapRecorder, ReadReport, iter_messages
    from imuflow.msg import imu as imu_msg
    from imuflow.msg.codec import MESSAGE_TYPES, CodecError, codec
    from imuflow.progress import Progress
    from imuflow.stages.base import ParamError

    tmp = out_path.with_name(out_path.name + ".part")
    rec = McapRecorder(tmp)
    report = ReadReport()
    runs: dict = {}
    copied = 0
    skipped: dict[str, str] = {}
    seen: set[str] = set()
    bar = Progress(_message_count(in_path), "messages", label or stage_cls.__name__, quiet)
    try:
        for topic, schema, enc, data, log_ns, pub_ns in iter_messages(in_path, report=report):
            seen.add(topic)
            bar.update(1)
            process = schema == "ImuBatch" and (topics is None or topic in topics)
            if not process:
                if schema in MESSAGE_TYPES and enc == "protobuf":
                    rec.write(topic, schema, data, log_time_ns=log_ns, publish_time_ns=pub_ns)
                    copied += 1
                else:
                    skipped[topic] = schema
                continue
            try:
                msg = codec(schema).decode(data)
            except CodecError as e:
                if topic in runs:
                    runs[topic][0].report.count("decode_errors")
                print(f"imuflow: warning: {topic}: {e}; message skipped", file=sys.stderr)
                continue
            if msg.is_eos:
                continue
            if topic not in runs:
                runs[topic] = (_new_run(stage_cls, params, topic), _TopicWriter(rec, topic))
            run, writer = runs[topic]
            writer.take(msg, log_ns, pub_ns)
            if len(msg):
                try:
                    writer.write(run.feed("imu", imu_msg.samples_from_message(msg)))
                except ParamError as e:   # e.g. a design infeasible at this topic's rate
                    raise UserError(f"{in_path}: {topic}: {e}") from None
        for run, writer in runs.values():
            writer.write(run.finish())
        rec.close()
    except BaseException:
        rec.close()
        tmp.unlink(missing_ok=True)
        raise
    bar.close()
    if not report.complete:
        if not report.messages:
            tmp.unlink(missing_ok=True)
            raise UserError(report.error)
        print(f"imuflow: warning: {report.error}; what was readable is processed",
              file=sys.stderr)
    if topics is not None:
        missing = [t for t in topics if t not in runs]
        if missing:
            tmp.unlink(missing_ok=True)
            raise UserError(f"{in_path}: no ImuBatch topic {', '.join(missing)}; topics: "
                            f"{', '.join(sorted(seen)) or 'none'}")
    if not runs:
        tmp.unlink(missing_ok=True)
        raise UserError(f"{in_path}: no ImuBatch topic to process; topics: "
                        f"{', '.join(sorted(seen)) or 'none'}")
    for topic, schema in skipped.items():
        print(f"imuflow: warning: {topic} ({schema}) is not an imuflow protobuf topic: not "
              f"copied (replay and record it with imuflow first)", file=sys.stderr)
    os.replace(tmp, out_path)
    return {t: run for t, (run, _) in runs.items()}, copied

"""``imuflow allan FILE``: Allan deviation and the five noise terms of an IMU record, and every
SP 1065 deviation with its EDF at chosen cluster times."""

import math
from pathlib import Path

from imuflow.cli import UserError
from imuflow.cli._input import FORMATS_HELP, add_input_options, open_input, print_notes

ALL_MAX_SAMPLES = 4096
"""The largest record ``--taus all`` takes: it has n / 2 cluster times, and the Greenhall EDF
of each costs about 1 ms per axis (12 s for 4096 samples on this machine)."""


def register(sub):
    p = sub.add_parser("allan", help="Allan analysis of a static IMU record (any format imuflow "
                                     "info reads)",
                       description="Streams the record in bounded memory: overlapping Allan "
                                   "deviation on octave cluster times with confidence bounds, "
                                   "and Q, N, B, K, R by weighted non-negative least squares "
                                   "(IEEE 952 slope read-offs beside them). Prints per axis the "
                                   "terms (fit and slope read-off) and the measured deviation "
                                   "beside the fit, in SI and in the units people use; writes "
                                   "JSON, a log-log PNG, a Kalibr imu.yaml and a Rerun recording "
                                   "on request. --taus other than octave, --at and "
                                   "--deviations read the record into memory (fully "
                                   "overlapping). " + FORMATS_HELP)
    p.add_argument("file")
    p.add_argument("--topic", help="the IMU stream: an MCAP or bag topic, a MAVLink stream "
                                   "(imu0, imu1, ...), a ULog output (imu, imu1); default the "
                                   "first IMU stream (imuflow info lists them)")
    p.add_argument("--taus", default="octave", metavar="GRID",
                   help="cluster times: octave (default: 1, 2, 4 ... samples, streamed), decade "
                        "(1, 2, 4, 10, 20, 40 ...), all (every m; records up to "
                        f"{ALL_MAX_SAMPLES:,} samples) or N-per-decade (N log-spaced per decade, "
                        "e.g. 10-per-decade, or just 10)")
    p.add_argument("--at", metavar="TAUS",
                   help="comma-separated cluster times in s (e.g. 1,10,100): print each "
                        "deviation (--deviations, default oadev) with its bounds and EDF there")
    p.add_argument("--deviations", metavar="KINDS",
                   help="comma-separated deviations to print with EDF and bounds: adev, oadev, "
                        "mdev, tdev, hdev, ohdev, totdev (NIST SP 1065), or all (at --at, else on "
                        "the --taus grid)")
    p.add_argument("--json", metavar="OUT", help="write the result (SI, people's units, Kalibr, EKF)")
    p.add_argument("--png", metavar="OUT", help="write a log-log plot")
    p.add_argument("--kalibr", metavar="OUT", help="write a Kalibr imu.yaml")
    p.add_argument("--rrd", metavar="OUT", help="write a Rerun recording of the Allan plot")
    p.add_argument("--paper", action="store_true", help="print the paper's Tables 3 and 4 beside the result")
    p.add_argument("--si", action="store_true", help="table in SI units only")
    p.add_argument("--max-overlap", type=int, default=1024, help="overlap cap of the estimator (power of two)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_input_options(p)
    p.set_defaults(func=main)


def parse_taus(text: str):
    """``--taus``: a named grid or N per decade (N or N-per-decade)."""
    t = text.strip().lower()
    if t in ("octave", "decade", "all"):
        return t
    num = t[:-len("-per-decade")] if t.endswith("-per-decade") else t
    if num.isdigit() and int(num) > 0:
        return int(num)
    raise UserError(f"--taus {text!r}: accepted octave, decade, all, or N-per-decade (N a "
                    f"positive integer, e.g. 10-per-decade)")


def parse_at(text: str):
    """``--at``: positive cluster times, s."""
    try:
        taus = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        taus = []
    if not taus or not all(math.isfinite(v) and v > 0 for v in taus):
        raise UserError(f"--at {text!r}: accepted comma-separated positive cluster times in s, "
                        f"e.g. 1,10,100")
    return taus


def parse_kinds(text: str | None, at) -> list:
    from imuflow.allan.family import FAMILY

    if text is None:
        return ["oadev"] if at else []
    kinds = list(FAMILY) if text.strip().lower() == "all" else \
        [k.strip().lower() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in FAMILY]
    if bad or not kinds:
        raise UserError(f"--deviations {text!r}: accepted {', '.join(FAMILY)} or all")
    return kinds


def main(args):
    import json

    from imuflow.allan import report
    from imuflow.allan.offline import analyse_stream
    from imuflow.errors import UserInputError
    from imuflow.progress import Progress

    grid = parse_taus(args.taus)
    at = parse_at(args.at) if args.at else None
    kinds = parse_kinds(args.deviations, at)
    reader = open_input(args)
    bar = Progress(reader.estimate_samples() or 0, "samples", "allan", args.quiet)
    state = {"done": 0}

    def progress(done):
        bar.update(done - state["done"])
        state["done"] = done

    family = None
    try:
        if grid == "octave" and not kinds:
            result = analyse_stream(reader.imu_chunks(args.topic), progress=progress,
                                    max_overlap=args.max_overlap)
        else:
            result, family = _in_memory(reader, args.topic, grid, at, kinds, progress)
    except UserInputError:
        raise
    except ValueError as e:
        raise UserError(f"{args.file}: {e}") from None
    elapsed = bar.close()
    print_notes(reader)
    print(report.table(result, people=not args.si))
    if family:
        print(report.family_table(family, [a.axis for a in result.axes], people=not args.si))
    if args.paper:
        print()
        print(report.paper_tables(result))
    if args.json:
        d = report.report_dict(result)
        if family:
            d["deviations"] = {k: v.to_dict([a.axis for a in result.axes])
                               for k, v in family.items()}
        Path(args.json).write_text(json.dumps(d, indent=1, allow_nan=False,
                                              default=lambda o: None))
        print(f"wrote {args.json}")
    if args.png:
        report.plot(result, args.png, title=Path(args.file).name)
        print(f"wrote {args.png}")
    if args.kalibr:
        Path(args.kalibr).write_text(report.kalibr_yaml(result))
        print(f"wrote {args.kalibr}")
    if args.rrd:
        write_rrd(result, args.rrd)
        print(f"wrote {args.rrd}")
    print(f"analysed {result.n_samples} samples in {elapsed:.1f} s")
    return 0


def _in_memory(reader, topic, grid, at, kinds, progress):
    """The record read whole: the analysis on ``grid`` (fully overlapping) and the
    deviation family at ``at`` (or on the grid)."""
    import numpy as np

    from imuflow.allan.family import deviation_family
    from imuflow.allan.guards import RecordChecker, estimate_rate
    from imuflow.allan.offline import analyse_arrays

    parts = []
    done = 0
    for t, g, a in reader.imu_chunks(topic):
        parts.append((t, g, a))
        done += len(t)
        progress(done)
    if not parts:
        raise ValueError("the IMU stream holds no sample")
    t = np.concatenate([p[0] for p in parts])
    g = np.concatenate([p[1] for p in parts])
    a = np.concatenate([p[2] for p in parts])
    if grid == "all" and len(t) > ALL_MAX_SAMPLES:
        raise UserError(f"--taus all: {len(t):,} samples give {len(t) // 2:,} cluster times, each "
                        f"with its own EDF: limited to {ALL_MAX_SAMPLES:,} samples; use "
                        f"N-per-decade (e.g. --taus 20-per-decade)")
    fs = estimate_rate(t)
    result = analyse_arrays(t, g, a, fs, taus=grid)
    family = None
    if kinds:
        valid, breaks, data = RecordChecker(fs).process(t, g, a)
        models = [{k: v.value for k, v in ax.terms.items()} for ax in result.axes]
        family = deviation_family(data, fs, kinds, at if at else grid, valid=valid,
                                  breaks=breaks, models=models, confidence=result.confidence)
    return result, family


def write_rrd(result, path):
    import numpy as np
    import rerun as rr

    rec = rr.RecordingStream("imuflow-allan", send_properties=False)
    rec.save(path)
    for ax in result.axes:
        ok = np.isfinite(ax.adev) & (ax.adev > 0)
        lt = np.log10(ax.taus[ok])
        rec.log(f"/allan/{ax.axis}/adev", rr.LineStrips2D([np.column_stack([lt, np.log10(ax.adev[ok])])]))
        band = np.column_stack([np.concatenate([lt, lt[::-1]]),
                                np.log10(np.concatenate([ax.lo[ok], ax.hi[ok][::-1]]))])
        rec.log(f"/allan/{ax.axis}/bounds", rr.LineStrips2D([band], colors=[180, 180, 180]))
        rec.log(f"/allan/{ax.axis}/model", rr.LineStrips2D(
            [np.column_stack([lt, np.log10(np.maximum(ax.model_adev(ax.taus[ok]), 1e-30))])],
            colors=[230, 80, 30]))
    rec.disconnect()

"""``imuflow allan FILE``: Allan deviation and the five noise terms of an IMU record."""

from pathlib import Path

from imuflow.cli import UserError
from imuflow.cli._input import FORMATS_HELP, add_input_options, open_input, print_notes


def register(sub):
    p = sub.add_parser("allan", help="Allan analysis of a static IMU record (MCAP, .tlog, .bin, CSV)",
                       description="Streams the record in bounded memory: overlapping Allan "
                                   "deviation on octave cluster times with confidence bounds, "
                                   "and Q, N, B, K, R by weighted non-negative least squares "
                                   "(IEEE 952 slope read-offs beside them). Prints a table in "
                                   "SI and in the units people use; writes JSON, a log-log PNG, "
                                   "a Kalibr imu.yaml and a Rerun recording on request. "
                                   + FORMATS_HELP)
    p.add_argument("file")
    p.add_argument("--topic", help="the IMU stream: an MCAP or bag topic, a MAVLink stream "
                                   "(imu0, imu1, ...), a ULog output (imu, imu1); default the "
                                   "first IMU stream (imuflow info lists them)")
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


def main(args):
    import json

    from imuflow.allan import report
    from imuflow.allan.offline import analyse_stream
    from imuflow.errors import UserInputError
    from imuflow.progress import Progress

    reader = open_input(args)
    bar = Progress(reader.estimate_samples() or 0, "samples", "allan", args.quiet)
    state = {"done": 0}

    def progress(done):
        bar.update(done - state["done"])
        state["done"] = done

    try:
        result = analyse_stream(reader.imu_chunks(args.topic), progress=progress,
                                max_overlap=args.max_overlap)
    except UserInputError:
        raise
    except ValueError as e:
        raise UserError(f"{args.file}: {e}") from None
    elapsed = bar.close()
    print_notes(reader)
    print(report.table(result, people=not args.si))
    if args.paper:
        print()
        print(report.paper_tables(result))
    if args.json:
        Path(args.json).write_text(json.dumps(report.report_dict(result), indent=1, allow_nan=False,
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

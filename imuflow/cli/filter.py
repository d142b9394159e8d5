"""``imuflow filter IN OUT.mcap``: the prefilter service applied to any file imuflow reads."""

from imuflow.cli._input import FORMATS_HELP, add_input_options, open_input, print_notes
from imuflow.cli._stages import add_param_options, first_rate, manifest, params_from_args, rewrite


def register(sub):
    m = manifest("prefilter")
    p = sub.add_parser(
        "filter", help="low-pass every IMU stream of a recording or log (the prefilter, offline)",
        description="Runs the prefilter service's own code over a recording: an optimal FIR "
                    "low-pass (Parks-McClellan or least squares, order estimated and capped), "
                    "optional notches, steady initial state, the delay compensated in the "
                    "timestamps, the state reset at a gap or a change of rate, NaN/Inf held at "
                    "the last finite value. Every IMU stream (or those given with --topic) is "
                    "replaced by its filtered samples: in an imuflow recording under the same "
                    "topic name, every other imuflow topic copied unchanged; any other file is "
                    "written as `imuflow export mcap` writes it, its IMU streams filtered. The "
                    "design is made at each stream's nominal rate (--fs-hz when the stream does "
                    "not state one). " + FORMATS_HELP,
        epilog="Samples: with linear phase the output times are the input times minus D = "
               "(N-1)/2 samples. The filter starts in its steady state, and its first D outputs "
               "of each segment (the stream's start, after a gap) would be timed before the "
               "segment's first input: they are dropped (counted), so OUT covers [t0, t_end - D] "
               "with D fewer samples per segment at each end, exactly as the live service. "
               "Example: imuflow filter run/topics.mcap lp.mcap --passband-hz 8 --stopband-hz 15")
    p.add_argument("input", metavar="IN", help="recording or log (any format imuflow info reads)")
    p.add_argument("output", metavar="OUT.mcap", help="imuflow recording to write")
    p.add_argument("--topic", action="append", metavar="STREAM",
                   help="process only this IMU stream (repeatable; default: every IMU stream)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_input_options(p)
    add_param_options(p, m)
    for action in p._actions:
        if action.dest == "fs_hz":
            action.default = None
            action.help = ("sample rate for the design of a stream that states no nominal rate "
                           "[Hz] (default: the recording's first stated rate, else 100)")
    p.set_defaults(func=main)


def main(args):
    m = manifest("prefilter")
    # the service designs at each topic's nominal rate (--fs-hz only for a stream that states
    # none): check the specification at the rate the recording states
    given_fs = args.fs_hz if args.fs_hz is not None else m.params["fs_hz"].default
    reader = open_input(args, args.input)
    rate = first_rate(reader, args.topic)
    args.fs_hz = rate or given_fs
    params = params_from_args(args, m)
    params["fs_hz"] = given_fs
    from imuflow.stages.prefilter import Prefilter

    runs, copied = rewrite(reader, args.output, Prefilter, params, args.topic, args.quiet, "filter")
    print_notes(reader)
    for topic, run in runs.items():
        c, info = run.report.counters, run.report.info
        print(f"{topic}: {c.get('samples_in', 0)} samples in, {c.get('samples_out', 0)} out "
              f"({c.get('batches_out', 0)} messages); {info.get('summary', '')}")
        extra = [f"{k} {c[k]}" for k in ("filter_resets", "dropped_before_start", "repaired_samples",
                                         "decode_errors") if c.get(k)]
        if "design" in info:
            print(f"  design: {info['design']}")
        if extra:
            print("  " + ", ".join(extra))
    print(f"copied {copied} messages of the other topics; wrote {args.output}")
    return 0

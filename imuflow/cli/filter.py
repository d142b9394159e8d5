"""``imuflow filter IN.mcap OUT.mcap``: the prefilter service applied to a recording."""

from pathlib import Path

from imuflow.cli._stages import add_param_options, first_rate, manifest, params_from_args, rewrite


def register(sub):
    m = manifest("prefilter")
    p = sub.add_parser(
        "filter", help="low-pass every ImuBatch topic of an MCAP recording (the prefilter, offline)",
        description="Runs the prefilter service's own code over a recording: an optimal FIR "
                    "low-pass (Parks-McClellan or least squares, order estimated and capped), "
                    "optional notches, steady initial state, the delay compensated in the "
                    "timestamps, the state reset at a gap or a change of rate, NaN/Inf held at "
                    "the last finite value. Every ImuBatch topic (or those given with --topic) is "
                    "replaced by its filtered samples under the same topic name; every other "
                    "imuflow topic is copied unchanged. The design is made at each topic's "
                    "nominal rate (--fs-hz when the stream does not state one).",
        epilog="Samples: OUT has exactly as many samples as IN on each processed topic. With "
               "linear phase the output times are the input times minus (N-1)/2 samples, so OUT "
               "covers [t0 - D, t_end - D]: its first D samples assume the signal was constant "
               "before the record (steady initial state) and the content of IN's last D "
               "samples stays in the filter (the FIR tail is not emitted), exactly as the live "
               "service. Example: imuflow filter run/topics.mcap lp.mcap --passband-hz 8 "
               "--stopband-hz 15")
    p.add_argument("input", metavar="IN.mcap", help="imuflow recording")
    p.add_argument("output", metavar="OUT.mcap", help="recording to write")
    p.add_argument("--topic", action="append", metavar="TOPIC",
                   help="process only this ImuBatch topic (repeatable; default: every ImuBatch topic)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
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
    rate = first_rate(args.input, args.topic) if Path(args.input).is_file() else None
    args.fs_hz = rate or given_fs
    params = params_from_args(args, m)
    params["fs_hz"] = given_fs
    from imuflow.stages.prefilter import Prefilter

    runs, copied = rewrite(args.input, args.output, Prefilter, params, args.topic, args.quiet, "filter")
    for topic, run in runs.items():
        c, info = run.report.counters, run.report.info
        print(f"{topic}: {c.get('samples_in', 0)} samples in, {c.get('samples_out', 0)} out "
              f"({c.get('batches_out', 0)} messages); {info.get('summary', '')}")
        extra = [f"{k} {c[k]}" for k in ("filter_resets", "repaired_samples", "decode_errors") if c.get(k)]
        if "design" in info:
            print(f"  design: {info['design']}")
        if extra:
            print("  " + ", ".join(extra))
    print(f"copied {copied} messages of the other topics; wrote {args.output}")
    return 0

"""``imuflow info FILE``: what a file holds, as ``ros2 bag info`` and ``mcap info`` say it."""

from imuflow.cli._input import FORMATS_HELP, add_input_options, open_input


def register(sub):
    p = sub.add_parser("info", help="streams, counts, rates, span, gaps and units of a file",
                       description="Reads every stream of FILE once and prints, per stream: "
                                   "kind, source message, messages and samples, the rate (1 / "
                                   "median interval) with its 5th-95th percentile spread, the "
                                   "span, the gaps (intervals over 1.5 periods) and steps back, "
                                   "and the units (in the file, and as imuflow reads them). "
                                   + FORMATS_HELP)
    p.add_argument("file", help="file or ROS 2 bag folder")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    add_input_options(p)
    p.set_defaults(func=main)


def main(args):
    import json

    from imuflow.io.summary import summarise

    s = summarise(open_input(args))
    print(json.dumps(s.to_dict(), indent=1) if args.json else s.text())
    return 0

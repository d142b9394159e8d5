"""The input options every reading verb shares: which stream, and what a text file does not
say (units, rate), turned into a reader of :mod:`imuflow.io.readers`."""

from __future__ import annotations

from imuflow.io.csv_imu import ACCEL_UNITS, GYRO_UNITS, TIME_UNITS

FORMATS_HELP = ("Formats: MCAP (imuflow recordings, ROS 2 .mcap bags), ROS 2 bag folders "
                "(metadata.yaml with .db3 or .mcap) and .db3, MAVLink .tlog, ArduPilot "
                "DataFlash .bin, PX4 .ulg, CSV/TSV (a header naming time/t/timestamp, "
                "gyro_x/wx/gx, accel_x/acc_x/ax ...; '#' comments).")


def add_input_options(parser, *, rate: bool = True):
    """``--gyro-unit``, ``--accel-unit``, ``--time-unit`` and (unless the verb has its own)
    ``--rate`` for text files."""
    g = parser.add_argument_group("text files (CSV, TSV)")
    g.add_argument("--gyro-unit", choices=list(GYRO_UNITS), default=None,
                   help="unit of the gyro columns (default: as a column name states, else rad/s)")
    g.add_argument("--accel-unit", choices=list(ACCEL_UNITS), default=None,
                   help="unit of the accelerometer columns (default: as stated, else m/s^2)")
    g.add_argument("--time-unit", choices=list(TIME_UNITS), default=None,
                   help="unit of the time column (default: as its name states, else "
                        "recognised from the values)")
    if rate:
        g.add_argument("--rate", type=float, default=None, metavar="HZ",
                       help="sample rate of a file without a time column, Hz")
    return g


def open_input(args, path=None):
    """The reader of ``path`` (default ``args.file``) with the text options of ``args``."""
    from imuflow.io.readers import CsvOptions, open_log

    rate = getattr(args, "rate", None) or None
    csv = CsvOptions(gyro_unit=getattr(args, "gyro_unit", None),
                     accel_unit=getattr(args, "accel_unit", None),
                     time_unit=getattr(args, "time_unit", None), rate_hz=rate)
    return open_log(path if path is not None else args.file, csv)


def print_notes(reader) -> None:
    """What the reader recognised or noticed, on stderr."""
    import sys

    for n in reader.notes:
        print(f"imuflow: note: {n}", file=sys.stderr)
    for w in reader.warnings:
        print(f"imuflow: warning: {w}", file=sys.stderr)

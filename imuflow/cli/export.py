"""``imuflow export ros2|csv|mcap IN OUT``: any file imuflow reads, for other tools."""

from imuflow.cli._input import FORMATS_HELP, add_input_options, open_input, print_notes


def register(sub):
    p = sub.add_parser("export", help="convert any file imuflow reads for other tools "
                                      "(ROS 2 bag, CSV, imuflow MCAP)")
    esub = p.add_subparsers(dest="format", metavar="FORMAT")
    q = esub.add_parser(
        "ros2", help="a ROS 2 bag: Imu per sample, NavSatFix, Odometry of the navigation",
        description="Every IMU stream becomes sensor_msgs/msg/Imu (one message per sample, FRD "
                    "converted to ROS FLU), every GNSS stream sensor_msgs/msg/NavSatFix, every "
                    "navigation stream (the fusion's estimate, a truth, a reference with a "
                    "position) nav_msgs/msg/Odometry (local ENU about the first position, "
                    "REP 105) and NavSatFix on <topic>/fix. An imuflow key "
                    "'imuflow/<pipeline>/a/b' becomes '/a/b'. Stamps are the sensor times (the "
                    "source's clock); a time a ROS 2 stamp cannot hold (before 0) is dropped and "
                    "counted. Covariances: IMU from the noise model (--noise, else the "
                    "recording's AllanModel), GNSS from its accuracies, navigation from the "
                    "filter's 1-sigma. OUT.mcap: one MCAP file as rosbag2 writes it (QoS "
                    "metadata included); any other OUT: a bag folder (metadata.yaml and "
                    "OUT_0.mcap) for ros2 bag play. " + FORMATS_HELP)
    q.add_argument("--noise", metavar="JSON",
                   help="IMU noise model for the covariances (imuflow allan --json)")
    c = esub.add_parser("csv", help="one IMU or GNSS stream as CSV (t_ns, SI columns)",
                        description="Writes t_ns and gyro_x..accel_z (rad/s, m/s^2, FRD) of an "
                                    "IMU stream, or the fixes of a GNSS stream, with '#' lines "
                                    "saying the source and the units. " + FORMATS_HELP)
    m = esub.add_parser("mcap", help="an imuflow MCAP recording (for replay and the other verbs)",
                        description="Every stream imuflow converts (IMU, GNSS, navigation, "
                                    "magnetometer, noise models) as imuflow messages. "
                                    + FORMATS_HELP)
    for sp, many in ((q, True), (c, False), (m, True)):
        sp.add_argument("input", metavar="IN", help="file or ROS 2 bag folder")
        sp.add_argument("output", metavar="OUT")
        if many:
            sp.add_argument("--topic", action="append", metavar="STREAM",
                            help="export only this stream (repeatable; default: every stream "
                                 "imuflow converts; imuflow info lists them)")
        else:
            sp.add_argument("--topic", metavar="STREAM",
                            help="the stream (default: the first IMU stream)")
        add_input_options(sp)
        sp.set_defaults(func=main)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def main(args):
    from pathlib import Path

    from imuflow.cli import UserError
    from imuflow.io import export

    reader = open_input(args, args.input)
    if Path(args.output).resolve() == Path(args.input).resolve():
        raise UserError(f"{args.output}: the output must not be the input")
    if args.format == "ros2":
        noise = None
        if args.noise:
            from imuflow.io.allan_model import load_model_json

            noise = load_model_json(args.noise)
        report = export.export_ros2(reader, args.output, args.topic, noise)
    elif args.format == "csv":
        report = export.export_csv(reader, args.output, args.topic)
    else:
        report = export.export_mcap(reader, args.output, args.topic)
    print_notes(reader)
    for line in report.lines():
        print(line)
    print(f"wrote {args.output}")
    return 0

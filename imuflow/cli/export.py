"""``imuflow export ros2 IN.mcap OUT.mcap``: per-sample ROS 2 messages for ROS tools and Foxglove."""

from pathlib import Path

from imuflow.cli import UserError


def register(sub):
    p = sub.add_parser("export", help="convert an imuflow recording for other tools")
    esub = p.add_subparsers(dest="format", metavar="FORMAT")
    q = esub.add_parser("ros2", help="sensor_msgs/msg/Imu and NavSatFix per sample (CDR in MCAP)",
                        description="Every ImuBatch topic becomes a sensor_msgs/msg/Imu topic "
                                    "(one message per sample, FRD converted to ROS FLU) and every "
                                    "GnssFix topic a sensor_msgs/msg/NavSatFix topic, on the same "
                                    "name with the 'imuflow/<pipeline>' prefix replaced by '/'.")
    q.add_argument("input")
    q.add_argument("output")
    q.set_defaults(func=main)


def ros_topic(key: str) -> str:
    parts = key.split("/")
    return "/" + "/".join(parts[2:]) if len(parts) > 2 and parts[0] == "imuflow" else "/" + key


def main(args):
    from mcap_ros2.writer import Writer

    from imuflow.io import ros2
    from imuflow.io.mcap_io import ReadReport, iter_messages
    from imuflow.msg.codec import CodecError, codec

    if not Path(args.input).exists():
        raise UserError(f"{args.input}: no such file")
    report = ReadReport()
    counts = {}
    with open(args.output, "wb") as f:
        w = Writer(f)
        imu_schema = w.register_msgdef(ros2.IMU_TYPE, ros2.IMU_MSGDEF)
        fix_schema = w.register_msgdef(ros2.NAVSATFIX_TYPE, ros2.NAVSATFIX_MSGDEF)
        for topic, schema, enc, data, log_ns, pub_ns in iter_messages(args.input, None, report):
            if enc != "protobuf" or schema not in ("ImuBatch", "GnssFix"):
                continue
            try:
                m = codec(schema).decode(data)
            except CodecError as e:
                print(f"imuflow: {topic}: {e}; skipped")
                continue
            if not len(m):
                continue
            out = ros_topic(topic)
            if schema == "ImuBatch":
                msgs = ros2.imu_messages(m["sensor_time_ns"], m.stack("gyro_x", "gyro_y", "gyro_z"),
                                         m.stack("accel_x", "accel_y", "accel_z"),
                                         m.fields.sensor_id or "imu_link")
                sch = imu_schema
            else:
                msgs = ros2.navsat_messages(m.arrays, m.fields.sensor_id or "gnss")
                sch = fix_schema
            for i, msg in enumerate(msgs):
                t = int(m["sensor_time_ns"][i])
                w.write_message(out, sch, msg, log_time=t, publish_time=t)
                counts[out] = counts.get(out, 0) + 1
        w.finish()
    for topic, n in counts.items():
        print(f"{topic}: {n} messages")
    if not report.complete:
        print(f"imuflow: warning: {report.error}")
    print(f"wrote {args.output}")
    return 0

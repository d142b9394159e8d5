"""``imuflow simulate``: write a simulated flight or static record straight to MCAP."""


def register(sub):
    p = sub.add_parser("simulate", help="simulate a scenario into an MCAP recording (no pipeline)",
                       description="Runs the simulator of the source_sim service offline and writes "
                                   "its imu, gnss and truth topics to MCAP, the same bytes a "
                                   "pipeline would record (replay it with source_mcap). A 7 h static "
                                   "run at 100 Hz takes a few seconds.")
    p.add_argument("-o", "--output", required=True, help="MCAP file to write")
    p.add_argument("--scenario", default="paper",
                   help="paper, static, straight, turn, climb, accelerate, or a YAML scenario file")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--rate", type=float, default=0.0, help="IMU rate, Hz (0: the scenario's)")
    p.add_argument("--duration", type=float, default=0.0, help="s, for paper/static (0: the scenario's)")
    p.add_argument("--imu", default=None, help="IMU error model: paper or ideal (default: the scenario's)")
    p.add_argument("--no-gnss", action="store_true", help="no GNSS topic")
    p.add_argument("--batch", type=int, default=1000, help="IMU samples per message")
    p.add_argument("--truth-decimation", type=int, default=1, help="truth at every n-th IMU sample")
    p.add_argument("--pipeline", default="sim", help="pipeline name in the topic keys")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=main)


def main(args):
    from imuflow.io.mcap_io import McapRecorder
    from imuflow.msg import gnss as gnss_msg
    from imuflow.msg import imu as imu_msg
    from imuflow.msg import nav as nav_msg
    from imuflow.msg.codec import SCHEMA_VERSION, Header, codec
    from imuflow.progress import Progress
    from imuflow.runtime.transport import data_key
    from imuflow.stages import SimSource

    overrides = {}
    if args.imu:
        overrides["imu"] = args.imu
    if args.no_gnss:
        overrides["gnss"] = None
    # the source_sim service's own stage: the same batches a pipeline would record
    source = SimSource.from_params({"scenario": args.scenario, "overrides": overrides, "seed": args.seed,
                                    "rate_hz": float(args.rate), "duration_s": float(args.duration),
                                    "batch": args.batch, "truth_decimation": args.truth_decimation})
    rec = McapRecorder(args.output)
    seq = {"imu": 0, "gnss": 0, "truth": 0}
    schema = {"imu": "ImuBatch", "gnss": "GnssFix", "truth": "NavState"}
    bar = Progress(source.sim.n_samples, "samples", "simulate", args.quiet)

    def put(out, fields, arrays, t0):
        h = Header(schema_version=SCHEMA_VERSION, seq=seq[out], node="sim", publish_time_ns=t0)
        rec.write(data_key(args.pipeline, "sim", out), schema[out],
                  codec(schema[out]).encode(h, fields, arrays), log_time_ns=t0, publish_time_ns=t0,
                  sequence=seq[out])
        seq[out] += 1

    for b in source.batches():
        imu = b.outputs["imu"]
        t0 = int(imu.t_ns[0])
        put("imu", *imu_msg.message_parts(imu), t0)
        if len(b.outputs["gnss"]["t_ns"]):
            put("gnss", *gnss_msg.message_parts(b.outputs["gnss"]), t0)
        if "truth" in b.outputs:
            put("truth", {"kind": "truth"}, nav_msg.nav_arrays(b.outputs["truth"]), t0)
        bar.update(len(imu))
    rec.close()
    bar.close()
    print(f"wrote {args.output}: {source.sim.n_samples} IMU samples at {source.rate:g} Hz, "
          f"{seq['gnss']} GNSS messages, {seq['truth']} truth messages")
    return 0

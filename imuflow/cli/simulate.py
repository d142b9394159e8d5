"""``imuflow simulate``: write a simulated flight or static record straight to MCAP."""

from pathlib import Path

from imuflow.cli import UserError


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
    import yaml

    from imuflow.io.mcap_io import McapRecorder
    from imuflow.progress import Progress
    from imuflow.msg.codec import SCHEMA_VERSION, Header, codec
    from imuflow.msg.gnss import gnss_arrays
    from imuflow.msg.imu import imu_arrays
    from imuflow.msg.nav import truth_arrays
    from imuflow.sim.scenario import Simulator

    if args.scenario.endswith((".yaml", ".yml")):
        if not Path(args.scenario).exists():
            raise UserError(f"{args.scenario}: no such scenario file")
        cfg = yaml.safe_load(Path(args.scenario).read_text()) or {}
    else:
        cfg = {"scenario": args.scenario}
    cfg["seed"] = args.seed
    if args.rate:
        cfg["rate_hz"] = args.rate
    if args.duration:
        cfg["duration_s"] = args.duration
    if args.imu:
        cfg["imu"] = args.imu
    if args.no_gnss:
        cfg["gnss"] = None
    cfg["truth_decimation"] = args.truth_decimation
    try:
        sim = Simulator(cfg)
    except ValueError as e:
        raise UserError(f"scenario: {e}") from None
    rate = sim.config.rate_hz
    rec = McapRecorder(args.output)
    seq = {"imu": 0, "gnss": 0, "truth": 0}
    schema = {"imu": "ImuBatch", "gnss": "GnssFix", "truth": "NavState"}
    bar = Progress(sim.n_samples, "samples", "simulate", args.quiet)

    def put(out, arrays, fields, t0):
        h = Header(schema_version=SCHEMA_VERSION, seq=seq[out], node="sim", publish_time_ns=t0)
        rec.write(f"imuflow/{args.pipeline}/sim/{out}", schema[out],
                  codec(schema[out]).encode(h, fields, arrays), log_time_ns=t0, publish_time_ns=t0,
                  sequence=seq[out])
        seq[out] += 1

    for chunk in sim.chunks(args.batch / rate):
        imu = chunk["imu"]
        t0 = int(imu["t_ns"][0])
        put("imu", imu_arrays(imu["t_ns"], imu["gyro"], imu["accel"], flags=imu["flags"]),
            {"sensor_id": "sim", "frame": "FRD", "nominal_rate_hz": rate}, t0)
        if len(chunk["gnss"]["t_ns"]):
            put("gnss", gnss_arrays(chunk["gnss"]), {"sensor_id": "sim"}, t0)
        if len(chunk["truth"]["t_ns"]):
            put("truth", truth_arrays(chunk["truth"]), {"kind": "truth"}, t0)
        bar.update(len(imu["t_ns"]))
    rec.close()
    bar.close()
    print(f"wrote {args.output}: {sim.n_samples} IMU samples at {rate:g} Hz, "
          f"{seq['gnss']} GNSS messages, {seq['truth']} truth messages")
    return 0

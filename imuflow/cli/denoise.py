"""``imuflow denoise``: wavelet de-noising of a recording (the wavelet_denoise service, offline),
or the paper's Fig. 6 (``--paper-fig6``)."""

from pathlib import Path

from imuflow.cli import UserError
from imuflow.cli._input import FORMATS_HELP, add_input_options, open_input, print_notes
from imuflow.cli._stages import add_param_options, manifest, params_from_args, rewrite


def register(sub):
    m = manifest("wavelet_denoise")
    p = sub.add_parser(
        "denoise", help="wavelet-denoise every IMU stream of a recording or log, or draw the "
                        "paper's Fig. 6",
        description="IN OUT.mcap: runs the wavelet_denoise service's own code over a "
                    "recording: Donoho threshold de-noising by overlapping blocks (each block "
                    "emits its centre, equal to the offline de-noising of that block), restarted "
                    "at a gap or a change of rate, NaN/Inf held. Every IMU stream (or those "
                    "given with --topic) is replaced by its de-noised samples at the same sample "
                    "times: in an imuflow recording under the same topic name, every other "
                    "imuflow topic copied unchanged; any other file is written as `imuflow "
                    "export mcap` writes it. " + FORMATS_HELP + " --paper-fig6: simulate a static gyro record (600 s at 100 Hz, "
                    "the paper's error model) and draw it de-noised with db5 at levels 3, 4 and 5.",
        epilog="Samples: OUT has exactly as many samples as IN on each processed topic (the "
               "last block is flushed at the end). Examples: imuflow denoise lp.mcap dn.mcap "
               "--level 5;  imuflow denoise --paper-fig6 --out figs")
    p.add_argument("files", nargs="*", metavar="IN OUT.mcap",
                   help="recording or log to read (any format imuflow info reads) and imuflow "
                        "recording to write")
    p.add_argument("--topic", action="append", metavar="STREAM",
                   help="process only this IMU stream (repeatable; default: every IMU stream)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_input_options(p)
    add_param_options(p, m)
    f6 = p.add_argument_group("--paper-fig6")
    f6.add_argument("--paper-fig6", action="store_true",
                    help="simulate a static gyro record and draw the paper's Fig. 6 (PNG)")
    f6.add_argument("--out", default=".", metavar="DIR", help="folder for fig6.png (default: .)")
    f6.add_argument("--levels", type=int, nargs="+", default=[3, 4, 5],
                    help="decomposition levels drawn (default: 3 4 5, as the paper)")
    f6.add_argument("--axis", choices=["x", "y", "z"], default="x", help="gyro axis (default: x)")
    f6.add_argument("--duration-s", type=float, default=600.0, help="record length, s (default: 600)")
    f6.add_argument("--seed", type=int, default=1, help="simulator seed (default: 1)")
    p.set_defaults(func=main)


def main(args):
    m = manifest("wavelet_denoise")
    params = params_from_args(args, m)
    if args.paper_fig6:
        if args.files:
            raise UserError("--paper-fig6 takes no IN/OUT files (it simulates its record); "
                            "use --out DIR for the PNG")
        return paper_fig6(args, params)
    if len(args.files) != 2:
        raise UserError("give IN and OUT.mcap (or --paper-fig6); see imuflow denoise --help")
    from imuflow.stages.denoise import Denoise

    reader = open_input(args, args.files[0])
    runs, copied = rewrite(reader, args.files[1], Denoise, params, args.topic, args.quiet,
                           "denoise")
    print_notes(reader)
    for topic, run in runs.items():
        c, info = run.report.counters, run.report.info
        print(f"{topic}: {c.get('samples_in', 0)} samples in, {c.get('samples_out', 0)} out "
              f"({c.get('batches_out', 0)} messages); {info.get('summary', '')}")
        extra = [f"{k} {c[k]}" for k in ("denoiser_resets", "repaired_samples", "decode_errors")
                 if c.get(k)]
        if "latency_s" in info:
            extra.insert(0, f"live latency {info['latency_s']} s")
        if extra:
            print("  " + ", ".join(extra))
    print(f"copied {copied} messages of the other topics; wrote {args.files[1]}")
    return 0


def paper_fig6(args, params):
    import numpy as np

    from imuflow.dsp.wavelet import check_level
    from imuflow.paper.fig6 import fig6
    from imuflow.sim.scenario import Simulator
    from imuflow.units import DEG_PER_S

    if not args.duration_s > 0:
        raise UserError(f"--duration-s must be > 0, got {args.duration_s}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        sim = Simulator({"scenario": "static", "duration_s": args.duration_s, "gnss": None,
                         "seed": args.seed})
    except ValueError as e:
        raise UserError(f"simulator: {e}") from None
    k = "xyz".index(args.axis)
    gyro = np.concatenate([c["imu"]["gyro"][:, k] for c in sim.chunks(10.0)])
    rate = sim.config.rate_hz
    for lev in args.levels:
        try:
            check_level(lev, gyro.size, params["wavelet"])
        except ValueError as e:
            raise UserError(f"--levels: {e}") from None
    png = out / "fig6.png"
    data = fig6(gyro, rate, png, levels=tuple(args.levels), wavelet=params["wavelet"],
                rule=params["threshold"], mode=params["mode"], sigma=params["sigma"])
    print(f"static gyro {args.axis}, {gyro.size} samples at {rate:g} Hz ({(gyro.size - 1) / rate:g} s), "
          f"{params['wavelet']} {params['threshold']} {params['mode']} threshold, "
          f"sigma {params['sigma']}")
    print(f"  {'':<10} {'std (deg/s)':>12} {'of raw':>7}")
    print(f"  {'raw':<10} {data.std_raw / DEG_PER_S:>12.5f} {1:>7.2f}")
    for lev in sorted(data.std_denoised):
        s = data.std_denoised[lev]
        print(f"  {'level ' + str(lev):<10} {s / DEG_PER_S:>12.5f} {s / data.std_raw:>7.2f}")
    print(f"wrote {png}")
    return 0

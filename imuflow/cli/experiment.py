"""``imuflow experiment paper``: the paper's A/B experiment over many seeds, and its report."""

from pathlib import Path

from imuflow.cli import UserError


def register(sub):
    p = sub.add_parser("experiment", help="the paper's experiment: direct vs pre-processed fusion over many seeds",
                       description="Runs the paper's flight (Ma, Zheng & Wu 2007, section 5) for many "
                                   "seeds through (A) direct Kalman integration and (B) prefilter + "
                                   "wavelet de-noising + Allan-tuned fusion, and the variants between "
                                   "them in several IMU environments, in-process with the services' "
                                   "library code, in parallel over seeds. Writes EXPERIMENT.md (tables "
                                   "beside the paper's numbers, the explanation of the differences, "
                                   "the paper's Fig. 3, 4, 6 and Tables 3-4), the PNGs under "
                                   "experiment/, results.json, and optionally a Rerun recording.")
    p.add_argument("what", choices=["paper"], help="the experiment (paper: Ma, Zheng & Wu 2007)")
    p.add_argument("--seeds", type=int, default=20, help="number of seeds (flights per variant), default 20")
    p.add_argument("--first-seed", type=int, default=1, help="first seed (default 1)")
    p.add_argument("--out", metavar="DIR", help="output folder (default recordings/runs/experiment-<time>/)")
    p.add_argument("--variants", nargs="+", metavar="V",
                   help="ENVIRONMENT/CHAIN names or patterns (e.g. 'paper/*' '*/B' A,B); default: all. "
                        "Environments: paper, white, white+above, white+aliased, paper+above, "
                        "paper+aliased (100 Hz; chains A, A+allan, lpf, wden, B), paper@1k, "
                        "paper@1k+rotor (1 kHz; chains naive-A, naive-B, fir-A, fir-B, and on "
                        "paper@1k+rotor fir+notch-A, fir+notch-B)")
    p.add_argument("--workers", type=int, default=0, help="processes (default: one per CPU)")
    p.add_argument("--static-hours", type=float, default=7.0,
                   help="length of the static record of Fig. 3 and Tables 3-4 (default 7 h, the paper's)")
    p.add_argument("--no-paper-figures", action="store_true",
                   help="skip Fig. 3, 4, 6 and Tables 3-4 (the A/B part only)")
    p.add_argument("--rrd", action="store_true", help="also write experiment.rrd (the Fig. 7 series) for Rerun")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=main)


def main(args):
    import json
    import logging
    import time

    from imuflow.experiment import figures, paper_results, report, stats, tables
    from imuflow.experiment import chains as C
    from imuflow.experiment import diagnostics as D
    from imuflow.experiment import environments as E
    from imuflow.experiment import runner as R
    from imuflow.progress import Progress

    t_start = time.perf_counter()
    if args.seeds < 1:
        raise UserError(f"--seeds must be at least 1, got {args.seeds}")
    if args.first_seed < 0:
        raise UserError(f"--first-seed must be >= 0, got {args.first_seed}")
    if not 0.05 <= args.static_hours <= 48:
        raise UserError(f"--static-hours must be between 0.05 and 48, got {args.static_hours:g}")
    try:
        variants = R.parse_variants(args.variants) if args.variants else R.parse_variants(R.DEFAULT_VARIANTS)
    except ValueError as e:
        raise UserError(str(e)) from None
    if not C.PRIOR_MODEL.exists():
        raise UserError(f"{C.PRIOR_MODEL}: the Allan prior model is missing (make it with `imuflow "
                        "simulate -o X --scenario static --seed 7 --no-gnss` and `imuflow allan X --json ...`)")
    out = Path(args.out) if args.out else Path("recordings/runs") / time.strftime("experiment-%Y%m%d-%H%M%S")
    img = out / "experiment"
    img.mkdir(parents=True, exist_ok=True)
    logging.getLogger("imuflow.ins.ekf").setLevel(logging.ERROR)   # "aligned" events, per flight

    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    names = [v.name for v in variants]
    timings = {}
    bar = Progress(len(seeds) * len(names), "flights", "experiment", args.quiet)
    exp = R.run_experiment(seeds, variants, workers=args.workers or None, progress=bar.update)
    timings["flights_s"] = bar.close()
    agg = stats.aggregate(exp["results"], names)
    fsum = stats.free_inertial_summary(exp["results"], list(dict.fromkeys(v.environment for v in variants)))

    t0 = time.perf_counter()
    if all(v in names for v in R.HEADLINE):
        figures.plot_fig7(exp["results"], img / "fig7_position_errors.png")
    at_100 = [v for v in names if not C.CHAINS[v.split("/")[1]].sensor_rate]
    if at_100:
        figures.plot_variants(agg, at_100, img / "variants.png")
    if len(at_100) < len(names):
        figures.plot_sensor_rate(exp["results"], img / "fig7_sensor_rate.png")
    extras = {}
    if not args.no_paper_figures:
        sbar = Progress(args.static_hours * 3600 * E.FS_HZ, "samples", "static test", args.quiet)
        extras = paper_results.paper_figures(img, static_hours=args.static_hours, progress=sbar.update)
        sbar.close()
    timings["figures_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    diag = {"state": stats.state_at_outage(exp["results"], [v for v in names if v.split("/")[0] in ("paper", "white")
                                                          and v.split("/")[1] in ("A", "B")])}
    if "paper/A" in names:
        diag["gnss"] = D.gnss_check(seeds[:5])
        diag["heading"] = D.heading_check(seeds[:10])
    timings["diagnostics_s"] = time.perf_counter() - t0
    if args.rrd:
        rrd = figures.write_rrd(exp["results"], out / "experiment.rrd",
                            [v for v in R.HEADLINE if v in names] or names[:2])
        print(f"wrote {rrd}  (open with: rerun {rrd})")
    slim = {"seeds": exp["seeds"], "variants": names, "wall_s": exp["wall_s"], "workers": exp["workers"],
            "aggregate": agg, "free_inertial": fsum, "diagnostics": diag,
            "results": [{"seed": r["seed"], "env": r["env"],
                         "runs": {k: {kk: vv for kk, vv in v.items() if kk not in ("t_s", "ned_m", "sigma_ned_m")}
                                  for k, v in r["runs"].items()}} for r in exp["results"]]}
    (out / "results.json").write_text(json.dumps(slim, indent=1, default=_json_default))
    timings["total_s"] = time.perf_counter() - t_start
    cmd = "imuflow experiment paper" + (f" --seeds {args.seeds}" if args.seeds != 20 else "") + \
        (f" --variants {' '.join(args.variants)}" if args.variants else "")
    md = report.write_report(out, exp, agg, fsum, extras, command=cmd, timings=timings, diag=diag)
    if all(v in names for v in R.HEADLINE):
        print(tables.headline_table(exp["results"], agg))
        print()
    if at_100:
        print(tables.variants_table(agg, at_100))
    if len(at_100) < len(names):
        print(tables.sensor_rate_table(exp["results"], agg, names))
    print()
    print(f"{len(seeds) * len(names)} flights in {exp['wall_s']:.1f} s ({exp['workers']} processes); "
          f"total {timings['total_s']:.1f} s")
    print(f"wrote {md}, {img}/*.png, {out / 'results.json'}")
    return 0


def _json_default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return None

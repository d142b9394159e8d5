"""``imuflow spectrum FILE``: Welch PSD, motion band edge and vibration lines of an IMU record;
``imuflow spectrum --paper-fig4``: the paper's Fig. 4 (FT, STFT and CWT of a sum of sines)."""

from __future__ import annotations

import math
from pathlib import Path

from imuflow.cli import UserError
from imuflow.cli._input import FORMATS_HELP, add_input_options

AXES = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")


def register(sub):
    p = sub.add_parser(
        "spectrum", help="PSD, motion band edge and vibration lines of an IMU record, or the "
                         "paper's Fig. 4",
        description="FILE: streams the record in bounded memory into a Welch PSD per axis "
                    "(segments restart at a gap, NaN/Inf held at the last finite value), then "
                    "estimates the upper edge of the motion band (the frequency below which "
                    "--fraction of the power standing above --margin times the noise floor lies; "
                    "floor = median PSD over the upper half of the band) and the vibration lines "
                    "(narrow peaks --prominence-db over a running-median floor, with the "
                    "amplitude of the equivalent sinusoid). Prints a table; --png draws the PSDs. "
                    + FORMATS_HELP + " --paper-fig4: the paper's "
                    "Fig. 4, a sum of sines 1..89 Hz every 2 Hz sampled at 200, 100 and 50 Hz: "
                    "FT, STFT (Hamming 4 and 512) and db5 CWT over scales 1..6, showing the "
                    "aliasing at 100 and 50 Hz.",
        epilog="Examples: imuflow spectrum run/topics.mcap --png psd.png;  imuflow spectrum "
               "--paper-fig4 --out figs --rrd")
    p.add_argument("file", nargs="?", help="IMU record (any format imuflow info reads)")
    p.add_argument("--topic", help="the IMU stream: MCAP or bag topic (default: the first "
                                   "ImuBatch topic ending in /imu), MAVLink stream (imu0, imu1, "
                                   "...), ULog output")
    p.add_argument("--rate", type=float, default=0.0, metavar="HZ",
                   help="sample rate, Hz (default: from the median sample interval; needed for a "
                        "text file without a time column)")
    p.add_argument("--nperseg", type=int, default=0, metavar="N",
                   help="Welch segment length, samples (default: a power of two of about 10 s, "
                        "smaller for a record of fewer than 8 such segments)")
    p.add_argument("--overlap", type=float, default=0.5, metavar="X",
                   help="fraction of a segment shared with the next, in [0, 1) (default: 0.5)")
    p.add_argument("--window", default="hann", help="segment window (default: hann)")
    p.add_argument("--fraction", type=float, default=0.99, metavar="X",
                   help="motion band edge: fraction of the motion power below it (default: 0.99)")
    p.add_argument("--margin", type=float, default=2.0, metavar="X",
                   help="motion band edge: power below margin x floor counts as noise (default: 2)")
    p.add_argument("--prominence-db", type=float, default=10.0, metavar="DB",
                   help="vibration lines: minimum height over the floor, dB (default: 10)")
    p.add_argument("--max-peaks", type=int, default=5, metavar="N",
                   help="vibration lines listed per axis (default: 5)")
    p.add_argument("--png", metavar="OUT", help="draw the PSDs with the band edges and lines")
    p.add_argument("--si", action="store_true", help="table in SI units only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_input_options(p, rate=False)
    f4 = p.add_argument_group("--paper-fig4")
    f4.add_argument("--paper-fig4", action="store_true",
                    help="compute the paper's Fig. 4 and write DIR/fig4.png")
    f4.add_argument("--out", default=".", metavar="DIR", help="folder for fig4.png / fig4.rrd (default: .)")
    f4.add_argument("--rrd", action="store_true", help="also write DIR/fig4.rrd (Rerun) with the same data")
    p.set_defaults(func=main)


def main(args):
    if args.paper_fig4:
        if args.file:
            raise UserError("--paper-fig4 takes no FILE (it simulates its signal); use --out DIR")
        return paper_fig4(args)
    if not args.file:
        raise UserError("give an IMU FILE (or --paper-fig4); see imuflow spectrum --help")
    return analyse_file(args)


# -- a record ------------------------------------------------------------------------------

def _check_args(args):
    if args.nperseg and args.nperseg < 16:
        raise UserError(f"--nperseg: got {args.nperseg}, accepted an integer >= 16 (or 0: auto)")
    if not 0 <= args.overlap < 1:
        raise UserError(f"--overlap: got {args.overlap}, accepted [0, 1)")
    if not 0 < args.fraction < 1:
        raise UserError(f"--fraction: got {args.fraction}, accepted (0, 1)")
    if args.margin < 1:
        raise UserError(f"--margin: got {args.margin}, accepted >= 1")
    if args.max_peaks < 1:
        raise UserError(f"--max-peaks: got {args.max_peaks}, accepted >= 1")
    if args.rate < 0 or not math.isfinite(args.rate):
        raise UserError(f"--rate: got {args.rate}, accepted a positive number of Hz (0: auto)")


def welch_stream(chunks, rate_hz, nperseg, overlap, window, progress=None):
    """Welch PSD of a stream of ``(t_ns, gyro, accel)`` chunks, in bounded memory.

    Every segment (:class:`imuflow.dsp.spectrum.StreamingSpectrum`) is averaged with equal
    weight; a sample interval off the nominal one by more than 50 % restarts the segmentation
    (no segment spans a gap); non-finite values are held at the last finite value.

    Returns
    -------
    dict with f_hz (nf,), psd (nf, 6) u^2/Hz (None if no segment completed), rate_hz, nperseg, n_samples, n_segments, gaps,
    repaired (values held), t0_ns, t1_ns.
    """
    import numpy as np

    from imuflow.dsp.repair import hold_nonfinite
    from imuflow.dsp.spectrum import StreamingSpectrum

    first = None
    for t, g, a in chunks:
        if len(t):
            first = (t, g, a)
            break
    if first is None:
        raise UserError("the record holds no IMU samples")
    t, _, _ = first
    if not rate_hz:
        if len(t) < 2:
            raise UserError("cannot tell the sample rate from one sample: give --rate")
        dt = np.median(np.diff(t))
        if dt <= 0:
            raise UserError("sample times do not increase: cannot tell the rate; give --rate")
        rate_hz = 1e9 / dt
    if not nperseg:
        nperseg = int(min(16384, max(64, 2 ** round(math.log2(10.0 * rate_hz)))))
    try:
        spec = StreamingSpectrum(rate_hz, nperseg, noverlap=int(overlap * nperseg), window=window,
                                 n_average=1)
    except ValueError as e:
        raise UserError(str(e)) from None
    total = np.zeros((spec.f_hz.size, 6))
    out = {"n_samples": 0, "n_segments": 0, "gaps": 0, "repaired": 0, "t0_ns": int(t[0])}
    last = np.zeros(6)
    t_last = None
    expected = 1e9 / rate_hz

    def chain():
        yield first
        yield from chunks

    for t, g, a in chain():
        if not len(t):
            continue
        x = np.column_stack([g, a]).astype(float)
        x, last, nbad = hold_nonfinite(x, last)
        out["repaired"] += nbad
        dt = np.diff(t, prepend=t[0] - expected if t_last is None else t_last)
        brk = np.nonzero((dt < 0.5 * expected) | (dt > 1.5 * expected))[0]
        edges = np.concatenate([[0], brk, [len(t)]]).astype(int)
        for lo, hi in zip(edges[:-1], edges[1:]):
            if lo == hi:
                continue
            if lo in brk:
                spec.reset()
                out["gaps"] += 1
            _, rows = spec.process(x[lo:hi])
            if len(rows):
                total += rows.sum(axis=0)
                out["n_segments"] += len(rows)
        t_last = int(t[-1])
        out["n_samples"] += len(t)
        if progress is not None:
            progress(len(t))
    out.update(f_hz=spec.f_hz, rate_hz=rate_hz, nperseg=nperseg, t1_ns=t_last)
    out["psd"] = total / out["n_segments"] if out["n_segments"] else None
    return out


def analyse_file(args):
    import numpy as np

    from imuflow.dsp.spectrum import motion_band_edge, vibration_peaks
    from imuflow.errors import UserInputError
    from imuflow.cli._input import open_input, print_notes
    from imuflow.progress import Progress

    _check_args(args)
    path = Path(args.file)
    reader = open_input(args)
    total = reader.estimate_samples()
    bar = Progress(total or 0, "samples", "spectrum", args.quiet or not total)
    try:
        res = welch_stream(reader.imu_chunks(args.topic), args.rate, args.nperseg,
                           args.overlap, args.window, bar.update)
        if not args.nperseg and res["n_segments"] < 8:
            # a short record: about 8 segments rather than 10 s ones (read it again)
            nper = max(16, 2 ** int(math.floor(math.log2(max(res["n_samples"] / 8, 1)))))
            if nper < res["nperseg"]:
                res = welch_stream(reader.imu_chunks(args.topic), res["rate_hz"], nper,
                                   args.overlap, args.window)
    except UserInputError:
        raise
    except ValueError as e:
        raise UserError(f"{args.file}: {e}") from None
    bar.close()
    print_notes(reader)
    if res["psd"] is None:
        raise UserError(f"{args.file}: {res['n_samples']} samples and no stretch without a gap "
                        f"as long as one segment of {res['nperseg']}: give a smaller --nperseg")
    f, psd = res["f_hz"], res["psd"]
    edges = np.atleast_1d(motion_band_edge(f, psd, fraction=args.fraction, margin=args.margin))
    peaks = vibration_peaks(f, psd, prominence_db=args.prominence_db, max_peaks=args.max_peaks)
    upper = f >= f[-1] / 2
    floor = np.sqrt(np.median(psd[upper], axis=0))
    res.update(edges=edges, peaks=peaks, floor=floor)
    print(table(res, args, path.name))
    if args.png:
        plot_psd(res, args.png, path.name, si=args.si)
        print(f"wrote {args.png}")
    return 0


def _units(si):
    from imuflow import units as U

    if si:
        return {"gyro": (1.0, "rad/s", 1.0, "rad/s/√Hz"), "accel": (1.0, "m/s²", 1.0, "m/s²/√Hz")}
    return {"gyro": (U.DEG_PER_S, "deg/s", U.DEG_PER_S_PER_SQRT_HZ, "deg/s/√Hz"),
            "accel": (U.MG, "mg", U.UG_PER_SQRT_HZ, "µg/√Hz")}


def table(res, args, name) -> str:
    import numpy as np

    rate, n = res["rate_hz"], res["n_samples"]
    span = (res["t1_ns"] - res["t0_ns"]) / 1e9
    nper = res["nperseg"]
    units = _units(args.si)
    lines = [f"{name}: {n} samples at {rate:.6g} Hz over {span:.1f} s; {res['gaps']} gaps "
             f"(segments restart), {res['repaired']} NaN/Inf values held",
             f"Welch PSD: {res['n_segments']} segments of {nper} samples ({nper / rate:.3g} s, "
             f"resolution {rate / nper:.3g} Hz), {args.window} window, {args.overlap:.0%} overlap",
             f"motion band edge: below it lies {args.fraction:.4g} of the power standing above "
             f"{args.margin:g} x the noise floor (median PSD of the upper half of the band)",
             "",
             f"{'axis':<8} {'noise floor':>20}  {'band edge':>10}  vibration lines "
             f"(frequency, amplitude of the sinusoid)"]
    for i, axis in enumerate(AXES):
        sensor = axis.split("_")[0]
        amp_k, amp_u, nd_k, nd_u = units[sensor]
        e = res["edges"][i]
        pk = res["peaks"][i]
        edge = f"{e:7.2f} Hz" if np.isfinite(e) else "      none"
        vib = ", ".join(f"{fr:.2f} Hz {am / amp_k:.3g} {amp_u}" for fr, am in zip(pk.f_hz, pk.amplitude))
        lines.append(f"{axis:<8} {res['floor'][i] / nd_k:>10.4g} {nd_u:<9}  {edge}  {vib or 'none'}")
    return "\n".join(lines)


def plot_psd(res, png, title, si=False):
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    units = _units(si)
    f, psd = res["f_hz"], res["psd"]
    fig = Figure(figsize=(10, 7), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1, sharex=True)
    for s, sensor in enumerate(("gyro", "accel")):
        ax = axes[s]
        _, _, nd_k, nd_u = units[sensor]
        for i in range(3):
            c = 3 * s + i
            asd = np.sqrt(psd[1:, c]) / nd_k
            line, = ax.loglog(f[1:], asd, lw=0.8, label=AXES[c])
            e = res["edges"][c]
            if np.isfinite(e):
                ax.axvline(e, color=line.get_color(), ls="--", lw=0.8)
            pk = res["peaks"][c]
            if len(pk.f_hz):
                ax.plot(pk.f_hz, np.interp(pk.f_hz, f[1:], asd), "v", color=line.get_color(), ms=6)
        ax.set_ylabel(f"{sensor} [{nd_u}]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="lower left", fontsize=8)
    axes[-1].set_xlabel("frequency [Hz]")
    fig.suptitle(f"{title}: amplitude spectral density (Welch, {res['n_segments']} segments of "
                 f"{res['nperseg']}); dashed: motion band edge, triangles: vibration lines")
    fig.savefig(png, dpi=110)


# -- the paper's Fig. 4 --------------------------------------------------------------------

def paper_fig4(args):
    import numpy as np

    from imuflow.paper.fig4 import fig4

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    png = out / "fig4.png"
    data = fig4(png)
    lines = data.lines_hz
    print(f"Fig. 4: {lines.size} lines of amplitude 1 at {lines[0]:g}..{lines[-1]:g} Hz every "
          f"2 Hz; FT, STFT (Hamming 4 and 512) and db5 CWT over scales 1..6")
    for fs, r in data.rates.items():
        above = int(np.sum(lines > fs / 2))
        most = int(np.max(np.round(r.ft_amplitude)))
        if above == 0:
            what = "no aliasing: every line at its own frequency, FT amplitude 1"
        else:
            what = (f"{above} lines above fs/2 = {fs / 2:g} Hz fold into 0..{fs / 2:g} Hz "
                    f"(FT up to {most} lines per bin)")
        print(f"  fs {fs:>5g} Hz: {what}")
    print(f"wrote {png}")
    if args.rrd:
        rrd = out / "fig4.rrd"
        write_fig4_rrd(data, rrd)
        print(f"wrote {rrd}")
    return 0


def write_fig4_rrd(data, path):
    """The arrays of Fig. 4 as a Rerun recording, one tab per rate, each panel a figure with
    titled axes (``imuflow.runtime.figure``): the FT amplitude against Hz with the true and
    folded line positions, each STFT (dB) and the CWT (|C|) against time and frequency or
    scale, colour-mapped with a colour bar."""
    import numpy as np
    import rerun as rr
    import rerun.blueprint as rrb

    from imuflow.runtime.figure import VISUAL_BOUNDS, Figure, nice_range

    bounds = rrb.VisualBounds2D(x_range=VISUAL_BOUNDS[0], y_range=VISUAL_BOUNDS[1])
    tabs = []
    for fs, r in data.rates.items():
        base = f"/fig4/fs_{fs:g}Hz"
        views = [rrb.Spatial2DView(origin=f"{base}/ft", name=f"FT amplitude against frequency, fs {fs:g} Hz",
                                   visual_bounds=bounds)]
        views += [rrb.Spatial2DView(origin=f"{base}/stft_{w}", name=f"STFT, Hamming window of {w} (dB)",
                                    visual_bounds=bounds) for w in sorted(r.stft)]
        views.append(rrb.Spatial2DView(origin=f"{base}/cwt", name="CWT db5 |C| against time and scale",
                                       visual_bounds=bounds))
        tabs.append(rrb.Grid(*views, rrb.TextDocumentView(origin="/fig4/caption", name="caption"),
                             name=f"fs {fs:g} Hz"))
    rec = rr.RecordingStream("imuflow-fig4", send_properties=False)
    rec.save(str(path), default_blueprint=rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=True))
    rec.log("/fig4/caption", rr.TextDocument(
        "Ma, Zheng & Wu 2007, Fig. 4: sum of sines 1..89 Hz every 2 Hz sampled at 200, 100 and "
        "50 Hz. FT (single-sided amplitude, 1 per unaliased line), STFT with Hamming windows of "
        "4 and 512 (magnitude in dB), db5 CWT |C| over scales 1..6. Lines above fs/2 fold onto "
        "|f - m fs| (the orange points)."), static=True)
    for fs, r in data.rates.items():
        base = f"/fig4/fs_{fs:g}Hz"
        amp_hi = nice_range(0.0, float(np.max(r.ft_amplitude)) * 1.1)[1]
        fig = Figure(rr, f"{base}/ft", (0.0, fs / 2), (-0.15 * amp_hi, amp_hi), "frequency (Hz)",
                     "FT amplitude (1 per line)", rec=rec)
        fig.axes(legend=[("FT", (80, 140, 255)), ("true lines", (160, 160, 160)),
                         ("folded lines", (240, 140, 30))], static=True)
        fig.lines("amplitude", [(r.ft_f_hz, r.ft_amplitude)], [(80, 140, 255)], width=1.2, static=True)
        inside = data.lines_hz[data.lines_hz <= fs / 2]
        fig.points("true_lines", inside, np.full(inside.size, -0.05 * amp_hi), (160, 160, 160),
                   radius=2.0, static=True)
        fig.points("folded", r.folded_hz, np.full(r.folded_hz.size, -0.1 * amp_hi), (240, 140, 30),
                   radius=2.0, static=True)
        for w, (f, t, s) in sorted(r.stft.items()):
            db = 20 * np.log10(np.maximum(s.T, 1e-6))                      # (nf, nt)
            top = float(np.ceil(np.max(db) / 10) * 10)
            fig = Figure(rr, f"{base}/stft_{w}", (float(t[0]), float(t[-1])), (0.0, fs / 2),
                         "time (s)", "frequency (Hz)", rec=rec)
            fig.axes(static=True)
            fig.image("image", db[::-1], top - 80.0, top, "magnitude (dB)", static=True)
        c = np.abs(r.cwt_coefs).T                                         # (scales, n)
        fig = Figure(rr, f"{base}/cwt", (float(r.t_s[0]), float(r.t_s[-1])), (0.5, c.shape[0] + 0.5),
                     "time (s)", "wavelet scale", rec=rec)
        fig.axes(static=True)
        fig.image("image", c[::-1], 0.0, float(np.max(c)), "|C|", static=True)
    rec.disconnect()

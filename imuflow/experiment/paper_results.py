"""The paper's other results from the same code (Ma, Zheng & Wu 2007, sections 2-4).

Provides

- :func:`fig3_and_tables`: Fig. 3 (a simulated 7 h static record of the paper's MIMU and its
  Allan deviations) and Tables 3 and 4 (identified against the paper's values);
- :func:`fig4_png`: Fig. 4 (FT / STFT / CWT of a sum of sines, and aliasing);
- :func:`fig6_png`: Fig. 6 (wavelet de-noising at levels 3-5 on a static gyro record);
- :func:`noise_table`: what the pre-processing does to the noise of a static record
  (per-sample standard deviation against the Allan deviation at 1 s and 10 s);
- :func:`paper_figures`: all of them, for the report's section "The paper's other results".

Figures: matplotlib on the Agg canvas (:func:`imuflow.experiment.figures.new_figure`).
Units: deg/s and m/s^2 in the figures and tables of the static record, SI inside.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from imuflow.experiment import chains as C
from imuflow.experiment import environments as E
from imuflow.experiment.figures import new_figure


def _static_sim(hours, seed, imu="paper"):
    from imuflow.sim.scenario import Simulator

    return Simulator({"scenario": "static", "seed": int(seed), "gnss": None, "imu": imu,
                      "duration_s": float(hours) * 3600.0})


def fig3_and_tables(img_dir, hours=7.0, seed=7, progress=None, dpi=100):
    """The simulated static test: Fig. 3 PNG, Tables 3 and 4, and the first minute of raw
    gyro x (for Fig. 6).

    ``ratios`` and ``bounds`` give, per term (``"gyro N"``, ...), the identified value and its
    68 % bounds over the paper's value.

    The record is the one behind ``recordings/paper-static/allan_model.json`` (the paper's
    IMU, static, seed 7, 7 h at 100 Hz), streamed through
    :func:`imuflow.allan.offline.analyse_stream` in bounded memory; the time series panels
    show 1 s means (the paper: "sampled at 100 Hz, recorded once per second").
    """
    from imuflow.allan import report as areport
    from imuflow.allan.offline import analyse_stream

    sim = _static_sim(hours, seed)
    means_g, means_a = [], []
    first = {}
    t0 = time.perf_counter()

    def chunks():
        for c in sim.chunks(100.0):
            imu = c["imu"]
            if not first:
                first["gyro"] = imu["gyro"][:, 0].copy()
            k = len(imu["t_ns"]) // 100 * 100
            means_g.append(imu["gyro"][:k, 0].reshape(-1, 100).mean(1))
            means_a.append(imu["accel"][:k, 0].reshape(-1, 100).mean(1))
            if progress is not None:
                progress(len(imu["t_ns"]))
            yield imu["t_ns"], imu["gyro"], imu["accel"]

    result = analyse_stream(chunks(), E.FS_HZ)
    seconds = time.perf_counter() - t0
    from imuflow.units import DEG_PER_S

    g1 = np.concatenate(means_g) / DEG_PER_S
    a1 = np.concatenate(means_a)
    th = np.arange(g1.size) / 3600.0
    fig = new_figure(11, 7.5)
    ax = fig.subplots(2, 2)
    ax[0, 0].plot(th, g1, lw=0.3, color="0.3")
    ax[0, 0].set(title="(a) gyro x, static, 1 s means", xlabel="time [h]", ylabel="rate [deg/s]")
    ax[0, 1].plot(th, a1, lw=0.3, color="0.3")
    ax[0, 1].set(title="(b) accelerometer x, static, 1 s means", xlabel="time [h]",
                 ylabel="specific force [m/s²]")
    for p, sensor, scale, unit in ((ax[1, 0], "gyro", DEG_PER_S, "deg/s"), (ax[1, 1], "accel", 1.0, "m/s²")):
        for c, axr in zip(("tab:blue", "tab:orange", "tab:green"),
                          [a for a in result.axes if a.sensor == sensor]):
            ok = np.isfinite(axr.adev) & (axr.adev > 0)
            t = axr.taus[ok]
            p.fill_between(t, axr.lo[ok] / scale, axr.hi[ok] / scale, color=c, alpha=0.2, lw=0)
            p.loglog(t, axr.adev[ok] / scale, "o-", ms=2.5, lw=1, color=c, label=axr.axis)
            tt = np.geomspace(t[0], t[-1], 100)
            p.loglog(tt, axr.model_adev(tt) / scale, color=c, lw=0.7, alpha=0.7)
        p.axvline(1000.0, color="0.5", lw=0.6, ls=":")
        p.set(xlabel="cluster time τ [s]", ylabel=f"Allan deviation [{unit}]")
        p.grid(alpha=0.3, which="both")
        p.legend(fontsize=7)
    ax[1, 0].set_title("(c) gyro Allan deviation: slopes −1/2 (N), 0 (B), +1/2 (K); fitted model thin",
                       fontsize=9)
    ax[1, 1].set_title("(d) accelerometer Allan deviation: slopes −1/2 (N), 0 (B)", fontsize=9)
    fig.suptitle(f"Fig. 3 analogue: simulated static test of the paper's MIMU, {hours:g} h at "
                 f"100 Hz (seed {seed}); bands: 68 % confidence; dotted: 1000 s", fontsize=10)
    png = Path(img_dir) / "fig3_static_allan.png"
    fig.savefig(png, dpi=dpi)
    gx, axx = result.axis("gyro_x"), result.axis("accel_x")
    paper = {"gyro N": (gx, "N", 0.0325 * DEG_PER_S), "gyro B": (gx, "B", 0.024 * DEG_PER_S),
             "gyro K": (gx, "K", 0.0015 * DEG_PER_S), "accel N": (axx, "N", 0.0076),
             "accel B": (axx, "B", 0.00354)}
    ratios = {k: ax_.terms[t].value / v for k, (ax_, t, v) in paper.items()}
    bounds = {k: (ax_.terms[t].lo / v, ax_.terms[t].hi / v) for k, (ax_, t, v) in paper.items()}
    prior_match = None
    try:
        import json

        pd = json.loads(C.PRIOR_MODEL.read_text())
        pd = pd.get("result", pd)
        pg = next(a for a in pd["axes"] if a["axis"] == "gyro_x")
        prior_match = max(abs(pg["terms"][t]["value"] / gx.terms[t].value - 1) for t in ("N", "B", "K"))
    except (OSError, ValueError, KeyError, StopIteration, ZeroDivisionError, TypeError):
        pass
    return {"png": str(png), "tables": areport.paper_tables(result), "result": result,
            "seconds": seconds, "gyro_x_first": first.get("gyro"), "hours": hours, "seed": seed,
            "ratios": ratios, "bounds": bounds, "prior_match": prior_match}


def fig4_png(img_dir, dpi=90):
    from imuflow.paper.fig4 import compute_fig4, folded_frequency, plot_fig4

    data = compute_fig4()
    png = plot_fig4(data, Path(img_dir) / "fig4_ft_stft_cwt.png", dpi=dpi)
    folded = {fs: folded_frequency([49.0, 51.0, 89.0], fs).tolist() for fs in (100.0, 50.0)}
    return {"png": png, "folded": folded}


def fig6_png(gyro, img_dir, seconds=30.0, dpi=90):
    from imuflow.paper.fig6 import compute_fig6, plot_fig6

    n = int(seconds * E.FS_HZ)
    data = compute_fig6(np.asarray(gyro[:n], float), E.FS_HZ)
    png = plot_fig6(data, Path(img_dir) / "fig6_wavelet_levels.png", dpi=dpi)
    return {"png": png, "std_raw": data.std_raw, "std": dict(data.std_denoised)}


def noise_table(envs=("white", "white+above", "white+aliased", "paper"), seconds=600.0, seed=3):
    """What each pre-processing step does to a static record: per-sample standard deviation
    and the overlapping Allan deviation at 1 s (= N for white noise) and 10 s, gyro x.

    Returns ``{env: {chain: {"std", "adev_1s", "adev_10s"}}}`` in deg/s (and deg/s at the
    taus; ADEV(1 s) in deg/s equals N in deg/sqrt(s))."""
    from imuflow.allan.deviation import oadev
    from imuflow.units import DEG_PER_S

    out = {}
    for env in envs:
        sim = _static_sim(seconds / 3600.0, seed, E.ENVIRONMENTS[env]["imu"])
        d = sim.run()
        x = np.column_stack([d["imu"]["gyro"], d["imu"]["accel"]])
        t = d["imu"]["t_ns"]
        row = {}
        for chain in ("A", "lpf", "wden", "B"):
            c = C.CHAINS[chain]
            tt, y = t, x
            if c.prefilter:
                tt, y = C.prefilter(tt, y)
            if c.wavelet:
                tt, y = C.wavelet(tt, y)
            g = y[500:-500, 0]        # away from the start-up transients
            dev = oadev(g, E.FS_HZ, [1.0, 10.0]).dev
            row["raw" if chain == "A" else chain] = {"std": float(np.std(g) / DEG_PER_S),
                                                     "adev_1s": float(dev[0] / DEG_PER_S),
                                                     "adev_10s": float(dev[1] / DEG_PER_S)}
        # the chain with the de-noiser's sigma per level (not the pipeline's rule: a check)
        tt, y = C.prefilter(t, x)
        tt, y = C.wavelet(tt, y, params={**C.WAVELET, "sigma": "level-dependent"})
        g = y[500:-500, 0]
        dev = oadev(g, E.FS_HZ, [1.0, 10.0]).dev
        row["B, level-dependent σ"] = {"std": float(np.std(g) / DEG_PER_S), "adev_1s": float(dev[0] / DEG_PER_S),
                                       "adev_10s": float(dev[1] / DEG_PER_S)}
        out[env] = row
    return out


def paper_figures(img_dir, *, static_hours=7.0, progress=None, noise=True):
    """Everything for the section "The paper's other results" (see module docstring)."""
    img_dir = Path(img_dir)
    img_dir.mkdir(parents=True, exist_ok=True)
    ex = {}
    t0 = time.perf_counter()
    ex["fig3"] = fig3_and_tables(img_dir, static_hours, progress=progress)
    ex["fig6"] = fig6_png(ex["fig3"]["gyro_x_first"], img_dir)
    ex["fig4"] = fig4_png(img_dir)
    if noise:
        ex["noise"] = noise_table()
    ex["seconds"] = time.perf_counter() - t0
    return ex

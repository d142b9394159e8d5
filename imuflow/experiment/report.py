"""Tables, figures and the Markdown report of the paper's experiment (Ma, Zheng & Wu 2007).

Provides

- :func:`aggregate`: per-variant statistics over seeds (mean, standard deviation with
  ddof = 1, RMS) of the paper's figures: the horizontal RMS error while GNSS is valid, and the
  latitude (north), longitude (east) and altitude errors at the end of the 120-150 s outage;
- :func:`headline_table`, :func:`variants_table`, :func:`free_inertial_table`: Markdown
  tables (the first beside the paper's own numbers, :data:`PAPER_FIG7`);
- :func:`plot_fig7`: the analogue of the paper's Fig. 7 (position errors against time, A and
  B, the outage shaded); :func:`plot_variants`: outage-end error per variant;
- :func:`paper_figures`: the paper's other results from the same code: Fig. 3 (a simulated
  7 h static record and its Allan deviations), Tables 3 and 4 (identified against the
  paper's), Fig. 4 (FT / STFT / CWT and aliasing), Fig. 6 (wavelet levels 3-5 on a static
  gyro record), and a measurement of what the pre-processing does to the noise (per-sample
  standard deviation against the Allan deviation at 1 s and 10 s);
- :func:`write_rrd`: the Fig. 7 series to a Rerun recording;
- :func:`write_report`: the Markdown report.

Figures: matplotlib with the Agg canvas (no display, no global backend change), PNGs kept
small (about 100 dpi). Units: m, s; deg/s and m/s^2 in the figures of the static record.
"""

from __future__ import annotations

import math
import platform
import time
from pathlib import Path

import numpy as np

from imuflow.experiment import runner as R

PAPER_FIG7 = {
    "gnss_h": (10.0, 8.0), "lat": (200.0, 50.0), "lon": (300.0, 50.0), "alt": (200.0, 50.0),
    "hor": (math.hypot(200.0, 300.0), math.hypot(50.0, 50.0)),
}
"""The paper's section 5 figures (m): (direct, pre-processed). ``hor`` is derived here from
its latitude and longitude figures; the paper does not print it."""

METRICS = {
    "gnss_h": "horizontal RMS error while GNSS is valid",
    "lat": "latitude (north) error at the outage end",
    "lon": "longitude (east) error at the outage end",
    "alt": "altitude error at the outage end",
    "hor": "horizontal error at the outage end",
}


def _figure(w, h):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


# --- statistics -------------------------------------------------------------------------------

def per_seed(results, variant):
    """Per-seed metric arrays of one variant: gnss_h, lat, lon, alt (absolute, m), hor,
    sigma (filter 1-sigma N, E, D at the outage end, (n, 3)), ned (signed, (n, 3)), nees,
    rejected."""
    rows = [r["runs"][variant] for r in results if variant in r["runs"]]
    ned = np.array([x["outage"]["ned_m"] if x["outage"] else [np.nan] * 3 for x in rows], float)
    sig = np.array([x["outage"]["sigma_ned_m"] if x["outage"] else [np.nan] * 3 for x in rows], float)
    return {"gnss_h": np.array([x["rms_horizontal_gnss_m"] for x in rows], float),
            "lat": np.abs(ned[:, 0]), "lon": np.abs(ned[:, 1]), "alt": np.abs(ned[:, 2]),
            "hor": np.hypot(ned[:, 0], ned[:, 1]), "ned": ned, "sigma": sig,
            "nees": np.array([x["mean_nees"] for x in rows], float),
            "rejected": np.array([x["fixes_rejected"] for x in rows], float)}


def _stats(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"mean": math.nan, "std": math.nan, "rms": math.nan, "n": 0}
    return {"mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
            "rms": float(np.sqrt(np.mean(x ** 2))), "n": int(x.size)}


def aggregate(results, variants):
    """``{variant: {metric: stats}}`` with stats ``mean, std, rms, n``; also ``ned_rms``
    (RMS over seeds of the signed N, E, D errors), ``sigma_rms`` (RMS of the filter's
    1-sigma), ``nees`` and ``rejected`` means."""
    out = {}
    for v in variants:
        p = per_seed(results, v)
        a = {m: _stats(p[m]) for m in METRICS}
        a["ned_rms"] = np.sqrt(np.nanmean(p["ned"] ** 2, axis=0)).tolist()
        a["sigma_rms"] = np.sqrt(np.nanmean(p["sigma"] ** 2, axis=0)).tolist()
        a["nees"] = float(np.nanmean(p["nees"]))
        a["rejected"] = float(np.nanmean(p["rejected"]))
        out[v] = a
    return out


def paired(results, va, vb, metric):
    """Paired difference B - A over the seeds both have: mean, standard error, and the count
    of seeds where B is lower."""
    a, b = per_seed(results, va)[metric], per_seed(results, vb)[metric]
    d = b - a
    d = d[np.isfinite(d)]
    n = d.size
    se = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"mean": float(d.mean()) if n else math.nan, "se": se,
            "b_lower": int(np.sum(d < 0)), "n": n}


def _pm(s, nd=1):
    return f"{s['mean']:.{nd}f} ± {s['std']:.{nd}f}"


def _pct(new, old):
    return 100.0 * (new - old) / old if old else math.nan


# --- tables -----------------------------------------------------------------------------------

def headline_table(results, agg, va="paper/A", vb="paper/B"):
    """The paper's comparison beside ours (Markdown)."""
    lines = ["| quantity (m) | paper: A | paper: B | paper: change | here: A (mean ± std) | "
             "here: B (mean ± std) | here: change of the means | paired B − A (mean ± s.e.) | "
             "seeds with B lower |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for m, label in METRICS.items():
        pa, pb = PAPER_FIG7[m]
        sa, sb = agg[va][m], agg[vb][m]
        pr = paired(results, va, vb, m)
        derived = " (derived)" if m == "hor" else ""
        lines.append(f"| {label} | {pa:.0f}{derived} | {pb:.0f}{derived} | {_pct(pb, pa):+.0f} % | "
                     f"{_pm(sa, 2 if m == 'gnss_h' else 1)} | {_pm(sb, 2 if m == 'gnss_h' else 1)} | "
                     f"{_pct(sb['mean'], sa['mean']):+.1f} % | {pr['mean']:+.{3 if m == 'gnss_h' else 2}f} ± "
                     f"{pr['se']:.{3 if m == 'gnss_h' else 2}f} | "
                     f"{pr['b_lower']}/{pr['n']} |")
    return "\n".join(lines)


def variants_table(agg, variants):
    """Every variant: the paper's figures, the filter's own 1-sigma, gate rejections."""
    lines = ["| variant | chain | GNSS valid: horizontal RMS | outage end: lat (N) | lon (E) | alt | "
             "horizontal | vs env/A | filter 1σ N/E at outage end (RMS) | NEES (6 states) | "
             "fixes rejected |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v in variants:
        env, chain = v.split("/")
        a = agg[v]
        base = agg.get(f"{env}/A")
        ch = _pct(a["hor"]["mean"], base["hor"]["mean"]) if base else math.nan
        lines.append(f"| {v} | {R.CHAINS[chain].label} | {_pm(a['gnss_h'], 2)} | {_pm(a['lat'])} | "
                     f"{_pm(a['lon'])} | {_pm(a['alt'])} | {_pm(a['hor'])} | "
                     f"{'' if chain == 'A' else f'{ch:+.0f} %'} | "
                     f"{a['sigma_rms'][0]:.1f} / {a['sigma_rms'][1]:.1f} | {a['nees']:.1f} | "
                     f"{a['rejected']:.1f} |")
    return "\n".join(lines)


def free_inertial_summary(results, envs):
    """Per environment: RMS over seeds (N, E, D) of the free-inertial runs and the closed
    forms for the environment's IMU model."""
    from imuflow.sim.imu_errors import ImuErrorParams

    out = {}
    for env in envs:
        fr = [r["env"][env].get("free_inertial_ned_m") for r in results if env in r["env"]]
        fr = [f for f in fr if f]
        if not fr:
            continue
        runs = {k: np.sqrt(np.mean(np.array([f[k] for f in fr]) ** 2, axis=0)).tolist()
                for k in fr[0]}
        cf = R.free_inertial_closed_form(ImuErrorParams.from_dict(R.ENVIRONMENTS[env]["imu"]))
        gn = [r["env"][env]["gnss"] for r in results if env in r["env"]]
        out[env] = {"runs": runs, "closed_form": cf, "n": len(fr),
                    "gnss_fix_horizontal_rms_m": float(np.sqrt(np.mean([g["horizontal_rms_m"] ** 2 for g in gn]))),
                    "gnss_fix_down_rms_m": float(np.sqrt(np.mean([g["down_rms_m"] ** 2 for g in gn])))}
    return out


def _ned(v, nd=1):
    return " / ".join(f"{x:.{nd}f}" for x in v)


def free_inertial_table(fsum, agg):
    lines = ["| environment | closed form, state and sensor errors exact at 120 s | free-inertial run, same | "
             "same on the pre-processed IMU | closed form, state exact, sensor errors unknown | "
             "free-inertial run, same | fusion A at 150 s (RMS) | fusion B at 150 s (RMS) | "
             "filter B 1σ at 150 s |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for env, f in fsum.items():
        cf = f["closed_form"]
        a, b = agg.get(f"{env}/A"), agg.get(f"{env}/B")
        lines.append(
            f"| {env} | {_ned(cf['sensor_known']['ned_m'])} | {_ned(f['runs']['raw_sensor_known'])} | "
            f"{_ned(f['runs']['pre_sensor_known']) if 'pre_sensor_known' in f['runs'] else '—'} | "
            f"{_ned(cf['sensor_unknown']['ned_m'])} | {_ned(f['runs']['raw_sensor_unknown'])} | "
            f"{_ned(a['ned_rms']) if a else '—'} | {_ned(b['ned_rms']) if b else '—'} | "
            f"{_ned(b['sigma_rms']) if b else '—'} |")
    return "\n".join(lines)


def state_at_outage(results, variants):
    """RMS over seeds of the fusion's errors at 120 s and of the decomposition runs."""
    from imuflow.units import DEG, DEG_PER_S, MG

    out = {}
    for v in variants:
        rows = [r["runs"][v] for r in results if v in r["runs"]]
        st = [x["at_outage_start"] for x in rows if x.get("at_outage_start")]
        dc = [x["decomposition"] for x in rows if x.get("decomposition")]
        if not st:
            continue

        def rms(key, scale):
            a = np.array([x[key] for x in st], float) / scale
            return np.sqrt(np.mean(a ** 2, axis=0)).tolist()

        d = {"heading_deg": rms("att", DEG)[2], "tilt_deg": rms("att", DEG)[:2],
             "gyro_bias_deg_s": rms("gyro_bias", DEG_PER_S), "accel_bias_mg": rms("accel_bias", MG),
             "vel_mps": rms("vel", 1.0)}
        for k in ("bias_estimates", "nav_state", "fusion"):
            if dc:
                a = np.array([x[k] for x in dc], float)
                d[k] = float(np.sqrt(np.mean(a[:, 0] ** 2 + a[:, 1] ** 2)))
        out[v] = d
    return out


def state_table(sat, agg, fsum):
    lines = ["| variant | heading error (deg) | tilt error N / E (deg) | gyro bias error x / y / z (deg/s) | "
             "accel bias error x / y / z (mg) | free-inertial from the filter's state and biases (check) | "
             "true state, filter's biases | filter's state, true biases | everything true (sensor known) | "
             "fusion at 150 s |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v, d in sat.items():
        env = v.split("/")[0]
        fr = fsum.get(env, {}).get("runs", {}).get("raw_sensor_known")
        ref = math.hypot(fr[0], fr[1]) if fr else math.nan
        lines.append(f"| {v} | {d['heading_deg']:.1f} | {_ned(d['tilt_deg'], 2)} | {_ned(d['gyro_bias_deg_s'], 3)} | "
                     f"{_ned(d['accel_bias_mg'], 2)} | {d.get('fusion', math.nan):.1f} | "
                     f"{d.get('bias_estimates', math.nan):.1f} | {d.get('nav_state', math.nan):.1f} | {ref:.1f} | "
                     f"{math.hypot(*agg[v]['ned_rms'][:2]):.1f} |")
    return "\n".join(lines)


def closed_form_terms_table(cf):
    lines = ["| term | exact sensor at start: N / E / D (m) | unknown sensor: N / E / D (m) |",
             "|---|---:|---:|"]
    names = list(dict.fromkeys(list(cf["sensor_unknown"]["terms"]) + list(cf["sensor_known"]["terms"])))
    for n in names:
        k = cf["sensor_known"]["terms"].get(n)
        u = cf["sensor_unknown"]["terms"].get(n)
        lines.append(f"| {n.replace('_', ' ')} | {_ned(k) if k else '0'} | {_ned(u) if u else '0'} |")
    lines.append(f"| **total (root sum of squares)** | {_ned(cf['sensor_known']['ned_m'])} | "
                 f"{_ned(cf['sensor_unknown']['ned_m'])} |")
    return "\n".join(lines)


# --- figures ----------------------------------------------------------------------------------

def _series(results, variant):
    rows = [r["runs"][variant] for r in results if variant in r["runs"] and "ned_m" in r["runs"][variant]]
    if not rows:
        return None, None
    n = min(len(x["t_s"]) for x in rows)
    t = np.asarray(rows[0]["t_s"][:n], float)
    ned = np.stack([np.asarray(x["ned_m"][:n], float) for x in rows])   # (seeds, n, 3)
    return t, ned


def _nanrms(c):
    """RMS over the first axis, ignoring NaN (NaN where a column has no finite value)."""
    ok = np.isfinite(c)
    n = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(np.where(ok, c, 0.0).__pow__(2).sum(axis=0) / n)


def plot_fig7(results, png, va="paper/A", vb="paper/B", dpi=85):
    """Position error against time, A and B: every seed thin, the RMS over seeds dashed; the
    outage shaded. Panels: latitude (north), longitude (east), altitude (up), horizontal, and
    the outage on log axes with the free-inertial closed forms and the paper's figures."""
    fig = _figure(10, 11.5)
    axes = fig.subplots(5, 1, gridspec_kw={"height_ratios": [1, 1, 1, 1, 1.4]})
    names = ["latitude (north) error [m]", "longitude (east) error [m]", "altitude error [m]",
             "horizontal error [m]"]
    zoom = axes[4]
    for v, color, tag in ((va, "tab:red", "A: direct"), (vb, "tab:blue", "B: pre-processed")):
        t, ned = _series(results, v)
        if t is None:
            continue
        comps = [ned[..., 0], ned[..., 1], -ned[..., 2], np.hypot(ned[..., 0], ned[..., 1])]
        for ax, c in zip(axes[:4], comps):
            for row in c:
                ax.plot(t, row, color=color, lw=0.4, alpha=0.25)
            rms = _nanrms(c)
            ax.plot(t, rms, color=color, lw=1.6, ls="-" if ax is axes[3] else "--",
                    label=f"{tag} ({v}): RMS over {c.shape[0]} seeds")
            if ax is not axes[3]:
                ax.plot(t, -rms, color=color, lw=1.6, ls="--")
        sel = (t >= R.OUTAGE_S[0] - 5) & (t <= R.OUTAGE_S[1] + 5)
        zoom.semilogy(t[sel], _nanrms(comps[3])[sel], color=color, lw=1.8, label=f"{tag}: RMS over seeds")
    for ax, n in zip(axes[:4], names):
        ax.axvspan(*R.OUTAGE_S, color="0.6", alpha=0.25, lw=0)
        ax.set_ylabel(n, fontsize=8)
        ax.grid(alpha=0.3)
        ax.set_xlim(0, 300)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[3].set_xlabel("flight time [s]  (GNSS lost 120-150 s, shaded)", fontsize=8)
    # the outage on log axes: closed forms and the paper's numbers
    taus = np.linspace(1.0, R.OUTAGE_S[1] - R.OUTAGE_S[0], 15)
    known, unknown = [], []
    for tau in taus:
        cf = R.free_inertial_closed_form(T=float(tau), n=200)
        known.append(cf["sensor_known"]["horizontal_rms_m"])
        unknown.append(cf["sensor_unknown"]["horizontal_rms_m"])
    zoom.semilogy(R.OUTAGE_S[0] + taus, known, "k:", lw=1.2,
                  label="free-inertial closed form, state and sensor errors exact at 120 s")
    zoom.semilogy(R.OUTAGE_S[0] + taus, unknown, "k-.", lw=1.2,
                  label="free-inertial closed form, sensor errors unknown (no estimation)")
    zoom.plot([R.OUTAGE_S[1]], [PAPER_FIG7["hor"][0]], "v", color="tab:red", ms=9,
              label="the paper's A at 150 s (from its 200 m lat, 300 m lon)")
    zoom.plot([R.OUTAGE_S[1]], [PAPER_FIG7["hor"][1]], "v", color="tab:blue", ms=9,
              label="the paper's B at 150 s (50 m, 50 m)")
    zoom.axvspan(*R.OUTAGE_S, color="0.6", alpha=0.25, lw=0)
    zoom.set_ylim(0.5, 1000)
    zoom.set_xlim(R.OUTAGE_S[0] - 5, R.OUTAGE_S[1] + 5)
    zoom.set_ylabel("horizontal error [m]", fontsize=8)
    zoom.set_xlabel("flight time [s]: the outage", fontsize=8)
    zoom.grid(alpha=0.3, which="both")
    zoom.legend(fontsize=7, loc="upper left")
    fig.suptitle("Fig. 7 analogue: position errors of the GNSS/INS fusion, direct (A) against "
                 "pre-processed (B); thin: each seed; dashed: ± RMS over seeds", fontsize=10)
    fig.savefig(png, dpi=dpi)
    return str(png)


def plot_variants(agg, variants, png, dpi=100):
    """Horizontal error at the outage end per variant (mean ± std over seeds), grouped by
    environment; the free-inertial closed form as a reference line per environment."""
    envs = list(dict.fromkeys(v.split("/")[0] for v in variants))
    chains = list(dict.fromkeys(v.split("/")[1] for v in variants))
    fig = _figure(10, 4.2)
    ax = fig.subplots()
    w = 0.8 / max(len(chains), 1)
    colors = {"A": "tab:red", "A+allan": "tab:orange", "lpf": "tab:green", "wden": "tab:purple",
              "B": "tab:blue"}
    for j, c in enumerate(chains):
        xs, ys, es = [], [], []
        for i, e in enumerate(envs):
            v = f"{e}/{c}"
            if v in agg:
                xs.append(i + (j - (len(chains) - 1) / 2) * w)
                ys.append(agg[v]["hor"]["mean"])
                es.append(agg[v]["hor"]["std"])
        ax.bar(xs, ys, w, yerr=es, capsize=2, color=colors.get(c, None), label=f"{c}: {R.CHAINS[c].label}")
    ax.set_xticks(range(len(envs)))
    ax.set_xticklabels(envs, fontsize=8)
    ax.set_ylabel("horizontal error at 150 s [m]")
    ax.set_yscale("log")
    if "paper" in envs:
        i = envs.index("paper")
        ax.plot([i - 0.4, i + 0.4], [PAPER_FIG7["hor"][0]] * 2, color="tab:red", ls=":", lw=1.5,
                label="the paper's A (361 m, from 200 m lat and 300 m lon)")
        ax.plot([i - 0.4, i + 0.4], [PAPER_FIG7["hor"][1]] * 2, color="tab:blue", ls=":", lw=1.5,
                label="the paper's B (71 m)")
    top = max([agg[v]["hor"]["mean"] + agg[v]["hor"]["std"] for v in variants if v in agg] + [PAPER_FIG7["hor"][0]])
    ax.set_ylim(5, top * 8)
    ax.grid(axis="y", alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=3, loc="upper center")
    ax.set_title("Horizontal error at the end of the outage: mean ± std over seeds, per IMU "
                 "environment and chain", fontsize=10)
    fig.savefig(png, dpi=dpi)
    return str(png)


# --- the paper's other results ------------------------------------------------------------------

def _static_sim(hours, seed, imu="paper"):
    from imuflow.sim.scenario import Simulator

    return Simulator({"scenario": "static", "seed": int(seed), "gnss": None, "imu": imu,
                      "duration_s": float(hours) * 3600.0})


def fig3_and_tables(img_dir, hours=7.0, seed=7, progress=None, dpi=100):
    """The simulated static test: Fig. 3 PNG, Tables 3 and 4, and the first minute of raw
    gyro x (for Fig. 6).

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

    result = analyse_stream(chunks(), R.FS_HZ)
    seconds = time.perf_counter() - t0
    from imuflow.units import DEG_PER_S

    g1 = np.concatenate(means_g) / DEG_PER_S
    a1 = np.concatenate(means_a)
    th = np.arange(g1.size) / 3600.0
    fig = _figure(11, 7.5)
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
    prior_match = None
    try:
        import json

        pd = json.loads(R.PRIOR_MODEL.read_text())
        pd = pd.get("result", pd)
        pg = next(a for a in pd["axes"] if a["axis"] == "gyro_x")
        prior_match = max(abs(pg["terms"][t]["value"] / gx.terms[t].value - 1) for t in ("N", "B", "K"))
    except (OSError, ValueError, KeyError, StopIteration, ZeroDivisionError, TypeError):
        pass
    return {"png": str(png), "tables": areport.paper_tables(result), "result": result,
            "seconds": seconds, "gyro_x_first": first.get("gyro"), "hours": hours, "seed": seed,
            "ratios": ratios, "prior_match": prior_match}


def fig4_png(img_dir, dpi=90):
    from imuflow.paper.fig4 import compute_fig4, folded_frequency, plot_fig4

    data = compute_fig4()
    png = plot_fig4(data, Path(img_dir) / "fig4_ft_stft_cwt.png", dpi=dpi)
    folded = {fs: folded_frequency([49.0, 51.0, 89.0], fs).tolist() for fs in (100.0, 50.0)}
    return {"png": png, "folded": folded}


def fig6_png(gyro, img_dir, seconds=30.0, dpi=90):
    from imuflow.paper.fig6 import compute_fig6, plot_fig6

    n = int(seconds * R.FS_HZ)
    data = compute_fig6(np.asarray(gyro[:n], float), R.FS_HZ)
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
        sim = _static_sim(seconds / 3600.0, seed, R.ENVIRONMENTS[env]["imu"])
        d = sim.run()
        x = np.column_stack([d["imu"]["gyro"], d["imu"]["accel"]])
        t = d["imu"]["t_ns"]
        row = {}
        for chain in ("A", "lpf", "wden", "B"):
            c = R.CHAINS[chain]
            tt, y = t, x
            if c.prefilter:
                tt, y = R.prefilter(tt, y)
            if c.wavelet:
                tt, y = R.wavelet(tt, y)
            g = y[500:-500, 0]        # away from the start-up transients
            dev = oadev(g, R.FS_HZ, [1.0, 10.0]).dev
            row["raw" if chain == "A" else chain] = {"std": float(np.std(g) / DEG_PER_S),
                                                     "adev_1s": float(dev[0] / DEG_PER_S),
                                                     "adev_10s": float(dev[1] / DEG_PER_S)}
        # the chain with the de-noiser's sigma per level (not the pipeline's rule: a check)
        tt, y = R.prefilter(t, x)
        tt, y = R.wavelet(tt, y, params={**R.WAVELET, "sigma": "level-dependent"})
        g = y[500:-500, 0]
        dev = oadev(g, R.FS_HZ, [1.0, 10.0]).dev
        row["B, level-dependent σ"] = {"std": float(np.std(g) / DEG_PER_S), "adev_1s": float(dev[0] / DEG_PER_S),
                                       "adev_10s": float(dev[1] / DEG_PER_S)}
        out[env] = row
    return out


def noise_markdown(nt):
    lines = ["| static record, gyro x | chain | per-sample std (deg/s) | Allan deviation at 1 s "
             "(deg/s = N in deg/√s for white noise) | Allan deviation at 10 s (deg/s) |",
             "|---|---|---:|---:|---:|"]
    for env, rows in nt.items():
        for chain, v in rows.items():
            lines.append(f"| {env} | {chain} | {v['std']:.4f} | {v['adev_1s']:.4f} | {v['adev_10s']:.5f} |")
    return "\n".join(lines)


def write_rrd(results, path, variants=R.HEADLINE):
    """The Fig. 7 series (per seed, and the RMS over seeds) to a Rerun recording, timeline
    ``flight_time``; entities ``/fig7/<variant>/<seed or rms>/{north,east,up,horizontal}``."""
    import rerun as rr

    rec = rr.RecordingStream("imuflow-experiment", send_properties=False)
    rec.save(str(path))
    for v in variants:
        t, ned = _series(results, v)
        if t is None:
            continue
        comps = {"north": ned[..., 0], "east": ned[..., 1], "up": -ned[..., 2],
                 "horizontal": np.hypot(ned[..., 0], ned[..., 1])}
        times = rr.TimeColumn("flight_time", duration=(t * 1e9).astype("int64").astype("timedelta64[ns]"))
        seeds = [r["seed"] for r in results if v in r["runs"]]
        for name, c in comps.items():
            for s, row in zip(seeds, c):
                rec.send_columns(f"/fig7/{v}/seed{s}/{name}", indexes=[times],
                                 columns=rr.Scalars.columns(scalars=np.nan_to_num(row)))
            rec.send_columns(f"/fig7/{v}/rms/{name}", indexes=[times],
                             columns=rr.Scalars.columns(scalars=_nanrms(c)))
    outage = ((t >= R.OUTAGE_S[0]) & (t < R.OUTAGE_S[1])).astype(float)
    rec.send_columns("/fig7/gnss_outage", indexes=[times], columns=rr.Scalars.columns(scalars=outage))
    rec.disconnect()
    return str(path)


# --- the report -------------------------------------------------------------------------------

def _rel(path, base):
    return Path(path).resolve().relative_to(Path(base).resolve()).as_posix()


def write_report(out_dir, exp, agg, fsum, extras, *, command, timings, diag=None,
                 md_name="EXPERIMENT.md"):
    """Write the Markdown report; returns its path. ``extras`` is what :func:`paper_figures`
    returned (may be empty); ``diag``: ``state`` (:func:`state_at_outage`) and ``gnss``
    (:func:`imuflow.experiment.runner.gnss_check`), optional."""
    out = Path(out_dir)
    results = exp["results"]
    variants = exp["variants"]
    n = len(exp["seeds"])
    va, vb = R.HEADLINE
    have_headline = va in agg and vb in agg
    A, B = (agg[va], agg[vb]) if have_headline else (None, None)
    cf_paper = R.free_inertial_closed_form()
    fp = fsum.get("paper")
    md = []
    w = md.append
    w("# The paper's experiment: direct Kalman integration against IMU pre-processing\n")
    w(f"Written by `{command}` on {time.strftime('%Y-%m-%d %H:%M')} ({platform.machine()}, "
      f"{_cpu_count()} CPUs, Python {platform.python_version()}). {n} seeds "
      f"({exp['seeds'][0]}..{exp['seeds'][-1]}), {len(variants)} variants, "
      f"{n * len(variants)} simulated flights of 300 s at 100 Hz in {exp['wall_s']:.1f} s "
      f"({exp['workers']} worker processes); the whole command {timings.get('total_s', math.nan):.1f} s.\n")
    w("Ma, Zheng & Wu, \"Spectral analysis and de-noising of MIMU raw measurement\", Optics and "
      "Precision Engineering 15(2), 2007, section 5: level flight due north at 300 m/s, 5000 m, "
      "from 120° E 40° N for 300 s; GPS at 1 Hz, lost from 120 s to 150 s. **A**: the raw IMU "
      "into the Kalman filter with the data-sheet noise model; **B**: optimal low-pass FIR, "
      "wavelet threshold de-noising, and the filter with the noise model identified by Allan "
      "variance. The same stages as the services (`pipelines/paper-ab.yaml` runs one seed of "
      "A and B as a graph and gives the same numbers for that seed), run in-process "
      "(`imuflow/experiment/runner.py`).\n")
    if have_headline:
        w("## The paper's figures beside ours\n")
        w(headline_table(results, agg) + "\n")
        w(f"Mean ± standard deviation over the {n} seeds of the absolute errors (the paper gives "
          "one run). \"Outage end\": the last 10 Hz output before the first fix after the "
          "outage (149.95 s). \"Paired\": B − A on the same seed, with its standard error; a "
          "difference within about two standard errors is not distinguishable from zero with "
          f"{n} seeds. GNSS valid: rows after 10 s outside 120-150 s.\n")
        pr = paired(results, va, vb, "hor")
        sig = abs(pr["mean"]) > 2 * pr["se"] if math.isfinite(pr["se"]) else False
        w("**In short.** " + _verdict(A, B, pr, sig, fp, cf_paper) + "\n")
        w("![Fig. 7 analogue](experiment/fig7_position_errors.png)\n")
    w("## What each part buys: the variants\n")
    w("Environments (the IMU the simulator makes) × chains (what runs between the IMU and the "
      "filter). Every run uses the same parameters (the rules below); nothing was tuned to the "
      "paper's numbers or to these results.\n")
    w("| environment | IMU error model |\n|---|---|")
    for e in dict.fromkeys(v.split("/")[0] for v in variants):
        w(f"| {e} | {R.ENVIRONMENTS[e]['label']} |")
    w("")
    w(variants_table(agg, variants) + "\n")
    w("\"vs env/A\": change of the mean horizontal outage-end error against the direct chain in "
      "the same environment. \"filter 1σ\": the EKF's own standard deviation there (RMS over "
      "seeds), to compare with the actual RMS (the free-inertial table below); NEES averaged "
      "over the GNSS-valid rows (6 for a consistent filter).\n")
    w("![variants](experiment/variants.png)\n")
    w(_variant_discussion(agg, variants, extras.get("noise")))
    w("### The rules\n")
    w(_rules_text())
    w("## Why the numbers differ from the paper's\n")
    w(_why_text(agg, fsum, cf_paper, extras, diag or {}))
    if extras:
        w("## The paper's other results\n")
        w(_other_results(extras, out))
    w("## Reproduce\n")
    w("```sh\n.venv/bin/imuflow experiment paper            # 20 seeds, every variant; "
      "writes recordings/runs/experiment-<time>/\n"
      ".venv/bin/imuflow experiment paper --seeds 5 --variants 'paper/*' --rrd\n"
      ".venv/bin/imuflow run pipelines/paper-ab.yaml   # seed 1 of A and B as a graph of services\n```\n")
    w("Timings of this run: " + ", ".join(f"{k.replace('_s', '')} {v:.1f} s" for k, v in timings.items()) + ".\n")
    path = out / md_name
    path.write_text("\n".join(md))
    return path


def _cpu_count():
    import os

    return os.cpu_count()


def _verdict(A, B, pr, sig, fp, cf):
    txt = (f"With GNSS, A and B are both at {A['gnss_h']['mean']:.1f} m horizontal RMS "
           f"(B − A {100 * (B['gnss_h']['mean'] / A['gnss_h']['mean'] - 1):+.1f} %), bounded by the "
           "simulated receiver, not by the IMU. At the end of the outage the horizontal error is "
           f"{A['hor']['mean']:.0f} ± {A['hor']['std']:.0f} m for A and {B['hor']['mean']:.0f} ± "
           f"{B['hor']['std']:.0f} m for B: ")
    if sig:
        txt += (f"B is {'lower' if pr['mean'] < 0 else 'higher'} by {abs(pr['mean']):.1f} ± "
                f"{pr['se']:.1f} m (paired), ")
    else:
        txt += (f"the paired difference, {pr['mean']:+.1f} ± {pr['se']:.1f} m, is not distinguishable "
                "from zero, ")
    ratio = PAPER_FIG7["hor"][0] / A["hor"]["mean"]
    txt += (f"not the paper's −80 %. Our A is {ratio:.0f} times below the paper's A, and the "
            "pre-processing does not remove what drives the drift: the gyro bias instability and "
            "the state the filter holds when GNSS is lost (next sections).")
    if fp:
        k = fp["closed_form"]["sensor_unknown"]["horizontal_rms_m"]
        txt += (f" The paper's 200-300 m are the size of a free-inertial drift with the turn-on gyro "
                f"bias (0.3 deg/s) not estimated at all: {k:.0f} m horizontal (closed form).")
    return txt


def _variant_discussion(agg, variants, noise):
    def hor(v):
        return agg[v]["hor"]["mean"] if v in agg else math.nan

    lines = ["### Reading the variants\n"]
    fold = "several-fold"
    if noise and "white" in noise and "white+aliased" in noise:
        fold = (f"from {noise['white']['raw']['adev_1s']:.4f} to {noise['white+aliased']['raw']['adev_1s']:.4f} "
                f"deg/s ({noise['white+aliased']['raw']['adev_1s'] / noise['white']['raw']['adev_1s']:.1f} times; "
                f"after the whole chain {noise['white+aliased']['B']['adev_1s']:.4f})")
    if "white/A" in agg:
        lines.append(
            f"- **White noise only** (`white/*`): the outage error is {hor('white/A'):.1f} m (A) and "
            f"{hor('white/B'):.1f} m (B), with the prefilter, the wavelet, or both within "
            f"{max(abs(hor(f'white/{c}') - hor('white/A+allan')) for c in ('lpf', 'wden', 'B') if f'white/{c}' in agg):.1f} m "
            "of the same filter on the raw IMU (`white/A+allan`). The low-pass and the "
            "de-noiser remove the noise *above* a few hertz; the position drift integrates the "
            "noise *near 0 Hz*, which both pass unchanged (the noise table below: the per-sample "
            "standard deviation falls, the Allan deviation at 1 s and 10 s does not). The A/B "
            "difference here is the noise model alone (A+allan against A).")
    if "white+above/A" in agg:
        lines.append(
            f"- **Vibration above the motion band** (`white+above/*`, 1 deg/s and 0.1 g RMS at "
            f"25-45 Hz): {hor('white+above/A'):.1f} m (A), {hor('white+above/A+allan'):.1f} m "
            f"(raw, Allan model), {hor('white+above/lpf'):.1f} m (prefilter). The "
            "strapdown integration already averages a zero-mean vibration at tens of hertz to "
            "almost nothing (its angle and velocity amplitudes are rate / 2πf), so removing it "
            "buys little in position; the prefilter's gain is in the signal itself (what a "
            "controller or a display sees), and it must not disturb the start (see the fix "
            "below).")
    if "white+aliased/A" in agg:
        lines.append(
            f"- **Vibration aliased into the band** (`white+aliased/*`, the same power at 90-110 "
            f"Hz, sampled at 100 Hz without an anti-alias filter): {hor('white+aliased/A'):.0f} m (A), "
            f"{hor('white+aliased/lpf'):.0f} m (prefilter), {hor('white+aliased/wden'):.0f} m "
            f"(wavelet), {hor('white+aliased/B'):.0f} m (both). Folded onto 0-10 Hz the "
            f"vibration *is* low-frequency noise: it raises the Allan deviation at 1 s "
            f"{fold} and no filter after the sampler can tell it from motion. The filter, whose "
            "noise model comes from a quiet static test, becomes over-confident and rejects "
            "fixes (the rejection column). Only an anti-alias filter before the sampler (or a "
            "higher sampling rate with one) prevents it.")
    if "paper/A" in agg:
        lines.append(
            f"- **The paper's IMU** (`paper/*`): {hor('paper/A'):.0f} m (A) against "
            f"{hor('paper/B'):.0f} m (B). The chains that share the Allan model "
            f"(`A+allan`, `lpf`, `wden`, `B`) agree within "
            f"{max(abs(hor(f'paper/{c}') - hor('paper/A+allan')) for c in ('lpf', 'wden', 'B') if f'paper/{c}' in agg):.1f} m; "
            "the gyro bias instability (0.024 deg/s, flat from 1 s to 1000 s) dominates the 30 s "
            "drift and lives at the frequencies no pre-processing touches.")
    if "paper+above/A" in agg or "paper+aliased/A" in agg:
        parts = [f"`{e}`: {hor(e + '/A'):.0f} m (A), {hor(e + '/B'):.0f} m (B)"
                 for e in ("paper+above", "paper+aliased") if f"{e}/A" in agg and f"{e}/B" in agg]
        lines.append("- **The paper's IMU with vibration**: " + "; ".join(parts) + ". Above the band "
                     "the vibration changes nothing against `paper/*`; aliased, it adds what it adds "
                     "to white noise, and the chains stay together.")
    if noise:
        lines.append("\nWhat the stages do to a static record (600 s, the environment's IMU, "
                     "gyro x; the first and last 5 s left out):\n")
        lines.append(noise_markdown(noise) + "\n")
    return "\n".join(lines) + "\n"


def _rules_text():
    from imuflow.dsp.lowpass import design_lowpass

    p, wv, f = R.PREFILTER, R.WAVELET, R.FUSION
    d = design_lowpass(R.FS_HZ, p["passband_hz"], p["stopband_hz"], p["ripple_db"], p["attenuation_db"],
                       method=p["method"], phase=p["phase"], max_taps=p["max_taps"], on_cap="raise")
    den = R.denoiser()
    return "\n".join([
        f"- Prefilter: Parks-McClellan ({p['method']}), {p['phase']} phase, passband "
        f"{p['passband_hz']:g} Hz (the upper edge of the motion band taken for an aircraft), stopband "
        f"{p['stopband_hz']:g} Hz, ripple {p['ripple_db']:g} dB, attenuation {p['attenuation_db']:g} dB; "
        f"order estimated ({d.numtaps} taps at 100 Hz, delay {d.delay_s * 1e3:.0f} ms compensated in "
        "the timestamps): the default pipeline's.",
        f"- Wavelet: {wv['wavelet']}, level {wv['level']} (the middle of the paper's 3-5), "
        f"{wv['threshold']} threshold (Donoho's VisuShrink), {wv['mode']}, noise sigma by MAD of "
        f"the finest details, streaming blocks of {den.block} samples with a hop of {den.hop} (the "
        "service's rule): the default pipeline's.",
        "- Noise models: A, `imuflow.ins.noise.datasheet()` (the data sheet: random drift as "
        "white noise, bias repeatability as a 1 h Gauss-Markov bias and as the initial "
        "uncertainty); B, the Allan model of the simulated 7 h static test "
        "(`recordings/paper-static/allan_model.json`, Tables 3-4 below) through "
        f"`noise_from_allan_model` with a {f['bias_tau_s']:g} s Gauss-Markov time, over the data sheet's "
        "initial bias uncertainty (what `gnss_fusion` does with the model message).",
        f"- Fusion: `gnss_fusion` defaults: alignment from the first GNSS velocity (levelling on "
        f"the last 1 s of IMU), initial attitude 1σ {'/'.join(f'{x:g}' for x in f['init_att_sigma_deg'])} deg, "
        f"χ² gate {f['gate_probability']}, covariance step {f['cov_interval_s'] * 1e3:g} ms, "
        f"output {f['output_rate_hz']:g} Hz; GNSS position and velocity with the receiver's "
        "stated accuracies.",
        "- GNSS: the simulator's default receiver (white 1/1/2 m N/E/D plus a 300 s "
        "Gauss-Markov error of 2/2/4 m, velocity 0.1/0.1/0.2 m/s); the paper states none.",
        f"- Vibration: {R.GYRO_VIB_RMS_DEG_S:g} deg/s RMS per gyro axis and "
        f"{R.ACCEL_VIB_RMS_G:g} g RMS per accelerometer axis (a round figure for a hard-mounted "
        "MEMS on an engine-driven airframe, fixed before any run), half in a line and half in a "
        f"20 Hz random band: above the band, line {R.VIBRATION['above']['line_hz']:g} Hz and "
        f"{R.VIBRATION['above']['band_hz'][0]:g}-{R.VIBRATION['above']['band_hz'][1]:g} Hz "
        "(between the prefilter's stopband edge and Nyquist); aliased, line "
        f"{R.VIBRATION['aliased']['line_hz']:g} Hz (folds to 5 Hz) and "
        f"{R.VIBRATION['aliased']['band_hz'][0]:g}-{R.VIBRATION['aliased']['band_hz'][1]:g} Hz "
        "(folds onto 0-10 Hz), applied before sampling with no anti-alias filter.",
        "- Seeds 1..N: one seed sets the IMU and the GNSS errors of a flight; every chain of an "
        "environment sees the same flight.",
        "- Evaluation: errors at the 10 Hz outputs against the simulator's truth, the first 10 s "
        "left out (the `nav_eval` defaults).\n"])


def _why_text(agg, fsum, cf, extras, diag):
    lines = []
    va = R.HEADLINE[0]
    fp = fsum.get("paper")
    A, B = agg.get("paper/A"), agg.get("paper/B")
    k, u = cf["sensor_known"], cf["sensor_unknown"]
    lines.append("### 1. Free-inertial drift of the stated error figures\n")
    lines.append(
        "A free-inertial run over 30 s from a perfect state in level flight, closed form from "
        "the IMU error model (triple integration of the pitch/roll gyro error times g, double "
        "integration of the accelerometer error; the bias instability by quadrature of the "
        "simulator's own Gauss-Markov decomposition; `free_inertial_closed_form`), and the same "
        "run made with the strapdown mechanization on the simulated IMU from the true state at "
        "120 s (`free_inertial`), RMS over the seeds (N / E / D, m):\n")
    lines.append(free_inertial_table(fsum, agg) + "\n")
    lines.append("The terms of the closed form for the paper's IMU:\n")
    lines.append(closed_form_terms_table(cf) + "\n")
    rk = fp["runs"]["raw_sensor_known"] if fp else None
    pk = fp["runs"].get("pre_sensor_known") if fp else None
    agree = ""
    if rk:
        n_runs = fp["n"]
        ratio = [rk[i] / k["ned_m"][i] for i in range(3)]
        agree = (f" The free-inertial runs give {_ned(rk)} m (RMS of {n_runs} seeds, whose own "
                 f"relative scatter is about {100 / math.sqrt(2 * n_runs):.0f} %: ratios "
                 f"{', '.join(f'{x:.2f}' for x in ratio)} to the closed form)")
        if pk:
            agree += f", and {_ned(pk)} m on the pre-processed IMU: pre-processing does not change the drift"
        agree += "."
    lines.append(
        f"- With the state *and* the sensor errors exact at 120 s, the stated figures drift "
        f"{k['ned_m'][0]:.0f} m per horizontal axis ({k['horizontal_rms_m']:.0f} m for the "
        f"horizontal vector) and {k['ned_m'][2]:.1f} m vertically in 30 s — the design note's "
        "\"about 20 m and 2 m\" — and the gyro bias instability (0.024 deg/s) is most of it." + agree)
    if fp:
        rk = fp["runs"]["raw_sensor_unknown"]
        lines.append(
            f"- With the sensor errors unknown (no filter at all), the turn-on gyro bias of the data "
            f"sheet (0.3 deg/s, 1σ) alone gives g b t³/6 = {u['terms']['gyro_turn_on'][0]:.0f} m per "
            f"horizontal axis; the runs give {rk[0]:.0f} / {rk[1]:.0f} m (N / E). That is the size of "
            "the paper's 200 m (latitude) and 300 m (longitude) for A: its direct integration "
            "behaves as if the gyro biases had not been estimated before the outage. Its 200 m "
            f"of altitude has no counterpart: the vertical channel sees the accelerometer bias "
            f"and scale factor ({u['ned_m'][2]:.0f} m closed form, first order) and the tilt's "
            f"second-order loss of gravity (the runs: {rk[2]:.0f} m); 200 m in 30 s needs a "
            "constant vertical error of 0.44 m/s² (45 mg), nine times the data sheet's worst "
            "bias figure.")
    lines.append("\n### 2. The state of the fusion when GNSS is lost\n")
    sat = diag.get("state") or {}
    if A and B and fp and sat:
        rk = fp["runs"]["raw_sensor_known"]
        ru = fp["runs"]["raw_sensor_unknown"]
        lines.append(
            "In the outage the filter is a free-inertial system: its error at 150 s is what it "
            "holds at 120 s, propagated, plus 30 s of sensor drift. Errors of the fusion at 120 s "
            "(RMS over seeds) and free-inertial runs over the outage on the same IMU (horizontal "
            "RMS at 150 s, m):\n")
        lines.append(state_table(sat, agg, fsum) + "\n")
        sa = sat.get(va)
        if sa:
            lines.append(
                f"- The free-inertial run from the filter's own state and bias estimates reproduces the "
                f"fused error (the \"check\" column against the last): in the outage the fusion is "
                f"nothing else. Knowing every sensor error exactly at 120 s, the drift would be "
                f"{math.hypot(rk[0], rk[1]):.0f} m (the sensor's own: bias instability, noise); with "
                f"nothing estimated, {math.hypot(ru[0], ru[1]):.0f} m.")
            lines.append(
                f"- The filter's bias estimates on the true navigation state give "
                f"{sa.get('bias_estimates', math.nan):.0f} m, against {math.hypot(rk[0], rk[1]):.0f} m with "
                f"the exact biases at 120 s: for the next 30 s they are about as good. Their difference "
                f"from the instantaneous true bias "
                f"({_ned(sa['gyro_bias_deg_s'][:2], 3)} deg/s on x / y) is the fast part of the bias "
                f"instability, which no estimator can carry forward: {_fast_flicker()}")
            lines.append(
                f"- The filter's navigation state on the true biases gives "
                f"{sa.get('nav_state', math.nan):.0f} m: the excess over the sensor's own drift comes "
                f"from the tilt (RMS {_ned(sa['tilt_deg'], 2)} deg) and velocity at 120 s. In straight, "
                "level flight a tilt and a horizontal accelerometer bias act alike on the velocity "
                "(the data sheet's 2 mg repeatability is 0.11 deg of tilt), so GNSS fixes the sum, not "
                "the parts; a manoeuvre before the outage would separate them, and the paper's flight "
                "has none.")
            hc = diag.get("heading")
            if hc:
                p0 = hc["paper"]
                p1 = hc["paper, no vertical turn-on bias"]
                lines.append(
                    f"- The heading is not observable either (RMS error {sa['heading_deg']:.0f} deg at "
                    f"120 s), but it does not drive the outage error: without the vertical gyro's "
                    f"turn-on bias ({p1['seeds']} seeds, A) the heading error falls from "
                    f"{p0['heading_deg']:.0f} to {p1['heading_deg']:.0f} deg while the x/y bias errors "
                    f"({_ned(p0['gyro_bias_xy_deg_s'], 3)} → {_ned(p1['gyro_bias_xy_deg_s'], 3)} deg/s) "
                    f"and the outage error ({p0['outage_horizontal_m']:.0f} → "
                    f"{p1['outage_horizontal_m']:.0f} m) stay.")
        sw = sat.get("white/A")
        fw = fsum.get("white", {}).get("runs", {}).get("raw_sensor_known")
        if sw and fw:
            lines.append(
                f"- Even with white noise only (`white/A`: no bias at all) the fused error, "
                f"{math.hypot(*agg['white/A']['ned_rms'][:2]):.0f} m, is several times the white noise's "
                f"own free-inertial drift ({math.hypot(fw[0], fw[1]):.0f} m): the filter must allow for "
                "the data sheet's biases, estimates some from noise, and carries them into the "
                f"outage ({_ned(sw['gyro_bias_deg_s'], 4)} deg/s at 120 s).")
        lines.append(
            f"\nThe filter's own 1σ at 150 s is {_ned(A['sigma_rms'][:2])} m (A, data-sheet model) "
            f"and {_ned(B['sigma_rms'][:2])} m (B, Allan model), against actual RMS errors of "
            f"{_ned(A['ned_rms'][:2])} and {_ned(B['ned_rms'][:2])} m: the Allan-tuned filter is "
            "over-confident in the outage. The reason is measurable: `noise_from_allan_model` maps the "
            "bias instability B to one first-order Gauss-Markov process (σ = 1.52 B, τ = 300 s) "
            "whose Allan peak equals the flicker floor, and such a process predicts a bias change "
            "over 30 s far smaller than flicker noise has (its power sits at all correlation times, "
            "down to seconds): " + _gm_vs_flicker() + " Matching the identified Allan curve over "
            "the outage's time scale (several Gauss-Markov states, or a process noise fitted at "
            "τ ≈ 30 s) would make B's covariance honest; by itself it would not make its error "
            "smaller.")
    lines.append("\n### 3. The GNSS error model\n")
    gc = diag.get("gnss")
    if fp and A and B:
        lines.append(
            f"The simulated receiver's fixes are off by {fp['gnss_fix_horizontal_rms_m']:.2f} m "
            f"horizontally (RMS; {fp['gnss_fix_down_rms_m']:.2f} m vertically); the fused error while "
            f"GNSS is valid is {A['gnss_h']['mean']:.2f} m (A) and {B['gnss_h']['mean']:.2f} m (B), "
            f"with a mean NEES of {A['nees']:.0f} and {B['nees']:.0f} (6 for a consistent filter).")
        if gc:
            d, wh = gc["default"], gc["white"]
            lines.append(
                f"\nThe same flights (A, {d['seeds']} seeds) with a receiver of the same stated accuracy "
                f"whose error is all white: fixes off by {wh['fix_horizontal_rms_m']:.2f} m, fused "
                f"{wh['fused_horizontal_rms_m']:.2f} m, NEES {wh['mean_nees']:.1f}; with the default "
                f"receiver {d['fix_horizontal_rms_m']:.2f} m, {d['fused_horizontal_rms_m']:.2f} m, NEES "
                f"{d['mean_nees']:.0f}. The filter averages white receiver noise away and cannot "
                "separate the receiver's slowly varying (300 s Gauss-Markov) error from the truth; "
                "taking it as white makes it over-confident. The error with GNSS is the receiver's, "
                f"not the IMU's; the outage-end error hardly moves ({wh['outage_horizontal_m']:.0f} "
                f"against {d['outage_horizontal_m']:.0f} m).")
        lines.append(
            "\nThe paper's ~10 m and ~8 m say its receiver was about a 10 m one (it states none). "
            "With fixes every second the IMU's share between fixes is centimetres, so no IMU "
            "pre-processing can take 20 % off a receiver-bound error; such a gain would have to "
            "come from the filter's tuning (measurement noise, a receiver error state).")
    lines.append("\n### 4. What low-pass filtering and de-noising do to the noise\n")
    nt = extras.get("noise") if extras else None
    if nt and "paper" in nt:
        r = nt["paper"]
        lines.append(
            f"On the paper's IMU at rest the prefilter takes the per-sample standard deviation from "
            f"{r['raw']['std']:.3f} to {r['lpf']['std']:.3f} deg/s, the wavelet alone to "
            f"{r['wden']['std']:.3f} deg/s and the whole chain to {r['B']['std']:.3f} deg/s, while the "
            f"Allan deviation at 1 s stays at {r['raw']['adev_1s']:.4f} → {r['B']['adev_1s']:.4f} deg/s "
            f"and at 10 s at {r['raw']['adev_10s']:.4f} → {r['B']['adev_10s']:.4f} deg/s. The angle "
            "random walk and the bias instability that drive the outage drift are set by the "
            "spectral density near 0 Hz, which a low-pass filter with unit gain at DC passes by "
            "construction and a threshold de-noiser keeps in its approximation coefficients. A plot "
            "of the filtered signal (the paper's Fig. 6) looks several times quieter; the navigation "
            "it integrates to is not.")
        lines.append(
            "\nThe chain also shows an interaction: after the prefilter the wavelet stage removes "
            f"little ({r['lpf']['std']:.3f} → {r['B']['std']:.3f} deg/s) although alone it removes "
            f"much ({r['raw']['std']:.3f} → {r['wden']['std']:.3f}). Donoho's threshold scales with "
            "the noise sigma estimated from the finest detail coefficients (25-50 Hz at 100 Hz), "
            "which the low-pass has emptied; the threshold falls with it. With the noise sigma "
            "estimated per level (`sigma: level-dependent`) the chain reaches "
            f"{r['B, level-dependent σ']['std']:.3f} deg/s, with the same Allan deviation "
            f"({r['B, level-dependent σ']['adev_1s']:.4f} deg/s at 1 s): better for a plot, no "
            "different for the navigation. The experiment keeps the pipeline's rule.")
    lines.append("\n### 5. Where the pre-processing does matter\n")
    lines.append(
        "- Aliased vibration is the case the paper's method is meant for, and it is the one it "
        "cannot fix after the sampler (section \"Reading the variants\").\n"
        "- A start-up detail found by this experiment: the prefilter primes its state with the "
        "first sample and shifts its output back by its delay, so 0.15 s of output precede the "
        "first raw sample. The filter levelled on those few samples at the first fix; with "
        "vibration the first sample is off by up to a g and the start tilted by degrees, and the "
        "pre-processed chain diverged (hundreds of metres in `white+above/lpf` before the fix). "
        "Fixed in `imuflow/ins/ekf.py` (`_try_align`): levelling needs the full alignment "
        "window (as the static alignment already required), so alignment waits for the next "
        "fix.\n")
    return "\n".join(lines) + "\n"


def _fast_flicker(tc_max_s=30.0):
    """Sentence: the share of the simulator's bias instability in Gauss-Markov components
    with correlation times up to ``tc_max_s``."""
    from imuflow.sim.imu_errors import ImuErrorParams, fit_bias_instability
    from imuflow.units import DEG_PER_S

    p = ImuErrorParams.paper().gyro
    tc, var, _ = fit_bias_instability(*p.bias_instability_tau_s, 1.0 / R.FS_HZ)
    fast = math.sqrt(float(np.sum(var[tc <= tc_max_s])))
    b = p.bias_instability[0] / DEG_PER_S
    return (f"in the simulator's construction of flicker noise the components with correlation "
            f"times up to {tc_max_s:g} s have a standard deviation of {fast:.2f} B = {fast * b:.3f} deg/s.")


def _gm_vs_flicker():
    """Sentence with the 30 s bias-change drift of the Allan-model GM and of the simulator's
    flicker (quadrature, as in the closed form)."""
    from imuflow.ins.earth import gravity
    from imuflow.sim.imu_errors import ImuErrorParams, fit_bias_instability
    from imuflow.units import DEG_PER_S

    T, n = 30.0, 600
    g = float(gravity(math.radians(40.0), 5000.0))
    r = (np.arange(n) + 0.5) * T / n
    w = g * (T - r) ** 2 / 2 * T / n
    r1, r2 = np.meshgrid(r, r, indexing="ij")

    def cov(s2, tc):
        return s2 * (np.exp(-abs(r1 - r2) / tc) - np.exp(-r1 / tc) - np.exp(-r2 / tc) + 1)

    terms = R.allan_terms()
    b = terms["gyro_y"]["b"]
    gm = math.sqrt(w @ cov((1.52 * b) ** 2, R.FUSION["bias_tau_s"]) @ w)
    p = ImuErrorParams.paper().gyro
    tc, var, _ = fit_bias_instability(*p.bias_instability_tau_s, 1.0 / R.FS_HZ)
    fl = math.sqrt(sum(w @ cov(v * p.bias_instability[1] ** 2, t) @ w for t, v in zip(tc, var)))
    ds = math.sqrt(w @ cov((0.3 * DEG_PER_S) ** 2, 3600.0) @ w)
    return (f"over 30 s from a known bias, the filter's process (B = {b / DEG_PER_S:.4f} deg/s "
            f"identified) drifts {gm:.1f} m per horizontal axis, the simulated flicker {fl:.1f} m "
            f"(the data-sheet model's 1 h Gauss-Markov bias of 0.3 deg/s: {ds:.1f} m).")


def _other_results(ex, out):
    lines = []
    if "fig3" in ex:
        f3 = ex["fig3"]
        lines.append("### Fig. 3 and Tables 3-4: the static test and its Allan analysis\n")
        lines.append(
            f"A static record of the paper's MIMU (Tables 2-4 as the simulator's parameters), "
            f"{f3['hours']:g} h at 100 Hz, seed {f3['seed']} — the record behind the prior model "
            f"`recordings/paper-static/allan_model.json` — simulated and analysed in bounded "
            f"memory in {f3['seconds']:.1f} s (overlapping ADEV on octave cluster times, 68 % "
            "bounds, weighted non-negative least squares of the five terms, clusters within the "
            "paper's 25 % error rule).\n")
        lines.append(f"![Fig. 3 analogue]({_rel(f3['png'], out)})\n")
        lines.append("```\n" + f3["tables"].rstrip() + "\n```\n")
        rat = f3["ratios"]
        txt = ("Identified over the paper's values (the simulator's inputs): "
               + ", ".join(f"{k} {v:.3f}" for k, v in rat.items()) + ". ")
        txt += ("N and B come back within a few per cent; where the table says \"inside: no\" "
                "for N, the paper's value lies just outside a 68 % bound that is a fraction of a "
                "per cent wide, not far from the estimate. K rests on the last octaves only, where "
                "few clusters fit in the record (the paper, too, stopped at 1000 s of an "
                "admissible 2800 s), hence its wide bounds.")
        if f3.get("prior_match") is not None:
            txt += (f" The fusion's prior model (`recordings/paper-static/allan_model.json`, made "
                    f"by `imuflow simulate` + `imuflow allan`) has gyro_x N, B, K within "
                    f"{100 * f3['prior_match']:.2g} % of this identification.")
        lines.append(txt + "\n")
    if "fig4" in ex:
        lines.append("### Fig. 4: FT, STFT and CWT of a sum of sines, and aliasing\n")
        lines.append(
            "Lines at 1, 3, ..., 89 Hz sampled at 200, 100 and 50 Hz; FT, Hamming STFT with "
            "windows of 4 and 512 samples, and the db5 CWT over scales 1-6 "
            "(`imuflow.paper.fig4`). At 200 Hz every line is where it is; at 100 Hz the lines "
            "above 50 Hz fold back onto the lines below (89 Hz appears at 11 Hz), at 50 Hz "
            "everything above 25 Hz does. The folded lines are indistinguishable from real "
            "ones in every transform: the reason the aliased vibration of the variants cannot be "
            "removed after sampling.\n")
        lines.append(f"![Fig. 4 analogue]({_rel(ex['fig4']['png'], out)})\n")
    if "fig6" in ex:
        f6 = ex["fig6"]
        lines.append("### Fig. 6: wavelet de-noising at levels 3, 4 and 5\n")
        st = ", ".join(f"level {k}: {v / f6['std_raw']:.2f}" for k, v in sorted(f6["std"].items()))
        lines.append(
            f"The first 30 s of the static gyro x record above, db5, universal soft threshold "
            f"(`imuflow.paper.fig6`). Standard deviation relative to the raw record: {st}: as the "
            "paper says, more levels remove more. What remains is the approximation band "
            "(0 to 50/2^level Hz), which holds the noise near 0 Hz that the navigation "
            "integrates (section 4 above).\n")
        lines.append(f"![Fig. 6 analogue]({_rel(f6['png'], out)})\n")
    return "\n".join(lines)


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

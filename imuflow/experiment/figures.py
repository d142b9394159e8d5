"""Figures of the paper's experiment (Ma, Zheng & Wu 2007, section 5 and Fig. 7).

Provides

- :func:`plot_fig7`: the analogue of the paper's Fig. 7 (position errors against time, A and
  B, the outage shaded, the outage on log axes with the free-inertial closed forms);
- :func:`plot_variants`: the outage-end error per variant;
- :func:`plot_sensor_rate`: the Fig. 7 analogue of the sensor-rate variants (naive and FIR
  decimation, the dynamic notch; issue 15);
- :func:`write_rrd`: the Fig. 7 series to a Rerun recording;
- :func:`new_figure`: a matplotlib figure on the Agg canvas (no display, no global backend
  change), shared with :mod:`imuflow.experiment.paper_results`.

PNGs are kept small (about 100 dpi). Units: m, s.
"""

from __future__ import annotations

import numpy as np

from imuflow.experiment import chains as C
from imuflow.experiment import environments as E
from imuflow.experiment import free_inertial as FI
from imuflow.experiment import runner as R
from imuflow.experiment.stats import PAPER_FIG7


def new_figure(w, h):
    """A constrained-layout Figure of ``w`` x ``h`` inches on its own Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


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
    fig = new_figure(10, 11.5)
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
        sel = (t >= E.OUTAGE_S[0] - 5) & (t <= E.OUTAGE_S[1] + 5)
        zoom.semilogy(t[sel], _nanrms(comps[3])[sel], color=color, lw=1.8, label=f"{tag}: RMS over seeds")
    for ax, n in zip(axes[:4], names):
        ax.axvspan(*E.OUTAGE_S, color="0.6", alpha=0.25, lw=0)
        ax.set_ylabel(n, fontsize=8)
        ax.grid(alpha=0.3)
        ax.set_xlim(0, 300)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[3].set_xlabel("flight time [s]  (GNSS lost 120-150 s, shaded)", fontsize=8)
    # the outage on log axes: closed forms and the paper's numbers
    taus = np.linspace(1.0, E.OUTAGE_S[1] - E.OUTAGE_S[0], 15)
    known, unknown = [], []
    for tau in taus:
        cf = FI.free_inertial_closed_form(T=float(tau), n=200)
        known.append(cf["sensor_known"]["horizontal_rms_m"])
        unknown.append(cf["sensor_unknown"]["horizontal_rms_m"])
    zoom.semilogy(E.OUTAGE_S[0] + taus, known, "k:", lw=1.2,
                  label="free-inertial closed form, state and sensor errors exact at 120 s")
    zoom.semilogy(E.OUTAGE_S[0] + taus, unknown, "k-.", lw=1.2,
                  label="free-inertial closed form, sensor errors unknown (no estimation)")
    zoom.plot([E.OUTAGE_S[1]], [PAPER_FIG7["hor"][0]], "v", color="tab:red", ms=9,
              label="the paper's A at 150 s (from its 200 m lat, 300 m lon)")
    zoom.plot([E.OUTAGE_S[1]], [PAPER_FIG7["hor"][1]], "v", color="tab:blue", ms=9,
              label="the paper's B at 150 s (50 m, 50 m)")
    zoom.axvspan(*E.OUTAGE_S, color="0.6", alpha=0.25, lw=0)
    zoom.set_ylim(0.5, 1000)
    zoom.set_xlim(E.OUTAGE_S[0] - 5, E.OUTAGE_S[1] + 5)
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
    fig = new_figure(10, 4.2)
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
        ax.bar(xs, ys, w, yerr=es, capsize=2, color=colors.get(c, None), label=f"{c}: {C.CHAINS[c].label}")
    ax.set_xticks(range(len(envs)))
    ax.set_xticklabels(envs, fontsize=8)
    ax.set_ylabel("horizontal error at 150 s [m]")
    ax.set_yscale("log")
    if "paper" in envs:
        i = envs.index("paper")
        ax.plot([i - 0.4, i + 0.4], [PAPER_FIG7["hor"][0]] * 2, color="tab:red", ls=":", lw=1.5,
                label=f"the paper's A ({PAPER_FIG7['hor'][0]:.0f} m, from {PAPER_FIG7['lat'][0]:.0f} m lat and "
                      f"{PAPER_FIG7['lon'][0]:.0f} m lon)")
        ax.plot([i - 0.4, i + 0.4], [PAPER_FIG7["hor"][1]] * 2, color="tab:blue", ls=":", lw=1.5,
                label=f"the paper's B ({PAPER_FIG7['hor'][1]:.0f} m)")
    top = max([agg[v]["hor"]["mean"] + agg[v]["hor"]["std"] for v in variants if v in agg] + [PAPER_FIG7["hor"][0]])
    ax.set_ylim(5, top * 8)
    ax.grid(axis="y", alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=3, loc="upper center")
    ax.set_title("Horizontal error at the end of the outage: mean ± std over seeds, per IMU "
                 "environment and chain", fontsize=10)
    fig.savefig(png, dpi=dpi)
    return str(png)


SENSOR_RATE_LINES = (
    ("paper@1k/fir-{x}", "k", "-", "no vibration, FIR decimation (the vibration-free run)"),
    ("paper@1k/naive-{x}", "0.55", "--", "no vibration, naive decimation"),
    ("paper@1k+rotor/naive-{x}", "tab:red", "-", "rotor vibration, naive decimation"),
    ("paper@1k+rotor/fir-{x}", "tab:blue", "-", "rotor vibration, FIR decimation"),
    ("paper@1k+rotor/fir+notch-{x}", "tab:green", ":", "rotor vibration, dynamic notch + FIR decimation"),
)
"""The sensor-rate figure's lines: variant (``{x}`` the fusion chain, A or B), colour, style,
label."""


def plot_sensor_rate(results, png, dpi=85):
    """Fig. 7 analogue of the sensor-rate variants: the horizontal position error against time
    (RMS over seeds, log axis; the outage shaded), chain A above and chain B below, each
    front end (:data:`SENSOR_RATE_LINES`); at the bottom the outage-end error of every seed."""
    fig = new_figure(10, 9.5)
    axes = fig.subplots(3, 1, gridspec_kw={"height_ratios": [1, 1, 1]})
    for ax, x in zip(axes[:2], ("A", "B")):
        for pattern, color, ls, label in SENSOR_RATE_LINES:
            t, ned = _series(results, pattern.format(x=x))
            if t is None:
                continue
            ax.semilogy(t, _nanrms(np.hypot(ned[..., 0], ned[..., 1])), color=color, ls=ls, lw=1.4,
                        label=f"{label}: {pattern.format(x=x)}")
        ax.axvspan(*E.OUTAGE_S, color="0.6", alpha=0.25, lw=0)
        ax.set_xlim(0, 300)
        ax.set_ylim(0.3, None)
        ax.grid(alpha=0.3, which="both")
        ax.set_ylabel(f"chain {x}: horizontal error,\nRMS over seeds [m]", fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper left")
    axes[1].set_xlabel("flight time [s]  (GNSS lost 120-150 s, shaded)", fontsize=8)
    ax = axes[2]
    labels = []
    for i, (pattern, color, _, label) in enumerate(SENSOR_RATE_LINES):
        for j, x in enumerate(("A", "B")):
            v = pattern.format(x=x)
            hor = [np.hypot(*r["runs"][v]["outage"]["ned_m"][:2]) for r in results
                   if v in r["runs"] and r["runs"][v]["outage"]]
            k = 2 * i + j
            ax.semilogy(np.full(len(hor), k) + np.linspace(-0.2, 0.2, len(hor)), hor, "o", ms=3,
                        color=color, mfc="none" if x == "B" else color)
            if hor:
                ax.plot([k - 0.3, k + 0.3], [np.mean(hor)] * 2, color=color, lw=2)
            labels.append(("rotor " if "+rotor" in v else "no vib. ") + v.split("/")[1])
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(labels, fontsize=7, rotation=20)
    ax.set_ylabel("horizontal error at 150 s [m]\n(each seed; bar: mean)", fontsize=8)
    ax.grid(axis="y", alpha=0.3, which="both")
    fig.suptitle("Sensor rate (1 kHz, decimated to 100 Hz): horizontal error of the GNSS/INS fusion "
                 "by front end, direct (A) and pre-processed (B)", fontsize=10)
    fig.savefig(png, dpi=dpi)
    return str(png)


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
    outage = ((t >= E.OUTAGE_S[0]) & (t < E.OUTAGE_S[1])).astype(float)
    rec.send_columns("/fig7/gnss_outage", indexes=[times], columns=rr.Scalars.columns(scalars=outage))
    rec.disconnect()
    return str(path)

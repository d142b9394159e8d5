"""Markdown tables of the paper's experiment (Ma, Zheng & Wu 2007, section 5) over seeds.

Provides

- :func:`headline_table`: the paper's comparison (its Fig. 7 figures, :data:`PAPER_FIG7`)
  beside ours, with the paired difference B - A;
- :func:`environments_table`, :func:`variants_table`: the IMU environments, and every
  variant's figures with the filter's own 1-sigma and its gate rejections;
- :func:`free_inertial_table`, :func:`closed_form_terms_table`: the free-inertial runs beside
  their closed forms, and the closed form's terms;
- :func:`state_table`: the fusion's errors at the outage start and the decomposition of the
  outage error;
- :func:`noise_markdown`: what the pre-processing does to a static record;
- :func:`sensor_rate_table`: the sensor-rate variants against the vibration-free run;
- :func:`fmt_pm`, :func:`fmt_ned`: the number formats the tables and the report's prose share.

Units: m unless a column says otherwise.
"""

from __future__ import annotations

import math

from imuflow.experiment import chains as C
from imuflow.experiment import environments as E
from imuflow.experiment.stats import METRICS, PAPER_FIG7, paired, pct_change


def fmt_pm(s, nd=1):
    """``mean ± std`` of a stats dict (:func:`imuflow.experiment.stats.aggregate`)."""
    return f"{s['mean']:.{nd}f} ± {s['std']:.{nd}f}"


def fmt_ned(v, nd=1):
    """Components joined by `` / `` (N / E / D, or x / y / z)."""
    return " / ".join(f"{x:.{nd}f}" for x in v)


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
        lines.append(f"| {label} | {pa:.0f}{derived} | {pb:.0f}{derived} | {pct_change(pb, pa):+.0f} % | "
                     f"{fmt_pm(sa, 2 if m == 'gnss_h' else 1)} | {fmt_pm(sb, 2 if m == 'gnss_h' else 1)} | "
                     f"{pct_change(sb['mean'], sa['mean']):+.1f} % | {pr['mean']:+.{3 if m == 'gnss_h' else 2}f} ± "
                     f"{pr['se']:.{3 if m == 'gnss_h' else 2}f} | "
                     f"{pr['b_lower']}/{pr['n']} |")
    return "\n".join(lines)


def environments_table(variants):
    """The IMU environments of ``variants`` with the simulator's error model of each."""
    lines = ["| environment | IMU error model |", "|---|---|"]
    for e in dict.fromkeys(v.split("/")[0] for v in variants):
        lines.append(f"| {e} | {E.ENVIRONMENTS[e]['label']} |")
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
        ch = pct_change(a["hor"]["mean"], base["hor"]["mean"]) if base else math.nan
        lines.append(f"| {v} | {C.CHAINS[chain].label} | {fmt_pm(a['gnss_h'], 2)} | {fmt_pm(a['lat'])} | "
                     f"{fmt_pm(a['lon'])} | {fmt_pm(a['alt'])} | {fmt_pm(a['hor'])} | "
                     f"{'' if chain == 'A' else f'{ch:+.0f} %'} | "
                     f"{a['sigma_rms'][0]:.1f} / {a['sigma_rms'][1]:.1f} | {a['nees']:.1f} | "
                     f"{a['rejected']:.1f} |")
    return "\n".join(lines)


def free_inertial_table(fsum, agg):
    """Per environment: closed forms, free-inertial runs, the fusion at 150 s (N / E / D)."""
    lines = ["| environment | closed form, state and sensor errors exact at 120 s | free-inertial run, same | "
             "same on the pre-processed IMU | closed form, state exact, sensor errors unknown | "
             "free-inertial run, same | fusion A at 150 s (RMS) | fusion B at 150 s (RMS) | "
             "filter B 1σ at 150 s |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for env, f in fsum.items():
        cf = f["closed_form"]
        a, b = agg.get(f"{env}/A"), agg.get(f"{env}/B")
        lines.append(
            f"| {env} | {fmt_ned(cf['sensor_known']['ned_m'])} | {fmt_ned(f['runs']['raw_sensor_known'])} | "
            f"{fmt_ned(f['runs']['pre_sensor_known']) if 'pre_sensor_known' in f['runs'] else '—'} | "
            f"{fmt_ned(cf['sensor_unknown']['ned_m'])} | {fmt_ned(f['runs']['raw_sensor_unknown'])} | "
            f"{fmt_ned(a['ned_rms']) if a else '—'} | {fmt_ned(b['ned_rms']) if b else '—'} | "
            f"{fmt_ned(b['sigma_rms']) if b else '—'} |")
    return "\n".join(lines)


def state_table(sat, agg, fsum):
    """The fusion's errors at 120 s and the decomposition runs (:func:`stats.state_at_outage`)."""
    lines = ["| variant | heading error (deg) | tilt error N / E (deg) | gyro bias error x / y / z (deg/s) | "
             "accel bias error x / y / z (mg) | free-inertial from the filter's state and biases (check) | "
             "true state, filter's biases | filter's state, true biases | everything true (sensor known) | "
             "fusion at 150 s |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v, d in sat.items():
        env = v.split("/")[0]
        fr = fsum.get(env, {}).get("runs", {}).get("raw_sensor_known")
        ref = math.hypot(fr[0], fr[1]) if fr else math.nan
        lines.append(f"| {v} | {d['heading_deg']:.1f} | {fmt_ned(d['tilt_deg'], 2)} | {fmt_ned(d['gyro_bias_deg_s'], 3)} | "
                     f"{fmt_ned(d['accel_bias_mg'], 2)} | {d.get('fusion', math.nan):.1f} | "
                     f"{d.get('bias_estimates', math.nan):.1f} | {d.get('nav_state', math.nan):.1f} | {ref:.1f} | "
                     f"{math.hypot(*agg[v]['ned_rms'][:2]):.1f} |")
    return "\n".join(lines)


def closed_form_terms_table(cf):
    """The terms of :func:`imuflow.experiment.runner.free_inertial_closed_form`, both cases."""
    lines = ["| term | exact sensor at start: N / E / D (m) | unknown sensor: N / E / D (m) |",
             "|---|---:|---:|"]
    names = list(dict.fromkeys(list(cf["sensor_unknown"]["terms"]) + list(cf["sensor_known"]["terms"])))
    for n in names:
        k = cf["sensor_known"]["terms"].get(n)
        u = cf["sensor_unknown"]["terms"].get(n)
        lines.append(f"| {n.replace('_', ' ')} | {fmt_ned(k) if k else '0'} | {fmt_ned(u) if u else '0'} |")
    lines.append(f"| **total (root sum of squares)** | {fmt_ned(cf['sensor_known']['ned_m'])} | "
                 f"{fmt_ned(cf['sensor_unknown']['ned_m'])} |")
    return "\n".join(lines)


def noise_markdown(nt):
    """:func:`imuflow.experiment.paper_results.noise_table` as Markdown."""
    lines = ["| static record, gyro x | chain | per-sample std (deg/s) | Allan deviation at 1 s "
             "(deg/s = N in deg/√s for white noise) | Allan deviation at 10 s (deg/s) |",
             "|---|---|---:|---:|---:|"]
    for env, rows in nt.items():
        for chain, v in rows.items():
            lines.append(f"| {env} | {chain} | {v['std']:.4f} | {v['adev_1s']:.4f} | {v['adev_10s']:.5f} |")
    return "\n".join(lines)


def sensor_rate_table(results, agg, variants, free_env="paper@1k"):
    """The sensor-rate variants (the chains that decimate): outage-end error and the 1 s Allan
    deviation of the IMU fed to the fusion, each against the vibration-free run, which is
    ``free_env`` through the FIR decimation and the same fusion (``fir-A`` or ``fir-B``)."""
    from imuflow.units import DEG_PER_S

    lines = ["| variant | chain | GNSS valid: horizontal RMS | outage end: horizontal | vs vibration-free "
             "(paired, mean ± s.e.) | gyro ADEV 1 s (deg/s) | vs vibration-free | accel ADEV 1 s (m/s²) | "
             "vs vibration-free | NEES (6 states) | fixes rejected |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v in variants:
        env, chain = v.split("/")
        if not C.CHAINS[chain].sensor_rate or v not in agg:
            continue
        a = agg[v]
        ref = f"{free_env}/fir-{chain.rsplit('-', 1)[1]}"
        r = agg.get(ref)

        def vs(m):
            return f"×{a[m]['mean'] / r[m]['mean']:.2f}" if r and v != ref else ""

        pr = paired(results, ref, v, "hor") if r and v != ref else None
        pd = f" ({pr['mean']:+.1f} ± {pr['se']:.1f})" if pr else ""
        lines.append(f"| {v} | {C.CHAINS[chain].label} | {fmt_pm(a['gnss_h'], 2)} | {fmt_pm(a['hor'])} | "
                     f"{vs('hor')}{pd} | {a['adev_gyro']['mean'] / DEG_PER_S:.4f} | {vs('adev_gyro')} | "
                     f"{a['adev_accel']['mean']:.5f} | {vs('adev_accel')} | {a['nees']:.1f} | "
                     f"{a['rejected']:.1f} |")
    return "\n".join(lines)

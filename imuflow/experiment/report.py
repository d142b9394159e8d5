"""The Markdown report of the paper's experiment (Ma, Zheng & Wu 2007), EXPERIMENT.md.

:func:`write_report` assembles it: the tables (:mod:`imuflow.experiment.tables`), the
figures (:mod:`imuflow.experiment.figures`, :mod:`imuflow.experiment.paper_results`), the
explanatory prose (what the experiment is, how it is run, its rules) written here, and every
conclusion (comparisons, directions, significances, ratios, causes) computed from the results
by :mod:`imuflow.experiment.findings` and :mod:`imuflow.experiment.causes`.

Units: m, s; deg/s and mg where the text says so.
"""

from __future__ import annotations

import math
import platform
import time
from pathlib import Path

from imuflow.experiment import causes as C
from imuflow.experiment import findings as F
from imuflow.experiment import chains as CH
from imuflow.experiment import environments as E
from imuflow.experiment import free_inertial as FI
from imuflow.experiment import runner as R
from imuflow.experiment.bias_models import bias_drift_over_outage, fast_flicker
from imuflow.experiment.stats import PAPER_FIG7, paired
from imuflow.experiment.tables import (closed_form_terms_table, environments_table,
                                       free_inertial_table, headline_table, noise_markdown,
                                       sensor_rate_table, state_table, variants_table)

GNSS_INTERVAL_S = 1.0
"""The simulated receiver's fix interval (the paper's 1 Hz GPS)."""


def write_report(out_dir, exp, agg, fsum, extras, *, command, timings, diag=None,
                 md_name="EXPERIMENT.md"):
    """Write the Markdown report; returns its path. ``extras`` is what
    :func:`imuflow.experiment.paper_results.paper_figures` returned (may be empty); ``diag``:
    ``state`` (:func:`imuflow.experiment.stats.state_at_outage`), ``gnss``
    (:func:`imuflow.experiment.diagnostics.gnss_check`) and ``heading``
    (:func:`imuflow.experiment.diagnostics.heading_check`), each optional."""
    out = Path(out_dir)
    results = exp["results"]
    sensor_rate = [v for v in exp["variants"] if CH.CHAINS[v.split("/")[1]].sensor_rate]
    variants = [v for v in exp["variants"] if v not in sensor_rate]
    n = len(exp["seeds"])
    va, vb = R.HEADLINE
    have_headline = va in agg and vb in agg
    cf_paper = FI.free_inertial_closed_form()
    md = []
    w = md.append
    w("# The paper's experiment: direct Kalman integration against IMU pre-processing\n")
    w(f"Written by `{command}` on {time.strftime('%Y-%m-%d %H:%M')} ({platform.machine()}, "
      f"{_cpu_count()} CPUs, Python {platform.python_version()}). {n} seeds "
      f"({exp['seeds'][0]}..{exp['seeds'][-1]}), {len(exp['variants'])} variants, "
      f"{n * len(exp['variants'])} simulated flights of 300 s "
      f"({_rates_phrase(n, variants, sensor_rate)}) in {exp['wall_s']:.1f} s "
      f"({exp['workers']} worker processes); the whole command {timings.get('total_s', math.nan):.1f} s.\n")
    w("Ma, Zheng & Wu, \"Spectral analysis and de-noising of MIMU raw measurement\", Optics and "
      "Precision Engineering 15(2), 2007, section 5: level flight due north at 300 m/s, 5000 m, "
      "from 120° E 40° N for 300 s; GPS at 1 Hz, lost from 120 s to 150 s. **A**: the raw IMU "
      "into the Kalman filter with the data-sheet noise model; **B**: optimal low-pass FIR, "
      "wavelet threshold de-noising, and the filter with the noise model identified by Allan "
      "variance. The very stage objects the services run, with the params of the nodes of "
      "`pipelines/paper-ab.yaml` (which runs one seed of A and B as a graph and gives the same "
      "numbers for that seed), run in-process (`imuflow/experiment/chains.py`).\n")
    if have_headline:
        w("## The paper's figures beside ours\n")
        w(headline_table(results, agg) + "\n")
        w(f"Mean ± standard deviation over the {n} seeds of the absolute errors (the paper gives "
          "one run). \"Outage end\": the last 10 Hz output before the first fix after the "
          "outage (149.95 s). \"Paired\": B − A on the same seed, with its standard error; "
          f"{F.significance_rule(n)}. GNSS valid: rows after 10 s outside 120-150 s.\n")
        w("**In short.** " + _verdict(results, agg, fsum.get("paper"), cf_paper) + "\n")
        w("![Fig. 7 analogue](experiment/fig7_position_errors.png)\n")
    if variants:
        _variants_section(w, results, agg, variants, extras, fsum, cf_paper)
        w("### The rules\n")
        w(_rules_text())
    if sensor_rate:
        w(sensor_rate_section(results, agg, sensor_rate))
    if variants:
        w("## Why the numbers differ from the paper's\n")
        w(_why_text(agg, fsum, cf_paper, extras, diag or {}))
    if extras:
        w("## The paper's other results\n")
        w(_other_results(extras, out, _hor_means(agg)))
    w("## Reproduce\n")
    w("```sh\n.venv/bin/imuflow experiment paper            # 20 seeds, every variant; "
      "writes recordings/runs/experiment-<time>/\n"
      ".venv/bin/imuflow experiment paper --seeds 5 --variants 'paper/*' --rrd\n"
      ".venv/bin/imuflow experiment paper --variants 'paper@1k*/*' paper/A paper/B --no-paper-figures"
      "   # the sensor-rate section\n"
      ".venv/bin/imuflow run pipelines/paper-ab.yaml   # seed 1 of A and B as a graph of services\n```\n")
    w("Timings of this run: " + ", ".join(f"{k.replace('_s', '')} {v:.1f} s" for k, v in timings.items()) + ".\n")
    path = out / md_name
    path.write_text("\n".join(md))
    return path


def _rates_phrase(n, variants, sensor_rate):
    parts = [f"{n * len(variants)} at 100 Hz" if variants else "",
             f"{n * len(sensor_rate)} at {E.SENSOR_RATE_HZ / 1e3:g} kHz" if sensor_rate else ""]
    return ", ".join(p for p in parts if p)


def sensor_rate_section(results, agg, variants):
    """The sensor-rate experiment (issue 15): the environments and front ends, the table
    against the vibration-free run, the verdict per fusion chain, the figure."""
    from imuflow.stages import Decimate, Prefilter

    r = E.ROTOR
    speeds = " -> ".join(f"{f:g} Hz at {t:g} s" for t, f in r["speed_hz"])
    fir = Decimate.describe(CH.DECIMATE)[0]
    notch = Prefilter.describe(CH.NOTCH)
    m = int(round(E.SENSOR_RATE_HZ / E.FS_HZ))
    lo, hi = r["band_hz"]
    envs = list(dict.fromkeys(v.split("/")[0] for v in variants))
    lines = [
        f"## Vibration at the sensor rate: decimation and the dynamic notch\n",
        f"Real autopilots sample at 1-8 kHz and filter before they decimate. Here the paper's IMU "
        f"is sampled at {E.SENSOR_RATE_HZ:g} Hz (its noise densities unchanged, so the per-sample "
        f"noise is √{m} times the 100 Hz one's) and decimated to the paper's {E.FS_HZ:g} Hz before "
        "chain A or B of the paper. The vibration has the RMS of the 100 Hz variants "
        f"({E.GYRO_VIB_RMS_DEG_S:g} deg/s and {E.ACCEL_VIB_RMS_G:g} g per axis), half in a rotor "
        f"line whose fundamental follows a motor speed that changes during the flight ({speeds}, "
        "linear between) with a phase-locked 2nd harmonic at "
        f"{r['harmonics'][0]:g} of its amplitude, half in a {lo:g}-{hi:g} Hz random airframe band, "
        f"all below the sensor's {E.SENSOR_RATE_HZ / 2:g} Hz Nyquist frequency. Decimated to "
        f"{E.FS_HZ:g} Hz without a filter, the fundamental folds to 0-3 Hz, the harmonic to 0-6 Hz "
        f"and the band onto 0-10 Hz: into the motion band.\n",
        environments_table(variants) + "\n",
        "Front ends (the services' stages in-process, as `pipelines/vibration-1khz.yaml` wires them):\n",
        f"- `naive-*`: every {m}th sample (what a sensor's output data rate without its digital "
        "low-pass does): the `decimate` stage, `mode: naive`.",
        f"- `fir-*`: the `decimate` stage, the paper's optimal FIR as anti-alias filter, {fir}.",
        "- `fir+notch-*`: before it, the `prefilter` stage at 1 kHz as a dynamic notch on the "
        f"rotor's fundamental and 2nd harmonic, following the simulator's motor speed (`sim/rotor`): "
        + "; ".join(notch) + ".",
        "- then `-A`: the raw decimated IMU into the filter with the data-sheet model; `-B`: the "
        "paper's prefilter and wavelet at 100 Hz and the Allan model (the 100 Hz chains' rules, "
        "\"The rules\" above).\n",
        sensor_rate_table(results, agg, variants) + "\n",
        f"Mean ± standard deviation over the {len({r['seed'] for r in results})} seeds. \"vs "
        "vibration-free\": the ratio of the means to the vibration-free run, `paper@1k` through "
        "the FIR decimation and the same chain (`fir-A` or `fir-B`); beside the outage error "
        "the paired difference with its standard error. \"ADEV 1 s\": the overlapping Allan "
        "deviation at 1 s of the error of the IMU the filter was fed (the decimated, and for B "
        "the pre-processed, samples minus the simulator's error-free rates and specific forces), "
        "RMS over the three axes, mean over the seeds.\n",
    ]
    if "paper@1k+rotor" in envs and "paper@1k" in envs:
        lines += [F.sensor_rate_verdict(agg, x) for x in ("A", "B")]
        lines += [s for s in (F.naive_white_noise(agg, "A"), F.sensor_rate_vs_direct_sampling(agg, "A"),
                              F.sensor_rate_vs_direct_sampling(agg, "B")) if s]
        lines.append("")
    lines.append("The FIR's stopband starts at the output Nyquist frequency, so the rotor lines and the "
                 "band are attenuated by its full stopband attenuation before the downsampling, and a "
                 "notch before it has nothing left to remove. A notch pays where a line lies inside a "
                 "decimator's passband: decimating to 500 Hz, as `pipelines/vibration-1khz.yaml` does "
                 "with its rotor at 80-200 Hz, or where the FIR is too short for its stopband.\n")
    lines.append("![Fig. 7 analogue at the sensor rate](experiment/fig7_sensor_rate.png)\n")
    return "\n".join(lines) + "\n"


def _variants_section(w, results, agg, variants, extras, fsum, cf_paper):
    """The 100 Hz variants: environments, the table, its figure and the reading of it."""
    w("## What each part buys: the variants\n")
    w("Environments (the IMU the simulator makes) × chains (what runs between the IMU and the "
      "filter). Every run uses the same parameters (the rules below); nothing was tuned to the "
      "paper's numbers or to these results.\n")
    w(environments_table(variants) + "\n")
    w(variants_table(agg, variants) + "\n")
    w("\"vs env/A\": change of the mean horizontal outage-end error against the direct chain in "
      "the same environment. \"filter 1σ\": the EKF's own standard deviation there (RMS over "
      "seeds), to compare with the actual RMS (the free-inertial table below); NEES averaged "
      "over the GNSS-valid rows (6 for a consistent filter).\n")
    w("![variants](experiment/variants.png)\n")
    w(_variant_discussion(agg, extras.get("noise"), fsum.get("paper"), cf_paper))


# --- shared numbers ------------------------------------------------------------------------------

def _paper_imu():
    from imuflow.sim.imu_params import ImuErrorParams

    return ImuErrorParams.paper()


def _gravity():
    from imuflow.ins.earth import gravity

    return float(gravity(math.radians(40.0), 5000.0))


def _term_phrase(name, imu, flat=False):
    """:func:`imuflow.experiment.findings.term_label` with the term's value in ``imu`` (deg/s or mg) where it has
    one; ``flat`` adds the cluster times over which a bias instability is flat."""
    from imuflow.units import DEG_PER_S, MG

    label = F.term_label(name)
    sensor, term = name.split("_", 1)
    attr = {"bias_instability": "bias_instability", "turn_on": "turn_on_bias_sigma"}.get(term)
    if attr is None:
        return label
    s = getattr(imu, sensor)
    unit, scale = ("deg/s", DEG_PER_S) if sensor == "gyro" else ("mg", MG)
    extra = ""
    if flat and term == "bias_instability":
        extra = f", flat from {s.bias_instability_tau_s[0]:g} s to {s.bias_instability_tau_s[1]:g} s"
    return f"{label} ({float(getattr(s, attr)[0]) / scale:g} {unit}{extra})"


def _hor_means(agg):
    """``{variant: mean horizontal outage-end error}``, m."""
    return {v: a["hor"]["mean"] for v, a in agg.items()}


def _hypot2(v):
    return math.hypot(v[0], v[1])


def _imu_share_between_fixes():
    """Horizontal drift of the paper's IMU between two fixes, sensor errors known (closed form)."""
    return FI.free_inertial_closed_form(T=GNSS_INTERVAL_S)["sensor_known"]["horizontal_rms_m"]


def _pre_known_h(fp):
    pk = fp["runs"].get("pre_sensor_known") if fp else None
    return _hypot2(pk) if pk else None


# --- the headline --------------------------------------------------------------------------------

def _verdict(results, agg, fp, cf):
    va, vb = R.HEADLINE
    A, B = agg[va], agg[vb]
    pr = paired(results, va, vb, "hor")
    txt = F.gnss_valid_comparison(A["gnss_h"], B["gnss_h"], paired(results, va, vb, "gnss_h"))
    if fp:
        txt += ", " + F.receiver_bound(A["gnss_h"]["mean"], fp["gnss_fix_horizontal_rms_m"],
                                       _imu_share_between_fixes())
    txt += ". " + F.outage_comparison(A["hor"], B["hor"], pr)
    txt += ", " + F.versus_paper_change(pr, A["hor"]["mean"])
    txt += ". " + F.ratio_to_paper(A["hor"]["mean"], PAPER_FIG7["hor"][0], "A")
    if not fp:
        return txt + "."
    known_h = _hypot2(fp["runs"]["raw_sensor_known"])
    dominant, _ = F.dominant_term(cf["sensor_known"])
    txt += ", and " + F.what_drives_the_drift(F.significant(pr) and pr["mean"] < 0, F.term_label(dominant),
                                             known_h, _pre_known_h(fp), _hypot2(A["ned_rms"]), known_h) + "."
    unknown, _ = F.dominant_term(cf["sensor_unknown"])
    return txt + " " + F.paper_a_as_free_inertial(cf["sensor_known"]["horizontal_rms_m"],
                                                  cf["sensor_unknown"]["horizontal_rms_m"],
                                                  _term_phrase(unknown, _paper_imu()))


# --- the variants --------------------------------------------------------------------------------

def _variant_discussion(agg, noise, fp, cf):
    hor = _hor_means(agg)

    def have(*vs):
        return all(v in hor for v in vs)

    lines = ["### Reading the variants\n"]
    if have("white/A", "white/B", "white/A+allan"):
        lines.append(F.white_variants(hor, noise.get("white") if noise else None))
    if have("white+above/A", "white+above/A+allan", "white+above/lpf"):
        lines.append(F.above_variants(hor))
    if have(*(f"white+aliased/{c}" for c in CH.CHAINS if R.compatible("white+aliased", c))):
        lines.append(F.aliased_variants(hor, agg, noise))
    if have("paper/A", "paper/B"):
        name, share = F.dominant_term(cf["sensor_known"])
        pre = _pre_known_h(fp)
        pre_same = pre is not None and F.same(pre, _hypot2(fp["runs"]["raw_sensor_known"]))
        lines.append(F.paper_variants(hor, _term_phrase(name, _paper_imu(), flat=True), share, pre_same))
    if have("paper+above/A", "paper+above/B") or have("paper+aliased/A", "paper+aliased/B"):
        lines.append(F.vibration_on_paper(hor))
    if noise:
        lines.append("\nWhat the stages do to a static record (600 s, the environment's IMU, "
                     "gyro x; the first and last 5 s left out):\n")
        lines.append(noise_markdown(noise) + "\n")
    return "\n".join(lines) + "\n"


def _rules_text():
    from imuflow.dsp.lowpass import design_lowpass

    p, wv, f = CH.PREFILTER, CH.WAVELET, CH.FUSION
    d = design_lowpass(E.FS_HZ, p["passband_hz"], p["stopband_hz"], p["ripple_db"], p["attenuation_db"],
                       method=p["method"], phase=p["phase"], max_taps=p["max_taps"], on_cap="raise")
    den = CH.denoiser()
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
        f"`noise_from_allan_model`, the bias instability as {f['bias_components'][0]} (gyro) and "
        f"{f['bias_components'][1]} (accelerometer) Gauss-Markov processes fitted to its flicker floor "
        f"over {f['bias_fit_range_s'][0]:g}-{f['bias_fit_range_s'][1]:g} s, over the data sheet's "
        "initial bias uncertainty (what `gnss_fusion` does with the model message).",
        f"- Fusion: `gnss_fusion` defaults: alignment from the first GNSS velocity (levelling on "
        f"the last 1 s of IMU), initial attitude 1σ {'/'.join(f'{x:g}' for x in f['init_att_sigma_deg'])} deg, "
        f"χ² gate {f['gate_probability']}, covariance step {f['cov_interval_s'] * 1e3:g} ms, "
        f"output {f['output_rate_hz']:g} Hz; GNSS position and velocity with the receiver's "
        f"stated accuracies, {100 * f['gnss_error_share']:.0f} % of the position variance as a "
        f"{f['gnss_error_tau_s']:g} s Gauss-Markov error in 3 filter states, the rest white; the "
        "one speed accuracy split between horizontal and vertical as the position's.",
        "- GNSS: the simulator's default receiver (white 1/1/2 m N/E/D plus a 300 s "
        "Gauss-Markov error of 2/2/4 m, velocity 0.1/0.1/0.2 m/s); the paper states none.",
        f"- Vibration: {E.GYRO_VIB_RMS_DEG_S:g} deg/s RMS per gyro axis and "
        f"{E.ACCEL_VIB_RMS_G:g} g RMS per accelerometer axis (a round figure for a hard-mounted "
        "MEMS on an engine-driven airframe, fixed before any run), half in a line and half in a "
        f"20 Hz random band: above the band, line {E.VIBRATION['above']['line_hz']:g} Hz and "
        f"{E.VIBRATION['above']['band_hz'][0]:g}-{E.VIBRATION['above']['band_hz'][1]:g} Hz "
        "(between the prefilter's stopband edge and Nyquist); aliased, line "
        f"{E.VIBRATION['aliased']['line_hz']:g} Hz (folds to 5 Hz) and "
        f"{E.VIBRATION['aliased']['band_hz'][0]:g}-{E.VIBRATION['aliased']['band_hz'][1]:g} Hz "
        "(folds onto 0-10 Hz), applied before sampling with no anti-alias filter.",
        "- Seeds 1..N: one seed sets the IMU and the GNSS errors of a flight; every chain of an "
        "environment sees the same flight.",
        "- Evaluation: errors at the 10 Hz outputs against the simulator's truth, the first 10 s "
        "left out (the `nav_eval` defaults).\n"])


# --- why the numbers differ from the paper's -------------------------------------------------------

def _why_text(agg, fsum, cf, extras, diag):
    fp = fsum.get("paper")
    noise = extras.get("noise") if extras else None
    parts = [_free_inertial_section(agg, fsum, cf), _fusion_state_section(agg, fsum, diag),
             _gnss_section(agg, fp, diag.get("gnss")), _noise_section(noise, fp), _where_it_matters(agg)]
    return "\n".join(parts) + "\n"


def _free_inertial_section(agg, fsum, cf):
    lines = ["### 1. Free-inertial drift of the stated error figures\n"]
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
    fp = fsum.get("paper")
    k, u = cf["sensor_known"], cf["sensor_unknown"]
    imu = _paper_imu()
    dominant, _ = F.dominant_term(k)
    txt = (f"- With the state *and* the sensor errors exact at 120 s, the stated figures drift "
           f"{k['ned_m'][0]:.0f} m per horizontal axis ({k['horizontal_rms_m']:.0f} m for the "
           f"horizontal vector) and {k['ned_m'][2]:.1f} m vertically in 30 s — "
           f"{C.known_drift_vs_design_note(k['ned_m'])} — and {C.largest_share(k, _term_phrase(dominant, imu))}.")
    if fp:
        rk, pk = fp["runs"]["raw_sensor_known"], fp["runs"].get("pre_sensor_known")
        txt += " " + C.runs_vs_closed_form(rk, k["ned_m"], fp["n"])
        txt += (", and " + C.preprocessing_and_drift(rk, pk) if pk else "") + "."
    lines.append(txt)
    if fp:
        from imuflow.units import DEG_PER_S

        ru = fp["runs"]["raw_sensor_unknown"]
        lines.append(
            f"- With the sensor errors unknown (no filter at all), the turn-on gyro bias of the data "
            f"sheet ({float(imu.gyro.turn_on_bias_sigma[0]) / DEG_PER_S:g} deg/s, 1σ) alone gives g b t³/6 = "
            f"{u['terms']['gyro_turn_on'][0]:.0f} m per horizontal axis; the runs give {ru[0]:.0f} / {ru[1]:.0f} m "
            f"(N / E). " + C.paper_a_vs_unknown_runs(ru, fp["runs"]["raw_sensor_known"]) + " "
            + C.paper_altitude(u["ned_m"][2], ru[2], E.OUTAGE_S[1] - E.OUTAGE_S[0]))
    return "\n".join(lines)


def _fusion_state_section(agg, fsum, diag):
    from imuflow.units import MG

    va = R.HEADLINE[0]
    A, B = agg.get(va), agg.get(R.HEADLINE[1])
    fp = fsum.get("paper")
    sat = diag.get("state") or {}
    lines = ["\n### 2. The state of the fusion when GNSS is lost\n"]
    if not (A and B and fp and sat):
        return "\n".join(lines)
    known_h, unknown_h = _hypot2(fp["runs"]["raw_sensor_known"]), _hypot2(fp["runs"]["raw_sensor_unknown"])
    lines.append(
        "In the outage the filter is a free-inertial system: its error at 150 s is what it "
        "holds at 120 s, propagated, plus 30 s of sensor drift. Errors of the fusion at 120 s "
        "(RMS over seeds) and free-inertial runs over the outage on the same IMU (horizontal "
        "RMS at 150 s, m):\n")
    lines.append(state_table(sat, agg, fsum) + "\n")
    sa = sat.get(va)
    T, g = E.OUTAGE_S[1] - E.OUTAGE_S[0], _gravity()
    if sa:
        lines.append(
            "- " + C.fusion_is_free_inertial(sa.get("fusion", math.nan), _hypot2(A["ned_rms"]))
            + f" Knowing every sensor error exactly at 120 s, the drift would be {known_h:.0f} m (the "
            f"sensor's own: bias instability, noise); with nothing estimated, {unknown_h:.0f} m.")
        lines.append("- " + C.bias_estimates_quality(sa.get("bias_estimates", math.nan), known_h) + " "
                     + C.bias_error_vs_fast_flicker(sa["gyro_bias_deg_s"][:2], fast_flicker(T)))
        rep_mg = float(_paper_imu().accel.turn_on_bias_sigma[0]) / MG
        lines.append("- " + C.nav_state_excess(sa.get("nav_state", math.nan), known_h, sa["tilt_deg"],
                                               sa["vel_mps"], T, g) + " "
                     + C.tilt_bias_ambiguity(sa["tilt_deg"], sa["accel_bias_mg"], g, rep_mg))
        hc = diag.get("heading")
        if hc:
            lines.append("- " + C.heading_not_driving(sa["heading_deg"], CH.FUSION["init_att_sigma_deg"][2], hc))
    sw = sat.get("white/A")
    fw = fsum.get("white", {}).get("runs", {}).get("raw_sensor_known")
    if sw and fw:
        lines.append("- " + C.white_noise_fusion(_hypot2(agg["white/A"]["ned_rms"]), _hypot2(fw),
                                                 sw.get("bias_estimates", math.nan), sw.get("nav_state", math.nan),
                                                 sw["gyro_bias_deg_s"]))
    n = A["hor"]["n"]
    wb, _, _ = C.covariance_verdict(B["sigma_rms"], B["ned_rms"], n)
    as_good = bool(sa) and C.bias_as_good(sa.get("bias_estimates", math.nan), known_h)
    lines.append("\n" + C.covariance_sentence(A["sigma_rms"], A["ned_rms"], B["sigma_rms"], B["ned_rms"], n)
                 + " " + C.allan_model_cause(wb, bias_drift_over_outage(T), as_good))
    return "\n".join(lines)


def _gnss_section(agg, fp, gc):
    A, B = agg.get(R.HEADLINE[0]), agg.get(R.HEADLINE[1])
    lines = ["\n### 3. The GNSS error model\n"]
    if not (fp and A and B):
        return "\n".join(lines)
    lines.append(C.gnss_fused_vs_fixes(fp["gnss_fix_horizontal_rms_m"], fp["gnss_fix_down_rms_m"],
                                       A["gnss_h"]["mean"], B["gnss_h"]["mean"], A["nees"], B["nees"]))
    if gc:
        lines.append("\n" + C.receiver_check(gc))
    lines.append("\n" + C.paper_receiver(A["gnss_h"]["mean"], fp["gnss_fix_horizontal_rms_m"],
                                         _imu_share_between_fixes()))
    return "\n".join(lines)


def _noise_section(nt, fp):
    lines = ["\n### 4. What low-pass filtering and de-noising do to the noise\n"]
    if not (nt and "paper" in nt):
        return "\n".join(lines)
    r = nt["paper"]
    raw_h = _hypot2(fp["runs"]["raw_sensor_known"]) if fp else math.nan
    pre_h = _pre_known_h(fp)
    lines.append("On the paper's IMU at rest " + C.noise_std_vs_adev(r) + " " + C.low_frequency_cause(r) + " "
                 + (C.quieter_not_better(r, raw_h, pre_h) if pre_h is not None else ""))
    lines.append("\n" + C.wavelet_after_prefilter(r) + " " + C.level_dependent_sigma(r))
    return "\n".join(lines)


def _where_it_matters(agg):
    hor = _hor_means(agg)
    return "\n".join([
        "\n### 5. Where the pre-processing does matter\n",
        F.aliasing_not_fixable(hor),
        "- A start-up detail found by this experiment: the prefilter primes its state with the "
        "first sample and shifts its output back by its delay, so 0.15 s of output precede the "
        "first raw sample. The filter levelled on those few samples at the first fix; with "
        "vibration the first sample is off by up to a g and the start tilted by degrees, and the "
        "pre-processed chain diverged (hundreds of metres in `white+above/lpf` before the fix). "
        "Fixed in `imuflow/ins/ekf.py` (`_try_align`): levelling needs the full alignment "
        "window (as the static alignment already required), so alignment waits for the next "
        "fix.\n"])


# --- the paper's other results --------------------------------------------------------------------

def _other_results(ex, out, hor):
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
        txt += F.allan_recovery(rat, f3["bounds"])
        if f3.get("prior_match") is not None:
            match = f3["prior_match"]
            how = ("equal to this identification's (the same record; relative difference under 1e-9)"
                   if match < 1e-9 else
                   f"within {100 * match:.2g} % of this identification")
            txt += (f" The fusion's prior model (`recordings/paper-static/allan_model.json`, made "
                    f"by `imuflow simulate` + `imuflow allan`) has gyro_x N, B, K {how}.")
        lines.append(txt + "\n")
    if "fig4" in ex:
        lines.append("### Fig. 4: FT, STFT and CWT of a sum of sines, and aliasing\n")
        lines.append(
            "Lines at 1, 3, ..., 89 Hz sampled at 200, 100 and 50 Hz; FT, Hamming STFT with "
            "windows of 4 and 512 samples, and the db5 CWT over scales 1-6 "
            "(`imuflow.paper.fig4`). At 200 Hz every line is where it is; at 100 Hz the lines "
            f"above 50 Hz fold back onto the lines below ({F.folding(ex['fig4']['folded'])}), at 50 Hz "
            f"everything above 25 Hz does. {F.folded_lines_consequence(hor)}\n")
        lines.append(f"![Fig. 4 analogue]({_rel(ex['fig4']['png'], out)})\n")
    if "fig6" in ex:
        f6 = ex["fig6"]
        lines.append("### Fig. 6: wavelet de-noising at levels 3, 4 and 5\n")
        lines.append(
            f"The first 30 s of the static gyro x record above, db5, universal soft threshold "
            f"(`imuflow.paper.fig6`). {F.wavelet_levels(f6['std'], f6['std_raw'])} What remains is "
            "the approximation band (0 to 50/2^level Hz), which holds the noise near 0 Hz that the "
            "navigation integrates (section 4 above).\n")
        lines.append(f"![Fig. 6 analogue]({_rel(f6['png'], out)})\n")
    return "\n".join(lines)


def _rel(path, base):
    return Path(path).resolve().relative_to(Path(base).resolve()).as_posix()


def _cpu_count():
    import os

    return os.cpu_count()

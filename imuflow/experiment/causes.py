"""The causes behind the report's section "Why the numbers differ from the paper's".

Each function returns a sentence of that section whose wording follows from the numbers it
is given (the rules and thresholds of :mod:`imuflow.experiment.findings`; its docstring
states the rule), resting on the experiment's diagnostics:

1. the free-inertial drift of the stated error figures: the closed forms of
   :func:`imuflow.experiment.free_inertial.free_inertial_closed_form` against the free-inertial runs
   (``run_seed``'s ``free_inertial_ned_m``), the paper's Fig. 7 figures against both;
2. the fusion's state when GNSS is lost: the decomposition of the outage error
   (:func:`imuflow.experiment.diagnostics.decompose_outage`, through
   :func:`imuflow.experiment.stats.state_at_outage`), the heading check
   (:func:`~imuflow.experiment.diagnostics.heading_check`), the filter's covariance, and the bias
   models (:mod:`imuflow.experiment.bias_models`);
3. the GNSS error model (:func:`~imuflow.experiment.diagnostics.gnss_check`);
4. what low-pass filtering and de-noising do to the noise
   (:func:`imuflow.experiment.paper_results.noise_table`).

The paper is Ma, Zheng & Wu 2007 (section 5, Fig. 7). Units: m, s, deg, deg/s, mg as named.
"""

from __future__ import annotations

import math

from imuflow.experiment.findings import (CLOSE, SAME, SIGNIFICANCE, SIZE, dominant_term, follows_receiver,
                                         nearest_case, nees_word, rms_scatter, same, times_word)
from imuflow.experiment.stats import PAPER_FIG7, pct_change
from imuflow.experiment.tables import fmt_ned

ORDER = 3.0
"""Two figures within this factor are "of the same order"."""
MOSTLY = 2.0
"""One contribution is "mostly" the cause when this many times the other."""
DESIGN_NOTE_M = (20.0, 2.0)
"""The design note's free-inertial drift of the stated figures over 30 s: horizontal per
axis, vertical (m)."""
DATASHEET_WORST_ACCEL_BIAS_MG = 5.0
"""The paper's Table 2: accelerometer "bias variation" < 5 mg, its largest bias figure."""


# --- 1. free-inertial drift ----------------------------------------------------------------------

def runs_vs_closed_form(runs, closed, n):
    """The free-inertial runs (RMS over ``n`` seeds, N / E / D) against the closed form.

    Rule: they agree when every ratio is within :data:`SIGNIFICANCE` times the relative
    scatter of an RMS over ``n`` seeds (:func:`rms_scatter`) of 1.
    """
    s = rms_scatter(n)
    ratio = [runs[i] / closed[i] for i in range(3)]
    out = [a for a, r in zip("NED", ratio) if abs(r - 1) > SIGNIFICANCE * s]
    k = times_word(SIGNIFICANCE)
    verdict = f"all within {k} that scatter" if not out else f"{', '.join(out)} outside {k} that scatter"
    return (f"The free-inertial runs give {fmt_ned(runs)} m (RMS of {n} seeds, whose own relative scatter "
            f"is about {100 * s:.0f} %: ratios {', '.join(f'{x:.2f}' for x in ratio)} to the closed form, "
            f"{verdict})")


def preprocessing_and_drift(raw, pre):
    """The free-inertial run on the pre-processed IMU against the raw one (N / E / D, m).

    Rule: the horizontal drift is unchanged within :data:`SAME`; otherwise lowered or raised
    by the relative change.
    """
    h_raw, h_pre = math.hypot(raw[0], raw[1]), math.hypot(pre[0], pre[1])
    txt = f"{fmt_ned(pre)} m on the pre-processed IMU: "
    if same(h_pre, h_raw):
        return txt + "pre-processing does not change the drift"
    verb = "lowers" if h_pre < h_raw else "raises"
    return txt + f"pre-processing {verb} the drift by {abs(pct_change(h_pre, h_raw)):.0f} %"


def known_drift_vs_design_note(ned):
    """The closed-form drift with the sensor errors known against the design note's.

    Rule: "the design note's" when the horizontal per-axis and the vertical figures are each
    within :data:`SIZE` of :data:`DESIGN_NOTE_M`; "not the design note's" otherwise.
    """
    h = max(ned[0], ned[1])
    ok = 1 / SIZE <= h / DESIGN_NOTE_M[0] <= SIZE and 1 / SIZE <= ned[2] / DESIGN_NOTE_M[1] <= SIZE
    return (f"{'' if ok else 'not '}the design note's \"about {DESIGN_NOTE_M[0]:g} m and "
            f"{DESIGN_NOTE_M[1]:g} m\"")


def largest_share(case, label):
    """The largest term of a closed-form case (:func:`dominant_term`, horizontal).

    Rule: it "is most of it" above half the variance; otherwise its share is given.
    """
    _, share = dominant_term(case)
    if share > 0.5:
        return f"{label} is most of it"
    return f"the largest term, {label}, is {100 * share:.0f} % of its variance"


def paper_a_vs_unknown_runs(runs_unknown, runs_known):
    """The paper's A against the free-inertial runs with the sensor errors unknown and known.

    Rule: the paper's horizontal figure is "the size of" the runs it is nearer in ratio, if
    within :data:`SIZE`; with the unknown-sensor runs nearer, its direct integration behaves
    as if the biases had not been estimated.
    """
    lat, lon, hor = PAPER_FIG7["lat"][0], PAPER_FIG7["lon"][0], PAPER_FIG7["hor"][0]
    u, k = math.hypot(*runs_unknown[:2]), math.hypot(*runs_known[:2])
    case = nearest_case(hor, k, u)
    head = f"the paper's {lat:.0f} m (latitude) and {lon:.0f} m (longitude) for A"
    if case == "unknown":
        return (f"That is the size of {head}: its direct integration behaves as if the gyro biases had "
                "not been estimated before the outage.")
    if case == "known":
        return (f"Not so {head}: they are the size of the runs with the sensor errors known "
                f"({k:.0f} m horizontal), as if the biases had been estimated.")
    return (f"Neither is the size of {head} ({hor:.0f} m horizontal, against {u:.0f} m unknown and "
            f"{k:.0f} m known).")


def paper_altitude(cf_down, runs_down, T):
    """The paper's altitude error at the outage end against the vertical channel's drift.

    Rules: "has no counterpart" when above :data:`SIZE` times the larger of the closed form
    and the runs; the constant vertical error that would explain it, 2 h / T^2, against the
    data sheet's largest bias (:data:`DATASHEET_WORST_ACCEL_BIAS_MG`), as a ratio.
    """
    from imuflow.units import MG

    alt = PAPER_FIG7["alt"][0]
    ours = max(cf_down, runs_down)
    a = 2 * alt / T ** 2
    r = a / MG / DATASHEET_WORST_ACCEL_BIAS_MG
    head = (f"Its {alt:.0f} m of altitude has {'no' if alt > SIZE * ours else 'a'} counterpart: "
            f"the vertical channel sees the accelerometer bias and scale factor ({cf_down:.0f} m closed form, "
            f"first order) and the tilt's second-order loss of gravity (the runs: {runs_down:.0f} m); ")
    need = f"{alt:.0f} m in {T:.0f} s needs a constant vertical error of {a:.2f} m/s² ({a / MG:.0f} mg), "
    if r >= SIZE:
        return head + need + f"{r:.0f} times the data sheet's worst bias figure."
    return head + need + "within the data sheet's worst bias figure."


# --- 2. the fusion's state at the outage start -----------------------------------------------------

def fusion_is_free_inertial(check_h, fused_h):
    """The free-inertial run from the filter's state and bias estimates against the fused error.

    Rule: it "reproduces" the fused error within :data:`CLOSE`.
    """
    if same(check_h, fused_h, CLOSE):
        return ("The free-inertial run from the filter's own state and bias estimates reproduces the "
                "fused error (the \"check\" column against the last): in the outage the fusion is "
                "nothing else.")
    return (f"The free-inertial run from the filter's own state and bias estimates gives {check_h:.0f} m "
            f"against the fused {fused_h:.0f} m (the \"check\" column against the last): in the outage "
            "the fusion is not a plain propagation of its state here.")


def bias_as_good(est_h, exact_h):
    """The filter's bias estimates are as good as the exact biases for the outage: their
    free-inertial drift is not above the exact biases' by more than :data:`CLOSE`."""
    return est_h <= (1 + CLOSE) * exact_h


def bias_estimates_quality(est_h, exact_h):
    """The filter's bias estimates on the true state against the exact biases (horizontal, m).

    Rule: "about as good" within :data:`CLOSE`; "no worse" below; the ratio above
    (:func:`bias_as_good`).
    """
    txt = (f"The filter's bias estimates on the true navigation state give {est_h:.0f} m, against "
           f"{exact_h:.0f} m with the exact biases at 120 s: for the next 30 s ")
    if same(est_h, exact_h, CLOSE):
        return txt + "they are about as good."
    if bias_as_good(est_h, exact_h):
        return txt + "they do no worse."
    return txt + f"they drift {est_h / exact_h:.1f} times as far."


def bias_error_vs_fast_flicker(bias_xy_deg_s, flicker):
    """The filter's x / y gyro bias error at the outage start against the fast flicker.

    ``flicker``: :func:`imuflow.experiment.bias_models.fast_flicker`. Rule: the error (RMS of
    x and y) "is the fast part of the bias instability" within :data:`SIZE` of the standard
    deviation of the flicker components faster than the outage; otherwise their ratio.
    """
    e = math.sqrt((bias_xy_deg_s[0] ** 2 + bias_xy_deg_s[1] ** 2) / 2)
    f = flicker["sigma_deg_s"]
    head = f"Their difference from the instantaneous true bias ({fmt_ned(bias_xy_deg_s, 3)} deg/s on x / y) "
    ref = (f"in the simulator's construction of flicker noise the components with correlation times up "
           f"to {flicker['tc_max_s']:g} s have a standard deviation of {flicker['sigma_over_b']:.2f} B = "
           f"{f:.3f} deg/s.")
    if 1 / SIZE <= e / f <= SIZE:
        return head + "is the fast part of the bias instability, which no estimator can carry forward: " + ref
    return (head + f"is {e / f:.1f} times the fast part of the bias instability, which no estimator can "
            "carry forward (" + ref[:-1] + ").")


def nav_state_excess(nav_h, known_h, tilt_deg, vel_mps, T, g):
    """The filter's navigation state on the true biases against the sensor's own drift.

    Rules: the state adds to the drift when ``nav_h`` exceeds ``known_h`` by more than
    :data:`CLOSE`; it comes "mostly" from the tilt or the velocity when one's drift over ``T``
    (g theta T^2 / 2, v T, horizontal) is :data:`MOSTLY` times the other's.
    """
    if not nav_h > (1 + CLOSE) * known_h:
        return (f"The filter's navigation state on the true biases gives {nav_h:.0f} m, no more than the "
                f"sensor's own drift ({known_h:.0f} m): the state at 120 s costs little.")
    tilt_m = g * math.radians(math.hypot(*tilt_deg)) * T ** 2 / 2
    vel_m = math.hypot(vel_mps[0], vel_mps[1]) * T
    tilt = f"the tilt (RMS {fmt_ned(tilt_deg, 2)} deg, g θ T²/2 = {tilt_m:.0f} m)"
    vel = f"the velocity (RMS {fmt_ned(vel_mps[:2], 2)} m/s, v T = {vel_m:.0f} m)"
    if tilt_m >= MOSTLY * vel_m:
        src = f"mostly from {tilt}, less from {vel}"
    elif vel_m >= MOSTLY * tilt_m:
        src = f"mostly from {vel}, less from {tilt}"
    else:
        src = f"from {tilt} and {vel}"
    return (f"The filter's navigation state on the true biases gives {nav_h:.0f} m: the excess over the "
            f"sensor's own drift comes {src} at 120 s.")


def tilt_bias_ambiguity(tilt_deg, accel_bias_mg, g, repeatability_mg):
    """Whether the tilt error at the outage start is the level-flight ambiguity with the
    accelerometer bias.

    Rule: in level flight GNSS fixes g theta + b, not the parts; the tilt error is that
    ambiguity when its specific force (g sin theta, RMS of N and E, mg) is within
    :data:`ORDER` of the horizontal accelerometer bias error (RMS of x and y).
    """
    from imuflow.units import MG

    t = math.sqrt(sum((g * math.sin(math.radians(x)) / MG) ** 2 for x in tilt_deg[:2]) / 2)
    b = math.sqrt((accel_bias_mg[0] ** 2 + accel_bias_mg[1] ** 2) / 2)
    rep_deg = math.degrees(math.asin(repeatability_mg * MG / g))
    if 1 / ORDER <= t / b <= ORDER:
        return (f"In straight, level flight a tilt and a horizontal accelerometer bias act alike on the "
                f"velocity (the data sheet's {repeatability_mg:g} mg repeatability is {rep_deg:.2f} deg of "
                f"tilt; here the tilt error is {t:.1f} mg of gravity, the accelerometer bias error "
                f"{b:.1f} mg), so GNSS fixes the sum, not the parts; a manoeuvre before the outage would "
                "separate them, and the paper's flight has none.")
    return (f"The tilt error ({t:.1f} mg of gravity) is not of the order of the accelerometer bias error "
            f"({b:.1f} mg): it is not the level-flight ambiguity between the two.")


def heading_not_driving(heading_deg, init_sigma_deg, hc):
    """The heading error at the outage start, and whether it drives the outage error.

    ``hc``: :func:`imuflow.experiment.diagnostics.heading_check`. Rules: the heading is not
    observable when its error at 120 s exceeds its initial 1-sigma; it does not drive the
    outage error when removing the vertical gyro's turn-on bias lowers the heading error by
    more than :data:`CLOSE` while the outage error stays within :data:`CLOSE`.
    """
    p0, p1 = hc["paper"], hc["paper, no vertical turn-on bias"]
    head = (f"The heading is {'not observable either' if heading_deg > init_sigma_deg else 'observed'} "
            f"(RMS error {heading_deg:.0f} deg at 120 s, initial 1σ {init_sigma_deg:g} deg)")
    bias = (f"({fmt_ned(p0['gyro_bias_xy_deg_s'], 3)} → {fmt_ned(p1['gyro_bias_xy_deg_s'], 3)} deg/s)")
    bias_stay = all(same(b1, b0, CLOSE) for b0, b1 in zip(p0["gyro_bias_xy_deg_s"], p1["gyro_bias_xy_deg_s"]))
    outage = f"({p0['outage_horizontal_m']:.0f} → {p1['outage_horizontal_m']:.0f} m)"
    check = (f"without the vertical gyro's turn-on bias ({p1['seeds']} seeds, A) the heading error "
             f"{'falls' if p1['heading_deg'] < p0['heading_deg'] else 'rises'} from {p0['heading_deg']:.0f} "
             f"to {p1['heading_deg']:.0f} deg")
    if not p1["heading_deg"] < (1 - CLOSE) * p0["heading_deg"]:
        return (f"{head}; whether it drives the outage error this check cannot tell, as the heading error "
                f"hardly changes: {check}, the outage error from {p0['outage_horizontal_m']:.0f} to "
                f"{p1['outage_horizontal_m']:.0f} m.")
    if same(p1["outage_horizontal_m"], p0["outage_horizontal_m"], CLOSE):
        if bias_stay:
            return (f"{head}, but it does not drive the outage error: {check} while the x/y bias errors "
                    f"{bias} and the outage error {outage} stay.")
        return (f"{head}, but it does not drive the outage error: {check} while the outage error {outage} "
                f"stays (the x/y bias errors {bias} change).")
    return f"{head}, and it drives part of the outage error: {check} and the outage error changes {outage}."


def white_noise_fusion(fused_h, free_h, est_h, nav_h, bias_deg_s):
    """The fused error with white noise only against the white noise's own drift.

    ``est_h``, ``nav_h``: the decomposition runs (the filter's biases on the true state; its
    state on the true biases). Rules: the fused error's ratio to the free-inertial drift;
    when :data:`SIZE` or more, the excess is put on the bias estimates and the navigation
    state that exceed the free-inertial drift by more than :data:`CLOSE`.
    """
    r = fused_h / free_h
    head = (f"Even with white noise only (`white/A`: no bias at all) the fused error, {fused_h:.0f} m, ")
    if r < SIZE:
        return head + (f"is close to the white noise's own free-inertial drift ({free_h:.0f} m): the filter "
                       "adds little.")
    parts = []
    if est_h > (1 + CLOSE) * free_h:
        parts.append(f"its bias estimates on the true state drift {est_h:.0f} m")
    if nav_h > (1 + CLOSE) * free_h:
        parts.append(f"its navigation state on the true biases {nav_h:.0f} m")
    cause = ("; " + " and ".join(parts)) if parts else ""
    return (head + f"is {r:.1f} times the white noise's own free-inertial drift ({free_h:.0f} m): the filter "
            f"must allow for the data sheet's biases, estimates some from noise, and carries them into the "
            f"outage ({fmt_ned(bias_deg_s, 4)} deg/s at 120 s{cause}).")


def covariance_verdict(sigma_ned, actual_ned, n):
    """The filter's own 1-sigma at the outage end against its actual RMS error (N, E).

    Rule: with r = actual / 1-sigma (horizontal), "over-confident" when r > 1 +
    :data:`SIGNIFICANCE` s, "conservative" when r < 1 / (1 + :data:`SIGNIFICANCE` s),
    "consistent" between, s being the scatter of an RMS over ``n`` seeds of two components
    (:func:`rms_scatter`). Returns ``(word, r, s)``.
    """
    r = math.hypot(*actual_ned[:2]) / math.hypot(*sigma_ned[:2])
    s = rms_scatter(n, 2)
    lim = 1 + SIGNIFICANCE * s
    return ("over-confident" if r > lim else "conservative" if r < 1 / lim else "consistent"), r, s


def covariance_sentence(a_sigma, a_actual, b_sigma, b_actual, n):
    """The filter's covariance in the outage, A and B (:func:`covariance_verdict`)."""
    wa, ra, s = covariance_verdict(a_sigma, a_actual, n)
    wb, rb, _ = covariance_verdict(b_sigma, b_actual, n)
    return (f"The filter's own 1σ at 150 s is {fmt_ned(a_sigma[:2])} m (A, data-sheet model) and "
            f"{fmt_ned(b_sigma[:2])} m (B, Allan model), against actual RMS errors of {fmt_ned(a_actual[:2])} "
            f"and {fmt_ned(b_actual[:2])} m: in the outage the data-sheet filter is {wa} (actual / 1σ "
            f"{ra:.2f}) and the Allan-tuned filter {wb} ({rb:.2f}; the scatter of {n} seeds is about "
            f"{100 * s:.0f} %).")


def allan_model_cause(b_word, drift, estimates_as_good):
    """Why the Allan-tuned filter's covariance is short in the outage, and what would fix it.

    ``b_word``: :func:`covariance_verdict` of B; ``drift``:
    :func:`imuflow.experiment.bias_models.bias_drift_over_outage`; ``estimates_as_good``: the
    bias estimates are as good as the exact biases (:func:`bias_as_good`). Rules:
    the filter's Gauss-Markov model of B predicts "far smaller" a bias change than the flicker
    when its drift is below the flicker's by :data:`SIZE`; it is "the reason" when B is
    over-confident; a better model "would not make its error smaller" when the estimates are
    already about as good as the exact biases.
    """
    short = drift["filter_gm_m"] * SIZE < drift["flicker_m"]
    T = drift["T_s"]
    nums = (f"over {T:g} s from a known bias, the filter's process (B = {drift['b_identified_deg_s']:.4f} "
            f"deg/s identified) drifts {drift['filter_gm_m']:.1f} m per horizontal axis, the simulated "
            f"flicker {drift['flicker_m']:.1f} m (the data-sheet model's {drift['datasheet_tau_s'] / 3600:g} h "
            f"Gauss-Markov bias of {drift['datasheet_sigma_deg_s']:g} deg/s: {drift['datasheet_gm_m']:.1f} m).")
    tau, k = drift["gm_tau_s"], drift["gm_sigma_over_b"]
    if len(tau) == 1:
        model = (f"`noise_from_allan_model` maps the bias instability B to one first-order Gauss-Markov "
                 f"process (σ = {k[0]:.2f} B, τ = {tau[0]:.3g} s) whose Allan peak equals the flicker floor, "
                 f"and such a process predicts a bias change over {T:g} s ")
    else:
        lo, hi = drift["gm_range_s"]
        model = (f"`noise_from_allan_model` maps the bias instability B to a sum of {len(tau)} first-order "
                 f"Gauss-Markov processes (τ = {', '.join(f'{t:.3g}' for t in tau)} s; σ = "
                 f"{', '.join(f'{v:.2f}' for v in k)} B) whose Allan deviation holds the flicker floor "
                 f"within {100 * drift['gm_ripple']:.0f} % from {lo:g} s to {hi:g} s, and that sum predicts "
                 f"a bias change over {T:g} s ")
    if not short:
        return (f"{model}close to what the simulated flicker has: " + nums)
    head = "The reason is measurable: " if b_word == "over-confident" else (
        f"The Allan-tuned filter's covariance is {b_word} here, though its model is measurably short: ")
    txt = (head + model + "far smaller than flicker noise has (its power sits at all correlation times, "
           "down to seconds): " + nums + " Matching the identified Allan curve over the outage's time "
           f"scale (several Gauss-Markov states, or a process noise fitted at τ ≈ {T:g} s) would make B's "
           "covariance honest")
    return txt + ("; by itself it would not make its error smaller." if estimates_as_good else ".")


# --- 3. the GNSS error model -----------------------------------------------------------------------

def gnss_fused_vs_fixes(fix_h, fix_d, a_gnss, b_gnss, a_nees, b_nees):
    """The fixes' own error, the fused error while GNSS is valid, and the NEES (:func:`nees_word`)."""
    wa, wb = nees_word(a_nees), nees_word(b_nees)
    verdict = f"both {wa}" if wa == wb else f"A {wa}, B {wb}"
    return (f"The simulated receiver's fixes are off by {fix_h:.2f} m horizontally (RMS; {fix_d:.2f} m "
            f"vertically); the fused error while GNSS is valid is {a_gnss:.2f} m (A) and {b_gnss:.2f} m (B), "
            f"with a mean NEES of {a_nees:.0f} and {b_nees:.0f} (6 for a consistent filter): {verdict}.")


def receiver_check(gc):
    """What the receiver's error model does (``gc``: :func:`imuflow.experiment.diagnostics.gnss_check`).

    Rules: the filter averages white receiver noise away when its fused error does not
    :func:`~imuflow.experiment.findings.follows_receiver` the white receiver's fixes; it
    cannot separate the default receiver's slowly varying error when its fused error follows
    those fixes; taking it as white makes the filter over-confident when its NEES is
    over-confident (:func:`~imuflow.experiment.findings.nees_word`) with the default receiver
    and consistent with the white one; the error with GNSS is the receiver's when the white
    receiver of the same stated accuracy lowers the fused error below
    :data:`~imuflow.experiment.findings.RECEIVER_SHARE` of the default's; the outage-end error
    "hardly moves" within :data:`CLOSE`.
    """
    d, wh = gc["default"], gc["white"]
    txt = (f"The same flights (A, {d['seeds']} seeds) with a receiver of the same stated accuracy whose "
           f"error is all white (and the filter told so): fixes off by {wh['fix_horizontal_rms_m']:.2f} m, fused "
           f"{wh['fused_horizontal_rms_m']:.2f} m, NEES {wh['mean_nees']:.1f}; with the default receiver "
           f"{d['fix_horizontal_rms_m']:.2f} m, {d['fused_horizontal_rms_m']:.2f} m, NEES "
           f"{d['mean_nees']:.0f}.")
    averages = not follows_receiver(wh["fused_horizontal_rms_m"], wh["fix_horizontal_rms_m"])
    follows = follows_receiver(d["fused_horizontal_rms_m"], d["fix_horizontal_rms_m"])
    claims = [("The filter averages white receiver noise away" if averages else
               "The filter does not average white receiver noise away")
              + (" and cannot separate the receiver's slowly varying (300 s Gauss-Markov) error from the truth"
                 if follows else " and averages the default receiver's error too")]
    if nees_word(d["mean_nees"]) == "over-confident" and nees_word(wh["mean_nees"]) == "consistent":
        claims.append("taking it as white makes it over-confident")
    txt += " " + "; ".join(claims) + "."
    if not follows_receiver(wh["fused_horizontal_rms_m"], d["fused_horizontal_rms_m"]):
        txt += " The error with GNSS is the receiver's, not the IMU's; "
    else:
        txt += " The error with GNSS does not follow the receiver's error model; "
    o_w, o_d = wh["outage_horizontal_m"], d["outage_horizontal_m"]
    return txt + (f"the outage-end error {'hardly moves' if same(o_w, o_d, CLOSE) else 'moves'} "
                  f"({o_w:.0f} against {o_d:.0f} m).")


def paper_receiver(fused_m, fix_m, imu_share_m):
    """What the paper's errors with GNSS say, and what pre-processing can take off them.

    ``imu_share_m``: the IMU's own horizontal drift between two fixes (closed form, sensor
    errors known). Rules: with our fused error bounded by the receiver
    (:func:`~imuflow.experiment.findings.follows_receiver`)
    the paper's A says its receiver's class; no pre-processing can take the paper's change off
    a receiver-bound error when the IMU's share is below that change of our fused error.
    """
    pa, pb = PAPER_FIG7["gnss_h"]
    change = abs(pct_change(pb, pa)) / 100
    bound = follows_receiver(fused_m, fix_m)
    head = (f"The paper's ~{pa:.0f} m and ~{pb:.0f} m say its receiver was about a {pa:.0f} m one (it states "
            "none)." if bound else
            f"The paper's ~{pa:.0f} m and ~{pb:.0f} m say little of its receiver: here the fused error is "
            "well below the fixes'.")
    share = f"With fixes every second the IMU's share between fixes is {100 * imu_share_m:.1f} cm"
    if bound and imu_share_m < change * fused_m:
        return (f"{head} {share}, so no IMU pre-processing can take {100 * change:.0f} % off a receiver-bound "
                "error; such a gain would have to come from the filter's tuning (measurement noise, a "
                "receiver error state).")
    return f"{head} {share}, against a fused error of {fused_m:.2f} m."


# --- 4. what the pre-processing does to the noise ---------------------------------------------------

def adev_kept(r):
    """The whole chain keeps the Allan deviation of a static record at 1 s and 10 s within
    :data:`SAME` (``r``: one environment of :func:`imuflow.experiment.paper_results.noise_table`)."""
    return same(r["B"]["adev_1s"], r["raw"]["adev_1s"]) and same(r["B"]["adev_10s"], r["raw"]["adev_10s"])


def noise_std_vs_adev(r):
    """Per-sample deviation against Allan deviation on a static record (``r``: one environment
    of :func:`imuflow.experiment.paper_results.noise_table`).

    Rule: the Allan deviation "stays" when the whole chain keeps it (:func:`adev_kept`);
    otherwise it "changes".
    """
    stay = adev_kept(r)
    verb = "stays at" if stay else "changes from"
    return (f"the prefilter takes the per-sample standard deviation from {r['raw']['std']:.3f} to "
            f"{r['lpf']['std']:.3f} deg/s, the wavelet alone to {r['wden']['std']:.3f} deg/s and the whole "
            f"chain to {r['B']['std']:.3f} deg/s, while the Allan deviation at 1 s {verb} "
            f"{r['raw']['adev_1s']:.4f} → {r['B']['adev_1s']:.4f} deg/s and at 10 s "
            f"{'at' if stay else 'from'} {r['raw']['adev_10s']:.4f} → {r['B']['adev_10s']:.4f} deg/s.")


def low_frequency_cause(r):
    """Why the Allan deviation stays (the spectral density near 0 Hz passes both stages).

    Rule: stated when the whole chain keeps the Allan deviation (:func:`adev_kept`);
    otherwise the chain changes the low-frequency noise.
    """
    if adev_kept(r):
        return ("The angle random walk and the bias instability that drive the outage drift are set by the "
                "spectral density near 0 Hz, which a low-pass filter with unit gain at DC passes by "
                "construction and a threshold de-noiser keeps in its approximation coefficients.")
    return "Here the chain changes the noise near 0 Hz that the outage drift integrates."


def quieter_not_better(r, raw_known_h, pre_known_h):
    """The filtered signal looks quieter; does the navigation drift less?

    Rule: "looks N times quieter" with N the per-sample deviation raw over the whole chain;
    "the navigation it integrates to is not" when the free-inertial drift on the
    pre-processed IMU is within :data:`SAME` of the raw one's (otherwise its change).
    """
    k = r["raw"]["std"] / r["B"]["std"]
    txt = f"A plot of the filtered signal (the paper's Fig. 6) looks {k:.1f} times quieter; "
    if same(pre_known_h, raw_known_h):
        return txt + "the navigation it integrates to is not."
    return txt + f"the navigation it integrates to drifts {pct_change(pre_known_h, raw_known_h):+.0f} %."


def wavelet_after_prefilter(r):
    """The wavelet stage after the prefilter against alone (per-sample deviation).

    Rule: an interaction when the share it removes after the prefilter is below half the share
    it removes alone.
    """
    after = 1 - r["B"]["std"] / r["lpf"]["std"]
    alone = 1 - r["wden"]["std"] / r["raw"]["std"]
    nums = (f"({r['lpf']['std']:.3f} → {r['B']['std']:.3f} deg/s) although alone it removes much "
            f"({r['raw']['std']:.3f} → {r['wden']['std']:.3f})")
    if after < alone / 2:
        return ("The chain also shows an interaction: after the prefilter the wavelet stage removes "
                f"little {nums}. Donoho's threshold scales with the noise sigma estimated from the finest "
                "detail coefficients (25-50 Hz at 100 Hz), which the low-pass has emptied; the threshold "
                "falls with it.")
    return (f"The wavelet stage removes about as much after the prefilter ({100 * after:.0f} %) as alone "
            f"({100 * alone:.0f} %).")


def level_dependent_sigma(r):
    """The chain with the de-noiser's sigma estimated per level.

    Rules: "better for a plot" when its per-sample deviation is below the pipeline rule's
    by more than :data:`SAME`; "no different for the navigation" when its Allan deviation at
    1 s is within :data:`SAME` of the raw record's.
    """
    lv = r["B, level-dependent σ"]
    plot = lv["std"] < (1 - SAME) * r["B"]["std"]
    nav = same(lv["adev_1s"], r["raw"]["adev_1s"])
    txt = (f"With the noise sigma estimated per level (`sigma: level-dependent`) the chain reaches "
           f"{lv['std']:.3f} deg/s, with {'the same' if nav else 'another'} Allan deviation "
           f"({lv['adev_1s']:.4f} deg/s at 1 s): ")
    txt += ("better for a plot" if plot else "no better for a plot") + ", " + (
        "no different for the navigation." if nav else "different for the navigation.")
    return txt + " The experiment keeps the pipeline's rule."

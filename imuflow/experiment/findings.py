"""The conclusions of the experiment's report, each computed from the results.

Every sentence of EXPERIMENT.md that states a comparison, a direction, a significance, a
ratio or a cause comes from one function here or in :mod:`imuflow.experiment.causes` (the
section "Why the numbers differ from the paper's"): it takes the numbers it rests on (from
:mod:`imuflow.experiment.stats`, the free-inertial closed forms and runs, the diagnostics of
:mod:`imuflow.experiment.runner`, :func:`imuflow.experiment.paper_results.noise_table`) and
returns the sentence whose wording follows from them; its docstring states the rule. Other
results give other sentences: if B were clearly below A, the report would say so.

Here: the rules and thresholds both modules share, the headline ("In short"), the reading
of the variants, and the paper's other results (Fig. 3, 4, 6). The thresholds:

- :data:`SIGNIFICANCE`: a paired difference is distinguishable from zero when its mean
  exceeds this many standard errors;
- :data:`SAME`: two means or deviations within this relative difference are "the same"
  (chains that agree, a deviation that stays);
- :data:`CLOSE`: within this relative difference a figure "reproduces" another, estimates are
  "about as good", an error "hardly moves";
- :data:`SIZE`: two figures within this factor are "of the same size".

The paper is Ma, Zheng & Wu 2007 (section 5, Fig. 7); its numbers are
:data:`imuflow.experiment.stats.PAPER_FIG7`. Units: m, s, deg, deg/s, mg as named.
"""

from __future__ import annotations

import math

from imuflow.experiment.stats import PAPER_FIG7, pct_change

SIGNIFICANCE = 2.0
SAME = 0.05
CLOSE = 0.15
SIZE = 1.5
NEES_DOF = 6
"""States in the NEES (position and velocity): its mean for a consistent filter."""
RECEIVER_SHARE = 0.5
"""The fused error with GNSS is "bounded by the receiver" when at least this share of the
fixes' own error."""

_WORDS = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five"}
_TERM_WORDS = {"white": "white noise", "bias_instability": "bias instability",
               "random_walk": "random walk", "scale_factor": "scale factor",
               "vibration_aliased": "aliased vibration"}


# --- rules shared by the findings and the causes ---------------------------------------

def significant(pr):
    """True when the paired mean ``pr["mean"]`` exceeds :data:`SIGNIFICANCE` standard errors
    (never with fewer than two seeds: no standard error)."""
    return math.isfinite(pr["se"]) and abs(pr["mean"]) > SIGNIFICANCE * pr["se"]


def same(a, b, tol=SAME):
    """``|a - b| <= tol |b|``."""
    return abs(a - b) <= tol * abs(b)


def rms_scatter(n, dims=1):
    """Relative standard deviation of an RMS over ``n`` seeds of ``dims`` Gaussian components
    (chi distribution, large n): 1 / sqrt(2 n dims)."""
    return 1.0 / math.sqrt(2.0 * n * dims)


def term_label(name):
    """``gyro_bias_instability`` -> ``the gyro bias instability``; ``gyro_turn_on`` -> ``the
    turn-on gyro bias`` (the terms of :func:`imuflow.experiment.runner.free_inertial_closed_form`)."""
    sensor, term = name.split("_", 1)
    if term == "turn_on":
        return f"the turn-on {sensor} bias"
    return f"the {sensor} {_TERM_WORDS.get(term, term.replace('_', ' '))}"


def dominant_term(case, axes=(0, 1)):
    """The term of a closed-form case with the largest variance summed over ``axes`` (default
    the horizontal ones), and its share of the case's variance there."""
    var = {k: sum(v[i] ** 2 for i in axes) for k, v in case["terms"].items()}
    name = max(var, key=var.get)
    total = sum(case["ned_m"][i] ** 2 for i in axes)
    return name, (var[name] / total if total else math.nan)


def nees_word(nees):
    """The filter's consistency from its mean NEES over :data:`NEES_DOF` states: over-confident
    above twice the dof, under-confident below half, consistent between."""
    if nees > 2 * NEES_DOF:
        return "over-confident"
    return "under-confident" if nees < NEES_DOF / 2 else "consistent"


def times_word(k):
    """``2`` -> ``"twice"``, ``3`` -> ``"three times"``, ``2.5`` -> ``"2.5 times"``."""
    return {1: "once", 2: "twice"}.get(k, f"{_WORDS[k]} times" if k in _WORDS else f"{k:g} times")


def nearest_case(value, known, unknown):
    """``"known"`` or ``"unknown"``: the figure nearer ``value`` in ratio, if within
    :data:`SIZE`; ``None`` otherwise."""
    lk, lu = abs(math.log(value / known)), abs(math.log(value / unknown))
    case, d = ("known", lk) if lk < lu else ("unknown", lu)
    return case if d <= math.log(SIZE) else None


def _paper_change_text(metric="hor"):
    pa, pb = PAPER_FIG7[metric]
    return f"{pct_change(pb, pa):+.0f} %".replace("-", "−")


# --- the headline ------------------------------------------------------------------------------

def significance_rule(n):
    """The rule of :func:`significant` in words, for ``n`` seeds."""
    k = _WORDS.get(SIGNIFICANCE, f"{SIGNIFICANCE:g}")
    return f"a difference within about {k} standard errors is not distinguishable from zero with {n} seeds"


def gnss_valid_comparison(a, b, pr):
    """A against B while GNSS is valid (``a``, ``b``: stats of ``gnss_h``; ``pr``: paired).

    Rule: "both at" when the paired difference is not :func:`significant` or within
    :data:`SAME` of A's mean; otherwise the direction of B against A.
    """
    rel = 100 * (b["mean"] / a["mean"] - 1)
    if not significant(pr) or abs(rel) <= 100 * SAME:
        return f"With GNSS, A and B are both at {a['mean']:.1f} m horizontal RMS (B − A {rel:+.1f} %)"
    return (f"With GNSS, B is {'lower' if pr['mean'] < 0 else 'higher'} than A: {b['mean']:.2f} against "
            f"{a['mean']:.2f} m horizontal RMS (B − A {rel:+.1f} %, paired {pr['mean']:+.3f} ± "
            f"{pr['se']:.3f} m)")


def follows_receiver(fused_m, fix_m):
    """The fused error with GNSS passes the receiver's through: at least
    :data:`RECEIVER_SHARE` of the fixes' own error (m)."""
    return fused_m >= RECEIVER_SHARE * fix_m


def receiver_bound(fused_m, fix_m, imu_share_m):
    """Whether the error with GNSS is the receiver's.

    Rule: bounded by the receiver when the fused error :func:`follows_receiver` and the IMU's
    drift between two fixes (``imu_share_m``) is below a tenth of it.
    """
    if follows_receiver(fused_m, fix_m) and imu_share_m < 0.1 * fused_m:
        return "bounded by the simulated receiver, not by the IMU"
    if not follows_receiver(fused_m, fix_m):
        return f"well below the receiver's own {fix_m:.2f} m: the filter averages the receiver's error down"
    return f"with a share of the IMU's own drift between fixes ({imu_share_m:.2f} m)"


def outage_comparison(a, b, pr):
    """A against B at the outage end (``a``, ``b``: stats of ``hor``; ``pr``: paired).

    Rule: B is lower or higher when the paired difference is :func:`significant`; otherwise
    it is not distinguishable from zero.
    """
    txt = (f"At the end of the outage the horizontal error is {a['mean']:.0f} ± {a['std']:.0f} m for A "
           f"and {b['mean']:.0f} ± {b['std']:.0f} m for B: ")
    if significant(pr):
        return txt + (f"B is {'lower' if pr['mean'] < 0 else 'higher'} by {abs(pr['mean']):.1f} ± "
                      f"{pr['se']:.1f} m (paired)")
    return txt + (f"the paired difference, {pr['mean']:+.1f} ± {pr['se']:.1f} m, is not distinguishable "
                  "from zero")


def versus_paper_change(pr, a_mean):
    """Our paired change at the outage end against the paper's (its B over its A).

    Rule: "as the paper's" when the paper's relative change applied to our A lies within
    :data:`SIGNIFICANCE` standard errors of our paired mean (within :data:`CLOSE` of A's mean
    without a standard error); "not the paper's" otherwise.
    """
    pa, pb = PAPER_FIG7["hor"]
    expect = (pb / pa - 1) * a_mean
    tol = SIGNIFICANCE * pr["se"] if math.isfinite(pr["se"]) else CLOSE * a_mean
    return f"{'as' if abs(pr['mean'] - expect) <= tol else 'not'} the paper's {_paper_change_text()}"


def ratio_to_paper(ours, paper, what):
    """Our figure against the paper's ("Our A is 9 times below the paper's A").

    Rule: "N times below" or "above" beyond a factor :data:`SIZE`, "of the size of" within.
    """
    r = paper / ours
    if r >= SIZE:
        return f"Our {what} is {r:.0f} times below the paper's {what}"
    if r <= 1 / SIZE:
        return f"Our {what} is {1 / r:.0f} times above the paper's {what}"
    return f"Our {what} is of the size of the paper's {what} ({ours:.0f} against {paper:.0f} m)"


def what_drives_the_drift(b_lower, dominant, raw_known_h, pre_known_h, fusion_h, known_h):
    """What the pre-processing does to the cause of the outage error.

    ``b_lower``: B significantly below A at the outage end; ``dominant``: the label of the
    largest term of the sensor's own drift; ``raw_known_h``, ``pre_known_h``: free-inertial
    runs with the sensor errors known, on the raw and the pre-processed IMU (None when not
    run); ``fusion_h``: the
    fusion's error at the outage end; ``known_h``: the sensor's own drift (horizontal, m).

    Rules: the sensor's own drift is untouched when the two free-inertial runs are within
    :data:`SAME`; the filter's state at the outage start adds to it when the fusion's error
    exceeds it by more than :data:`CLOSE`.
    """
    untouched = pre_known_h is not None and same(pre_known_h, raw_known_h)
    if b_lower:
        if not untouched and pre_known_h < raw_known_h:
            return (f"the pre-processing lowers the sensor's own drift (free-inertial {raw_known_h:.0f} → "
                    f"{pre_known_h:.0f} m)")
        if pre_known_h is None:
            return "the pre-processing lowers the outage error (next sections)"
        return (f"the pre-processing leaves the sensor's own drift as it is ({raw_known_h:.0f} m raw, "
                f"{pre_known_h:.0f} m pre-processed): B's gain comes from the filter (next sections)")
    causes = []
    if untouched:
        causes.append(dominant)
    if fusion_h > (1 + CLOSE) * known_h:
        causes.append("the state the filter holds when GNSS is lost")
    if not causes:
        return "the pre-processing does not lower the outage error (next sections)"
    return f"the pre-processing does not remove what drives the drift: {' and '.join(causes)} (next sections)"


def paper_a_as_free_inertial(cf_known_h, cf_unknown_h, unknown_label):
    """The paper's A at the outage end against the free-inertial closed forms.

    Rule: the paper's horizontal figure is "the size of" the closed form it is nearer in ratio
    (sensor errors known at the outage start, or not estimated at all), if within :data:`SIZE`.
    """
    lat, lon, hor = PAPER_FIG7["lat"][0], PAPER_FIG7["lon"][0], PAPER_FIG7["hor"][0]
    span = f"{min(lat, lon):.0f}-{max(lat, lon):.0f} m"
    case = nearest_case(hor, cf_known_h, cf_unknown_h)
    if case == "unknown":
        return (f"The paper's {span} are the size of a free-inertial drift with {unknown_label} not "
                f"estimated at all: {cf_unknown_h:.0f} m horizontal (closed form).")
    if case == "known":
        return (f"The paper's {span} are the size of the sensor's own free-inertial drift with every "
                f"error known at the outage start: {cf_known_h:.0f} m horizontal (closed form).")
    return (f"The paper's {span} match no free-inertial drift of the stated figures: {cf_known_h:.0f} m "
            f"with the sensor errors known at the outage start, {cf_unknown_h:.0f} m with none "
            "estimated (closed form).")


# --- the variants -----------------------------------------------------------------------------------

def chains_spread(hor, env, ref="A+allan", chains=("lpf", "wden", "B")):
    """Largest ``|chain - ref|`` of the outage-end means in ``env`` (``hor``: {variant: mean},
    m) and whether every chain agrees with ``ref`` within :data:`SAME`; ``(nan, False)``
    without any."""
    r = hor.get(f"{env}/{ref}")
    d = [hor[f"{env}/{c}"] - r for c in chains if f"{env}/{c}" in hor] if r is not None else []
    if not d:
        return math.nan, False
    spread = max(abs(x) for x in d)
    return spread, spread <= SAME * r


def white_variants(hor, noise):
    """The white-noise environment: chains on the Allan model against each other and against A.

    ``noise``: the ``white`` rows of :func:`imuflow.experiment.paper_results.noise_table` or
    None. Rules: pre-processing changes nothing when every chain is within :data:`SAME` of
    ``A+allan`` (:func:`chains_spread`); the noise table shows why when the per-sample
    deviation falls by more than :data:`SAME` while the Allan deviations stay within it; the
    A/B difference is the noise model alone when the chains agree and A+allan differs from A
    by more than their spread.
    """
    spread, agree = chains_spread(hor, "white")
    txt = (f"- **White noise only** (`white/*`): the outage error is {hor['white/A']:.1f} m (A) and "
           f"{hor['white/B']:.1f} m (B), with the prefilter, the wavelet, or both within {spread:.1f} m "
           "of the same filter on the raw IMU (`white/A+allan`).")
    if not agree:
        return txt + " The pre-processing changes the outage error here."
    txt += (" The low-pass and the de-noiser remove the noise *above* a few hertz; the position drift "
            "integrates the noise *near 0 Hz*, which both pass unchanged")
    if noise:
        falls = all(noise[c]["std"] < (1 - SAME) * noise["raw"]["std"] for c in ("lpf", "wden", "B"))
        stays = all(same(noise[c][k], noise["raw"][k])
                    for c in ("lpf", "wden", "B") for k in ("adev_1s", "adev_10s"))
        if falls and stays:
            txt += (" (the noise table below: the per-sample standard deviation falls, the Allan deviation "
                    "at 1 s and 10 s does not)")
    txt += "."
    if abs(hor["white/A+allan"] - hor["white/A"]) > spread:
        return txt + " The A/B difference here is the noise model alone (A+allan against A)."
    return txt


def above_variants(hor):
    """Vibration above the motion band, on white noise.

    Rules: the strapdown integration averages the vibration away when ``white+above/A+allan``
    is within :data:`SAME` of ``white/A+allan``; removing it buys little when the prefilter
    chain is within :data:`SAME` of ``white+above/A+allan``.
    """
    e = "white+above"
    txt = (f"- **Vibration above the motion band** (`{e}/*`, 1 deg/s and 0.1 g RMS at 25-45 Hz): "
           f"{hor[f'{e}/A']:.1f} m (A), {hor[f'{e}/A+allan']:.1f} m (raw, Allan model), "
           f"{hor[f'{e}/lpf']:.1f} m (prefilter). ")
    averaged = "white/A+allan" in hor and same(hor[f"{e}/A+allan"], hor["white/A+allan"])
    little = same(hor[f"{e}/lpf"], hor[f"{e}/A+allan"])
    if averaged and little:
        return txt + ("The strapdown integration already averages a zero-mean vibration at tens of hertz to "
                      "almost nothing (its angle and velocity amplitudes are rate / 2πf), so removing it "
                      "buys little in position; the prefilter's gain is in the signal itself (what a "
                      "controller or a display sees), and it must not disturb the start (see the fix below).")
    if averaged:
        return txt + ("The vibration adds nothing to the raw IMU's error, yet the prefilter changes it by "
                      f"{pct_change(hor[f'{e}/lpf'], hor[f'{e}/A+allan']):+.0f} %.")
    return txt + (f"The vibration changes the raw IMU's error by "
                  f"{pct_change(hor[f'{e}/A+allan'], hor.get('white/A+allan', math.nan)):+.0f} % against "
                  f"white noise alone, and the prefilter {'takes' if not little else 'does not take'} it off.")


def aliased_variants(hor, agg, noise):
    """Vibration aliased into the band, on white noise.

    ``noise``: :func:`imuflow.experiment.paper_results.noise_table` or None. Rules: the
    folded vibration raises the Allan deviation at 1 s by its ratio to white noise's; no
    filter after the sampler can tell it from motion when every chain is within :data:`SAME`
    of ``A+allan`` (and the whole chain keeps the aliased Allan deviation within
    :data:`SAME`); the filter becomes over-confident and rejects fixes when its NEES is
    (:func:`nees_word`) and it rejects more than one fix per flight more than without
    vibration.
    """
    e = "white+aliased"
    txt = (f"- **Vibration aliased into the band** (`{e}/*`, the same power at 90-110 Hz, sampled at 100 Hz "
           f"without an anti-alias filter): {hor[f'{e}/A']:.0f} m (A), {hor[f'{e}/A+allan']:.0f} m (raw, "
           f"Allan model), {hor[f'{e}/lpf']:.0f} m (prefilter), {hor[f'{e}/wden']:.0f} m (wavelet), "
           f"{hor[f'{e}/B']:.0f} m (both). ")
    _, agree = chains_spread(hor, e)
    kept = True
    if noise and "white" in noise and e in noise:
        w, a = noise["white"]["raw"]["adev_1s"], noise[e]["raw"]["adev_1s"]
        kept = same(noise[e]["B"]["adev_1s"], a)
        txt += (f"Folded onto 0-10 Hz the vibration *is* low-frequency noise: it raises the Allan deviation "
                f"at 1 s from {w:.4f} to {a:.4f} deg/s ({a / w:.1f} times; after the whole chain "
                f"{noise[e]['B']['adev_1s']:.4f})")
    else:
        txt += "Folded onto 0-10 Hz the vibration *is* low-frequency noise"
    if agree and kept:
        txt += (" and no filter after the sampler can tell it from motion.")
    else:
        ch = pct_change(hor[f"{e}/B"], hor[f"{e}/A+allan"])
        txt += f"; the whole chain changes the error by {ch:+.0f} % against the raw IMU with the Allan model."
    b, w = agg.get(f"{e}/B"), agg.get("white/B")
    if b and w and nees_word(b["nees"]) == "over-confident" and b["rejected"] > w["rejected"] + 1:
        txt += (f" The filter, whose noise model comes from a quiet static test, becomes over-confident "
                f"(NEES {b['nees']:.0f} against {w['nees']:.0f} without vibration) and rejects fixes "
                f"({b['rejected']:.0f} per flight against {w['rejected']:.1f}, the rejection column).")
    if agree and kept:
        txt += " Only an anti-alias filter before the sampler (or a higher sampling rate with one) prevents it."
    return txt


def paper_variants(hor, dominant_label, share, pre_same):
    """The paper's IMU: A against B, and the chains sharing the Allan model.

    ``dominant_label``, ``share``: the largest term of the closed form with the sensor errors
    known (:func:`dominant_term`); ``pre_same``: the free-inertial drift on the pre-processed
    IMU is within :data:`SAME` of the raw one's. Rules: the chains agree within :data:`SAME`
    (:func:`chains_spread`); the term "dominates" above half the variance; it "lives at the
    frequencies no pre-processing touches" when the chains agree and the drift is unchanged.
    """
    spread, agree = chains_spread(hor, "paper")
    txt = f"- **The paper's IMU** (`paper/*`): {hor['paper/A']:.0f} m (A) against {hor['paper/B']:.0f} m (B). "
    dom = f"{dominant_label} {'dominates' if share > 0.5 else 'is the largest part of'} the 30 s drift"
    if math.isfinite(spread):
        txt += (f"The chains that share the Allan model (`A+allan`, `lpf`, `wden`, `B`) "
                f"{'agree within' if agree else 'differ by up to'} {spread:.1f} m; {dom}")
    else:
        txt += dom[0].upper() + dom[1:]
    if agree and pre_same:
        return txt + " and lives at the frequencies no pre-processing touches."
    return txt + "."


def vibration_on_paper(hor):
    """The paper's IMU with vibration against without, and against white noise with it.

    Rules: above the band the vibration "changes nothing" when A and B are within
    :data:`SAME` of ``paper/*``; aliased, it "adds what it adds to white noise" when A and B
    are within :data:`CLOSE` of the quadrature sum sqrt(paper^2 + white+aliased^2 - white^2)
    of the means; the chains "stay together" when they agree with ``A+allan`` within
    :data:`SAME` (:func:`chains_spread`).
    """
    parts = [f"`{e}`: {hor[e + '/A']:.0f} m (A), {hor[e + '/B']:.0f} m (B)"
             for e in ("paper+above", "paper+aliased") if f"{e}/A" in hor and f"{e}/B" in hor]
    txt = "- **The paper's IMU with vibration**: " + "; ".join(parts) + "."
    claims = []
    if all(f"paper+above/{c}" in hor and f"paper/{c}" in hor for c in "AB"):
        nothing = all(same(hor[f"paper+above/{c}"], hor[f"paper/{c}"]) for c in "AB")
        claims.append("Above the band the vibration changes nothing against `paper/*`" if nothing else
                      "Above the band the vibration changes the error against `paper/*`")
    need = [f"{e}/{c}" for e in ("paper", "white", "white+aliased", "paper+aliased") for c in "AB"]
    if all(v in hor for v in need):
        pred = {c: math.sqrt(max(hor[f"paper/{c}"] ** 2 + hor[f"white+aliased/{c}"] ** 2
                                 - hor[f"white/{c}"] ** 2, 0.0)) for c in "AB"}
        rel = {c: hor[f"paper+aliased/{c}"] / pred[c] - 1 for c in "AB"}
        if all(abs(x) <= CLOSE for x in rel.values()):
            s = "aliased, it adds what it adds to white noise"
        else:
            s = f"aliased, it adds {'less' if sum(rel.values()) < 0 else 'more'} than it adds to white noise"
        s += f" (in quadrature {pred['A']:.0f} m and {pred['B']:.0f} m)"
        _, together = chains_spread(hor, "paper+aliased")
        claims.append(s + (", and the chains stay together" if together else ", and the chains part"))
    return txt + (" " + "; ".join(claims) + "." if claims else "")


def aliased_gain(hor):
    """Share of the outage-end error the whole chain takes off ``white+aliased/A+allan``
    (``hor``: {variant: mean}, m); None without those variants."""
    e = "white+aliased"
    if f"{e}/B" not in hor or f"{e}/A+allan" not in hor:
        return None
    return 1 - hor[f"{e}/B"] / hor[f"{e}/A+allan"]


def aliasing_not_fixable(hor):
    """Where the pre-processing would matter: aliased vibration.

    Rule: the method "cannot fix it after the sampler" when the whole chain takes no more
    than :data:`SAME` off the aliased environment's error (:func:`aliased_gain`).
    """
    gain = aliased_gain(hor)
    if gain is None:
        return "- Aliased vibration is the case the paper's method is meant for (not run here)."
    if gain <= SAME:
        return ("- Aliased vibration is the case the paper's method is meant for, and it is the one it "
                "cannot fix after the sampler (section \"Reading the variants\").")
    return (f"- Aliased vibration is the case the paper's method is meant for, and here it takes "
            f"{100 * gain:.0f} % off it after the sampler (section \"Reading the variants\").")


# --- the paper's other results ------------------------------------------------------------------------

def allan_recovery(ratios, bounds):
    """The identified Allan terms against the paper's (``ratios``, ``bounds``:
    :func:`imuflow.experiment.paper_results.fig3_and_tables`, over the paper's values).

    Rules: N and B "come back within" their largest relative error; an N whose bounds exclude
    the paper's value is "just outside" when the bounds are under 1 % of it wide and the
    estimate within :data:`SAME`; K's bounds are "wide" when they span more than a factor
    :data:`SIZE` (a K not identified has a lower bound of 0).
    """
    nb = [k for k in ratios if k.endswith((" N", " B"))]
    worst = max(abs(ratios[k] - 1) for k in nb)
    txt = f"N and B come back within {100 * worst:.1f} %"
    out_n = [k for k in nb if k.endswith(" N") and not bounds[k][0] <= 1 <= bounds[k][1]]
    if out_n:
        narrow = all(bounds[k][1] - bounds[k][0] < 0.01 and same(ratios[k], 1.0) for k in out_n)
        txt += ("; where the table says \"inside: no\" for N, the paper's value lies just outside a 68 % "
                "bound that is a fraction of a per cent wide, not far from the estimate" if narrow else
                "; for N the paper's value lies outside the 68 % bounds")
    k = bounds.get("gyro K")
    if k:
        wide = k[1] > SIZE * k[0]
        txt += (". K rests on the last octaves only, where few clusters fit in the record (the paper, too, "
                "stopped at 1000 s of an admissible 2800 s), hence its " + ("wide" if wide else "narrow")
                + f" bounds ({k[0]:.2f}-{k[1]:.2f} of the paper's value)")
    return txt + "."


def folding(folded):
    """Where the highest line of Fig. 4 (89 Hz) lands when sampled at 100 Hz (``folded``:
    :func:`imuflow.experiment.paper_results.fig4_png`'s, lines 49, 51, 89 Hz)."""
    return f"89 Hz appears at {folded[100.0][2]:g} Hz"


def folded_lines_consequence(hor):
    """What the folding of Fig. 4 means for the aliased variants.

    Rule: it is "the reason the aliased vibration of the variants cannot be removed after
    sampling" when the whole chain takes no more than :data:`SAME` off their error
    (:func:`aliased_gain`).
    """
    txt = "The folded lines are indistinguishable from real ones in every transform"
    gain = aliased_gain(hor)
    if gain is None:
        return txt + "."
    if gain <= SAME:
        return txt + ": the reason the aliased vibration of the variants cannot be removed after sampling."
    return txt + f"; yet the pre-processing took {100 * gain:.0f} % off the aliased variants' error."


def wavelet_levels(std, std_raw):
    """Fig. 6: the standard deviation after de-noising at each level, over the raw record's.

    Rule: "as the paper says, more levels remove more" when it falls with every level.
    """
    levels = sorted(std)
    rel = [std[k] / std_raw for k in levels]
    st = ", ".join(f"level {k}: {v:.2f}" for k, v in zip(levels, rel))
    falls = all(b < a for a, b in zip(rel, rel[1:]))
    return (f"Standard deviation relative to the raw record: {st}: "
            + ("as the paper says, more levels remove more." if falls else
               "unlike the paper's, more levels do not always remove more."))


# --- the sensor-rate experiment (issue 15) ----------------------------------------------------

RESTORED = 0.10
"""The FIR decimation "restores" the vibration-free run when the outage-end error and the 1 s
Allan deviations are within this relative difference of it (issue 15)."""
FOLDED = 2.0
"""Naive decimation "ruins" the navigation when its outage-end error is at least this many
times the vibration-free run's (issue 15)."""


def sensor_rate_verdict(agg, x, free="paper@1k", vib="paper@1k+rotor"):
    """Chain ``x`` ("A" or "B") at the sensor rate: does the FIR decimation of the vibrating
    IMU bring the outage-end error and the 1 s Allan deviation of gyro and accelerometer
    within :data:`RESTORED` of the vibration-free run (``free``/fir-``x``), where the naive
    decimation is at least :data:`FOLDED` times its outage-end error? Both ratios stated,
    and the notch's change against the FIR alone."""
    ref, fir, naive, notch = (agg.get(f"{e}/{c}-{x}") for e, c in
                              ((free, "fir"), (vib, "fir"), (vib, "naive"), (vib, "fir+notch")))
    if not (ref and fir and naive):
        return ""
    r = {m: fir[m]["mean"] / ref[m]["mean"] for m in ("hor", "adev_gyro", "adev_accel")}
    k = naive["hor"]["mean"] / ref["hor"]["mean"]
    restored = all(abs(v - 1.0) <= RESTORED for v in r.values())
    ruined = k >= FOLDED
    txt = (f"- **Chain {x}**: naive decimation of the vibrating IMU ends the outage at "
           f"{naive['hor']['mean']:.1f} m, {k:.2f} times the vibration-free {ref['hor']['mean']:.1f} m "
           f"({'at least' if ruined else 'less than'} {FOLDED:g} times), with the 1 s Allan deviation "
           f"{naive['adev_gyro']['mean'] / ref['adev_gyro']['mean']:.1f} times (gyro) and "
           f"{naive['adev_accel']['mean'] / ref['adev_accel']['mean']:.1f} times (accelerometer) the "
           f"vibration-free one's. The FIR decimation ends it at {fir['hor']['mean']:.1f} m "
           f"({pct_change(fir['hor']['mean'], ref['hor']['mean']):+.1f} %), Allan deviation at 1 s "
           f"{pct_change(fir['adev_gyro']['mean'], ref['adev_gyro']['mean']):+.1f} % (gyro) and "
           f"{pct_change(fir['adev_accel']['mean'], ref['adev_accel']['mean']):+.1f} % (accelerometer): "
           f"{'within' if restored else 'not within'} {100 * RESTORED:.0f} % of the vibration-free run")
    if notch:
        txt += (f"; the dynamic notch before it: {notch['hor']['mean']:.1f} m "
                f"({pct_change(notch['hor']['mean'], fir['hor']['mean']):+.1f} % against the FIR alone)")
    verdict = ("the issue's criterion holds" if restored and ruined else
               "the issue's criterion does not hold: " + "; ".join(
                   s for s, bad in ((f"naive decimation is only {k:.2f} times the vibration-free error", not ruined),
                                    ("the FIR decimation misses the 10 % band", not restored)) if bad))
    return txt + f". So {verdict}."


def naive_white_noise(agg, x, free="paper@1k"):
    """What naive decimation does without vibration: the white noise of 50-500 Hz folds onto
    0-50 Hz, so the 1 s Allan deviation (the noise density near 0 Hz) grows by about
    sqrt(1000 / 100) against the FIR decimation's; the ratio measured, and the outage-end
    error it gives."""
    ref, naive = agg.get(f"{free}/fir-{x}"), agg.get(f"{free}/naive-{x}")
    if not (ref and naive):
        return ""
    g = naive["adev_gyro"]["mean"] / ref["adev_gyro"]["mean"]
    a = naive["adev_accel"]["mean"] / ref["adev_accel"]["mean"]
    return (f"- **Naive decimation without vibration** (chain {x}): the sensor's white noise above 50 Hz "
            f"folds into the band too, so the 1 s Allan deviation is {g:.2f} (gyro) and {a:.2f} "
            f"(accelerometer) times the FIR decimation's (√10 = {math.sqrt(10):.2f} for white noise "
            f"decimated by 10 without a filter), and the outage ends at {naive['hor']['mean']:.1f} m "
            f"against {ref['hor']['mean']:.1f} m ({pct_change(naive['hor']['mean'], ref['hor']['mean']):+.0f} %): "
            "an output data rate without its digital low-pass costs even on a quiet airframe.")


def sensor_rate_vs_direct_sampling(agg, x, free="paper@1k", direct="paper"):
    """The vibration-free FIR-decimated run against the paper's IMU sampled at 100 Hz
    directly (same chain): the same noise densities near 0 Hz, so the same drift expected
    (within :data:`CLOSE`)."""
    ref, d = agg.get(f"{free}/fir-{x}"), agg.get(f"{direct}/{x}")
    if not (ref and d):
        return ""
    ch = pct_change(ref["hor"]["mean"], d["hor"]["mean"])
    word = "as" if abs(ch) <= 100 * CLOSE else "unlike"
    return (f"- **Against sampling at 100 Hz** (chain {x}): `{free}/fir-{x}` ends the outage at "
            f"{ref['hor']['mean']:.1f} m, `{direct}/{x}` (the paper's IMU sampled at 100 Hz) at "
            f"{d['hor']['mean']:.1f} m ({ch:+.1f} %), {word} expected from the same noise density "
            f"near 0 Hz; 1 s Allan deviation of the gyro {ref['adev_gyro']['mean'] / d['adev_gyro']['mean']:.2f} "
            "times the directly sampled one's.")

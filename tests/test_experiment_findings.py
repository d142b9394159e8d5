"""The rules of the report's conclusions (imuflow.experiment.findings).

Each finding is given small hand-written results whose right conclusion is known (B clearly
lower, B clearly higher, no difference; a figure near one reference or another) and must say
it. These test the rules, not earlier output: the numbers are made up for the case.
"""

import math

import pytest

from imuflow.experiment import findings as F

PAPER_A, PAPER_B = math.hypot(200.0, 300.0), math.hypot(50.0, 50.0)   # the paper's Fig. 7, derived


def _stats(mean, std=1.0):
    return {"mean": mean, "std": std, "rms": mean, "n": 20}


def _paired(mean, se):
    return {"mean": mean, "se": se, "b_lower": 0, "n": 20}


# --- shared rules -----------------------------------------------------------------------------------

def test_significance_is_more_than_two_standard_errors():
    assert F.significant(_paired(-3.0, 1.0)) and F.significant(_paired(3.0, 1.0))
    assert not F.significant(_paired(1.9, 1.0))
    assert not F.significant(_paired(5.0, math.nan))        # one seed: no standard error
    assert "about two standard errors" in F.significance_rule(20) and "with 20 seeds" in F.significance_rule(20)


def test_same_is_a_relative_tolerance():
    assert F.same(104.0, 100.0) and not F.same(106.0, 100.0)
    assert F.same(114.0, 100.0, F.CLOSE) and not F.same(116.0, 100.0, F.CLOSE)


def test_rms_scatter_is_one_over_root_two_n():
    assert F.rms_scatter(20) == pytest.approx(1 / math.sqrt(40))
    assert F.rms_scatter(20, 2) == pytest.approx(1 / math.sqrt(80))


def test_term_labels_read_as_english():
    assert F.term_label("gyro_bias_instability") == "the gyro bias instability"
    assert F.term_label("gyro_turn_on") == "the turn-on gyro bias"
    assert F.term_label("accel_white") == "the accel white noise"


def test_dominant_term_is_the_largest_horizontal_variance():
    case = {"ned_m": [5.0, 5.0, 1.0], "terms": {"gyro_white": [3.0, 3.0, 0.0], "gyro_bias_instability": [4.0, 4.0, 0.0],
                                               "accel_white": [0.0, 0.0, 1.0]}}
    name, share = F.dominant_term(case)
    assert name == "gyro_bias_instability" and share == pytest.approx(16 / 25)


def test_nees_word_against_six_states():
    assert F.nees_word(50.0) == "over-confident"
    assert F.nees_word(6.6) == "consistent"
    assert F.nees_word(2.0) == "under-confident"


def test_nearest_case_by_ratio_within_a_factor():
    assert F.nearest_case(361.0, 34.0, 329.0) == "unknown"
    assert F.nearest_case(40.0, 34.0, 329.0) == "known"
    assert F.nearest_case(120.0, 34.0, 329.0) is None


def test_times_word():
    assert F.times_word(2.0) == "twice" and F.times_word(3) == "three times" and F.times_word(2.5) == "2.5 times"


# --- the headline -----------------------------------------------------------------------------------

def test_gnss_valid_both_at_when_no_difference():
    s = F.gnss_valid_comparison(_stats(2.39), _stats(2.40), _paired(0.003, 0.003))
    assert s.startswith("With GNSS, A and B are both at 2.4 m") and "+0.4 %" in s


def test_gnss_valid_both_at_when_significant_but_negligible():
    s = F.gnss_valid_comparison(_stats(3.21), _stats(3.22), _paired(0.006, 0.001))
    assert "both at" in s


def test_gnss_valid_says_b_lower_when_clearly_lower():
    s = F.gnss_valid_comparison(_stats(10.0), _stats(8.0), _paired(-2.0, 0.2))
    assert "B is lower than A" in s and "−" not in s.split("(")[0]


def test_gnss_valid_says_b_higher_when_clearly_higher():
    assert "B is higher than A" in F.gnss_valid_comparison(_stats(2.0), _stats(3.0), _paired(1.0, 0.1))


def test_receiver_bound_when_fused_is_of_the_fixes_size():
    assert F.receiver_bound(2.4, 2.9, 0.007) == "bounded by the simulated receiver, not by the IMU"
    assert "averages the receiver's error down" in F.receiver_bound(0.8, 3.2, 0.007)
    assert "share of the IMU" in F.receiver_bound(2.4, 2.9, 1.0)


def test_outage_comparison_no_difference():
    s = F.outage_comparison(_stats(40.4, 18.1), _stats(43.3, 15.4), _paired(2.88, 2.17))
    assert "the paired difference, +2.9 ± 2.2 m, is not distinguishable from zero" in s
    assert s.startswith("At the end of the outage the horizontal error is 40 ± 18 m for A and 43 ± 15 m for B")


def test_outage_comparison_b_clearly_lower():
    s = F.outage_comparison(_stats(361.0), _stats(71.0), _paired(-290.0, 10.0))
    assert "B is lower by 290.0 ± 10.0 m (paired)" in s and "not distinguishable" not in s


def test_outage_comparison_b_clearly_higher():
    assert "B is higher by 12.0 ± 3.0 m" in F.outage_comparison(_stats(40.0), _stats(52.0), _paired(12.0, 3.0))


def test_versus_paper_change():
    # the paper's B is 80 % below its A: -0.80 * 40 = -32 m expected
    assert F.versus_paper_change(_paired(2.9, 2.2), 40.0) == "not the paper's −80 %"
    assert F.versus_paper_change(_paired(-31.0, 2.0), 40.0) == "as the paper's −80 %"
    assert F.versus_paper_change(_paired(-15.0, 2.0), 40.0) == "not the paper's −80 %"


def test_ratio_to_paper_directions():
    assert F.ratio_to_paper(40.4, PAPER_A, "A") == "Our A is 9 times below the paper's A"
    assert F.ratio_to_paper(3 * PAPER_A, PAPER_A, "A") == "Our A is 3 times above the paper's A"
    assert "of the size of the paper's A (300 against 361 m)" in F.ratio_to_paper(300.0, PAPER_A, "A")


def test_what_drives_the_drift_when_b_is_not_lower():
    s = F.what_drives_the_drift(False, "the gyro bias instability", 32.2, 32.3, 44.1, 32.2)
    assert s == ("the pre-processing does not remove what drives the drift: the gyro bias instability and "
                 "the state the filter holds when GNSS is lost (next sections)")
    # the fusion no worse than the sensor's own drift: the state is not named
    s = F.what_drives_the_drift(False, "the gyro bias instability", 32.2, 32.3, 33.0, 32.2)
    assert "state the filter holds" not in s and "the gyro bias instability" in s
    # the pre-processed drift changed and no excess: nothing named
    assert "does not lower the outage error" in F.what_drives_the_drift(False, "x", 32.2, 20.0, 33.0, 32.2)


def test_what_drives_the_drift_when_b_is_lower():
    s = F.what_drives_the_drift(True, "the gyro bias instability", 32.2, 10.0, 44.1, 32.2)
    assert "lowers the sensor's own drift (free-inertial 32 → 10 m)" in s
    s = F.what_drives_the_drift(True, "the gyro bias instability", 32.2, 32.3, 44.1, 32.2)
    assert "B's gain comes from the filter" in s


def test_paper_a_as_free_inertial_picks_the_nearer_closed_form():
    s = F.paper_a_as_free_inertial(34.0, 329.0, "the turn-on gyro bias (0.3 deg/s)")
    assert s == ("The paper's 200-300 m are the size of a free-inertial drift with the turn-on gyro bias "
                 "(0.3 deg/s) not estimated at all: 329 m horizontal (closed form).")
    assert "sensor's own free-inertial drift" in F.paper_a_as_free_inertial(300.0, 3000.0, "x")
    assert "match no free-inertial drift" in F.paper_a_as_free_inertial(30.0, 3000.0, "x")


# --- the variants -----------------------------------------------------------------------------------

def _hor(env, **chains):
    return {f"{env}/{c.replace('_', '+')}": v for c, v in chains.items()}


def test_chains_spread():
    hor = _hor("paper", A=40.0, A_allan=43.1, lpf=43.3, wden=43.1, B=43.3)
    spread, agree = F.chains_spread(hor, "paper")
    assert spread == pytest.approx(0.2) and agree
    spread, agree = F.chains_spread(_hor("paper", A_allan=43.0, lpf=43.0, wden=43.0, B=30.0), "paper")
    assert spread == pytest.approx(13.0) and not agree
    assert math.isnan(F.chains_spread({"paper/A": 1.0}, "paper")[0])


NOISE_WHITE = {"raw": {"std": 0.327, "adev_1s": 0.0315, "adev_10s": 0.01068},
               "lpf": {"std": 0.169, "adev_1s": 0.0313, "adev_10s": 0.01068},
               "wden": {"std": 0.081, "adev_1s": 0.0306, "adev_10s": 0.01066},
               "B": {"std": 0.156, "adev_1s": 0.0312, "adev_10s": 0.01067}}


def test_white_variants_pre_processing_changes_nothing_noise_model_does():
    hor = _hor("white", A=21.7, A_allan=19.4, lpf=19.4, wden=19.3, B=19.4)
    s = F.white_variants(hor, NOISE_WHITE)
    assert "within 0.1 m of the same filter" in s
    assert "the per-sample standard deviation falls, the Allan deviation at 1 s and 10 s does not" in s
    assert s.endswith("The A/B difference here is the noise model alone (A+allan against A).")


def test_white_variants_when_the_chains_differ():
    hor = _hor("white", A=21.7, A_allan=19.4, lpf=12.0, wden=19.3, B=12.0)
    s = F.white_variants(hor, NOISE_WHITE)
    assert "The pre-processing changes the outage error here." in s and "noise model alone" not in s


def test_white_variants_noise_table_must_show_the_allan_deviation_kept():
    noise = {k: dict(v) for k, v in NOISE_WHITE.items()}
    noise["B"] = {"std": 0.156, "adev_1s": 0.020, "adev_10s": 0.005}
    assert "the noise table below" not in F.white_variants(_hor("white", A=21.7, A_allan=19.4, lpf=19.4,
                                                                 wden=19.3, B=19.4), noise)


def test_above_variants():
    hor = {**_hor("white", A_allan=19.4), **_hor("white+above", A=21.8, A_allan=19.4, lpf=19.4)}
    assert "so removing it buys little in position" in F.above_variants(hor)
    hor = {**_hor("white", A_allan=19.4), **_hor("white+above", A=21.8, A_allan=19.4, lpf=12.0)}
    assert "yet the prefilter changes it by -38 %" in F.above_variants(hor)
    hor = {**_hor("white", A_allan=19.4), **_hor("white+above", A=41.8, A_allan=39.4, lpf=19.4)}
    s = F.above_variants(hor)
    assert "+103 % against white noise alone" in s and "the prefilter takes it off" in s


def _aliased_agg(nees_b, rejected_b):
    return {"white+aliased/B": {"nees": nees_b, "rejected": rejected_b}, "white/B": {"nees": 48.7, "rejected": 0.1}}


def test_aliased_variants_cannot_be_fixed_after_the_sampler():
    hor = _hor("white+aliased", A=121.0, A_allan=118.0, lpf=118.4, wden=117.6, B=118.4)
    noise = {"white": NOISE_WHITE, "white+aliased": {"raw": {"adev_1s": 0.1705}, "B": {"adev_1s": 0.1705}}}
    s = F.aliased_variants(hor, _aliased_agg(127.7, 66.9), noise)
    assert "raises the Allan deviation at 1 s from 0.0315 to 0.1705 deg/s (5.4 times" in s
    assert "no filter after the sampler can tell it from motion" in s
    assert "becomes over-confident (NEES 128 against 49 without vibration) and rejects fixes" in s
    assert s.endswith("Only an anti-alias filter before the sampler (or a higher sampling rate with one) prevents it.")


def test_aliased_variants_when_the_chain_helps():
    hor = _hor("white+aliased", A=121.0, A_allan=118.0, lpf=60.0, wden=117.6, B=60.0)
    s = F.aliased_variants(hor, _aliased_agg(10.0, 0.0), None)
    assert "the whole chain changes the error by -49 % against the raw IMU with the Allan model" in s
    assert "prevents it" not in s and "over-confident" not in s


def test_paper_variants():
    hor = _hor("paper", A=40.4, A_allan=43.1, lpf=43.3, wden=43.1, B=43.3)
    label = "the gyro bias instability (0.024 deg/s, flat from 1 s to 1000 s)"
    s = F.paper_variants(hor, label, 0.92, True)
    assert "agree within 0.2 m; the gyro bias instability (0.024 deg/s" in s
    assert s.endswith("dominates the 30 s drift and lives at the frequencies no pre-processing touches.")
    s = F.paper_variants(hor, label, 0.3, False)
    assert "is the largest part of the 30 s drift." in s and "no pre-processing touches" not in s
    s = F.paper_variants({"paper/A": 40.4, "paper/B": 43.3}, label, 0.92, True)
    assert "chains" not in s and "(B). The gyro bias instability" in s


def test_vibration_on_paper_adds_in_quadrature():
    hor = {**_hor("paper", A=40.4, B=43.3), **_hor("white", A=21.7, B=19.4),
           **_hor("white+aliased", B=118.4), "white+aliased/A": 121.0,
           **_hor("paper+above", A=40.7, B=43.3),
           **_hor("paper+aliased", A=125.6, A_allan=111.6, lpf=114.8, wden=113.8, B=114.8)}
    s = F.vibration_on_paper(hor)
    assert "Above the band the vibration changes nothing against `paper/*`" in s
    assert "aliased, it adds what it adds to white noise (in quadrature 126 m and 125 m)" in s
    assert s.endswith("and the chains stay together.")
    hor["paper+aliased/A"], hor["paper+above/B"] = 69.0, 60.0
    s = F.vibration_on_paper(hor)
    assert "changes the error against `paper/*`" in s and "adds less than it adds to white noise" in s


def test_aliasing_not_fixable():
    assert "cannot fix after the sampler" in F.aliasing_not_fixable(_hor("white+aliased", A_allan=118.0, B=118.4))
    assert "takes 49 % off it" in F.aliasing_not_fixable(_hor("white+aliased", A_allan=118.0, B=60.0))
    assert "not run here" in F.aliasing_not_fixable({})


# --- the paper's other results -------------------------------------------------------------------

def test_allan_recovery():
    ratios = {"gyro N": 0.994, "gyro B": 0.998, "gyro K": 0.669, "accel N": 0.996, "accel B": 1.029}
    bounds = {"gyro N": (0.9926, 0.9954), "gyro B": (0.98, 1.02), "gyro K": (0.516, 1.171),
              "accel N": (0.9948, 0.9972), "accel B": (1.005, 1.05)}
    s = F.allan_recovery(ratios, bounds)
    assert s.startswith("N and B come back within 2.9 %")
    assert "just outside a 68 % bound that is a fraction of a per cent wide" in s
    assert "hence its wide bounds (0.52-1.17 of the paper's value)" in s
    bounds = {**bounds, "gyro N": (0.90, 0.95), "gyro K": (0.9, 1.1)}
    s = F.allan_recovery({**ratios, "gyro N": 0.925}, bounds)
    assert "for N the paper's value lies outside the 68 % bounds" in s and "hence its narrow bounds" in s
    # a short record: K not identified, bounds from 0
    s = F.allan_recovery({**ratios, "gyro K": 0.0}, {**bounds, "gyro K": (0.0, 4.15)})
    assert "hence its wide bounds (0.00-4.15 of the paper's value)" in s


def test_folding_and_its_consequence():
    assert F.folding({100.0: [49.0, 49.0, 11.0], 50.0: [1.0, 1.0, 11.0]}) == "89 Hz appears at 11 Hz"
    assert "the reason the aliased vibration" in F.folded_lines_consequence(_hor("white+aliased", A_allan=118.0, B=118.4))
    assert "yet the pre-processing took 49 %" in F.folded_lines_consequence(_hor("white+aliased", A_allan=118.0, B=60.0))


def test_wavelet_levels():
    assert F.wavelet_levels({3: 0.35, 4: 0.26, 5: 0.19}, 1.0).endswith("as the paper says, more levels remove more.")
    assert "do not always remove more" in F.wavelet_levels({3: 0.35, 4: 0.40, 5: 0.19}, 1.0)


def test_the_aliased_bullet_is_written_beside_the_sensor_rate_variants():
    """Every default variant run (the 1 kHz chains too): the report still reads the aliased
    variants (their bullet needs only the chains that run at 100 Hz; it was dropped once the
    decimating chains joined CHAINS)."""
    from imuflow.experiment import report
    from imuflow.experiment.runner import DEFAULT_VARIANTS
    hors = {"A": 121.0, "A+allan": 118.0, "lpf": 118.4, "wden": 117.6, "B": 118.4}
    agg = {v: {"hor": {"mean": hors.get(v.split("/")[1], 40.0)}, "nees": 6.0, "rejected": 0.0}
           for v in DEFAULT_VARIANTS if v.startswith("white+aliased/")}
    assert any(v.startswith("paper@1k") for v in DEFAULT_VARIANTS)
    text = report._variant_discussion(agg, None, None, None)
    assert "- **Vibration aliased into the band** (`white+aliased/*`" in text
    assert "121 m (A), 118 m (raw, Allan model)" in text

"""The rules of the report's causes, "Why the numbers differ" (imuflow.experiment.causes).

Each cause is given small hand-written diagnostics (free-inertial runs and closed forms, the
decomposition of the outage error, the heading and GNSS checks, the noise table) whose right
conclusion is known, both ways, and must say it. These test the rules, not earlier output.
"""

from imuflow.experiment import causes as C

G = 9.79          # m/s^2 at 40 deg N, 5000 m (close enough for the hand-made cases)


# --- 1. free-inertial drift ------------------------------------------------------------------------

def test_runs_agree_with_the_closed_form_within_twice_their_scatter():
    s = C.runs_vs_closed_form([20.7, 24.7, 2.2], [24.0, 24.0, 2.2], 20)
    assert "relative scatter is about 16 %" in s and "ratios 0.86, 1.03, 1.00" in s
    assert s.endswith("all within twice that scatter)")
    s = C.runs_vs_closed_form([12.0, 24.7, 2.2], [24.0, 24.0, 2.2], 20)       # N at half the closed form
    assert s.endswith("N outside twice that scatter)")


def test_preprocessing_and_drift_three_ways():
    assert C.preprocessing_and_drift([20.7, 24.7, 2.2], [20.7, 24.7, 2.2]).endswith("does not change the drift")
    assert C.preprocessing_and_drift([20.0, 20.0, 2.0], [10.0, 10.0, 2.0]).endswith("lowers the drift by 50 %")
    assert C.preprocessing_and_drift([20.0, 20.0, 2.0], [30.0, 30.0, 2.0]).endswith("raises the drift by 50 %")


def test_design_note_within_a_factor():
    assert C.known_drift_vs_design_note([24.0, 24.0, 2.2]) == 'the design note\'s "about 20 m and 2 m"'
    assert C.known_drift_vs_design_note([60.0, 60.0, 2.2]).startswith("not the design note's")


def test_largest_share_most_of_it_or_its_share():
    case = {"ned_m": [24.0, 24.0, 2.2], "terms": {"gyro_bias_instability": [23.0, 23.0, 0.0],
                                                 "gyro_white": [6.1, 6.1, 0.0]}}
    assert C.largest_share(case, "the gyro bias instability") == "the gyro bias instability is most of it"
    case = {"ned_m": [10.0, 10.0, 1.0], "terms": {"gyro_bias_instability": [6.0, 6.0, 0.0],
                                                 "gyro_white": [5.0, 5.0, 0.0], "accel_white": [5.7, 5.7, 1.0]}}
    assert C.largest_share(case, "x") == "the largest term, x, is 36 % of its variance"


def test_paper_a_is_the_drift_of_unestimated_biases():
    s = C.paper_a_vs_unknown_runs([248.0, 193.0, 23.0], [20.7, 24.7, 2.2])
    assert "That is the size of the paper's 200 m (latitude) and 300 m (longitude) for A" in s
    assert "as if the gyro biases had not been estimated" in s
    assert C.paper_a_vs_unknown_runs([2480.0, 1930.0, 23.0], [207.0, 247.0, 2.2]).startswith("Not so")
    assert C.paper_a_vs_unknown_runs([2480.0, 1930.0, 23.0], [20.7, 24.7, 2.2]).startswith("Neither")


def test_paper_altitude_needs_nine_times_the_worst_bias():
    s = C.paper_altitude(12.7, 22.8, 30.0)
    # 2 h / T^2 = 0.444 m/s^2 = 45 mg, 9 times the data sheet's 5 mg
    assert "has no counterpart" in s and "0.44 m/s² (45 mg), 9 times the data sheet's worst bias figure" in s
    assert "has a counterpart" in C.paper_altitude(150.0, 160.0, 30.0)
    assert "within the data sheet's worst bias figure" in C.paper_altitude(12.7, 22.8, 120.0)


# --- 2. the fusion's state -----------------------------------------------------------------------

def test_fusion_is_free_inertial_when_the_check_reproduces_it():
    assert "reproduces the fused error" in C.fusion_is_free_inertial(44.5, 44.1)
    s = C.fusion_is_free_inertial(20.0, 44.1)
    assert "gives 20 m against the fused 44 m" in s and "not a plain propagation" in s


def test_bias_estimates_quality_three_ways():
    assert C.bias_estimates_quality(32.7, 32.2).endswith("they are about as good.")
    assert C.bias_estimates_quality(15.0, 28.0).endswith("they do no worse.")
    assert C.bias_estimates_quality(64.4, 32.2).endswith("they drift 2.0 times as far.")
    assert C.bias_as_good(15.0, 28.0) and not C.bias_as_good(64.4, 32.2)


FLICKER = {"tc_max_s": 30.0, "sigma_over_b": 1.43, "b_deg_s": 0.024, "sigma_deg_s": 0.0342}


def test_bias_error_is_the_fast_flicker_or_a_multiple():
    s = C.bias_error_vs_fast_flicker([0.037, 0.030], FLICKER)
    assert "is the fast part of the bias instability, which no estimator can carry forward: in the" in s
    assert "1.43 B = 0.034 deg/s." in s
    assert "is 3.0 times the fast part" in C.bias_error_vs_fast_flicker([0.1026, 0.1026], FLICKER)


def test_nav_state_excess_mostly_tilt_mostly_velocity_or_none():
    # tilt 0.3 deg: g theta T^2 / 2 = 23 m over 30 s; velocity 0.05 m/s: 1.5 m
    s = C.nav_state_excess(42.0, 32.0, [0.212, 0.212], [0.035, 0.035, 0.0], 30.0, G)
    assert "mostly from the tilt" in s and "g θ T²/2 = 23 m" in s
    s = C.nav_state_excess(42.0, 32.0, [0.01, 0.01], [0.5, 0.5, 0.0], 30.0, G)
    assert "mostly from the velocity" in s
    s = C.nav_state_excess(42.0, 32.0, [0.212, 0.212], [0.38, 0.38, 0.0], 30.0, G)
    assert "comes from the tilt" in s and "and the velocity" in s
    assert "costs little" in C.nav_state_excess(33.0, 32.0, [0.2, 0.2], [0.1, 0.1, 0.0], 30.0, G)


def test_tilt_bias_ambiguity_when_of_the_same_order():
    # 0.24 deg of tilt = 4.2 mg of gravity against a 2.5 mg bias error: the same order
    s = C.tilt_bias_ambiguity([0.24, 0.29], [2.54, 2.47, 2.35], G, 2.0)
    assert "GNSS fixes the sum, not the parts" in s and "2 mg repeatability is 0.11 deg of tilt" in s
    assert "is not of the order of" in C.tilt_bias_ambiguity([2.4, 2.9], [0.25, 0.25, 0.2], G, 2.0)


def _heading(h0, h1, out0, out1, b0=(0.036, 0.032), b1=(0.037, 0.032)):
    return {"paper": {"heading_deg": h0, "gyro_bias_xy_deg_s": list(b0), "outage_horizontal_m": out0, "seeds": 10},
            "paper, no vertical turn-on bias": {"heading_deg": h1, "gyro_bias_xy_deg_s": list(b1),
                                                "outage_horizontal_m": out1, "seeds": 10}}


def test_heading_does_not_drive_the_outage_error():
    s = C.heading_not_driving(62.5, 2.0, _heading(65.0, 45.0, 35.0, 35.0))
    assert s.startswith("The heading is not observable either (RMS error 62 deg at 120 s, initial 1σ 2 deg)")
    assert "but it does not drive the outage error" in s and "heading error falls from 65 to 45 deg" in s
    assert "and the outage error (35 → 35 m) stay." in s
    s = C.heading_not_driving(62.5, 2.0, _heading(65.0, 45.0, 35.0, 35.0, b1=(0.02, 0.02)))
    assert "stays (the x/y bias errors" in s and "change)" in s


def test_heading_drives_the_outage_error_when_it_falls_with_it():
    s = C.heading_not_driving(62.5, 2.0, _heading(65.0, 20.0, 35.0, 20.0))
    assert "and it drives part of the outage error" in s and "changes (35 → 20 m)" in s


def test_heading_check_inconclusive_when_the_heading_hardly_changes():
    s = C.heading_not_driving(60.0, 2.0, _heading(60.0, 55.0, 35.0, 33.0))
    assert "this check cannot tell" in s
    assert C.heading_not_driving(1.0, 2.0, _heading(60.0, 55.0, 35.0, 33.0)).startswith("The heading is observed")


def test_white_noise_fusion_ratio_and_causes():
    s = C.white_noise_fusion(24.5, 9.2, 14.4, 17.5, [0.0095, 0.0102, 0.2207])
    assert "is 2.7 times the white noise's own free-inertial drift (9 m)" in s
    assert "its bias estimates on the true state drift 14 m and its navigation state on the true biases 18 m" in s
    s = C.white_noise_fusion(24.5, 9.2, 9.5, 17.5, [0.0095, 0.0102, 0.2207])
    assert "bias estimates" not in s.split(";")[-1] and "navigation state on the true biases 18 m" in s
    assert "the filter adds little" in C.white_noise_fusion(10.0, 9.2, 9.5, 9.5, [0.0, 0.0, 0.0])


def test_covariance_verdict_with_the_scatter_of_the_seeds():
    # 20 seeds: scatter 1/sqrt(80) = 11 %, limit 1.22
    assert C.covariance_verdict([22.7, 22.1], [31.6, 33.2], 20)[0] == "over-confident"
    assert C.covariance_verdict([35.2, 33.6], [29.8, 32.5], 20)[0] == "consistent"
    assert C.covariance_verdict([60.0, 60.0], [29.8, 32.5], 20)[0] == "conservative"
    # the same ratio of 1.45 with 3 seeds (scatter 29 %, limit 1.58) is not distinguishable
    assert C.covariance_verdict([22.7, 22.1], [31.6, 33.2], 3)[0] == "consistent"
    s = C.covariance_sentence([35.2, 33.6, 2.0], [29.8, 32.5, 4.0], [22.7, 22.1, 2.6], [31.6, 33.2, 4.3], 20)
    assert "the data-sheet filter is consistent (actual / 1σ 0.91) and the Allan-tuned filter over-confident (1.45" in s


DRIFT = {"T_s": 30.0, "b_identified_deg_s": 0.0239, "gm_sigma_over_b": [1.518], "gm_tau_s": [300.0],
         "gm_range_s": (1.0, 1000.0), "gm_ripple": 0.7,
         "filter_gm_m": 4.7, "flicker_m": 23.0, "datasheet_sigma_deg_s": 0.3, "datasheet_tau_s": 3600.0,
         "datasheet_gm_m": 11.2}
DRIFT3 = {**DRIFT, "gm_sigma_over_b": [1.03, 0.99, 1.04], "gm_tau_s": [0.794, 17.8, 398.0],
          "gm_ripple": 0.042, "filter_gm_m": 21.5}


def test_allan_model_cause():
    s = C.allan_model_cause("over-confident", DRIFT, True)
    assert s.startswith("The reason is measurable: `noise_from_allan_model` maps")
    assert "(σ = 1.52 B, τ = 300 s)" in s and "far smaller than flicker noise has" in s
    assert "drifts 4.7 m per horizontal axis, the simulated flicker 23.0 m" in s and "1 h Gauss-Markov" in s
    assert s.endswith("would make B's covariance honest; by itself it would not make its error smaller.")
    assert C.allan_model_cause("over-confident", DRIFT, False).endswith("covariance honest.")
    assert C.allan_model_cause("consistent", DRIFT, True).startswith(
        "The Allan-tuned filter's covariance is consistent here, though its model is measurably short")
    s = C.allan_model_cause("over-confident", {**DRIFT, "filter_gm_m": 20.0}, True)
    assert "close to what the simulated flicker has" in s and "reason" not in s
    s = C.allan_model_cause("consistent", DRIFT3, True)
    assert s.startswith("`noise_from_allan_model` maps the bias instability B to a sum of 3 first-order "
                        "Gauss-Markov processes (τ = 0.794, 17.8, 398 s; σ = 1.03, 0.99, 1.04 B) whose "
                        "Allan deviation holds the flicker floor within 4 % from 1 s to 1000 s")
    assert "close to what the simulated flicker has: over 30 s" in s and "drifts 21.5 m" in s


# --- 3. the GNSS error model ---------------------------------------------------------------------

def test_gnss_fused_vs_fixes_nees_verdict():
    assert C.gnss_fused_vs_fixes(2.91, 4.84, 2.39, 2.40, 50.0, 50.0).endswith(": both over-confident.")
    assert C.gnss_fused_vs_fixes(2.91, 4.84, 2.39, 2.40, 50.0, 6.0).endswith(": A over-confident, B consistent.")


GC = {"default": {"fix_horizontal_rms_m": 3.02, "fused_horizontal_rms_m": 2.61, "mean_nees": 41.0,
                  "outage_horizontal_m": 31.0, "seeds": 5},
      "white": {"fix_horizontal_rms_m": 3.18, "fused_horizontal_rms_m": 0.79, "mean_nees": 6.6,
                "outage_horizontal_m": 31.2, "seeds": 5}}


def test_receiver_check_the_error_with_gnss_is_the_receivers():
    s = C.receiver_check(GC)
    assert "The filter averages white receiver noise away and cannot separate the receiver's slowly varying" in s
    assert "taking it as white makes it over-confident" in s
    assert "The error with GNSS is the receiver's, not the IMU's; the outage-end error hardly moves (31 against 31 m)." in s


def test_receiver_check_when_the_white_receiver_changes_nothing():
    gc = {"default": GC["default"], "white": {**GC["white"], "fused_horizontal_rms_m": 2.5, "mean_nees": 40.0,
                                              "outage_horizontal_m": 60.0}}
    s = C.receiver_check(gc)
    assert "does not average white receiver noise away" in s and "makes it over-confident" not in s
    assert "does not follow the receiver's error model; the outage-end error moves (60 against 31 m)." in s


def test_paper_receiver_no_pre_processing_takes_20_percent_off():
    s = C.paper_receiver(2.39, 2.91, 0.007)
    assert s.startswith("The paper's ~10 m and ~8 m say its receiver was about a 10 m one (it states none).")
    assert "is 0.7 cm, so no IMU pre-processing can take 20 % off a receiver-bound error" in s
    s = C.paper_receiver(0.8, 3.2, 0.007)
    assert "say little of its receiver" in s and "against a fused error of 0.80 m" in s


# --- 4. the noise --------------------------------------------------------------------------------

PAPER_NOISE = {"raw": {"std": 0.329, "adev_1s": 0.0346, "adev_10s": 0.0226},
               "lpf": {"std": 0.173, "adev_1s": 0.0345, "adev_10s": 0.0226},
               "wden": {"std": 0.089, "adev_1s": 0.0338, "adev_10s": 0.0226},
               "B": {"std": 0.160, "adev_1s": 0.0344, "adev_10s": 0.0226},
               "B, level-dependent σ": {"std": 0.089, "adev_1s": 0.0338, "adev_10s": 0.0226}}


def _changed_noise():
    r = {k: dict(v) for k, v in PAPER_NOISE.items()}
    r["B"].update(adev_1s=0.020, adev_10s=0.010)
    return r


def test_allan_deviation_stays_and_why():
    assert C.adev_kept(PAPER_NOISE) and not C.adev_kept(_changed_noise())
    s = C.noise_std_vs_adev(PAPER_NOISE)
    assert "from 0.329 to 0.173 deg/s" in s and "the Allan deviation at 1 s stays at 0.0346 → 0.0344 deg/s" in s
    assert "changes from 0.0346 → 0.0200" in C.noise_std_vs_adev(_changed_noise())
    assert C.low_frequency_cause(PAPER_NOISE).startswith("The angle random walk and the bias instability")
    assert "changes the noise near 0 Hz" in C.low_frequency_cause(_changed_noise())


def test_quieter_not_better():
    s = C.quieter_not_better(PAPER_NOISE, 32.2, 32.3)
    assert "looks 2.1 times quieter; the navigation it integrates to is not." in s
    assert C.quieter_not_better(PAPER_NOISE, 32.2, 16.1).endswith("drifts -50 %.")


def test_wavelet_after_prefilter_interaction():
    s = C.wavelet_after_prefilter(PAPER_NOISE)
    assert "after the prefilter the wavelet stage removes little (0.173 → 0.160 deg/s)" in s
    assert "Donoho's threshold" in s
    r = {k: dict(v) for k, v in PAPER_NOISE.items()}
    r["B"]["std"] = 0.047                       # 73 % off after the prefilter, as alone
    assert C.wavelet_after_prefilter(r).startswith("The wavelet stage removes about as much")


def test_level_dependent_sigma():
    s = C.level_dependent_sigma(PAPER_NOISE)
    assert "with the same Allan deviation (0.0338 deg/s at 1 s): better for a plot, no different for the navigation." in s
    r = {k: dict(v) for k, v in PAPER_NOISE.items()}
    r["B, level-dependent σ"] = {"std": 0.160, "adev_1s": 0.020, "adev_10s": 0.01}
    s = C.level_dependent_sigma(r)
    assert "another Allan deviation" in s and "no better for a plot, different for the navigation." in s


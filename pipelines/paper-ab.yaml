# yaml-language-server: $schema=../schemas/pipeline.schema.json
# The A/B experiment of Ma, Zheng & Wu 2007 (section 5, Fig. 7) for one seed, as a graph:
# the same simulated flight through
#   (A) direct Kalman integration: the raw IMU into the GNSS/INS filter with the data-sheet
#       noise model (gnss_fusion's default preset), and
#   (B) pre-processed: optimal FIR low-pass -> wavelet de-noising -> the filter with the
#       noise model identified by Allan variance (the allan node publishes the model of the
#       simulated 7 h static test, recordings/paper-static/allan_model.json),
# each evaluated against the simulator's truth by its own nav_eval (nav_eval_direct.json and
# nav_eval_pre.json in the run folder).
# `imuflow experiment paper` runs the same stages in-process for 20 seeds and the variants
# (see docs/EXPERIMENT.md); another seed here: --set sim.seed=7.
name: paper-ab
description: >
  The paper's flight (due north at 300 m/s, 5000 m, 300 s, GNSS lost 120-150 s) through direct
  Kalman integration (A) and through prefilter + wavelet de-noising + Allan-tuned fusion (B).
rerun: {save: "recordings/runs/{run}/pipeline.rrd"}
record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"]}
nodes:
  - id: sim
    service: source_sim
    params: {scenario: paper, seed: 1}
  # (A) direct integration
  - id: ins_direct
    service: gnss_fusion
    inputs: {imu: sim/imu, gnss: sim/gnss}
    params: {noise_preset: datasheet}
  - id: eval_direct
    service: nav_eval
    inputs: {nav: ins_direct/nav, truth: sim/truth}
    params: {report: nav_eval_direct.json}
  # (B) pre-processed
  - id: lpf
    service: prefilter
    inputs: {imu: sim/imu}
    params: {passband_hz: 10, stopband_hz: 20, attenuation_db: 60}
  - id: wden
    service: wavelet_denoise
    inputs: {imu: lpf/imu}
    params: {wavelet: db5, level: 4, threshold: universal, mode: soft}
  - id: allan
    service: allan_monitor
    inputs: {imu: sim/imu}
    params: {prior: ../recordings/paper-static/allan_model.json}
  - id: ins_pre
    service: gnss_fusion
    inputs: {imu: wden/imu, gnss: sim/gnss, noise: allan/model}
  - id: eval_pre
    service: nav_eval
    inputs: {nav: ins_pre/nav, truth: sim/truth}
    params: {report: nav_eval_pre.json}

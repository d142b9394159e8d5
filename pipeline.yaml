# yaml-language-server: $schema=schemas/pipeline.schema.json
# The default pipeline (`make demo`): the paper's flight (Ma, Zheng & Wu 2007, section 5),
# simulated with the paper's IMU error model, through the paper's IMU pre-processing and a
# loosely coupled GNSS/INS filter, evaluated against the simulator's truth.
name: paper-flight
description: >
  Level flight due north at 300 m/s, 5000 m, from 120 E 40 N for 300 s; IMU at 100 Hz; GNSS at
  1 Hz, lost from 120 s to 150 s. Prefilter (optimal FIR) -> wavelet de-noising (db5, level 4)
  -> GNSS/INS EKF whose process noise is the Allan model identified on a simulated 7 h static
  test (recordings/paper-static/).
rerun: {save: "recordings/runs/{run}/pipeline.rrd"}
record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"]}
nodes:
  - id: sim
    service: source_sim
    params: {scenario: paper, seed: 1}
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
    params: {prior: recordings/paper-static/allan_model.json}
  - id: ins
    service: gnss_fusion
    inputs: {imu: wden/imu, gnss: sim/gnss, noise: allan/model}
  - id: eval
    service: nav_eval
    inputs: {nav: ins/nav, truth: sim/truth}

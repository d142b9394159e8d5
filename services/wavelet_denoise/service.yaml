name: wavelet_denoise
summary: Donoho wavelet threshold de-noising (db5, levels 3-5 as the paper) of what remains inside the motion band, streaming by overlapping blocks.
entry: node.py:WaveletDenoise
stage: imuflow.stages.denoise:Denoise
inputs:
  imu: {schema: ImuBatch, help: "IMU (usually low-passed)"}
outputs:
  imu: {schema: ImuBatch, help: "de-noised IMU; emitted late by the block latency, at true sample times"}
params:
  wavelet: {type: str, default: db5, help: "a PyWavelets discrete wavelet (db1..db38, sym2..sym20, coif1..coif17, ...)"}
  level: {type: int, default: 4, min: 1, max: 10, help: "decomposition depth (the paper: 3, 4, 5)"}
  threshold: {type: str, default: universal, choices: [universal, sure, heursure, minimax, bayes], help: "threshold rule: universal (VisuShrink), SURE, heursure, minimax, BayesShrink"}
  mode: {type: str, default: soft, choices: [soft, hard, garrote], help: "thresholding function"}
  sigma: {type: str, default: level-independent, choices: [level-independent, level-dependent], help: "noise sigma by MAD of the finest details, or per level"}
  translation_invariant: {type: bool, default: false, help: "stationary wavelet transform instead of the decimated DWT"}
  hop: {type: int, default: 0, min: 0, help: "new samples per block (a multiple of 2^level; 0: about the block edge, a balance of latency and work)"}
  block_s: {type: float, default: 0.0, min: 0, unit: s, help: "informational for imuflow check: shortest stream the level must fit (0: one block)"}
  log_every: {type: int, default: 1, min: 0, help: "log every n-th batch to Rerun (0: never)"}
example: |
  - id: wden
    service: wavelet_denoise
    inputs: {imu: lpf/imu}
    params: {wavelet: db5, level: 4, threshold: universal, mode: soft}
rerun_views:
  - {kind: timeseries, origin: gyro, name: "de-noised gyro (rad/s)", role: signal}
  - {kind: timeseries, origin: accel, name: "de-noised accel (m/s²)", role: accel}
  - {kind: timeseries, origin: removed/gyro, name: "gyro removed by de-noising (rad/s)", window_s: 20}
  - {kind: timeseries, origin: removed/accel, name: "accel removed by de-noising (m/s²)", window_s: 20}

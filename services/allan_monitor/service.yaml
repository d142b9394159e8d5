name: allan_monitor
summary: Live Allan deviation and five-term noise identification (Q, N, B, K, R) on static periods, in bounded memory; publishes the noise model the fusion uses and warns when it departs from its baseline.
entry: node.py:AllanMonitorNode
stage: imuflow.stages.allan_monitor:AllanMonitor
inputs:
  imu: {schema: ImuBatch, help: "raw IMU (before any filtering: the model describes the sensor)"}
outputs:
  model: {schema: AllanModel, help: "the identified model: the prior at start, then updates from static data"}
params:
  update_interval_s: {type: float, default: 10.0, min: 0.01, unit: s, help: "sensor time between model updates"}
  assume_static: {type: bool, default: false, help: "use every sample (a static test) instead of detecting static periods"}
  prior: {type: str, default: "", file: in, help: "Allan model JSON (from `imuflow allan FILE --json`) published at start, e.g. from a static test before the flight"}
  min_static_s: {type: float, default: 60.0, min: 0, unit: s, help: "static data needed before the monitor publishes its own model (it must also rest on more samples than the prior)"}
  baseline_s: {type: float, default: 600.0, min: 0, unit: s, help: "static time after which the model becomes the baseline for departure warnings"}
  recent_s: {type: float, default: 60.0, min: 1, unit: s, help: "window of the recent estimate compared with the baseline"}
  departure_factor: {type: float, default: 2.0, min: 1, help: "warn when the recent ADEV at the reference tau is this many times the baseline (e.g. ARW doubling with vibration)"}
  max_overlap: {type: int, default: 256, min: 1, help: "overlap cap of the streaming estimator (memory about 16 x this bytes per octave and axis)"}
  rate_samples: {type: int, default: 64, min: 3, help: "a stream that states no nominal rate (live telemetry): the median interval of its first this many samples gives the rate, its spread stated in the status"}
  min_cluster_samples: {type: int, default: 8, min: 1, help: "samples the cluster at tau = 1 s (where IEEE Std 952 reads N) must hold; at a lower rate (telemetry at 4 Hz) the analysis is not meaningful: said once, no model published"}
  max_jitter: {type: float, default: 0.2, min: 0, help: "spread of the sample intervals (1.4826 MAD / median) above which the analysis is not meaningful (Allan variance assumes even sampling)"}
  max_fit_share: {type: float, default: 1, min: 0.01, max: 1, help: "share of the wall time the model fits may take while batches wait in the input queue: after a fit of F s an update due sooner than F / this after it began is skipped (counted as updates_skipped), so behind a source faster than real time every sample is still analysed, with fewer models (e.g. 0.25 for many IMUs on a small machine); 1 (the default): never skip, so a replay gives the same models on any machine"}
example: |
  - id: allan
    service: allan_monitor
    inputs: {imu: sim/imu}
    params: {prior: recordings/paper-static/allan_model.json}
rerun_views:
  - {kind: figure, origin: adev/gyro, name: "gyro Allan deviation (log-log)", role: allan}
  - {kind: figure, origin: adev/accel, name: "accel Allan deviation (log-log)", role: allan}
  - {kind: timeseries, origin: params/gyro/N, name: "gyro N, angle random walk (rad/√s)"}
  - {kind: timeseries, origin: params/gyro/B, name: "gyro B, bias instability (rad/s)"}
  - {kind: timeseries, origin: params/accel/N, name: "accel N, velocity random walk (m/s/√s)"}
  - {kind: timeseries, origin: params/accel/B, name: "accel B, bias instability (m/s²)"}

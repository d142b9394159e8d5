name: source_synth
summary: Synthetic IMU source (static sensor, white noise) to exercise the runtime; live-paced or as fast as possible.
entry: node.py:SynthSource
stage: imuflow.stages.source_synth:SynthSource
source: true
outputs:
  imu: {schema: ImuBatch, help: "static IMU: gravity on -z specific force (FRD), white noise"}
params:
  rate_hz: {type: float, default: 100.0, unit: Hz, min: 0.001, help: "sample rate"}
  batch: {type: int, default: 10, min: 1, help: "samples per message (small: latency; large: throughput)"}
  duration_s: {type: float, default: 10.0, unit: s, min: 0, help: "length of the stream; 0 runs until stopped"}
  realtime: {type: bool, default: true, help: "pace batches at the sensor rate; false sends as fast as the pipeline takes them"}
  gyro_noise: {type: float, default: 0.001, unit: rad/s, min: 0, help: "white-noise standard deviation per gyro sample"}
  accel_noise: {type: float, default: 0.01, unit: m/s^2, min: 0, help: "white-noise standard deviation per accelerometer sample"}
  seed: {type: int, default: 1, help: "random seed"}
example: |
  - id: synth
    service: source_synth
    params: {rate_hz: 1000, batch: 10}

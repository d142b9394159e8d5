name: decimate
summary: Sensor-rate IMU down to an output rate through the paper's optimal FIR as anti-alias filter (polyphase, only the kept outputs computed), or naively (every M-th sample, as a sensor's ODR) for comparison; output times exact.
entry: node.py:Decimate
stage: imuflow.stages.decimate:Decimate
inputs:
  imu: {schema: ImuBatch, help: "IMU at the sensor rate (a multiple of rate_hz)"}
outputs:
  imu: {schema: ImuBatch, help: "IMU at rate_hz; each sample at the time of the input sample it is centred on"}
params:
  rate_hz: {type: float, default: 100.0, min: 0.001, unit: Hz, help: "output rate; the factor is round(input rate / rate_hz)"}
  mode: {type: str, default: fir, choices: [fir, naive], help: "fir: anti-alias low-pass then downsample; naive: every M-th sample, unfiltered"}
  passband_hz: {type: float, default: 40.0, min: 0, unit: Hz, help: "passed with at most ripple_db (below the output Nyquist frequency)"}
  stopband_hz: {type: float, default: 0.0, min: 0, unit: Hz, help: "attenuated by attenuation_db from here (at most rate_hz - passband_hz); 0: the output Nyquist frequency"}
  ripple_db: {type: float, default: 0.1, min: 0, unit: dB, help: "peak-to-peak passband ripple"}
  attenuation_db: {type: float, default: 60.0, min: 0, unit: dB, help: "stopband attenuation (of what would alias)"}
  method: {type: str, default: remez, choices: [remez, firls], help: "minimax (Parks-McClellan) or least squares"}
  max_taps: {type: int, default: 2001, min: 3, help: "cap on the filter length"}
  fs_hz: {type: float, default: 1000.0, min: 0.001, unit: Hz, help: "input rate when the stream does not state its nominal rate (and for imuflow check)"}
  log_every: {type: int, default: 1, min: 0, help: "log every n-th batch to Rerun (0: never)"}
example: |
  - id: dec
    service: decimate
    inputs: {imu: sim/imu}
    params: {rate_hz: 100, passband_hz: 40}
rerun_views:
  - {kind: timeseries, origin: gyro, name: "decimated gyro (rad/s)", role: signal}
  - {kind: timeseries, origin: accel, name: "decimated accel (m/s²)", role: accel}

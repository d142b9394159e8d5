name: prefilter
summary: Optimal FIR low-pass (Parks-McClellan minimax or least squares) that removes short-term errors above the motion band; timestamps compensated for its delay.
entry: node.py:Prefilter
stage: imuflow.stages.prefilter:Prefilter
inputs:
  imu: {schema: ImuBatch, help: "raw IMU"}
  peaks: {schema: SpectrumPeaks, required: false, help: "vibration lines (spectrum/peaks) that the dynamic notches follow (notch_mode: dynamic)"}
  rotor: {schema: RotorSpeed, required: false, help: "rotor speed (source_sim/rotor): once it has sent samples the dynamic notches follow it and its harmonics instead of the peaks"}
outputs:
  imu: {schema: ImuBatch, help: "low-passed IMU; sample times shifted back by the filter delay, so they are true times"}
params:
  passband_hz: {type: float, default: 10.0, min: 0, unit: Hz, help: "upper edge of the motion band: passed with at most ripple_db"}
  stopband_hz: {type: float, default: 20.0, min: 0, unit: Hz, help: "attenuated by at least attenuation_db from here to Nyquist"}
  ripple_db: {type: float, default: 0.1, min: 0, unit: dB, help: "peak-to-peak passband ripple"}
  attenuation_db: {type: float, default: 60.0, min: 0, unit: dB, help: "stopband attenuation"}
  method: {type: str, default: remez, choices: [remez, firls], help: "minimax (Parks-McClellan) or least squares"}
  phase: {type: str, default: linear, choices: [linear, minimum], help: "linear: delay (N-1)/2; minimum: less delay, nonlinear phase"}
  max_taps: {type: int, default: 401, min: 3, help: "cap on the filter length"}
  fs_hz: {type: float, default: 100.0, min: 0.001, unit: Hz, help: "sample rate for the design when the stream does not state its nominal rate (and for imuflow check)"}
  notch_hz: {type: list, default: [], unit: Hz, help: "fixed vibration lines to notch out (second-order notches)"}
  notch_q: {type: float, default: 10.0, min: 0.1, help: "quality factor of the notches"}
  notch_mode: {type: str, default: fixed, choices: [fixed, dynamic], help: "fixed: only notch_hz; dynamic: also notches that follow the rotor input (once it sends) or else the peaks input"}
  notch_count: {type: int, default: 1, min: 1, help: "dynamic: vibration lines followed (the strongest of each peaks report; the rotor speed is one)"}
  notch_harmonics: {type: int, default: 1, min: 1, help: "dynamic: notches per followed line, at 1, 2, ... times its frequency"}
  notch_min_hz: {type: float, default: 20.0, min: 0, unit: Hz, help: "dynamic: lowest notch frequency (lines below are not followed, centres clipped to it)"}
  notch_max_hz: {type: float, default: 0.0, min: 0, unit: Hz, help: "dynamic: highest notch frequency; 0: 0.45 times the sample rate"}
  notch_slew_hz_s: {type: float, default: 100.0, min: 0, unit: Hz/s, help: "dynamic: fastest change of a fundamental notch (harmonic k: k times it)"}
  notch_block_s: {type: float, default: 0.005, min: 0, unit: s, help: "dynamic: the notches are retuned every this much sensor time"}
  max_gyro_rad_s: {type: float, default: 1000.0, min: 0, unit: rad/s, help: "a gyro value beyond this (no MEMS gyro reaches it: a damaged field) is held like a NaN and counted (out_of_range_values)"}
  max_accel_m_s2: {type: float, default: 10000.0, min: 0, unit: m/s^2, help: "an accelerometer value beyond this is held like a NaN and counted (out_of_range_values)"}
  log_every: {type: int, default: 1, min: 0, help: "log every n-th batch to Rerun (0: never)"}
example: |
  - id: lpf
    service: prefilter
    inputs: {imu: sim/imu}
    params: {passband_hz: 10, stopband_hz: 20, attenuation_db: 60}
rerun_views:
  - {kind: timeseries, origin: gyro, name: "low-passed gyro (rad/s)", role: signal}
  - {kind: timeseries, origin: accel, name: "low-passed accel (m/s²)", role: accel}
  - {kind: figure, origin: response, name: "prefilter magnitude response: gain (dB) against frequency (Hz)"}

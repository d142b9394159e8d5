name: source_sim
summary: Flight simulator with a MEMS IMU error model and GNSS (the paper's flight by default; static, straight, turn, climb, accelerate, or a scenario file).
entry: node.py:SimSource
stage: imuflow.stages.source_sim:SimSource
source: true
outputs:
  imu: {schema: ImuBatch, help: "simulated IMU (errors, vibration and clipping as configured), FRD"}
  gnss: {schema: GnssFix, help: "GNSS fixes (1 Hz by default, with the scenario's outages)"}
  truth: {schema: NavState, help: "true position, velocity, attitude and sensor biases"}
  rotor: {schema: RotorSpeed, help: "motor (rotor) speed at each IMU sample, Hz, when the scenario has rotor vibration (scenario key rotor)"}
params:
  scenario: {type: str, default: paper, file: in, help: "built-in scenario (paper, static, straight, turn, climb, accelerate) or a YAML scenario file (see imuflow/sim/scenario.py)"}
  overrides: {type: dict, default: {}, help: "scenario keys over the chosen scenario, e.g. {imu: ideal} or {gnss: {outages_s: [[120, 150]]}}"}
  seed: {type: int, default: 1, help: "random seed of the IMU and GNSS errors"}
  rate_hz: {type: float, default: 0.0, min: 0, unit: Hz, help: "IMU rate (0: the scenario's, 100 Hz for the paper); a sensor rate of 1-8 kHz with the scenario's rotor vibration feeds decimate"}
  duration_s: {type: float, default: 0.0, min: 0, unit: s, help: "length for paper/static scenarios (0: the scenario's)"}
  batch: {type: int, default: 100, min: 1, help: "IMU samples per message"}
  speed: {type: float, default: 0.0, min: 0, help: "1 = real time, 0 = as fast as the pipeline takes it"}
  truth_decimation: {type: int, default: 1, min: 1, help: "truth at every n-th IMU sample"}
  log_every: {type: int, default: 1, min: 0, help: "log every n-th batch to Rerun (0: never)"}
example: |
  - id: sim
    service: source_sim
    params: {scenario: paper, seed: 1}
rerun_views:
  - {kind: timeseries, origin: imu/gyro, name: "raw gyro (rad/s)", role: signal}
  - {kind: timeseries, origin: imu/accel, name: "raw accel (m/s²)", role: accel}

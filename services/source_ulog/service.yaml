name: source_ulog
summary: A PX4 ULog flight log (.ulg) as IMU per instance (up to the sensor FIFO's rate), GNSS, magnetometer, rotor speed (esc_status), EKF2's estimate and the SITL ground truth, in SI, sent in time order with watermarks.
entry: node.py:UlogSource
stage: imuflow.stages.source_ulog:UlogSource
source: true
outputs:
  imu: {schema: ImuBatch, help: "IMU instance 0 of imu_topic (sensor_combined: the IMU PX4 selected)"}
  imu1: {schema: ImuBatch, help: "IMU instance 1 (vehicle_imu / sensor_accel+sensor_gyro only)"}
  imu2: {schema: ImuBatch, help: "IMU instance 2 (vehicle_imu / sensor_accel+sensor_gyro only)"}
  gnss: {schema: GnssFix, help: "vehicle_gps_position (else sensor_gps): height above the ellipsoid, no position without a fix"}
  mag: {schema: MagBatch, help: "vehicle_magnetometer (else sensor_mag), tesla, body FRD"}
  rotor: {schema: RotorSpeed, help: "esc_status: the mean rotor speed of the ESCs reporting (|esc_rpm| / 60, rev/s), what a dynamic notch follows; where the log has it"}
  reference: {schema: NavState, help: "EKF2's estimate: vehicle_global_position or vehicle_local_position (about its origin), vehicle_attitude interpolated to its times"}
  truth: {schema: NavState, help: "the simulator's truth (SITL *_groundtruth topics), where the log has it"}
params:
  path: {type: str, default: "", required: true, file: in, help: "the PX4 ULog file (.ulg; relative to the pipeline file)"}
  speed: {type: float, default: 0.0, min: 0, help: "1 = real time, 2 = twice as fast, 0 = as fast as the pipeline takes it"}
  imu_topic: {type: str, default: auto, choices: [auto, fastest, sensor_combined, vehicle_imu, "sensor_accel+sensor_gyro", "sensor_gyro_fifo+sensor_accel_fifo"], help: "where the IMU outputs come from; auto: the topic with the most samples among the first three (sensor_combined in PX4's default logging); fastest: the one with the highest sample rate, at that rate (the sensor FIFO, 1-8 kHz, where the log has it: PX4's SDLOG_PROFILE high rate / FIFO bits)"}
  batch_s: {type: float, default: 0.2, min: 0.001, unit: s, help: "sensor time per batch (every output is complete up to its end)"}
example: |
  - id: px4
    service: source_ulog
    params: {path: flight.ulg}
rerun_views:
  - {kind: timeseries, origin: imu/gyro, name: "raw gyro (rad/s)", role: signal}
  - {kind: timeseries, origin: imu/accel, name: "raw accel (m/s²)", role: accel}

# yaml-language-server: $schema=../schemas/pipeline.schema.json
# A real PX4 log at its highest IMU rate through the vibration chain (issue 15): a CubeOrange
# on the ground (../shared/data/px4/sample_log_small.ulg, 6.5 s). The source sends the IMU
# topic with the highest sample rate (imu_topic: fastest): the sensor FIFO
# (sensor_gyro_fifo + sensor_accel_fifo, 1-8 kHz) where a log has it; this one, like every
# shared ULog, has none (sensor_gyro / sensor_accel are logged at 1 Hz, vehicle_imu at 2 Hz),
# so it is sensor_combined at 204.6 Hz. Then:
# - spec: the live spectrum at that rate, its vibration lines (spec/peaks) and the autopilots'
#   vibration metrics in its status (ArduPilot's level per accel axis, clipped samples, the
#   dominant line of the gyro and of the accelerometer);
# - dec: decimation to about 100 Hz through the paper's optimal FIR (passband 40 Hz; the
#   factor is round(input rate / 100), so any log's rate runs);
# - lpf: the paper's prefilter (motion band 10 Hz) with a dynamic notch that follows the
#   rotor speed of esc_status (px4/rotor) where the log has it, else the spectrum's peaks
#   (20 Hz up to 0.45 times the decimated rate);
# - spec_lpf: the spectrum and vibration metrics of what the prefilter leaves.
# Nothing here depends on the file: point px4's path at another .ulg and it runs.
# Run from the checkout: `imuflow run pipelines/ulog-highrate.yaml`.
name: ulog-highrate
rerun: {save: "recordings/runs/{run}/pipeline.rrd"}
record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"]}
nodes:
  - id: px4
    service: source_ulog
    params: {path: ../../shared/data/px4/sample_log_small.ulg, imu_topic: fastest}
  - id: spec
    service: spectrum
    inputs: {imu: px4/imu}
    params: {nperseg: 256, n_average: 4, report_s: 1.0}
  - id: dec
    service: decimate
    inputs: {imu: px4/imu}
    params: {rate_hz: 100, passband_hz: 40}
  - id: lpf
    service: prefilter
    inputs: {imu: dec/imu, rotor: px4/rotor, peaks: spec/peaks}
    params: {passband_hz: 10, stopband_hz: 20, attenuation_db: 60, notch_mode: dynamic,
             notch_min_hz: 20}
  - id: spec_lpf
    service: spectrum
    inputs: {imu: lpf/imu}
    params: {nperseg: 128, n_average: 4, report_s: 1.0}

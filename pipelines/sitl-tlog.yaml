# A real log through the fusion: an ArduPilot QuadPlane flown in ArduPilot's simulator (SITL),
# recorded as MAVLink telemetry (../shared/data/mavlink/vtol-quadplane-sitl.tlog, 207.6 s),
# RAW_IMU and GPS_RAW_INT into the GNSS/INS filter, evaluated against the simulator's truth
# (SIMSTATE). Run from the checkout: `.venv/bin/imuflow run pipelines/sitl-tlog.yaml`.
#
# Why the fusion parameters differ from the paper flight's:
# - the IMU arrives at about 3.8 Hz (a telemetry radio rate) as instantaneous samples, not as
#   means over the interval, and the vehicle hovers, yaws and transitions: the mechanization's
#   mean-rate assumption fails in manoeuvres, so the process noise is that of the sampling, not
#   of the sensor (gyro 0.05 rad/sqrt(s), accel 1 m/s/sqrt(s)); biases as random constants;
# - the log starts in the air, yawing in place, with zero GNSS speed: no heading from GNSS
#   velocity and none from a MEMS gyro (gyrocompassing needs ~0.01 deg/h). The heading at the
#   first fix is the autopilot's own (ATTITUDE yaw 140.4 deg at the first fix; SITL's
#   estimate equals its SIMSTATE there);
# - GPS_RAW_INT in this log states no accuracy (h_acc 0 = unknown) but HDOP 1.21 throughout:
#   1-sigma 2 m x HDOP = 2.42 m horizontal (default_h_acc_m), twice that vertical.
# SIMSTATE carries no altitude: nav_eval compares horizontally only and says so. Besides the
# error against SIMSTATE it reports the difference from the autopilot's own estimate
# (GLOBAL_POSITION_INT, mav/reference) under "reference" in nav_eval.json.
name: sitl-tlog
rerun: {save: "recordings/runs/{run}/pipeline.rrd"}
record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"]}
nodes:
  - id: mav
    service: source_mavlink
    params: {url: ../../shared/data/mavlink/vtol-quadplane-sitl.tlog}
  - id: ins
    service: gnss_fusion
    inputs: {imu: mav/imu, gnss: mav/gnss}
    params:
      noise_preset: none
      noise: {gyro_arw: 0.05, accel_vrw: 1.0, gyro_bias_init: 0.01, accel_bias_init: 0.2,
              gyro_bias_tau_s: .inf, accel_bias_tau_s: .inf, gyro_rrw: 1.0e-4, accel_rw: 1.0e-3}
      align: gnss
      heading_deg: 140.4
      default_h_acc_m: 2.42
  - id: eval
    service: nav_eval
    inputs: {nav: ins/nav, truth: mav/truth, reference: mav/reference}

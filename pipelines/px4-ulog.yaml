# yaml-language-server: $schema=../schemas/pipeline.schema.json
# A real PX4 log through the fusion: PX4's software-in-the-loop simulator (SITL), vehicle on the
# ground, logged by PX4's logger as a ULog (../shared/data/px4/sample_logging_tagged_and_default_params.ulg,
# 10.8 s: sensor_combined at 250 Hz, vehicle_gps_position at 19 Hz, the simulator's ground
# truth, EKF2's own estimate). sensor_combined and vehicle_gps_position into the GNSS/INS
# filter, evaluated against the simulator's truth (eval -> nav_eval.json, as in the other pipelines) and
# against EKF2's estimate (eval_ekf2 -> nav_eval_ekf2.json). Run from the checkout:
# `.venv/bin/imuflow run pipelines/px4-ulog.yaml`.
#
# What the log allows, and why these parameters:
# - the simulated receiver reports no fix (fix_type 0) until 9.0 s, 2D at 9.0 s and 3D from
#   9.5 s: the filter aligns at the first 3D fix and navigates for the last 1.5 s only, so the
#   evaluations leave out 0.5 s to settle, not the default 10 s;
# - the vehicle stands still: GNSS velocity gives no heading and a MEMS gyro cannot
#   gyrocompass (the fusion's starting noise model, the data sheet, puts its bias far above
#   the Earth's rate), so align: auto (the default) levels on the IMU and takes the heading
#   from the log's magnetometer (px4/mag: vehicle_magnetometer, 48 uT here) with the World
#   Magnetic Model's declination (3.7 deg): 0.6 deg from the simulator's north (see the ins
#   node's status "alignment");
# - the ground truth's altitude is not filled by this SITL (0 in every row): eval
#   compares horizontally only and says so; EKF2 has a global origin only from 10.0 s and
#   never a valid horizontal position (xy_valid false: it was not fusing GNSS yet), so
#   eval_ekf2 is the difference from EKF2's unaided output over its last second.
name: px4-ulog
rerun: {save: "recordings/runs/{run}/pipeline.rrd"}
record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"]}
nodes:
  - id: px4
    service: source_ulog
    params: {path: ../../shared/data/px4/sample_logging_tagged_and_default_params.ulg}
  - id: ins
    service: gnss_fusion
    inputs: {imu: px4/imu, gnss: px4/gnss, mag: px4/mag}
  - id: eval
    service: nav_eval
    inputs: {nav: ins/nav, truth: px4/truth}
    params: {settle_s: 0.5, report: nav_eval.json}
  - id: eval_ekf2
    service: nav_eval
    inputs: {nav: ins/nav, reference: px4/reference}
    params: {settle_s: 0.5, report: nav_eval_ekf2.json}

# yaml-language-server: $schema=../schemas/pipeline.schema.json
# A real log through the fusion: an ArduPilot QuadPlane flown in ArduPilot's simulator (SITL),
# recorded as MAVLink telemetry (../shared/data/mavlink/vtol-quadplane-sitl.tlog, 207.6 s),
# RAW_IMU and GPS_RAW_INT into the GNSS/INS filter, evaluated against the simulator's truth
# (SIMSTATE). Run from the checkout: `.venv/bin/imuflow run pipelines/sitl-tlog.yaml`.
#
# What the fusion finds out by itself (see the ins node's status):
# - the IMU arrives at about 3.8 Hz (a telemetry radio rate) as instantaneous samples, not as
#   means over the interval, and the vehicle hovers, yaws and transitions: the filter adds the
#   process noise of the motion between samples, estimated from the sample-to-sample
#   differences (info "imu_sampling"; imuflow/ins/snapshot.py);
# - the log starts in the air, hovering and yawing in place at under 2 m/s GNSS speed: no
#   heading from the GNSS course, none from a MEMS gyro; align: auto (the default) takes the
#   magnetometer of RAW_IMU with the World Magnetic Model's declination (info "alignment");
# - GPS_RAW_INT in this log states no accuracy (h_acc 0 = unknown) but HDOP 1.21 and VDOP
#   2.0: the fusion takes uere_m (2 m) x DOP, 2.42 m horizontal and 4 m vertical (counted
#   fix_h_acc_from_hdop); no vertical velocity (ground speed and course only): the velocity is
#   measured horizontally; no vel_acc: default_s_acc_mps; no alt_ellipsoid: heights above
#   mean sea level throughout.
# SIMSTATE carries no altitude: nav_eval compares horizontally only and says so. Besides the
# error against SIMSTATE it reports the difference from the autopilot's own estimate
# (GLOBAL_POSITION_INT, mav/reference) under "reference" in nav_eval.json; its altitude is
# above mean sea level too, so that difference includes the vertical.
name: sitl-tlog
rerun: {save: "recordings/runs/{run}/pipeline.rrd"}
record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"]}
nodes:
  - id: mav
    service: source_mavlink
    params: {url: ../../shared/data/mavlink/vtol-quadplane-sitl.tlog}
  - id: ins
    service: gnss_fusion
    inputs: {imu: mav/imu, gnss: mav/gnss, mag: mav/mag}
  - id: eval
    service: nav_eval
    inputs: {nav: ins/nav, truth: mav/truth, reference: mav/reference}

# yaml-language-server: $schema=../schemas/pipeline.schema.json
# Replay a recording (imuflow's own or a ROS 2 bag with sensor_msgs/Imu and NavSatFix) through
# the pre-processing and the fusion, as fast as the pipeline takes it.
name: replay
rerun: {save: "recordings/runs/{run}/pipeline.rrd"}
nodes:
  - id: replay
    service: source_mcap
    params: {path: ../recordings/paper-flight/topics.mcap, speed: 0}
  - id: lpf
    service: prefilter
    inputs: {imu: replay/imu}
  - id: wden
    service: wavelet_denoise
    inputs: {imu: lpf/imu}
  - id: ins
    service: gnss_fusion
    inputs: {imu: wden/imu, gnss: replay/gnss}
  - id: eval
    service: nav_eval
    inputs: {nav: ins/nav, truth: replay/truth}

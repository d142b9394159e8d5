name: source_mcap
summary: Replays a recording as ros2 bag play does (imuflow MCAP, or a ROS 2 bag - .mcap, bag folder, .db3 - with sensor_msgs Imu/NavSatFix/MagneticField) in real time, at a speed factor, or as fast as the pipeline takes it; topics, remaps, paused start and steps, a clock.
entry: node.py:McapSource
stage: imuflow.stages.source_mcap:McapReplay
source: true
outputs:
  imu: {schema: ImuBatch, help: "IMU batches (a ROS Imu topic is batched; FLU converted to FRD); arrival times the replay's wall clock"}
  gnss: {schema: GnssFix, help: "GNSS fixes (ROS NavSatFix converted, with the fix_velocity of the same stamp where the bag has one)"}
  truth: {schema: NavState, help: "truth/reference states, if recorded"}
  mag: {schema: MagBatch, help: "magnetometer, if recorded (a ROS MagneticField topic is batched; FLU converted to FRD, tesla)"}
  clock: {schema: Clock, help: "the recording's time reached, clock_hz times a second (frozen while paused), as ros2 bag play --clock"}
params:
  path: {type: str, default: "", required: true, file: in, help: "recording to replay: an MCAP file, a ROS 2 bag folder or .db3"}
  speed: {type: float, default: 0.0, min: 0, help: "1 = real time, 2 = twice as fast, 0 = as fast as the pipeline takes it (backpressure, nothing lost)"}
  imu_topic: {type: str, default: auto, help: "recorded topic for the imu output; auto: the first ImuBatch topic ending in /imu, else the first sensor_msgs/msg/Imu topic"}
  gnss_topic: {type: str, default: auto, help: "recorded topic for the gnss output; auto: first GnssFix topic, else first NavSatFix"}
  truth_topic: {type: str, default: auto, help: "recorded topic for the truth output; auto: a NavState topic ending in /truth or /reference"}
  mag_topic: {type: str, default: auto, help: "recorded topic for the mag output; auto: the first MagBatch topic, else the first sensor_msgs/msg/MagneticField"}
  velocity_topic: {type: str, default: auto, help: "ROS 2 bag: the receiver's velocity (geometry_msgs/msg/TwistWithCovarianceStamped) attached to the NavSatFix fixes of the same stamp; auto: a topic of that type ending in fix_velocity"}
  velocity_frame: {type: str, default: auto, choices: [auto, enu, ned], help: "frame of the velocity topic; auto: NED where its frame_id names ned, else ENU (REP 103/105)"}
  batch: {type: int, default: 200, min: 1, help: "samples per message when batching per-sample ROS messages"}
  start_s: {type: float, default: 0.0, min: 0, unit: s, help: "skip this much of the recording (from its first message)"}
  end_s: {type: float, default: 0.0, min: 0, unit: s, help: "stop at this offset (0: the end)"}
  loop: {type: bool, default: false, help: "start again at the end (sensor times shifted so they keep increasing)"}
  republish: {type: bool, default: false, help: "also put every recorded imuflow topic back on its recorded key (or its remap)"}
  topics: {type: list, default: [], help: "replay only these recorded topics (empty: all), as ros2 bag play --topics"}
  remap: {type: list, default: [], help: "FROM:=TO: republish the recorded topic FROM on the key TO, as ros2 bag play --remap"}
  start_paused: {type: bool, default: false, help: "wait for resume or step on the node's play control key (imuflow replay --send), as ros2 bag play --start-paused"}
  clock_hz: {type: float, default: 0.0, min: 0, unit: Hz, help: "send the replay's clock on the clock output this often (0: no clock)"}
example: |
  - id: replay
    service: source_mcap
    params: {path: recordings/paper-flight/topics.mcap, speed: 1.0}

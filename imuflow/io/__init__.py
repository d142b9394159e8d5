"""Sources and sinks at the edge of imuflow: files, live links and emulators.

- :mod:`imuflow.io.mavlink`: MAVLink and ArduPilot DataFlash decoding into SI numpy batches
  (IMU, GNSS, reference attitude), the ``.tlog`` and ``.bin`` readers, and a live
  :class:`~imuflow.io.mavlink.MavlinkLink` (UDP, TCP, serial; stream requests, link loss,
  MAVLink 2 signing). A package: the decoder core, one module per message family (IMU, GNSS,
  reference, DataFlash), the file readers, the link and its link-string parser.
- :mod:`imuflow.io.emulator`: a MAVLink 2 vehicle emulator (a simulated scenario or a ``.tlog``
  replay) that answers stream requests: the live peer for tests and for users without a vehicle.
- :mod:`imuflow.io.readers`: one reader for every file imuflow reads (``open_log``): its
  streams and their samples as library values; text files in :mod:`imuflow.io.csv_imu`,
  ROS 2 bag folders (through rosbags) in :mod:`imuflow.io.rosbag2`.
- :mod:`imuflow.io.summary`: what a file holds, stream by stream (``imuflow info``).
- :mod:`imuflow.io.export`: any file as a ROS 2 bag, CSV or an imuflow recording.
- :mod:`imuflow.io.mcap_io`: MCAP recordings of imuflow topics.
- :mod:`imuflow.io.replay`: what a replay of a recording will send (topics, span, rates,
  remaps).
- :mod:`imuflow.io.ros2`: ROS 2 ``sensor_msgs/msg/Imu`` and ``NavSatFix`` read, without ROS;
  :mod:`imuflow.io.ros2_out`: those and ``nav_msgs/msg/Odometry`` written (vectorised CDR:
  :mod:`imuflow.io.cdr`).
- :mod:`imuflow.io.ulog`: PX4 ULog flight logs; :mod:`imuflow.io.allan_model`: Allan JSON.
"""

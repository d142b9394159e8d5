"""Sources and sinks at the edge of imuflow: files, live links and emulators.

- :mod:`imuflow.io.mavlink`: MAVLink and ArduPilot DataFlash decoding into SI numpy batches
  (IMU, GNSS, reference attitude), the ``.tlog`` and ``.bin`` readers, and a live
  :class:`~imuflow.io.mavlink.MavlinkLink` (UDP, TCP, serial; stream requests, link loss,
  MAVLink 2 signing). A package: the decoder core, one module per message family (IMU, GNSS,
  reference, DataFlash), the file readers, the link and its link-string parser.
- :mod:`imuflow.io.emulator`: a MAVLink 2 vehicle emulator (a simulated scenario or a ``.tlog``
  replay) that answers stream requests: the live peer for tests and for users without a vehicle.
- :mod:`imuflow.io.mcap_io`: MCAP recordings of imuflow topics.
- :mod:`imuflow.io.replay`: what a replay of an MCAP file will send (topics, span, rates).
- :mod:`imuflow.io.ros2`: ROS 2 ``sensor_msgs/msg/Imu`` and ``NavSatFix`` in MCAP, without ROS.
"""

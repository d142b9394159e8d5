name: foxglove
summary: Live Foxglove bridge (foxglove-sdk WebSocket server on 127.0.0.1) of any wired topics - IMU one message per sample, GNSS fixes and the fused track as foxglove.LocationFix, attitude as foxglove.PoseInFrame and FrameTransform, the nodes' status log as foxglove.Log.
entry: node.py:FoxgloveBridge
dynamic_inputs: true
params:
  port: {type: int, default: 8765, min: 0, max: 65535, help: "TCP port on 127.0.0.1 (loopback only; 0: a free port, shown in the node's status as url)"}
  wait_for_client_s: {type: float, default: 0.0, min: 0, unit: s, help: "hold the inputs until a Foxglove client has subscribed to every channel, up to this long (0: start at once; a source then waits by backpressure)"}
  linger_s: {type: float, default: 1.0, min: 0, unit: s, help: "keep serving this long after the inputs ended, so that clients receive the last messages"}
example: |
  - id: fox
    service: foxglove
    inputs: {imu: sim/imu, gnss: sim/gnss, nav: ins/nav}
    params: {port: 8765}
  # then in Foxglove: Open connection -> ws://127.0.0.1:8765, layout docs/foxglove-layout.json

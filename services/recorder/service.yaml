name: recorder
summary: Writes topics to MCAP (protobuf schemas embedded, zstd chunks), finalized at the end of a run and on SIGINT/SIGTERM.
entry: node.py:Recorder
dynamic_inputs: true
params:
  path: {type: str, default: "recordings/topics.mcap", help: "output MCAP file"}
  rotate_mb: {type: float, default: 0.0, unit: MB, min: 0, help: "start a new file after this size (0: never)"}
  rotate_s: {type: float, default: 0.0, unit: s, min: 0, help: "start a new file after this duration (0: never)"}
  foxglove: {type: bool, default: false, help: "also write each topic in Foxglove schemas (IMU per sample, foxglove.LocationFix, PoseInFrame, FrameTransform) and the nodes' status log as foxglove.Log on /log, beside the protobuf batch channels"}
example: |
  # usually added by the runner from the pipeline's record: section
  record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"], foxglove: true}

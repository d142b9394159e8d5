name: nav_eval
summary: Compares the fused navigation with truth (simulator) or a reference (MAVLink SIMSTATE) - position, velocity and attitude errors, NEES, and an end-of-run summary.
entry: node.py:NavEval
stage: imuflow.stages.nav_eval:NavEval
inputs:
  nav: {schema: NavState, help: "estimated states (gnss_fusion/nav)"}
  truth: {schema: NavState, help: "truth (source_sim/truth) or reference (source_mavlink/reference)"}
params:
  settle_s: {type: float, default: 10.0, min: 0, unit: s, help: "left out of the GNSS-valid RMS after the first estimate (filter convergence)"}
  max_truth_gap_s: {type: float, default: 1.0, min: 0, unit: s, help: "an estimate farther than this from any truth sample is not compared"}
  report: {type: str, default: "nav_eval.json", help: "summary file, relative to the run folder"}
example: |
  - id: eval
    service: nav_eval
    inputs: {nav: ins/nav, truth: sim/truth}
rerun_views:
  - {kind: map, origin: map, name: "truth track", role: map}
  - {kind: timeseries, origin: error_bounds, name: "horizontal and vertical error with their 3σ (m)", role: error}
  - {kind: timeseries, origin: error, name: "position error N/E/D with ±3σ (m)"}
  - {kind: timeseries, origin: horizontal, name: "horizontal and 3D error (m)"}

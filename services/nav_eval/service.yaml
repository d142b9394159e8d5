name: nav_eval
summary: Compares the fused navigation with a truth (simulator, SIMSTATE) - errors - and with the autopilot's estimate (GLOBAL_POSITION_INT, PX4 EKF2) - differences, never called errors - position, velocity and attitude, NEES, and an end-of-run summary.
entry: node.py:NavEval
stage: imuflow.stages.nav_eval:NavEval
inputs:
  nav: {schema: NavState, help: "estimated states (gnss_fusion/nav)"}
  truth: {schema: NavState, required: false, help: "truth (source_sim/truth, source_mavlink/truth: SIMSTATE); a message of kind reference is compared as a reference"}
  reference: {schema: NavState, required: false, help: "the autopilot's estimate (source_mavlink/reference: GLOBAL_POSITION_INT), compared as a difference; used for the summary where no truth arrives. Wire a truth, a reference or both"}
params:
  settle_s: {type: float, default: 10.0, min: 0, unit: s, help: "left out of the GNSS-valid RMS after the first estimate (filter convergence)"}
  max_truth_gap_s: {type: float, default: 1.0, min: 0, unit: s, help: "an estimate farther than this from any truth (or reference) sample is not compared"}
  report: {type: str, default: "nav_eval.json", help: "summary file, relative to the run folder"}
example: |
  - id: eval
    service: nav_eval
    inputs: {nav: ins/nav, truth: sim/truth}
rerun_views:
  - {kind: figure, origin: track, name: "track north/east of the start (m)"}
  - {kind: map, origin: map, name: "map: truth green, autopilot's orange", role: map}
  - {kind: timeseries, origin: error_bounds, name: "horizontal and vertical error with their 3σ (m)", role: error, input: truth}
  - {kind: timeseries, origin: error, name: "position error N/E/D with ±3σ (m)", input: truth}
  - {kind: timeseries, origin: horizontal, name: "horizontal and 3D error (m)", input: truth}
  - {kind: timeseries, origin: difference_bounds, name: "horizontal and vertical difference from the autopilot's estimate, with the filter's 3σ (m)", role: difference, input: reference}
  - {kind: timeseries, origin: difference, name: "position difference from the autopilot's estimate N/E/D with ±3σ (m)", input: reference}

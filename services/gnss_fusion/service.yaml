name: gnss_fusion
summary: Strapdown INS and a loosely coupled 15-state error-state Kalman filter with GNSS (plus Gauss-Markov states for the bias instability's faster components and the receiver's correlated error); process noise from the Allan monitor's model when wired, else from params.
entry: node.py:GnssFusion
stage: imuflow.stages.fusion:Fusion
inputs:
  imu: {schema: ImuBatch, help: "IMU (raw, or pre-processed by prefilter / wavelet_denoise)"}
  gnss: {schema: GnssFix, help: "GNSS fixes; applied at their own time even when they arrive late"}
  noise: {schema: AllanModel, required: false, help: "Allan noise model (allan_monitor/model): replaces the process noise from its arrival"}
  mag: {schema: MagBatch, required: false, help: "magnetometer (source_mavlink/mag, source_mcap/mag, source_ulog/mag): the heading of the alignment ('mag', and 'auto' when the vehicle is not moving fast enough for a GNSS course)"}
  attitude: {schema: NavState, required: false, help: "the autopilot's attitude (source_mavlink/attitude): the attitude of align: attitude"}
outputs:
  nav: {schema: NavState, help: "estimated state with 1-sigma of the 15 error states, at output_rate_hz"}
params:
  noise_preset: {type: str, default: datasheet, choices: [datasheet, none], help: "starting noise model: the paper's data sheet (see imuflow/ins/noise.py) or all zero"}
  noise: {type: dict, default: {}, help: "ImuNoise fields over the preset, SI: gyro_arw rad/sqrt(s), accel_vrw m/s/sqrt(s), gyro_bias_instability rad/s, accel_bias_instability m/s^2, *_bias_tau_s s, gyro_rrw rad/s/sqrt(s), accel_rw m/s^2/sqrt(s), *_bias_init"}
  wait_for_model: {type: bool, default: true, help: "with the noise input wired, hold the IMU until the first model arrives"}
  bias_components: {type: list, default: [3, 1], help: "first-order Gauss-Markov processes per axis that model the Allan bias instability B of the gyros and the accelerometers (fitted to its flicker floor over bias_fit_range_s, imuflow/ins/noise.py; 3 hold it within 5 % over 1-1000 s, 2 within 17 %, 1 is off by up to 70 %); each beyond the first is 3 more filter states; the accelerometers' B moves a 30 s outage's position far less than the gyros', so they take one"}
  bias_fit_range_s: {type: list, default: [1.0, 1000.0], unit: s, help: "cluster times over which the Gauss-Markov sum holds the flicker floor: the time scales of the GNSS outages to be bridged"}
  gnss_error_tau_s: {type: float, default: 300.0, min: 0, unit: s, help: "correlation time of the receiver's position error (multipath, ionosphere, orbit and clock errors change over minutes), modelled as 3 Gauss-Markov filter states N/E/D; 0: the receiver's error is white"}
  gnss_error_share: {type: float, default: 0.8, min: 0, max: 0.99, help: "share of a fix's stated position variance that is correlated (the Gauss-Markov states), the rest white; 0.8 is the simulated receiver's (imuflow/sim/gnss.py: white 1/1/2 m, Gauss-Markov 2/2/4 m); 0: a white receiver"}
  output_rate_hz: {type: float, default: 10.0, min: 0.01, unit: Hz, help: "rate of the nav output"}
  align: {type: str, default: auto, choices: [auto, gnss, gnss_velocity, mag, static, attitude, in_flight], help: "initial alignment (roll and pitch by levelling, position from the fix): auto picks from what is wired and what the data allow (the GNSS course once moving, else the magnetometer when not accelerating, else gyrocompassing at rest, else in_flight) and says which; in_flight: a bank of 12 heading hypotheses weighed by the fixes until one wins (needs horizontal manoeuvres); gnss: heading_deg; gnss_velocity: the GNSS course (a fix without velocity: from the position change); mag: magnetometer with the WMM declination; static: gyrocompassing; attitude: the autopilot's attitude input"}
  heading_deg: {type: float, default: 0.0, unit: deg, help: "initial heading for align: gnss (and static fallback)"}
  mag_heading_std_deg: {type: float, default: 10.0, min: 0.1, max: 180, unit: deg, help: "1-sigma of a magnetometer heading (an uncalibrated compass near motors is off by degrees)"}
  declination_deg: {type: float, default: .nan, unit: deg, help: "magnetic declination, east positive; NaN: the World Magnetic Model's (WMM2025, pygeomag) at the fix, for today's date"}
  init_att_sigma_deg: {type: list, default: [0.5, 0.5, 2.0], unit: deg, help: "initial attitude 1-sigma (roll, pitch, yaw errors)"}
  lever_arm_m: {type: list, default: [0.0, 0.0, 0.0], unit: m, help: "GNSS antenna position in the body frame (FRD) from the IMU"}
  gate_probability: {type: float, default: 0.9999, min: 0, max: 1, help: "chi-square innovation gate (0 or 1: off)"}
  uere_m: {type: float, default: 2.0, min: 0.01, max: 100, unit: m, help: "1-sigma user equivalent range error: a fix that states no accuracy but its HDOP (VDOP) gets uere_m x HDOP horizontal (x VDOP vertical; MAVLink GPS_RAW_INT eph/epv, DataFlash GPS HDop); counted as fix_h_acc_from_hdop"}
  default_h_acc_m: {type: float, default: 3.0, min: 0.005, max: 100, unit: m, help: "1-sigma horizontal accuracy assumed for a fix that states neither an accuracy nor a DOP (absent or NaN); vertical: twice this; counted as fix_default_h_acc"}
  s_acc_split: {type: bool, default: true, help: "a fix's one speed accuracy (s_acc) is the RMS of the three axes' 1-sigma, split between horizontal and vertical as its position accuracy is (v_acc / h_acc); false: s_acc on every axis"}
  default_s_acc_mps: {type: float, default: 0.5, min: 0.001, max: 10, unit: m/s, help: "1-sigma of each velocity component assumed for a fix that states none (GPS_RAW_INT with vel_acc 0); counted as fix_default_s_acc"}
  snapshot_rate_hz: {type: float, default: 50.0, min: 0, unit: Hz, help: "an IMU at or below this rate sends snapshots (telemetry), not means: the motion between samples is added to the process noise, estimated from the sample-to-sample differences (0: never)"}
  outage_s: {type: float, default: 1.5, min: 0, unit: s, help: "no accepted fix for this long flags the output as a GNSS outage"}
  cov_interval_s: {type: float, default: 0.01, min: 0, unit: s, help: "covariance propagation step (0: every IMU sample)"}
  gnss_wait_s: {type: float, default: 1.5, min: 0, unit: s, help: "without a GNSS watermark: IMU waits until a fix at or after its time has arrived, at most this long in wall time since it arrived (0 for least latency live; late fixes then roll back, rows already sent stay predictions)"}
  max_delay_s: {type: float, default: 5.0, min: 0, unit: s, help: "how late a fix may arrive behind the IMU and still be applied at its own time"}
  track_period_s: {type: float, default: 10.0, min: 0.1, unit: s, help: "sensor-time period of the map track update in Rerun"}
example: |
  - id: ins
    service: gnss_fusion
    inputs: {imu: wden/imu, gnss: sim/gnss, noise: allan/model}
rerun_views:
  - {kind: figure, origin: track, name: "track north/east of the first fix (m)", role: track}
  - {kind: map, origin: map, name: "map: GNSS orange, fused blue", role: map}
  - {kind: document, origin: status, name: "fusion status: alignment, counters, warnings", role: status}
  - {kind: timeseries, origin: std, name: "3σ position north/east/down (m)"}
  - {kind: timeseries, origin: bias/gyro, name: "estimated gyro bias (rad/s)"}
  - {kind: timeseries, origin: bias/accel, name: "estimated accel bias (m/s²)"}
  - {kind: timeseries, origin: innovation, name: "GNSS innovations (NIS)"}
  - {kind: timeseries, origin: aligned, name: "aligned (1) or aligning (0)"}

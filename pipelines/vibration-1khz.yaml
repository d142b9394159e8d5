# yaml-language-server: $schema=../schemas/pipeline.schema.json
# Vibration at the sensor rate (issue 15): a multirotor-like IMU sampled at 1 kHz whose rotors
# speed up from 80 Hz to 200 Hz and settle at 120 Hz during a straight 120 s flight (their
# vibration, with a phase-locked 2nd harmonic, is added before sampling; the accelerometer's
# +-5 g range clips some of its peaks: the sim node's clipped counts). Then:
# - spec: the live spectrum of the raw 1 kHz IMU, publishing its vibration lines (spec/peaks);
# - dec: decimation to 500 Hz through the paper's optimal FIR (passband 200 Hz, nothing
#   aliasing: the 2nd harmonic, up to 400 Hz, is removed before the downsampling);
# - lpf: the paper's prefilter at 500 Hz with a dynamic notch on the rotor's fundamental,
#   following the simulator's motor speed (sim/rotor; without it, the spectrum's peaks);
# - out: the prefiltered IMU, wholly below 20 Hz now, decimated to the paper's 100 Hz;
# - ins + eval: the GNSS/INS filter on it, against the truth;
# - naive + spec_naive: what a sensor's output data rate does instead (every 10th sample, to
#   100 Hz, unfiltered): the rotor lines fold into 0-50 Hz, the spectrum shows where.
# Run from the checkout: `imuflow run pipelines/vibration-1khz.yaml`.
name: vibration-1khz
rerun: {save: "recordings/runs/{run}/pipeline.rrd"}
record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"]}
nodes:
  - id: sim
    service: source_sim
    params:
      scenario: straight
      rate_hz: 1000
      batch: 100
      truth_decimation: 10
      overrides:
        rotor:
          speed_hz: [[0, 80], [20, 80], [80, 200], [100, 120]]
          gyro: {amplitude_deg_per_s: 5, harmonics: [0.4]}
          accel: {amplitude_g: 3, harmonics: [0.5]}
  - id: spec
    service: spectrum
    inputs: {imu: sim/imu}
    params: {nperseg: 1024, overlap: 0.75, n_average: 2, report_s: 0.5, fs_hz: 1000, log_spectrogram: false}
  - id: dec
    service: decimate
    inputs: {imu: sim/imu}
    params: {rate_hz: 500, passband_hz: 200, fs_hz: 1000}
  - id: lpf
    service: prefilter
    inputs: {imu: dec/imu, rotor: sim/rotor, peaks: spec/peaks}
    params: {passband_hz: 10, stopband_hz: 20, attenuation_db: 60, fs_hz: 500,
             notch_mode: dynamic, notch_min_hz: 50, notch_max_hz: 240, notch_q: 5}
  - id: out
    service: decimate
    inputs: {imu: lpf/imu}
    params: {rate_hz: 100, passband_hz: 10, fs_hz: 500}
  - id: ins
    service: gnss_fusion
    inputs: {imu: out/imu, gnss: sim/gnss}
  - id: eval
    service: nav_eval
    inputs: {nav: ins/nav, truth: sim/truth}
  - id: naive
    service: decimate
    inputs: {imu: sim/imu}
    params: {rate_hz: 100, mode: naive, fs_hz: 1000}
  - id: spec_naive
    service: spectrum
    inputs: {imu: naive/imu}
    params: {nperseg: 256, report_s: 2, fs_hz: 100, log_spectrogram: false}

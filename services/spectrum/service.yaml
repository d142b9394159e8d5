name: spectrum
summary: Live Welch PSD and STFT spectrogram of every IMU axis in Rerun; estimates the motion band's upper edge and the vibration lines, reports them in its status and publishes the lines (peaks); the autopilots' vibration metrics (ArduPilot's level per accelerometer axis, clipped samples, the dominant line per sensor) in its status and Rerun.
entry: node.py:Spectrum
stage: imuflow.stages.spectrum:Spectrum
inputs:
  imu: {schema: ImuBatch, help: "any IMU stream (raw, to see what the prefilter should remove)"}
outputs:
  peaks: {schema: SpectrumPeaks, help: "the vibration lines of each report (every report_s): axis, frequency, amplitude; what a dynamic notch follows"}
params:
  nperseg: {type: int, default: 256, min: 16, help: "segment length, samples (frequency resolution fs/nperseg)"}
  overlap: {type: float, default: 0.5, min: 0, max: 0.95, help: "fraction of a segment shared with the next"}
  window: {type: str, default: hann, help: "segment window (a scipy.signal.get_window name: hann, hamming, blackman, ...)"}
  n_average: {type: int, default: 16, min: 1, help: "segments in the running Welch average behind the PSD, band edge and peaks"}
  report_s: {type: float, default: 2.0, min: 0.01, unit: s, help: "sensor time between PSD / band-edge / peak reports"}
  fraction: {type: float, default: 0.99, min: 0.5, max: 0.9999, help: "motion band edge: fraction of the motion power (above the noise floor) below the edge"}
  margin: {type: float, default: 2.0, min: 1, help: "motion band edge: factor over the noise floor below which power counts as noise"}
  prominence_db: {type: float, default: 10.0, min: 0, unit: dB, help: "vibration lines: minimum height over the median-filtered floor"}
  max_peaks: {type: int, default: 5, min: 1, help: "vibration lines reported per axis (strongest first)"}
  spectrogram_rows: {type: int, default: 32, min: 1, help: "segments between redraws of the spectrogram figures (each spans the last 30 s)"}
  log_spectrogram: {type: bool, default: true, help: "draw the spectrogram in Rerun (a figure per sensor: frequency against time, PSD in dB with its colour bar)"}
  fs_hz: {type: float, default: 100.0, min: 0.001, unit: Hz, help: "sample rate when the stream does not state its nominal rate"}
  clip_limit_m_s2: {type: float, default: 152.0, min: 0, unit: m/s^2, help: "an accelerometer sample with an axis beyond this counts as clipped (accel_clipping), as well as one the sensor flags; ArduPilot's default (16 - 0.5) g; 0: the flags only"}
example: |
  - id: spec
    service: spectrum
    inputs: {imu: sim/imu}
    params: {nperseg: 256, report_s: 2}
rerun_views:
  - {kind: figure, origin: spectrogram/gyro, name: "gyro spectrogram, x+y+z PSD in dB re (rad/s)²/Hz", role: spectrum}
  - {kind: figure, origin: spectrogram/accel, name: "accel spectrogram, x+y+z PSD in dB re (m/s²)²/Hz"}
  - {kind: figure, origin: psd/gyro, name: "gyro Welch PSD per axis"}
  - {kind: figure, origin: psd/accel, name: "accel Welch PSD per axis"}
  - {kind: timeseries, origin: band_edge, name: "motion band edge per axis (Hz)"}
  - {kind: timeseries, origin: vibration, name: "vibration level per accel axis (ArduPilot's VIBE, m/s²)"}
  - {kind: timeseries, origin: dominant_hz, name: "dominant vibration line per sensor (Hz)"}

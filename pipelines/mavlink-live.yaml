# yaml-language-server: $schema=../schemas/pipeline.schema.json
# Live telemetry from a vehicle (or `imuflow mavlink-emulate --udp-out 127.0.0.1:14550 --scenario level`)
# through the paper's pre-processing and the fusion. Telemetry radios carry the IMU at a few Hz
# to 50 Hz: set the prefilter edges below the stream's Nyquist rate (the check uses fs_hz); a
# stream slower than twice the passband edge (a 4 Hz tlog replay) passes it unfiltered. The
# fusion aligns by itself (align: auto, with the vehicle's magnetometer) and adds the process
# noise of a snapshot stream (see the ins node's status). The Allan monitor takes the rate
# from the data; below 8 Hz it says why it publishes nothing and the fusion keeps its
# configured noise model (its status says which). The evaluation compares with the
# simulator's truth where the vehicle is a SITL (SIMSTATE), and always with the autopilot's
# own estimate (GLOBAL_POSITION_INT): a difference, not an error.
name: mavlink-live
rerun: {save: "recordings/runs/{run}/pipeline.rrd"}
record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"]}
nodes:
  - id: mav
    service: source_mavlink
    # listens on this machine only (MAVProxy, mavlink-router or the emulator forward to it);
    # for a vehicle on the network name your interface's address (udpin:192.168.1.10:14550);
    # udpin:0.0.0.0:14550 listens on every interface, with a warning. system_id: the vehicle
    # followed (another system's IMU or GNSS is counted and warned about, never used)
    params: {url: "udpin:127.0.0.1:14550", rate_hz: 50, system_id: 1}
  - id: lpf
    service: prefilter
    inputs: {imu: mav/imu}
    params: {fs_hz: 50, passband_hz: 8, stopband_hz: 16, attenuation_db: 40}
  - id: allan
    service: allan_monitor
    inputs: {imu: mav/imu}
  - id: ins
    service: gnss_fusion
    inputs: {imu: lpf/imu, gnss: mav/gnss, mag: mav/mag, noise: allan/model}
    # IMU waits (at most 1 s) for the fixes before it: a telemetry fix arrives after the IMU of
    # its time, and a row is made once the fixes before it are applied
    params: {gnss_wait_s: 1.0, wait_for_model: false}
  - id: eval
    service: nav_eval
    inputs: {nav: ins/nav, truth: mav/truth, reference: mav/reference}

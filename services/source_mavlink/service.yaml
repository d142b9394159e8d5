name: source_mavlink
summary: MAVLink telemetry (UDP, TCP, serial) or a flight log (.tlog, ArduPilot DataFlash .bin) as IMU, magnetometer, GNSS, truth (SIMSTATE) and the autopilot's estimates in SI units; survives link loss, TCP reconnection and autopilot reboots.
entry: node.py:MavlinkSource
stage: imuflow.stages.source_mavlink:MavlinkSource
source: true
outputs:
  imu: {schema: ImuBatch, help: "IMU instance 0 (HIGHRES_IMU / RAW_IMU / SCALED_IMU, DataFlash IMU)"}
  imu1: {schema: ImuBatch, help: "IMU instance 1 (SCALED_IMU2, DataFlash IMU2)"}
  imu2: {schema: ImuBatch, help: "IMU instance 2 (SCALED_IMU3, DataFlash IMU3)"}
  mag: {schema: MagBatch, help: "magnetometer of IMU instance 0 (RAW_IMU / SCALED_IMU / HIGHRES_IMU xmag..zmag, DataFlash MAG), tesla, body FRD; absent when the vehicle sends none (all-zero fields)"}
  gnss: {schema: GnssFix, help: "GNSS receiver 0 (GPS_RAW_INT, DataFlash GPS); GLOBAL_POSITION_INT only as a flagged fallback when no receiver message arrives"}
  truth: {schema: NavState, help: "a simulator's truth (SIMSTATE, ArduPilot SITL): attitude and position, kind truth"}
  reference: {schema: NavState, help: "the autopilot's position and velocity estimate (GLOBAL_POSITION_INT), its altitude above mean sea level (alt_datum msl), kind reference: compared as a difference, not an error"}
  attitude: {schema: NavState, help: "the autopilot's attitude estimate (ATTITUDE / DataFlash ATT), kind reference"}
params:
  url: {type: str, default: "udpin:127.0.0.1:14550", file: in, help: "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, a serial device (/dev/ttyACM0), or a .tlog / .bin file (a PX4 .ulg is refused: read it with source_ulog); udpin/tcpin listen on the address named (the default: this machine only); 0.0.0.0 listens on every interface, with a warning"}
  baud: {type: int, default: 57600, min: 1, help: "serial baud rate"}
  rate_hz: {type: float, default: 50.0, min: 0.1, unit: Hz, help: "IMU stream rate to request on a live link"}
  request_streams: {type: bool, default: true, help: "request streams (SET_MESSAGE_INTERVAL, falling back to REQUEST_DATA_STREAM)"}
  link_timeout_s: {type: float, default: 5.0, min: 0.1, unit: s, help: "report 'link lost' after this long without packets"}
  duration_s: {type: float, default: 0.0, min: 0, unit: s, help: "live link: stop after this long (0: until stopped)"}
  speed: {type: float, default: 0.0, min: 0, help: "files: 1 = real time, 0 = as fast as the pipeline takes it"}
  signing_key: {type: str, default: "", secret: true, help: "MAVLink 2 signing key (64 hex digits or a passphrase); when set, unsigned packets are refused and forged ones counted (mav_bad_signatures) and warned about; never shown in the params query, the status, the logs or the run folder"}
  signing_key_file: {type: str, default: "", file: in, help: "a file whose first line is the signing key (instead of signing_key, to keep it out of the pipeline file); refused when anyone but its owner may read it (chmod 600)"}
  reorder_window_s: {type: float, default: 0.25, min: 0, unit: s, help: "live link: hold samples this long to put late packets back in order"}
  system_id: {type: int, default: 0, min: 0, max: 255, help: "MAVLink system id of the vehicle to follow (0: the first system to send a vehicle HEARTBEAT or a sensor message, named in the status); IMU and GNSS from any other system are counted (mav_other_source_sensor) and warned about, naming it"}
  autopilot: {type: str, default: auto, choices: [auto, ardupilot, px4, generic], help: "how RAW_IMU is read (ArduPilot: milli-g and milli-rad/s; PX4: raw counts, not converted)"}
example: |
  - id: mav
    service: source_mavlink
    params: {url: "udpin:127.0.0.1:14550", rate_hz: 50, system_id: 1}
rerun_views:
  - {kind: timeseries, origin: imu/gyro, name: "raw gyro (rad/s)", role: signal}
  - {kind: timeseries, origin: imu/accel, name: "raw accel (m/s²)", role: accel}

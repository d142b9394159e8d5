# yaml-language-server: $schema=../schemas/pipeline.schema.json
# A vehicle and its ground station over a 57.6 kbit/s telemetry radio (issue 14, docs/DEPLOY.md).
# The vehicle runs the sensor-rate work and records everything on board; only decimated
# telemetry crosses the radio:
# - sim: the paper's IMU at 200 Hz, 50 samples a message (real time);
# - lpf: the paper's prefilter on board (10 Hz passband), recorded on the vehicle;
# - tel: decimation to 10 Hz through the optimal FIR (passband 2 Hz), 2-3 samples a message:
#   about 1.2 kB/s of IMU batches, a sixth of the radio, against 13.5 kB/s for the raw stream;
# - ground: the Allan monitor of the telemetry and a sink that reports its latency.
# The vehicle's router uses the narrow-link settings (a 4 kB kernel send buffer, 1200-byte
# batches): what the radio cannot carry then waits in Zenoh's queue, where the link's DROP
# edges drop it (counted on the ground), not for seconds in the kernel.
# Certificates first: `imuflow certs certs/ --host vehicle=192.168.10.1 --host ground`.
# Then `imuflow run pipelines/radio-57k6.yaml --host vehicle` on the vehicle and
# `... --host ground` on the ground station (set the vehicle's radio address below).
name: radio
record: {path: "recordings/runs/{run}/topics.mcap", topics: ["**"]}
hosts:
  vehicle:
    nodes: [sim, lpf, tel]
    listen: ["tls/0.0.0.0:7447"]
    tls: {ca: ../certs/ca.pem, cert: ../certs/vehicle.pem, key: ../certs/vehicle.key}
    auth: {user: vehicle, password_file: ../certs/vehicle.password,
           dictionary_file: ../certs/users.txt}
    link_wait_s: 10
    zenoh_config:
      transport/link/tcp/so_sndbuf: 4096
      transport/link/tx/batch_size: 1200
  ground:
    nodes: [allan, gsink]
    connect: ["tls/192.168.10.1:7447"]
    tls: {ca: ../certs/ca.pem, cert: ../certs/ground.pem, key: ../certs/ground.key}
    auth: {user: ground, password_file: ../certs/ground.password,
           dictionary_file: ../certs/users.txt}
    link_timeout_s: 30        # a radio out longer than this ends the ground's part
    zenoh_config:
      transport/link/tcp/so_sndbuf: 4096
      transport/link/tx/batch_size: 1200
nodes:
  - id: sim
    service: source_sim
    params: {scenario: paper, rate_hz: 200, batch: 50, speed: 1.0}
  - id: lpf
    service: prefilter
    inputs: {imu: sim/imu}
    params: {passband_hz: 10, stopband_hz: 20}
  - id: tel
    service: decimate
    inputs: {imu: lpf/imu}
    params: {rate_hz: 10, passband_hz: 2, stopband_hz: 5, fs_hz: 200}
  - id: allan
    service: allan_monitor
    inputs: {imu: tel/imu}
  - id: gsink
    service: sink
    inputs: {imu: tel/imu}

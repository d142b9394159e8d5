"""Simulation of vehicles, IMUs and GNSS receivers for imuflow.

- :mod:`imuflow.sim.trajectory`: truth trajectories and the error-free IMU signals they imply
  (the paper's flight: Ma, Zheng & Wu 2007, section 5).
- :mod:`imuflow.sim.imu_errors`: a streaming, seeded MEMS IMU error model per axis
  (quantization, white noise, bias instability, rate random walk, rate ramp, turn-on bias,
  scale factor, misalignment, vibration with aliasing, clipping);
- :mod:`imuflow.sim.imu_params`: its parameters in SI, with the paper's (Tables 2-4) as a
  preset, and their YAML form in user units;
- :mod:`imuflow.sim.bias_instability`: bias instability as a fitted sum of Gauss-Markov
  processes;
- :mod:`imuflow.sim.vibration`: vibration lines and random vibration applied before sampling;
- :mod:`imuflow.sim.checks`: the parameter checks shared by the sections.
- :mod:`imuflow.sim.gnss`: GNSS fixes from a truth trajectory, with white and Gauss-Markov
  errors, outage windows and latency.
- :mod:`imuflow.sim.scenario`: scenario configuration and the chunked :class:`Simulator`
  that the ``source_sim`` service streams.
"""

"""Inertial navigation: Earth model, attitude, strapdown mechanization, GNSS/INS fusion.

Modules
-------
earth       WGS-84 radii, normal gravity, Earth and transport rates, NED/ECEF/geodetic.
attitude    Quaternion [w, x, y, z] body->NED, DCM, Euler Z-Y-X, rotation vector exp/log.
strapdown   NED mechanization with coning and sculling corrections (Savage 1998); InsState.
error_model The 15 (21) error states, their dynamics F in NED, the closed-loop reset.
imu_noise   ImuNoise (white noise, Gauss-Markov biases, random walks) and its process noise.
noise       Where an ImuNoise comes from: the paper's data sheet, an Allan identification.
kalman      Generic transition, covariance propagation, gated Joseph-form update (numba).
measurements GnssMeasurement and the GNSS position (lever arm) and velocity models.
ekf         Loosely coupled GNSS/INS error-state Kalman filter, closed loop: alignment
            hand-off, late fixes by roll-back, statistics.
alignment   Initial alignment: from GNSS with a heading, static levelling + gyrocompassing,
            heading from GNSS velocity.
evaluate    Navigation errors against truth, NEES, run summaries.

All quantities are SI (rad, m, s, rad/s, m/s^2; sensor time int64 ns).
"""

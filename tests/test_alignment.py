"""Initial alignment: levelling, gyrocompassing, heading from GNSS velocity.

References: the truth of a simulated static IMU (imuflow.sim.trajectory) with the errors of
``ins_reference``, within the accuracies the alignment states; the paper's gyro bias, six
times the Earth rate, which no gyrocompass can resolve.
"""

import math

import numpy as np
import pytest

from ins_reference import imu_with_errors

from imuflow.ins import alignment
from imuflow.ins.imu_noise import ImuNoise
from imuflow.sim.trajectory import from_segments

D2R = math.pi / 180


def test_levelling_and_gyrocompassing_from_a_navigation_grade_imu():
    tr = from_segments([{"kind": "static", "duration_s": 120}],
                       {"lat_deg": 45, "heading_deg": 123, "roll_deg": 3, "pitch_deg": -2}, 100.0)
    rng = np.random.default_rng(4)
    nz = ImuNoise(gyro_arw=0.002 * D2R / 60, accel_vrw=20e-6 * 9.8 * 10, gyro_bias_init=0.005 *
                  D2R / 3600, accel_bias_init=20e-6 * 9.8, gyro_bias_tau_s=math.inf,
                  accel_bias_tau_s=math.inf)
    gyro, accel, _, _ = imu_with_errors(tr, nz, rng)
    res = alignment.coarse_align_static(gyro, accel, 45 * D2R, nz)
    assert res.gyrocompassed
    assert res.roll == pytest.approx(3 * D2R, abs=3 * res.std[0])
    assert res.pitch == pytest.approx(-2 * D2R, abs=3 * res.std[1])
    assert res.yaw == pytest.approx(123 * D2R, abs=max(3 * res.std[2], 0.2 * D2R))


def test_mems_gyros_cannot_gyrocompass():
    # the paper's gyro: bias 0.024 deg/s, six times the Earth rate
    tr = from_segments([{"kind": "static", "duration_s": 10}], {"lat_deg": 40}, 100.0)
    nz = ImuNoise(gyro_arw=0.0325 * D2R, gyro_bias_init=0.024 * D2R, accel_vrw=0.0076,
                  accel_bias_init=0.00354)
    res = alignment.coarse_align_static(tr.gyro, tr.accel, 40 * D2R, nz)
    assert not res.gyrocompassed and math.isnan(res.yaw)
    res = alignment.coarse_align_static(tr.gyro, tr.accel, 40 * D2R, nz, heading_rad=0.3)
    assert res.yaw == 0.3


def test_heading_from_gnss_velocity():
    h = alignment.heading_from_velocity([[10.0, 10.0, 0], [0.1, 0.1, 0], [-3, -4, 1]], 2.0)
    assert h[0] == pytest.approx(math.pi / 4) and math.isnan(h[1])
    assert h[2] == pytest.approx(math.atan2(-4, -3))

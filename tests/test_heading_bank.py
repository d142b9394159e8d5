"""imuflow.ins.heading_bank and the filter's in-flight alignment: a flight with an unknown
heading (no course is used, no magnetometer) is aligned once a turn makes the heading
observable, to within the bank's stated 1-sigma of the simulator's true heading; on straight
flight alone it does not pretend to."""

import math

import numpy as np
import pytest

from ins_reference import gnss_fix, imu_with_errors

from imuflow.ins.ekf import Ekf, EkfConfig, InitialSigma
from imuflow.ins.imu_noise import ImuNoise
from imuflow.sim.trajectory import from_segments

D2R = math.pi / 180
NOISE = ImuNoise(gyro_arw=0.2 * D2R / 60, accel_vrw=0.05 / 60, gyro_bias_init=10 * D2R / 3600,
                 accel_bias_init=2e-3 * 9.80665, gyro_bias_tau_s=math.inf, accel_bias_tau_s=math.inf)


def flight(segments, heading_deg):
    tr = from_segments(segments, {"lat_deg": 40, "lon_deg": 120, "alt_m": 500, "speed_mps": 30,
                                  "heading_deg": heading_deg}, 100.0)
    rng = np.random.default_rng(4)
    gyro, accel, _, _ = imu_with_errors(tr, NOISE, rng)
    fixes = [gnss_fix(tr, i, rng) for i in range(20, len(tr), 20)]       # 5 Hz
    return tr, gyro, accel, fixes


def in_flight(tr, gyro, accel, fixes):
    ekf = Ekf(NOISE, sigma=InitialSigma(att_rad=(0.5 * D2R, 0.5 * D2R, 2 * D2R)),
              config=EkfConfig(align="in_flight"))
    for f in fixes:
        ekf.add_gnss(f)
    return ekf, ekf.process(tr.t_ns, gyro, accel)


@pytest.mark.parametrize("heading_deg", [-150.0, 20.0, 100.0])
def test_a_turn_aligns_the_heading_within_the_stated_sigma(heading_deg):
    tr, gyro, accel, fixes = flight([{"kind": "straight", "duration_s": 5},
                                     {"kind": "turn", "duration_s": 20, "angle_deg": 120},
                                     {"kind": "straight", "duration_s": 10}], heading_deg)
    ekf, sol = in_flight(tr, gyro, accel, fixes)
    a = ekf.alignment
    assert a is not None and a.method == "in_flight", ekf.align_status
    i = int(np.searchsorted(tr.t_ns, a.t_ns))
    err = math.degrees(math.remainder(a.yaw - tr.euler[i, 2], 2 * math.pi))
    assert abs(err) <= 3 * math.degrees(a.std[2]) and math.degrees(a.std[2]) < 10.0
    assert 5.0 < a.t_ns / 1e9 < 25.0                      # during the turn
    # the filter it hands over keeps the heading
    yaw_err = np.degrees(np.angle(np.exp(1j * (sol.euler[-1, 2] - tr.euler[-1, 2]))))
    assert abs(yaw_err) < 3.0


def test_straight_flight_alone_leaves_it_aligning_and_says_so():
    tr, gyro, accel, fixes = flight([{"kind": "straight", "duration_s": 20}], 60.0)
    ekf, sol = in_flight(tr, gyro, accel, fixes)
    assert ekf.alignment is None and np.isnan(sol.lat_rad).all()
    assert "aligning in flight: 12 heading hypotheses" in ekf.align_status

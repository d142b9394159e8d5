"""Rotor vibration (imuflow/sim/vibration.py): the motor speed's revolutions against numerical
integration, the vibration against the closed form of a linear chirp, and its checks."""

import numpy as np
import pytest
from scipy.integrate import quad

from imuflow.sim.vibration import MotorSpeed, RotorVibration


def test_revolutions_are_the_integral_of_the_speed_profile():
    speed = MotorSpeed([[2.0, 80.0], [10.0, 200.0], [12.0, 150.0]])
    t = np.array([0.0, 1.0, 2.0, 5.5, 10.0, 11.3, 12.0, 20.0])
    ref = [quad(lambda s: float(speed.freq_at(s)), 0.0, b, points=[2.0, 10.0, 12.0], limit=200)[0]
           for b in t]
    np.testing.assert_allclose(speed.cycles_at(t), ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(speed.freq_at([0.0, 6.0, 30.0]), [80.0, 140.0, 150.0])


def test_rotor_vibration_is_the_chirp_and_its_phase_locked_harmonics():
    # f(t) = 80 + 6 t Hz: revolutions 80 t + 3 t^2
    rv = RotorVibration(MotorSpeed([[0.0, 80.0], [20.0, 200.0]]), [1.0, 0.0, -2.0], harmonics=[0.5])
    t = np.linspace(0.0, 20.0, 200001)
    c = 80.0 * t + 3.0 * t ** 2
    ref = np.sin(2 * np.pi * c) + 0.5 * np.sin(4 * np.pi * c)
    v = rv.at(t)
    assert np.abs(v[:, 0] - ref).max() < 1e-9 and np.all(v[:, 1] == 0)
    assert np.abs(v[:, 2] + 2 * ref).max() < 2e-9


@pytest.mark.parametrize("points", [[[0, 80], [0, 90]], [[0, -1]], [[-1, 80]], [1, 2]])
def test_a_bad_speed_profile_says_what_is_accepted(points):
    with pytest.raises(ValueError, match="motor speed"):
        MotorSpeed(points)

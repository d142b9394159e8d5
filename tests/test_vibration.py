"""Vibration before sampling (imuflow.sim.vibration): the PSD profile and its variance against
quadrature, the shaping FIR against the PSD, lines and random vibration above Nyquist
aliasing into the band as in a sensor with no anti-alias filter, and rotor vibration: the motor
speed's revolutions against numerical integration, the vibration against the closed form of a
linear chirp."""

import numpy as np
import pytest
from scipy import integrate, signal

from imuflow.sim.imu_errors import ImuErrorModel
from imuflow.sim.imu_params import ImuErrorParams, SensorErrors
from imuflow.sim.vibration import (MotorSpeed, RandomVibration, RotorVibration, Vibration,
                                   VibrationLine, random_vibration_fir)


def static_input(n, rate_hz=100.0):
    t = np.arange(n, dtype=np.int64) * int(round(1e9 / rate_hz))
    return t, np.zeros((n, 3)), np.zeros((n, 3))


def test_psd_is_log_log_interpolated_between_breakpoints_and_zero_outside():
    rv = RandomVibration(((10.0, 1e-3), (100.0, 1e-1), (200.0, 1e-1)))
    # slope +2 in log-log from 10 to 100 Hz: P(f) = 1e-3 (f / 10)^2; flat above
    np.testing.assert_allclose(rv.psd_at([10.0, 20.0, 50.0, 100.0, 150.0, 200.0]),
                               [1e-3, 4e-3, 2.5e-2, 1e-1, 1e-1, 1e-1], rtol=1e-12)
    np.testing.assert_array_equal(rv.psd_at([5.0, 200.5]), [0.0, 0.0])
    assert rv.f_max_hz == 200.0


@pytest.mark.parametrize("psd", [((10.0, 1e-3), (100.0, 1e-1)),          # slope +2
                                 ((20.0, 0.05), (80.0, 0.05)),           # flat
                                 ((5.0, 1.0), (50.0, 0.1)),              # slope -1: a log
                                 ((60.0, 0.02), (120.0, 0.05), (300.0, 0.01))])
def test_variance_is_the_integral_of_the_psd(psd):
    rv = RandomVibration(psd)
    f = [a for a, _ in psd]
    ref = sum(integrate.quad(rv.psd_at, a, b, epsrel=1e-12)[0] for a, b in zip(f[:-1], f[1:]))
    assert rv.variance() == pytest.approx(ref, rel=1e-9)


def test_the_shaping_fir_gives_the_psd_and_its_variance_at_the_internal_rate():
    psd = ((60.0, 0.02), (120.0, 0.05), (300.0, 0.01))
    rv = RandomVibration(psd)
    m, h = random_vibration_fir(psd, 100.0)
    assert m == 8                                     # ceil(2.5 * 300 / 100)
    assert h.size % 2 == 1
    # unit-variance white noise through h has the variance sum(h^2) = integral of the PSD
    assert float(np.sum(h * h)) == pytest.approx(rv.variance(), rel=1e-12)
    # and the one-sided PSD 2 |H|^2 / fs inside the band, away from the breakpoints
    fs = m * 100.0
    f = np.array([70.0, 90.0, 110.0, 150.0, 250.0])
    _, hf = signal.freqz(h, worN=f, fs=fs)
    np.testing.assert_allclose(2.0 * np.abs(hf) ** 2 / fs, rv.psd_at(f), rtol=0.05)


def test_bad_vibration_parameters_are_refused_with_what_is_accepted():
    with pytest.raises(ValueError, match="at least two"):
        RandomVibration(((10.0, 1.0),))
    with pytest.raises(ValueError, match="strictly increasing"):
        RandomVibration(((10.0, 1.0), (5.0, 1.0)))
    with pytest.raises(ValueError, match="freq_hz must be > 0"):
        VibrationLine(0.0, 1.0)
    with pytest.raises(ValueError, match="VibrationLine objects"):
        Vibration(lines=(1.0,))


def test_vibration_line_above_nyquist_appears_at_the_aliased_frequency():
    # 70 Hz (harmonic 140 Hz) sampled at 100 Hz: peaks at 30 Hz and 40 Hz, no anti-alias filter
    amp = 0.2
    params = ImuErrorParams(SensorErrors(vibration=Vibration(lines=(VibrationLine(70.0, [amp, 0, 0], 0.0, (0.5,)),))),
                            SensorErrors())
    n = 1000                         # 10 s: 0.1 Hz bins, both lines on a bin
    gyro, _, _ = ImuErrorModel(params, 100.0, seed=0).apply(*static_input(n))
    spec = np.abs(np.fft.rfft(gyro[:, 0])) * 2.0 / n
    f = np.fft.rfftfreq(n, 0.01)
    top = np.argsort(spec)[::-1][:2]
    assert sorted(f[top].round(6)) == [30.0, 40.0]
    assert spec[np.isclose(f, 30.0)][0] == pytest.approx(amp, rel=1e-9)
    assert spec[np.isclose(f, 40.0)][0] == pytest.approx(0.5 * amp, rel=1e-9)
    assert np.abs(gyro[:, 1:]).max() == 0.0


def test_random_vibration_above_nyquist_folds_into_the_band_with_its_variance():
    # flat PSD P over 60..80 Hz, sampled at 100 Hz: all of it folds into 20..40 Hz
    p = 0.01                         # (m/s^2)^2/Hz
    params = ImuErrorParams(SensorErrors(),
                            SensorErrors(vibration=Vibration(random=RandomVibration(((60.0, p), (80.0, p)))))
                            )
    n = 200_000
    _, accel, _ = ImuErrorModel(params, 100.0, seed=1).apply(*static_input(n))
    x = accel - accel.mean(axis=0)
    assert x.var(axis=0) == pytest.approx(np.full(3, p * 20.0), rel=0.05)
    from scipy.signal import welch
    f, s = welch(x[:, 0], fs=100.0, nperseg=1000)
    df = f[1] - f[0]
    inband = s[(f >= 19.0) & (f <= 41.0)].sum() * df
    assert inband / (s.sum() * df) > 0.97
    mid = s[(f >= 22.0) & (f <= 38.0)].mean()
    assert mid == pytest.approx(p, rel=0.1)          # folded at the same density


def test_revolutions_are_the_integral_of_the_speed_profile():
    speed = MotorSpeed([[2.0, 80.0], [10.0, 200.0], [12.0, 150.0]])
    t = np.array([0.0, 1.0, 2.0, 5.5, 10.0, 11.3, 12.0, 20.0])
    ref = [integrate.quad(lambda s: float(speed.freq_at(s)), 0.0, b, points=[2.0, 10.0, 12.0], limit=200)[0]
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

"""The paper's flight and the IMU environments the experiment flies it in.

Ma, Zheng & Wu 2007, section 5: level flight due north at 300 m/s, 5000 m, from 120 E 40 N for
300 s, IMU at 100 Hz, GNSS at 1 Hz lost from 120 s to 150 s. The environments (the IMU the
simulator makes) follow stated rules, the same for every run and tuned to nothing: the paper's
error model or white noise only, each alone or with vibration (:data:`VIBRATION`) of 1 deg/s
RMS per gyro axis and 0.1 g RMS per accelerometer axis, half the power in one sinusoidal line
and half in a 20 Hz wide random band around it; "above the motion band": line at 30 Hz, band
25-45 Hz (between the prefilter's 20 Hz stopband edge and the 50 Hz Nyquist frequency);
"aliased into the band": line at 95 Hz (folds to 5 Hz), band 90-110 Hz (folds onto 0-10 Hz);
applied before sampling with no anti-alias filter, as a MEMS without one sees it.

At the sensor rate (issue 15): the paper's IMU sampled at :data:`SENSOR_RATE_HZ` (1 kHz, its
white-noise densities unchanged, so the per-sample noise is sqrt(10) times the 100 Hz one's),
then decimated to the paper's 100 Hz by a chain (:mod:`imuflow.experiment.chains`).
"paper@1k" has no vibration; "paper@1k+rotor" the same RMS as :data:`VIBRATION` (1 deg/s,
0.1 g per axis), half in a rotor line whose fundamental follows a motor speed that changes
during the flight (:data:`ROTOR`: 97 -> 103 -> 98 -> 101 Hz, a phase-locked 2nd harmonic at
half the amplitude) and half in a 90-110 Hz random airframe band, all below the sensor's
500 Hz Nyquist frequency: a 1 kHz sampler sees them where they are, and only a decimation
to 100 Hz without an anti-alias filter folds them (the fundamental to |f - 100| = 0-3 Hz,
the harmonic to |2f - 200| = 0-6 Hz, the band onto 0-10 Hz), into the motion band.
"""

from __future__ import annotations

import math

FS_HZ = 100.0
"""The paper's IMU rate, Hz."""
SENSOR_RATE_HZ = 1000.0
"""The sensor-rate environments' sampling rate, Hz (decimated to :data:`FS_HZ` by the chain)."""
OUTAGE_S = (120.0, 150.0)
"""The paper's GNSS outage, s from the start of the flight."""

GYRO_VIB_RMS_DEG_S = 1.0
ACCEL_VIB_RMS_G = 0.1

VIBRATION = {
    "above": {"line_hz": 30.0, "band_hz": (25.0, 45.0)},
    "aliased": {"line_hz": 95.0, "band_hz": (90.0, 110.0)},
}
"""Vibration rules (module docstring): a line and a random band, equal power in each."""

ROTOR = {"speed_hz": [[0.0, 97.0], [100.0, 103.0], [200.0, 98.0], [300.0, 101.0]],
         "harmonics": [0.5], "band_hz": (90.0, 110.0)}
"""The sensor-rate environment's rotor: motor speed breakpoints ([t_s, Hz], linear between),
the 2nd harmonic's amplitude relative to the fundamental, and the random airframe band."""

WHITE_ONLY = {"base": "ideal", "gyro": {"arw_deg_per_sqrt_s": 0.0325},
              "accel": {"vrw_m_per_s_per_sqrt_s": 0.0076}}
"""White noise only: the paper's identified N (Tables 3 and 4), nothing else."""


def _vibration(kind: str) -> tuple[dict, dict]:
    """Gyro and accelerometer ``vibration`` sections (simulator YAML form) for ``kind``."""
    v = VIBRATION[kind]
    f1, f2 = v["band_hz"]
    out = []
    for rms, amp_key, psd_key in ((GYRO_VIB_RMS_DEG_S, "amplitude_deg_per_s", "psd_deg2_per_s2_per_hz"),
                                  (ACCEL_VIB_RMS_G, "amplitude_g", "psd_g2_per_hz")):
        half = rms ** 2 / 2.0                      # variance in the line, and in the band
        out.append({"lines": [{"freq_hz": v["line_hz"], amp_key: math.sqrt(2.0 * half)}],
                    "random": {psd_key: [[f1, half / (f2 - f1)], [f2, half / (f2 - f1)]]}})
    return out[0], out[1]


def _rotor(rms: float) -> float:
    """Peak amplitude of the rotor's fundamental that puts ``rms**2 / 2`` (half the vibration
    variance) in the fundamental and its harmonics together."""
    return math.sqrt(2.0 * (rms ** 2 / 2.0) / (1.0 + sum(h * h for h in ROTOR["harmonics"])))


def _sensor_rate(rotor: bool) -> dict:
    """The paper's IMU at :data:`SENSOR_RATE_HZ`, with the rotor vibration of :data:`ROTOR`:
    an ``imu`` section and the scenario's ``rotor`` mapping (simulator YAML form)."""
    imu = {"base": "paper", "gyro": {}, "accel": {}}
    if not rotor:
        return {"imu": imu, "rate_hz": SENSOR_RATE_HZ, "rotor": None}
    f1, f2 = ROTOR["band_hz"]
    for sensor, rms, psd_key in (("gyro", GYRO_VIB_RMS_DEG_S, "psd_deg2_per_s2_per_hz"),
                                 ("accel", ACCEL_VIB_RMS_G, "psd_g2_per_hz")):
        half = rms ** 2 / 2.0
        imu[sensor]["vibration"] = {"random": {psd_key: [[f1, half / (f2 - f1)], [f2, half / (f2 - f1)]]}}
    rot = {"speed_hz": ROTOR["speed_hz"],
           "gyro": {"amplitude_deg_per_s": _rotor(GYRO_VIB_RMS_DEG_S), "harmonics": ROTOR["harmonics"]},
           "accel": {"amplitude_g": _rotor(ACCEL_VIB_RMS_G), "harmonics": ROTOR["harmonics"]}}
    return {"imu": imu, "rate_hz": SENSOR_RATE_HZ, "rotor": rot}


def _environment(base: str, vib: str | None) -> dict:
    imu = {"base": "paper"} if base == "paper" else {k: (dict(v) if isinstance(v, dict) else v)
                                                     for k, v in WHITE_ONLY.items()}
    imu.setdefault("gyro", {})
    imu.setdefault("accel", {})
    if vib:
        g, a = _vibration(vib)
        imu["gyro"]["vibration"] = g
        imu["accel"]["vibration"] = a
    return imu


ENVIRONMENTS = {
    "paper": {"imu": _environment("paper", None),
              "label": "the paper's IMU: Tables 2-4 (white noise, bias instability, rate random walk, "
                       "turn-on bias, scale factor)"},
    "white": {"imu": _environment("white", None), "label": "white noise only (N of Tables 3-4)"},
    "white+above": {"imu": _environment("white", "above"),
                    "label": "white noise + vibration above the motion band (30 Hz line, 25-45 Hz)"},
    "white+aliased": {"imu": _environment("white", "aliased"),
                      "label": "white noise + vibration aliased into the band (95 Hz -> 5 Hz, "
                               "90-110 Hz -> 0-10 Hz)"},
    "paper+above": {"imu": _environment("paper", "above"),
                    "label": "the paper's IMU + vibration above the motion band"},
    "paper+aliased": {"imu": _environment("paper", "aliased"),
                      "label": "the paper's IMU + vibration aliased into the band"},
    "paper@1k": {**_sensor_rate(False), "label": "the paper's IMU sampled at 1 kHz, no vibration"},
    "paper@1k+rotor": {**_sensor_rate(True),
                       "label": "the paper's IMU sampled at 1 kHz + rotor vibration (97-103 Hz "
                                "and its 2nd harmonic, 90-110 Hz band): folds onto 0-10 Hz at 100 Hz"},
}
"""IMU environments: ``imu`` is the simulator's ``imu`` section (see imuflow/sim/imu_errors.py);
``rate_hz`` (the sampling rate, default :data:`FS_HZ`) and ``rotor`` (the scenario's rotor
mapping) where the environment has them."""


def rate_hz(env: str) -> float:
    """The sampling rate of environment ``env``, Hz."""
    return float(ENVIRONMENTS[env].get("rate_hz", FS_HZ))


def scenario(env: str, seed: int, duration_s: float | None = None) -> dict:
    """The simulator's configuration of the paper's flight in environment ``env``."""
    e = ENVIRONMENTS[env]
    cfg = {"scenario": "paper", "seed": int(seed), "imu": e["imu"]}
    if rate_hz(env) != FS_HZ:
        cfg["rate_hz"] = rate_hz(env)
        cfg["truth_decimation"] = int(round(rate_hz(env) / FS_HZ))   # truth on the 100 Hz grid
    if e.get("rotor"):
        cfg["rotor"] = e["rotor"]
    if duration_s:
        cfg["duration_s"] = float(duration_s)
    return cfg

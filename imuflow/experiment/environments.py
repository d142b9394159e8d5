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
"""

from __future__ import annotations

import math

FS_HZ = 100.0
"""The paper's IMU rate, Hz."""
OUTAGE_S = (120.0, 150.0)
"""The paper's GNSS outage, s from the start of the flight."""

GYRO_VIB_RMS_DEG_S = 1.0
ACCEL_VIB_RMS_G = 0.1

VIBRATION = {
    "above": {"line_hz": 30.0, "band_hz": (25.0, 45.0)},
    "aliased": {"line_hz": 95.0, "band_hz": (90.0, 110.0)},
}
"""Vibration rules (module docstring): a line and a random band, equal power in each."""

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
}
"""IMU environments: ``imu`` is the simulator's ``imu`` section (see imuflow/sim/imu_errors.py)."""

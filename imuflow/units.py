"""Unit conversions at the edges of imuflow, in one place.

Everything inside the library is SI: seconds, metres, radians, rad/s, m/s^2, and noise
densities in rad/s/sqrt(Hz) = rad/sqrt(s) (angle random walk) or m/s^2/sqrt(Hz) = m/s/sqrt(s)
(velocity random walk). These constants convert *from* the named unit *to* SI: multiply a
value in the named unit by the constant to get SI, divide an SI value by it to get the unit.

Conventions (IEEE Std 952-1997, Annex C; Kalibr's IMU noise model wiki):

- ARW  N: 1 deg/sqrt(h) = (pi/180)/60 rad/sqrt(s); rad/s/sqrt(Hz) equals rad/sqrt(s).
- bias B: 1 deg/h = (pi/180)/3600 rad/s.
- RRW  K: 1 deg/h/sqrt(h) = (pi/180)/3600/60 rad/s/sqrt(s) = rad/s^2/sqrt(Hz).
- VRW  N: 1 m/s/sqrt(h) = 1/60 m/s/sqrt(s).
- 1 g = 9.80665 m/s^2 (standard gravity, used for mg and ug; not local gravity).
"""

import math

STANDARD_GRAVITY = 9.80665  # m/s^2, CGPM 1901

# angles and rates
DEG = math.pi / 180.0                     # rad per degree
DEG_PER_S = DEG                           # rad/s per deg/s
DEG_PER_H = DEG / 3600.0                  # rad/s per deg/h
MRAD_PER_S = 1e-3                         # rad/s per mrad/s
DEG_PER_SQRT_H = DEG / 60.0               # rad/sqrt(s) per deg/sqrt(h)   (ARW)
DEG_PER_S_PER_SQRT_HZ = DEG               # rad/sqrt(s) per deg/s/sqrt(Hz)
DEG_PER_H_PER_SQRT_HZ = DEG / 3600.0      # rad/sqrt(s) per deg/h/sqrt(Hz) (data sheets)
DEG_PER_H_PER_SQRT_H = DEG / 3600.0 / 60.0  # rad/s/sqrt(s) per deg/h/sqrt(h) (RRW)
DEG_PER_S_PER_SQRT_S = DEG                # rad/s/sqrt(s) per deg/s/sqrt(s)
DEG_PER_H2 = DEG / 3600.0 / 3600.0        # rad/s^2 per deg/h^2 (rate ramp)

# accelerations
G = STANDARD_GRAVITY                      # m/s^2 per g
MG = 1e-3 * STANDARD_GRAVITY              # m/s^2 per milli-g
UG = 1e-6 * STANDARD_GRAVITY              # m/s^2 per micro-g
MG_PER_SQRT_HZ = MG                       # m/s/sqrt(s) per mg/sqrt(Hz)
UG_PER_SQRT_HZ = UG                       # m/s/sqrt(s) per ug/sqrt(Hz)
M_PER_S_PER_SQRT_H = 1.0 / 60.0           # m/s/sqrt(s) per m/s/sqrt(h)   (VRW)

# positions and times
DEG_E7 = 1e-7 * DEG                       # rad per 1e-7 deg (MAVLink lat/lon integers)
MM = 1e-3                                 # m per mm
CM = 1e-2                                 # m per cm
US = 1_000                                # ns per microsecond
MS = 1_000_000                            # ns per millisecond
S = 1_000_000_000                         # ns per second

# error-model and simulator inputs (issue 3)
MRAD = 1e-3                               # rad per milliradian
URAD = 1e-6                               # rad per microradian
PERCENT = 1e-2                            # fraction per percent (scale factor)
PPM = 1e-6                                # fraction per part per million
DEG_PER_SQRT_S = DEG                      # rad/sqrt(s) per deg/sqrt(s)      (ARW, the paper's unit)
DEG_PER_S2 = DEG                          # rad/s^2 per deg/s^2              (rate ramp)
M_PER_S_PER_SQRT_S = 1.0                  # m/s/sqrt(s) per m/s/sqrt(s)      (VRW, the paper's unit)
MG_PER_SQRT_H = MG / 60.0                 # m/s^2/sqrt(s) per mg/sqrt(h)     (accel random walk)
G2_PER_HZ = G * G                         # (m/s^2)^2/Hz per g^2/Hz          (vibration PSD)
DEG2_PER_S2_PER_HZ = DEG * DEG            # (rad/s)^2/Hz per (deg/s)^2/Hz    (vibration PSD)

# MAVLink and DataFlash integer encodings (issue 3, imuflow.io.mavlink)
CDEG = 0.01 * DEG                         # rad per centidegree (GPS_RAW_INT cog, ATT roll 'c')
CENTI = 1e-2                              # unit per hundredth (cdegC -> degC, DOP*100 -> DOP)
DEG_E7_TO_DEG = 1e-7                      # deg per 1e-7 deg (lat/lon kept in degrees: lat_deg)
GAUSS = 1e-4                              # T per gauss (HIGHRES_IMU xmag, ULog magnetometer_ga)
MILLIGAUSS = 1e-7                         # T per milligauss (RAW_IMU / SCALED_IMU xmag, DataFlash MAG)

# magnetic flux density (issue 11: PX4 ULog magnetometers log gauss)
GAUSS = 1e-4                              # T per gauss (CGS unit, 1 G = 1e-4 T exactly)


def to_si(value, unit_constant):
    """Return ``value`` (in the unit named by ``unit_constant``) in SI."""
    return value * unit_constant


def from_si(value, unit_constant):
    """Return the SI ``value`` expressed in the unit named by ``unit_constant``."""
    return value / unit_constant

# Allan noise terms in people's units (issue 5)
MG_PER_H = MG / 3600.0                    # m/s^3 per mg/h                  (accel rate ramp)

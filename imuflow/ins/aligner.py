"""The filter's initial alignment as a stream: which method the data allow, the attitude it
gives, and, while it gives none, why not.

Provides :class:`Aligner` (fed the IMU, magnetometer and autopilot-attitude samples before
alignment; asked at each GNSS fix) and :class:`Aligned` (its answer). The methods
(:data:`METHODS`):

- ``gnss``: roll and pitch by levelling, the given heading;
- ``gnss_velocity``: heading from the GNSS course once the horizontal speed exceeds
  ``min_speed_mps`` (the velocity of the fix; a fix without one takes the velocity of the
  position change since the previous fix, with its accuracy);
- ``mag``: levelling and the tilt-compensated magnetometer heading with the World Magnetic
  Model's declination (:mod:`imuflow.ins.magnetic`), for a vehicle that is not accelerating
  (at rest, or hovering);
- ``static``: levelling and gyrocompassing (:func:`imuflow.ins.alignment.coarse_align_static`),
  the given heading where the gyros cannot find north;
- ``attitude``: the autopilot's own attitude estimate (MAVLink ATTITUDE) at the fix;
- ``in_flight``: levelling, the heading unknown: the filter runs a bank of heading
  hypotheses (:mod:`imuflow.ins.heading_bank`) until the fixes tell them apart; this class
  only levels (:attr:`Aligner.levelled`) and gives the start velocity;
- ``auto``: the first that the data allow, in the order: the GNSS course when moving (the
  method of ``gnss_velocity``, so a run that aligned that way aligns the same), the
  magnetometer when one is wired and the vehicle is not accelerating, gyrocompassing when the
  IMU is at rest and its gyros can find north, else (the filter's part) the bank of
  ``in_flight``. The answer names the method it used.

Levelling (Groves 2013, section 5.6.2) and the course follow :mod:`imuflow.ins.alignment`.
Units: rad, m/s, T, ns.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from . import alignment as _align
from . import magnetic
from .earth import gravity, radii

__all__ = ["METHODS", "Aligned", "Aligner"]

METHODS = ("auto", "gnss", "gnss_velocity", "static", "mag", "attitude", "in_flight")

MAX_DERIVED_DT_S = 2.0
"""A velocity is derived from two fixes at most this far apart, s."""
LEVEL_TOLERANCE = 0.05
"""``mag`` and ``auto``: the mean specific force must be within this fraction of gravity (not
accelerating), or levelling would tilt the heading (by ~tan(inclination) per tilt error)."""
STATIC_GYRO_RAD_S = 1e-3
"""``auto`` gyrocompasses only when the mean rate is below this (at rest), rad/s."""


@dataclass
class Aligned:
    """An alignment: the attitude at the fix, its 1-sigma, and how it was found.

    Attributes
    ----------
    roll, pitch, yaw : float
        rad.
    std : ndarray (3,)
        1-sigma of roll, pitch, yaw, rad.
    method : str
        The method that gave it (one of :data:`METHODS` but ``auto``).
    text : str
        How, for a person ("heading from the GNSS course at 21.3 m/s").
    vel_ned, vel_std_mps : ndarray (3,) or None
        A velocity derived from the position change (the fix had none), and its 1-sigma.
    t_ns : int
        The IMU time the attitude is for (set by :meth:`Aligner.attempt`), ns.
    """

    roll: float
    pitch: float
    yaw: float
    std: np.ndarray
    method: str
    text: str
    vel_ned: np.ndarray | None = None
    vel_std_mps: np.ndarray | None = None
    t_ns: int = 0


class Aligner:
    """Finds the initial attitude as :data:`METHODS` say (module docstring).

    Parameters
    ----------
    method : one of :data:`METHODS`
    window_s : IMU averaging window for levelling, s (aligns only with 90 % of it)
    min_speed_mps : horizontal speed above which the GNSS course gives the heading, m/s
    heading_rad : the given heading (``gnss``; ``static`` where gyrocompassing is impossible)
    noise : ImuNoise for the gyrocompassing accuracy (optional)
    increment : IMU samples are increments (rad, m/s), not rates
    att_std_rad : (3,) 1-sigma of roll, pitch, yaw errors for the levelled attitude and the
        course heading, rad
    mag_heading_std_rad : 1-sigma of a magnetometer heading, rad (an uncalibrated compass
        near motors is off by several degrees)
    declination_rad : magnetic declination, rad; None: the World Magnetic Model's at the fix
    year : decimal year for the model; None: today
    max_sample_age_s : a magnetometer or attitude sample at most this far from the fix, s
    """

    def __init__(self, method="gnss_velocity", window_s=1.0, min_speed_mps=5.0, heading_rad=None,
                 noise=None, increment=False, att_std_rad=(0.01, 0.01, 0.05),
                 mag_heading_std_rad=math.radians(10.0), declination_rad=None, year=None,
                 max_sample_age_s=0.5):
        if method not in METHODS:
            raise ValueError(f"alignment method {method!r}; accepted: {', '.join(METHODS)}")
        if method == "gnss" and heading_rad is None:
            raise ValueError("alignment 'gnss' needs a heading")
        self.method = method
        self.window_s = float(window_s)
        self.min_speed = float(min_speed_mps)
        self.heading = heading_rad
        self.noise = noise
        self.increment = increment
        self.att_std = np.array(att_std_rad, dtype=float) * np.ones(3)
        self.mag_std = float(mag_heading_std_rad)
        self.declination = declination_rad
        self.year = year
        self.max_age_ns = int(max_sample_age_s * 1e9)
        self.mag_wired = False
        self.attitude_wired = False
        self.reason = "no GNSS fix yet"
        self.levelled: tuple | None = None   # (roll, pitch) of the last attempt that levelled
        self._imu = deque()       # (t, g, a) chunks of the last window
        self._mag = deque()       # (t_ns (n,), field (n, 3)) chunks
        self._att = deque()       # (t_ns (n,), euler (n, 3)) chunks
        self._prev_fix = None
        self._before = None

    # -- samples --------------------------------------------------------------------------
    def add_imu(self, t, g, a) -> None:
        """IMU samples before alignment (rates or increments as ``increment`` says)."""
        if not len(t):
            return
        self._imu.append((t, g, a))
        w = int(max(self.window_s, 0.0) * 1e9)
        t_end = t[-1]
        while len(self._imu) > 1 and self._imu[1][0][0] < t_end - w:
            self._imu.popleft()

    def add_mag(self, t_ns, field_t) -> None:
        """Magnetometer samples: times (n,) ns and the body-frame field (n, 3), T."""
        self.mag_wired = True
        self._keep(self._mag, t_ns, field_t)

    def add_attitude(self, t_ns, euler) -> None:
        """The autopilot's attitude: times (n,) ns and roll, pitch, yaw (n, 3), rad."""
        self.attitude_wired = True
        self._keep(self._att, t_ns, euler)

    def _keep(self, buf, t, x) -> None:
        t = np.asarray(t, dtype=np.int64)
        if not len(t):
            return
        buf.append((t, np.asarray(x, dtype=float).reshape(len(t), 3)))
        horizon = int(t[-1]) - 10 * max(self.max_age_ns, int(self.window_s * 1e9))
        while len(buf) > 1 and buf[1][0][-1] < horizon:
            buf.popleft()

    def clear(self) -> None:
        """Forget the samples (after alignment)."""
        self._imu.clear()
        self._mag.clear()
        self._att.clear()

    @staticmethod
    def _nearest(buf, t_ns, max_age_ns):
        if not buf:
            return None
        t = np.concatenate([c[0] for c in buf])
        x = np.concatenate([c[1] for c in buf])
        i = int(np.argmin(np.abs(t - t_ns)))
        return x[i] if abs(int(t[i]) - t_ns) <= max_age_ns else None

    def _means(self, t_end):
        w = int(self.window_s * 1e9)
        if not self._imu:
            return None, None, 0.0
        t = np.concatenate([c[0] for c in self._imu])
        sel = (t > t_end - w) & (t <= t_end)
        if np.count_nonzero(sel) < 2:
            return None, None, 0.0
        g = np.concatenate([c[1] for c in self._imu])[sel]
        a = np.concatenate([c[2] for c in self._imu])[sel]
        span = (t[sel][-1] - t[sel][0]) * 1e-9
        if self.increment:
            dts = np.diff(t[sel]) * 1e-9
            g = g[1:] / dts[:, None]
            a = a[1:] / dts[:, None]
        return g, a, span

    # -- the decision ---------------------------------------------------------------------
    def attempt(self, fix, t_end: int) -> Aligned | None:
        """The attitude at IMU time ``t_end`` (ns) with the fix ``fix``
        (:class:`~imuflow.ins.measurements.GnssMeasurement`), or None with :attr:`reason` set."""
        got = self._attempt(fix, t_end)
        if got is not None:
            got.t_ns = int(t_end)
        return got

    def start_velocity(self, fix):
        """The velocity (3,) and its 1-sigma (3,) a filter started at ``fix`` takes: the
        fix's, else the position change since the fix before it, else (None, None)."""
        if fix.vel_ned is not None and np.all(np.isfinite(np.asarray(fix.vel_ned, float)[:2])):
            return np.asarray(fix.vel_ned, float), np.asarray(fix.vel_std_mps, float) * np.ones(3)
        return self._velocity_from_positions(fix, self._before)

    def _attempt(self, fix, t_end):
        prev, self._prev_fix = self._prev_fix, fix
        self._before = prev
        self.levelled = None
        g, a, span = self._means(t_end)
        if a is None or span < 0.9 * self.window_s:
            # level on the full window only: a few samples (e.g. a prefilter's start-up
            # transient, primed with one vibrating sample) can tilt the start by degrees
            self.reason = (f"too short to align: needs {0.9 * self.window_s:.2f} s of IMU before "
                           f"a fix, has {max(span, 0.0):.2f} s")
            return None
        roll, pitch = _align.level(a.mean(axis=0))
        roll, pitch = float(roll), float(pitch)
        self.levelled = (roll, pitch)
        m = self.method
        if m == "in_flight":
            self.reason = "in flight, heading unknown"
            return None
        if m == "gnss":
            return Aligned(roll, pitch, float(self.heading), self.att_std.copy(), m,
                           f"the given heading {math.degrees(self.heading):.1f} deg")
        if m == "attitude":
            return self._from_attitude(t_end)
        if m == "static":
            return self._gyrocompass(fix, g, a, roll, pitch, need=False)
        why = []
        if m in ("auto", "gnss_velocity"):
            got = self._course(fix, prev, roll, pitch, why)
            if got is not None:
                self._turn_tilt(got, fix, g)
            if got is not None or m == "gnss_velocity":
                self.reason = "; ".join(why)
                return got
        f_err = abs(float(np.linalg.norm(a.mean(axis=0))) / gravity(fix.lat_rad, fix.alt_m) - 1.0)
        if f_err > LEVEL_TOLERANCE:
            why.append(f"accelerating (specific force {100 * f_err:.0f} % off gravity): cannot "
                       "level for a magnetometer heading or gyrocompassing")
        else:
            got = self._magnetometer(fix, t_end, roll, pitch, why)
            if got is not None or m == "mag":
                self.reason = "; ".join(why)
                return got
            if float(np.linalg.norm(g.mean(axis=0))) < STATIC_GYRO_RAD_S:
                got = self._gyrocompass(fix, g, a, roll, pitch, need=True)
                if got is not None:
                    return got
                why.append(self.reason)
            else:
                why.append("turning: no gyrocompassing")
        self.reason = "; ".join(why)
        return None

    def _course(self, fix, prev, roll, pitch, why) -> Aligned | None:
        vel, vstd, derived = fix.vel_ned, fix.vel_std_mps, False
        if vel is None or not np.all(np.isfinite(np.asarray(vel, float)[:2])):
            vel, vstd = self._velocity_from_positions(fix, prev)
            derived = vel is not None
        if vel is None:
            why.append("no fix with velocity (and no earlier fix to take one from the positions)")
            return None
        speed = math.hypot(vel[0], vel[1])
        yaw = float(_align.heading_from_velocity(vel, self.min_speed))
        if not math.isfinite(yaw):
            why.append(f"GNSS speed {speed:.1f} m/s, below the {self.min_speed:g} m/s that gives "
                       "a course")
            return None
        std = self.att_std.copy()
        text = f"heading from the GNSS course at {speed:.1f} m/s"
        if derived:
            std[2] = max(std[2], math.atan2(float(np.hypot(vstd[0], vstd[1])), speed))
            text += " (velocity from the position change since the previous fix)"
        return Aligned(roll, pitch, yaw, std, "gnss_velocity", text,
                       vel if derived else None, vstd if derived else None)

    def _turn_tilt(self, got: Aligned, fix, g) -> None:
        """Levelling takes the centripetal acceleration of a turn (w x v) for a tilt: the
        roll and pitch may be off by up to ``atan(|w| v / g)``, with ``|w|`` the mean rate
        beyond three times the gyro bias uncertainty (a rate the bias can explain is no turn).
        Widens their 1-sigma to that."""
        v = float(np.hypot(*np.asarray(got.vel_ned if got.vel_ned is not None
                                       else fix.vel_ned, float)[:2]))
        bias = 0.0
        if self.noise is not None:
            bias = float(np.sqrt(np.mean(self.noise.arrays()["gyro_bias_total"] ** 2)))
        turn = max(float(np.linalg.norm(g.mean(axis=0))) - 3.0 * bias, 0.0)
        tilt = math.atan2(turn * v, gravity(fix.lat_rad, fix.alt_m))
        got.std[:2] = np.maximum(got.std[:2], tilt)

    @staticmethod
    def _velocity_from_positions(fix, prev):
        """NED velocity (3,) m/s from the position change since ``prev`` and its 1-sigma, or
        (None, None)."""
        if prev is None:
            return None, None
        dt = (fix.t_ns - prev.t_ns) * 1e-9
        if not 0.0 < dt <= MAX_DERIVED_DT_S:
            return None, None
        rm, rn = radii(fix.lat_rad)
        v = np.array([(fix.lat_rad - prev.lat_rad) * (rm + fix.alt_m) / dt,
                      (fix.lon_rad - prev.lon_rad) * (rn + fix.alt_m) * math.cos(fix.lat_rad) / dt,
                      -(fix.alt_m - prev.alt_m) / dt])
        # two independent errors of each position, divided by the interval
        std = math.sqrt(2.0) * np.broadcast_to(np.asarray(fix.pos_std_m, float), (3,)) / dt
        return (v, std) if np.all(np.isfinite(v)) else (None, None)

    def _magnetometer(self, fix, t_end, roll, pitch, why) -> Aligned | None:
        if not self.mag_wired:
            why.append("no magnetometer wired")
            return None
        b = self._nearest(self._mag, t_end, self.max_age_ns)
        if b is None:
            why.append(f"no magnetometer sample within {self.max_age_ns / 1e9:g} s of the fix")
            return None
        strength = float(np.linalg.norm(b))
        lo, hi = magnetic.EARTH_FIELD_RANGE_T
        if not lo <= strength <= hi:
            why.append(f"magnetometer reads {strength * 1e6:.1f} uT: not the Earth's field "
                       f"({lo * 1e6:.0f}-{hi * 1e6:.0f} uT)")
            return None
        if self.declination is not None:
            d, src = float(self.declination), "given"
        else:
            year = self.year if self.year is not None else magnetic.decimal_year(time.time())
            d = magnetic.declination(fix.lat_rad, fix.lon_rad, fix.alt_m, year)
            src = f"WMM {year:.1f}"
        yaw = float(magnetic.mag_heading(b, roll, pitch, d))
        std = self.att_std.copy()
        std[2] = max(std[2], self.mag_std)
        return Aligned(roll, pitch, yaw, std, "mag",
                       f"heading from the magnetometer ({strength * 1e6:.1f} uT, declination "
                       f"{math.degrees(d):.2f} deg {src})")

    def _gyrocompass(self, fix, g, a, roll, pitch, need) -> Aligned | None:
        res = _align.coarse_align_static(g, a, fix.lat_rad, self.noise,
                                         None if need else self.heading)
        if not math.isfinite(res.yaw):
            self.reason = ("gyros too poor to gyrocompass (their predicted heading 1-sigma is "
                           "above 5 deg)" + ("" if need else " and no heading given"))
            return None
        how = "gyrocompassing" if res.gyrocompassed else "the given heading (gyros too poor " \
                                                         "to gyrocompass)"
        return Aligned(res.roll, res.pitch, res.yaw, np.maximum(self.att_std, res.std), "static",
                       f"levelling and {how}")

    def _from_attitude(self, t_end) -> Aligned | None:
        if not self.attitude_wired:
            self.reason = "align 'attitude' but no attitude input wired"
            return None
        e = self._nearest(self._att, t_end, self.max_age_ns)
        if e is None:
            self.reason = f"no autopilot attitude within {self.max_age_ns / 1e9:g} s of the fix"
            return None
        return Aligned(float(e[0]), float(e[1]), float(e[2]), self.att_std.copy(), "attitude",
                       "the autopilot's attitude estimate")

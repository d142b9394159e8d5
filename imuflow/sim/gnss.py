"""Simulated GNSS fixes from a truth trajectory: a streaming, seeded receiver model.

Provides :class:`GnssParams` (SI dataclass; presets :meth:`GnssParams.paper` with the paper's
outage; YAML dicts through :meth:`GnssParams.from_dict`), :class:`GnssSimulator` (streaming:
feed truth in chunks, get the fixes whose time of validity the truth has reached) and
:func:`simulate_gnss` (one shot).

Error model per fix k at time of validity t_k = t_first + k / rate_hz, in local NED metres:
white position noise (standard deviation ``white_sigma_ned_m``) plus a first-order
Gauss-Markov position error (stationary standard deviation ``gm_sigma_ned_m``, correlation
time ``gm_tau_s``; exact AR(1) at the fix interval, started stationary), and white velocity
noise (``vel_sigma_ned_mps``). Metres become degrees through the WGS-84 radii of curvature at
the true position (meridian M = a(1-e^2)/(1-e^2 sin^2 lat)^1.5, prime vertical
N = a/sqrt(1-e^2 sin^2 lat); NIMA TR8350.2), with the height added. Truth is interpolated
linearly to t_k. The Ma, Zheng & Wu 2007 flight has GPS at 1 Hz, lost from 120 s to 150 s;
the paper states no receiver error figures: the default sigmas are those of a standalone
single-frequency receiver and are not the paper's.

Reported accuracies are the model's own 1-sigma values: ``h_acc_m`` = sqrt((s_N^2 + s_E^2)/2)
(per horizontal axis), ``v_acc_m`` = s_D, ``s_acc_mps`` = RMS of the three velocity sigmas,
with s = sqrt(white^2 + gm^2). Outages drop fixes whose validity time, measured from the
first truth sample, lies in [start, end); the error processes keep running through them.
``latency_s`` delays delivery: ``t_arrival_ns`` = ``t_ns`` + latency (the simulator hands a
fix out in the chunk where it arrives); ``t_ns`` stays the time of validity (the schema's
``sensor_time_ns``).

Random numbers are drawn per block of 4096 fixes from ``SeedSequence(seed, spawn_key=(10,
term, block))``, so the fixes are the same whatever the chunking of the truth.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from imuflow.sim.checks import axis3, check_keys

WGS84_A = 6378137.0                 # m, semi-major axis
WGS84_F = 1.0 / 298.257223563       # flattening
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

FIX_BLOCK = 4096
_GNSS_STREAM = 10
_TERM_POS_WHITE, _TERM_POS_GM, _TERM_VEL, _TERM_GM_INIT = 1, 2, 3, 4

FIX_KEYS = ("t_ns", "t_arrival_ns", "lat_deg", "lon_deg", "alt_m", "vel_ned", "h_acc_m", "v_acc_m",
            "s_acc_mps", "fix_type", "num_sats")
"""Keys of the dict of arrays returned for a batch of fixes."""


def _radii(lat_rad):
    """WGS-84 meridian and prime-vertical radii of curvature, m."""
    s2 = np.sin(lat_rad) ** 2
    w = 1.0 - WGS84_E2 * s2
    return WGS84_A * (1.0 - WGS84_E2) / w ** 1.5, WGS84_A / np.sqrt(w)


def ned_to_geodetic_offset(d_ned_m, lat_rad, alt_m):
    """Small NED offset (n, 3) m at (lat, alt) -> (d_lat_rad, d_lon_rad, d_alt_m)."""
    m, n = _radii(lat_rad)
    d = np.asarray(d_ned_m, dtype=float)
    return d[:, 0] / (m + alt_m), d[:, 1] / ((n + alt_m) * np.cos(lat_rad)), -d[:, 2]


@dataclass(frozen=True, eq=False)
class GnssParams:
    """GNSS receiver error model (SI).

    Parameters
    ----------
    rate_hz : fix rate, Hz.
    white_sigma_ned_m : white position noise per N/E/D axis, m (number or 3).
    gm_sigma_ned_m : stationary sigma of the Gauss-Markov position error per axis, m.
    gm_tau_s : correlation time of the Gauss-Markov error, s.
    vel_sigma_ned_mps : white velocity noise per axis, m/s.
    outages_s : ((start, end), ...) windows without fixes, s from the first truth sample, [start, end).
    latency_s : delivery delay of each fix, s (>= 0).
    fix_type : reported fix type (3 = 3D, schema ``GnssFix.fix_type``).
    num_sats : reported number of satellites.
    """

    rate_hz: float = 1.0
    white_sigma_ned_m: np.ndarray = (1.0, 1.0, 2.0)
    gm_sigma_ned_m: np.ndarray = (2.0, 2.0, 4.0)
    gm_tau_s: float = 300.0
    vel_sigma_ned_mps: np.ndarray = (0.1, 0.1, 0.2)
    outages_s: tuple = ()
    latency_s: float = 0.0
    fix_type: int = 3
    num_sats: int = 12

    def __post_init__(self):
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"gnss rate_hz must be > 0, got {self.rate_hz!r}")
        for name in ("white_sigma_ned_m", "gm_sigma_ned_m", "vel_sigma_ned_mps"):
            object.__setattr__(self, name, axis3(getattr(self, name), f"gnss {name}"))
        if not (np.isfinite(self.gm_tau_s) and self.gm_tau_s > 0):
            raise ValueError(f"gnss gm_tau_s must be > 0, got {self.gm_tau_s!r}")
        if not (np.isfinite(self.latency_s) and self.latency_s >= 0):
            raise ValueError(f"gnss latency_s must be >= 0, got {self.latency_s!r}")
        outs = []
        for w in self.outages_s or ():
            w = tuple(float(x) for x in np.asarray(w, dtype=float).ravel())
            if len(w) != 2 or not (w[0] < w[1]):
                raise ValueError(f"gnss outages_s entries must be [start_s, end_s] with start < end, got {w!r}")
            outs.append(w)
        object.__setattr__(self, "outages_s", tuple(outs))
        object.__setattr__(self, "rate_hz", float(self.rate_hz))
        object.__setattr__(self, "fix_type", int(self.fix_type))
        object.__setattr__(self, "num_sats", int(self.num_sats))

    @classmethod
    def paper(cls) -> "GnssParams":
        """1 Hz, lost from 120 s to 150 s (Ma, Zheng & Wu 2007, section 5); default sigmas."""
        return cls(outages_s=((120.0, 150.0),))

    @classmethod
    def from_dict(cls, d: dict | str | None) -> "GnssParams":
        """Parse a YAML-style dict (keys = field names, units in the names; see :data:`YAML_KEYS`).

        ``base`` may be ``"default"`` (no outages) or ``"paper"`` (outage 120-150 s); the other
        keys override it. Unknown keys raise ``ValueError`` listing the accepted ones.
        """
        if d is None:
            return cls()
        if isinstance(d, str):
            d = {"base": d}
        check_keys(d, YAML_KEYS, "gnss")
        base = d.get("base", "default")
        presets = {"default": cls, "paper": cls.paper}
        if base not in presets:
            raise ValueError(f"gnss.base must be one of {sorted(presets)}, got {base!r}")
        changes = {k: v for k, v in d.items() if k != "base"}
        if "outages_s" in changes and changes["outages_s"] is None:
            changes["outages_s"] = ()
        return dataclasses.replace(presets[base](), **changes)

    def to_dict(self) -> dict:
        """The parameters as a YAML-style dict (inverse of :meth:`from_dict`)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = (v.tolist() if isinstance(v, np.ndarray)
                           else [list(w) for w in v] if f.name == "outages_s" else v)
        return out

    @property
    def accuracies(self):
        """(h_acc_m, v_acc_m, s_acc_mps): the reported 1-sigma values."""
        s2 = self.white_sigma_ned_m ** 2 + self.gm_sigma_ned_m ** 2
        return (math.sqrt((s2[0] + s2[1]) / 2.0), math.sqrt(s2[2]),
                math.sqrt(float(np.mean(self.vel_sigma_ned_mps ** 2))))


YAML_KEYS = ("base", "rate_hz", "white_sigma_ned_m", "gm_sigma_ned_m", "gm_tau_s", "vel_sigma_ned_mps",
             "outages_s", "latency_s", "fix_type", "num_sats")
"""Accepted keys of the ``gnss`` YAML section."""


def _rng(seed, *key):
    return np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(_GNSS_STREAM, *key))))


def _empty_fixes():
    return {"t_ns": np.zeros(0, np.int64), "t_arrival_ns": np.zeros(0, np.int64), "lat_deg": np.zeros(0),
            "lon_deg": np.zeros(0), "alt_m": np.zeros(0), "vel_ned": np.zeros((0, 3)), "h_acc_m": np.zeros(0),
            "v_acc_m": np.zeros(0), "s_acc_mps": np.zeros(0), "fix_type": np.zeros(0, np.int32),
            "num_sats": np.zeros(0, np.int32)}


class GnssSimulator:
    """Streaming GNSS receiver: truth chunks in, fixes out.

    Parameters
    ----------
    params : GnssParams
    seed : int
        Non-negative seed; the fixes do not depend on how the truth is chunked.

    Notes
    -----
    Fix k has validity time t_first + round(k * 1e9 / rate_hz) ns, t_first the first truth
    sample's time. A call to :meth:`process` returns the fixes with validity time in
    (last truth time of the previous call, last truth time of this call]; outage windows are
    removed. State: the last truth sample (for interpolation across chunks), the next fix
    index, the Gauss-Markov state and the current random block.
    """

    def __init__(self, params: GnssParams, seed: int):
        if not isinstance(params, GnssParams):
            raise ValueError("params must be a GnssParams (use GnssParams.from_dict for a dict)")
        if not (isinstance(seed, (int, np.integer)) and seed >= 0):
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.params = params
        self.seed = int(seed)
        self._t0 = None
        self._last = None           # (t_ns, lat, lon, alt, vel(3,)) of the last truth sample
        self._next = 0              # next fix index
        self._phi = math.exp(-1.0 / (params.rate_hz * params.gm_tau_s))
        self._gm = _rng(self.seed, _TERM_GM_INIT).standard_normal(3) * params.gm_sigma_ned_m
        self._blocks = {}
        self._acc = params.accuracies
        self._latency_ns = int(round(params.latency_s * 1e9))
        self.n_fixes = 0
        self.n_dropped_outage = 0

    def _fix_time(self, k):
        return self._t0 + np.round(np.asarray(k, dtype=float) * (1e9 / self.params.rate_hz)).astype(np.int64)

    def _errors(self, k0, n):
        """White pos (n,3), GM pos (n,3), vel (n,3) noise for fixes k0 .. k0+n-1 (advancing the GM)."""
        p = self.params
        white = np.empty((n, 3))
        drive = np.empty((n, 3))
        vel = np.empty((n, 3))
        done = 0
        while done < n:
            j, r = divmod(k0 + done, FIX_BLOCK)
            if j not in self._blocks:
                self._blocks = {j: tuple(_rng(self.seed, term, j).standard_normal((FIX_BLOCK, 3))
                                         for term in (_TERM_POS_WHITE, _TERM_POS_GM, _TERM_VEL))}
            w, g, v = self._blocks[j]
            take = min(n - done, FIX_BLOCK - r)
            white[done:done + take] = w[r:r + take]
            drive[done:done + take] = g[r:r + take]
            vel[done:done + take] = v[r:r + take]
            done += take
        white *= p.white_sigma_ned_m
        vel *= p.vel_sigma_ned_mps
        drive *= p.gm_sigma_ned_m * math.sqrt(1.0 - self._phi ** 2)
        gm, _ = lfilter([1.0], [1.0, -self._phi], drive, axis=0, zi=(self._phi * self._gm)[None, :])
        self._gm = gm[-1].copy()
        return white, gm, vel

    def process(self, t_ns, lat_rad, lon_rad, alt_m, vel_ned) -> dict:
        """Feed the next chunk of truth; return the fixes it completes.

        Parameters
        ----------
        t_ns : int64 (n,), truth times, ns, increasing.
        lat_rad, lon_rad : (n,), geodetic latitude and longitude, rad.
        alt_m : (n,), height above the WGS-84 ellipsoid, m.
        vel_ned : (n, 3), velocity in NED, m/s.

        Returns
        -------
        dict of arrays, keys :data:`FIX_KEYS`: ``t_ns`` (validity, ns), ``t_arrival_ns``,
        ``lat_deg``, ``lon_deg``, ``alt_m``, ``vel_ned`` (m, 3) m/s, ``h_acc_m``, ``v_acc_m``,
        ``s_acc_mps``, ``fix_type``, ``num_sats``.
        """
        t_ns = np.asarray(t_ns)
        if t_ns.ndim != 1 or not np.issubdtype(t_ns.dtype, np.integer):
            raise ValueError("t_ns must be a 1-D integer array of nanoseconds")
        n = len(t_ns)
        lat_rad, lon_rad, alt_m = (np.asarray(a, dtype=float) for a in (lat_rad, lon_rad, alt_m))
        vel_ned = np.asarray(vel_ned, dtype=float)
        for name, a, shape in (("lat_rad", lat_rad, (n,)), ("lon_rad", lon_rad, (n,)), ("alt_m", alt_m, (n,)),
                               ("vel_ned", vel_ned, (n, 3))):
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape} to match t_ns, got {a.shape}")
        if n == 0:
            return _empty_fixes()
        if self._t0 is None:
            self._t0 = int(t_ns[0])
        if self._last is not None:
            tt = np.concatenate([[self._last[0]], t_ns])
            la = np.concatenate([[self._last[1]], lat_rad])
            lo = np.concatenate([[self._last[2]], lon_rad])
            al = np.concatenate([[self._last[3]], alt_m])
            ve = np.concatenate([self._last[4][None, :], vel_ned])
        else:
            tt, la, lo, al, ve = t_ns, lat_rad, lon_rad, alt_m, vel_ned
        if np.any(np.diff(tt) <= 0):
            raise ValueError("truth t_ns must be strictly increasing (also across chunks)")
        self._last = (int(t_ns[-1]), float(lat_rad[-1]), float(lon_rad[-1]), float(alt_m[-1]), vel_ned[-1].copy())
        p = self.params
        t_end = int(t_ns[-1])
        # fixes k with fix_time(k) <= t_end
        k_hi = int(math.floor((t_end - self._t0) * p.rate_hz / 1e9)) + 2
        ks = np.arange(self._next, max(self._next, k_hi))
        tk = self._fix_time(ks)
        ks, tk = ks[tk <= t_end], tk[tk <= t_end]
        if len(ks) == 0:
            return _empty_fixes()
        self._next = int(ks[-1]) + 1
        white, gm, vel_noise = self._errors(int(ks[0]), len(ks))
        # linear interpolation between the two truth samples around each fix; it uses only that
        # pair (not the chunk), so the result does not depend on the chunking
        j = np.searchsorted(tt, tk, side="right") - 1
        j1 = np.minimum(j + 1, len(tt) - 1)
        span = (tt[j1] - tt[j]).astype(float)
        w = np.where(span > 0, (tk - tt[j]).astype(float) / np.where(span > 0, span, 1.0), 0.0)
        lat = la[j] + w * (la[j1] - la[j])
        lon = lo[j] + w * np.angle(np.exp(1j * (lo[j1] - lo[j])))   # across the antimeridian
        alt = al[j] + w * (al[j1] - al[j])
        vel = ve[j] + w[:, None] * (ve[j1] - ve[j])
        d_lat, d_lon, d_alt = ned_to_geodetic_offset(white + gm, lat, alt)
        t_rel = (tk - self._t0) * 1e-9
        keep = np.ones(len(ks), dtype=bool)
        for a, b in p.outages_s:
            keep &= ~((t_rel >= a) & (t_rel < b))
        self.n_dropped_outage += int(np.count_nonzero(~keep))
        m = int(np.count_nonzero(keep))
        self.n_fixes += m
        h_acc, v_acc, s_acc = self._acc
        lon_out = np.degrees(lon + d_lon)[keep]
        lon_out = (lon_out + 180.0) % 360.0 - 180.0
        return {
            "t_ns": tk[keep],
            "t_arrival_ns": tk[keep] + self._latency_ns,
            "lat_deg": np.degrees(lat + d_lat)[keep],
            "lon_deg": lon_out,
            "alt_m": (alt + d_alt)[keep],
            "vel_ned": (vel + vel_noise)[keep],
            "h_acc_m": np.full(m, h_acc),
            "v_acc_m": np.full(m, v_acc),
            "s_acc_mps": np.full(m, s_acc),
            "fix_type": np.full(m, p.fix_type, dtype=np.int32),
            "num_sats": np.full(m, p.num_sats, dtype=np.int32),
        }


def simulate_gnss(t_ns, lat_rad, lon_rad, alt_m, vel_ned, params: GnssParams | None = None, seed: int = 0) -> dict:
    """All the fixes of a truth trajectory at once (see :class:`GnssSimulator`)."""
    return GnssSimulator(params if params is not None else GnssParams(), seed).process(
        t_ns, lat_rad, lon_rad, alt_m, vel_ned)


def concat_fixes(batches) -> dict:
    """Concatenate dicts of fixes (as returned by :meth:`GnssSimulator.process`)."""
    batches = list(batches)
    if not batches:
        return _empty_fixes()
    return {k: np.concatenate([b[k] for b in batches], axis=0) for k in FIX_KEYS}

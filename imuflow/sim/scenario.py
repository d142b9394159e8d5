"""Simulator scenarios and the chunked :class:`Simulator` behind the ``source_sim`` service.

Provides :data:`BUILTIN_SCENARIOS` ("paper", "static", "straight", "turn", "climb",
"accelerate"), :class:`ScenarioConfig` (a validated scenario; :meth:`ScenarioConfig.from_dict`
reads the YAML form) and :class:`Simulator`, which streams a scenario in chunks of IMU
samples with the GNSS fixes and the truth that belong to each chunk, so that a 7 h static
run never holds more than a chunk.

The trajectory of a moving scenario comes from :mod:`imuflow.sim.trajectory`
(:func:`~imuflow.sim.trajectory.paper_flight` for "paper", Ma, Zheng & Wu 2007 section 5;
:func:`~imuflow.sim.trajectory.from_segments` otherwise; its segment and start format is
documented there). A static scenario is generated here, chunk by chunk: the error-free IMU
at rest is the Earth rate ``C_n^b w_ie^n`` and the specific force ``C_n^b [0, 0, -g]`` at the
start position, with WGS-84 normal gravity and Earth rate from :mod:`imuflow.ins.earth` (the
model of the mechanization, so an error-free static run stays put).

YAML form (every key optional; the named built-in scenario is the base and the other keys
override it)::

    scenario: paper            # one of BUILTIN_SCENARIOS
    rate_hz: 100               # IMU rate, Hz
    seed: 1                    # one seed for the IMU errors and the GNSS errors
    duration_s: 300            # "paper" and "static" only (segments set their own length)
    start: {lat_deg: 40, lon_deg: 120, alt_m: 5000, speed_mps: 300, heading_deg: 0}
    segments: [{kind: turn, duration_s: 60, angle_deg: 90}]    # makes a segments scenario
    imu: paper                 # or ideal, or {base: paper, gyro: {...}, accel: {...}}
    gnss: {base: paper, white_sigma_ned_m: [1, 1, 2]}          # or null/false: no GNSS
    truth_decimation: 1        # truth at every n-th IMU sample
    rotor:                     # rotor vibration following a motor speed (before sampling)
      speed_hz: [[0, 80], [30, 200]]            # [t_s, Hz] breakpoints, linear, held outside
      gyro: {amplitude_deg_per_s: 2, harmonics: [0.5]}      # harmonics: 2nd, 3rd, ... relative
      accel: {amplitude_g: 0.5, harmonics: [0.5, 0.25]}    # (amplitude_m_per_s2 also)

An ``imu`` or ``gnss`` mapping without ``base`` starts from the built-in scenario's own.
Unknown keys raise ``ValueError`` listing the accepted ones.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from imuflow.sim.gnss import GnssParams, GnssSimulator, _empty_fixes, concat_fixes, FIX_KEYS
from imuflow.sim.checks import check_keys
from imuflow import units as U
from imuflow.sim.imu_errors import ImuErrorModel
from imuflow.sim.imu_params import _LINE_AMPLITUDE_KEYS, ImuErrorParams, _num, _pick
from imuflow.sim.vibration import MotorSpeed, RotorVibration

_PAPER_START = {"lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 5000.0, "speed_mps": 300.0, "heading_deg": 0.0}

BUILTIN_SCENARIOS = {
    "paper": {"kind": "paper", "duration_s": 300.0, "start": dict(_PAPER_START), "imu": "paper",
              "gnss": "paper"},
    "static": {"kind": "static", "duration_s": 7 * 3600.0,
               "start": {"lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 0.0, "heading_deg": 0.0},
               "imu": "paper", "gnss": "default"},
    "straight": {"kind": "segments", "start": dict(_PAPER_START), "imu": "paper", "gnss": "default",
                 "segments": [{"kind": "straight", "duration_s": 120.0}]},
    "turn": {"kind": "segments", "imu": "paper", "gnss": "default",
             "start": {"lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 1000.0, "speed_mps": 100.0, "heading_deg": 0.0},
             "segments": [{"kind": "straight", "duration_s": 30.0},
                          {"kind": "turn", "duration_s": 60.0, "angle_deg": 180.0},
                          {"kind": "straight", "duration_s": 30.0}]},
    "climb": {"kind": "segments", "imu": "paper", "gnss": "default",
              "start": {"lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 1000.0, "speed_mps": 100.0, "heading_deg": 0.0},
              "segments": [{"kind": "straight", "duration_s": 20.0},
                           {"kind": "climb", "duration_s": 60.0, "climb_m": 500.0},
                           {"kind": "straight", "duration_s": 20.0}]},
    "accelerate": {"kind": "segments", "imu": "paper", "gnss": "default",
                   "start": {"lat_deg": 40.0, "lon_deg": 120.0, "alt_m": 100.0, "speed_mps": 0.0, "heading_deg": 0.0},
                   "segments": [{"kind": "static", "duration_s": 10.0},
                                {"kind": "accelerate", "duration_s": 30.0, "to_speed_mps": 60.0},
                                {"kind": "straight", "duration_s": 30.0}]},
}
"""The built-in scenarios (YAML form; "kind" is internal: paper, static or segments)."""

CONFIG_KEYS = ("scenario", "rate_hz", "seed", "duration_s", "start", "segments", "imu", "gnss",
               "truth_decimation", "rotor")
"""Accepted top-level keys of a scenario configuration."""

_STATIC_START_KEYS = ("lat_deg", "lon_deg", "alt_m", "heading_deg", "roll_deg", "pitch_deg", "t0_ns")


@dataclass(frozen=True, eq=False)
class ScenarioConfig:
    """A validated scenario.

    Attributes
    ----------
    name : str
        Built-in scenario it derives from.
    kind : str
        ``"paper"``, ``"static"`` or ``"segments"``.
    rate_hz : float
        IMU rate, Hz.
    seed : int
        Seed of the IMU and GNSS errors.
    duration_s : float or None
        Length of a "paper" or "static" scenario, s (segments define their own).
    start : dict
        Start in user units (see :mod:`imuflow.sim.trajectory`; static: lat_deg, lon_deg,
        alt_m, heading_deg, roll_deg, pitch_deg, t0_ns).
    segments : list or None
        Trajectory segments of a "segments" scenario.
    imu : ImuErrorParams
    gnss : GnssParams or None
        None: no GNSS.
    truth_decimation : int
        Truth is reported at IMU samples whose index is a multiple of this.
    rotor : MotorSpeed or None
        The rotors' speed when the scenario has rotor vibration (then in ``imu``'s
        ``vibration.rotor`` of the sensors it shakes).
    """

    name: str
    kind: str
    rate_hz: float
    seed: int
    duration_s: float | None
    start: dict
    segments: list | None
    imu: ImuErrorParams
    gnss: GnssParams | None
    truth_decimation: int = 1
    rotor: MotorSpeed | None = None

    @classmethod
    def from_dict(cls, d: dict | str | None = None) -> "ScenarioConfig":
        """Read the YAML form (module docstring); ``d`` may be a built-in scenario name."""
        if d is None:
            d = {}
        if isinstance(d, str):
            d = {"scenario": d}
        check_keys(d, CONFIG_KEYS, "scenario configuration")
        name = d.get("scenario", "paper")
        if name not in BUILTIN_SCENARIOS:
            raise ValueError(f"scenario must be one of {', '.join(BUILTIN_SCENARIOS)}, got {name!r}")
        base = copy.deepcopy(BUILTIN_SCENARIOS[name])
        kind = base["kind"]
        if "segments" in d:
            kind = "segments"
            segments = copy.deepcopy(d["segments"])
            if not isinstance(segments, list) or not segments:
                raise ValueError("segments must be a non-empty list of segment mappings")
        else:
            segments = base.get("segments")
        start = dict(base.get("start", {}))
        if d.get("start") is not None:
            if not isinstance(d["start"], dict):
                raise ValueError(f"start must be a mapping, got {d['start']!r}")
            start.update(d["start"])
        if kind == "static":
            check_keys(start, _STATIC_START_KEYS, "start (static scenario)")
        duration = d.get("duration_s", base.get("duration_s"))
        if kind == "segments":
            if "duration_s" in d:
                raise ValueError("duration_s applies to the paper and static scenarios; segments set their own")
            duration = None
        else:
            duration = float(duration)
            if not (math.isfinite(duration) and duration > 0):
                raise ValueError(f"duration_s must be > 0, got {d.get('duration_s')!r}")
        rate = float(d.get("rate_hz", 100.0))
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate_hz must be > 0, got {d.get('rate_hz')!r}")
        seed = d.get("seed", 0)
        if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        imu = d.get("imu", base["imu"])
        if isinstance(imu, dict) and "base" not in imu:
            imu = {"base": base["imu"], **imu}
        imu = ImuErrorParams.from_dict(imu)
        gnss = d.get("gnss", base["gnss"])
        if gnss is None or gnss is False:
            gnss_p = None
        else:
            if isinstance(gnss, dict) and "base" not in gnss:
                gnss = {"base": base["gnss"], **gnss}
            gnss_p = GnssParams.from_dict(gnss)
        dec = d.get("truth_decimation", 1)
        if not (isinstance(dec, (int, np.integer)) and dec >= 1):
            raise ValueError(f"truth_decimation must be an integer >= 1, got {dec!r}")
        speed = None
        if d.get("rotor"):
            speed, imu = _with_rotor(d["rotor"], imu)
        return cls(name, kind, rate, int(seed), duration, start, segments, imu, gnss_p, int(dec),
                   speed)


def _with_rotor(d, imu: ImuErrorParams):
    """The motor speed of a scenario's ``rotor`` mapping, and ``imu`` with its vibration."""
    if not isinstance(d, dict):
        raise ValueError(f"rotor must be a mapping with speed_hz, gyro and/or accel; got {d!r}")
    check_keys(d, ("speed_hz", "gyro", "accel"), "rotor")
    if "speed_hz" not in d:
        raise ValueError("rotor: speed_hz is required ([[t_s, f_hz], ...] breakpoints)")
    speed = MotorSpeed(d["speed_hz"])
    sensors = {}
    for sensor in ("gyro", "accel"):
        sd = d.get(sensor)
        if not sd:
            continue
        where = f"rotor.{sensor}"
        amp_keys = _LINE_AMPLITUDE_KEYS[sensor]
        check_keys(sd, [*[k for k, _ in amp_keys], "harmonics", "phase_deg"], where)
        got = _pick(sd, amp_keys, where)
        if got is None:
            raise ValueError(f"{where}: one of {', '.join(k for k, _ in amp_keys)} is required")
        k, u, v = got
        rotor = RotorVibration(speed, _num(v, f"{where}.{k}") * u, tuple(sd.get("harmonics") or ()),
                               float(sd.get("phase_deg", 0.0)) * U.DEG)
        errors = getattr(imu, sensor)
        sensors[sensor] = dataclasses.replace(
            errors, vibration=dataclasses.replace(errors.vibration, rotor=rotor))
    return speed, dataclasses.replace(imu, **sensors)


def _as_config(config) -> ScenarioConfig:
    if isinstance(config, ScenarioConfig):
        return config
    return ScenarioConfig.from_dict(config)


class _StaticSource:
    """Error-free IMU and truth at rest, produced on demand (constant rows)."""

    def __init__(self, cfg: ScenarioConfig):
        from imuflow.ins import attitude, earth   # late: pulls in numba

        st = cfg.start
        lat = math.radians(float(st.get("lat_deg", 40.0)))
        lon = math.radians(float(st.get("lon_deg", 120.0)))
        alt = float(st.get("alt_m", 0.0))
        roll, pitch, yaw = (math.radians(float(st.get(k, 0.0))) for k in ("roll_deg", "pitch_deg", "heading_deg"))
        c_bn = np.asarray(attitude.euler_to_dcm(roll, pitch, yaw))
        self.gyro = c_bn.T @ np.asarray(earth.earth_rate_ned(lat))
        self.accel = c_bn.T @ np.array([0.0, 0.0, -float(earth.gravity(lat, alt))])
        self.quat = np.asarray(attitude.euler_to_quat(roll, pitch, yaw), dtype=float)
        self.lat, self.lon, self.alt = lat, lon, alt
        self.t0_ns = int(st.get("t0_ns", 0))
        self.rate_hz = cfg.rate_hz
        self.n = int(round(cfg.duration_s * cfg.rate_hz)) + 1

    def times(self, k0, k1):
        k = np.arange(k0, k1, dtype=np.int64)
        period = 1e9 / self.rate_hz
        if float(period).is_integer():
            return self.t0_ns + k * int(period)
        return self.t0_ns + np.round(k * period).astype(np.int64)

    def rows(self, k0, k1):
        m = k1 - k0
        return {"t_ns": self.times(k0, k1), "lat_rad": np.full(m, self.lat), "lon_rad": np.full(m, self.lon),
                "alt_m": np.full(m, self.alt), "vel_ned": np.zeros((m, 3)),
                "quat": np.broadcast_to(self.quat, (m, 4)).copy(),
                "gyro": np.broadcast_to(self.gyro, (m, 3)).copy(),
                "accel": np.broadcast_to(self.accel, (m, 3)).copy()}


class _TrajectorySource:
    """Rows of the scenario's trajectory, computed as the chunks ask for them
    (:class:`imuflow.sim.trajectory.TrajectoryStream`: bounded memory for any duration)."""

    def __init__(self, cfg: ScenarioConfig):
        from imuflow.sim import trajectory   # late: pulls in numba

        if cfg.kind == "paper":    # the paper's straight flight (from its start or another)
            segments = [{"kind": "straight", "duration_s": cfg.duration_s}]
        else:
            segments = cfg.segments
        self.traj = trajectory.TrajectoryStream(segments, cfg.start, cfg.rate_hz)
        self.n = len(self.traj)

    def times(self, k0, k1):
        return self.traj.times(k0, k1)

    def rows(self, k0, k1):
        return self.traj.rows(k0, k1)


class Simulator:
    """Stream a scenario in chunks.

    Parameters
    ----------
    config : dict, str or ScenarioConfig
        YAML form (see module docstring), a built-in scenario name, or a validated config.

    Attributes
    ----------
    config : ScenarioConfig
    n_samples : int
        IMU samples in the whole scenario.
    imu_model : ImuErrorModel
        The error model (its ``realization`` holds the per-run biases and matrices).
    gnss_sim : GnssSimulator or None
    """

    def __init__(self, config=None):
        self.config = _as_config(config)
        cfg = self.config
        self._source = _StaticSource(cfg) if cfg.kind == "static" else _TrajectorySource(cfg)
        self.n_samples = self._source.n
        self.imu_model = ImuErrorModel(cfg.imu, cfg.rate_hz, cfg.seed)
        self.gnss_sim = GnssSimulator(cfg.gnss, cfg.seed) if cfg.gnss is not None else None
        self._started = False

    def chunks(self, chunk_s: float = 1.0):
        """Yield the scenario chunk by chunk (once per Simulator).

        Parameters
        ----------
        chunk_s : float
            Chunk length, s (rounded to whole IMU samples, at least one).

        Yields
        ------
        dict
            ``index`` (int), ``t_start_ns`` / ``t_end_ns`` (the chunk's window [start, end):
            its first sample and the next chunk's first sample; the last chunk's end is one
            period after its last sample), ``last`` (bool),
            ``imu``: {``t_ns`` (m,), ``gyro`` (m, 3) rad/s, ``accel`` (m, 3) m/s^2, ``flags``
            (m,) uint32},
            ``gnss``: fixes delivered in the window (validity time, or arrival time when
            ``latency_s`` > 0; see :data:`imuflow.sim.gnss.FIX_KEYS`); the last chunk also
            carries fixes that arrive after the end,
            ``truth``: {``t_ns``, ``lat_rad``, ``lon_rad``, ``alt_m``, ``vel_ned``, ``quat``
            [w, x, y, z] body->NED, ``gyro`` and ``accel`` (error-free), ``gyro_bias``
            rad/s and ``accel_bias`` m/s^2 (the true total sensor biases)} at the IMU
            samples whose index is a multiple of ``truth_decimation``,
            ``rotor`` (a scenario with rotor vibration only): {``t_ns``, ``f_hz``} the motor
            speed at each IMU sample, Hz.
        """
        if self._started:
            raise ValueError("Simulator.chunks() runs once; make a new Simulator to run again")
        if not (np.isfinite(chunk_s) and chunk_s > 0):
            raise ValueError(f"chunk_s must be > 0, got {chunk_s!r}")
        self._started = True
        cfg = self.config
        step = max(1, int(round(chunk_s * cfg.rate_hz)))
        n = self.n_samples
        pending = []
        period_ns = int(round(1e9 / cfg.rate_hz))
        dec = cfg.truth_decimation
        for index, k0 in enumerate(range(0, n, step)):
            k1 = min(n, k0 + step)
            last = k1 >= n
            rows = self._source.rows(k0, k1)
            t = rows["t_ns"]
            gyro, accel, flags, bias = self.imu_model.apply(t, rows["gyro"], rows["accel"], return_bias=True)
            t_start = int(t[0])
            t_end = int(self._source.times(k1, k1 + 1)[0]) if not last else int(t[-1]) + period_ns
            gnss = _empty_fixes()
            if self.gnss_sim is not None:
                new = self.gnss_sim.process(t, rows["lat_rad"], rows["lon_rad"], rows["alt_m"], rows["vel_ned"])
                if self.gnss_sim.params.latency_s == 0:
                    gnss = new               # valid at or before the chunk's last sample: due now
                else:
                    pending.append(new)
                    allp = concat_fixes(pending)
                    due = np.ones(len(allp["t_ns"]), bool) if last else allp["t_arrival_ns"] < t_end
                    gnss = {k: v[due] for k, v in allp.items()}
                    pending = [{k: v[~due] for k, v in allp.items()}]
            rows["gyro_bias"], rows["accel_bias"] = bias["gyro"], bias["accel"]
            if dec > 1:
                sel = np.nonzero((np.arange(k0, k1) % dec) == 0)[0]
                truth = {k: v[sel] for k, v in rows.items()}
            else:
                truth = rows
            chunk = {"index": index, "t_start_ns": t_start, "t_end_ns": t_end, "last": last,
                     "imu": {"t_ns": t, "gyro": gyro, "accel": accel, "flags": flags},
                     "gnss": gnss, "truth": truth}
            if cfg.rotor is not None:
                t0 = int(self._source.times(0, 1)[0])
                chunk["rotor"] = {"t_ns": t, "f_hz": cfg.rotor.freq_at((t - t0) * 1e-9)}
            yield chunk

    def run(self, chunk_s: float = 60.0) -> dict:
        """The whole scenario at once (concatenated chunks): ``imu``, ``gnss``, ``truth`` dicts
        (and ``rotor`` with rotor vibration)."""
        imu, gnss, truth, rotor = [], [], [], []
        for c in self.chunks(chunk_s):
            imu.append(c["imu"])
            gnss.append(c["gnss"])
            truth.append(c["truth"])
            if "rotor" in c:
                rotor.append(c["rotor"])
        cat = lambda parts: {k: np.concatenate([p[k] for p in parts], axis=0) for k in parts[0]}  # noqa: E731
        out = {"imu": cat(imu), "gnss": concat_fixes(gnss), "truth": cat(truth)}
        if rotor:
            out["rotor"] = cat(rotor)
        return out


__all__ = ["BUILTIN_SCENARIOS", "CONFIG_KEYS", "ScenarioConfig", "Simulator", "FIX_KEYS"]

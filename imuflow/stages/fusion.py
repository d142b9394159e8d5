"""The GNSS/INS fusion stage: strapdown INS and the loosely coupled error-state Kalman filter
fed with IMU batches, GNSS fixes and noise models, output at a fixed rate.

Ma, Zheng & Wu 2007, section 5: the (pre-processed) IMU drives the strapdown mechanization;
GNSS corrects it through a Kalman filter whose process noise comes from the data sheet
("direct Kalman integration") or from the Allan identification. The filter is
:class:`imuflow.ins.ekf.Ekf`; this stage

- turns a fix table (:mod:`imuflow.msg.gnss`) into the filter's measurements as receivers
  deliver them: a fix that states no accuracy gets ``default_h_acc_m`` (vertical: twice that;
  counted), a velocity without one ``default_s_acc_mps`` (counted); a velocity without its
  vertical component (GPS_RAW_INT, DataFlash without VZ) is measured horizontally; a fix
  without velocity still updates the position; every height in the datum of the first fix
  (:class:`imuflow.ins.datum.DatumKeeper`), which the output states;
- aligns as ``align`` says (:mod:`imuflow.ins.aligner`; ``auto`` picks the method from what
  is wired and what the data allow, a bank of heading hypotheses in flight last,
  :mod:`imuflow.ins.heading_bank`), with the magnetometer (``mag`` input) and the
  autopilot's attitude (``attitude`` input); until aligned, rows are NaN and flagged
  :data:`NavFlag.ALIGNING`, and the status (``info["alignment"]``, the ``aligned`` counter),
  the log and the Rerun status log say why, at most every ``ALIGN_WARN_NS`` of sensor time;
- for an IMU at or below ``snapshot_rate_hz`` (telemetry: snapshots, not means over the
  interval) adds the process noise of the motion between samples
  (:class:`imuflow.ins.snapshot.SnapshotNoise`), stated in ``info["imu_sampling"]``;
- holds IMU samples until no GNSS fix can still precede them (see :meth:`Fusion._release`)
  and, before alignment with a magnetometer wired, until the field has caught up (to its
  sender's watermark; without one to its newest sample, at most ``MAG_WAIT_NS``; before its
  first sample at most ``gnss_wait_s`` of wall time),
  so that fixes are applied at their own time in order; a fix later still is applied by the
  filter's roll-back (``max_delay_s``);
- with a ``noise`` input wired, waits (``wait_for_model``) for the first model, up to 10 s of
  IMU, and replaces the process noise at each model (:func:`imuflow.ins.noise.noise_from_allan_model`:
  the bias instability as ``bias_components`` Gauss-Markov processes fitted over
  ``bias_fit_range_s``);
- models the receiver's correlated position error as filter states (``gnss_error_tau_s``,
  ``gnss_error_share`` of each fix's stated variance; :class:`imuflow.ins.ekf.EkfConfig`);
- outputs one row at each multiple of ``1 / output_rate_hz`` (the first IMU sample at or after
  it), each flagged :data:`NavFlag.GNSS_OUTAGE` when no accepted fix is ``outage_s`` older.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from imuflow.imu import ImuSamples, MagSamples
from imuflow.ins import ekf, noise
from imuflow.ins.datum import DatumKeeper
from imuflow.ins.imu_noise import ImuNoise
from imuflow.ins.measurements import GnssMeasurement
from imuflow.ins.rows import N_ERROR_STATES, NavRows
from imuflow.ins.snapshot import SnapshotNoise
from imuflow.ins.strapdown import NavSolution
from imuflow.msg.flags import NavFlag
from imuflow.stages.base import Checked, ParamError, Report, stage_params

__all__ = ["Fusion", "FusionParams", "NavOutput"]

MODEL_WAIT_NS = 10_000_000_000
"""Sensor time of IMU held for a first noise model before the preset is used, ns."""
MAG_WAIT_NS = 1_000_000_000
"""Before alignment, IMU waits for the magnetometer at most this much sensor time, ns."""
ALIGN_WARN_NS = 10_000_000_000
"""While not aligned, the reason is warned about again after this much sensor time, ns."""


@dataclass(frozen=True)
class FusionParams:
    """The ``gnss_fusion`` service's params (services/gnss_fusion/service.yaml)."""

    noise_preset: str
    noise: dict
    wait_for_model: bool
    bias_components: list
    bias_fit_range_s: list
    gnss_error_tau_s: float
    gnss_error_share: float
    s_acc_split: bool
    output_rate_hz: float
    align: str
    heading_deg: float
    mag_heading_std_deg: float
    declination_deg: float
    init_att_sigma_deg: list
    lever_arm_m: list
    gate_probability: float
    default_h_acc_m: float
    uere_m: float
    default_s_acc_mps: float
    snapshot_rate_hz: float
    outage_s: float
    cov_interval_s: float
    gnss_wait_s: float
    max_delay_s: float


@dataclass
class NavOutput(NavRows):
    """Navigation rows of one call (:class:`~imuflow.ins.rows.NavRows`), and the fixes whose
    innovation became known since the previous output: time (ns) and normalized innovation
    squared."""

    innovation_t_ns: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    innovation_nis: np.ndarray = field(default_factory=lambda: np.empty(0))


class _AllInputs:
    """Streams of a stage fed every input up front: each complete (an offline run)."""

    def __init__(self, wired):
        self._wired = set(wired)

    def wired(self, name):
        return name in self._wired

    def watermark(self, name):
        return 2 ** 63 - 1

    def input_ended(self, name):
        return True


class Fusion(Checked):
    """GNSS/INS fusion of an IMU stream with GNSS and noise models (module docstring).

    Parameters
    ----------
    params : FusionParams
    report : receives counters, facts and warnings (:class:`~imuflow.stages.base.Report`)
    streams : tells which inputs are wired and how far each is complete
        (``wired(name)``, ``watermark(name)`` ns, ``input_ended(name)``): the runtime's node,
        or :class:`imuflow.stages.harness.Streams`; default: imu and gnss, both complete.
    clock : callable returning seconds (wall time; the wait for fixes of a live receiver)

    Attributes
    ----------
    ekf : Ekf
    noise : ImuNoise in use
    full_rate : NavSolution or None
        The filter's solution at every IMU sample of the last call that fused any (for
        diagnostics; the output holds the rows at ``output_rate_hz``).
    """

    INPUTS = ("imu", "gnss", "noise", "mag", "attitude")
    OUTPUTS = ("nav",)

    def __init__(self, params: FusionParams, report=None, streams=None, clock=time.monotonic):
        self.params = p = params
        self.report = report if report is not None else Report()
        self.streams = streams if streams is not None else _AllInputs(("imu", "gnss"))
        self.clock = clock
        base = noise.datasheet() if p.noise_preset == "datasheet" else ImuNoise()
        names = base.__dataclass_fields__
        unknown = sorted(set(p.noise) - set(names))
        if unknown:
            raise ParamError("noise", f"unknown ImuNoise field(s) {', '.join(unknown)}; accepted: "
                                      f"{', '.join(names)}")
        self.noise = ImuNoise(**{**{f: getattr(base, f) for f in names}, **p.noise})
        c = p.bias_components
        if not (len(c) == 2 and all(isinstance(v, int) and 1 <= v <= 6 for v in c)):
            raise ParamError("bias_components", f"must be [gyro, accelerometer] numbers of "
                                                f"Gauss-Markov processes, each 1 to 6, got {c!r}")
        r = p.bias_fit_range_s
        if not (len(r) == 2 and all(isinstance(v, (int, float)) for v in r) and 0 < r[0] < r[1]):
            raise ParamError("bias_fit_range_s", f"must be [shortest, longest] cluster time in s "
                                                 f"with 0 < shortest < longest, got {r!r}")
        # which noise model is in use, until (and unless) an Allan model replaces it
        self.report.info["noise_model"] = (
            f"configured: preset {p.noise_preset}{' with params.noise' if p.noise else ''}, "
            f"gyro ARW {np.mean(self.noise.gyro_arw):.3g} rad/sqrt(s), accel VRW "
            f"{np.mean(self.noise.accel_vrw):.3g} m/s/sqrt(s)")
        cfg = ekf.EkfConfig(lever_arm_m=tuple(p.lever_arm_m), gate_probability=p.gate_probability,
                            cov_interval_s=p.cov_interval_s, max_delay_s=p.max_delay_s,
                            align=p.align, heading_rad=math.radians(p.heading_deg),
                            mag_heading_std_rad=math.radians(p.mag_heading_std_deg),
                            declination_rad=math.radians(p.declination_deg)
                            if math.isfinite(p.declination_deg) else None,
                            gnss_error_tau_s=p.gnss_error_tau_s,
                            gnss_error_share=p.gnss_error_share,
                            # read as they come (_new_innovations): the roll-back window and
                            # what a batch brings is all that is needed; flat memory
                            innovation_history=10_000)
        sigma = ekf.InitialSigma(att_rad=tuple(np.radians(p.init_att_sigma_deg)))
        self.ekf = ekf.Ekf(self.noise, sigma=sigma, config=cfg)
        self.period_ns = int(1e9 / p.output_rate_hz)
        self.full_rate: NavSolution | None = None
        self.models = 0
        self.last_imu_ns = 0
        self._next_out: int | None = None
        self._held: list = []              # IMU (t, gyro, accel, wall arrival s) not yet fused
        self._newest_fix_ns: int | None = None
        self._skips: dict[str, int] = {}     # skipped fixes by reason, for sparse warnings
        self._fixes: dict = {}             # innovation index -> (t_ns, accepted)
        self._fix_times = np.empty(0, np.int64)   # accepted fixes, ns
        self._innov_seen = 0
        self.datum = DatumKeeper()
        self.snapshot = SnapshotNoise()
        self._warned_ns: int | None = None
        self._newest_mag_ns: int | None = None
        self.report.counters["aligned"] = 0

    @classmethod
    def from_params(cls, params=None, report=None, streams=None) -> "Fusion":
        return cls(stage_params(FusionParams, "gnss_fusion", params), report, streams)

    # -- inputs ---------------------------------------------------------------------------
    def process(self, batch, input: str = "imu") -> NavOutput | None:
        """Take a batch of ``input``: ImuSamples (``imu``), a fix table (``gnss``), a model
        dict (``noise``, the form of ``AllanResult.to_dict``), MagSamples (``mag``) or the
        autopilot's attitude as a NavSolution (``attitude``); returns the rows now due."""
        if input == "imu":
            self._take_imu(batch)
        elif input == "gnss":
            self._take_fixes(batch)
        elif input == "noise":
            self._take_model(batch)
        elif input == "mag":
            self._take_mag(batch)
        elif input == "attitude":
            if len(batch):
                self.ekf.add_attitude(batch.t_ns, batch.euler)
        else:
            raise ValueError(f"unknown input {input!r}; inputs: {', '.join(self.INPUTS)}")
        out = self._release()
        self._alignment_status()
        return out

    def _take_imu(self, s: ImuSamples) -> None:
        if not len(s):
            return
        self.last_imu_ns = int(s.t_ns[-1])
        self._held.append((s.t_ns, s.gyro, s.accel, np.full(len(s), self.clock())))
        limit = self.params.snapshot_rate_hz
        if len(s) > 2 and (s.t_ns[-1] - s.t_ns[0]) * limit < 0.5e9 * (len(s) - 1):
            return      # above twice the snapshot rate: the window is not worth keeping
        for t_from, rate, gyro, accel in self.snapshot.update(s.t_ns, s.gyro, s.accel):
            if rate <= limit:
                self.ekf.set_unseen_motion(t_from, gyro, accel, 1.0 / rate)
                self._snapshot_info()

    def _take_mag(self, m: MagSamples) -> None:
        if not len(m):
            return
        ok = np.isfinite(m.field).all(axis=1)
        if not ok.all():
            self.report.count("mag_nan", int((~ok).sum()))
        self.ekf.add_mag(m.t_ns[ok], m.field[ok])
        if ok.any():
            self._newest_mag_ns = max(self._newest_mag_ns or 0, int(m.t_ns[ok][-1]))

    def _snapshot_info(self) -> None:
        sn = self.snapshot
        self.report.info["imu_sampling"] = (
            f"IMU at {sn.rate_hz:.1f} Hz (at or below snapshot_rate_hz "
            f"{self.params.snapshot_rate_hz:g}): snapshots, the motion between samples adds "
            f"gyro {np.mean(sn.gyro):.3g} rad/sqrt(s), accel {np.mean(sn.accel):.3g} "
            "m/s/sqrt(s) of process noise (latest; more across a dropout)")

    def _take_fixes(self, fixes: dict) -> None:
        if len(fixes["t_ns"]) and self.datum.datum is None:
            self.datum.heights(fixes)
            self.report.info["alt_datum"] = (
                f"heights above {'mean sea level' if self.datum.datum == 'msl' else 'the WGS-84 ellipsoid'}"
                " (the first fix's datum; the output's)")
        for m in self._measurements(fixes):
            outcome = self.ekf.add_gnss(m)
            self._newest_fix_ns = max(self._newest_fix_ns or m.t_ns, m.t_ns)
            self.report.count(f"fix_{outcome}")
            if outcome.startswith("skipped"):
                n = self._skips[outcome] = self._skips.get(outcome, 0) + 1
                if n & (n - 1) == 0:   # the 1st, 2nd, 4th, 8th...: a receiver without a fix
                    # for minutes does not flood the log; every one is counted (fix_<outcome>)
                    self.report.warn(f"GNSS fix at t={m.t_ns / 1e9:.3f} s "
                                     f"{outcome.replace('_', ' ')} ({n} so far, counted in "
                                     f"fix_{outcome}; warned at the 1st, 2nd, 4th, 8th...)",
                                     t_ns=m.t_ns)

    def _measurements(self, fixes: dict) -> list:
        """The filter's measurements of a fix table. A receiver that does not state its
        accuracy (absent or NaN, e.g. GPS_RAW_INT with h_acc 0) but its dilution of precision
        gets ``uere_m`` times its HDOP (VDOP) (counted ``fix_h_acc_from_hdop``: the user
        equivalent range error times the DOP, Kaplan & Hegarty 2006, section 7.3); one that
        states neither ``default_h_acc_m`` horizontal and twice that vertical, and a velocity without one (vel_acc 0)
        ``default_s_acc_mps``, counted, so a user sees it was assumed. With ``s_acc_split`` a
        stated speed accuracy ``s_acc`` (one number for a 3-D velocity) is taken as the RMS of
        the three axes' 1-sigma, split between horizontal and vertical in the ratio of the
        position's ``v_acc / h_acc`` (the simulated receiver's definition, imuflow/sim/gnss.py;
        receivers' vertical velocity is noisier as their vertical position is). A velocity whose
        vertical component is NaN is measured horizontally (counted ``fix_velocity_2d``);
        one without a finite horizontal velocity is left out (``fix_without_velocity``)."""
        n = len(fixes["t_ns"])
        h_acc = fixes.get("h_acc_m", np.full(n, np.nan))
        v_acc = fixes.get("v_acc_m", np.full(n, np.nan))
        hdop = fixes.get("hdop", np.full(n, np.nan))
        vdop = fixes.get("vdop", np.full(n, np.nan))
        uere = self.params.uere_m
        vel_ned, s_acc = fixes.get("vel_ned"), fixes.get("s_acc_mps")
        fix_type = fixes.get("fix_type")
        dropped = self.datum.dropped
        alt = self.datum.heights(fixes)
        if self.datum.dropped > dropped:
            self.report.count("fix_height_not_convertible", self.datum.dropped - dropped)
        out = []
        for i in range(n):
            h, v = float(h_acc[i]), float(v_acc[i])
            if not math.isfinite(h) and math.isfinite(hdop[i]) and hdop[i] > 0:
                h = uere * float(hdop[i])
                self.report.count("fix_h_acc_from_hdop")
                if not math.isfinite(v) and math.isfinite(vdop[i]) and vdop[i] > 0:
                    v = uere * float(vdop[i])
                    self.report.count("fix_v_acc_from_vdop")
            if not math.isfinite(h):
                h = self.params.default_h_acc_m
                self.report.count("fix_default_h_acc")
            if not math.isfinite(v):
                v = 2 * h
                self.report.count("fix_default_v_acc")
            vel = None if vel_ned is None else np.asarray(vel_ned[i], dtype=float)
            s = None
            if vel is not None:
                if not np.all(np.isfinite(vel[:2])):
                    vel = None
                    self.report.count("fix_without_velocity")
                else:
                    if not math.isfinite(vel[2]):
                        self.report.count("fix_velocity_2d")
                    s = float(s_acc[i]) if s_acc is not None else math.nan
                    if not math.isfinite(s):
                        s = self.params.default_s_acc_mps
                        self.report.count("fix_default_s_acc")
                    elif self.params.s_acc_split and math.isfinite(vel[2]):
                        # one speed accuracy for three axes: their RMS, split as the
                        # position's accuracy is between horizontal and vertical
                        r = v / h
                        sh = s * math.sqrt(3.0 / (2.0 + r * r))
                        s = (sh, sh, r * sh)
            else:
                self.report.count("fix_without_velocity")
            out.append(GnssMeasurement(int(fixes["t_ns"][i]), math.radians(fixes["lat_deg"][i]),
                                       math.radians(fixes["lon_deg"][i]), float(alt[i]),
                                       pos_std_m=(h, h, v), vel_ned=vel, vel_std_mps=s,
                                       fix_type=int(fix_type[i]) if fix_type is not None else 3))
        return out

    def _take_model(self, model: dict) -> None:
        self.noise = noise.noise_from_allan_model(model, self.noise, tuple(self.params.bias_components),
                                                  tuple(self.params.bias_fit_range_s))
        self.ekf.set_noise(self.noise)
        self.models += 1
        text = (f"Allan model #{self.models} ({model.get('n_samples', 0)} samples): gyro ARW "
                f"{np.mean(self.noise.gyro_arw):.3g} rad/sqrt(s), accel VRW "
                f"{np.mean(self.noise.accel_vrw):.3g} m/s/sqrt(s)")
        self.report.info["noise_model"] = text
        # at the IMU time the model reached the stage (a prior's own time is on its static
        # test's clock)
        self.report.note(f"noise model taken: {text}", t_ns=self.last_imu_ns)

    def _release(self, everything: bool = False) -> NavOutput | None:
        """Fuse the held IMU samples that no GNSS fix can still precede.

        Inputs arrive on separate keys, so a fix may come after IMU samples later than it.
        When the GNSS sender states a watermark (a simulator, a file) IMU is held exactly
        until the GNSS stream is complete up to its time. Otherwise (a live receiver, a log
        file) IMU is held until a fix at or after its time has arrived (every fix before it
        is then applied before its row is made, whatever the order of arrival: a log read
        from a file and the same log over a live link give the same rows), or until it has
        waited ``gnss_wait_s`` of wall time since its arrival (no fix coming: an outage; 0:
        no wait, least latency, a late fix rolls the filter back but rows already out stay
        predictions). The timeout is in wall time, not sensor time, because a file source
        sends IMU and GNSS in bursts that each span many seconds of sensor time: a
        sensor-time rule would release a whole IMU burst before the GNSS burst of the same
        span arrives.
        """
        if not self._held:
            return None
        p, st = self.params, self.streams
        if (not everything and p.wait_for_model and st.wired("noise") and not self.models
                and not st.input_ended("noise")
                and self._held[-1][0][-1] - self._held[0][0][0] < MODEL_WAIT_NS):
            return None         # the first noise model is on its way: start with it
        t_all = np.concatenate([h[0] for h in self._held])
        arrived = np.concatenate([h[3] for h in self._held])
        # the held samples that have waited gnss_wait_s of wall time since they arrived
        waited = int(np.searchsorted(arrived, self.clock() - p.gnss_wait_s, side="right"))
        watermark = st.watermark("gnss") if st.wired("gnss") else 2 ** 63 - 1
        if everything:
            cut = len(t_all)
        elif watermark:
            cut = int(np.searchsorted(t_all, watermark, side="right"))
        else:
            limit = self._newest_fix_ns if self._newest_fix_ns is not None else -(1 << 62)
            cut = max(int(np.searchsorted(t_all, limit, side="right")), waited)
        if not everything and st.wired("mag") and not self.ekf.initialized \
                and not st.input_ended("mag"):
            # the alignment may need the field at the IMU's time, and on its own key it may
            # come after the IMU of its time (its first batch too): the IMU waits until the
            # field's sender says it is complete (its watermark: a file), else up to the
            # field's newest sample, at most MAG_WAIT_NS of sensor time (a live link); before
            # the first field sample, at most gnss_wait_s of wall time (a vehicle without one)
            mark = st.watermark("mag")
            if mark:
                cut = min(cut, int(np.searchsorted(t_all, mark, side="right")))
            elif self._newest_mag_ns is not None:
                upto = max(self._newest_mag_ns, int(t_all[-1]) - MAG_WAIT_NS)
                cut = min(cut, int(np.searchsorted(t_all, upto, side="right")))
            else:
                cut = min(cut, waited)
        if cut == 0:
            return None
        g = np.concatenate([h[1] for h in self._held])
        a = np.concatenate([h[2] for h in self._held])
        self._held = [(t_all[cut:], g[cut:], a[cut:], arrived[cut:])] if cut < len(t_all) else []
        return self._rows(self.ekf.process(t_all[:cut], g[:cut], a[:cut]))

    # -- output ---------------------------------------------------------------------------
    def _rows(self, sol: NavSolution) -> NavOutput | None:
        if not len(sol):
            return None
        self.full_rate = sol
        t = sol.t_ns
        if self._next_out is None:
            self._next_out = int(t[0])
        # one row at each multiple of the output period (the first sample at or after it)
        marks = np.arange(self._next_out, int(t[-1]) + 1, self.period_ns, dtype=np.int64)
        if not marks.size:
            return None
        idx = np.unique(np.searchsorted(t, marks))
        idx = idx[idx < len(t)]
        self._next_out = int(marks[-1]) + self.period_ns
        it, nis = self._new_innovations()
        rows = sol.take(idx)
        # the navigation and bias states only: the filter's extra states come and go with the
        # noise model
        rows.p_diag = rows.p_diag[:, :N_ERROR_STATES]
        rows.alt_datum = self.datum.datum or "ellipsoid"
        std = np.sqrt(np.maximum(rows.p_diag[:, :N_ERROR_STATES], 0.0))
        flags = self._outage_flags(rows.t_ns)
        flags[~np.isfinite(rows.lat_rad)] |= np.uint32(NavFlag.ALIGNING)
        return NavOutput(rows, std, flags, it, nis)

    def _new_innovations(self):
        """Innovation records since the last call (a late fix makes the filter replay, which
        re-issues records with the same index)."""
        new = []
        for rec in reversed(self.ekf.innovations):
            if rec["index"] < self._innov_seen:
                break
            new.append(rec)
        new.reverse()
        for rec in new:
            self._fixes[rec["index"]] = (int(rec["t_ns"]), rec["accepted"] is not False)
        if new:
            self._innov_seen = max(r["index"] for r in new) + 1
        self._fix_times = np.array(sorted(t for t, ok in self._fixes.values() if ok), dtype=np.int64)
        return (np.array([int(r["t_ns"]) for r in new], dtype=np.int64),
                np.array([float(r["nis"]) for r in new]))

    def _forget_fixes(self, before_ns: int) -> None:
        """Forget the fixes that no row still to come needs (rows come in time order): those
        older than ``before_ns`` except the newest accepted one, so the table of fixes stays
        bounded on a flight of any length. ``before_ns`` lies ``outage_s`` plus the filter's
        roll-back window behind the rows (a late fix re-issues records of that window)."""
        old = [(t, ok, k) for k, (t, ok) in self._fixes.items() if t < before_ns]
        if len(old) < 64:       # prune in steps, not on every batch
            return
        keep = max(((t, k) for t, ok, k in old if ok), default=None)
        for _, _, k in old:
            if keep is None or k != keep[1]:
                del self._fixes[k]
        self._fix_times = np.array(sorted(t for t, ok in self._fixes.values() if ok), dtype=np.int64)

    def _outage_flags(self, rows_ns) -> np.ndarray:
        if len(rows_ns):
            window_s = self.params.outage_s + 4 * max(self.ekf.config.max_delay_s, 1.0)
            self._forget_fixes(int(rows_ns[0]) - int(window_s * 1e9))
        ft = self._fix_times
        if not ft.size:
            return np.full(len(rows_ns), int(NavFlag.GNSS_OUTAGE), dtype=np.uint32)
        j = np.searchsorted(ft, rows_ns, side="right") - 1
        last = np.where(j >= 0, ft[np.maximum(j, 0)], -(1 << 62))
        late = (rows_ns - last) > self.params.outage_s * 1e9
        return late.astype(np.uint32) * np.uint32(NavFlag.GNSS_OUTAGE)

    def _alignment_status(self) -> None:
        """The alignment state to the status: ``info["alignment"]`` and the ``aligned``
        counter always, a note when aligned, and while not aligned a warning saying why, at
        most every ``ALIGN_WARN_NS`` of sensor time."""
        if self.report.counters["aligned"]:
            return
        text = self.ekf.align_status
        self.report.info["alignment"] = text
        if self.ekf.initialized:
            a = self.ekf.alignment
            self.report.counters["aligned"] = 1
            self.report.info["aligned_at_s"] = f"{a.t_ns / 1e9:.3f}"
            self.report.note(f"{text}: roll {math.degrees(a.roll):.1f}, pitch "
                             f"{math.degrees(a.pitch):.1f}, yaw {math.degrees(a.yaw):.1f} deg",
                             t_ns=a.t_ns)
            return
        t = self.last_imu_ns
        if self.ekf.stats["fixes_received"] and (self._warned_ns is None
                                                 or t - self._warned_ns >= ALIGN_WARN_NS):
            self._warned_ns = t
            self.report.warn(text, t_ns=t or None)

    def finish(self) -> NavOutput | None:
        """End of stream: fuse everything held; the filter's statistics to the report."""
        out = self._release(everything=True)
        self._alignment_status()
        for k, v in self.ekf.stats.items():
            self.report.counters[f"ekf_{k}"] = int(v)
        s = self.ekf.stats
        skipped = (s["fixes_skipped_fix_type"] + s["fixes_skipped_accuracy"] + s["fixes_skipped_nan"]
                   + s["fixes_skipped_too_late"])
        fixes = (f"fixes received {s['fixes_received']}, used {s['fixes_used']}, rejected by the "
                 f"gate {s['fixes_rejected_gate']}, skipped {skipped}")
        if not self.ekf.initialized:
            why = self.ekf.align_status if s["fixes_received"] else "not aligned: no GNSS fix"
            self.report.info["summary"] = (f"{why}; no navigation output ({s['imu_unaligned']} "
                                           f"IMU samples received, none fused); {fixes}")
            self.report.warn(self.report.info["summary"])
        else:
            self.report.info["summary"] = (f"{self.ekf.align_status}; {s['imu_samples'] - s['imu_unaligned']}"
                                           f" IMU samples fused after alignment at t="
                                           f"{self.report.info.get('aligned_at_s', '?')} s; {fixes}")
        return out


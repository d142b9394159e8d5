"""Loosely coupled GNSS/INS error-state Kalman filter (closed loop), 15 or 21 states and
optional Gauss-Markov states (bias-instability components, the receiver's correlated error).

Provides :class:`InitialSigma`, :class:`EkfConfig` and :class:`Ekf`, a streaming filter:

>>> ekf = Ekf(noise, initial=state)             # or align from GNSS, see EkfConfig.align
>>> ekf.add_gnss(fix)                           # whenever a fix arrives (late is fine)
>>> nav = ekf.process(t_ns, gyro, accel)        # every IMU batch -> NavSolution per sample

``noise`` is an :class:`imuflow.ins.imu_noise.ImuNoise`, ``state`` an
:class:`imuflow.ins.strapdown.InsState`, ``fix`` an
:class:`imuflow.ins.measurements.GnssMeasurement`.

The filter is assembled from

- :mod:`imuflow.ins.strapdown`: the mechanization of the nominal state;
- :mod:`imuflow.ins.error_model`: the error-state layout, its dynamics F and the
  closed-loop reset;
- :mod:`imuflow.ins.imu_noise`: the process noise of the IMU and the Gauss-Markov biases;
- :mod:`imuflow.ins.kalman`: the generic transition, propagation and gated Joseph update;
- :mod:`imuflow.ins.measurements`: the GNSS position and velocity models.

Process model: the transition matrix is ``I + F dt + (F dt)^2 / 2`` with the fast terms
(``C_b^n``, specific force) integrated sample by sample between covariance steps; covariance
steps run every ``cov_interval_s`` (0: every IMU sample), and always right before a
measurement. Discrete noise: ``(Phi Q Phi^T + Q) / 2`` with ``Q = G Qc G^T dt`` (trapezoid).

Extra states (after the 15 or 21, :mod:`imuflow.ins.error_model`): the receiver's
correlated position error (``EkfConfig.gnss_error_tau_s``, ``gnss_error_share``: 3 states, a
first-order Gauss-Markov process per N/E/D axis that takes that share of each fix's stated
variance, the rest staying white in R; Groves 2013, section 14.3.2; Brown and Hwang 2012,
section 8.3: a correlated measurement error augmented as states), then the further
components of the IMU's bias instability (``ImuNoise.gyro_bias_extra``,
``accel_bias_extra``: 3 states each). Their nominal values decay as Gauss-Markov means do.

Measurements: GNSS antenna position (and velocity where present), lever arm in the body
frame, applied at the fix's own time: IMU samples up to the fix time are integrated, the
prediction is moved to the fix time along the velocity, and a fix that arrives after later
IMU samples were processed rolls the filter back to a checkpoint and replays the buffered
IMU (``max_delay_s``). A chi-square gate on the innovation rejects outliers; all rejected
and skipped fixes and bad IMU samples are counted (:attr:`Ekf.stats`). Errors are fed back
into the mechanization after every update (closed loop) and the error state is reset.
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from . import alignment as _align
from .aligner import METHODS as ALIGN_METHODS
from .aligner import Aligned, Aligner
from .heading_bank import HeadingBank
from .earth import jit
from .error_model import (ACC_DT, ATT, GYRO_BIAS, KIND_GNSS, KIND_GYRO, N_ACC, N_STATES_BIAS,
                          N_STATES_SCALE, N_XT, POS, VEL, XT_AXIS, XT_KIND, XT_SIGMA, XT_TAU,
                          accumulate, body_to_nav_dcm, decay_extra, error_dynamics,
                          extra_dynamics, feed_back, feed_back_extra)
from .imu_noise import (ACCEL_GM_TAU, ACCEL_WHITE, GYRO_GM_TAU, GYRO_WHITE, ImuNoise,
                        bias_transition, extra_noise, extra_transition, process_noise)
from .kalman import correct, gate_threshold, propagate, transition_matrix
from .measurements import GnssMeasurement, gnss_position, gnss_velocity, imu_position
from .strapdown import InsState, NavSolution, _mech_step, check_imu_batch

__all__ = ["InitialSigma", "EkfConfig", "Ekf"]

log = logging.getLogger(__name__)
ATT_SLICE = slice(ATT, ATT + 3)


@dataclass
class InitialSigma:
    """Initial 1-sigma of the error state (None: from the noise model).

    Attributes
    ----------
    pos_m : float or (3,)
        N, E, D, m.
    vel_mps : float or (3,)
        m/s.
    att_rad : float or (3,)
        Attitude error about N, E, D, rad (the last is the heading uncertainty).
    gyro_bias, accel_bias : float or (3,) or None
        rad/s, m/s^2; None: ``ImuNoise.*_bias_total``.
    gyro_scale, accel_scale : float or (3,) or None
        Dimensionless; None: ``ImuNoise.*_scale_std``.
    """

    pos_m: object = 3.0
    vel_mps: object = 0.2
    att_rad: object = (0.01, 0.01, 0.05)
    gyro_bias: object = None
    accel_bias: object = None
    gyro_scale: object = None
    accel_scale: object = None


@dataclass
class EkfConfig:
    """Filter settings.

    Attributes
    ----------
    lever_arm_m : (3,)
        GNSS antenna position in the body frame (FRD) relative to the IMU, m.
    scale_factors : bool
        21 states (gyro and accel scale factors) instead of 15.
    input : {"rate", "increment"}
        IMU samples as rates (rad/s, m/s^2) or increments (rad, m/s).
    cov_interval_s : float
        Covariance propagation step, s (0: every IMU sample). Default 0.01 s.
    use_velocity : bool
        Use the GNSS velocity when a fix has one.
    gate_probability : float
        Chi-square gate: a fix whose normalised innovation exceeds the quantile of this
        probability is rejected (0 or 1 disables the gate).
    reset_after_rejections : int
        After this many consecutive gate rejections the position (and velocity) are reset
        to the GNSS fix (0: never).
    min_fix_type : int
        Fixes with a lower fix type are skipped (3 = 3D).
    pos_std_range_m, vel_std_range_mps : (float, float)
        Accepted 1-sigma accuracies; a fix outside is skipped as absurd.
    max_delay_s : float
        How late (behind the newest IMU sample) a fix may arrive and still be applied at
        its own time; older fixes are skipped and counted.
    checkpoint_interval_s : float
        Spacing of the roll-back checkpoints, s.
    max_imu_gap_s : float
        A larger interval between IMU samples is a gap: counted and warned about.
    on_imu_gap : {"propagate", "reset"}
        ``propagate``: integrate across the gap (the sample's rate held over it).
        ``reset``: do not integrate the gap; the covariance returns to its initial value
        and the next fix re-initialises position and velocity without gating.
    align : {"given", "auto", "gnss", "gnss_velocity", "static", "mag", "attitude"}
        How the filter starts when no initial state is given, at a GNSS fix (position from
        the fix, roll/pitch by levelling the recent IMU): ``gnss`` (heading ``heading_rad``),
        ``gnss_velocity`` (heading from the fix velocity once the horizontal speed exceeds
        ``align_min_speed_mps``), ``mag`` (magnetometer heading, :meth:`Ekf.add_mag`),
        ``static`` (levelling and gyrocompassing over ``align_window_s`` of static IMU,
        ``heading_rad`` when the gyros are too poor), ``attitude`` (the autopilot's,
        :meth:`Ekf.add_attitude`), ``in_flight`` (a bank of heading hypotheses until the
        fixes tell them apart, :mod:`imuflow.ins.heading_bank`), ``auto`` (the first the
        data allow, the bank last; see :mod:`imuflow.ins.aligner`).
    heading_rad : float or None
        Heading for ``gnss`` / fallback for ``static``.
    mag_heading_std_rad : float
        1-sigma of a magnetometer heading, rad.
    declination_rad : float or None
        Magnetic declination, rad; None: the World Magnetic Model's at the fix.
    align_window_s : float
        IMU averaging window for levelling / gyrocompassing, s.
    align_min_speed_mps : float
        Speed above which the GNSS course gives the heading, m/s.
    gnss_error_tau_s : float
        Correlation time of the receiver's position error, s: with ``gnss_error_share`` > 0
        the error is 3 Gauss-Markov states (N, E, D) taking that share of each fix's stated
        variance (0: a white receiver, no states).
    gnss_error_share : float
        Share (0 to 1) of a fix's stated position variance that is correlated; the rest is
        the white measurement noise R. The simulated receiver's default (white 1/1/2 m,
        Gauss-Markov 2/2/4 m, :mod:`imuflow.sim.gnss`) has 0.8.
    innovation_history : int
        Newest innovation records kept in :attr:`Ekf.innovations` (about 0.7 kB each): the
        default keeps a long offline run's whole history; a stage that reads them as they come
        keeps only the roll-back window and what it has not read, so its memory stays flat.
    """

    lever_arm_m: object = (0.0, 0.0, 0.0)
    scale_factors: bool = False
    input: str = "rate"
    cov_interval_s: float = 0.01
    use_velocity: bool = True
    gate_probability: float = 0.9999
    reset_after_rejections: int = 10
    min_fix_type: int = 3
    pos_std_range_m: tuple = (0.005, 100.0)
    vel_std_range_mps: tuple = (0.001, 10.0)
    max_delay_s: float = 2.0
    checkpoint_interval_s: float = 0.5
    max_imu_gap_s: float = 0.5
    on_imu_gap: str = "propagate"
    align: str = "given"
    heading_rad: object = None
    mag_heading_std_rad: float = math.radians(10.0)
    declination_rad: object = None
    align_window_s: float = 1.0
    align_min_speed_mps: float = 5.0
    gnss_error_tau_s: float = 0.0
    gnss_error_share: float = 0.0
    innovation_history: int = 100_000


# --------------------------------------------------------------------------------------
# numba kernels


@jit
def _cov_step(nav, acc, P, qpar, xtab, k0, xnom, corr, M, Phi, T1, T2, Q):
    """Propagate P over the accumulated interval; clears the accumulators.

    The first ``k0`` states are the navigation and sensor errors, then one per row of the
    extra-state table ``xtab``, whose nominal values ``xnom`` decay (with ``corr``).
    M, Phi, T1, T2, Q are (k, k) work arrays.
    """
    dt = acc[ACC_DT]
    if dt <= 0.0:
        return
    k = k0 + xtab.shape[0]
    error_dynamics(nav, acc, k0, qpar[GYRO_GM_TAU], qpar[ACCEL_GM_TAU], M)
    extra_dynamics(acc, xtab, k0, M)
    transition_matrix(M, Phi, T1, k)
    bias_transition(qpar, dt, Phi)
    extra_transition(xtab, dt, k0, Phi)
    process_noise(nav, qpar, dt, k, Q)
    extra_noise(xtab, dt, k0, Q)
    propagate(P, Phi, Q, M, T1, T2, k)  # M is free now: work array
    decay_extra(xtab, dt, xnom, corr)
    for i in range(N_ACC):
        acc[i] = 0.0


@jit
def _ekf_loop(t_ns, gyro, accel, i0, i1, nav, prev, tlast, wlast, corr, acc, P, qpar, xtab, k0,
              xnom, cov_dt, increment, out, out_pd, out_b, write, M, Phi, T1, T2, Q):
    work = np.empty(9)
    C = np.empty((3, 3))
    k = k0 + xtab.shape[0]
    for i in range(i0, i1):
        dt = (t_ns[i] - tlast[0]) * 1e-9
        if dt > 0.0:
            body_to_nav_dcm(nav, C)  # the fast terms of F take the attitude at the start
            _mech_step(nav, prev, corr, gyro[i, 0], gyro[i, 1], gyro[i, 2],
                       accel[i, 0], accel[i, 1], accel[i, 2], dt, increment, True, work)
            tlast[0] = t_ns[i]
            for j in range(3):
                wlast[j] = work[3 + j] / dt
            accumulate(acc, C, work, dt, k0 > N_STATES_BIAS)
            if acc[ACC_DT] >= cov_dt - 1e-9:  # slack: ten 1 ms steps may sum below 0.01 s
                _cov_step(nav, acc, P, qpar, xtab, k0, xnom, corr, M, Phi, T1, T2, Q)
        if write:
            for j in range(10):
                out[i, j] = nav[j]
            for j in range(k):
                out_pd[i, j] = P[j, j]
            for j in range(6):
                out_b[i, j] = corr[j]


# --------------------------------------------------------------------------------------


class _State:
    """Everything the filter integrates; copied whole for roll-back checkpoints."""

    __slots__ = ("nav", "prev", "tlast", "wlast", "corr", "acc", "P", "consecutive",
                 "reinit", "fix_index", "xnom", "gnss_ready")

    def copy(self):
        s = _State()
        for name in self.__slots__:
            v = getattr(self, name)
            setattr(s, name, v.copy() if isinstance(v, np.ndarray) else v)
        return s


def _vec3(v, name, positive=False):
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,)).astype(float)
    if positive and (not np.all(np.isfinite(a)) or np.any(a < 0)):
        raise ValueError(f"{name} must be >= 0 (a number or 3 numbers)")
    return a


def _per_fix(x, m, name):
    x = np.asarray(x, dtype=float)
    if x.ndim == 0:
        return np.full((m, 3), float(x))
    if x.shape == (m,):
        return np.repeat(x[:, None], 3, axis=1)
    if x.shape == (m, 3):
        return x
    if x.shape == (3,):
        return np.broadcast_to(x, (m, 3))
    raise ValueError(f"{name} must be a number, (m,), (3,) or (m, 3) values")


class Ekf:
    """Loosely coupled GNSS/INS error-state Kalman filter, closed loop (see module docstring).

    Parameters
    ----------
    noise : ImuNoise
        IMU noise model.
    initial : InsState, optional
        Initial state; without it the filter aligns itself as ``config.align`` says.
    sigma : InitialSigma, optional
        Initial uncertainty (defaults of :class:`InitialSigma`).
    config : EkfConfig, optional
    """

    def __init__(self, noise: ImuNoise, initial: InsState | None = None,
                 sigma: InitialSigma | None = None, config: EkfConfig | None = None):
        if not isinstance(noise, ImuNoise):
            raise ValueError("noise must be an ImuNoise")
        self.config = cfg = config if config is not None else EkfConfig()
        if cfg.input not in ("rate", "increment"):
            raise ValueError("config.input must be either 'rate' or 'increment'")
        if cfg.on_imu_gap not in ("propagate", "reset"):
            raise ValueError("config.on_imu_gap must be either 'propagate' or 'reset'")
        if cfg.align != "given" and cfg.align not in ALIGN_METHODS:
            raise ValueError(f"config.align must be one of 'given', {', '.join(map(repr, ALIGN_METHODS))}")
        if cfg.align == "gnss" and cfg.heading_rad is None:
            raise ValueError("config.align 'gnss' needs config.heading_rad")
        if not (cfg.cov_interval_s >= 0):
            raise ValueError("config.cov_interval_s must be >= 0")
        if not (cfg.gnss_error_tau_s >= 0 and 0 <= cfg.gnss_error_share < 1):
            raise ValueError("config.gnss_error_tau_s must be >= 0 and config.gnss_error_share "
                             "in [0, 1)")
        self.k0 = N_STATES_SCALE if cfg.scale_factors else N_STATES_BIAS
        self._gnss_states = cfg.gnss_error_tau_s > 0 and cfg.gnss_error_share > 0
        self._share = cfg.gnss_error_share if self._gnss_states else 0.0
        self.noise = noise
        self._qpar = noise.kernel_parameters()
        self._xtab = self._extra_table(noise)
        self.k = self.k0 + len(self._xtab)
        self._unseen = deque()     # (t_from_ns, gyro (3,), accel (3,), dt_s): set_unseen_motion
        self._unseen_t = np.empty(0, np.int64)    # their t_from_ns, for look-ups by time
        self._unseen_dt = np.empty(0)              # their dt_s
        self._unseen_q: dict = {}  # their kernel noise, by t_from_ns
        self.sigma = sigma if sigma is not None else InitialSigma()
        self._lever = _vec3(cfg.lever_arm_m, "config.lever_arm_m")
        self._gate = {m: gate_threshold(cfg.gate_probability, m) for m in range(1, 7)}
        self._work_arrays()
        self._s: _State | None = None
        self._pending = []  # heap of (t_ns, seq, fix)
        self._seq = 0
        self._applied = deque()  # (abs index, t_ns, seq, fix, outcome) since oldest checkpoint
        self._napplied = 0
        self._checkpoints = deque()  # (t_ns, _State)
        self._imu_buf = deque()  # (t, g, a) chunks since the oldest checkpoint
        sg = self.sigma
        self._aligner = Aligner(
            "gnss_velocity" if cfg.align == "given" else cfg.align, cfg.align_window_s,
            cfg.align_min_speed_mps, cfg.heading_rad, noise, cfg.input == "increment",
            sg.att_rad, cfg.mag_heading_std_rad, cfg.declination_rad)
        self.alignment = None  # the Aligned that started the filter
        self._bank: HeadingBank | None = None   # in-flight alignment under way
        self._t_seen = None  # newest accepted IMU time (also before alignment)
        self.events = deque(maxlen=1000)
        self.innovations = deque(maxlen=max(int(self.config.innovation_history), 1))
        self.stats = dict.fromkeys((
            "imu_samples", "imu_nan", "imu_time_backwards", "imu_gaps", "imu_unaligned",
            "fixes_received", "fixes_used", "fixes_rejected_gate", "fixes_skipped_fix_type",
            "fixes_skipped_accuracy", "fixes_skipped_nan", "fixes_skipped_too_late",
            "fixes_late_replayed", "fixes_used_for_alignment", "fixes_before_alignment",
            "imu_time_repeated", "resets_from_gnss",
            "resets_imu_gap"), 0)
        if initial is not None:
            self.initialize(initial)
        elif cfg.align == "given":
            raise ValueError("give an initial InsState or set config.align to 'gnss', "
                             "'gnss_velocity' or 'static'")

    # ---------------------------------------------------------------- state

    @property
    def initialized(self) -> bool:
        return self._s is not None

    @property
    def gnss_error_state(self) -> int | None:
        """Index of the first receiver-error state (N, E, D follow), None without them."""
        return self.k0 if self._gnss_states else None

    def _extra_table(self, noise: ImuNoise) -> np.ndarray:
        """The extra-state table: the receiver's error (sigma set per fix), then the IMU's
        further bias components."""
        rows = [noise.extra_states()]
        if self._gnss_states:
            g = np.zeros((3, N_XT))
            g[:, XT_KIND], g[:, XT_AXIS], g[:, XT_TAU] = KIND_GNSS, np.arange(3), \
                self.config.gnss_error_tau_s
            old = getattr(self, "_xtab", None)
            if old is not None and len(old) >= 3:
                g[:, XT_SIGMA] = old[:3, XT_SIGMA]
            rows.insert(0, g)
        return np.ascontiguousarray(np.concatenate(rows))

    def _work_arrays(self):
        k = self.k
        self._M, self._Phi = np.zeros((k, k)), np.zeros((k, k))
        self._T1, self._T2, self._Q = np.zeros((k, k)), np.zeros((k, k)), np.zeros((k, k))

    def initialize(self, state: InsState, sigma: InitialSigma | None = None):
        """(Re)start the filter from ``state`` with initial uncertainty ``sigma``."""
        if not isinstance(state, InsState):
            raise ValueError("state must be an InsState")
        if sigma is not None:
            self.sigma = sigma
        s = _State()
        s.nav = state.as_vector()
        s.prev = np.zeros(7)
        s.tlast = np.array([state.t_ns], dtype=np.int64)
        s.wlast = np.zeros(3)
        s.corr = np.zeros(12)
        s.acc = np.zeros(N_ACC)
        s.P = self._initial_p()
        s.consecutive = 0
        s.reinit = False
        s.fix_index = self._napplied
        s.xnom = np.zeros(len(self._xtab))
        s.gnss_ready = False
        self._s = s
        self._t_seen = state.t_ns if self._t_seen is None else max(self._t_seen, state.t_ns)
        self._checkpoints.clear()
        self._imu_buf.clear()
        self._checkpoint()

    def _initial_p(self):
        sg, nz = self.sigma, self.noise.arrays()
        d = np.concatenate([
            _vec3(sg.pos_m, "sigma.pos_m", True), _vec3(sg.vel_mps, "sigma.vel_mps", True),
            _vec3(sg.att_rad, "sigma.att_rad", True),
            nz["gyro_bias_total"] if sg.gyro_bias is None else _vec3(sg.gyro_bias, "", True),
            nz["accel_bias_total"] if sg.accel_bias is None else _vec3(sg.accel_bias, "", True),
        ])
        if self.k0 == N_STATES_SCALE:
            gs = nz["gyro_scale_std"] if sg.gyro_scale is None else _vec3(sg.gyro_scale, "", True)
            as_ = nz["accel_scale_std"] if sg.accel_scale is None else \
                _vec3(sg.accel_scale, "", True)
            d = np.concatenate([d, gs, as_])
        # extra states: their stationary sigma (the receiver's: the share of the position's
        # until the first fix states its accuracy)
        x = self._xtab[:, XT_SIGMA].copy()
        if self._gnss_states:
            x[:3] = math.sqrt(self._share) * _vec3(sg.pos_m, "sigma.pos_m", True)
        d = np.concatenate([d, x])
        # a zero sigma would make the state unobservable in a bad way; keep it tiny instead
        return np.diag(np.maximum(d, 1e-12) ** 2)

    def set_noise(self, noise: ImuNoise):
        """Replace the noise model (e.g. a new Allan identification); applies from now on.

        A model with another number of bias components changes the number of states
        (:attr:`k`, and the width of the solutions' ``p_diag``): the state and the roll-back
        checkpoints keep the states both models have, the new ones start at their stationary
        variance."""
        if not isinstance(noise, ImuNoise):
            raise ValueError("noise must be an ImuNoise")
        self.noise = noise
        self._qpar = noise.kernel_parameters()
        self._unseen_q.clear()
        old = self._xtab
        self._xtab = self._extra_table(noise)
        if len(self._xtab) != len(old):
            self._relayout(old)

    def _relayout(self, old):
        """A noise model with another number of bias components: the state and every
        checkpoint get the new extra states (the components kept where the tables agree,
        new ones at their stationary variance, uncorrelated)."""
        self.k = self.k0 + len(self._xtab)
        self._work_arrays()
        n_keep = 0   # leading extra rows (receiver error, same components) that carry over
        while (n_keep < min(len(old), len(self._xtab))
               and np.array_equal(old[n_keep, [XT_KIND, XT_AXIS, XT_TAU]],
                                  self._xtab[n_keep, [XT_KIND, XT_AXIS, XT_TAU]])):
            n_keep += 1
        keep = self.k0 + n_keep
        states = ([self._s] if self._s is not None else []) + [c[1] for c in self._checkpoints]
        for st in states:
            P = np.diag(np.maximum(np.concatenate([np.zeros(self.k0),
                                                   self._xtab[:, XT_SIGMA]]), 1e-12) ** 2)
            P[:keep, :keep] = st.P[:keep, :keep]
            # a dropped component's nominal value stays in its sensor's correction (part of
            # the bias estimate), no longer decaying
            xnom = np.zeros(len(self._xtab))
            xnom[:n_keep] = st.xnom[:n_keep]
            st.P, st.xnom = P, xnom

    def set_unseen_motion(self, t_from_ns, gyro, accel, dt_s):
        """An IMU stream of snapshots (:mod:`imuflow.ins.snapshot`): from the samples after
        sensor time ``t_from_ns`` on, the white-noise densities of the motion between
        samples, ``gyro`` rad/sqrt(s) and ``accel`` m/s/sqrt(s) (3,), at the nominal interval
        ``dt_s``, are added to the noise model's. An interval ``T`` longer than 1.5 ``dt_s``
        (a telemetry dropout) takes them times ``T / dt_s``: the unseen motion's variance
        grows as ``T^3``. Kept by sample time, so a roll-back replays each sample with the
        noise it had, whatever the order in which IMU and fixes arrived."""
        g = np.asarray(gyro, float) * np.ones(3)
        a = np.asarray(accel, float) * np.ones(3)
        self._unseen.append((int(t_from_ns), g, a, float(dt_s)))
        self._unseen_q.clear()
        horizon = (self._t_seen or 0) - int(4 * max(self.config.max_delay_s, 1.0) * 1e9)
        while len(self._unseen) > 2 and self._unseen[1][0] < horizon:
            self._unseen.popleft()
        self._unseen_t = np.array([u[0] for u in self._unseen], dtype=np.int64)
        self._unseen_dt = np.array([u[3] for u in self._unseen])
        if self._bank is not None:
            for f in self._bank.filters:
                f.set_unseen_motion(t_from_ns, gyro, accel, dt_s)

    @property
    def state(self) -> InsState:
        """Current navigation state (raises before alignment)."""
        self._need_init()
        return InsState.from_vector(int(self._s.tlast[0]), self._s.nav)

    @property
    def covariance(self) -> np.ndarray:
        """Current error-state covariance (k, k), propagated to the current time."""
        self._need_init()
        self._flush()
        return self._s.P.copy()

    @property
    def gyro_bias(self) -> np.ndarray:
        """Estimated gyro bias, rad/s (3,)."""
        self._need_init()
        return self._s.corr[0:3].copy()

    @property
    def accel_bias(self) -> np.ndarray:
        """Estimated accelerometer bias, m/s^2 (3,)."""
        self._need_init()
        return self._s.corr[3:6].copy()

    @property
    def scale_factors(self) -> np.ndarray:
        """Estimated gyro (0:3) and accel (3:6) scale-factor errors (dimensionless)."""
        self._need_init()
        return self._s.corr[6:12].copy()

    def _need_init(self):
        if self._s is None:
            raise ValueError("the filter is not aligned yet (no initial state)")

    def _event(self, t_ns, kind, msg, replay=False):
        if replay:
            return
        self.events.append((int(t_ns) if t_ns is not None else None, kind, msg))
        log.warning("%s: %s", kind, msg)

    # ---------------------------------------------------------------- GNSS

    def add_gnss(self, fix: GnssMeasurement) -> str:
        """Hand a GNSS fix to the filter.

        The fix is checked (fix type, accuracy, NaN), then queued until the IMU reaches its
        time; a fix older than the newest IMU sample is applied at its own time by rolling
        back to a checkpoint and replaying the buffered IMU.

        Returns
        -------
        str
            ``"queued"``, ``"applied"`` (its time is the newest IMU sample's), ``"replayed"``
            (late: applied at its time by roll-back), ``"aligned"`` or the reason it was skipped
            (``"skipped_nan"``, ``"skipped_fix_type"``, ``"skipped_accuracy"``,
            ``"skipped_too_late"``, ``"skipped_unaligned"``). A gate rejection is decided
            when the fix is applied and shows in :attr:`stats` and :attr:`innovations`.
        """
        if not isinstance(fix, GnssMeasurement):
            raise ValueError("fix must be a GnssMeasurement")
        cfg = self.config
        self.stats["fixes_received"] += 1
        pos = np.array([fix.lat_rad, fix.lon_rad, fix.alt_m], dtype=float)
        pstd = np.broadcast_to(np.asarray(fix.pos_std_m, dtype=float), (3,))
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(pstd))):
            self.stats["fixes_skipped_nan"] += 1
            return "skipped_nan"
        if int(fix.fix_type) < cfg.min_fix_type:
            self.stats["fixes_skipped_fix_type"] += 1
            return "skipped_fix_type"
        lo, hi = cfg.pos_std_range_m
        if np.any(pstd < lo) or np.any(pstd > hi) or abs(fix.lat_rad) >= math.pi / 2:
            self.stats["fixes_skipped_accuracy"] += 1
            return "skipped_accuracy"
        vel, vstd = None, None
        if fix.vel_ned is not None and cfg.use_velocity:
            vel = np.broadcast_to(np.asarray(fix.vel_ned, dtype=float), (3,)).copy()
            vstd = np.broadcast_to(np.asarray(
                0.1 if fix.vel_std_mps is None else fix.vel_std_mps, dtype=float), (3,)).copy()
            vlo, vhi = cfg.vel_std_range_mps
            # a component without a value or a usable accuracy is not measured (GPS_RAW_INT
            # gives no vertical velocity); the others are
            bad = ~(np.isfinite(vel) & np.isfinite(vstd) & (vstd >= vlo) & (vstd <= vhi))
            vel[bad] = vstd[bad] = np.nan
            if bad.all():
                vel, vstd = None, None  # position still usable
        clean = GnssMeasurement(int(fix.t_ns), float(fix.lat_rad), float(fix.lon_rad),
                                float(fix.alt_m), pstd.copy(), vel, vstd, int(fix.fix_type))
        self._seq += 1
        item = (clean.t_ns, self._seq, clean)
        if self._s is None:
            if self._t_seen is not None and clean.t_ns <= self._t_seen:
                if self._try_align(clean):
                    return "aligned"
                self.stats["fixes_before_alignment"] += 1
                return "skipped_unaligned"
            heapq.heappush(self._pending, item)
            return "queued"
        if clean.t_ns > self._s.tlast[0]:
            heapq.heappush(self._pending, item)
            return "queued"
        if clean.t_ns == self._s.tlast[0]:  # due now: the IMU is exactly at the fix time
            heapq.heappush(self._pending, item)
            while self._pending and self._pending[0][0] <= self._s.tlast[0]:
                _, seq, fx = heapq.heappop(self._pending)
                self._apply_fix(fx, seq)
            return "applied"
        return self._late_fix(item)

    def add_gnss_batch(self, t_ns, lat_rad, lon_rad, alt_m, pos_std_m=3.0, vel_ned=None,
                       vel_std_mps=None, fix_type=None):
        """Hand many fixes at once (arrays of length m; std and fix_type may be scalars).

        Returns the list of outcomes of :meth:`add_gnss`.
        """
        t = np.asarray(t_ns)
        if t.ndim != 1 or not np.issubdtype(t.dtype, np.integer):
            raise ValueError("t_ns must be a 1-D integer array of ns")
        m = t.size
        lat = np.asarray(lat_rad, float).reshape(m)
        lon = np.asarray(lon_rad, float).reshape(m)
        alt = np.asarray(alt_m, float).reshape(m)
        ps = _per_fix(pos_std_m, m, "pos_std_m")
        v = None if vel_ned is None else np.asarray(vel_ned, float).reshape(m, 3)
        vs = None if vel_std_mps is None else _per_fix(vel_std_mps, m, "vel_std_mps")
        ft = np.full(m, 3) if fix_type is None else np.broadcast_to(np.asarray(fix_type), (m,))
        return [self.add_gnss(GnssMeasurement(int(t[i]), lat[i], lon[i], alt[i], ps[i],
                                              None if v is None else v[i],
                                              None if vs is None else vs[i], int(ft[i])))
                for i in range(m)]

    def _late_fix(self, item):
        t_f = item[0]
        cp = None
        for tc, st in reversed(self._checkpoints):
            if tc <= t_f:
                cp = (tc, st)
                break
        if cp is None:
            self.stats["fixes_skipped_too_late"] += 1
            return "skipped_too_late"
        tc, st = cp
        while self._checkpoints and self._checkpoints[-1][0] > tc:
            self._checkpoints.pop()
        # fixes applied after the checkpoint go back into the queue and are re-applied
        while self._applied and self._applied[-1][0] >= st.fix_index:
            _, tt, seq, fx, outcome = self._applied.pop()
            self._uncount(outcome)
            heapq.heappush(self._pending, (tt, seq, fx))
        self._napplied = st.fix_index
        while self.innovations and self.innovations[-1]["index"] >= st.fix_index:
            self.innovations.pop()
        heapq.heappush(self._pending, item)
        self._s = st.copy()
        parts = [c for c in self._imu_buf if c[0][-1] > tc]
        self.stats["fixes_late_replayed"] += 1
        if parts:
            t = np.concatenate([c[0] for c in parts])
            g = np.concatenate([c[1] for c in parts])
            a = np.concatenate([c[2] for c in parts])
            keep = t > tc
            self._run(t[keep], g[keep], a[keep], None, replay=True)
        return "replayed"

    def _uncount(self, outcome):
        key = {"used": "fixes_used", "rejected_gate": "fixes_rejected_gate",
               "reset": "resets_from_gnss"}.get(outcome)
        if key:
            self.stats[key] -= 1
            if outcome == "reset":
                self.stats["fixes_used"] -= 1

    # ---------------------------------------------------------------- IMU

    def process(self, t_ns, gyro, accel) -> NavSolution:
        """Run a batch of IMU samples through the filter.

        Parameters
        ----------
        t_ns : int array (n,)
            Sample times, ns.
        gyro, accel : array (n, 3)
            rad/s and m/s^2 (or rad and m/s with ``config.input="increment"``), FRD.

        Returns
        -------
        NavSolution
            The state after each sample with ``gyro_bias``, ``accel_bias`` and ``p_diag``
            filled. Rows of skipped samples (NaN, time not increasing) and rows before
            alignment are NaN.
        """
        t, g, a = check_imu_batch(t_ns, gyro, accel)
        n = t.size
        out = np.full((n, 10), np.nan)
        out_pd = np.full((n, self.k), np.nan)
        out_b = np.full((n, 6), np.nan)
        if n == 0:
            return self._solution(t, out, out_pd, out_b)
        finite = np.isfinite(g).all(axis=1) & np.isfinite(a).all(axis=1)
        base = np.iinfo(np.int64).min if self._t_seen is None else self._t_seen
        run_max = np.maximum.accumulate(np.concatenate([[base], t[:-1]]))
        ok = finite & (t > run_max)
        # a NaN sample must not hide a later backwards time: recompute over finite samples
        if not np.all(finite):
            tf = np.where(finite, t, np.iinfo(np.int64).min)
            run_max = np.maximum.accumulate(np.concatenate([[base], tf[:-1]]))
            ok = finite & (t > run_max)
        nbad_nan = int(np.count_nonzero(~finite))
        repeated = finite & ~ok & (t == run_max)
        nrep = int(np.count_nonzero(repeated))
        self.stats["imu_time_repeated"] += nrep
        nbad_time = int(np.count_nonzero(finite & ~ok)) - nrep
        self.stats["imu_nan"] += nbad_nan
        self.stats["imu_time_backwards"] += nbad_time
        if nbad_nan:
            self._event(t[~finite][0], "imu_nan", f"{nbad_nan} IMU sample(s) with NaN skipped")
        if nbad_time:
            self._event(t[finite & ~ok & ~repeated][0], "imu_time_backwards",
                        f"{nbad_time} IMU sample(s) with non-increasing time skipped")
        idx = np.flatnonzero(ok)
        if idx.size:
            tv, gv, av = t[idx], g[idx], a[idx]
            self.stats["imu_samples"] += idx.size
            o = np.full((idx.size, 10), np.nan)
            opd = np.full((idx.size, self.k), np.nan)
            ob = np.full((idx.size, 6), np.nan)
            self._run(tv, gv, av, (o, opd, ob))
            out[idx], out_pd[idx], out_b[idx] = o, opd, ob
        return self._solution(t, out, out_pd, out_b)

    def _solution(self, t, out, out_pd, out_b):
        return NavSolution.from_packed(t, out, gyro_bias=out_b[:, :3].copy(),
                                       accel_bias=out_b[:, 3:].copy(), p_diag=out_pd)

    def run(self, t_ns, gyro, accel, fixes=()) -> NavSolution:
        """Offline convenience: queue ``fixes`` (GnssMeasurement iterable), then process the
        IMU."""
        for f in fixes:
            self.add_gnss(f)
        return self.process(t_ns, gyro, accel)

    def _run(self, t, g, a, outs, replay=False):
        """Integrate accepted samples, applying queued fixes at their times."""
        cfg = self.config
        m = t.size
        if self._s is not None and not replay:
            self._imu_buf.append((t, g, a))
        gap_ns = int(cfg.max_imu_gap_s * 1e9)
        # a snapshot stream's dropout shorter than a gap still takes a step of its own: longer
        # than 1.5 intervals of the unseen motion in effect at the sample (by sample time, so
        # that the steps do not depend on how the stream was cut into batches)
        split = self._split_ns(t, gap_ns)
        cp_ns = max(int(cfg.checkpoint_interval_s * 1e9), 1)
        gaps = np.flatnonzero(np.diff(t) > split[1:]) + 1  # sample indices that end a gap
        i = 0
        while i < m:
            if self._s is None:
                j = m
                if self._pending:
                    j = max(int(np.searchsorted(t, self._pending[0][0], side="right")), i)
                if j > i:
                    self._aligner.add_imu(t[i:j], g[i:j], a[i:j])
                    if self._bank is not None and not replay:
                        self._bank.process(t[i:j], g[i:j], a[i:j])
                    self._t_seen = int(t[j - 1])
                    self.stats["imu_unaligned"] += j - i
                i = j
                if self._pending and (i < m or self._pending[0][0] <= self._t_seen):
                    _, _, fx = heapq.heappop(self._pending)
                    if not self._try_align(fx):
                        self.stats["fixes_before_alignment"] += 1
                    elif i < m and not replay:
                        self._imu_buf.append((t[i:], g[i:], a[i:]))
                continue
            s = self._s
            j = m
            if self._pending:
                j = max(int(np.searchsorted(t, self._pending[0][0], side="right")), i)
            # a gap ends the stretch before the gap sample; the interval is between IMU
            # samples (the state may be at a fix inside it), and the fixes within it are
            # applied first (below), whatever batch the gap sample came in
            prev_t = self._prev_imu_ns(int(t[0]), int(s.tlast[0])) if i == 0 else t[i - 1]
            if t[i] - prev_t > gap_ns and not (self._pending and self._pending[0][0] < t[i]):
                self._gap(t, g, a, i, outs, replay)
                i += 1
                continue
            if t[i] - prev_t > split[i] and not (self._pending and self._pending[0][0] < t[i]):
                # a snapshot stream's dropout, in a step of its own once the fixes within
                # it are applied (below)
                self._kernel(t, g, a, i, i + 1, outs)
                i += 1
                continue
            ng = int(np.searchsorted(gaps, i, side="right"))
            if ng < gaps.size and gaps[ng] < j:
                j = int(gaps[ng])
            # checkpoint spacing
            last_cp = self._checkpoints[-1][0] if self._checkpoints else s.tlast[0]
            jc = int(np.searchsorted(t, last_cp + cp_ns, side="left")) + 1
            j = min(j, max(jc, i + 1)) if j > i else j
            if j > i:
                self._kernel(t, g, a, i, j, outs)
                i = j
                self._t_seen = int(t[i - 1]) if self._t_seen is None else max(self._t_seen,
                                                                               int(t[i - 1]))
            due = self._pending and (self._pending[0][0] <= s.tlast[0] or
                                     (i < m and self._pending[0][0] < t[i]))
            applied = False
            while due:
                _, seq, fx = heapq.heappop(self._pending)
                self._apply_fix(fx, seq)
                applied = applied or fx.t_ns == s.tlast[0]
                s = self._s
                due = self._pending and (self._pending[0][0] <= s.tlast[0] or
                                         (i < m and self._pending[0][0] < t[i]))
            if applied and outs is not None and i > 0 and t[i - 1] == s.tlast[0]:
                # the row at a fix's own time shows the corrected state
                o, opd, ob = outs
                o[i - 1] = s.nav
                opd[i - 1] = np.diag(s.P)
                ob[i - 1] = s.corr[:6]
            if self._s is not None and (not self._checkpoints or
                                        self._s.tlast[0] - self._checkpoints[-1][0] >= cp_ns):
                self._checkpoint()
        if self._s is not None and m and (not self._checkpoints or
                                          self._checkpoints[-1][0] < self._s.tlast[0]):
            self._checkpoint()

    def _unseen_entry(self, t_ns) -> int:
        """Index of the :meth:`set_unseen_motion` entry in effect for a sample at ``t_ns``
        (after its ``t_from``), -1 before the first."""
        return int(np.searchsorted(self._unseen_t, t_ns, side="left")) - 1

    def _split_ns(self, t, gap_ns: int) -> np.ndarray:
        """Per sample: the interval before it above which it is a dropout of its own, ns."""
        if not self._unseen:
            return np.full(t.size, gap_ns, dtype=np.int64)
        e = np.searchsorted(self._unseen_t, t, side="left") - 1
        dt = self._unseen_dt[np.maximum(e, 0)]
        return np.where(e >= 0, np.minimum(gap_ns, (1.5e9 * dt).astype(np.int64)), gap_ns)

    def _buffered(self, t_ns: int, at: bool):
        """The buffered IMU sample before ``t_ns`` (``at``: at or before it) as ``(chunk,
        index)`` of :attr:`_imu_buf`, None if the buffer does not reach back to it."""
        side = "right" if at else "left"
        for chunk in reversed(self._imu_buf):
            if chunk[0][0] <= t_ns if at else chunk[0][0] < t_ns:
                return chunk, int(np.searchsorted(chunk[0], t_ns, side=side)) - 1
        return None

    def _prev_imu_ns(self, t_ns: int, default: int) -> int:
        """Time of the buffered IMU sample before ``t_ns`` (``default`` if none), ns."""
        b = self._buffered(t_ns, at=False)
        return default if b is None else int(b[0][0][b[1]])

    def _held_sample(self, t_ns):
        """The IMU sample at or before ``t_ns`` in the buffer (gyro (1, 3), accel (1, 3)),
        None if the buffer does not reach back to it."""
        b = self._buffered(t_ns, at=True)
        if b is None:
            return None
        (_, gb, ab), k = b
        return gb[k:k + 1], ab[k:k + 1]

    def _kernel(self, t, g, a, i, j, outs):
        if not self._unseen:
            self._kernel_q(t, g, a, i, j, outs, self._qpar)
            return
        # a snapshot stream: each stretch with the unseen motion of its time
        ut = self._unseen_t
        k = i
        while k < j:
            e = self._unseen_entry(t[k])
            end = j if e + 1 >= len(ut) else \
                min(j, max(int(np.searchsorted(t, ut[e + 1], side="right")), k + 1))
            q = self._qpar if e < 0 else self._unseen_qpar(e)
            if end == k + 1 and e >= 0:
                q = self._dropout_qpar((int(t[k]) - int(self._s.tlast[0])) * 1e-9, e, q)
            self._kernel_q(t, g, a, k, end, outs, q)
            k = end

    def _unseen_qpar(self, e):
        t_from, gyro, accel, _ = self._unseen[e]
        q = self._unseen_q.get(t_from)
        if q is None:
            q = self._qpar.copy()
            q[GYRO_WHITE] = np.hypot(q[GYRO_WHITE], gyro)
            q[ACCEL_WHITE] = np.hypot(q[ACCEL_WHITE], accel)
            self._unseen_q[t_from] = q
        return q

    def _kernel_q(self, t, g, a, i, j, outs, qpar):
        s = self._s
        if outs is None:
            o = opd = ob = np.empty((1, 1))
            write = False
        else:
            o, opd, ob = outs
            write = True
        _ekf_loop(t, g, a, i, j, s.nav, s.prev, s.tlast, s.wlast, s.corr, s.acc, s.P,
                  qpar, self._xtab, self.k0, s.xnom, float(self.config.cov_interval_s),
                  self.config.input == "increment", o, opd, ob, write,
                  self._M, self._Phi, self._T1, self._T2, self._Q)

    def _dropout_qpar(self, interval_s, e, qpar):
        """The kernel noise ``qpar`` of one interval of a snapshot stream, with a dropout's
        further unseen motion (:meth:`set_unseen_motion` entry ``e``)."""
        _, gyro, accel, dt = self._unseen[e]
        scale2 = (interval_s / dt) ** 2 - 1.0
        if scale2 <= 1.25:          # not longer than 1.5 nominal intervals
            return qpar
        q = qpar.copy()
        q[GYRO_WHITE] = np.sqrt(q[GYRO_WHITE] ** 2 + scale2 * gyro ** 2)
        q[ACCEL_WHITE] = np.sqrt(q[ACCEL_WHITE] ** 2 + scale2 * accel ** 2)
        return q

    def _gap(self, t, g, a, i, outs, replay):
        s = self._s
        prev_t = int(s.tlast[0])
        gap = (int(t[i]) - prev_t) * 1e-9
        if not replay:
            self.stats["imu_gaps"] += 1
        if self.config.on_imu_gap == "propagate":
            self._event(t[i], "imu_gap", f"IMU gap of {gap:.3f} s: integrated across it", replay)
            self._kernel(t, g, a, i, i + 1, outs)
        else:
            self._event(t[i], "imu_gap", f"IMU gap of {gap:.3f} s: covariance reset, waiting "
                        "for a GNSS fix to re-initialise position and velocity", replay)
            if not replay:
                self.stats["resets_imu_gap"] += 1
            s.acc[:] = 0.0
            s.prev[:] = 0.0
            s.tlast[0] = t[i]
            # navigation uncertainty back to its initial value; sensor-error estimates and
            # their covariance survive the gap
            keep = s.P[GYRO_BIAS:, GYRO_BIAS:].copy()
            s.P = self._initial_p()
            s.P[GYRO_BIAS:, GYRO_BIAS:] = keep
            s.reinit = True
            if outs is not None:
                o, opd, ob = outs
                o[i] = s.nav
                opd[i] = np.diag(s.P)
                ob[i] = s.corr[:6]

    def _flush(self):
        s = self._s
        if s.acc[ACC_DT] > 0.0:
            _cov_step(s.nav, s.acc, s.P, self._qpar, self._xtab, self.k0, s.xnom, s.corr,
                      self._M, self._Phi, self._T1, self._T2, self._Q)

    def _checkpoint(self):
        s = self._s
        self._checkpoints.append((int(s.tlast[0]), s.copy()))
        horizon = int(s.tlast[0]) - int(self.config.max_delay_s * 1e9)
        # keep the newest checkpoint at or before the horizon, drop older ones
        while len(self._checkpoints) > 1 and self._checkpoints[1][0] <= horizon:
            self._checkpoints.popleft()
        oldest = self._checkpoints[0][0]
        while self._imu_buf and self._imu_buf[0][0][-1] <= oldest:
            self._imu_buf.popleft()
        first = self._checkpoints[0][1].fix_index
        while self._applied and self._applied[0][0] < first:
            self._applied.popleft()

    # ---------------------------------------------------------------- updates

    def _log_applied(self, fix, seq, outcome, record):
        record["index"] = self._napplied
        self.innovations.append(record)
        self._applied.append((self._napplied, fix.t_ns, seq, fix, outcome))
        self._napplied += 1
        self._s.fix_index = self._napplied

    def _apply_fix(self, fix: GnssMeasurement, seq: int):
        s = self._s
        cfg = self.config
        e = self._unseen_entry(fix.t_ns) if self._unseen else -1
        held = self._held_sample(int(s.tlast[0])) if e >= 0 and cfg.input == "rate" else None
        if held is not None and (fix.t_ns - int(s.tlast[0])) * 1e-9 > 1.5 * self._unseen[e][3]:
            # a fix inside a dropout of a snapshot stream: integrate up to it, the last
            # sample (the one at the state's time, not the newest buffered) held, so that
            # the covariance has grown by the motion not seen
            self._kernel(np.array([fix.t_ns], np.int64), held[0], held[1], 0, 1, None)
        self._flush()
        C = np.empty((3, 3))
        body_to_nav_dcm(s.nav, C)
        dt = (fix.t_ns - int(s.tlast[0])) * 1e-9
        k = self.k
        y, H, r = gnss_position(fix, s.nav, C, self._lever, dt, k, self.gnss_error_state,
                                s.xnom[:3] if self._gnss_states else None)
        if self._gnss_states:
            self._receiver_error_sigma(fix)
            r = (1.0 - self._share) * r
        if fix.vel_ned is not None:
            yv, Hv, rv = gnss_velocity(fix, s.nav, C, self._lever, s.wlast, k)
            gyro = np.flatnonzero(self._xtab[:, XT_KIND] == KIND_GYRO)
            # the lever arm's rate sees every component of the gyro bias
            Hv[:, self.k0 + gyro] = Hv[:, GYRO_BIAS + self._xtab[gyro, XT_AXIS].astype(int)]
            y, H, r = np.concatenate([y, yv]), np.vstack([H, Hv]), np.concatenate([r, rv])
        mdim = y.size
        x = np.zeros(k)
        sd = np.empty(mdim)
        gate = np.inf if s.reinit else self._gate[mdim]
        d2 = correct(s.P, H, y, r, gate, x, sd) if not s.reinit else 0.0
        record = {"t_ns": fix.t_ns, "innovation": y, "std": sd, "nis": d2, "dof": mdim,
                  "accepted": True}
        if s.reinit:
            self._reset_to_fix(fix, "re-initialisation after an IMU gap")
            record["accepted"] = "reset"
            self._log_applied(fix, seq, "reset", record)
            return
        if d2 > gate:
            s.consecutive += 1
            record["accepted"] = False
            if cfg.reset_after_rejections and s.consecutive >= cfg.reset_after_rejections:
                self._reset_to_fix(fix, f"{s.consecutive} consecutive fixes rejected by the gate")
                record["accepted"] = "reset"
                self._log_applied(fix, seq, "reset", record)
                return
            self.stats["fixes_rejected_gate"] += 1
            self._log_applied(fix, seq, "rejected_gate", record)
            return
        s.consecutive = 0
        feed_back(s.nav, s.corr, x, self.k0)
        feed_back_extra(self._xtab, s.xnom, s.corr, x, self.k0)
        self.stats["fixes_used"] += 1
        self._log_applied(fix, seq, "used", record)

    def _receiver_error_sigma(self, fix, aligned_here=False):
        """The receiver-error states take ``gnss_error_share`` of the fix's stated variance
        as their stationary variance; at the first fix their covariance starts there
        (``aligned_here``: the position was just taken from this fix, so its error is this
        receiver error plus white noise: they are correlated)."""
        s = self._s
        var = self._share * np.square(np.broadcast_to(np.asarray(fix.pos_std_m, float), (3,)))
        self._xtab[:3, XT_SIGMA] = np.sqrt(var)
        if s.gnss_ready:
            return
        g = slice(self.k0, self.k0 + 3)
        s.P[g, :] = 0.0
        s.P[:, g] = 0.0
        s.P[g, g] = np.diag(np.maximum(var, 1e-24))
        if aligned_here:
            s.P[POS:POS + 3, g] = s.P[g, POS:POS + 3] = np.diag(var)
        s.gnss_ready = True

    def _reset_to_fix(self, fix, why):
        s = self._s
        st = _align.state_from_fix(fix, 0.0, 0.0, 0.0, t_ns=int(s.tlast[0]))
        # position of the IMU: antenna minus the lever arm
        C = np.empty((3, 3))
        body_to_nav_dcm(s.nav, C)
        lever_n = C @ self._lever
        s.nav[0], s.nav[1], s.nav[2] = imu_position(st.lat_rad, st.lon_rad, st.alt_m, lever_n)
        p0 = self._initial_p()
        pd = np.asarray(fix.pos_std_m) ** 2
        pos, vel = slice(POS, POS + 3), slice(VEL, VEL + 3)
        s.P[pos, :] = 0.0
        s.P[:, pos] = 0.0
        s.P[pos, pos] = np.diag(np.maximum(pd, np.diag(p0)[pos]))
        if fix.vel_ned is not None:
            have = np.flatnonzero(np.isfinite(fix.vel_ned))   # the components measured
            iv = VEL + have
            s.nav[3 + have] = np.asarray(fix.vel_ned)[have]
            s.P[iv, :] = 0.0
            s.P[:, iv] = 0.0
            s.P[iv, iv] = np.maximum(np.asarray(fix.vel_std_mps)[have] ** 2, np.diag(p0)[iv])
        if self._gnss_states:   # the position now carries the receiver's error of this fix
            g = slice(self.k0, self.k0 + 3)
            pe = np.minimum(np.diag(s.P[g, g]), np.diag(s.P[pos, pos]))
            s.P[pos, g] = s.P[g, pos] = np.diag(pe)
        s.consecutive = 0
        s.reinit = False
        self.stats["resets_from_gnss"] += 1
        self.stats["fixes_used"] += 1
        self._event(fix.t_ns, "reset", f"position reset to GNSS: {why}")

    # ---------------------------------------------------------------- alignment

    def add_mag(self, t_ns, field_t):
        """Magnetometer samples for the alignment (``align`` ``mag`` or ``auto``): times (n,)
        ns and the body-frame field (n, 3), T. Ignored once aligned."""
        if self._s is None:
            self._aligner.add_mag(t_ns, field_t)

    def add_attitude(self, t_ns, euler):
        """The autopilot's attitude for ``align`` ``attitude``: times (n,) ns and roll,
        pitch, yaw (n, 3), rad. Ignored once aligned."""
        if self._s is None:
            self._aligner.add_attitude(t_ns, euler)

    @property
    def align_status(self) -> str:
        """Why the filter is not aligned yet, or how it aligned."""
        if self.alignment is None:
            if self._t_seen is None and self.stats["fixes_received"]:
                return (f"not aligned: no IMU sample yet ({self.stats['fixes_received']} GNSS "
                        "fixes received)")
            if self._bank is not None:
                return (f"not aligned: {self._aligner.reason}; aligning in flight: "
                        f"{self._bank.describe()}")
            return f"not aligned: {self._aligner.reason}"
        a = self.alignment
        return (f"aligned ({a.method}{' chosen by auto' if self.config.align == 'auto' else ''}"
                f"): {a.text}")

    def _try_align(self, fix: GnssMeasurement) -> bool:
        t_end = self._t_seen if self._t_seen is not None else fix.t_ns
        res = self._aligner.attempt(fix, t_end)
        if res is None and self.config.align in ("auto", "in_flight"):
            return self._align_in_flight(fix, t_end)
        if res is None:
            return False
        start = fix
        if res.vel_ned is not None:   # the velocity of the position change starts the filter
            start = GnssMeasurement(fix.t_ns, fix.lat_rad, fix.lon_rad, fix.alt_m, fix.pos_std_m,
                                    res.vel_ned, res.vel_std_mps, fix.fix_type)
        st = _align.state_from_fix(start, res.roll, res.pitch, res.yaw, t_ns=t_end)
        sig = self.sigma
        vel_sig = sig.vel_mps
        if start.vel_ned is not None:
            vs = np.asarray(start.vel_std_mps, dtype=float) * np.ones(3)
            vel_sig = np.where(np.isfinite(vs), np.maximum(_vec3(sig.vel_mps, "vel"), vs),
                               _vec3(sig.vel_mps, "vel"))
        self.initialize(st, InitialSigma(
            pos_m=np.maximum(_vec3(sig.pos_m, "pos"), np.asarray(fix.pos_std_m)),
            vel_mps=vel_sig, att_rad=res.std, gyro_bias=sig.gyro_bias,
            accel_bias=sig.accel_bias, gyro_scale=sig.gyro_scale, accel_scale=sig.accel_scale))
        self.sigma = sig
        if self._gnss_states:
            self._receiver_error_sigma(fix, aligned_here=True)
        self._aligner.clear()
        self.alignment = res
        self.stats["fixes_used_for_alignment"] += 1
        self._event(fix.t_ns, "aligned", f"aligned ({self.config.align}: {res.method}): roll "
                    f"{math.degrees(res.roll):.2f} pitch {math.degrees(res.pitch):.2f} yaw "
                    f"{math.degrees(res.yaw):.2f} deg, {res.text}")
        return True

    def _align_in_flight(self, fix: GnssMeasurement, t_end: int) -> bool:
        """The bank of heading hypotheses: started at the first fix that levels, fed every
        fix after; once it has converged the filter takes its best member's state."""
        if self._bank is None:
            if self._aligner.levelled is None:
                return False
            roll, pitch = self._aligner.levelled
            vel, vstd = self._aligner.start_velocity(fix)
            sig = self.sigma
            att = np.array(sig.att_rad, dtype=float) * np.ones(3)
            tilt = np.maximum(att[:2], math.radians(2.0))   # levelled in flight
            vel_sig = _vec3(5.0, "vel") if vel is None else np.where(
                np.isfinite(vstd), np.maximum(_vec3(sig.vel_mps, "vel"), vstd), 5.0)
            start = GnssMeasurement(fix.t_ns, fix.lat_rad, fix.lon_rad, fix.alt_m, fix.pos_std_m,
                                    vel, vstd, fix.fix_type)
            cfg = dataclasses.replace(self.config, align="given", gate_probability=0.0,
                                      reset_after_rejections=0)

            def member(yaw, yaw_std):
                st = _align.state_from_fix(start, roll, pitch, yaw, t_ns=t_end)
                s = InitialSigma(np.maximum(_vec3(sig.pos_m, "pos"), np.asarray(fix.pos_std_m)),
                                 vel_sig, (tilt[0], tilt[1], yaw_std), sig.gyro_bias,
                                 sig.accel_bias, sig.gyro_scale, sig.accel_scale)
                f = Ekf(self.noise, initial=st, sigma=s, config=cfg)
                for u in self._unseen:
                    f.set_unseen_motion(*u)
                return f

            self._bank = HeadingBank(member)
            self._aligner.reason = "in flight, heading unknown"
            self._event(fix.t_ns, "aligning", f"aligning in flight: {len(self._bank.filters)} "
                        "heading hypotheses started")
            return False
        self._bank.add_gnss(fix)
        if not self._bank.converged:
            return False
        bank = self._bank
        k = bank.best
        best = bank.filters[k]
        best._flush()
        s = best._s.copy()
        s.fix_index = self._napplied
        self._s = s
        self._t_seen = max(self._t_seen or s.tlast[0], int(s.tlast[0]))
        self._checkpoints.clear()
        self._imu_buf.clear()
        self._checkpoint()
        e = InsState.from_vector(int(s.tlast[0]), s.nav).euler
        std = np.sqrt(np.maximum(np.diag(s.P)[ATT_SLICE], 0.0))
        self.alignment = Aligned(float(e[0]), float(e[1]), float(e[2]), std, "in_flight",
                                 f"heading from a bank of {bank.describe()}", t_ns=int(s.tlast[0]))
        self._bank = None
        self._aligner.clear()
        self.stats["fixes_used_for_alignment"] += 1
        self._event(fix.t_ns, "aligned", f"aligned ({self.config.align}: in_flight): "
                    f"{self.alignment.text}")
        return True

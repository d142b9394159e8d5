"""Simulated MEMS IMU errors: a streaming, seeded error model per sensor axis.

Provides :class:`ImuErrorModel`, which turns error-free angular rates and specific forces into
what a MEMS IMU reports, for the parameters of :mod:`imuflow.sim.imu_params`
(:class:`~imuflow.sim.imu_params.ImuErrorParams`).

Sensor model, per triad and sample k at time t_k (t measured from the first sample)::

    u_k   = x_true(t_k) + v_lines(t_k) + v_rotor(t_k) + v_random(t_k)   physical input, incl. vibration
    y_k   = (I + S + M) u_k + b_0 + R t_k + b_BI,k + b_RW,k + n_k   sensor errors
    y_k   = clip(y_k, -range, +range)                               sets flag SAMPLE_CLIPPED
    out_k = quantize(y_k)                                           LSB sqrt(12) Q on the integral

``S`` is the diagonal scale-factor error, ``M`` the small-angle misalignment / cross-coupling
matrix (zero diagonal; ``M[i, j]`` couples true axis j into sensor axis i), ``b_0`` the fixed
bias plus the turn-on bias drawn once per run, ``R`` the rate ramp.

How each Allan term is realised (closed forms in :mod:`imuflow.sim.imu_params`):

- quantization Q: the integrated output (angle or velocity increment) is quantized with an LSB
  of sqrt(12) Q, so the quantization error of the integral has the standard deviation Q and
  ADEV = sqrt(3) Q / tau. The signature holds when the input dithers the LSB (white noise per
  sample >= about LSB / 2, true of any real MEMS at the paper's N); a noise-free input gives a
  deterministic, non-white quantization error, as a real ADC does.
- white noise N: white sequence of standard deviation N sqrt(rate_hz).
- bias instability B: the sum of Gauss-Markov processes of
  :func:`imuflow.sim.bias_instability.fit_bias_instability`, each started from its stationary
  distribution, so that the Allan variance holds from the first sample. For speed, each process
  is an exact AR(1) at a coarse step h = D dt <= tau_c / 64 (D a power of two) and linearly
  interpolated to the sample rate. That lowers a process' own Allan variance only at tau below
  about 2 h, where its share is small (tau << tau_c); the ADEV of the sum matched per-sample
  generation within 0.3 % (7 h at 100 Hz, tau 0.25 s to 10 s, the statistical resolution of
  that check).
- random walk K: cumulative sum of white steps of standard deviation K sqrt(dt), starting at
  zero at turn-on.
- ramp R: R t.

Vibration (:mod:`imuflow.sim.vibration`) is added to the physical input before sampling: the
lines and the rotor's at the sample instants t_k, the random part on the uniform grid of sample
numbers.

Streaming and determinism: every random quantity is drawn per fixed block of 65536 samples
from a generator seeded by ``numpy.random.SeedSequence(seed, spawn_key=(sensor, term, ...,
block))``, and each term has its own stream, so switching one term on or off leaves the
others unchanged. All state (filter states, random walk, quantizer residue, time origin) is
carried explicitly. Output for a seed is bit-for-bit the same whether the samples are
passed in one call or in chunks of any sizes. The paper's numbers: Ma, Zheng & Wu,
"Spectral analysis and de-noising of MIMU raw measurement", Optics and Precision Engineering
15(2), 2007, Tables 2, 3 and 4.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter, oaconvolve

from imuflow.msg.flags import SampleFlag
from imuflow.sim.bias_instability import fit_bias_instability
from imuflow.sim.imu_params import ImuErrorParams, SensorErrors
from imuflow.sim.vibration import random_vibration_fir

__all__ = ["ImuErrorModel", "FLAG_CLIPPED", "BLOCK_LEN"]

FLAG_CLIPPED = int(SampleFlag.CLIPPED)
"""Bit of the per-sample flags: a value at the sensor's range limit (the schema's SampleFlag)."""

BLOCK_LEN = 1 << 16
"""Samples per random block. Part of the definition of a seed's output: do not change lightly."""

_MAX_DECIMATION = 1 << 12      # coarsest step of a Gauss-Markov process, in samples (divides BLOCK_LEN)
_GM_STEPS_PER_TAU = 64         # coarse steps per correlation time

# stream identifiers of SeedSequence spawn keys
_SENSOR_GYRO, _SENSOR_ACCEL = 0, 1
_TERM_WHITE, _TERM_RW, _TERM_GM, _TERM_VIB, _TERM_REALIZATION = 1, 2, 3, 4, 5


def _rng(seed, *key):
    # SFC64: the fastest of numpy's bit generators for normals here (about 20 % over PCG64)
    return np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=key)))


_SUB_LEN = 8192   # samples per cache-sized piece of the signal-dependent part


class _Triad:
    """State and block generator of one sensor triad."""

    def __init__(self, p: SensorErrors, rate_hz: float, seed: int, sensor: int):
        self.p = p
        self.sensor = sensor
        self.seed = seed
        self.rate_hz = rate_hz
        self.dt = 1.0 / rate_hz
        # per-run realisation: always 12 draws in a fixed order, so sigmas do not shift streams
        z = _rng(seed, sensor, _TERM_REALIZATION, 0, 0).standard_normal(12)
        self.bias0 = p.bias + p.turn_on_bias_sigma * z[0:3]
        sf = p.scale_factor + p.scale_factor_sigma * z[3:6]
        mis = p.misalignment.copy()
        for n, (i, j) in enumerate([(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)]):
            mis[i, j] += p.misalignment_sigma[i] * z[6 + n]
        self.matrix = np.eye(3) + np.diag(sf) + mis
        self.identity = bool(np.all(self.matrix == np.eye(3)))
        # noise terms
        self.white_sigma = p.white_noise * math.sqrt(rate_hz)
        self.rw_sigma = p.random_walk * math.sqrt(self.dt)
        self.has_white = bool(np.any(self.white_sigma > 0))
        self.has_rw = bool(np.any(self.rw_sigma > 0))
        self.gm = []          # (key index, D, phi_D, drive sigma (3,)), by decreasing D
        self.bi_ripple = 0.0
        self._gm_last = []    # value at the start of the next block (D > 1) or the last sample (D = 1)
        if np.any(p.bias_instability > 0):
            tau_c, var, self.bi_ripple = fit_bias_instability(*p.bias_instability_tau_s, self.dt)
            for i, (tc, v) in enumerate(zip(tau_c, var)):
                d = 1
                while d * 2 <= min(_MAX_DECIMATION, tc * rate_hz / _GM_STEPS_PER_TAU):
                    d *= 2
                sig = math.sqrt(v) * p.bias_instability
                self.gm.append((i, d, math.exp(-d * self.dt / tc),
                                sig * math.sqrt(-math.expm1(-2 * d * self.dt / tc))))
                # stationary start, so that the Allan variance holds from the first sample
                self._gm_last.append(_rng(seed, sensor, _TERM_GM, i, 0).standard_normal(3) * sig)
            order = sorted(range(len(self.gm)), key=lambda n: -self.gm[n][1])
            self.gm = [self.gm[n] for n in order]
            self._gm_last = [self._gm_last[n] for n in order]
        self.has_ramp = bool(np.any(p.ramp != 0))
        self.has_drift = bool(self.gm) or self.has_rw
        self.has_bias = self.has_drift or bool(np.any(self.bias0 != 0))
        # vibration
        vib = p.vibration
        self.lines = [(ln.freq_hz * k, ln.phase_rad * k, ln.amplitude * (1.0 if k == 1 else ln.harmonics[k - 2]))
                      for ln in vib.lines for k in range(1, len(ln.harmonics) + 2)]
        self.rotor = vib.rotor
        self.vib_random = None
        if vib.random is not None:
            m, h = random_vibration_fir(vib.random.psd, float(rate_hz))
            self.vib_random = (m, h, vib.random.axes)
            self._vib_hist = _rng(seed, sensor, _TERM_VIB, 0, 0).standard_normal((3, len(h) - 1))
        self.has_block = self.has_white or self.has_drift or self.vib_random is not None
        self.clip = bool(np.any(np.isfinite(p.range)))
        self.lsb = math.sqrt(12.0) * p.quantization
        self.quantize = bool(np.any(self.lsb > 0))
        # carried state
        self._block = -1
        self._total = self._bias = self._vib = None
        self._rw_last = np.zeros(3)
        self._theta = np.zeros((1, 3))     # integrated output, for quantization
        self._count = np.zeros((1, 3))     # LSB count emitted so far
        self.clipped_count = np.zeros(3, dtype=np.int64)

    # -- index-based random part, one fixed block at a time ------------------------------------
    # Block arrays are built axis-major, shape (3, n), so that numpy's inner loops run along
    # time (a (n, 3) array scaled by a (3,) vector iterates 3 elements at a time, 4x slower),
    # and turned into (n, 3) once per block.
    def _gm_sum(self, j):
        """Sum of the Gauss-Markov processes over block j, shape (3, BLOCK_LEN).

        Coarse processes are summed level by level: linear interpolation from step D to D/2 and
        on to 1 equals direct linear interpolation from D to 1 (the knots nest), so each level
        costs one interpolation of the running sum instead of one per process.
        """
        b, s, seed = BLOCK_LEN, self.sensor, self.seed
        acc, acc_d, fine = None, None, None
        for n, (i, d, phi, drive) in enumerate(self.gm):
            w = _rng(seed, s, _TERM_GM, i, j + 1).standard_normal((3, b // d))
            w *= drive[:, None]
            c, _ = lfilter([1.0], [1.0, -phi], w, axis=-1, zi=(phi * self._gm_last[n])[:, None])
            if d == 1:
                fine = c if fine is None else fine + c
                self._gm_last[n] = c[:, -1].copy()
                continue
            c = np.concatenate([self._gm_last[n][:, None], c], axis=1)   # knots 0 .. b/d
            self._gm_last[n] = c[:, -1].copy()
            if acc is not None and acc_d != d:
                acc = self._refine(acc, acc_d // d)
            acc = c if acc is None else acc + c
            acc_d = d
        if acc is not None:
            acc = self._refine(acc, acc_d)[:, :-1]
            fine = acc if fine is None else fine + acc
        return fine

    @staticmethod
    def _refine(knots, r):
        """Linear interpolation of knots (3, k+1) onto a grid r times finer: (3, k*r+1)."""
        k = knots.shape[1] - 1
        out = np.empty((3, k * r + 1))
        lo, step = knots[:, :-1], knots[:, 1:] - knots[:, :-1]
        for p in range(r):
            if p == 0:
                out[:, 0:-1:r] = lo
            else:
                np.multiply(step, p / r, out=out[:, p:-1:r])
                out[:, p:-1:r] += lo
        out[:, -1] = knots[:, -1]
        return out

    def _next_block(self):
        j = self._block + 1
        b, s, seed = BLOCK_LEN, self.sensor, self.seed
        bias = None
        if self.has_rw:
            steps = _rng(seed, s, _TERM_RW, 0, j + 1).standard_normal((3, b))
            steps *= self.rw_sigma[:, None]
            steps[:, 0] += self._rw_last
            bias = np.cumsum(steps, axis=1)
            self._rw_last = bias[:, -1].copy()
        if self.gm:
            g = self._gm_sum(j)
            bias = g if bias is None else bias + g
        if bias is not None:
            bias += self.bias0[:, None]
        total = bias
        if self.has_white:
            white = _rng(seed, s, _TERM_WHITE, 0, j + 1).standard_normal((3, b))
            white *= self.white_sigma[:, None]
            if total is None:
                # no drift term: the constant (fixed + turn-on) bias rides on the white noise
                # (it was lost here: the samples had none while the truth reported it)
                total = white + self.bias0[:, None]
            else:
                total = total + white
        self._bias = None if bias is None else np.ascontiguousarray(bias.T)
        self._total = None if total is None else np.ascontiguousarray(total.T)
        if self.vib_random is not None:
            m, h, axes = self.vib_random
            nh = len(h) - 1
            full = np.empty((3, nh + b * m))
            full[:, :nh] = self._vib_hist
            rng = _rng(seed, s, _TERM_VIB, 0, j + 1)
            for i in range(3):     # row by row: the same numbers as standard_normal((3, b*m))
                rng.standard_normal(out=full[i, nh:])
            y = oaconvolve(full, h[None, :], mode="valid", axes=1)   # y[:, i] = sum_j h[j] full[:, i+L-1-j]
            y = y[:, ::m][:, :b] * axes[:, None]                      # internal samples r*m of the block
            self._vib = np.ascontiguousarray(y.T)
            self._vib_hist = full[:, full.shape[1] - nh:].copy()
        self._block = j

    # -- one chunk ----------------------------------------------------------------------------
    def apply(self, k0, t_ns, t0_ns, x_true, out, bias_out, clipped):
        """Write the measured values of samples k0 .. k0+n-1 into ``out`` (n, 3)."""
        n = len(x_true)
        done = 0
        while done < n:
            j, r = divmod(k0 + done, BLOCK_LEN)
            if self.has_block:
                while self._block < j:
                    self._next_block()
            take = min(n - done, BLOCK_LEN - r, _SUB_LEN)
            sl = slice(done, done + take)
            t = None
            if self.lines or self.has_ramp or self.rotor is not None:
                t = (t_ns[sl].astype(np.int64) - t0_ns).astype(float) * 1e-9
            self._piece(t, x_true[sl], slice(r, r + take), out[sl],
                        None if bias_out is None else bias_out[sl], clipped[sl])
            done += take

    def _piece(self, t, x, blk, y, bias_out, clipped):
        # Per-column loops keep numpy's inner loops long (a (n, 3) array broadcast against a
        # (3,) vector iterates 3 elements at a time); every element sees the same operations
        # in the same order whatever the chunking.
        u = x
        if self.lines or self.vib_random is not None or self.rotor is not None:
            u = x.copy()
            if self.rotor is not None:
                u += self.rotor.at(t)
            for f, ph, amp in self.lines:
                s = np.sin(2.0 * math.pi * f * t + ph)
                for i in range(3):
                    if amp[i] != 0:
                        u[:, i] += s * amp[i]
            if self.vib_random is not None:
                u += self._vib[blk]
        if self.identity:
            y[:] = u
        else:
            mat = self.matrix
            for i in range(3):
                yi = y[:, i]
                np.multiply(u[:, i], mat[i, i], out=yi)
                for j in range(3):
                    if j != i and mat[i, j] != 0:
                        yi += u[:, j] * mat[i, j]
        if self._total is not None:
            y += self._total[blk]
        elif self.has_bias:
            for i in range(3):
                y[:, i] += self.bias0[i]
        if self.has_ramp:
            for i in range(3):
                if self.p.ramp[i] != 0:
                    y[:, i] += t * self.p.ramp[i]
        if bias_out is not None:
            if self._bias is not None:
                bias_out[:] = self._bias[blk]
            else:
                bias_out[:] = self.bias0
            if self.has_ramp:
                for i in range(3):
                    if self.p.ramp[i] != 0:
                        bias_out[:, i] += t * self.p.ramp[i]
        if self.clip:
            self._clip(y, clipped, count=True)
        if self.quantize:
            lsb = np.where(self.lsb > 0, self.lsb, 1.0)
            theta = np.cumsum(np.concatenate([self._theta, y * self.dt], axis=0), axis=0)
            count = np.floor(theta[1:] / lsb)
            q = np.diff(np.concatenate([self._count, count], axis=0), axis=0) * (lsb / self.dt)
            self._theta = theta[-1:].copy()
            self._count = count[-1:].copy()
            for i in range(3):
                if self.lsb[i] > 0:
                    y[:, i] = q[:, i]
            if self.clip:
                self._clip(y, clipped, count=False)

    def _clip(self, y, clipped, count):
        rng = self.p.range
        if np.all(rng == rng[0]):
            at_limit = np.abs(y) >= rng[0]
        else:
            at_limit = np.empty(y.shape, dtype=bool)
            for i in range(3):
                at_limit[:, i] = np.abs(y[:, i]) >= rng[i]
        if not at_limit.any():
            return
        if count:
            self.clipped_count += at_limit.sum(axis=0)
            clipped |= at_limit.any(axis=1)
        for i in range(3):
            np.clip(y[:, i], -rng[i], rng[i], out=y[:, i])


class ImuErrorModel:
    """Streaming MEMS IMU error generator with explicit state.

    Parameters
    ----------
    params : ImuErrorParams
        Error parameters (SI).
    rate_hz : float
        Nominal sample rate, Hz (sets the white-noise level and the random-block grid).
    seed : int
        Non-negative seed. The same (params, rate_hz, seed) give the same output, whatever the
        chunking of the calls to :meth:`apply`.

    Attributes
    ----------
    realization : dict
        The per-run draws: ``gyro_bias`` (3,) rad/s and ``accel_bias`` (3,) m/s^2 (fixed +
        turn-on), ``gyro_matrix`` and ``accel_matrix`` (3, 3): I + scale factor + misalignment.
    n_samples : int
        Samples processed so far.
    clipped_count : dict
        Samples at the range limit so far, per channel: ``gyro`` and ``accel`` (3,) int.
    bias_instability_ripple : dict
        Design ripple of the bias-instability ADEV per sensor (fraction; see
        :func:`fit_bias_instability`).
    """

    def __init__(self, params: ImuErrorParams, rate_hz: float, seed: int):
        if not isinstance(params, ImuErrorParams):
            raise ValueError("params must be an ImuErrorParams (use ImuErrorParams.from_dict for a dict)")
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        if not (isinstance(seed, (int, np.integer)) and seed >= 0):
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.params = params
        self.rate_hz = float(rate_hz)
        self.seed = int(seed)
        self._gyro = _Triad(params.gyro, self.rate_hz, self.seed, _SENSOR_GYRO)
        self._accel = _Triad(params.accel, self.rate_hz, self.seed, _SENSOR_ACCEL)
        self.n_samples = 0
        self._t0_ns = None

    @property
    def realization(self) -> dict:
        return {"gyro_bias": self._gyro.bias0.copy(), "accel_bias": self._accel.bias0.copy(),
                "gyro_matrix": self._gyro.matrix.copy(), "accel_matrix": self._accel.matrix.copy()}

    @property
    def clipped_count(self) -> dict:
        return {"gyro": self._gyro.clipped_count.copy(), "accel": self._accel.clipped_count.copy()}

    @property
    def bias_instability_ripple(self) -> dict:
        return {"gyro": self._gyro.bi_ripple, "accel": self._accel.bi_ripple}

    def apply(self, t_ns, gyro_true, accel_true, *, return_bias: bool = False):
        """Corrupt the next chunk of error-free samples.

        Parameters
        ----------
        t_ns : array_like of int64, shape (n,)
            Sample times, ns (consecutive samples of the stream; the first call sets t = 0).
        gyro_true : array_like, shape (n, 3)
            True angular rate in the body frame, rad/s.
        accel_true : array_like, shape (n, 3)
            True specific force in the body frame, m/s^2.
        return_bias : bool
            Also return the true total bias of each sample (fixed + turn-on + bias instability
            + random walk + ramp; not white noise or vibration), for truth outputs.

        Returns
        -------
        gyro : ndarray, shape (n, 3)
            Measured angular rate, rad/s.
        accel : ndarray, shape (n, 3)
            Measured specific force, m/s^2.
        flags : ndarray of uint32, shape (n,)
            Per-sample bits: :data:`FLAG_CLIPPED` if any axis of either sensor is at its range
            limit.
        bias : dict, only if ``return_bias``
            ``gyro`` (n, 3) rad/s and ``accel`` (n, 3) m/s^2.
        """
        t_ns = np.asarray(t_ns)
        if t_ns.ndim != 1 or not np.issubdtype(t_ns.dtype, np.integer):
            raise ValueError(f"t_ns must be a 1-D integer array of nanoseconds, got shape {t_ns.shape} "
                             f"dtype {t_ns.dtype}")
        n = len(t_ns)
        gyro_true = np.asarray(gyro_true, dtype=float)
        accel_true = np.asarray(accel_true, dtype=float)
        for name, a in (("gyro_true", gyro_true), ("accel_true", accel_true)):
            if a.shape != (n, 3):
                raise ValueError(f"{name} must have shape (n, 3) = ({n}, 3) to match t_ns, got {a.shape}")
        if n == 0:
            empty = np.zeros((0, 3))
            out = (empty, empty.copy(), np.zeros(0, dtype=np.uint32))
            return out + ({"gyro": empty.copy(), "accel": empty.copy()},) if return_bias else out
        if self._t0_ns is None:
            self._t0_ns = int(t_ns[0])
        k0 = self.n_samples
        gyro, accel = np.empty((n, 3)), np.empty((n, 3))
        g_bias = np.empty((n, 3)) if return_bias else None
        a_bias = np.empty((n, 3)) if return_bias else None
        clipped = np.zeros(n, dtype=bool)
        self._gyro.apply(k0, t_ns, self._t0_ns, gyro_true, gyro, g_bias, clipped)
        self._accel.apply(k0, t_ns, self._t0_ns, accel_true, accel, a_bias, clipped)
        self.n_samples += n
        flags = clipped.astype(np.uint32) * np.uint32(FLAG_CLIPPED)
        if return_bias:
            return gyro, accel, flags, {"gyro": g_bias, "accel": a_bias}
        return gyro, accel, flags

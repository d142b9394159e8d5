"""Streaming Allan deviation with memory that does not grow with the run, and a live monitor.

:class:`StreamingAllan` keeps, for every octave m = 2^k, a ring of the last 2 m / s + 1 phase
points decimated by the stride s = max(1, m / P) (P = ``max_overlap``, a power of two), the
running sum of squared second differences and its count, for the overlapping (stride s) and
the non-overlapping (stride m) estimators. Memory is O(P) per octave and axis, independent
of the run length; each sample costs one ring update per octave whose stride divides its
index (about log2(P) + 2 on average).

Exactness (on the same contiguous data; "phase" integrated from the rate with Kahan
summation):

- non-overlapping ADEV at every octave tau: equal to :func:`imuflow.allan.deviation.adev`
  with ``overlapping=False``;
- overlapping ADEV at octave taus with m <= P: equal to the fully overlapping OADEV;
  for m > P equal to OADEV with stride m / P, i.e. ``oadev(..., max_overlap=P)`` (which
  keeps P overlapping clusters per cluster length; its EDF is computed for that stride).

Up to rounding (about 1e-12 relative): the batch functions integrate with the record mean
removed, the stream with the first batch's mean removed.

Samples marked invalid (NaN, a gap in time, motion) end a segment: terms never span a break,
so the result equals the sum of the per-segment batch sums.

:class:`StaticDetector` flags static windows (window means and noise densities against
thresholds), and :class:`AllanMonitor` combines both: it estimates on static data only,
refreshes the identified model at a set interval, and warns when the short-tau ADEV departs
from its baseline (e.g. angle random walk doubling when vibration rises).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from imuflow.allan.confidence import chi2_interval, edf_for, noise_alpha_from_slope
from imuflow.allan.deviation import Deviation
from imuflow.dsp.timing import find_breaks
from imuflow.allan.identify import finish_result
from imuflow.allan.result import AXES
from imuflow.units import STANDARD_GRAVITY

__all__ = ["StreamingAllan", "StaticDetector", "AllanMonitor"]


@numba.njit(cache=True, nogil=True)
def _stream_kernel(y, valid, brk, dt, off, xhi, xlo, g, started, rings, ring_off, ring_len, ratio,
                   stride, m_arr, cnt, wpos, s_ov, n_ov, s_no, n_no, nvalid):
    n, na = y.shape
    K = ratio.shape[0]
    gg = g[0]
    st = started[0]
    nv = nvalid[0]
    for i in range(n):
        if brk[i]:
            st = 0
        if not valid[i]:
            st = 0
            continue
        if st == 0:
            st = 1
            gg = 0
            for a in range(na):
                xhi[a] = 0.0
                xlo[a] = 0.0
            for k in range(K):
                base = ring_off[k]
                for a in range(na):
                    rings[base, a] = 0.0
                cnt[k] = 1
                wpos[k] = 1
        # Kahan-compensated integration of the rate to the phase
        for a in range(na):
            inc = (y[i, a] - off[a]) * dt - xlo[a]
            t = xhi[a] + inc
            xlo[a] = (t - xhi[a]) - inc
            xhi[a] = t
        nv += 1
        gg += 1
        for k in range(K):
            if gg & (stride[k] - 1):  # strides are powers of two, non-decreasing
                break
            L = ring_len[k]
            base = ring_off[k]
            pos = wpos[k]
            for a in range(na):
                rings[base + pos, a] = xhi[a]
            nxt = pos + 1
            wpos[k] = 0 if nxt == L else nxt
            cnt[k] += 1
            r = ratio[k]
            if cnt[k] >= 2 * r + 1:
                p1 = pos - r
                if p1 < 0:
                    p1 += L
                p0 = pos - 2 * r
                if p0 < 0:
                    p0 += L
                nonov = (gg & (m_arr[k] - 1)) == 0
                b_pos = base + pos
                b_1 = base + p1
                b_0 = base + p0
                for a in range(na):
                    v = rings[b_pos, a] - 2.0 * rings[b_1, a] + rings[b_0, a]
                    s_ov[k, a] += v * v
                    if nonov:
                        s_no[k, a] += v * v
                n_ov[k] += 1
                if nonov:
                    n_no[k] += 1
    g[0] = gg
    started[0] = st
    nvalid[0] = nv


class StreamingAllan:
    """Octave-tau Allan deviation of a stream, with bounded memory.

    Parameters
    ----------
    fs_hz : float
        Sample rate, Hz.
    n_axes : int
        Number of channels (6 for gyro xyz + accel xyz).
    max_overlap : int
        P, a power of two: overlapping clusters kept per cluster length (see module).
    n_octaves : int
        Octaves m = 1 .. 2^(n_octaves-1) tracked (40 covers any run).

    Notes
    -----
    State (all arrays, in :attr:`state`) is explicit like scipy's ``zi``; :meth:`process`
    of a stream of batches gives the same sums as one call on the concatenation.
    """

    def __init__(self, fs_hz, n_axes=6, *, max_overlap=256, n_octaves=40):
        fs = float(fs_hz)
        if not math.isfinite(fs) or fs <= 0:
            raise ValueError(f"fs_hz must be a positive sample rate in Hz; got {fs_hz!r}")
        P = int(max_overlap)
        if P < 1 or P & (P - 1):
            raise ValueError(f"max_overlap must be a power of two >= 1; got {max_overlap!r}")
        if not 1 <= int(n_octaves) <= 60:
            raise ValueError("n_octaves must be in 1..60")
        self.fs_hz = fs
        self.n_axes = int(n_axes)
        self.max_overlap = P
        K = int(n_octaves)
        m = 2 ** np.arange(K, dtype=np.int64)
        stride = np.maximum(1, m // P)
        ratio = m // stride
        ring_len = 2 * ratio + 1
        ring_off = np.concatenate([[0], np.cumsum(ring_len)[:-1]]).astype(np.int64)
        na = self.n_axes
        self.state = {
            "m": m, "stride": stride, "ratio": ratio, "ring_len": ring_len,
            "ring_off": ring_off,
            "rings": np.zeros((int(ring_len.sum()), na)),
            "cnt": np.zeros(K, dtype=np.int64), "wpos": np.zeros(K, dtype=np.int64),
            "s_ov": np.zeros((K, na)), "n_ov": np.zeros(K, dtype=np.int64),
            "s_no": np.zeros((K, na)), "n_no": np.zeros(K, dtype=np.int64),
            "off": np.zeros(na), "xhi": np.zeros(na), "xlo": np.zeros(na),
            "g": np.zeros(1, dtype=np.int64), "started": np.zeros(1, dtype=np.int64),
            "nvalid": np.zeros(1, dtype=np.int64), "have_off": False, "segments": 0,
        }

    @property
    def nbytes(self):
        """Bytes held by the state arrays (constant over the run)."""
        return int(sum(v.nbytes for v in self.state.values() if isinstance(v, np.ndarray)))

    @property
    def n_samples(self):
        """Valid samples consumed."""
        return int(self.state["nvalid"][0])

    @property
    def segments(self):
        """Contiguous segments seen so far."""
        return int(self.state["segments"])

    def break_segment(self):
        """End the current segment (a gap, motion): no term will span this point."""
        self.state["started"][0] = 0

    def process(self, data, valid=None, breaks=None):
        """Consume a batch of rate samples.

        Parameters
        ----------
        data : ndarray (n, n_axes)
            Rates, rad/s or m/s^2, evenly spaced at ``fs_hz`` within a segment.
        valid : ndarray (n,) of bool, optional
            False marks samples to skip; each run of invalid samples ends a segment.
            Non-finite rows are always invalid.
        breaks : ndarray (n,) of bool, optional
            True where a new segment starts (a time gap before that sample).
        """
        y = np.ascontiguousarray(data, dtype=np.float64)
        if y.ndim == 1 and self.n_axes == 1:
            y = y[:, None]
        if y.ndim != 2 or y.shape[1] != self.n_axes:
            raise ValueError(f"data must have shape (n, {self.n_axes}); got {y.shape}")
        fin = np.isfinite(y).all(axis=1)
        v = fin if valid is None else (np.asarray(valid, dtype=bool) & fin)
        if v.shape != (y.shape[0],):
            raise ValueError("valid must be a boolean array of length n")
        b = np.zeros(y.shape[0], dtype=np.bool_) if breaks is None else np.asarray(
            breaks, dtype=np.bool_)
        if b.shape != (y.shape[0],):
            raise ValueError("breaks must be a boolean array of length n")
        st = self.state
        if y.shape[0] == 0:
            return
        if not st["have_off"] and v.any():
            st["off"][:] = y[v].mean(axis=0)
            st["have_off"] = True
        # segment starts inside this batch: valid samples preceded by an invalid one (or by
        # a broken state)
        prev = np.concatenate([[bool(st["started"][0])], v[:-1]]) & ~b
        st["segments"] += int(np.count_nonzero(v & ~prev))
        _stream_kernel(y, v.astype(np.bool_), b, 1.0 / self.fs_hz, st["off"], st["xhi"],
                       st["xlo"], st["g"], st["started"], st["rings"], st["ring_off"],
                       st["ring_len"], st["ratio"], st["stride"], st["m"], st["cnt"], st["wpos"],
                       st["s_ov"], st["n_ov"], st["s_no"], st["n_no"], st["nvalid"])

    def deviation(self, overlapping=True, *, min_terms=1):
        """The current deviation at octave taus.

        Parameters
        ----------
        overlapping : bool
            Overlapping (stride max(1, m/P)) or non-overlapping estimator.
        min_terms : int
            Taus with fewer terms are left out.

        Returns
        -------
        Deviation
            ``kind`` "oadev" or "adev", with ``stride`` and ``n_terms`` as accumulated;
            ``meta["segments"]`` counts segments.
        """
        st = self.state
        m = st["m"]
        if overlapping:
            s, n, stride, kind = st["s_ov"], st["n_ov"], st["stride"], "oadev"
        else:
            s, n, stride, kind = st["s_no"], st["n_no"], m, "adev"
        keep = n >= max(1, int(min_terms))
        m, s, n, stride = m[keep], s[keep], n[keep], stride[keep]
        tau = m / self.fs_hz
        var = s / (2.0 * n * tau ** 2)[:, None]
        return Deviation(kind=kind, taus=tau, m=m.copy(), dev=np.sqrt(var), n_terms=n.copy(),
                         stride=stride.copy(), n_samples=self.n_samples, fs_hz=self.fs_hz,
                         meta={"segments": self.segments, "max_overlap": self.max_overlap})


class StaticDetector:
    """Static-period detector on fixed windows of IMU samples.

    A window is static when all hold (defaults suit MEMS IMUs; all SI):

    - the mean gyro rate magnitude is below ``gyro_mean_max`` (rad/s): no steady rotation;
    - the gyro noise density std / sqrt(fs) is below ``gyro_density_max`` (rad/sqrt(s)):
      no vibration or manoeuvre (white noise of density N has per-sample std N sqrt(fs));
    - the mean specific force magnitude is within ``accel_norm_tol`` (m/s^2) of g;
    - the accelerometer density std / sqrt(fs) is below ``accel_density_max`` (m/s/sqrt(s));
    - the mean specific force direction moved less than ``tilt_max`` (rad) since the
      previous window.

    Parameters
    ----------
    fs_hz : float
    window_s : float
        Window length, s.
    """

    def __init__(self, fs_hz, window_s=1.0, *, gyro_mean_max=0.05, gyro_density_max=0.01,
                 accel_norm_tol=0.5, accel_density_max=0.05, tilt_max=0.01,
                 gravity=STANDARD_GRAVITY):
        self.fs_hz = float(fs_hz)
        self.window = max(2, int(round(window_s * self.fs_hz)))
        self.gyro_mean_max = gyro_mean_max
        self.gyro_density_max = gyro_density_max
        self.accel_norm_tol = accel_norm_tol
        self.accel_density_max = accel_density_max
        self.tilt_max = tilt_max
        self.gravity = gravity
        self._buf = np.zeros((0, 6))
        self._bbuf = np.zeros(0, dtype=bool)
        self._prev_dir = None
        self.last_reason = ""

    def _judge(self, w):
        g, a = w[:, :3], w[:, 3:]
        sq = math.sqrt(self.fs_hz)
        gm = np.linalg.norm(g.mean(axis=0))
        gd = g.std(axis=0).max() / sq
        am = a.mean(axis=0)
        an = np.linalg.norm(am)
        ad = a.std(axis=0).max() / sq
        d = am / an if an > 0 else am
        tilt = 0.0
        if self._prev_dir is not None:
            tilt = float(np.arccos(np.clip(np.dot(d, self._prev_dir), -1.0, 1.0)))
        self._prev_dir = d
        reasons = []
        if gm > self.gyro_mean_max:
            reasons.append(f"rotation {gm:.3g} rad/s")
        if gd > self.gyro_density_max:
            reasons.append(f"gyro noise {gd:.3g} rad/sqrt(s)")
        if abs(an - self.gravity) > self.accel_norm_tol:
            reasons.append(f"|f| = {an:.3g} m/s^2")
        if ad > self.accel_density_max:
            reasons.append(f"accel noise {ad:.3g} m/s/sqrt(s)")
        if tilt > self.tilt_max:
            reasons.append(f"tilt change {tilt:.3g} rad")
        self.last_reason = "; ".join(reasons)
        return not reasons

    def process(self, gyro, accel, breaks=None):
        """Classify the samples of a batch.

        Parameters
        ----------
        gyro : ndarray (n, 3), rad/s
        accel : ndarray (n, 3), m/s^2
        breaks : ndarray (n,) bool, optional
            True where a time gap precedes the sample; a window containing one is not
            static (and the gap ends a segment downstream).

        Returns
        -------
        static : ndarray (k,) bool
            Verdict for each released sample (a window's verdict is known once it is full,
            so samples are released window by window).
        released : ndarray (k, 6)
            The samples (gyro | accel) whose verdict is known, in order.
        """
        x = np.hstack([np.asarray(gyro, dtype=np.float64), np.asarray(accel, dtype=np.float64)])
        b = np.zeros(x.shape[0], dtype=bool) if breaks is None else np.asarray(breaks, bool)
        buf = np.vstack([self._buf, x]) if self._buf.size else x
        bbuf = np.concatenate([self._bbuf, b])
        W = self.window
        nw = buf.shape[0] // W
        out = np.zeros(nw * W, dtype=bool)
        for i in range(nw):
            w = buf[i * W:(i + 1) * W]
            gap = bool(bbuf[i * W + 1:(i + 1) * W].any())
            ok = np.isfinite(w).all() and self._judge(w)
            out[i * W:(i + 1) * W] = ok and not gap
        released = buf[:nw * W]
        self._buf = buf[nw * W:].copy()
        self._bbuf = bbuf[nw * W:].copy()
        return out, released


class AllanMonitor:
    """Live Allan analysis: static detection, streaming ADEV, model at intervals, warnings.

    Parameters
    ----------
    fs_hz : float
        IMU sample rate, Hz.
    update_interval_s : float
        How often :meth:`process` returns a fresh :class:`~imuflow.allan.result.AllanResult`
        (sensor time).
    assume_static : bool
        Skip detection and use every sample.
    max_overlap : int
        Overlap cap P of the estimator (memory about 16 P bytes per octave and axis).
    baseline : AllanResult, optional
        Reference model; by default the first model with at least ``baseline_s`` of static
        data becomes the baseline.
    baseline_s : float
        Static time needed before the baseline is taken, s.
    recent_s : float
        Length of the window of the "recent" estimator used for departures, s.
    departure_factor : float
        Warn when recent / baseline ADEV at the reference tau exceeds this (or falls below
        its inverse) and the confidence intervals do not overlap.
    ref_tau_s : float
        Reference cluster time for the departure check (default: the largest octave tau
        <= 1 s and <= recent_s / 9).
    confidence : float
        Level of all bounds.
    detector : StaticDetector, optional
    axes : sequence of str, optional
        Names of the six channels (default gyro_x .. accel_z).
    """

    def __init__(self, fs_hz, *, update_interval_s=10.0, assume_static=False, max_overlap=256,
                 baseline=None, baseline_s=600.0, recent_s=60.0, departure_factor=2.0,
                 ref_tau_s=None, confidence=0.6827, detector=None, axes=None):
        self.fs_hz = float(fs_hz)
        self.axes = tuple(axes) if axes is not None else AXES
        self.update_interval_ns = int(update_interval_s * 1e9)
        self.assume_static = bool(assume_static)
        self.estimator = StreamingAllan(self.fs_hz, 6, max_overlap=max_overlap)
        self.detector = detector or StaticDetector(self.fs_hz)
        self.baseline = baseline
        self.baseline_s = float(baseline_s)
        self.recent_s = float(recent_s)
        self.departure_factor = float(departure_factor)
        self.confidence = confidence
        top = min(1.0, self.recent_s / 9.0)
        if ref_tau_s is None:
            m = 2 ** int(math.floor(math.log2(max(1.0, top * self.fs_hz))))
            ref_tau_s = m / self.fs_hz
        self.ref_tau_s = float(ref_tau_s)
        self._recent = StreamingAllan(self.fs_hz, 6, max_overlap=max_overlap,
                                      n_octaves=max(1, int(math.log2(max(1, round(
                                          self.ref_tau_s * self.fs_hz)))) + 1))
        self._recent_count = 0
        self._recent_last = None
        self._next_ns = None
        self._last_ns = None
        self._static_samples = 0
        self._seen = 0
        self.skipped_updates = 0
        self.warnings = []
        self.last_result = None

    @property
    def nbytes(self):
        """Bytes of state (estimators and detector buffer)."""
        return self.estimator.nbytes + self._recent.nbytes + self.detector._buf.nbytes

    @property
    def static_samples(self) -> int:
        """Samples judged (or declared) static so far: what the model rests on."""
        return self._static_samples

    @property
    def last_time_ns(self) -> int | None:
        """Sensor time of the newest sample taken, ns."""
        return self._last_ns

    def process(self, t_ns, gyro, accel, update=True):
        """Consume a batch; return an AllanResult when the update interval has elapsed.

        Parameters
        ----------
        t_ns : ndarray (n,) int64
            Sensor time, ns.
        gyro : ndarray (n, 3), rad/s
        accel : ndarray (n, 3), m/s^2
        update : bool
            False: the batch is consumed as always, but an update that falls due is skipped
            (counted in :attr:`skipped_updates`; the next falls due one interval later), for a
            caller that cannot afford a fit now (behind a source faster than real time).

        Returns
        -------
        AllanResult or None
        """
        t_ns = np.asarray(t_ns, dtype=np.int64)
        gyro = np.asarray(gyro, dtype=np.float64)
        accel = np.asarray(accel, dtype=np.float64)
        n = t_ns.shape[0]
        if gyro.shape != (n, 3) or accel.shape != (n, 3):
            raise ValueError("t_ns (n,), gyro (n, 3) rad/s and accel (n, 3) m/s^2 must match")
        if n == 0:
            return None
        # a gap or a time reversal before a sample ends the segment (a faster clock does not)
        idx, d = find_breaks(t_ns, self.fs_hz, self._last_ns)
        brk = np.zeros(n, dtype=bool)
        brk[idx[(d <= 0) | (d > 1e9 / self.fs_hz)]] = True
        self._last_ns = int(t_ns[-1])
        self._seen += n
        if self.assume_static:
            data = np.hstack([gyro, accel])
            valid = np.ones(n, dtype=bool)
            breaks = brk
        else:
            # windows holding a gap are judged not static, which also ends the segment
            valid, data = self.detector.process(gyro, accel, brk)
            breaks = None
        if data.shape[0]:
            vmask = valid
            self.estimator.process(data, vmask, breaks)
            self._recent.process(data, vmask, breaks)
            self._static_samples += int(vmask.sum())
            self._recent_count += int(vmask.sum())
            if self._recent_count >= self.recent_s * self.fs_hz:
                self._recent_last = self._recent.deviation()
                self._recent = StreamingAllan(self.fs_hz, 6,
                                              max_overlap=self._recent.max_overlap,
                                              n_octaves=len(self._recent.state["m"]))
                self._recent_count = 0
        if self._next_ns is None:
            self._next_ns = int(t_ns[0]) + self.update_interval_ns
        if int(t_ns[-1]) < self._next_ns:
            return None
        self._next_ns = int(t_ns[-1]) + self.update_interval_ns
        if not update:
            self.skipped_updates += 1
            return None
        return self.snapshot(sensor_time_ns=int(t_ns[-1]))

    def snapshot(self, sensor_time_ns=None):
        """The model from all static data so far, with departure warnings."""
        dev = self.estimator.deviation()
        warns = []
        if self._static_samples == 0:
            warns.append({"code": "no_static_data", "severity": "warning",
                          "message": "no static data yet: nothing to estimate"})
        res = finish_result(dev, self.axes, confidence=self.confidence,
                            warnings=warns, static=True if self.assume_static else None,
                            sensor_time_ns=sensor_time_ns)
        res.static = bool(self._static_samples > 0)
        if (self.baseline is None and self._static_samples >= self.baseline_s * self.fs_hz):
            self.baseline = res
        res.warnings.extend(self._departures())
        self.last_result = res
        self.warnings = res.warnings
        return res

    def _departures(self):
        out = []
        if self.baseline is None or self._recent_last is None:
            return out
        rec = self._recent_last
        i = np.flatnonzero(np.isclose(rec.taus, self.ref_tau_s))
        if i.size == 0:
            return out
        i = int(i[0])
        alpha = noise_alpha_from_slope(rec.taus, rec.dev[:, 0])
        edf = edf_for(rec, alpha)
        rlo, rhi = chi2_interval(rec.dev[i], edf[i], self.confidence)
        for j, ax in enumerate(self.baseline.axes):
            bi = np.flatnonzero(np.isclose(ax.taus, self.ref_tau_s))
            if bi.size == 0:
                continue
            bi = int(bi[0])
            ratio = rec.dev[i, j] / ax.adev[bi]
            sep_up = rlo[j] > ax.hi[bi]
            sep_dn = rhi[j] < ax.lo[bi]
            if (ratio > self.departure_factor and sep_up) or (
                    ratio < 1.0 / self.departure_factor and sep_dn):
                term = "angle random walk" if ax.sensor == "gyro" else "velocity random walk"
                out.append({
                    "code": "baseline_departure", "severity": "warning", "axis": ax.axis,
                    "message": (f"{ax.axis}: ADEV at tau = {self.ref_tau_s:g} s is "
                                f"{ratio:.2f} x its baseline over the last {self.recent_s:g} s "
                                f"({term} changed: vibration or a failing sensor?)"),
                    "ratio": float(ratio)})
        return out

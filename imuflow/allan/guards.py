"""Guard rails for Allan analysis: find what would make a deviation wrong, and say so.

Each finding is a dict ``{"code", "severity", "message", ...}`` with severity "error" (the
affected output is not usable), "warning" (usable with care) or "info". Nothing here raises
on bad data; :class:`RecordChecker` is incremental (chunk by chunk, bounded memory) and
returns, per chunk, which samples are usable and where segments must break.

Rules (all thresholds are parameters):

- NaN/Inf: the sample (all six channels) is excluded and the segment breaks there.
- Time: an interval > 1.5 nominal periods is a gap (segment break); an interval <= 0 is a
  time reversal/duplicate (break, sample kept); "varying sample rate" when more than 1 % of
  the intervals differ from the nominal period by more than 5 %, or when the measured rate
  differs from ``fs_hz`` by more than 1 %.
- Record length: the relative error of an Allan deviation is 1 / sqrt(2 (N/m - 1))
  (IEEE 952 eq. C.31, used by the paper); a tau whose error exceeds ``max_rel_error``
  (default 25 %, i.e. tau > T / 9) is flagged and left out of the fit; fewer than 3
  clusters of the smallest tau is an error (no deviation can be trusted).
- Static: on 1 s window means, the gyro rate magnitude above 0.1 rad/s (5.7 deg/s) in more
  than 1 % of windows, or the specific-force direction wandering by more than 0.05 rad, or its
  magnitude leaving g +- 1 m/s^2: "data do not look static".
- Units: a gyro white-noise density above 0.005 rad/sqrt(s) (17 deg/sqrt(h), far above any
  IMU) or a static rate above 0.35 rad/s suggests deg/s (or mrad/s) fed as rad/s; a static
  specific force near 1 suggests g, near 1000 suggests mg, instead of m/s^2.
- Constant channel (max == min): the deviation is zero; error for that axis.
- Signals that are not noise terms (:meth:`RecordChecker.departures`): a line in the
  spectrum (vibration in a static record: it would read as quantization Q) and a step in the
  bias (it would read as rate random walk K); a rate ramp R identified is named a drift ramp
  (temperature), not a noise term (:func:`imuflow.allan.identify.finish_result`).
- Model misfit (:func:`check_model_band`): the fitted five-term model must lie inside the
  ``BAND_CONFIDENCE`` (95 %) chi-square band of the measured deviation at the fitted cluster
  times; each run of taus where it does not is named with the measured local slope and what
  such a shape comes from (a correlated bias over a finite time, a drift or step, a
  periodic signal), so that it is not read as B or K.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy.ndimage import median_filter

from imuflow.allan.confidence import chi2_interval
from imuflow.units import DEG, DEG_PER_SQRT_H, STANDARD_GRAVITY

__all__ = ["finding", "RecordChecker", "check_taus", "max_tau_for_error", "estimate_rate",
           "check_arrays", "BAND_CONFIDENCE", "check_model_band"]


@numba.njit(cache=True, nogil=True)
def _scan(data, valid, last, have_last, vmin, vmax, s1, s2, nd, wsum, wn, W, means):
    """One pass over a chunk: finiteness, min/max, sums of first differences of the valid
    samples, and means of full windows of W valid samples. Returns the number of means."""
    n, na = data.shape
    nm = 0
    w = wn[0]
    for i in range(n):
        ok = True
        for a in range(na):
            if not np.isfinite(data[i, a]):
                ok = False
                break
        valid[i] = ok
        if not ok:
            continue
        for a in range(na):
            v = data[i, a]
            if v < vmin[a]:
                vmin[a] = v
            if v > vmax[a]:
                vmax[a] = v
            if have_last[0]:
                d = v - last[a]
                s1[a] += d
                s2[a] += d * d
            last[a] = v
            wsum[a] += v
        if have_last[0]:
            nd[0] += 1
        have_last[0] = True
        w += 1
        if w == W:
            for a in range(na):
                means[nm, a] = wsum[a] / W
                wsum[a] = 0.0
            nm += 1
            w = 0
    wn[0] = w
    return nm


def finding(code, severity, message, **extra):
    """A guard finding as a dict."""
    d = {"code": code, "severity": severity, "message": message}
    d.update(extra)
    return d


def max_tau_for_error(duration_s, max_rel_error=0.25):
    """Largest tau with 1 / sqrt(2 (T/tau - 1)) <= max_rel_error, s (T/9 for 25 %)."""
    e = float(max_rel_error)
    return duration_s / (1.0 + 1.0 / (2.0 * e * e))


def check_taus(n_samples, fs_hz, m, *, max_rel_error=0.25):
    """Findings about the requested averaging factors for a record of ``n_samples``.

    Returns
    -------
    findings : list[dict]
    reliable : ndarray (k,) bool
        True where the IEEE relative error is within ``max_rel_error``.
    """
    m = np.asarray(m, dtype=np.int64)
    out = []
    n = int(n_samples)
    if m.size == 0:
        out.append(finding("no_taus", "error",
                           f"no cluster time fits a record of {n} samples"))
        return out, np.zeros(0, dtype=bool)
    if n < 3 * int(m.min()):
        out.append(finding(
            "too_few_clusters", "error",
            f"record of {n} samples holds fewer than 3 clusters of the smallest tau "
            f"({m.min() / fs_hz:g} s = {int(m.min())} samples): record at least "
            f"{3 * int(m.min()) / fs_hz:g} s"))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = n / m
        err = np.where(ratio > 1, 1.0 / np.sqrt(2.0 * (ratio - 1.0)), np.inf)
    reliable = err <= max_rel_error
    if (~reliable).any():
        tmax = max_tau_for_error(n / fs_hz, max_rel_error)
        bad = m[~reliable] / fs_hz
        out.append(finding(
            "tau_too_long", "warning",
            f"{bad.size} cluster time(s) from {bad.min():g} s to {bad.max():g} s exceed the "
            f"{100 * max_rel_error:g} % error bound 1/sqrt(2(N/n-1)) (IEEE 952 C.31) for a "
            f"{n / fs_hz:g} s record (tau <= {tmax:g} s); shown but not fitted",
            tau_max_s=float(tmax)))
    return out, reliable


def estimate_rate(t_ns):
    """Sample rate from time stamps: 1 / median interval, Hz (NaN if fewer than 2)."""
    t = np.asarray(t_ns, dtype=np.int64)
    if t.size < 2:
        return math.nan
    d = np.diff(t)
    d = d[d > 0]
    if d.size == 0:
        return math.nan
    return 1e9 / float(np.median(d))


_SEG = 1024
_HANN = np.hanning(_SEG)
_LINE_RATIO = 4.0
_MAX_MEANS = 1 << 16
_STEP_W = 30
_STEP_RATIO = 8.0


class RecordChecker:
    """Incremental checks of an IMU record, chunk by chunk, in bounded memory.

    Parameters
    ----------
    fs_hz : float
        Nominal sample rate, Hz.
    window_s : float
        Window of the static and units statistics, s.
    """

    def __init__(self, fs_hz, *, window_s=1.0, gap_factor=1.5, jitter_tol=0.05,
                 gravity=STANDARD_GRAVITY):
        self.fs_hz = float(fs_hz)
        self.dt_ns = 1e9 / self.fs_hz
        self.gap_factor = gap_factor
        self.jitter_tol = jitter_tol
        self.gravity = gravity
        self.window = max(2, int(round(window_s * self.fs_hz)))
        self.n = 0
        self.n_bad = 0
        self.first_bad_ns = None
        self.n_gaps = 0
        self.longest_gap_ns = 0
        self.first_gap_ns = None
        self.n_reverse = 0
        self.n_intervals = 0
        self.n_jitter = 0
        self.sum_dt = 0.0
        self.last_t = None
        self._last = np.zeros(6)
        self._have_last = np.zeros(1, dtype=np.bool_)
        self.vmin = np.full(6, np.inf)
        self.vmax = np.full(6, -np.inf)
        # white-noise density from first differences of consecutive valid samples
        self._nd = np.zeros(1, dtype=np.int64)
        self._s1 = np.zeros(6)
        self._s2 = np.zeros(6)
        # window means
        self._wsum = np.zeros(6)
        self._wn = np.zeros(1, dtype=np.int64)
        self.n_windows = 0
        self.n_rotating = 0
        self.n_bad_norm = 0
        self.max_tilt = 0.0
        self.first_dir = None
        self.gyro_mean_sum = np.zeros(3)
        self.norm_sum = 0.0
        # window means kept for the step test, pairs merged beyond _MAX_MEANS (bounded)
        self._means = np.empty((0, 6))
        self._mean_scale = 1
        # Welch periodogram (Hann, _SEG samples) for the line test
        self._psd = np.zeros((_SEG // 2 + 1, 6))
        self._n_seg = 0
        self._tail = np.empty((0, 6))

    def process(self, t_ns, gyro, accel):
        """Check one chunk.

        Parameters
        ----------
        t_ns : ndarray (n,) int64 or None
            Sensor time, ns (None: evenly spaced at ``fs_hz``).
        gyro : ndarray (n, 3), rad/s
        accel : ndarray (n, 3), m/s^2

        Returns
        -------
        valid : ndarray (n,) bool
            Sample usable (finite in all six channels).
        breaks : ndarray (n,) bool
            A new segment starts at this sample (time gap or reversal before it).
        data : ndarray (n, 6)
            gyro | accel, float64.
        """
        g = np.asarray(gyro, dtype=np.float64)
        a = np.asarray(accel, dtype=np.float64)
        n = g.shape[0]
        if g.ndim != 2 or g.shape[1] != 3 or a.shape != g.shape:
            raise ValueError("gyro and accel must both have shape (n, 3) (rad/s, m/s^2); got "
                             f"{g.shape} and {a.shape}")
        data = np.hstack([g, a])
        breaks = np.zeros(n, dtype=bool)
        valid = np.empty(n, dtype=np.bool_)
        means = np.empty((n // self.window + 1, 6))
        nm = _scan(data, valid, self._last, self._have_last, self.vmin, self.vmax, self._s1,
                   self._s2, self._nd, self._wsum, self._wn, self.window, means)
        self._windows(means[:nm])
        self._keep_means(means[:nm])
        self._welch(data[valid])
        if t_ns is not None:
            t = np.asarray(t_ns)
            if t.shape != (n,):
                raise ValueError(f"t_ns must have shape ({n},); got {t.shape}")
            t = t.astype(np.int64)
            prev = np.concatenate([[self.last_t], t[:-1]]) if self.last_t is not None else None
            if prev is not None:
                d = (t - prev).astype(np.float64)
                idx = np.arange(n)
            else:
                d = np.diff(t).astype(np.float64)
                idx = np.arange(1, n)
            gap = d > self.gap_factor * self.dt_ns
            rev = d <= 0
            breaks[idx[gap | rev]] = True
            if gap.any():
                self.n_gaps += int(gap.sum())
                self.longest_gap_ns = max(self.longest_gap_ns, int(d[gap].max()))
                if self.first_gap_ns is None:
                    self.first_gap_ns = int(t[idx[gap][0]])
            self.n_reverse += int(rev.sum())
            ok = ~(gap | rev)
            self.n_intervals += int(ok.sum())
            self.sum_dt += float(d[ok].sum())
            self.n_jitter += int((np.abs(d[ok] - self.dt_ns) > self.jitter_tol * self.dt_ns).sum())
            if n:
                self.last_t = int(t[-1])
        bad = ~valid
        if bad.any():
            self.n_bad += int(bad.sum())
            if self.first_bad_ns is None:
                i = int(np.flatnonzero(bad)[0])
                self.first_bad_ns = int(t_ns[i]) if t_ns is not None else int(
                    (self.n + i) * self.dt_ns)
        self.n += n
        return valid, breaks, data

    def _windows(self, means):
        """Static statistics from the means of full 1 s windows, (k, 6)."""
        if means.shape[0] == 0:
            return
        gm = np.linalg.norm(means[:, :3], axis=1)
        an = np.linalg.norm(means[:, 3:], axis=1)
        self.n_windows += means.shape[0]
        self.gyro_mean_sum += means[:, :3].sum(axis=0)
        self.norm_sum += float(an.sum())
        self.n_rotating += int((gm > 0.1).sum())
        self.n_bad_norm += int((np.abs(an - self.gravity) > 1.0).sum())
        pos = an > 0
        if pos.any():
            d = means[pos, 3:] / an[pos, None]
            if self.first_dir is None:
                self.first_dir = d[0]
            cosang = np.clip(d @ self.first_dir, -1.0, 1.0)
            self.max_tilt = max(self.max_tilt, float(np.arccos(cosang.min())))

    def _keep_means(self, means):
        """Keep window means (for :meth:`departures`), merging pairs to stay bounded."""
        if means.shape[0] == 0:
            return
        if self._mean_scale > 1:
            # merge the new windows to the current scale (a partial group is dropped: the
            # step test needs no sample-exact means)
            k = means.shape[0] // self._mean_scale * self._mean_scale
            means = means[:k].reshape(-1, self._mean_scale, 6).mean(axis=1)
        self._means = np.vstack([self._means, means])
        while self._means.shape[0] > _MAX_MEANS:
            k = self._means.shape[0] // 2 * 2
            self._means = self._means[:k].reshape(-1, 2, 6).mean(axis=1)
            self._mean_scale *= 2

    def _welch(self, data):
        """Add the Hann periodograms of the full segments of ``data`` (valid samples)."""
        x = np.vstack([self._tail, data]) if self._tail.shape[0] else data
        k = x.shape[0] // _SEG
        if k:
            seg = x[:k * _SEG].reshape(k, _SEG, 6)
            seg = seg - seg.mean(axis=1, keepdims=True)
            spec = np.fft.rfft(seg * _HANN[None, :, None], axis=1)
            self._psd += (np.abs(spec) ** 2).sum(axis=0)
            self._n_seg += k
        self._tail = x[k * _SEG:].copy()

    def departures(self, axes=("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")):
        """Findings about signals that are not noise terms: a line in the spectrum of a
        static record (vibration) and a step in the bias.

        A line: a bin of the Welch periodogram (Hann, 1024 samples) more than
        ``_LINE_RATIO`` times the median of its 33 neighbours (at 8 or more segments the
        ratio of an averaged noise periodogram exceeds 4 with probability below 1e-6); its
        rms amplitude is the excess power summed over the Hann main lobe. Its Allan
        deviation is a bump near tau = 0.37 / f falling as 1 / tau: it would be read as
        quantization Q.

        A step: the difference d_k of the means of the ``_STEP_W`` windows after and before
        window k, more than ``_STEP_RATIO`` times its robust scale (1.4826 MAD over k). A
        step's Allan deviation rises as sqrt(tau): it would be read as rate random walk K.
        """
        out = []
        fs = self.fs_hz
        if self._n_seg >= 8:
            psd = self._psd / self._n_seg * 2.0 / (fs * float(np.sum(_HANN ** 2)))
            df = fs / _SEG
            for j, ax in enumerate(axes):
                p = psd[:, j]
                ref = median_filter(p, size=33, mode="nearest")
                ratio = np.where(ref > 0, p / np.where(ref > 0, ref, 1.0), 0.0)
                ratio[:4] = 0.0                 # the low end is the bias, not a line
                k = int(np.argmax(ratio))
                if ratio[k] > _LINE_RATIO:
                    lobe = slice(max(0, k - 2), k + 3)
                    power = float(np.sum(np.maximum(p[lobe] - ref[lobe], 0.0)) * df)
                    unit = "rad/s" if j < 3 else "m/s^2"
                    out.append(finding(
                        "vibration_line", "warning",
                        f"{ax}: a line at {k * df:.4g} Hz of {math.sqrt(power):.3g} {unit} rms in "
                        f"the spectrum ({ratio[k]:.3g} x the neighbouring level): vibration or "
                        "interference, not a noise term; its Allan deviation (a bump near tau "
                        f"= {0.37 / (k * df):.3g} s, then falling as 1/tau) is not quantization "
                        "Q: filter the line out (a notch) before reading Q and N",
                        axis=ax, frequency_hz=k * df, rms=math.sqrt(power)))
        x = self._means
        w = _STEP_W
        win_s = self.window * self._mean_scale / fs
        if x.shape[0] >= 4 * w:
            # a drift ramp: the window means lie on a line (R^2 > 0.95, residual under a
            # fifth of the change along the record): a deterministic trend, not a walk
            # on means of up to 64 windows (at least 30 of them), so that white noise does
            # not hide a line
            blk = max(1, min(64, x.shape[0] // 30))
            nb = x.shape[0] // blk
            xb = x[:nb * blk].reshape(nb, blk, 6).mean(axis=1)
            tt = (np.arange(nb) + 0.5) * blk * win_s
            tc = tt - tt.mean()
            xc = xb - xb.mean(axis=0)
            slope = (tc @ xc) / (tc @ tc)
            resid = xc - tc[:, None] * slope[None, :]
            ss = np.sum(xc ** 2, axis=0)
            r2 = 1.0 - np.sum(resid ** 2, axis=0) / np.where(ss > 0, ss, np.inf)
            change = np.abs(slope) * (tt[-1] - tt[0])
            rms = np.sqrt(np.mean(resid ** 2, axis=0))
            for j, ax in enumerate(axes):
                if r2[j] > 0.95 and rms[j] < 0.2 * change[j]:
                    per_h, unit = (slope[j] * 3600.0 ** 2 / DEG, "deg/h") if j < 3 else \
                        (slope[j] * 3600.0, "m/s^2")
                    out.append(finding(
                        "drift_ramp", "warning",
                        f"{ax}: drift ramp of {per_h:.3g} {unit} per h over the record (the "
                        f"window means lie on a line, R^2 = {r2[j]:.3f}): a deterministic drift "
                        "(temperature, warm-up), not a noise term; it reads as rate ramp R or "
                        "rate random walk K: detrend the record before reading K",
                        axis=ax, rate_ramp=float(slope[j])))
        if x.shape[0] >= 4 * w:
            c = np.vstack([np.zeros((1, 6)), np.cumsum(x, axis=0)])
            k = np.arange(w, x.shape[0] - w + 1)
            d = (c[k + w] - c[k]) / w - (c[k] - c[k - w]) / w
            mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0) * 1.4826
            for j, ax in enumerate(axes):
                if not mad[j] > 0:
                    continue
                i = int(np.argmax(np.abs(d[:, j])))
                if abs(d[i, j]) > _STEP_RATIO * mad[j]:
                    unit = "rad/s" if j < 3 else "m/s^2"
                    out.append(finding(
                        "bias_step", "warning",
                        f"{ax}: a step of {d[i, j]:.3g} {unit} in the bias at t = "
                        f"{k[i] * win_s:.6g} s from the start ({abs(d[i, j]) / mad[j]:.3g} x "
                        "the scatter of such differences): not a noise term; it reads as rate "
                        "random walk K (slope +1/2) and raises B: split the record there",
                        axis=ax, step=float(d[i, j]), t_s=float(k[i] * win_s)))
        return out

    def density(self):
        """White-noise density estimate per channel, std(diff) / sqrt(2 fs) (SI/sqrt(Hz))."""
        nd = int(self._nd[0])
        if nd < 2:
            return np.full(6, np.nan)
        var = np.maximum(self._s2 - self._s1 ** 2 / nd, 0.0) / (nd - 1)
        return np.sqrt(var / 2.0 / self.fs_hz)

    def findings(self, axes=("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")):
        """All findings so far (list of dicts) and whether the data look static."""
        out = []
        fs = self.fs_hz
        if self.n_bad:
            out.append(finding(
                "nan_inf", "warning",
                f"{self.n_bad} sample(s) hold NaN or Inf (first at t = "
                f"{self.first_bad_ns / 1e9:.6g} s); they are excluded and the record is "
                "split there (no difference spans them)", count=self.n_bad))
        if self.n_gaps:
            out.append(finding(
                "time_gap", "warning",
                f"{self.n_gaps} gap(s) in time (longest {self.longest_gap_ns / 1e9:.6g} s, first "
                f"at t = {self.first_gap_ns / 1e9:.6g} s, rule: interval > "
                f"{self.gap_factor:g} x 1/fs); the record is split at each gap",
                count=self.n_gaps))
        if self.n_reverse:
            out.append(finding(
                "time_reversal", "warning",
                f"{self.n_reverse} time stamp(s) repeat or go backwards; the record is split "
                "there: check the clock or the merge of several logs", count=self.n_reverse))
        if self.n_intervals:
            frac = self.n_jitter / self.n_intervals
            rate = 1e9 * self.n_intervals / self.sum_dt if self.sum_dt > 0 else math.nan
            if frac > 0.01:
                out.append(finding(
                    "varying_rate", "warning",
                    f"varying sample rate: {100 * frac:.3g} % of intervals differ from "
                    f"1/fs = {1e3 / fs:g} ms by more than {100 * self.jitter_tol:g} %; Allan "
                    "variance assumes even sampling (resample first, or expect bias at short "
                    "tau)", fraction=frac))
            if math.isfinite(rate) and abs(rate / fs - 1.0) > 0.01:
                out.append(finding(
                    "rate_mismatch", "warning",
                    f"fs_hz = {fs:g} Hz given but the time stamps say {rate:.6g} Hz: every "
                    "tau (and N, K) is scaled wrong; pass the true rate", measured_hz=rate))
        span = self.vmax - self.vmin
        for j, ax in enumerate(axes):
            if np.isfinite(span[j]) and span[j] == 0:
                out.append(finding(
                    "constant_signal", "error",
                    f"{ax} is constant ({self.vmin[j]:g}): its Allan deviation is zero; the "
                    "channel is missing, saturated or stuck", axis=ax))
        out.extend(self.departures(axes))
        static = None
        if self.n_windows:
            static = True
            mean_norm = self.norm_sum / self.n_windows
            gyro_mean = self.gyro_mean_sum / self.n_windows
            dens = self.density()
            gd = float(np.nanmax(dens[:3])) if np.isfinite(dens[:3]).any() else math.nan
            units_bad = False
            if 0.7 < mean_norm < 1.3:
                units_bad = True
                out.append(finding(
                    "units_accel_g", "warning",
                    f"static specific force is {mean_norm:.3g}: looks like g, not m/s^2; "
                    "multiply by imuflow.units.G"))
            elif 700 < mean_norm < 1300:
                units_bad = True
                out.append(finding(
                    "units_accel_mg", "warning",
                    f"static specific force is {mean_norm:.4g}: looks like mg, not m/s^2; "
                    "multiply by imuflow.units.MG"))
            if (math.isfinite(gd) and gd > 0.005) or float(np.abs(gyro_mean).max()) > 0.35:
                units_bad = True
                out.append(finding(
                    "units_gyro", "warning",
                    f"gyro white-noise density {gd:.3g} rad/sqrt(s) "
                    f"(= {gd / DEG_PER_SQRT_H:.3g} deg/sqrt(h)) or static rate "
                    f"{float(np.abs(gyro_mean).max()):.3g} rad/s is implausible for rad/s: "
                    "were the rates in deg/s (x57.3) or mrad/s (x1000)? convert with "
                    "imuflow.units.DEG_PER_S or MRAD_PER_S"))
            rot = self.n_rotating / self.n_windows
            badn = self.n_bad_norm / self.n_windows
            reasons = []
            if rot > 0.01:
                reasons.append(f"rotation above 0.1 rad/s in {100 * rot:.3g} % of 1 s windows")
            if not units_bad and badn > 0.01:
                reasons.append(f"|f| away from g by > 1 m/s^2 in {100 * badn:.3g} % of windows")
            if self.max_tilt > 0.05:
                reasons.append(f"gravity direction moved by {self.max_tilt / DEG:.3g} deg")
            if reasons:
                static = False
                out.append(finding(
                    "not_static", "warning",
                    "data do not look static (" + "; ".join(reasons) + "): motion dominates "
                    "long-tau deviations and the identified B, K, R are not sensor noise"))
        return out, static


def check_arrays(t_ns, gyro, accel, fs_hz):
    """One-shot :class:`RecordChecker` over arrays: (findings, static, valid, breaks)."""
    rc = RecordChecker(fs_hz)
    valid, breaks, _ = rc.process(t_ns, gyro, accel)
    f, static = rc.findings()
    return f, static, valid, breaks


BAND_CONFIDENCE = 0.95
"""Level of the band of the measured deviation the fitted model must stay inside."""
_THREE_SIGMA = math.erf(3.0 / math.sqrt(2.0))
SMALL_MISFIT = 0.03
"""A region whose model stays within this fraction of the measured deviation is named as a
small ripple, not as a signal: a long record's band can be under 0.1 % wide, and a bias
instability made of a few Gauss-Markov processes ripples by about 1 % about the flat
level (the project simulator's paper IMU, recordings/paper-static)."""


def _misfit_reason(slope, above, long_end, short_end, departure=math.inf, band=math.nan):
    """What a measured shape the five-term model misses comes from (``departure``: the
    largest |model / measured - 1| of the region; ``band``: the band's half-width there,
    relative)."""
    if departure < SMALL_MISFIT:
        return (f"a ripple of at most {100 * departure:.2g} % in the measured curve, beyond "
                f"its scatter on this record (band +-{100 * band:.2g} %) but too small to be "
                "a signal of its own: a shape the five terms follow only to about that (a "
                "bias instability made of a few correlated processes gives about 1 %)")
    if not above and slope < -0.6:
        return (f"the measured curve falls with slope {slope:+.2f}, steeper than white noise "
                "(-1/2): a periodic signal (vibration line) or a bias correlated over a "
                "finite time, not a noise term of the model")
    if not above and long_end:
        return (f"the measured curve falls (slope {slope:+.2f}) below the model at the "
                "longest taus: a bias correlated over a finite time (Gauss-Markov-like, "
                "flat then falling), not rate random walk or bias instability")
    if above and slope > 0.7:
        return (f"the measured curve rises with slope {slope:+.2f}, faster than rate random "
                "walk (+1/2): a drift ramp or a step in the bias (temperature, switch-on), "
                "not a noise term")
    if above and short_end:
        return (f"the measured curve stands above the model at the shortest taus (slope "
                f"{slope:+.2f}): a periodic signal or coloured short-term noise")
    return (f"the measured curve (slope {slope:+.2f}) is "
            f"{'above' if above else 'below'} the model: a shape no sum of the five IEEE "
            "952 terms gives (a bump: periodic or band-limited signal)")


def check_model_band(taus, dev, model, edf, use, *, axis="", confidence=BAND_CONFIDENCE):
    """Where the fitted model leaves the confidence band of the measured deviation.

    Parameters
    ----------
    taus, dev, model, edf : ndarray (k,)
        Cluster times (s), measured deviation, the model's deviation (same unit), EDF.
    use : ndarray (k,) bool
        The fitted cluster times.
    axis : str
    confidence : float
        Level of the chi-square band (SP 1065 eq. 45).

    Returns
    -------
    check : dict
        {"confidence", "inside_fraction" (of the fitted taus), "inside" (per tau, None where
        not fitted), "regions": [{"tau_min_s", "tau_max_s", "ratio_min", "ratio_max",
        "slope", "reason"}]}
    findings : list[dict]
        One "model_misfit" warning per region.
    """
    taus = np.asarray(taus, dtype=np.float64)
    dev = np.asarray(dev, dtype=np.float64)
    model = np.asarray(model, dtype=np.float64)
    use = np.asarray(use, dtype=bool) & np.isfinite(dev) & (dev > 0) & np.isfinite(model)
    lo, hi = chi2_interval(dev, edf, confidence)
    inside = (model >= lo) & (model <= hi)
    # a lone tau just outside is what a 95 % band gives one time in twenty: a region is
    # named when it spans two taus or more, or its tau lies outside the 3-sigma band
    lo3, hi3 = chi2_interval(dev, edf, _THREE_SIGMA)
    far = (model < lo3) | (model > hi3)
    check = {"confidence": float(confidence), "inside_fraction": math.nan,
             "inside": [bool(v) if u else None for v, u in zip(inside, use)], "regions": []}
    out = []
    idx = np.flatnonzero(use)
    if idx.size == 0:
        return check, out
    check["inside_fraction"] = float(inside[idx].mean())
    bad = idx[~inside[idx]]
    if bad.size == 0:
        return check, out
    # runs of consecutive fitted taus outside the band
    runs = np.split(bad, np.flatnonzero(np.diff(np.searchsorted(idx, bad)) != 1) + 1)
    lt = np.log(np.where(dev > 0, dev, np.nan))
    ltau = np.log(taus)
    for r in runs:
        if r.size < 2 and not far[r[0]]:
            continue
        a, b = int(r[0]), int(r[-1])
        # the measured slope over the run and one fitted neighbour each side
        pa = idx[max(0, int(np.searchsorted(idx, a)) - 1)]
        pb = idx[min(idx.size - 1, int(np.searchsorted(idx, b)) + 1)]
        sl = slice(pa, pb + 1)
        ok = np.isfinite(lt[sl])
        slope = float(np.polyfit(ltau[sl][ok], lt[sl][ok], 1)[0]) if ok.sum() >= 2 else math.nan
        ratio = model[r] / dev[r]
        above = bool(np.median(ratio) < 1.0)        # the measured curve above the model
        departure = float(np.max(np.abs(ratio - 1.0)))
        band = float(np.max((hi[r] - lo[r]) / (2.0 * dev[r])))
        reason = _misfit_reason(slope, above, b == idx[-1], a == idx[0], departure, band)
        region = {"tau_min_s": float(taus[a]), "tau_max_s": float(taus[b]),
                  "ratio_min": float(ratio.min()), "ratio_max": float(ratio.max()),
                  "slope": slope, "reason": reason}
        check["regions"].append(region)
        out.append(finding(
            "model_misfit", "warning",
            f"{axis}: the fitted model leaves the {100 * confidence:.3g} % band of the measured "
            f"ADEV at tau {taus[a]:g}..{taus[b]:g} s (model / measured {ratio.min():.3g}.."
            f"{ratio.max():.3g}): {reason}"
            + ("" if departure < SMALL_MISFIT else "; the terms there are not to be read as B "
               "or K"),
            axis=axis, tau_min_s=float(taus[a]), tau_max_s=float(taus[b])))
    return check, out

"""Donoho wavelet threshold de-noising, offline and streaming by overlapping blocks.

Follows Ma, Zheng & Wu 2007, section 4.2 (db5, levels 3 to 5, Donoho soft threshold) and the
threshold rules of Donoho & Johnstone:

1. decompose ``x`` with a discrete wavelet (:func:`pywt.wavedec`, or the stationary transform
   :func:`pywt.swt` when ``ti=True``) to ``level`` levels;
2. estimate the noise sigma by the median absolute deviation, ``sigma = median(|d|) / 0.6745``,
   either once from the finest details ``d1`` (``"level-independent"``, white noise) or per
   level (``"level-dependent"``, coloured noise), or take a known sigma;
3. threshold every detail level ``j`` with ``lambda_j = sigma_j * t_j`` (approximation kept):

   - ``"universal"`` (sqtwolog, VisuShrink): ``t = sqrt(2 ln n)``, n = number of samples
     (Donoho & Johnstone 1994; MATLAB's ``wden`` uses the total coefficient count, a few
     more);
   - ``"sure"`` (rigrsure): the t minimising Stein's unbiased risk estimate on the level's
     unit-noise coefficients ``w = d / sigma_j`` (m of them):
     ``SURE(t) = m - 2 #{|w_i| <= t} + sum min(w_i^2, t^2)``; the minimum lies at one of
     the ``|w_i|`` (Donoho & Johnstone 1995, JASA 90);
   - ``"heursure"``: universal (with m) if ``(|w|^2 - m) / m < (log2 m)^1.5 / sqrt(m)`` (too
     little signal for SURE to be reliable), else ``min(SURE, universal)`` (the hybrid of
     Donoho & Johnstone 1995; the test MATLAB's ``thselect`` uses);
   - ``"minimax"``: the minimax threshold of Donoho & Johnstone 1994 (Biometrika 81, Table 2)
     through the fit MATLAB uses, ``t = 0.3936 + 0.1829 log2 n`` for n > 32, else 0
     (within 0.02 of the table for n = 64 ... 65536);
   - ``"bayes"`` (BayesShrink, Chang, Yu & Vetterli 2000): ``lambda_j = sigma_j^2 / sigma_x``
     with ``sigma_x = sqrt(max(mean(d_j^2) - sigma_j^2, 0))``; if ``sigma_x`` is 0 the
     level is removed (``lambda_j = max|d_j|``);
   - a number: that absolute threshold (signal units) on every detail level.

   ``mode`` ``"soft"``, ``"hard"`` or ``"garrote"`` as :func:`pywt.threshold`;
4. reconstruct.

Translation invariance (``ti=True``, Coifman & Donoho 1995): the stationary wavelet transform
(periodic, :func:`pywt.swt` / :func:`pywt.iswt`, equivalent to averaging all cycle spins),
applied to the signal symmetrically extended by ``(2^level - 1)(L - 1)`` samples on each side
(and to a multiple of ``2^level``) so that the periodic wrap does not mix the two ends.

Streaming (:class:`StreamingDenoiser`): window b covers samples ``[b H, b H + B)`` with
``B = H + 2 E``; ``E = (2^level - 1)(L - 1)`` (L the filter length) bounds how far the
boundary extension reaches into a window, and the hop H is a multiple of ``2^level`` so every
window sits on the same dyadic grid. Window b emits its central samples
``[b H + E, b H + E + H)``, each equal to :func:`denoise` of that window (same rule, n = B);
the first window also emits ``[0, E)``, and :meth:`StreamingDenoiser.flush` emits the rest from
a last window ending at the end of the stream. With a fixed threshold (``rule`` a number) the
central samples also equal :func:`denoise` of the whole signal. Non-finite inputs are held
(last finite value of the channel, 0.0 before the first) and counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pywt

from imuflow.dsp.repair import hold_nonfinite

__all__ = [
    "RULES",
    "MODES",
    "DenoiseResult",
    "denoise",
    "denoise_full",
    "mad_sigma",
    "universal_threshold",
    "minimax_threshold",
    "sure_threshold",
    "sure_risk",
    "heursure_threshold",
    "bayes_threshold",
    "apply_threshold",
    "check_wavelet",
    "check_level",
    "edge_samples",
    "StreamingDenoiser",
]

RULES = ("universal", "sure", "heursure", "minimax", "bayes")
_RULE_ALIASES = {"sqtwolog": "universal", "visushrink": "universal", "rigrsure": "sure",
                 "minimaxi": "minimax", "bayesshrink": "bayes"}
MODES = ("soft", "hard", "garrote")
SIGMAS = ("level-independent", "level-dependent")
MAD_K = 0.6745  # median(|Z|) for Z ~ N(0, 1) (0.67449 to 5 digits)

_DISCRETE = frozenset(pywt.wavelist(kind="discrete"))


def _families_text() -> str:
    parts = []
    for fam in pywt.families(short=True):
        names = [w for w in pywt.wavelist(fam) if w in _DISCRETE]
        if names:
            parts.append(names[0] if len(names) == 1 else f"{names[0]}..{names[-1]}")
    return ", ".join(parts)


def check_wavelet(wavelet) -> pywt.Wavelet:
    """Return the :class:`pywt.Wavelet` for a discrete wavelet name, or raise ``ValueError``
    naming the accepted values."""
    if isinstance(wavelet, pywt.Wavelet):
        return wavelet
    if not isinstance(wavelet, str) or wavelet not in _DISCRETE:
        raise ValueError(f"unknown wavelet {wavelet!r}: accepted are the PyWavelets discrete "
                         f"wavelets {_families_text()} (pywt.wavelist(kind='discrete'))")
    return pywt.Wavelet(wavelet)


def check_level(level, n: int, wavelet) -> int:
    """Return ``level`` if a signal or block of ``n`` samples can be decomposed that deep
    (``1 <= level <= pywt.dwt_max_level(n, filter_len)``), else raise ``ValueError``."""
    w = check_wavelet(wavelet)
    if isinstance(level, bool) or int(level) != level or level < 1:
        raise ValueError(f"level must be an integer >= 1, got {level!r}")
    level = int(level)
    max_level = pywt.dwt_max_level(n, w.dec_len)
    if level > max_level:
        need = 2 ** level * (w.dec_len - 1)
        accepted = f"1..{max_level}" if max_level >= 1 else "none"
        raise ValueError(f"level={level} is too deep for a block of n={n} samples with "
                         f"{w.name} (filter length {w.dec_len}): accepted levels {accepted} "
                         f"(pywt.dwt_max_level); level {level} needs at least {need} samples")
    return level


def _check_rule(rule):
    if isinstance(rule, str):
        r = _RULE_ALIASES.get(rule.lower(), rule.lower())
        if r not in RULES:
            raise ValueError(f"unknown threshold rule {rule!r}: accepted {RULES}, their "
                             f"MATLAB names {tuple(_RULE_ALIASES)}, or a number (absolute "
                             f"threshold)")
        return r
    t = np.asarray(rule, dtype=float)
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError(f"a numeric threshold must be finite and >= 0, got {rule!r}")
    return t


def _check_mode(mode):
    if mode not in MODES:
        raise ValueError(f"unknown threshold mode {mode!r}: accepted {MODES}")
    return mode


def _check_sigma(sigma):
    if isinstance(sigma, str):
        if sigma not in SIGMAS:
            raise ValueError(f"sigma must be one of {SIGMAS} or a known noise sigma (signal "
                             f"units, > 0), got {sigma!r}")
        return sigma
    s = np.asarray(sigma, dtype=float)
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"a known noise sigma must be finite and > 0, got {sigma!r}")
    return s


def edge_samples(wavelet, level: int) -> int:
    """Samples at each end of a block that its boundary extension can reach,
    ``(2^level - 1)(L - 1)`` with L the filter length."""
    return (2 ** int(level) - 1) * (check_wavelet(wavelet).dec_len - 1)


# -- threshold rules (on arrays, vectorised along the last axis) ---------------------------

def mad_sigma(d, axis: int = -1):
    """Noise sigma by the median absolute deviation, ``median(|d|) / 0.6745``."""
    a = np.abs(np.moveaxis(np.asarray(d, dtype=float), axis, -1))
    m = a.shape[-1]
    if m == 0:
        raise ValueError("no coefficients to estimate the noise sigma from")
    h = m // 2
    if m % 2:
        a.partition(h, axis=-1)
        med = a[..., h]
    else:
        a.partition([h - 1, h], axis=-1)
        med = 0.5 * (a[..., h - 1] + a[..., h])
    return med / MAD_K


def universal_threshold(n: int) -> float:
    """``sqrt(2 ln n)`` (unit noise)."""
    return math.sqrt(2.0 * math.log(n)) if n > 1 else 0.0


def minimax_threshold(n: int) -> float:
    """Minimax threshold (unit noise): ``0.3936 + 0.1829 log2 n`` for n > 32, else 0."""
    return 0.3936 + 0.1829 * math.log2(n) if n > 32 else 0.0


def sure_risk(w, t):
    """Stein's unbiased risk estimate of soft thresholding unit-noise data ``w`` (m,) at ``t``:
    ``m - 2 #{|w_i| <= t} + sum min(w_i^2, t^2)``."""
    w = np.abs(np.asarray(w, dtype=float))
    t = np.asarray(t, dtype=float)[..., None]
    return w.size - 2.0 * np.sum(w <= t, axis=-1) + np.sum(np.minimum(w * w, t * t), axis=-1)


def sure_threshold(w, axis: int = -1):
    """Threshold minimising :func:`sure_risk` over ``t`` in ``{|w_i|}`` (unit noise), per row."""
    w = np.moveaxis(np.asarray(w, dtype=float), axis, -1)
    m = w.shape[-1]
    s2 = np.sort(w * w, axis=-1)
    # risk at t = |w|_(k) (k = 1..m): m - 2k + sum_{i<=k} s2_i + (m - k) s2_k
    k = np.arange(1, m + 1)
    risks = m - 2.0 * k + np.cumsum(s2, axis=-1) + (m - k) * s2
    best = np.argmin(risks, axis=-1)
    return np.sqrt(np.take_along_axis(s2, best[..., None], axis=-1)[..., 0])


def heursure_threshold(w, axis: int = -1):
    """Donoho-Johnstone hybrid (MATLAB ``heursure``) on unit-noise data, per row."""
    w = np.moveaxis(np.asarray(w, dtype=float), axis, -1)
    m = w.shape[-1]
    hthr = universal_threshold(m)
    eta = (np.sum(w * w, axis=-1) - m) / m
    crit = math.log2(m) ** 1.5 / math.sqrt(m) if m > 1 else math.inf
    return np.where(eta < crit, hthr, np.minimum(sure_threshold(w), hthr))


def bayes_threshold(d, sigma, axis: int = -1):
    """BayesShrink threshold ``sigma^2 / sigma_x`` (signal units), per row; ``max|d|`` where
    ``sigma_x = sqrt(max(mean(d^2) - sigma^2, 0))`` is 0."""
    d = np.moveaxis(np.asarray(d, dtype=float), axis, -1)
    sigma = np.asarray(sigma, dtype=float)
    var_x = np.maximum(np.mean(d * d, axis=-1) - sigma * sigma, 0.0)
    sx = np.sqrt(var_x)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(sx > 0, sigma * sigma / np.where(sx > 0, sx, 1.0), np.max(np.abs(d), axis=-1))
    return t


def apply_threshold(d, t, mode: str = "soft"):
    """Threshold ``d`` at ``t`` (broadcast); the same values as :func:`pywt.threshold`.

    soft ``d - clip(d, -t, t)``; hard ``d`` where ``|d| > t`` else 0; garrote
    ``d - t^2 / d`` where ``|d| > t`` else 0.
    """
    d = np.asarray(d, dtype=float)
    t = np.asarray(t, dtype=float)
    if mode == "soft":
        c = np.minimum(np.maximum(d, -t), t)
        return np.subtract(d, c, out=c)
    if mode == "hard":
        return np.where(np.abs(d) > t, d, 0.0)
    if mode == "garrote":
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.abs(d) > t, d - t * t / d, 0.0)
    raise ValueError(f"unknown threshold mode {mode!r}: accepted {MODES}")


# -- the transform -------------------------------------------------------------------------

@dataclass
class DenoiseResult:
    """Everything :func:`denoise_full` computed, for logging and inspection.

    Attributes
    ----------
    y : ndarray, shape of ``x``
        De-noised signal.
    coeffs, coeffs_thresholded : list of ndarray
        ``[cA_J, cD_J, ..., cD_1]`` (as :func:`pywt.wavedec`) before and after thresholding,
        each (m_j,) or (m_j, k) (time first, like ``x``).
    thresholds : list of ndarray
        Per detail level ``[J, ..., 1]``, the threshold lambda_j, signal units, () or (k,).
    sigmas : list of ndarray
        Per detail level ``[J, ..., 1]``, the noise sigma used, signal units, () or (k,).
    """

    y: np.ndarray
    coeffs: list
    coeffs_thresholded: list
    thresholds: list
    sigmas: list


def _level_sigmas(details, sigma, lo, hi):
    """details coarsest first, each (..., m_j); returns list of (...) arrays."""
    lead = details[0].shape[:-1]
    if isinstance(sigma, str):
        if sigma == "level-independent":
            s1 = mad_sigma(details[-1][..., lo[-1]:hi[-1]])
            return [s1] * len(details)
        return [mad_sigma(d[..., a:b]) for d, a, b in zip(details, lo, hi)]
    s = np.broadcast_to(sigma, lead).astype(float)
    return [s] * len(details)


def _level_thresholds(details, sigmas, rule, n, lo, hi):
    out = []
    for d, s, a, b in zip(details, sigmas, lo, hi):
        if not isinstance(rule, str):
            out.append(np.broadcast_to(rule, s.shape).astype(float))
            continue
        dd = d[..., a:b]
        with np.errstate(divide="ignore", invalid="ignore"):
            if rule == "universal":
                t = s * universal_threshold(n)
            elif rule == "minimax":
                t = s * minimax_threshold(n)
            elif rule == "bayes":
                t = bayes_threshold(dd, s)
            else:
                safe = np.where(s > 0, s, 1.0)[..., None]
                fn = sure_threshold if rule == "sure" else heursure_threshold
                t = s * fn(dd / safe)
        # no noise (e.g. a constant block): keep the level (MATLAB wden does the same)
        out.append(np.where(s > 0, t, 0.0))
    return out


def _core(x, w, level, rule, mode, sigma, ti, ext_mode):
    """x (..., n) along the last axis; returns y and the pieces (coarsest first)."""
    n = x.shape[-1]
    if not ti:
        coeffs = pywt.wavedec(x, w, mode=ext_mode, level=level, axis=-1)
        lo = [0] * level
        hi = [c.shape[-1] for c in coeffs[1:]]
    else:
        e = edge_samples(w, level)
        p = 2 ** level
        total = -(-(n + 2 * e) // p) * p
        pad_r = total - n - e
        xp = np.pad(x, [(0, 0)] * (x.ndim - 1) + [(e, pad_r)], mode="symmetric")
        coeffs = pywt.swt(xp, w, level=level, axis=-1, trim_approx=True, norm=False)
        lo = [e] * level
        hi = [e + n] * level
    details = coeffs[1:]
    sigmas = _level_sigmas(details, sigma, lo, hi)
    thresholds = _level_thresholds(details, sigmas, rule, n, lo, hi)
    new = [coeffs[0]] + [apply_threshold(d, t[..., None], mode)
                         for d, t in zip(details, thresholds)]
    if not ti:
        y = pywt.waverec(new, w, mode=ext_mode, axis=-1)[..., :n]
    else:
        y = pywt.iswt(new, w, axis=-1, norm=False)[..., lo[0]:lo[0] + n]
    return y, coeffs, new, thresholds, sigmas


def _validate(wavelet, level, rule, mode, sigma, ti, ext_mode):
    w = check_wavelet(wavelet)
    if isinstance(level, bool) or int(level) != level or level < 1:
        raise ValueError(f"level must be an integer >= 1, got {level!r}")
    rule = _check_rule(rule)
    _check_mode(mode)
    sigma = _check_sigma(sigma)
    if ext_mode not in pywt.Modes.modes:
        raise ValueError(f"unknown extension mode {ext_mode!r}: accepted {pywt.Modes.modes}")
    return w, int(level), rule, sigma, bool(ti)


def denoise_full(x, wavelet="db5", level: int = 4, rule="universal", mode: str = "soft",
                 sigma="level-independent", ti: bool = False,
                 ext_mode: str = "symmetric") -> DenoiseResult:
    """Wavelet threshold de-noising, returning the coefficients and thresholds too.

    Parameters
    ----------
    x : array_like (n,) or (n, k)
        Signal, any unit; channels de-noised independently. Must be finite.
    wavelet : str
        A PyWavelets discrete wavelet (``pywt.wavelist(kind="discrete")``), default db5.
    level : int
        Decomposition depth, ``1 <= level <= pywt.dwt_max_level(n, filter_len)``.
    rule : {"universal", "sure", "heursure", "minimax", "bayes"} or float
        Threshold rule (MATLAB names sqtwolog, rigrsure, minimaxi accepted), or an absolute
        threshold in signal units.
    mode : {"soft", "hard", "garrote"}
        Thresholding function.
    sigma : {"level-independent", "level-dependent"} or float or array (k,)
        Noise sigma: MAD of the finest details, MAD per level, or known (signal units).
    ti : bool
        Translation-invariant (stationary wavelet transform) instead of the decimated DWT.
    ext_mode : str
        Signal extension of the decimated DWT (:class:`pywt.Modes`), default "symmetric".

    Returns
    -------
    DenoiseResult
    """
    w, level, rule, sigma, ti = _validate(wavelet, level, rule, mode, sigma, ti, ext_mode)
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2):
        raise ValueError(f"x must be an (n,) or (n, k) array, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("x contains NaN or Inf: clean it first (e.g. "
                         "imuflow.dsp.hold_nonfinite) or use StreamingDenoiser, which holds "
                         "the last finite value")
    n = x.shape[0]
    check_level(level, n, w)
    xt = np.ascontiguousarray(x.T)  # (k, n) or (n,)
    y, coeffs, new, thr, sig = _core(xt, w, level, rule, mode, sigma, ti, ext_mode)
    tr = (lambda a: a.T) if x.ndim == 2 else (lambda a: a)
    return DenoiseResult(y=tr(y), coeffs=[tr(c) for c in coeffs],
                         coeffs_thresholded=[tr(c) for c in new],
                         thresholds=[np.asarray(t) for t in thr],
                         sigmas=[np.asarray(s) for s in sig])


def denoise(x, wavelet="db5", level: int = 4, rule="universal", mode: str = "soft",
            sigma="level-independent", ti: bool = False, ext_mode: str = "symmetric"):
    """Wavelet threshold de-noising of ``x`` (n,) or (n, k); see :func:`denoise_full`.

    Returns
    -------
    ndarray, shape of ``x``
    """
    return denoise_full(x, wavelet, level, rule, mode, sigma, ti, ext_mode).y


class StreamingDenoiser:
    """Wavelet threshold de-noising of a stream by overlapping blocks.

    Parameters
    ----------
    wavelet, level, rule, mode, sigma, ti, ext_mode
        As :func:`denoise`.
    hop : int, optional
        New samples per block H, a positive multiple of ``2^level``. Default
        ``8 E`` rounded up to a multiple of ``2^level`` (each sample is transformed
        ``B / H`` <= 1.25 times). Smaller means less latency and more work.
    n_channels : int, optional
        Channel count; otherwise fixed by the first non-empty batch.

    Attributes
    ----------
    edge : int
        E, samples discarded at each side of a block (:func:`edge_samples`).
    hop, block : int
        H and B = H + 2 E, samples.
    latency_samples : int
        Largest number of later samples that must arrive before a sample is emitted:
        ``B - 1``, reached by the first sample of a stream; afterwards at most
        ``steady_latency_samples = E + H - 1`` and at least E. The output values are not
        shifted in time, only emitted late.
    n_replaced : int
        Non-finite input values held (last finite value of the channel; 0.0 before one).
    n_passthrough : int
        Samples emitted un-denoised because the whole stream was shorter than one
        decomposition of depth ``level`` needs (``2^level (L - 1)`` samples).

    Notes
    -----
    ``process`` returns the samples that became final, time first: 0 rows until the first
    block is complete, then ``E + H`` rows, then H rows each time a block completes (several
    blocks at once for a long batch); ``flush`` returns the rest. Over the stream the output
    has exactly as many rows as the input, in order. :class:`imuflow.dsp.timing.TimedStream` pairs
    them with their input timestamps.
    """

    output_shift_ns = 0  # output samples are not delayed in content, only emitted late

    def __init__(self, wavelet="db5", level: int = 4, rule="universal", mode: str = "soft",
                 sigma="level-independent", ti: bool = False, hop: int | None = None,
                 ext_mode: str = "symmetric", n_channels: int | None = None):
        w, level, rule, sig, ti = _validate(wavelet, level, rule, mode, sigma, ti, ext_mode)
        self.wavelet, self.level, self.rule, self.mode = w, level, rule, mode
        self.sigma, self.ti, self.ext_mode = sig, ti, ext_mode
        self.edge = edge_samples(w, level)
        p = 2 ** level
        if hop is None:
            hop = max(p, -(-8 * self.edge // p) * p)
        if isinstance(hop, bool) or int(hop) != hop or hop < p or hop % p:
            raise ValueError(f"hop must be a positive multiple of 2^level = {p} samples, "
                             f"got {hop!r}")
        self.hop = int(hop)
        self.block = self.hop + 2 * self.edge
        check_level(level, self.block, w)  # always true for this block; kept as the guard
        self.min_length = 2 ** level * (w.dec_len - 1)
        self.latency_samples = self.block - 1
        self.steady_latency_samples = self.edge + self.hop - 1
        self._k = n_channels
        self.reset()

    def delay_ns(self, fs_hz: float) -> int:
        """Worst-case latency ``latency_samples / fs_hz``, ns."""
        return int(round(self.latency_samples * 1e9 / fs_hz))

    def reset(self) -> None:
        """Start a new stream (after a gap or a change of rate), dropping pending samples;
        the counters ``n_replaced`` and ``n_passthrough`` are kept."""
        self._buf = None
        self._fill = 0           # rows in the buffer
        self._start = 0          # stream index of buffer row 0 (= next window start)
        self._emitted = 0        # stream index of the next sample to emit
        self._total = 0          # samples received
        self._last = None if self._k is None else np.zeros(self._k)
        self._one_d = None
        self.n_replaced = getattr(self, "n_replaced", 0)
        self.n_passthrough = getattr(self, "n_passthrough", 0)

    def _windows(self, x):
        """x (nw, k, B) -> y (nw, k, B)"""
        return _core(x, self.wavelet, self.level, self.rule, self.mode, self.sigma, self.ti,
                     self.ext_mode)[0]

    def process(self, x) -> np.ndarray:
        """Add a batch (n, k) or (n,) (n may be 0); return the samples now final, (m, k)
        or (m,)."""
        x_in = np.asarray(x, dtype=float)
        one_d = x_in.ndim == 1
        if x_in.ndim not in (1, 2):
            raise ValueError(f"a batch must be an (n,) or (n, k) array, got shape {x_in.shape}")
        x2 = x_in[:, None] if one_d else x_in
        if self._one_d is None and x2.shape[0] > 0:
            self._one_d = one_d
        if self._k is None:
            if x2.shape[0] == 0:
                return x_in.copy()
            self._k = x2.shape[1]
            self._last = np.zeros(self._k)
        if x2.shape[1] != self._k:
            raise ValueError(f"a batch must have {self._k} channels like the first one, "
                             f"got shape {x_in.shape}")
        x2, self._last, nbad = hold_nonfinite(x2, self._last)
        self.n_replaced += nbad
        self._append(x2)
        y = self._run()
        return y[:, 0] if one_d else y

    def _append(self, x2):
        n = x2.shape[0]
        if self._buf is None:
            self._buf = np.empty((max(2 * self.block, n + self.block), self._k))
        if self._fill + n > self._buf.shape[0]:
            nb = np.empty((max(2 * self._buf.shape[0], self._fill + n), self._k))
            nb[:self._fill] = self._buf[:self._fill]
            self._buf = nb
        self._buf[self._fill:self._fill + n] = x2
        self._fill += n
        self._total += n

    def _run(self):
        B, H, E = self.block, self.hop, self.edge
        k = self._k if self._k is not None else 1
        if self._fill < B:
            return np.empty((0, k))
        nw = (self._fill - B) // H + 1
        if nw == 1:
            win = self._buf[:B].T[None]
        else:
            win = np.lib.stride_tricks.sliding_window_view(self._buf[:(nw - 1) * H + B], B,
                                                           axis=0)[::H]  # (nw, k, B)
        y = self._windows(np.ascontiguousarray(win))
        out = y[:, :, E:E + H].transpose(0, 2, 1).reshape(nw * H, k)
        if self._start == 0:
            out = np.concatenate([y[0, :, :E].T, out], axis=0)
        self._emitted = self._start + nw * H + E
        # keep from the next window start
        drop = nw * H
        rest = self._fill - drop
        self._buf[:rest] = self._buf[drop:self._fill]
        self._fill = rest
        self._start += drop
        return out

    def flush(self) -> np.ndarray:
        """End of stream: return the samples not yet emitted, (m, k) or (m,); then start a new
        stream (the counters are kept).

        The last window is ``[start, end of stream)`` with ``start`` the next window start,
        so it keeps a margin of at least E samples before the first sample it emits; a stream
        shorter than one block is de-noised as one window (or passed through, counted in
        ``n_passthrough``, if shorter than ``2^level (L - 1)`` samples)."""
        k = self._k if self._k is not None else 1
        out = np.empty((0, k))
        if self._total > self._emitted:
            win = self._buf[:self._fill]  # stream samples [start, total)
            first = self._emitted - self._start
            if self._fill < self.min_length:
                out = win[first:].copy()
                self.n_passthrough += out.shape[0]
            else:
                out = self._windows(np.ascontiguousarray(win.T)[None])[0].T[first:]
        one_d = self._one_d
        self.reset()
        return out[:, 0] if one_d else out

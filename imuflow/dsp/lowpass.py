"""Optimal FIR low-pass prefilter, vibration notches and their streaming forms.

The paper (Ma, Zheng & Wu 2007, section 3) removes the short-term errors that lie above the
upper edge of the motion band with an "optimal" low-pass filter before the strapdown
mechanization. Here "optimal" is taken in its two classical senses:

- ``method="remez"``: minimax (equiripple) error, Parks-McClellan exchange algorithm
  (Parks & McClellan 1972; :func:`scipy.signal.remez`), error weights ``1/dp`` and ``1/ds``
  and a narrow band ``[0, passband/50]`` weighted 100 that holds the DC gain at 1;
- ``method="firls"``: least-squares error, the design of :func:`scipy.signal.firls`
  (:func:`firls_lowpass`, tested equal to it), squared-error weights ``1/dp^2``, ``1/ds^2``.

Specification (all frequencies in Hz at the sensor rate ``fs_hz``):

- passband ``[0, passband_hz]`` with peak-to-peak ripple ``ripple_db`` about unity gain, i.e.
  ``| |H| - 1 | <= dp`` with ``dp = (10^(r/20) - 1) / (10^(r/20) + 1)``;
- stopband ``[stopband_hz, fs/2]`` with attenuation ``attenuation_db`` relative to unity gain
  (``-20 log10 max|H|``), i.e. ``ds = 10^(-A/20)``.

The length is first estimated with Herrmann's formula for equiripple low-pass filters
(Herrmann, Rabiner & Chan 1973, the estimate MATLAB's ``firpmord`` uses), then searched: each
design is measured with :func:`scipy.signal.freqz` on a dense grid of both bands
(:func:`measure_lowpass`); from the estimate the length is shortened while the design still
meets the specification, or else lengthened (every odd length up to 1.5 times the estimate,
then 5 % steps scanned back), so the returned filter is the shortest odd length found that
meets it (meeting it is not monotonic in N for a fixed weighting, least squares especially). ``max_taps`` caps the search; if the cap prevents
meeting the specification a ``ValueError`` (or, with ``on_cap="warn"``, a ``RuntimeWarning``
and the capped design) says what was reached.

DC gain: the taps are scaled so that ``sum(h) = 1`` exactly. An equiripple design has its
DC gain anywhere in ``1 +- dp`` (0.6 % for 0.1 dB), which on an accelerometer reading gravity
would be a bias of about 6 mg; the normalised design is measured and lengthened like any
other, so it still meets the ripple specification.

Phase:

- ``phase="linear"``: odd length N (type I), so the delay is exactly ``(N - 1) / 2`` samples
  at every frequency and timestamps are compensated by an integer number of samples.
- ``phase="minimum"``: a linear-phase prototype of the same length converted with
  :func:`scipy.signal.minimum_phase` (homomorphic, ``half=False``: same length, same
  magnitude), then measured again. Its group delay depends on frequency; the delay used for
  timestamp compensation is the group delay at DC, ``tau(0) = sum(n h[n]) / sum(h[n])``
  samples (exact for an FIR with non-zero DC gain), which is what slow motion content sees.
  The report also gives the mean and maximum group delay over the passband.

Streaming: :class:`StreamingFir` and :class:`StreamingNotch` keep explicit state (scipy's
``zi``); a stream of batches gives the result of filtering the whole signal at once.
Non-finite samples (NaN, +-Inf) are replaced by the last finite value of the same channel
(0.0 before the first one) and counted in ``n_replaced``; see
:func:`imuflow.dsp.repair.hold_nonfinite`. :class:`imuflow.dsp.timing.TimedStream` pairs their
output with sensor time (minus ``output_shift_ns``) and restarts them at gaps.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy import signal

from imuflow.dsp.repair import hold_nonfinite

__all__ = [
    "FirDesign",
    "design_lowpass",
    "measure_lowpass",
    "herrmann_numtaps",
    "firls_lowpass",
    "design_notch",
    "sos_dc_delay_samples",
    "StreamingFir",
    "StreamingNotch",
    "notch_sections",
    "DynamicNotch",
]

METHODS = ("remez", "firls")
PHASES = ("linear", "minimum")

# Above this many taps and this batch length the FIR is applied by FFT convolution
# (O(log N) per sample); below, scipy.signal.lfilter with zi. Both update the same zi.
_FFT_MIN_TAPS = 128
_FFT_MIN_BATCH = 256


def ripple_to_deviation(ripple_db: float) -> float:
    """Passband deviation ``dp`` for a peak-to-peak ripple in dB."""
    g = 10.0 ** (ripple_db / 20.0)
    return (g - 1.0) / (g + 1.0)


def attenuation_to_deviation(attenuation_db: float) -> float:
    """Stopband deviation ``ds`` (linear gain) for an attenuation in dB below unity."""
    return 10.0 ** (-attenuation_db / 20.0)


def herrmann_numtaps(fs_hz: float, passband_hz: float, stopband_hz: float,
                     ripple_db: float, attenuation_db: float) -> int:
    """Odd length estimated by Herrmann's formula for an equiripple low-pass.

    Herrmann, Rabiner & Chan, "Practical design rules for optimum finite impulse response
    low-pass digital filters", Bell Syst. Tech. J. 52(6), 1973:
    ``N = D(dp, ds) / df - f(dp, ds) df + 1`` with ``df = (stopband - passband) / fs``.

    Returns
    -------
    int
        Estimated number of taps, rounded up to an odd number, at least 3.
    """
    dp = ripple_to_deviation(ripple_db)
    ds = attenuation_to_deviation(attenuation_db)
    d1, d2 = math.log10(dp), math.log10(ds)
    d_inf = ((5.309e-3 * d1 * d1 + 7.114e-2 * d1 - 4.761e-1) * d2
             - (2.66e-3 * d1 * d1 + 5.941e-1 * d1 + 4.278e-1))
    f_k = 11.01217 + 0.51244 * (d1 - d2)
    df = (stopband_hz - passband_hz) / fs_hz
    n = int(math.ceil(d_inf / df - f_k * df + 1.0))
    n = max(n, 3)
    return n if n % 2 else n + 1


def _band_peak(taps, fs_hz, f_lo, f_hi, fn, f_grid, h_grid):
    """max of fn(H(f)) over [f_lo, f_hi]: the FFT grid points in the band and both edges,
    then the 8 largest local maxima refined on a 65-point grid between their neighbours."""
    sel = (f_grid > f_lo) & (f_grid < f_hi)
    _, h_edges = signal.freqz(taps, worN=np.array([f_lo, f_hi]), fs=fs_hz)
    f = np.concatenate([[f_lo], f_grid[sel], [f_hi]])
    v = fn(np.concatenate([h_edges[:1], h_grid[sel], h_edges[1:]]))
    n_pts = f.size
    interior = np.nonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:]))[0] + 1
    cand = np.concatenate([interior, [0, n_pts - 1]])
    cand = cand[np.argsort(v[cand])[::-1][:8]]
    best = float(v.max())
    for i in cand:
        a, b = f[max(i - 1, 0)], f[min(i + 1, n_pts - 1)]
        _, hh = signal.freqz(taps, worN=np.linspace(a, b, 65), fs=fs_hz)
        best = max(best, float(fn(hh).max()))
    return best


def measure_lowpass(taps, fs_hz: float, passband_hz: float, stopband_hz: float):
    """Measure passband ripple and stopband attenuation of an FIR with ``scipy.signal.freqz``.

    Both bands are sampled at 32 points per ``fs / N`` and the largest local maxima refined,
    so the peaks are found to about 1e-4 relative.

    Parameters
    ----------
    taps : array_like (N,)
        FIR coefficients.
    fs_hz, passband_hz, stopband_hz : float
        Sample rate and band edges, Hz.

    Returns
    -------
    ripple_db : float
        Peak-to-peak passband ripple about unity gain, dB: ``20 log10((1 + d) / (1 - d))`` with
        ``d = max | |H| - 1 |`` over ``[0, passband_hz]`` (for an equiripple filter this is
        ``20 log10(max|H| / min|H|)``; unlike that ratio it also fails a filter whose gain is
        flat but not 1).
    attenuation_db : float
        ``-20 log10(max|H|)`` over ``[stopband_hz, fs/2]``, dB below unity gain.
    """
    taps = np.asarray(taps, dtype=float)
    n_grid = max(4096, 2 ** int(math.ceil(math.log2(16 * taps.size))))  # 32 points per fs/N
    f_grid, h_grid = signal.freqz(taps, worN=n_grid, fs=fs_hz)
    dev = _band_peak(taps, fs_hz, 0.0, passband_hz, lambda h: np.abs(np.abs(h) - 1.0),
                     f_grid, h_grid)
    stop = _band_peak(taps, fs_hz, stopband_hz, fs_hz / 2, np.abs, f_grid, h_grid)
    ripple = 20.0 * math.log10((1.0 + dev) / (1.0 - dev)) if dev < 1.0 else math.inf
    att = -20.0 * math.log10(max(stop, 1e-300))
    return ripple, att


def _dc_delay(taps) -> float:
    n = np.arange(taps.size)
    s = taps.sum()
    if abs(s) < 1e-12 * np.abs(taps).sum():
        raise ValueError("the FIR has zero DC gain: its DC group delay is undefined")
    return float((n * taps).sum() / s)


@dataclass(frozen=True)
class FirDesign:
    """A designed FIR low-pass and its measured performance.

    Attributes
    ----------
    taps : ndarray (N,)
        Coefficients, ``sum(taps) == 1`` (unity DC gain).
    fs_hz, passband_hz, stopband_hz : float
        Sample rate and band edges, Hz.
    ripple_db, attenuation_db : float
        The specification: peak-to-peak passband ripple and stopband attenuation, dB.
    method, phase : str
        ``"remez"`` or ``"firls"``; ``"linear"`` or ``"minimum"``.
    delay_samples : float
        Delay used for timestamp compensation, samples: ``(N - 1) / 2`` for linear phase, the
        group delay at DC for minimum phase.
    measured_ripple_db, measured_attenuation_db : float
        Measured with :func:`measure_lowpass` (``scipy.signal.freqz``), dB.
    meets_spec : bool
        Whether the measurements meet the specification (False only with ``on_cap="warn"``).
    passband_group_delay_samples : tuple(float, float)
        Mean and maximum group delay over the passband, samples.
    """

    taps: np.ndarray = field(repr=False)
    fs_hz: float
    passband_hz: float
    stopband_hz: float
    ripple_db: float
    attenuation_db: float
    method: str
    phase: str
    delay_samples: float
    measured_ripple_db: float
    measured_attenuation_db: float
    meets_spec: bool
    passband_group_delay_samples: tuple = (0.0, 0.0)

    @property
    def numtaps(self) -> int:
        """Number of taps N."""
        return int(self.taps.size)

    @property
    def delay_s(self) -> float:
        """Compensated delay, s."""
        return self.delay_samples / self.fs_hz

    @property
    def delay_ns(self) -> int:
        """Compensated delay, integer ns (subtract from the timestamps of the output)."""
        return int(round(self.delay_samples * 1e9 / self.fs_hz))

    def frequency_response(self, n: int = 1024):
        """Frequency response on ``n`` points of ``[0, fs/2]``.

        Returns
        -------
        f_hz : ndarray (n,)
        gain_db : ndarray (n,)
            ``20 log10 |H|``, dB (floored at -300 dB).
        """
        f, h = signal.freqz(self.taps, worN=n, fs=self.fs_hz)
        return f, 20.0 * np.log10(np.maximum(np.abs(h), 1e-15))

    def report(self) -> dict:
        """Design report as plain numbers: taps, delays (samples, ms), measured ripple and
        attenuation (dB)."""
        return {
            "method": self.method,
            "phase": self.phase,
            "fs_hz": self.fs_hz,
            "passband_hz": self.passband_hz,
            "stopband_hz": self.stopband_hz,
            "taps": self.numtaps,
            "delay_samples": self.delay_samples,
            "delay_ms": self.delay_s * 1e3,
            "passband_group_delay_mean_samples": self.passband_group_delay_samples[0],
            "passband_group_delay_max_samples": self.passband_group_delay_samples[1],
            "spec_ripple_db": self.ripple_db,
            "spec_attenuation_db": self.attenuation_db,
            "measured_ripple_db": self.measured_ripple_db,
            "measured_attenuation_db": self.measured_attenuation_db,
            "meets_spec": self.meets_spec,
        }

    def describe(self) -> str:
        """One-line human-readable report."""
        r = self.report()
        return (f"{r['method']}/{r['phase']} low-pass {r['passband_hz']:g}/{r['stopband_hz']:g}"
                f" Hz at {r['fs_hz']:g} Hz: {r['taps']} taps, delay {r['delay_samples']:.2f}"
                f" samples ({r['delay_ms']:.2f} ms), ripple {r['measured_ripple_db']:.4f} dB"
                f" (spec {r['spec_ripple_db']:g}), attenuation"
                f" {r['measured_attenuation_db']:.1f} dB (spec {r['spec_attenuation_db']:g})"
                + ("" if r["meets_spec"] else " -- DOES NOT MEET SPEC"))


def _check_spec(fs_hz, passband_hz, stopband_hz, ripple_db, attenuation_db, method, phase,
                max_taps, on_cap):
    if not (np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be a positive number of Hz, got {fs_hz!r}")
    if not (0 < passband_hz < stopband_hz < fs_hz / 2):
        raise ValueError("need 0 < passband_hz < stopband_hz < fs_hz/2; got passband_hz="
                         f"{passband_hz!r}, stopband_hz={stopband_hz!r}, fs_hz={fs_hz!r}")
    if not (0 < ripple_db < 20):
        raise ValueError(f"ripple_db must be in (0, 20) dB peak-to-peak, got {ripple_db!r}")
    if not (0 < attenuation_db <= 300):
        raise ValueError(f"attenuation_db must be in (0, 300] dB, got {attenuation_db!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if phase not in PHASES:
        raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
    if int(max_taps) != max_taps or max_taps < 3:
        raise ValueError(f"max_taps must be an integer >= 3, got {max_taps!r}")
    if on_cap not in ("raise", "warn"):
        raise ValueError(f"on_cap must be 'raise' or 'warn', got {on_cap!r}")


def _prototype(numtaps, fs_hz, fp, fst, dp, ds, method):
    bands = [0.0, fp, fst, fs_hz / 2]
    if method == "remez":
        # minimax: weights 1/deviation make the weighted peak errors equal; a narrow band
        # [0, fp/50] weighted 100 keeps the DC gain at 1 so that normalising it exactly
        # costs almost no length (plain normalisation cost up to 30 % more taps on trials)
        e = 0.02 * fp
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # non-convergence is caught by the measurement
            return signal.remez(numtaps, [0.0, e, 1.001 * e, fp, fst, fs_hz / 2],
                                [1.0, 1.0, 0.0], weight=[100.0, 1.0, dp / ds], fs=fs_hz,
                                maxiter=100)
    # least squares weighs squared errors: 1/deviation^2 (needed the fewest taps on trials)
    return firls_lowpass(numtaps, fp / fs_hz, fst / fs_hz, (dp / ds) ** 2)


def firls_lowpass(numtaps: int, f_pass: float, f_stop: float, stop_weight: float) -> np.ndarray:
    """Least-squares linear-phase low-pass, the design of :func:`scipy.signal.firls`.

    Minimises ``int_0^fp (A - 1)^2 df + w int_fs^0.5 A^2 df`` over the zero-phase amplitude
    ``A(f) = sum_k a_k cos(2 pi k f)`` of an odd-length filter (f in cycles/sample), by the
    normal equations with ``int cos(2 pi m f) df = f sinc(2 m f)``. Equal to
    ``scipy.signal.firls(numtaps, [0, fp, fs, .5], [1, 1, 0, 0], weight=[1, w], fs=1)``;
    solved here with :func:`numpy.linalg.solve` because scipy 1.17's positive-definite solve
    took anywhere from 1 ms to 200 ms per call on this machine.

    Parameters
    ----------
    numtaps : int
        Odd length N.
    f_pass, f_stop : float
        Band edges, cycles/sample (0 < f_pass < f_stop < 0.5).
    stop_weight : float
        Weight of the stopband squared error relative to the passband.

    Returns
    -------
    ndarray (N,)
    """
    if numtaps % 2 == 0:
        raise ValueError("numtaps must be odd")
    m = (numtaps - 1) // 2
    k = np.arange(m + 1)

    def icos(freq, order):  # int_0^freq cos(2 pi order f) df
        return freq * np.sinc(2.0 * order * freq)

    def band(f1, f2, order):
        return icos(f2, order) - icos(f1, order)

    d = np.subtract.outer(k, k)
    s_ = np.add.outer(k, k)
    q = np.zeros((m + 1, m + 1))
    for (f1, f2), w in (((0.0, f_pass), 1.0), ((f_stop, 0.5), stop_weight)):
        q += w * 0.5 * (band(f1, f2, d) + band(f1, f2, s_))
    b = band(0.0, f_pass, k)
    a = np.linalg.solve(q, b)
    return np.concatenate([a[:0:-1] / 2.0, [a[0]], a[1:] / 2.0])


def design_lowpass(fs_hz: float, passband_hz: float, stopband_hz: float,
                   ripple_db: float = 0.1, attenuation_db: float = 60.0, method: str = "remez",
                   phase: str = "linear", max_taps: int = 2001,
                   on_cap: str = "raise") -> FirDesign:
    """Design the shortest odd-length optimal FIR low-pass that meets a specification.

    Parameters
    ----------
    fs_hz : float
        Sample rate, Hz.
    passband_hz, stopband_hz : float
        Passband and stopband edges, Hz (``0 < passband < stopband < fs/2``).
    ripple_db : float
        Maximum peak-to-peak passband ripple, dB.
    attenuation_db : float
        Minimum stopband attenuation below unity gain, dB.
    method : {"remez", "firls"}
        Minimax (Parks-McClellan) or least-squares optimality.
    phase : {"linear", "minimum"}
        Linear phase (delay (N-1)/2) or minimum phase (less delay; see module docstring).
    max_taps : int
        Cap on the length.
    on_cap : {"raise", "warn"}
        What to do when the cap prevents meeting the specification: raise ``ValueError``, or
        warn and return the design at the cap (``meets_spec`` False).

    Returns
    -------
    FirDesign
    """
    _check_spec(fs_hz, passband_hz, stopband_hz, ripple_db, attenuation_db, method, phase,
                max_taps, on_cap)
    fs_hz, fp, fst = float(fs_hz), float(passband_hz), float(stopband_hz)
    dp = ripple_to_deviation(ripple_db)
    ds = attenuation_to_deviation(attenuation_db)
    cap = int(max_taps) if int(max_taps) % 2 else int(max_taps) - 1
    cache: dict[int, tuple] = {}

    def build(n):
        if n not in cache:
            h = _prototype(n, fs_hz, fp, fst, dp, ds, method)
            if phase == "minimum":
                n_fft = 2 ** int(math.ceil(math.log2(max(64 * n, 4096))))
                h = signal.minimum_phase(h, method="homomorphic", n_fft=n_fft, half=False)
            h = h / h.sum()  # unity DC gain exactly: bias and gravity pass unscaled
            rip, att = measure_lowpass(h, fs_hz, fp, fst)
            ok = bool(np.all(np.isfinite(h))) and rip <= ripple_db and att >= attenuation_db
            cache[n] = (h, rip, att, ok)
        return cache[n]

    n = min(herrmann_numtaps(fs_hz, fp, fst, ripple_db, attenuation_db), cap)
    if build(n)[3]:
        # shorten while it still meets the spec (the estimate is usually within a few taps)
        good = n
        while good - 2 >= 3 and build(good - 2)[3]:
            good -= 2
    else:
        # Meeting the spec is not monotonic in N for a fixed weighting (least squares
        # especially): scan every odd length up to 1.5 x the estimate, then grow by 5 % and
        # scan back the last step for the first length that meets it.
        good = None
        m = n
        lin_limit = min(cap, n + max(64, n // 2))
        while m < lin_limit:
            m += 2
            if build(m)[3]:
                good = m
                break
        bad = m
        while good is None and bad < cap:
            m = min(cap, bad + 2 * max(1, int(0.05 * bad) // 2))
            if build(m)[3]:
                good = next(k for k in range(bad + 2, m + 1, 2) if build(k)[3])
                break
            bad = m
        if good is None:
            h, rip, att, _ = build(cap)
            msg = (f"{method}/{phase} low-pass {fp:g}/{fst:g} Hz at fs={fs_hz:g} Hz cannot meet "
                   f"ripple {ripple_db:g} dB and attenuation {attenuation_db:g} dB within "
                   f"max_taps={max_taps}: at {cap} taps it reaches ripple {rip:.4f} dB and "
                   f"attenuation {att:.1f} dB; raise max_taps, widen the transition band or "
                   f"relax the specification")
            if on_cap == "raise":
                raise ValueError(msg)
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
            return _finish(h, fs_hz, fp, fst, ripple_db, attenuation_db, method, phase,
                           rip, att, False)
    h, rip, att, ok = build(good)
    return _finish(h, fs_hz, fp, fst, ripple_db, attenuation_db, method, phase, rip, att, ok)


def _finish(h, fs_hz, fp, fst, ripple_db, attenuation_db, method, phase, rip, att, ok):
    h = np.ascontiguousarray(h, dtype=float)
    if phase == "linear":
        delay = (h.size - 1) / 2.0
        gd = (delay, delay)
    else:
        delay = _dc_delay(h)
        w = np.linspace(0.0, fp, 256)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, g = signal.group_delay((h, [1.0]), w=w, fs=fs_hz)
        gd = (float(np.mean(g)), float(np.max(g)))
    return FirDesign(taps=h, fs_hz=fs_hz, passband_hz=fp, stopband_hz=fst, ripple_db=ripple_db,
                     attenuation_db=attenuation_db, method=method, phase=phase,
                     delay_samples=float(delay), measured_ripple_db=float(rip),
                     measured_attenuation_db=float(att), meets_spec=bool(ok),
                     passband_group_delay_samples=gd)


def design_notch(fs_hz: float, f0_hz, q: float = 10.0) -> np.ndarray:
    """Second-order IIR notch(es) as second-order sections.

    Parameters
    ----------
    fs_hz : float
        Sample rate, Hz.
    f0_hz : float or sequence of float
        Notch frequency (frequencies), Hz, each in ``(0, fs/2)``; several give a cascade.
    q : float
        Quality factor ``f0 / bandwidth(-3 dB)``.

    Returns
    -------
    sos : ndarray (n_notches, 6)
        Sections for :func:`scipy.signal.sosfilt` (:func:`scipy.signal.iirnotch`, unity DC gain).
    """
    if not (np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be a positive number of Hz, got {fs_hz!r}")
    f0s = np.atleast_1d(np.asarray(f0_hz, dtype=float))
    if f0s.ndim != 1 or f0s.size == 0:
        raise ValueError("f0_hz must be a frequency or a non-empty sequence of frequencies, Hz")
    if not np.all((f0s > 0) & (f0s < fs_hz / 2)):
        raise ValueError(f"every f0_hz must be in (0, fs_hz/2) = (0, {fs_hz / 2:g}), got {f0s}")
    if not (np.isfinite(q) and q > 0):
        raise ValueError(f"q must be positive, got {q!r}")
    secs = []
    for f0 in f0s:
        b, a = signal.iirnotch(f0, q, fs=fs_hz)
        secs.append(np.concatenate([b, a]))
    return np.array(secs)


def sos_dc_delay_samples(sos) -> float:
    """Group delay at DC of a cascade of sections, samples: sum over sections of
    ``sum(k b_k)/sum(b_k) - sum(k a_k)/sum(a_k)``."""
    sos = np.atleast_2d(np.asarray(sos, dtype=float))
    k = np.arange(3)
    b, a = sos[:, :3], sos[:, 3:]
    return float(np.sum((b @ k) / b.sum(1) - (a @ k) / a.sum(1)))


def _as_2d(x, k):
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        if k not in (None, 1):
            raise ValueError(f"a batch must have shape (n, {k}) like the first one, got {x.shape}")
        x = x[:, None]
    if x.ndim != 2:
        raise ValueError(f"a batch must be an (n,) or (n, k) array, got shape {x.shape}")
    if k is not None and x.shape[1] != k:
        raise ValueError(f"a batch must have {k} channels (as the first one), got {x.shape[1]}")
    return x


class _ChannelStream:
    """The batch prologue the streaming filters share: the channel count is fixed by the first
    non-empty batch, non-finite values are held at the channel's last finite value (counted in
    ``n_replaced``), and the first samples of a stream are flagged for a steady start."""

    def _begin(self, x):
        """(x as float, x as (n, k) or None when there is nothing to filter, first batch?)."""
        x_in = np.asarray(x, dtype=float)
        x2 = _as_2d(x_in, self._k)
        if self._k is None:
            if x2.shape[0] == 0:
                return x_in, None, False
            self._k = x2.shape[1]
            self.reset()
        x2, self._last, nbad = hold_nonfinite(x2, self._last)
        self.n_replaced += nbad
        if x2.shape[0] == 0:
            return x_in, None, False
        first, self._fresh = self._fresh, False
        return x_in, x2, first


class StreamingFir(_ChannelStream):
    """FIR filter applied batch by batch with explicit state.

    ``process`` on consecutive batches returns ``scipy.signal.lfilter(taps, 1, x, axis=0)`` of
    the concatenated signal (to rounding, about 1e-15 relative; the state is lfilter's ``zi``
    whichever of the two paths -- lfilter with zi, or FFT convolution for long filters and
    batches -- computes a batch). Vectorised over channels.

    Parameters
    ----------
    design : FirDesign or array_like (N,)
        The filter. With raw taps give ``fs_hz``; the delay is then (N-1)/2 for symmetric
        taps, otherwise the group delay at DC.
    fs_hz : float, optional
        Sample rate, Hz (taken from the design when it is a :class:`FirDesign`).
    n_channels : int, optional
        Channel count; otherwise fixed by the first non-empty batch.
    initial : {"zero", "steady"}
        State at the start of a stream (and after :meth:`reset`): ``"zero"`` is lfilter's
        default (the output rises from 0 over N samples); ``"steady"`` assumes the signal
        was constant at its first sample before (``zi = lfilter_zi(taps, 1) * x[0]``), which
        avoids a start-up transient on signals with a large mean such as accelerometers
        reading gravity. Either way the stream equals ``lfilter`` with that ``zi``.

    Attributes
    ----------
    delay_samples : float
        Delay of the output content, samples.
    delay_ns : int
        The same in ns: the output sample at index i shows the input at time ``t[i] - delay_ns``
        (subtract it from the timestamps; :class:`imuflow.dsp.timing.TimedStream` does).
    n_replaced : int
        Non-finite input values replaced by the last finite value of their channel so far.
    """

    def __init__(self, design, fs_hz: float | None = None, n_channels: int | None = None,
                 initial: str = "zero"):
        if initial not in ("zero", "steady"):
            raise ValueError(f"initial must be 'zero' or 'steady', got {initial!r}")
        self.initial = initial
        if isinstance(design, FirDesign):
            taps = design.taps
            fs_hz = design.fs_hz if fs_hz is None else fs_hz
            delay = design.delay_samples
        else:
            taps = np.asarray(design, dtype=float)
            if taps.ndim != 1 or taps.size == 0 or not np.all(np.isfinite(taps)):
                raise ValueError("taps must be a non-empty 1-D array of finite numbers")
            delay = ((taps.size - 1) / 2.0 if np.allclose(taps, taps[::-1], rtol=0,
                                                          atol=1e-14 * np.abs(taps).max())
                     else _dc_delay(taps))
        if fs_hz is None or not (np.isfinite(fs_hz) and fs_hz > 0):
            raise ValueError(f"fs_hz must be a positive number of Hz, got {fs_hz!r}")
        self.taps = np.ascontiguousarray(taps, dtype=float)
        self.fs_hz = float(fs_hz)
        self.delay_samples = float(delay)
        self.delay_ns = int(round(self.delay_samples * 1e9 / self.fs_hz))
        self.output_shift_ns = self.delay_ns
        self._k = n_channels
        self._h2 = self.taps[:, None]
        self._zi_unit = signal.lfilter_zi(self.taps, 1.0)[:, None] if self.taps.size > 1 else None
        self.reset()

    def reset(self) -> None:
        """Forget the signal history (initial state again), e.g. after a gap or a change of
        rate. ``n_replaced`` is kept."""
        self._zi = None if self._k is None else np.zeros((self.taps.size - 1, self._k))
        self._last = None if self._k is None else np.zeros(self._k)
        self._fresh = True
        self.n_replaced = getattr(self, "n_replaced", 0)

    @property
    def zi(self) -> np.ndarray | None:
        """Current state, as ``scipy.signal.lfilter``'s ``zi`` (N-1, k)."""
        return self._zi

    def process(self, x) -> np.ndarray:
        """Filter a batch.

        Parameters
        ----------
        x : array_like (n, k) or (n,)
            Samples, any unit; n may be 0.

        Returns
        -------
        ndarray, same shape as ``x``
        """
        x_in, x2, first = self._begin(x)
        if x2 is None:
            return np.empty(x_in.shape)
        n = x2.shape[0]
        if first and self.initial == "steady" and self._zi_unit is not None:
            self._zi = self._zi_unit * x2[0][None, :]
        m = self.taps.size - 1
        if self.taps.size >= _FFT_MIN_TAPS and n >= _FFT_MIN_BATCH:
            full = signal.fftconvolve(x2, self._h2, axes=0)  # (n + m, k)
            full[:m] += self._zi
            y = full[:n]
            self._zi = full[n:].copy()
        elif m == 0:
            y = x2 * self.taps[0]
        else:
            y, self._zi = signal.lfilter(self.taps, 1.0, x2, axis=0, zi=self._zi)
        return y.reshape(x_in.shape) if x_in.ndim == 1 else y


class StreamingNotch(_ChannelStream):
    """Cascade of IIR sections (e.g. :func:`design_notch`) applied batch by batch.

    ``process`` on consecutive batches returns ``scipy.signal.sosfilt(sos, x, axis=0)`` of the
    concatenated signal (``initial="steady"``: with ``zi = sosfilt_zi(sos) * x[0]``).
    ``retune`` changes the coefficients (a dynamic notch following the
    vibration peaks) keeping the state, which gives a short transient.

    Attributes
    ----------
    delay_samples : float
        Group delay at DC, samples (:func:`sos_dc_delay_samples`).
    delay_ns, output_shift_ns : int
        The same in ns (the timestamp shift that :class:`imuflow.dsp.timing.TimedStream` applies).
    n_replaced : int
        Non-finite input values held (last finite value of the channel).
    """

    def __init__(self, sos, fs_hz: float, n_channels: int | None = None,
                 initial: str = "zero"):
        if not (np.isfinite(fs_hz) and fs_hz > 0):
            raise ValueError(f"fs_hz must be a positive number of Hz, got {fs_hz!r}")
        if initial not in ("zero", "steady"):
            raise ValueError(f"initial must be 'zero' or 'steady', got {initial!r}")
        self.initial = initial
        self.fs_hz = float(fs_hz)
        self._k = n_channels
        self._set(sos)
        self.reset()

    def _set(self, sos):
        sos = np.atleast_2d(np.asarray(sos, dtype=float))
        if sos.ndim != 2 or sos.shape[1] != 6 or sos.shape[0] == 0:
            raise ValueError(f"sos must have shape (n_sections, 6), got {sos.shape}")
        if not np.allclose(sos[:, 3], 1.0):
            raise ValueError("sos sections must be normalised with a0 = 1")
        self.sos = sos
        self.delay_samples = sos_dc_delay_samples(sos)
        self.delay_ns = int(round(self.delay_samples * 1e9 / self.fs_hz))
        self.output_shift_ns = self.delay_ns

    def reset(self) -> None:
        """Initial state again (``n_replaced`` is kept)."""
        self._zi = None if self._k is None else np.zeros((self.sos.shape[0], 2, self._k))
        self._last = None if self._k is None else np.zeros(self._k)
        self._fresh = True
        self.n_replaced = getattr(self, "n_replaced", 0)

    def retune(self, sos) -> None:
        """Replace the sections; the state is kept if the section count is unchanged."""
        n_old = self.sos.shape[0]
        self._set(sos)
        if self._zi is not None and self.sos.shape[0] != n_old:
            self._zi = np.zeros((self.sos.shape[0], 2, self._k))

    def process(self, x) -> np.ndarray:
        """Filter a batch (n, k) or (n,); n may be 0. Returns the same shape."""
        x_in, x2, first = self._begin(x)
        if x2 is None:
            return np.empty(x_in.shape)
        if first and self.initial == "steady":
            self._zi = signal.sosfilt_zi(self.sos)[:, :, None] * x2[0][None, None, :]
        y, self._zi = signal.sosfilt(self.sos, x2, axis=0, zi=self._zi)
        return y.reshape(x_in.shape) if x_in.ndim == 1 else y


def notch_sections(fs_hz: float, f0_hz, q) -> np.ndarray:
    """Second-order notches at ``f0_hz`` as sections, vectorised: the design of
    :func:`scipy.signal.iirnotch` (``w0 = 2 pi f0 / fs``, bandwidth ``w0 / Q``,
    ``beta = tan(bw / 2)``, ``g = 1 / (1 + beta)``, ``b = g [1, -2 cos w0, 1]``,
    ``a = [1, -2 g cos w0, 2 g - 1]``). A NaN frequency gives the identity section (a notch
    switched off).

    Returns
    -------
    sos : ndarray (len(f0_hz), 6)
    """
    f0 = np.atleast_1d(np.asarray(f0_hz, dtype=float))
    w0 = 2.0 * np.pi * f0 / fs_hz
    g = 1.0 / (1.0 + np.tan(w0 / np.asarray(q, dtype=float) / 2.0))
    c = np.cos(w0)
    sos = np.column_stack([g, -2.0 * g * c, g, np.ones_like(g), -2.0 * g * c, 2.0 * g - 1.0])
    off = ~np.isfinite(f0)
    sos[off] = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    return sos


class DynamicNotch(_ChannelStream):
    """Notches whose centres follow target frequencies that change over the stream: vibration
    lines tracked in a spectrum, or a rotor speed and its harmonics (the dynamic notch and RPM
    filters of multirotor flight controllers).

    The stream is cut in blocks of ``block`` samples (counted over the whole stream, so the
    output does not depend on how it is batched); at the first sample of each block every
    centre moves toward that sample's target by at most ``slew_hz_s`` times the block's
    duration, within ``[f_min_hz, f_max_hz]`` (a first target is taken at once). The sections
    are then those of :func:`notch_sections` at the centres, run in sosfilt's transposed
    direct form II (compiled with numba), and their state is kept across the retuning, which
    is what keeps a slow retuning free of transients. A notch without a target yet is the
    identity; when it first gets one, its state is the steady state for that input (no step on
    a signal with a mean, such as gravity). Non-finite inputs are held (``n_replaced``).

    Parameters
    ----------
    fs_hz : float
        Sample rate, Hz.
    n_notches : int
        Number of notches (tracked lines times harmonics).
    q : float or array_like (n_notches,)
        Quality factor ``f0 / bandwidth(-3 dB)`` of each notch.
    f_min_hz, f_max_hz : float
        Frequency limits of the centres, Hz (``0 < f_min < f_max < fs/2``).
    slew_hz_s : float or array_like (n_notches,)
        Largest change of a centre per second, Hz/s.
    block : int
        Samples per retuning.
    n_channels : int, optional

    Attributes
    ----------
    centre_hz : ndarray (n_notches,)
        The centres now (NaN: no target yet).
    output_shift_ns : int
        Group delay at DC of the sections in use, ns (a fraction of a sample).
    """

    def __init__(self, fs_hz: float, n_notches: int, q=10.0, f_min_hz: float = 20.0,
                 f_max_hz: float | None = None, slew_hz_s=100.0, block: int = 8,
                 n_channels: int | None = None):
        if not (np.isfinite(fs_hz) and fs_hz > 0):
            raise ValueError(f"fs_hz must be a positive number of Hz, got {fs_hz!r}")
        f_max_hz = 0.45 * fs_hz if f_max_hz is None else float(f_max_hz)
        if not 0 < f_min_hz < f_max_hz < fs_hz / 2:
            raise ValueError(f"need 0 < f_min_hz < f_max_hz < fs/2 = {fs_hz / 2:g}; got "
                             f"{f_min_hz!r}, {f_max_hz!r}")
        if int(block) != block or block < 1 or int(n_notches) != n_notches or n_notches < 1:
            raise ValueError("block and n_notches must be integers >= 1")
        self.fs_hz = float(fs_hz)
        self.f_min_hz, self.f_max_hz = float(f_min_hz), f_max_hz
        self.q = np.broadcast_to(np.asarray(q, dtype=float), (int(n_notches),)).copy()
        self.slew_hz_s = np.broadcast_to(np.asarray(slew_hz_s, dtype=float), (int(n_notches),)).copy()
        self.block = int(block)
        self._k = n_channels
        self.centre_hz = np.full(int(n_notches), np.nan)
        self._targets = np.empty((0, int(n_notches)))
        self._coef = np.zeros((int(n_notches), 5))
        self._into = 0                  # samples into the current retuning block
        self.n_replaced = 0
        self.reset()

    @property
    def n_notches(self) -> int:
        return self.centre_hz.size

    @property
    def output_shift_ns(self) -> int:
        on = np.isfinite(self.centre_hz)
        if not on.any():
            return 0
        return int(round(sos_dc_delay_samples(notch_sections(self.fs_hz, self.centre_hz[on],
                                                             self.q[on])) * 1e9 / self.fs_hz))

    def reset(self) -> None:
        """Forget the signal (``zi``); the centres and the queued targets are kept."""
        self._zi = None if self._k is None else np.zeros((self.n_notches, 2, self._k))
        self._last = None if self._k is None else np.zeros(self._k)
        self._fresh = True

    def queue_targets(self, targets) -> None:
        """Targets of the next samples to be processed, a row per sample (n, n_notches), Hz
        (NaN: none, the centre holds). Samples beyond the queue keep the last row's targets."""
        t = np.asarray(targets, dtype=float).reshape(-1, self.n_notches)
        self._targets = np.concatenate([self._targets, t])

    def process(self, x) -> np.ndarray:
        """Filter a batch (n, k) or (n,), retuning every ``block`` samples of the stream."""
        x_in, x2, first = self._begin(x)
        if x2 is None:
            return np.empty(x_in.shape)
        n = x2.shape[0]
        if self._zi is None:
            self._zi = np.zeros((self.n_notches, 2, x2.shape[1]))
        q = self._targets
        if q.shape[0] >= n:
            tq, self._targets = q[:n], (q[n:] if q.shape[0] > n else q[-1:])
        else:               # past the queue: the last targets hold (none yet: NaN)
            fill = q[-1:] if q.shape[0] else np.full((1, self.n_notches), np.nan)
            tq = np.concatenate([q, np.repeat(fill, n - q.shape[0], axis=0)])
            self._targets = fill
        y, self._into = _notch_kernel(np.ascontiguousarray(x2), np.ascontiguousarray(tq),
                                      self.centre_hz, self._coef, self._zi, self.q,
                                      self.slew_hz_s * self.block / self.fs_hz, self.f_min_hz,
                                      self.f_max_hz, self.fs_hz, self.block, self._into)
        return y.reshape(x_in.shape) if x_in.ndim == 1 else y


@numba.njit(cache=True, nogil=True)
def _notch_kernel(x, targets, centre, coef, zi, q, slew_step, f_min, f_max, fs, block, into):
    """The time-varying notch cascade of :class:`DynamicNotch`, in place on ``centre``,
    ``coef`` (m, 5: b0 b1 b2 a1 a2) and ``zi`` (m, 2, k); sections in the transposed direct
    form II of scipy.signal.sosfilt, retuned at the first sample of each block."""
    n, k = x.shape
    m = centre.size
    y = np.empty_like(x)
    for i in range(n):
        if into == 0:
            for j in range(m):
                t = targets[i, j]
                if t != t:
                    continue                       # no target: the centre holds
                t = min(max(t, f_min), f_max)
                new = centre[j] != centre[j]
                if new:
                    centre[j] = t                  # a first target is taken at once
                else:
                    centre[j] += min(max(t - centre[j], -slew_step[j]), slew_step[j])
                w0 = 2.0 * np.pi * centre[j] / fs
                g = 1.0 / (1.0 + np.tan(w0 / q[j] / 2.0))   # scipy.signal.iirnotch
                c = np.cos(w0)
                coef[j, 0], coef[j, 1], coef[j, 2] = g, -2.0 * g * c, g
                coef[j, 3], coef[j, 4] = -2.0 * g * c, 2.0 * g - 1.0
                if new:
                    # steady state for this input (unity DC gain: y = u); the sections
                    # before it pass DC unchanged, so each sees about the same level
                    for ch in range(k):
                        zi[j, 0, ch] = (1.0 - g) * x[i, ch]
                        zi[j, 1, ch] = (1.0 - g) * x[i, ch]
        into += 1
        if into == block:
            into = 0
        for ch in range(k):
            u = x[i, ch]
            for j in range(m):
                if centre[j] != centre[j]:
                    continue                       # off: the identity
                v = coef[j, 0] * u + zi[j, 0, ch]
                zi[j, 0, ch] = coef[j, 1] * u - coef[j, 3] * v + zi[j, 1, ch]
                zi[j, 1, ch] = coef[j, 2] * u - coef[j, 4] * v
                u = v
            y[i, ch] = u
    return y, into

"""Sensor time of a sample stream: breaks in the sample clock, and stages kept on true time.

imuflow stamps every sample with its sensor time, integer nanoseconds (``sensor_time_ns``,
int64), and every stream has a nominal rate ``fs_hz``, so a nominal sample interval of
``1e9 / fs_hz`` ns. Streaming stages (FIR, notches, wavelet de-noiser) assume uniform sampling;
a filter state must not span a gap, a change of rate or time going backwards.

- :func:`find_breaks`: the samples whose interval from the previous one is outside
  ``(1 +- tolerance)`` nominal periods -- the one break rule of the signal stages, the
  spectrum's segmentation and the node runtime's gap count;
- :func:`break_reason`: what a break is (``"gap"``, ``"backwards"``, ``"rate"``);
- :func:`missing_samples`: how many samples a gap lost at the nominal rate;
- :class:`TimedStream`: pairs a streaming stage's output with the sensor time of the input
  it shows (minus the stage's content delay) and restarts the stage at every break.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["find_breaks", "interval_break", "break_reason", "missing_samples", "TimedStream",
           "BREAK_TOLERANCE"]

BREAK_TOLERANCE = 0.5
"""The relative deviation of an interval from the nominal period that is still no break:
below 0.5 and above 1.5 periods is one (:func:`find_breaks`)."""


def _int_ns(t_ns: np.ndarray) -> np.ndarray:
    """``t_ns`` as int64, refusing non-integer times (a float ns loses precision past 104 days
    and hides unit mistakes)."""
    if t_ns.size and t_ns.dtype.kind not in "iu":
        raise ValueError(f"t_ns must be integer nanoseconds, got dtype {t_ns.dtype}")
    return t_ns.astype(np.int64, copy=False)


def find_breaks(t_ns, fs_hz: float | None, t_prev_ns: int | None = None,
                tolerance: float = BREAK_TOLERANCE):
    """Samples at which the sample clock breaks: a gap, a change of rate, time going backwards.

    The interval of sample i is ``t_ns[i] - t_ns[i - 1]`` (for i = 0, ``t_ns[0] - t_prev_ns``).
    It is a break if it lies outside ``((1 - tolerance) T, (1 + tolerance) T)`` with the
    nominal period ``T = 1e9 / fs_hz`` ns. An interval of 0 or less (time standing still or
    going backwards) is always a break.

    Parameters
    ----------
    t_ns : array_like (n,) of int
        Sensor time of each sample, ns.
    fs_hz : float or None
        Nominal sample rate, Hz. None (rate unknown): only intervals <= 0 are breaks.
    t_prev_ns : int, optional
        Sensor time of the sample before ``t_ns[0]`` (the last of the previous batch), ns.
        Without it the first sample starts the stream and is never a break.
    tolerance : float
        Accepted relative deviation of an interval from ``T``, in (0, 1); the default 0.5
        breaks below half and above one and a half periods.

    Returns
    -------
    indices : ndarray (m,) int
        Index in ``t_ns`` of each sample that follows a break, increasing.
    intervals_ns : ndarray (m,) int64
        The interval before each of them, ns.

    Examples
    --------
    At 100 Hz (T = 10 ms), a 30 ms gap before sample 3 and a step back before sample 5:

    >>> t = [0, 10_000_000, 20_000_000, 50_000_000, 60_000_000, 55_000_000]
    >>> idx, dt = find_breaks(t, 100.0)
    >>> idx.tolist(), dt.tolist()
    ([3, 5], [30000000, -5000000])

    Across batches, the last time of the previous batch checks the first interval:

    >>> find_breaks([80_000_000, 90_000_000], 100.0, t_prev_ns=60_000_000)[0].tolist()
    [0]
    """
    t = np.asarray(t_ns)
    if t.ndim != 1:
        raise ValueError(f"t_ns must be a 1-D array of times, ns; got shape {t.shape}")
    if fs_hz is not None and not (math.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be a positive number of Hz or None, got {fs_hz!r}")
    if not (0 < tolerance < 1):
        raise ValueError(f"tolerance must be in (0, 1), got {tolerance!r}")
    t = _int_ns(t)
    if t_prev_ns is None or t.size == 0:
        dt, first = t[1:] - t[:-1], 1
    else:  # as np.diff(t, prepend=t_prev_ns), in a sixth of its time on a short batch
        dt, first = np.empty(t.size, dtype=np.int64), 0
        dt[0] = t[0] - np.int64(t_prev_ns)
        np.subtract(t[1:], t[:-1], out=dt[1:])
    if fs_hz is None:
        off = dt <= 0
    else:
        expected = 1e9 / fs_hz
        off = (dt < (1 - tolerance) * expected) | (dt > (1 + tolerance) * expected)
    idx = np.nonzero(off)[0]
    return idx + first, dt[idx]


def interval_break(interval_ns: int, fs_hz: float | None,
                   tolerance: float = BREAK_TOLERANCE) -> str | None:
    """:func:`find_breaks`' rule on one interval, in scalars (a node checks the interval
    between two batches of every message it takes): None if it is no break, else its
    :func:`break_reason`. A rate that is not a positive finite number counts as unknown
    (only an interval <= 0 is a break), as ``fs_hz=None`` does there.

    >>> [interval_break(d, 100.0) for d in (10_000_000, 30_000_000, 0, 2_000_000)]
    [None, 'gap', 'backwards', 'rate']
    """
    if interval_ns <= 0:
        return "backwards"
    if fs_hz is None or not 0 < fs_hz < math.inf:
        return None
    expected = 1e9 / fs_hz
    if (1 - tolerance) * expected <= interval_ns <= (1 + tolerance) * expected:
        return None
    return break_reason(interval_ns, expected)


def break_reason(interval_ns: float, expected_ns: float) -> str:
    """What a break in the sample clock is, from its interval.

    Parameters
    ----------
    interval_ns : float
        Interval before the sample that follows the break, ns (from :func:`find_breaks`).
    expected_ns : float
        Nominal period ``1e9 / fs_hz``, ns.

    Returns
    -------
    str
        ``"backwards"`` if time did not advance (interval <= 0), ``"gap"`` if the interval is
        longer than the period (samples were lost), else ``"rate"`` (shorter: the rate went up).

    Examples
    --------
    >>> [break_reason(d, 10e6) for d in (30_000_000, -5_000_000, 0, 5_000_000)]
    ['gap', 'backwards', 'backwards', 'rate']
    """
    if interval_ns <= 0:
        return "backwards"
    return "gap" if interval_ns > expected_ns else "rate"


def missing_samples(interval_ns, fs_hz: float):
    """Samples lost in an interval at the nominal rate: ``round(interval_ns * fs_hz / 1e9) - 1``.

    Parameters
    ----------
    interval_ns : int or array_like of int
        Interval between two consecutive samples received, ns.
    fs_hz : float
        Nominal sample rate, Hz.

    Returns
    -------
    int or ndarray of int64
        Count (of the shape of ``interval_ns``); 0 for one nominal period.

    Examples
    --------
    >>> missing_samples(30_000_000, 100.0)
    2
    >>> missing_samples([10_000_000, 2_010_000_000], 100.0).tolist()
    [0, 200]
    """
    n = np.rint(np.asarray(interval_ns) * fs_hz / 1e9).astype(np.int64) - 1
    return int(n) if n.ndim == 0 else n


class TimedStream:
    """Pairs the output of a streaming stage with true sensor time, and restarts the stage at
    a gap or a change of sample rate.

    Keeps the timestamps of the samples the stage has taken but not yet emitted, and gives
    each emitted sample the timestamp of the input sample it corresponds to, minus the stage's
    ``output_shift_ns`` (the content delay: the FIR group delay; 0 for the wavelet
    de-noiser, whose output is late but not shifted). Downstream thus sees true time.

    With ``fs_hz`` given, every sample interval is checked by :func:`find_breaks`: an
    interval outside ``(1 +- tolerance)`` of ``1e9 / fs_hz`` ns (a gap, a rate change, time
    going backwards) is a break. At a break the stage is flushed (a de-noiser emits its
    pending samples) and reset, so no filter state spans the break; ``n_breaks`` counts them
    and ``last_break`` describes the latest (``t_ns``, ``interval_ns``, ``expected_ns`` and
    the :func:`break_reason`), for the service to log.

    With ``drop_before_start``, an output sample whose shifted time precedes the first input
    sample of its segment (the stream's start, or the first sample after a break) is dropped
    and counted in ``n_dropped``: with a delay-compensating filter started in its steady
    state those samples stand for time before the data began (negative at a stream that
    starts at 0, or, after a gap shorter than the delay, times the previous segment's data
    covered), so each segment's output starts at its first input time. A per-sample ``tag`` (an arrival time) given to
    :meth:`process` rides with its sample and comes back with it, dropped samples' included.

    Parameters
    ----------
    stage : StreamingFir, StreamingNotch, StreamingDenoiser or alike
        Anything with ``process(x) -> y`` (emitting samples in order, each input sample once
        over the stream), an ``output_shift_ns`` attribute, and optionally ``flush()`` and
        ``reset()``.
    fs_hz : float, optional
        Nominal sample rate, Hz; enables the break check.
    tolerance : float
        Accepted relative deviation of a sample interval, in (0, 1).
    drop_before_start : bool
        Drop the output samples timed before the start of their segment (above).

    Examples
    --------
    A stage that delays its content by one 10 ms sample (and emits at once) at 100 Hz, with
    a 20 ms gap before the fourth sample:

    >>> class Delay:
    ...     output_shift_ns = 10_000_000
    ...     def process(self, x):
    ...         return x
    >>> ts = TimedStream(Delay(), fs_hz=100.0)
    >>> t, y = ts.process([0, 10_000_000, 20_000_000, 40_000_000], [1.0, 2.0, 3.0, 4.0])
    >>> t.tolist()
    [-10000000, 0, 10000000, 30000000]
    >>> ts.n_breaks, ts.last_break["reason"]
    (1, 'gap')
    """

    def __init__(self, stage, fs_hz: float | None = None, tolerance: float = 0.5,
                 drop_before_start: bool = False):
        if fs_hz is not None and not (np.isfinite(fs_hz) and fs_hz > 0):
            raise ValueError(f"fs_hz must be a positive number of Hz or None, got {fs_hz!r}")
        if not (0 < tolerance < 1):
            raise ValueError(f"tolerance must be in (0, 1), got {tolerance!r}")
        self.stage = stage
        self.fs_hz = fs_hz
        self.tolerance = float(tolerance)
        self.drop_before_start = bool(drop_before_start)
        self._t = np.empty(0, dtype=np.int64)
        self._tag = np.empty(0, dtype=np.int64)
        self._t_last = None
        self._start: int | None = None     # first input time of the current segment
        self.n_breaks = 0
        self.n_dropped = 0
        self.last_break: dict | None = None

    def _pair(self, y):
        m = y.shape[0]
        if m > self._t.size:
            raise RuntimeError("the stage emitted more samples than it was given")
        t = self._t[:m] - np.int64(self.stage.output_shift_ns)
        tag = self._tag[:m]
        self._t, self._tag = self._t[m:], self._tag[m:]
        if self.drop_before_start and self._start is not None and t.size and t[0] < self._start:
            k = int(np.searchsorted(t, self._start, side="left"))   # times rise in a segment
            self.n_dropped += k
            t, y, tag = t[k:], y[k:], tag[k:]
        return t, y, tag

    def _one(self, t_ns, x, tag):
        if self._start is None and t_ns.size:
            self._start = int(t_ns[0])
        self._t = np.concatenate([self._t, t_ns])
        self._tag = np.concatenate([self._tag, tag])
        return self._pair(self.stage.process(x))

    def process(self, t_ns, x, tag=None):
        """Process a batch with its sensor times.

        Parameters
        ----------
        t_ns : array_like (n,) int64
            Sensor time of each sample, ns.
        x : array_like (n, k) or (n,)
        tag : array_like (n,) int64, optional
            A value per sample handed back with it (an arrival time).

        Returns
        -------
        t_ns_out : ndarray (m,) int64
            True sensor time of each output sample, ns.
        y : ndarray (m, k) or (m,)
        tag_out : ndarray (m,) int64
            Only when ``tag`` is given: the tags of the output samples.
        """
        t_ns = np.asarray(t_ns)
        x = np.asarray(x, dtype=float)
        if t_ns.ndim != 1 or t_ns.shape[0] != x.shape[0]:
            raise ValueError(f"t_ns must be (n,) with one time per sample; got {t_ns.shape} "
                             f"for a batch of shape {x.shape}")
        t_ns = _int_ns(t_ns)
        tags = np.zeros(t_ns.size, np.int64) if tag is None else np.asarray(tag, np.int64)
        out = self._process(t_ns, x, tags)
        return out if tag is not None else out[:2]

    def _process(self, t_ns, x, tag):
        if self.fs_hz is None or t_ns.size == 0:
            return self._one(t_ns, x, tag)
        brk, intervals = find_breaks(t_ns, self.fs_hz, self._t_last, self.tolerance)
        self._t_last = int(t_ns[-1])
        if brk.size == 0:
            return self._one(t_ns, x, tag)
        expected = 1e9 / self.fs_hz
        outs = [self._one(t_ns[:brk[0]], x[:brk[0]], tag[:brk[0]])] if brk[0] > 0 else []
        for a, b, d in zip(brk, np.append(brk[1:], t_ns.size), intervals):
            self.last_break = {"t_ns": int(t_ns[a]), "interval_ns": int(d),
                               "expected_ns": expected, "reason": break_reason(d, expected)}
            self.n_breaks += 1
            outs.append(self._flush())
            outs.append(self._one(t_ns[a:b], x[a:b], tag[a:b]))
        outs = [o for o in outs if o[0].size] or outs[:1]
        return (np.concatenate([o[0] for o in outs]),
                np.concatenate([o[1].reshape((o[1].shape[0],) + x.shape[1:]) for o in outs]),
                np.concatenate([o[2] for o in outs]))

    def flush(self, tags: bool = False):
        """End of stream (or a break): the stage's remaining samples with their times (and
        their tags with ``tags``), then the stage is reset."""
        out = self._flush()
        return out if tags else out[:2]

    def _flush(self):
        if hasattr(self.stage, "flush"):
            out = self._pair(self.stage.flush())
        else:
            out = (np.empty(0, dtype=np.int64), np.empty((0,) + self._shape_tail()),
                   np.empty(0, dtype=np.int64))
        if hasattr(self.stage, "reset"):
            self.stage.reset()
        self._t = np.empty(0, dtype=np.int64)
        self._tag = np.empty(0, dtype=np.int64)
        self._start = None
        return out

    def _shape_tail(self):
        k = getattr(self.stage, "_k", None)
        return () if k is None else (k,)

    def reset(self) -> None:
        """Reset the stage and forget pending timestamps."""
        if hasattr(self.stage, "reset"):
            self.stage.reset()
        self._t = np.empty(0, dtype=np.int64)
        self._tag = np.empty(0, dtype=np.int64)
        self._t_last = None
        self._start = None

"""Decimation of a sensor-rate stream: the paper's optimal FIR as anti-alias filter, and the
naive pick of every M-th sample, both streaming.

A MEMS IMU samples its sensing element at kHz rates; what a navigation filter wants is a
lower output data rate (ODR). Taking every M-th sample (what a cheap sensor's ODR setting
does, :class:`NaiveDecimator`) folds everything above the new Nyquist frequency, rotor and
motor vibration especially, into the motion band. A proper decimator low-passes first
(Crochiere & Rabiner, *Multirate Digital Signal Processing*, 1983, ch. 2-3): here the low-pass
is the paper's optimal FIR (Ma, Zheng & Wu 2007, section 3; :func:`imuflow.dsp.lowpass.design_lowpass`),
designed at the input rate with its stopband at the output rate's Nyquist frequency, and only
the kept outputs are computed (the polyphase saving: M times fewer multiply-adds than filtering
at the input rate and discarding).

Alignment (zero phase): with an odd, linear-phase filter of ``N = 2D + 1`` taps, output ``m``
of a segment is centred on input sample ``c = mM`` of that segment::

    y[m] = sum_k h[k] x[mM + D - k]

so its sensor time is the time of input sample ``mM`` exactly (no rounding of a delay), the
same grid the naive decimator picks. Before the first sample the signal is taken as constant
at it and after the last sample (at :meth:`StreamingDecimator.flush`) as constant at that one
(the filter's steady state; no start-up transient on an accelerometer reading gravity). A
segment of n samples thus gives ``ceil(n / M)`` outputs, equal to
``scipy.signal.resample_poly(x, 1, M, window=h, padtype="edge")``, whatever the batches.

A per-sample ``tags`` array (sensor time, arrival time) rides with the samples: each output
carries the tags of its centre sample.
"""

from __future__ import annotations

import numpy as np

from imuflow.dsp.repair import hold_nonfinite

__all__ = ["StreamingDecimator", "NaiveDecimator"]


class _Decimator:
    """What both decimators share: the factor, the channel count, NaN holding and the tags of
    the centre samples (the input samples at segment index 0, M, 2M, ...)."""

    def __init__(self, factor: int, n_channels: int | None = None):
        if int(factor) != factor or factor < 1:
            raise ValueError(f"factor must be an integer >= 1, got {factor!r}")
        self.factor = int(factor)
        self._k = n_channels
        self.n_replaced = 0
        self.reset()

    def reset(self) -> None:
        """A new segment: forget the history (``n_replaced`` is kept)."""
        self._seen = 0                  # samples of the segment taken so far
        self._last = None if self._k is None else np.zeros(self._k)
        self._tags = None               # tags of the centre samples not yet output

    def _begin(self, x, tags):
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:
            x = x[:, None]
        if x.ndim != 2:
            raise ValueError(f"a batch must be an (n,) or (n, k) array, got shape {x.shape}")
        if self._k is None:
            self._k = x.shape[1]
            self._last = np.zeros(self._k)
        elif x.shape[1] != self._k:
            raise ValueError(f"a batch must have {self._k} channels, got {x.shape[1]}")
        x, self._last, nbad = hold_nonfinite(x, self._last)
        self.n_replaced += nbad
        n = x.shape[0]
        tags = np.zeros((n, 0), np.int64) if tags is None else np.asarray(tags, np.int64).reshape(n, -1)
        first = (-self._seen) % self.factor          # the first centre sample in this batch
        centre = tags[first::self.factor]
        self._tags = centre if self._tags is None else np.concatenate([self._tags, centre])
        self._seen += n
        return x

    def _pop_tags(self, m: int) -> np.ndarray:
        out, self._tags = self._tags[:m], self._tags[m:]
        return out


class StreamingDecimator(_Decimator):
    """Anti-alias FIR and downsampling by ``factor``, batch by batch (see the module docstring).

    Parameters
    ----------
    taps : array_like (N,)
        Odd-length linear-phase low-pass (e.g. ``design_lowpass(...).taps``), designed at the
        input rate.
    factor : int
        Decimation factor M (output rate = input rate / M).
    n_channels : int, optional
        Channel count; otherwise fixed by the first non-empty batch.

    Attributes
    ----------
    delay_samples : int
        Input samples the filter must see past a centre sample before it can output it,
        ``D = (N - 1) / 2``: the latency, not a time shift (the output times are exact).
    n_replaced : int
        Non-finite inputs held at their channel's last finite value.
    """

    def __init__(self, taps, factor: int, n_channels: int | None = None):
        h = np.asarray(taps, dtype=float)
        if h.ndim != 1 or h.size % 2 == 0 or not np.all(np.isfinite(h)):
            raise ValueError("taps must be a 1-D array of finite numbers of odd length")
        self.taps = np.ascontiguousarray(h)
        self._h_rev = np.ascontiguousarray(h[::-1])
        self.delay_samples = (h.size - 1) // 2
        super().__init__(factor, n_channels)

    def reset(self) -> None:
        super().reset()
        self._buf = None          # input from D samples before the next centre sample on

    def process(self, x, tags=None):
        """Filter and downsample a batch.

        Parameters
        ----------
        x : array_like (n, k) or (n,)
        tags : array_like (n,) or (n, j) int64, optional
            Values per input sample handed back with the output sample centred on it.

        Returns
        -------
        y : ndarray (m, k)
            The outputs whose window the stream now covers.
        tags_out : ndarray (m, j) int64
            Only when ``tags`` is given.
        """
        x = self._begin(x, tags)
        if x.shape[0]:
            if self._buf is None:       # the signal constant at its first sample before it
                self._buf = np.repeat(x[:1], self.delay_samples, axis=0)
            self._buf = np.concatenate([self._buf, x])
        y = self._outputs(self._buf)
        t = self._pop_tags(len(y))
        return (y, t) if tags is not None else y

    def _outputs(self, buf) -> np.ndarray:
        """The outputs whose whole window lies in ``buf``; ``buf`` then keeps the rest."""
        n_taps, m_fac = self.taps.size, self.factor
        if buf is None or buf.shape[0] < n_taps:
            return np.empty((0, self._k or 0))
        m = (buf.shape[0] - n_taps) // m_fac + 1
        # windows of N samples starting every M-th row: a strided view, one matrix product
        win = np.lib.stride_tricks.as_strided(
            buf, shape=(m, buf.shape[1], n_taps),
            strides=(buf.strides[0] * m_fac, buf.strides[1], buf.strides[0]), writeable=False)
        y = win @ self._h_rev
        self._buf = buf[m * m_fac:]
        return y

    def flush(self, tags: bool = False):
        """End of the segment: the outputs still due, the signal taken as constant at its last
        sample after it; then :meth:`reset`. Returns ``y`` (and the tags with ``tags``)."""
        y = np.empty((0, self._k or 0))
        if self._buf is not None and self._seen:
            pending = self._tags.shape[0]
            pad = np.repeat(self._buf[-1:], 2 * self.delay_samples + self.factor, axis=0)
            y = self._outputs(np.concatenate([self._buf, pad]))[:pending]
        t = self._pop_tags(len(y)) if self._tags is not None else np.zeros((0, 0), np.int64)
        self.reset()
        return (y, t) if tags else y


class NaiveDecimator(_Decimator):
    """Every ``factor``-th sample of a segment (index 0, M, 2M, ...), nothing filtered: what a
    sensor's output data rate does without a digital low-pass. Same interface and output
    grid as :class:`StreamingDecimator`, no latency."""

    delay_samples = 0

    def process(self, x, tags=None):
        first = (-self._seen) % self.factor
        x = self._begin(x, tags)
        y = x[first::self.factor]
        t = self._pop_tags(len(y))
        return (y, t) if tags is not None else y

    def flush(self, tags: bool = False):
        y = np.empty((0, self._k or 0))
        t = np.zeros((0, 0 if self._tags is None else self._tags.shape[1]), np.int64)
        self.reset()
        return (y, t) if tags else y

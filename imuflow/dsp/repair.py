"""Repair of non-finite samples (NaN, +-Inf) in a stream of batches.

A dropped or corrupted sample must not poison a filter state (one NaN in an IIR or FIR state
stays there): every streaming stage of imuflow (:class:`imuflow.dsp.lowpass.StreamingFir`,
:class:`imuflow.dsp.lowpass.StreamingNotch`, :class:`imuflow.dsp.wavelet.StreamingDenoiser`,
the spectrum service) holds the last finite value of the channel (a zero-order hold) and
counts the values it replaced. Numpy only, so the de-noiser does not load scipy.signal for it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["hold_nonfinite"]


def hold_nonfinite(x: np.ndarray, last: np.ndarray):
    """Replace non-finite values by the last finite value of the same channel.

    Parameters
    ----------
    x : ndarray (n, k)
        Batch.
    last : ndarray (k,)
        Last finite value of each channel before this batch (0.0 if none yet).

    Returns
    -------
    y : ndarray (n, k)
        ``x`` with non-finite values held (a new array only if something was replaced).
    last : ndarray (k,)
        Last finite value of each channel after this batch.
    n_replaced : int
        Number of values replaced.
    """
    if x.shape[0] == 0:
        return x, last, 0
    good = np.isfinite(x)
    if good.all():
        return x, x[-1].copy(), 0
    bad = ~good
    n = x.shape[0]
    idx = np.where(bad, -1, np.arange(n)[:, None])
    np.maximum.accumulate(idx, axis=0, out=idx)
    ext = np.concatenate([last[None, :], x], axis=0)
    y = np.take_along_axis(ext, idx + 1, axis=0)
    return y, y[-1].copy(), int(bad.sum())

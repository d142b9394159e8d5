"""Offline Allan analysis of a whole IMU record: deviations, bounds and the five-term model.

``analyse_stream`` consumes ``(t_ns, gyro, accel)`` chunks from any reader with bounded memory
(the octave estimator of :mod:`imuflow.allan.streaming` and the incremental guards of
:mod:`imuflow.allan.guards`); ``analyse_arrays`` does the same on in-memory arrays with the
fully overlapping estimator of :mod:`imuflow.allan.deviation` and any tau grid. Both split the
record at NaN/Inf samples and time gaps (no difference spans a break), compute Greenhall EDFs
and chi-square bounds, and identify Q, N, B, K, R by weighted NNLS (the model) and by the IEEE
slope method (for comparison), fitting only the taus within the paper's 25 % error bound
(tau <= T/9) unless told otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from imuflow.allan import deviation as _dev
from imuflow.allan.confidence import ONE_SIGMA
from imuflow.allan.guards import RecordChecker, estimate_rate, finding
from imuflow.allan.identify import finish_result
from imuflow.allan.model import TERMS
from imuflow.allan.result import AXES
from imuflow.allan.streaming import StreamingAllan

__all__ = ["analyse_arrays", "analyse_stream", "segmented_deviation"]


def _segments(valid, breaks):
    """(start, stop) of the runs of valid samples, split at breaks."""
    v = np.asarray(valid, dtype=bool)
    b = np.asarray(breaks, dtype=bool)
    n = v.size
    if n == 0:
        return []
    start = v & ~np.concatenate([[False], v[:-1]])
    start |= v & b
    stop = v & ~np.concatenate([v[1:], [False]])
    stop |= v & np.concatenate([b[1:], [False]])
    return list(zip(np.flatnonzero(start), np.flatnonzero(stop) + 1))


def segmented_deviation(kind, data, fs_hz, taus="octave", *, valid=None, breaks=None,
                        max_overlap=None, data_type="rate"):
    """A deviation over a record split into segments: per-segment sums, added.

    Parameters
    ----------
    kind : str
        One of :data:`imuflow.allan.deviation.KINDS` except "totdev" (reflection is defined
        for one contiguous record).
    data : ndarray (n, n_axes)
        Rates (rad/s, m/s^2) or as ``data_type`` says.
    fs_hz : float
    taus : grid spec, see :func:`imuflow.allan.deviation.tau_grid` (sized on the longest
        segment).
    valid, breaks : ndarray (n,) bool, optional
        Usable samples; segment starts.
    max_overlap : int, optional

    Returns
    -------
    Deviation
        ``n_samples`` counts valid samples, ``meta["segments"]`` the segments.
    """
    if kind == "totdev":
        raise ValueError("totdev is defined for one contiguous record; use deviation()")
    arr = np.asarray(data, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    n = arr.shape[0]
    valid = np.isfinite(arr).all(axis=1) if valid is None else (
        np.asarray(valid, dtype=bool) & np.isfinite(arr).all(axis=1))
    breaks = np.zeros(n, dtype=bool) if breaks is None else np.asarray(breaks, dtype=bool)
    segs = _segments(valid, breaks)
    longest = max((b - a for a, b in segs), default=0)
    m = _dev.tau_grid(longest, fs_hz, taus, kind=kind)
    strides = _dev._strides(kind, m, max_overlap)
    na = arr.shape[1]
    sums = np.zeros((m.size, na))
    counts = np.zeros(m.size, dtype=np.int64)
    for a, b in segs:
        xt = _dev._phase_rows(arr[a:b], float(fs_hz), data_type)
        if kind in _dev.MODIFIED:
            s, c = _dev._mdev_sums(np.ascontiguousarray(xt.T), m)
        else:
            s, c = _dev._diff_sums(xt, m, strides, _dev._ORDER[kind], rows=True)
        sums += s
        counts += c
    tau = m / float(fs_hz)
    if kind in _dev.MODIFIED:
        denom = 2.0 * m.astype(float) ** 2
    else:
        denom = np.full(m.shape, 2.0 if _dev._ORDER[kind] == 2 else 6.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        var = sums / (denom * counts * tau ** 2)[:, None]
    var[counts == 0] = np.nan
    return _dev.Deviation(kind=kind, taus=tau, m=m, dev=_dev.to_kind(kind, np.sqrt(var), tau),
                          n_terms=counts,
                          stride=strides, n_samples=int(valid.sum()), fs_hz=float(fs_hz),
                          meta={"segments": len(segs), "max_overlap": max_overlap})


def _check_inputs(gyro, accel):
    g = np.asarray(gyro)
    a = np.asarray(accel)
    if g.ndim != 2 or g.shape[1] != 3 or a.shape != g.shape:
        raise ValueError("gyro and accel must both be arrays of shape (n, 3) in rad/s and "
                         f"m/s^2; got {g.shape} and {a.shape}")
    return g, a


def analyse_arrays(t_ns, gyro, accel, fs_hz=None, *, taus="octave", confidence=ONE_SIGMA,
                   overlapping=True, max_overlap=None, max_rel_error=0.25, fit_tau_range=None,
                   terms=TERMS, axes=AXES):
    """Allan analysis of in-memory IMU data (6 axes).

    Parameters
    ----------
    t_ns : ndarray (n,) int64 or None
        Sensor time, ns; None for evenly spaced samples at ``fs_hz``.
    gyro : ndarray (n, 3)
        Angular rate, rad/s.
    accel : ndarray (n, 3)
        Specific force, m/s^2.
    fs_hz : float, optional
        Sample rate, Hz; estimated from ``t_ns`` when omitted.
    taus : grid spec
        "octave", "decade", "all", N per decade or cluster times (s).
    confidence : float
        Two-sided level of all bounds (default 0.683, one sigma).
    overlapping : bool
        Overlapping (default) or non-overlapping ADEV.
    max_overlap : int, optional
        Cap on overlap (stride max(1, m / max_overlap)); None: fully overlapping.
    max_rel_error : float
        Fit only taus within this IEEE relative error (0.25: tau <= T/9, the paper's rule).
    fit_tau_range : (float, float), optional
        Explicit fit range, s.
    terms : sequence of str
        Terms allowed in the model.
    axes : sequence of str
        Names of the six channels.

    Returns
    -------
    AllanResult
    """
    g, a = _check_inputs(gyro, accel)
    if fs_hz is None:
        if t_ns is None:
            raise ValueError("give fs_hz (Hz) or t_ns (int64 ns) to set the sample rate")
        fs_hz = estimate_rate(t_ns)
        if not math.isfinite(fs_hz):
            raise ValueError("cannot estimate the sample rate from t_ns: give fs_hz")
    rc = RecordChecker(fs_hz)
    valid, breaks, data = rc.process(t_ns, g, a)
    findings, static = rc.findings(axes)
    kind = "oadev" if overlapping else "adev"
    dev = segmented_deviation(kind, data, fs_hz, taus, valid=valid, breaks=breaks,
                              max_overlap=max_overlap)
    last_ns = None if t_ns is None or len(t_ns) == 0 else int(np.asarray(t_ns)[-1])
    return finish_result(dev, axes, confidence=confidence, max_rel_error=max_rel_error,
                         fit_tau_range=fit_tau_range, terms=terms, warnings=findings,
                         static=static, sensor_time_ns=last_ns, strided_exact=True)


def analyse_stream(chunks, fs_hz=None, *, progress=None, max_overlap=1024,
                   confidence=ONE_SIGMA, overlapping=True, max_rel_error=0.25,
                   fit_tau_range=None, terms=TERMS, axes=AXES):
    """Allan analysis of a record delivered in chunks, in bounded memory.

    Parameters
    ----------
    chunks : iterable of (t_ns, gyro, accel)
        ``t_ns`` (n,) int64 ns or None, ``gyro`` (n, 3) rad/s, ``accel`` (n, 3) m/s^2.
    fs_hz : float, optional
        Sample rate, Hz; estimated from the first chunk's time stamps when omitted.
    progress : callable, optional
        ``progress(samples_done)`` after every chunk.
    max_overlap : int
        Overlap cap P (power of two) of the octave estimator: exact OADEV for
        tau <= P / fs_hz, stride m / P above (memory about 16 P bytes per octave and axis:
        1024 -> 4 MB for 6 axes and 40 octaves; beyond about 1000 overlapping clusters
        per cluster length the EDF no longer grows).
    confidence, overlapping, max_rel_error, fit_tau_range, terms, axes
        As :func:`analyse_arrays`.

    Returns
    -------
    AllanResult
        Octave taus only.
    """
    est = None
    rc = None
    done = 0
    last_ns = None
    for chunk in chunks:
        try:
            t_ns, gyro, accel = chunk
        except (TypeError, ValueError):
            raise ValueError("each chunk must be a tuple (t_ns, gyro (n, 3) rad/s, accel (n, 3) "
                             "m/s^2)") from None
        g, a = _check_inputs(gyro, accel)
        if est is None:
            if fs_hz is None:
                if t_ns is None:
                    raise ValueError("give fs_hz (Hz) or chunks with t_ns to set the rate")
                fs_hz = estimate_rate(t_ns)
                if not math.isfinite(fs_hz):
                    raise ValueError("cannot estimate the sample rate from the first chunk: "
                                     "give fs_hz")
            est = StreamingAllan(fs_hz, 6, max_overlap=max_overlap)
            rc = RecordChecker(fs_hz)
        valid, breaks, data = rc.process(t_ns, g, a)
        est.process(data, valid, breaks)
        done += g.shape[0]
        if t_ns is not None and len(t_ns):
            last_ns = int(np.asarray(t_ns)[-1])
        if progress is not None:
            progress(done)
    if est is None:
        raise ValueError("no data: the chunk iterable was empty")
    findings, static = rc.findings(axes)
    dev = est.deviation(overlapping)
    if dev.taus.size == 0:
        findings.append(finding("too_few_samples", "error",
                                f"{est.n_samples} usable sample(s): not enough for one cluster "
                                "pair"))
    return finish_result(dev, axes, confidence=confidence, max_rel_error=max_rel_error,
                         fit_tau_range=fit_tau_range, terms=terms, warnings=findings,
                         static=static, sensor_time_ns=last_ns, strided_exact=True)

"""Signal stages of imuflow: spectral analysis, the optimal low-pass prefilter and wavelet
threshold de-noising (Ma, Zheng & Wu 2007, sections 2-4).

- :mod:`imuflow.dsp.spectrum`: Welch PSD, STFT spectrogram, CWT scalogram, motion band edge,
  vibration lines, :class:`StreamingSpectrum`.
- :mod:`imuflow.dsp.lowpass`: Parks-McClellan / least-squares FIR design to a specification,
  notches, :class:`StreamingFir`, :class:`StreamingNotch`.
- :mod:`imuflow.dsp.timing`: breaks in the sample clock (:func:`find_breaks`), and
  :class:`TimedStream`, which keeps a streaming stage on sensor time and restarts it at breaks.
- :mod:`imuflow.dsp.repair`: :func:`hold_nonfinite`, the NaN/Inf hold of the streaming stages.
- :mod:`imuflow.dsp.wavelet`: Donoho threshold rules, :func:`denoise`,
  :class:`StreamingDenoiser`.

All arrays are time first, ``(n,)`` or ``(n, k)``; frequencies in Hz with ``fs_hz``.
The names below are imported lazily (PEP 562), so a node that needs only the low-pass does
not pay for PyWavelets and scipy.ndimage, nor the de-noiser for scipy.signal.
"""

import importlib

_WHERE = {
    "lowpass": ["FirDesign", "StreamingFir", "StreamingNotch", "design_lowpass", "design_notch",
                "measure_lowpass"],
    "repair": ["hold_nonfinite"],
    "spectrum": ["Peaks", "StreamingSpectrum", "cwt_scalogram", "motion_band_edge",
                 "spectrogram", "vibration_peaks", "welch_psd"],
    "wavelet": ["DenoiseResult", "StreamingDenoiser", "check_level", "check_wavelet",
                "denoise", "denoise_full"],
    "timing": ["TimedStream", "break_reason", "find_breaks", "missing_samples"],
}
_MODULE_OF = {name: mod for mod, names in _WHERE.items() for name in names}

__all__ = sorted(_MODULE_OF)


def __getattr__(name):
    mod = _MODULE_OF.get(name)
    if mod is None:
        raise AttributeError(f"module 'imuflow.dsp' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"imuflow.dsp.{mod}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)

"""The wavelet de-noising stage: Donoho threshold de-noising of an IMU stream by
overlapping blocks, at true sample times.

Ma, Zheng & Wu 2007, section 4: what remains inside the motion band after the low-pass is
reduced by wavelet threshold de-noising (db5, levels 3-5, Donoho's threshold). The streaming
de-noiser :class:`imuflow.dsp.wavelet.StreamingDenoiser` emits the centre of each block,
which equals the offline de-noising of that block; samples are emitted late (the block
latency) but not shifted in time. It restarts at a gap in sensor time and is flushed at the
end, so the output has as many samples as the input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imuflow.dsp.wavelet import StreamingDenoiser, check_wavelet, edge_samples
from imuflow.stages.base import Checked, ParamError, stage_params
from imuflow.stages.imu_stream import RetimedImuStage

__all__ = ["Denoise", "DenoiseParams"]


@dataclass(frozen=True)
class DenoiseParams:
    """The ``wavelet_denoise`` service's params (services/wavelet_denoise/service.yaml)."""

    wavelet: str
    level: int
    threshold: str
    mode: str
    sigma: str
    translation_invariant: bool
    hop: int


def denoiser(p: DenoiseParams) -> StreamingDenoiser:
    """The streaming de-noiser of ``p``: six channels, ``hop`` 0 meaning about the block edge
    (a multiple of 2^level: a balance of latency and work)."""
    try:
        check_wavelet(p.wavelet)
    except ValueError as e:
        raise ParamError("wavelet", str(e)) from None
    hop = p.hop
    if not hop:
        step = 2 ** p.level
        hop = max(step, -(-edge_samples(p.wavelet, p.level) // step) * step)
    try:
        return StreamingDenoiser(p.wavelet, p.level, p.threshold, p.mode, p.sigma,
                                 p.translation_invariant, hop=hop, n_channels=6)
    except ValueError as e:
        raise ParamError("hop", str(e)) from None


class Denoise(Checked, RetimedImuStage):
    """Wavelet threshold de-noising of an IMU stream (see the module docstring).

    Attributes
    ----------
    denoiser : StreamingDenoiser
    removed : ndarray (m, 6)
        Input minus output of the samples the last ``process`` emitted (what was taken out).
    """

    INPUTS = ("imu",)
    OUTPUTS = ("imu",)

    RESET_COUNTER = "denoiser_resets"
    RESET_TEXT = "de-noiser restarted"
    RATE_CHANGE_TEXT = "de-noiser flushed and reset"

    def __init__(self, params: DenoiseParams, report=None):
        super().__init__(report)
        self.params = params
        self.denoiser = denoiser(params)
        self._pending = np.empty((0, 6))       # inputs not yet emitted
        self.removed = np.empty((0, 6))

    @classmethod
    def from_params(cls, params=None, report=None) -> "Denoise":
        return cls(stage_params(DenoiseParams, "wavelet_denoise", params), report)

    @classmethod
    def describe(cls, params=None, fs_hz: float = 100.0) -> list[str]:
        d = cls.from_params(params).denoiser
        lat = d.steady_latency_samples
        return [f"block {d.block} samples, hop {d.hop}, edge {d.edge}: latency {lat} samples "
                f"({lat / fs_hz:.2f} s at {fs_hz:g} Hz) in steady state"]

    def _build(self, rate_hz):
        if rate_hz:
            self.report.info["latency_s"] = f"{self.denoiser.steady_latency_samples / rate_hz:.3f}"
        return self.denoiser          # one de-noiser for the stream: TimedStream resets it

    def process(self, samples):
        self._pending = np.concatenate([self._pending, samples.x])
        self.removed = np.empty((0, 6))
        return super().process(samples)

    def _emit(self, t, y, arrival):
        m = len(t)
        self.removed = np.concatenate([self.removed, self._pending[:m] - y])
        self._pending = self._pending[m:]
        return super()._emit(t, y, arrival)

    def finish(self):
        self.removed = np.empty((0, 6))
        out = super().finish()
        d, p = self.denoiser, self.params
        self.report.info["summary"] = (f"{p.wavelet} level {d.level}, {p.threshold} {p.mode} "
                                       f"threshold; block {d.block}, hop {d.hop}")
        return out

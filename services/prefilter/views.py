"""What the prefilter draws in Rerun: the filtered signal and the filter's magnitude response
in dB against Hz (``imuflow.runtime.figure``) with the pass band and the stop band marked."""

import numpy as np

from imuflow.runtime.adapters import EveryNthBatch
from imuflow.runtime.figure import Figure

RESPONSE = (80, 170, 255)
PASS = (90, 210, 110)
STOP = (240, 110, 80)


class PrefilterViews(EveryNthBatch):
    def __init__(self, node):
        super().__init__(node)
        self.design = None

    def draw(self, stage, out):
        if stage.design is not self.design:
            self.design = stage.design
            if self.design is not None:
                self.node.log.info("design at %g Hz: %s", stage.rate, self.design.describe())
                self.response(self.design, stage.params)
        self.plot(out)

    def response(self, design, p):
        """|H| in dB (floored at -120 dB) on 0..fs/2, the pass band [0, passband_hz] and the
        stop band [stopband_hz, fs/2] with its required attenuation."""
        rr = self.node.rr
        if rr is None:
            return
        f, db = design.frequency_response(1024)
        nyq = float(f[-1])
        floor = -max(120.0, 20 * np.ceil(p.attenuation_db / 20 + 1))
        fig = Figure(rr, self.node.entity("response"), (0.0, nyq), (floor, 10.0),
                     "frequency (Hz)", "gain (dB)")
        fig.axes(legend=[("|H(f)|", RESPONSE), (f"pass ≤ {p.passband_hz:g} Hz", PASS),
                         (f"stop ≥ {p.stopband_hz:g} Hz, ≤ -{p.attenuation_db:g} dB", STOP)],
                 static=True)
        top = 10.0
        fig.lines("bands", [
            ([0, p.passband_hz, p.passband_hz, 0, 0], [top, top, floor, floor, top]),
            ([p.stopband_hz, nyq, nyq, p.stopband_hz, p.stopband_hz], [top, top, floor, floor, top]),
            ([p.stopband_hz, nyq], [-p.attenuation_db, -p.attenuation_db]),
        ], [PASS + (160,), STOP + (160,), STOP], width=1.0, draw_order=1, static=True)
        fig.lines("gain", [(f, np.maximum(db, floor))], [RESPONSE], width=1.8, draw_order=3,
                  static=True)

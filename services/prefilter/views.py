"""What the prefilter draws in Rerun: the filtered signal and the filter's response."""

import numpy as np

from imuflow.runtime.adapters import EveryNthBatch


class PrefilterViews(EveryNthBatch):
    def __init__(self, node):
        super().__init__(node)
        self.design = None

    def draw(self, stage, out):
        if stage.design is not self.design:
            self.design = stage.design
            self.node.log.info("design at %g Hz: %s", stage.rate, self.design.describe())
            self.response(self.design)
        self.plot(out)

    def response(self, design):
        """Magnitude response in dB against Hz (a 2D strip; floored at -120 dB)."""
        rr = self.node.rr
        if rr is None:
            return
        f, db = design.frequency_response(512)
        rr.log(self.node.entity("response"),
               rr.LineStrips2D([np.column_stack([f, np.maximum(db, -120.0)])]), static=True)

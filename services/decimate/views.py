"""What the decimator draws in Rerun: the decimated signal, every ``log_every``-th batch."""

from imuflow.runtime.adapters import EveryNthBatch


class DecimateViews(EveryNthBatch):
    def __init__(self, node):
        super().__init__(node)
        self.design = None

    def draw(self, stage, out):
        if stage.design is not None and stage.design is not self.design:
            self.design = stage.design
            self.node.log.info("by %d at %g Hz: %s", stage.factor, stage.rate, self.design.describe())
        self.plot(out)

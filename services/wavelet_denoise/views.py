"""What the de-noiser draws in Rerun: the de-noised signal and what it removed."""

from imuflow.msg.imu import AXES


class DenoiseViews:
    def __init__(self, node):
        self.node = node
        self.every = node.params["log_every"]
        self.batches = 0

    def draw(self, stage, out):
        if out is None or not len(out):
            return
        self.batches += 1
        if self.every and self.batches % self.every == 0:
            self.node.plot_imu(out)
            self.node.plot("removed", out.t_ns, stage.removed, names=[f"{n} removed" for n in AXES])

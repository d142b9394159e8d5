"""What the de-noiser draws in Rerun: the de-noised signal and what it removed, gyro and
accel apart (their units differ)."""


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
            self.node.plot("removed/gyro", out.t_ns, stage.removed[:, :3],
                           names=["gyro x removed", "gyro y removed", "gyro z removed"])
            self.node.plot("removed/accel", out.t_ns, stage.removed[:, 3:],
                           names=["accel x removed", "accel y removed", "accel z removed"])

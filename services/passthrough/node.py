"""Pass-through stage: the same samples out, a new header (sequence, sender)."""

from imuflow.msg import imu as imu_msg


class Passthrough:
    def __init__(self, node):
        self.node = node
        self.every = node.params["log_every"]
        self.k = 0

    def on_message(self, name, msg):
        self.node.forward("imu", msg)
        self.k += 1
        if self.every and self.k % self.every == 0:
            self.node.plot_imu(imu_msg.samples_from_message(msg))

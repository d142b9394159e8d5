"""Simulator source service: the simulator stage (imuflow/stages/source_sim.py) on its outputs
(imu, gnss, truth, and rotor when the scenario has rotor vibration)."""

from imuflow.msg import gnss as gnss_msg
from imuflow.msg import imu as imu_msg
from imuflow.msg import nav as nav_msg
from imuflow.msg import vibration as vibration_msg
from imuflow.stages.source_sim import SimSource as Stage


class SimSource:
    def __init__(self, node):
        self.node = node
        self.stage = Stage.from_params(node.params, report=node)

    def run(self):
        node, every = self.node, self.node.params["log_every"]
        for k, b in enumerate(self.stage.batches()):
            imu = b.outputs["imu"]
            fields, arrays = imu_msg.message_parts(imu)
            node.send("imu", arrays, fields, b.watermark_ns)
            fields, arrays = gnss_msg.message_parts(b.outputs["gnss"])
            node.send("gnss", arrays, fields, b.watermark_ns)
            if "truth" in b.outputs:
                node.send("truth", nav_msg.nav_arrays(b.outputs["truth"]), {"kind": "truth"})
            if "rotor" in b.outputs:
                fields, arrays = vibration_msg.rotor_parts(b.outputs["rotor"])
                node.send("rotor", arrays, fields, b.watermark_ns)
            if every and k % every == 0:
                node.plot_imu(imu, "imu/")
            if node.stopping:
                self.stage.stop()
        self.stage.finish()

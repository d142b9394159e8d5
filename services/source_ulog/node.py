"""PX4 ULog source service: the ULog stage (imuflow/stages/source_ulog.py) on one output per
stream, every message with the batch's watermark."""

from imuflow.msg import gnss as gnss_msg
from imuflow.msg import imu as imu_msg
from imuflow.msg import mag as mag_msg
from imuflow.msg import nav as nav_msg
from imuflow.msg import vibration as vibration_msg
from imuflow.stages.source_ulog import UlogSource as Stage


class UlogSource:
    def __init__(self, node):
        self.node = node
        self.stage = Stage.from_params(node.params, report=node)
        for line in self.stage.describe_log():
            node.log.info(line)

    def run(self):
        node = self.node
        for b in self.stage.batches():
            for output, value in b.outputs.items():
                if output == "gnss":
                    fields, arrays = gnss_msg.message_parts(value)
                elif output == "mag":
                    fields, arrays = mag_msg.message_parts(value)
                elif output == "rotor":
                    fields, arrays = vibration_msg.rotor_parts(value)
                elif output in ("reference", "truth"):
                    fields, arrays = nav_msg.nav_fields(value, output), nav_msg.nav_arrays(value)
                else:
                    fields, arrays = imu_msg.message_parts(value)
                    if output == "imu":
                        node.plot_imu(value, "imu/")
                node.send(output, arrays, fields, b.watermark_ns)
            if node.stopping:
                self.stage.stop()
        self.stage.finish()

"""MAVLink source service: the MAVLink stage (imuflow/stages/source_mavlink.py) on a live link or a
log file, one output per stream."""

from imuflow.msg import gnss as gnss_msg
from imuflow.msg import imu as imu_msg
from imuflow.msg import mag as mag_msg
from imuflow.msg import nav as nav_msg
from imuflow.stages.source_mavlink import MavlinkSource as Stage


class MavlinkSource:
    def __init__(self, node):
        self.node = node
        self.stage = Stage.from_params(node.params, report=node)

    def run(self):
        node = self.node
        for b in self.stage.batches():
            for output, value in b.outputs.items():
                if output == "gnss":
                    fields, arrays = gnss_msg.message_parts(value)
                    node.send(output, arrays, fields)
                elif output == "mag":
                    fields, arrays = mag_msg.message_parts(value)
                    node.send(output, arrays, fields)
                elif output in Stage.NAV_KINDS:
                    fields, arrays = nav_msg.reference_parts(value, Stage.NAV_KINDS[output])
                    node.send(output, arrays, fields)
                else:
                    fields, arrays = imu_msg.message_parts(value)
                    node.send(output, arrays, fields)
                    if output == "imu":
                        node.plot_imu(value, "imu/")
            if node.stopping:
                self.stage.stop()
        self.stage.finish()

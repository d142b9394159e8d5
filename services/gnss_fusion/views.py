"""What the fusion draws in Rerun: 3-sigma position bounds, estimated biases, the GNSS outage
flag, the alignment state, innovations (NIS), and the map of the fused track with the fixes
received. (Why it is not aligned goes to the status log through the node's report.)"""

import numpy as np

from imuflow.msg.flags import NavFlag

MAX_MAP_POINTS = 5000     # keep the map light


def _thin(points):
    return points[:: len(points) // MAX_MAP_POINTS + 1] if len(points) > MAX_MAP_POINTS else points


class FusionViews:
    def __init__(self, node):
        self.node = node
        self.track: list = []        # (m, 2) lat/lon deg of the rows
        self.fix_pts: list = []      # (m, 2) lat/lon deg of the fixes received
        self.next_track = None
        self.last_row_ns = 0

    def fixes(self, fixes):
        """Fixes received: drawn with the track (a map shows the latest log only)."""
        if self.node.rr is None or not len(fixes["t_ns"]):
            return
        ll = np.column_stack([fixes["lat_deg"], fixes["lon_deg"]])
        self.fix_pts.append(ll[np.all(np.isfinite(ll), axis=1)])

    def draw(self, out):
        node = self.node
        rows, std, sol = out.solution.t_ns, out.std, out.solution
        if len(out.innovation_t_ns):
            node.plot("innovation", out.innovation_t_ns, out.innovation_nis, names=["NIS"])
        node.plot("std", rows, std[:, 0:3] * 3, names=["3σ north (m)", "3σ east (m)", "3σ down (m)"])
        node.plot("bias/gyro", rows, sol.gyro_bias, names=["gyro bias x", "gyro bias y", "gyro bias z"])
        node.plot("bias/accel", rows, sol.accel_bias, names=["accel bias x", "accel bias y", "accel bias z"])
        outage = (out.flags & NavFlag.GNSS_OUTAGE) != 0
        node.plot("gnss_outage", rows, outage.astype(float), names=["GNSS outage"])
        aligned = (out.flags & NavFlag.ALIGNING) == 0
        node.plot("aligned", rows, aligned.astype(float), names=["aligned"])
        if node.rr is None:
            return
        self.last_row_ns = int(rows[-1])
        self.track.append(np.column_stack([np.degrees(sol.lat_rad), np.degrees(sol.lon_rad)]))
        if self.next_track is None or rows[-1] >= self.next_track:
            self.next_track = int(rows[-1] + node.params["track_period_s"] * 1e9)
            self.map(int(rows[-1]))

    def map(self, t_ns):
        rr = self.node.rr
        rr.set_time("sensor_time", duration=np.timedelta64(t_ns, "ns"))
        rr.log(self.node.entity("map/track"), rr.GeoLineStrings(
            lat_lon=[_thin(np.concatenate(self.track))], colors=[40, 140, 255],
            radii=rr.Radius.ui_points(1.5)))
        if self.fix_pts:
            fixes = np.concatenate(self.fix_pts)
            self.fix_pts = [fixes]
            rr.log(self.node.entity("map/gnss"), rr.GeoPoints(
                lat_lon=_thin(fixes), radii=rr.Radius.ui_points(2.5), colors=[255, 150, 0]))
        rr.reset_time()

    def finish(self):
        if self.track and self.node.rr is not None:
            self.map(self.last_row_ns)

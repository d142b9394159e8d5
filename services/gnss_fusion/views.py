"""What the fusion draws in Rerun: 3-sigma position bounds, estimated biases, the GNSS outage
flag, the alignment state, innovations (NIS), the map of the fused track with the fixes
received (the track wide, the fixes small, so the track shows through), and the same in metres
north/east of the first fix (``track``: a figure that needs no map tiles; the fused track
drawn above the fixes). (Why it is not aligned goes to the node's status document and log.)"""

import numpy as np

from imuflow.ins.earth import lla_to_ned
from imuflow.msg.flags import NavFlag
from imuflow.runtime.figure import Figure, scale_note, track_ranges

FUSED = (40, 140, 255)
GNSS = (255, 150, 0)

MAX_MAP_POINTS = 5000     # keep the map light


def _thin(points):
    return points[:: len(points) // MAX_MAP_POINTS + 1] if len(points) > MAX_MAP_POINTS else points


def _keep(chunks: list) -> list:
    """The points of ``chunks`` as one array, halved (every second point) while it holds more
    than 2 x MAX_MAP_POINTS: the map shows the whole flight, its older part at a lower
    density, and what is kept stays bounded however long the flight (at 10 Hz a list of every
    row grew by 36,000 small arrays an hour, about 5 MB)."""
    pts = np.concatenate(chunks) if len(chunks) > 1 else chunks[0]
    while len(pts) > 2 * MAX_MAP_POINTS:
        pts = pts[::2]
    return [pts]


class FusionViews:
    def __init__(self, node):
        self.node = node
        # (m, 2) lat/lon deg of the rows and of the fixes received, merged into one bounded
        # array at each map (_keep)
        self.track: list = []
        self.fix_pts: list = []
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
        self.track = _keep(self.track)
        track = _thin(self.track[0])
        fixes = None
        if self.fix_pts:
            self.fix_pts = _keep(self.fix_pts)
            fixes = _thin(self.fix_pts[0])
            rr.log(self.node.entity("map/gnss"), rr.GeoPoints(
                lat_lon=fixes, radii=rr.Radius.ui_points(1.5), colors=[GNSS + (200,)]))
        rr.log(self.node.entity("map/track"), rr.GeoLineStrings(
            lat_lon=[track], colors=[FUSED], radii=rr.Radius.ui_points(2.5)))
        self.local(track, fixes)
        rr.reset_time()

    def local(self, track, fixes):
        """North/east in metres of the first fix (or the first row), on the ellipsoid
        (``lla_to_ned`` at zero height: the plot is of the horizontal track)."""
        ref = fixes[0] if fixes is not None and len(fixes) else None
        ok = np.all(np.isfinite(track), axis=1)
        if ref is None:
            if not ok.any():
                return
            ref = track[ok][0]

        def ne(ll):
            lat, lon = np.radians(ll[:, 0]), np.radians(ll[:, 1])
            p = lla_to_ned(lat, lon, np.zeros_like(lat), *np.radians(ref), 0.0)
            return p[:, 0], p[:, 1]

        n_t, e_t = ne(track[ok])
        n_f, e_f = ne(fixes) if fixes is not None else (np.zeros(0), np.zeros(0))
        n_all, e_all = np.concatenate([n_t, n_f]), np.concatenate([e_t, e_f])
        if not len(n_all):
            return
        xr, yr, stretch = track_ranges(e_all, n_all)
        fig = Figure(self.node.rr, self.node.entity("track"), xr, yr, "east (m)", "north (m)")
        fig.axes(legend=[("GNSS fix", GNSS), ("fused", FUSED)], note=scale_note(stretch))
        if len(n_f):
            fig.points("gnss", e_f, n_f, GNSS, radius=2.2, draw_order=1)
        if len(n_t) >= 2:     # above the fixes and narrower than them: both stay visible
            fig.lines("fused", [(e_t, n_t)], [FUSED], width=1.0, draw_order=2)

    def finish(self):
        if self.track and self.node.rr is not None:
            self.map(self.last_row_ns)

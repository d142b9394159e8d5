"""What the evaluation draws in Rerun: position errors with their 3-sigma bounds, velocity and
attitude errors, and the truth's track on the map."""

import numpy as np

NAMES = ["north", "east", "down", "+3σ N", "+3σ E", "+3σ D", "-3σ N", "-3σ E", "-3σ D"]
BOUNDS = ["horizontal", "3σ horizontal: 3 sqrt(σN² + σE²)", "|down|", "3σ down"]
NED_COLORS = [(235, 70, 70), (70, 200, 90), (70, 130, 245)]   # north red, east green, down blue


class NavEvalViews:
    def __init__(self, node):
        self.node = node
        self.styled = False
        self.truth_track: list = []

    def truth(self, sol):
        if self.node.rr is not None and np.isfinite(sol.lat_rad).any():
            self.truth_track.append(np.degrees(np.column_stack([sol.lat_rad[::10], sol.lon_rad[::10]])))

    def style(self):
        """Each axis's 3-sigma bounds thin, in its colour (logged once)."""
        rr, c = self.node.rr, NED_COLORS
        self.styled = True
        rr.log(self.node.entity("error"), rr.SeriesLines(
            names=NAMES, colors=c + [x + (150,) for x in c] * 2, widths=[2.0] * 3 + [1.0] * 6), static=True)
        rr.log(self.node.entity("error_bounds"), rr.SeriesLines(
            names=BOUNDS, colors=[c[0], c[0] + (150,), c[2], c[2] + (150,)],
            widths=[2.0, 1.0, 2.0, 1.0]), static=True)

    def draw(self, ev):
        if ev is None:
            return
        node, err, std = self.node, ev.errors, ev.std
        t = err.t_ns
        node.plot("error", t, np.column_stack([err.ned, 3 * std[:, :3], -3 * std[:, :3]]), names=NAMES)
        if node.rr is not None and not self.styled:
            self.style()
        node.plot("horizontal", t, np.column_stack([err.horizontal, err.d3]), names=["horizontal", "3D"])
        # the overview's error plot: magnitudes against their 3-sigma bounds, all >= 0 (a
        # symmetric +-range of tens of metres gets a single y label in Rerun's plots)
        node.plot("error_bounds", t, np.column_stack([
            err.horizontal, 3 * np.hypot(std[:, 0], std[:, 1]), np.abs(err.ned[:, 2]), 3 * std[:, 2]]),
            names=BOUNDS)
        node.plot("velocity_error", t, err.vel, names=["v north", "v east", "v down"])
        node.plot("attitude_error_deg", t, np.degrees(err.att), names=["roll", "pitch", "yaw"])

    def finish(self):
        rr = self.node.rr
        if rr is not None and self.truth_track:
            rr.log(self.node.entity("map/truth"), rr.GeoLineStrings(
                lat_lon=[np.concatenate(self.truth_track)], colors=[40, 200, 40],
                radii=rr.Radius.ui_points(4.0)), static=True)

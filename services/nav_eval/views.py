"""What the evaluation draws in Rerun: against a truth, the position errors with their 3-sigma
bounds, velocity and attitude errors; against a reference (the autopilot's estimate), the same
as *differences*, under their own names; the truth's and the reference's tracks on the map,
and with the estimate in metres north/east of the truth's (else the reference's) start
(``track``: a figure that needs no map tiles)."""

import numpy as np

from imuflow.ins.earth import lla_to_ned
from imuflow.runtime.figure import Figure, scale_note, track_ranges

NAMES = ["north", "east", "down", "+3σ N", "+3σ E", "+3σ D", "-3σ N", "-3σ E", "-3σ D"]
BOUNDS = ["horizontal", "3σ horizontal", "|down|", "3σ down"]   # 3σ horizontal: 3 sqrt(σN² + σE²)
NED_COLORS = [(235, 70, 70), (70, 200, 90), (70, 130, 245)]   # north red, east green, down blue
TRACK_COLORS = {"truth": [40, 200, 40], "reference": [200, 120, 40], "estimate": [40, 140, 255]}
TRACK_NAMES = {"truth": "truth", "reference": "autopilot's estimate", "estimate": "fused"}

# entity names of each kind of comparison: errors against a truth, differences from a reference
ENTITIES = {
    "truth": {"ned": "error", "bounds": "error_bounds", "horizontal": "horizontal",
              "velocity": "velocity_error", "attitude": "attitude_error_deg"},
    "reference": {"ned": "difference", "bounds": "difference_bounds",
                  "horizontal": "difference_horizontal", "velocity": "velocity_difference",
                  "attitude": "attitude_difference_deg"},
}


class NavEvalViews:
    def __init__(self, node):
        self.node = node
        self.styled: set = set()
        self.tracks: dict[str, list] = {}

    def track(self, sol, kind):
        """Collect the map track of a truth or a reference (drawn at the end)."""
        if self.node.rr is not None and np.isfinite(sol.lat_rad).any():
            ok = np.isfinite(sol.lat_rad[::10])
            self.tracks.setdefault(kind, []).append(
                np.degrees(np.column_stack([sol.lat_rad[::10][ok], sol.lon_rad[::10][ok]])))

    def style(self, names):
        """Each axis's 3-sigma bounds thin, in its colour (logged once per kind)."""
        rr, c = self.node.rr, NED_COLORS
        rr.log(self.node.entity(names["ned"]), rr.SeriesLines(
            names=NAMES, colors=c + [x + (150,) for x in c] * 2, widths=[2.0] * 3 + [1.0] * 6), static=True)
        rr.log(self.node.entity(names["bounds"]), rr.SeriesLines(
            names=BOUNDS, colors=[c[0], c[0] + (150,), c[2], c[2] + (150,)],
            widths=[2.0, 1.0, 2.0, 1.0]), static=True)

    def draw(self, evaluated):
        for ev in evaluated or ():
            self._draw(ev)

    def _draw(self, ev):
        node, err, std = self.node, ev.errors, ev.std
        names = ENTITIES[ev.kind]
        t = err.t_ns
        node.plot(names["ned"], t, np.column_stack([err.ned, 3 * std[:, :3], -3 * std[:, :3]]), names=NAMES)
        if node.rr is not None and ev.kind not in self.styled:
            self.styled.add(ev.kind)
            self.style(names)
        node.plot(names["horizontal"], t, np.column_stack([err.horizontal, err.d3]), names=["horizontal", "3D"],
                  colors=[NED_COLORS[0], (200, 110, 230)])
        # the overview's plot: magnitudes against their 3-sigma bounds, all >= 0 (a
        # symmetric +-range of tens of metres gets a single y label in Rerun's plots)
        node.plot(names["bounds"], t, np.column_stack([
            err.horizontal, 3 * np.hypot(std[:, 0], std[:, 1]), np.abs(err.ned[:, 2]), 3 * std[:, 2]]),
            names=BOUNDS)
        # what the truth or reference does not carry (SIMSTATE: velocity; GLOBAL_POSITION_INT:
        # attitude) is not compared: no plot of NaN
        if np.isfinite(err.vel).any():
            node.plot(names["velocity"], t, err.vel, names=["v north", "v east", "v down"])
        if np.isfinite(err.att).any():
            node.plot(names["attitude"], t, np.degrees(err.att), names=["roll", "pitch", "yaw"])

    def finish(self):
        rr = self.node.rr
        if rr is None:
            return
        tracks = {k: np.concatenate(p) for k, p in self.tracks.items()}
        for kind, ll in tracks.items():
            if kind == "estimate":
                continue        # the fusion draws its own on its map
            rr.log(self.node.entity(f"map/{kind}"), rr.GeoLineStrings(
                lat_lon=[ll], colors=TRACK_COLORS.get(kind, [150, 150, 150]),
                radii=rr.Radius.ui_points(4.0)), static=True)
        self.local(tracks)

    def local(self, tracks):
        """The tracks in metres north/east of the truth's (else the reference's) first point
        (``lla_to_ned`` at zero height: the plot is of the horizontal tracks)."""
        ref = next((tracks[k] for k in ("truth", "reference") if k in tracks and len(tracks[k])), None)
        if ref is None:
            return
        lat0, lon0 = np.radians(ref[0])
        ne = {}
        for k, ll in tracks.items():
            if len(ll) >= 2:
                lat, lon = np.radians(ll[:, 0]), np.radians(ll[:, 1])
                p = lla_to_ned(lat, lon, np.zeros_like(lat), lat0, lon0, 0.0)
                ne[k] = (p[:, 0], p[:, 1])
        if not ne:
            return
        n_all = np.concatenate([n for n, _ in ne.values()])
        e_all = np.concatenate([e for _, e in ne.values()])
        xr, yr, stretch = track_ranges(e_all, n_all)
        fig = Figure(self.node.rr, self.node.entity("track"), xr, yr, "east (m)", "north (m)")
        kinds = [k for k in ("truth", "reference", "estimate") if k in ne]
        fig.axes(legend=[(TRACK_NAMES[k], tuple(TRACK_COLORS[k])) for k in kinds], static=True,
                 note=scale_note(stretch))
        for order, k in enumerate(kinds):
            n, e = ne[k]
            fig.lines(k, [(e, n)], [tuple(TRACK_COLORS[k])], width=2.5 if k == "truth" else 1.3,
                      draw_order=order, static=True)

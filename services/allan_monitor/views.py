"""What the Allan monitor draws in Rerun: the Allan deviation on log-log axes (2D line
strips with a decade grid: Rerun has no log axes) and the identified N and B over time."""

import numpy as np

# gyro x/y/z in warm colours, accel x/y/z in cool ones: the two groups apart at a glance
COLORS = [(255, 90, 60), (255, 170, 40), (230, 70, 160), (60, 150, 255), (40, 200, 200), (150, 120, 255)]
GRID = (90, 90, 90)


class AllanViews:
    def __init__(self, node):
        self.node = node
        self._grid = None

    def draw(self, res):
        """The Allan plot as 2D line strips: x = log10 tau (s), y = -log10 ADEV (a 2D view's y
        axis points down, so minus puts large deviations at the top as on paper), with a
        decade grid labelled in real units (a 2D view has no axes of its own)."""
        rr = self.node.rr
        if rr is None:
            return
        t = res.sensor_time_ns or 0
        strips = []
        for ax in res.axes:
            ok = np.isfinite(ax.adev) & (ax.adev > 0)
            strips.append(np.column_stack([np.log10(ax.taus[ok]), -np.log10(ax.adev[ok])]))
        rr.set_time("sensor_time", duration=np.timedelta64(int(t), "ns"))
        rr.log(self.node.entity("adev"), rr.LineStrips2D(strips, colors=COLORS[:len(strips)],
                                                        radii=rr.Radius.ui_points(1.5),
                                                        labels=[a.axis for a in res.axes],
                                                        show_labels=False))
        # one label per sensor, just above the middle of its first axis's curve
        heads = [(i, a.axis.split("_")[0]) for i, a in enumerate(res.axes)
                 if len(strips[i]) and (i == 0 or res.axes[i - 1].axis.split("_")[0] != a.axis.split("_")[0])]
        if heads:
            units = {"gyro": "rad/s", "accel": "m/s²"}
            rr.log(self.node.entity("adev/labels"), rr.Points2D(
                [strips[i][len(strips[i]) // 2] - (0.0, 0.35) for i, _ in heads],
                radii=rr.Radius.ui_points(0.1),
                colors=[COLORS[i] for i, _ in heads],
                labels=[f"{g} x y z ({units.get(g, '')})" for _, g in heads]))
        rr.reset_time()
        self.log_grid(strips)
        for sensor in ("gyro", "accel"):     # one plot per sensor: their units differ
            axes = [a for a in res.axes if a.axis.startswith(sensor)]
            if axes:
                self.node.plot(f"params/{sensor}", np.array([t]),
                               np.array([[a.n.value for a in axes] + [a.b.value for a in axes]]),
                               names=[f"N {a.axis}" for a in axes] + [f"B {a.axis}" for a in axes])

    def log_grid(self, strips):
        """Decade grid lines and labels (static), re-logged when the data extend past them."""
        pts = np.concatenate([s for s in strips if len(s)]) if any(len(s) for s in strips) else None
        if pts is None:
            return
        x0, x1 = int(np.floor(pts[:, 0].min())), int(np.ceil(pts[:, 0].max()))
        y0, y1 = int(np.floor(pts[:, 1].min())), int(np.ceil(pts[:, 1].max()))
        if self._grid == (x0, x1, y0, y1):
            return
        self._grid = (x0, x1, y0, y1)
        rr = self.node.rr
        lines = [[(x, y0), (x, y1)] for x in range(x0, x1 + 1)] + \
                [[(x0, y), (x1, y)] for y in range(y0, y1 + 1)]
        rr.log(self.node.entity("adev/grid"), rr.LineStrips2D(
            lines, colors=[GRID] * len(lines), radii=rr.Radius.ui_points(0.5), draw_order=-10.0),
            static=True)

        def tau(k):
            return f"{10.0 ** k:g} s"
        labels = [((x, y1 + 0.25), tau(x)) for x in range(x0, x1 + 1)] + \
                 [((x0 - 0.45, y), f"1e{-y}") for y in range(y0, y1 + 1)]
        rr.log(self.node.entity("adev/grid_labels"), rr.Points2D(
            [p for p, _ in labels], labels=[s for _, s in labels], colors=[(170, 170, 170)] * len(labels),
            radii=rr.Radius.ui_points(0.1), show_labels=True, draw_order=-5.0), static=True)

"""What the Allan monitor draws in Rerun: one Allan-deviation figure per sensor (their units
differ), on titled log-log axes (``imuflow.runtime.figure``: Rerun's plots have no log axes),
with the measured deviation per axis, the identified five-term model with the bounds of its
terms (each axis's, in white: the measured curve shows which axis departs), and the IEEE Std 952 reference slopes -1/2 (N), 0 (B) and
+1/2 (K); and the identified N and B over time."""

import numpy as np

from imuflow.allan.model import model_adev
from imuflow.runtime.figure import AXIS_COLORS, Figure, decade_range

UNITS = {"gyro": "rad/s", "accel": "m/s²"}
MODEL = (235, 235, 235)
SLOPE = (150, 150, 110)


class AllanViews:
    def __init__(self, node):
        self.node = node

    def draw(self, res):
        rr = self.node.rr
        if rr is None:
            return
        t = res.sensor_time_ns or 0
        rr.set_time("sensor_time", duration=np.timedelta64(int(t), "ns"))
        for sensor in ("gyro", "accel"):
            axes = [a for a in res.axes if a.sensor == sensor]
            if axes:
                self.figure(sensor, axes)
        rr.reset_time()
        for sensor in ("gyro", "accel"):     # one plot per sensor and term: their units differ
            axes = [a for a in res.axes if a.sensor == sensor]
            if axes:
                self.node.plot(f"params/{sensor}/N", np.array([t]), np.array([[a.n.value for a in axes]]),
                               names=[f"N {a.axis.split('_')[-1]}" for a in axes])
                self.node.plot(f"params/{sensor}/B", np.array([t]), np.array([[a.b.value for a in axes]]),
                               names=[f"B {a.axis.split('_')[-1]}" for a in axes])

    def figure(self, sensor, axes):
        taus = np.concatenate([a.taus for a in axes])
        devs = np.concatenate([np.concatenate([a.adev, a.lo, a.hi]) for a in axes])
        fig = Figure(self.node.rr, self.node.entity(f"adev/{sensor}"), decade_range(taus),
                     decade_range(devs), "cluster time τ (s)", f"Allan deviation σ(τ) ({UNITS[sensor]})",
                     x_log=True, y_log=True)
        colors = AXIS_COLORS[:len(axes)]
        fig.axes(legend=[(f"{a.axis.split('_')[-1]} measured", c) for a, c in zip(axes, colors)]
                 + [("model", MODEL), ("its bounds", MODEL + (140,)), ("slopes -½ 0 +½", SLOPE)])
        fig.lines("measured", [(a.taus, a.adev) for a in axes], colors, width=1.8, draw_order=5)
        dense = [np.geomspace(a.taus[0], a.taus[-1], 80) if len(a.taus) else a.taus for a in axes]
        model, bounds = [], []
        for a, tt in zip(axes, dense):
            model.append((tt, a.model_adev(tt)))
            for side in ("lo", "hi"):
                bounds.append((tt, model_adev(tt, {k: getattr(v, side) for k, v in a.terms.items()})))
        fig.lines("model", model, [MODEL] * len(model), width=0.9, draw_order=4)
        fig.lines("model_bounds", bounds, [MODEL + (90,)] * len(bounds), width=0.5, draw_order=4)
        self.slopes(fig, axes[0], dense[0])

    def slopes(self, fig, a, tt):
        """Reference lines of slope -1/2 through N at tau = 1 s, 0 at the bias-instability floor
        (0.664 B) and +1/2 through K at tau = 3 s, where the model has those terms."""
        if not len(tt):
            return
        lines, labels, pts = [], [], []
        n, b, k = a.n.value, a.b.value, a.k.value
        if n > 0:
            lines.append((tt, n / np.sqrt(tt)))
            labels.append("-½: N")
            pts.append((tt[len(tt) // 8], n / np.sqrt(tt[len(tt) // 8])))
        if b > 0:
            lines.append((tt, np.full_like(tt, b * np.sqrt(2 * np.log(2) / np.pi))))
            labels.append("0: B")
            pts.append((tt[len(tt) // 2], b * np.sqrt(2 * np.log(2) / np.pi)))
        if k > 0:
            lines.append((tt, k * np.sqrt(tt / 3.0)))
            labels.append("+½: K")
            pts.append((tt[-len(tt) // 6], k * np.sqrt(tt[-len(tt) // 6] / 3.0)))
        fig.lines("slopes", lines, [SLOPE] * len(lines), width=0.7, draw_order=1)
        if pts:
            x, y = np.array(pts).T
            fig.points("slopes/labels", x, y, SLOPE, radius=1.5, labels=labels, draw_order=1)

"""A readable 2D figure drawn with Rerun primitives, for what Rerun's time-series view cannot
show: log axes (the Allan deviation), an x axis other than time (a filter's response in Hz, a
PSD, a north/east track in metres).

Rerun 0.41's plots have a time x axis and linear axes only, so a figure is drawn into a 2D
view as line strips and labelled points on a fixed canvas of ``W`` x ``H`` units (y down, as
in every 2D view): a frame, a grid at "nice" ticks (decades on a log axis), tick labels, the
axis titles with their units, a legend of coloured names, then the data. Because the canvas
is fixed, the blueprint frames every figure view the same way (:data:`VISUAL_BOUNDS`).

Data go through :meth:`Figure.xy` (data units to canvas); what falls outside the ranges is
clipped to the frame so one outlier cannot hide the rest.
"""

from __future__ import annotations

import math

import numpy as np

W, H = 1000.0, 500.0
"""Canvas of the plotting area, 2D-view units (y down)."""

LEGEND_W = 340.0
"""Width right of the frame for the legend (one coloured name a line)."""

VISUAL_BOUNDS = ((-150.0, W + LEGEND_W), (-70.0, H + 105.0))
"""x and y ranges a view of a figure shows: the frame, tick labels, titles and legend."""

GRID = (80, 80, 80)
FRAME = (170, 170, 170)
TEXT = (200, 200, 200)
AXIS_COLORS = [(235, 75, 75), (75, 200, 95), (80, 140, 255)]
"""x red, y green, z blue: the same in every figure and time-series plot."""


# a perceptually ordered colour scale (viridis' anchors): dark violet, blue, teal, green, yellow
CMAP = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], float)


def colour_map(u) -> np.ndarray:
    """RGB (uint8) of ``u`` in [0, 1] (clipped; NaN as 0) on :data:`CMAP`."""
    u = np.clip(np.nan_to_num(np.asarray(u, dtype=np.float64), nan=0.0), 0.0, 1.0) * (len(CMAP) - 1)
    i = np.minimum(u.astype(int), len(CMAP) - 2)
    f = (u - i)[..., None]
    return (CMAP[i] * (1 - f) + CMAP[i + 1] * f).astype(np.uint8)


def nice_ticks(lo: float, hi: float, n: int = 6) -> np.ndarray:
    """About ``n`` round ticks (1, 2, 5 x 10^k) covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return np.array([lo])
    raw = (hi - lo) / max(n - 1, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = np.arange(first, hi + step * 1e-6, step)
    return np.round(ticks / step) * step


def nice_range(lo: float, hi: float, n: int = 6, pad: float = 0.0) -> tuple[float, float]:
    """[lo, hi] widened to round ticks (``pad`` of the span added first); a flat or empty
    range becomes a unit one."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return 0.0, 1.0
    if hi - lo < 1e-12 * max(1.0, abs(lo), abs(hi)):
        lo, hi = lo - 0.5 * max(abs(lo), 1.0), hi + 0.5 * max(abs(hi), 1.0)
    span = hi - lo
    lo, hi = lo - pad * span, hi + pad * span
    t = nice_ticks(lo, hi, n)
    step = t[1] - t[0] if len(t) > 1 else 1.0
    return float(math.floor(lo / step + 1e-9) * step), float(math.ceil(hi / step - 1e-9) * step)


def _at_least(lo: float, hi: float, span: float) -> tuple[float, float]:
    c, h = (lo + hi) / 2, max(hi - lo, span) / 2
    return c - h, c + h


def track_ranges(east, north, max_stretch: float = 20.0, min_span_m: float = 20.0):
    """Axis ranges of a north/east track plot, m: at one scale for both axes (a track's shape
    as it is) unless that would squeeze one axis by more than ``max_stretch`` (a straight
    flight of 90 km with a 40 m excursion); then each axis its own range, at least
    ``min_span_m`` wide. Returns
    ``(x_range, y_range, stretch)``, stretch 1 at one scale, else how many times the east
    axis is magnified against the north one (below 1: north magnified)."""
    # an axis spans at least min_span_m (GNSS noise): centimetres of a straight leg magnified
    # a hundred thousand times would be noise drawn as a path
    x0, x1 = nice_range(*_at_least(float(np.min(east)), float(np.max(east)), min_span_m), pad=0.05)
    y0, y1 = nice_range(*_at_least(float(np.min(north)), float(np.max(north)), min_span_m), pad=0.05)
    sx, sy = (x1 - x0) / W, (y1 - y0) / H          # metres per canvas unit
    if max(sx, sy) / min(sx, sy) > max_stretch:
        return (x0, x1), (y0, y1), sy / sx
    s = max(sx, sy)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return (cx - s * W / 2, cx + s * W / 2), (cy - s * H / 2, cy + s * H / 2), 1.0


def scale_note(stretch: float) -> str:
    """What :func:`track_ranges`' stretch means, for a figure's note."""
    if stretch == 1.0:
        return "north and east at one scale"
    return (f"not to scale: east magnified {stretch:.0f}x" if stretch > 1
            else f"not to scale: north magnified {1 / stretch:.0f}x")


def decade_range(values) -> tuple[float, float]:
    """The decades enclosing the positive finite ``values``."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v) & (v > 0)]
    if not len(v):
        return 1e-3, 1.0
    lo, hi = math.floor(math.log10(v.min())), math.ceil(math.log10(v.max()))
    return 10.0 ** lo, 10.0 ** max(hi, lo + 1)


def _fmt(v: float) -> str:
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e6 or a < 1e-3:
        return f"{v:.0e}".replace("e-0", "e-").replace("e+0", "e")
    return f"{v:g}"


def _log_label(k: int) -> str:
    return {0: "1", 1: "10", 2: "100", -1: "0.1", -2: "0.01"}.get(k, f"1e{k}")


class Figure:
    """One figure under entity ``path``: axes ``x_range``, ``y_range`` (data units, log10
    spaced where ``x_log`` / ``y_log``), titled ``x_title`` / ``y_title`` (with units);
    ``rr`` the rerun module, ``rec`` a ``RecordingStream`` to log to (default: the global
    recording)."""

    def __init__(self, rr, path: str, x_range, y_range, x_title: str, y_title: str,
                 x_log: bool = False, y_log: bool = False, rec=None):
        self.rr, self.path = rr, path.rstrip("/")
        self.log = rec.log if rec is not None else rr.log     # a recording of its own, or the global one
        self.x_log, self.y_log = x_log, y_log
        self.x_title, self.y_title = x_title, y_title
        self.x0, self.x1 = (math.log10(v) for v in x_range) if x_log else map(float, x_range)
        self.y0, self.y1 = (math.log10(v) for v in y_range) if y_log else map(float, y_range)

    # -- coordinates ------------------------------------------------------------------------
    def _u(self, v, log, a, b):
        v = np.asarray(v, dtype=np.float64)
        if log:
            with np.errstate(divide="ignore", invalid="ignore"):
                v = np.where(v > 0, np.log10(np.where(v > 0, v, 1.0)), np.nan)
        return (v - a) / (b - a)

    def xy(self, x, y) -> np.ndarray:
        """Canvas points (n, 2) of data ``x``, ``y``: clipped to the frame, non-finite rows
        dropped."""
        u = np.clip(self._u(x, self.x_log, self.x0, self.x1), 0.0, 1.0)
        v = np.clip(self._u(y, self.y_log, self.y0, self.y1), 0.0, 1.0)
        p = np.column_stack([u * W, (1.0 - v) * H])
        return p[np.all(np.isfinite(p), axis=1)]

    # -- drawing ----------------------------------------------------------------------------
    def axes(self, legend: list[tuple[str, tuple]] | None = None, static: bool = False,
             note: str | None = None) -> None:
        """Frame, grid, tick labels, axis titles and legend (``[(text, colour)]``); ``note``
        follows the x axis's title."""
        rr = self.rr
        xt = self._ticks(self.x0, self.x1, self.x_log)
        yt = self._ticks(self.y0, self.y1, self.y_log)
        grid = [[(u * W, 0.0), (u * W, H)] for u, _ in xt] + [[(0.0, (1 - v) * H), (W, (1 - v) * H)]
                                                            for v, _ in yt]
        self.log(f"{self.path}/axes/grid", rr.LineStrips2D(
            grid or [[(0, 0), (0, 0)]], colors=[GRID], radii=rr.Radius.ui_points(0.5),
            draw_order=-20.0), static=static)
        self.log(f"{self.path}/axes/frame", rr.LineStrips2D(
            [[(0, 0), (W, 0), (W, H), (0, H), (0, 0)]], colors=[FRAME],
            radii=rr.Radius.ui_points(0.8), draw_order=-10.0), static=static)
        pts = [(u * W, H + 24.0) for u, _ in xt] + [(-60.0, (1 - v) * H) for v, _ in yt] + \
              [(W / 2, H + 70.0), (W * 0.3, -45.0)]
        x_title = f"{self.x_title}; {note}" if note else self.x_title   # under the frame: room
        text = [s for _, s in xt] + [s for _, s in yt] + [x_title, self.y_title]
        self.log(f"{self.path}/axes/labels", rr.Points2D(
            pts, labels=text, colors=[TEXT], radii=rr.Radius.ui_points(0.01), show_labels=True,
            draw_order=-5.0), static=static)
        if legend:
            self.legend(legend, static=static)

    def legend(self, entries: list[tuple[str, tuple]], static: bool = False) -> None:
        """The names, each in its colour, one a line right of the frame (a label is centred
        on its point: a column keeps them apart at any zoom)."""
        rr = self.rr
        step = min(70.0, H / max(len(entries), 1))
        self.log(f"{self.path}/axes/legend", rr.Points2D(
            [(W + LEGEND_W / 2, 20.0 + step * i) for i in range(len(entries))],
            labels=[t for t, _ in entries], colors=[c for _, c in entries],
            radii=rr.Radius.ui_points(0.01), show_labels=True), static=static)

    def lines(self, name: str, curves, colors, width: float = 1.5, draw_order: float = 0.0,
              static: bool = False) -> None:
        """``curves``: [(x, y)] in data units, one colour each."""
        rr = self.rr
        strips, cols = [], []
        for (x, y), c in zip(curves, colors):
            p = self.xy(x, y)
            if len(p) >= 2:
                strips.append(p)
                cols.append(c)
        if strips:
            self.log(f"{self.path}/{name}", rr.LineStrips2D(
                strips, colors=cols, radii=rr.Radius.ui_points(width), draw_order=draw_order),
                static=static)

    def points(self, name: str, x, y, color, radius: float = 2.0, labels=None,
               draw_order: float = 0.0, static: bool = False) -> None:
        rr = self.rr
        p = self.xy(x, y)
        if len(p):
            self.log(f"{self.path}/{name}", rr.Points2D(
                p, colors=[color], radii=rr.Radius.ui_points(radius), labels=labels,
                show_labels=labels is not None, draw_order=draw_order), static=static)

    def image(self, name: str, values, lo: float, hi: float, unit: str,
              static: bool = False) -> None:
        """``values`` (rows, columns; the first row at the top of the frame, i.e. the high end
        of a y axis) colour-mapped over [lo, hi] filling the frame, and its colour bar right of
        the frame, labelled in ``unit``."""
        rr = self.rr
        v = np.asarray(values, dtype=np.float64)
        img = colour_map((v - lo) / (hi - lo if hi > lo else 1.0))
        h, w = img.shape[:2]
        self.log(f"{self.path}/{name}", rr.Transform3D(scale=[W / w, H / h, 1.0]), static=static)
        self.log(f"{self.path}/{name}", rr.Image(img, draw_order=-30.0), static=static)
        bar = colour_map(np.linspace(1, 0, 64))[:, None, :].repeat(4, axis=1)
        x0, bw = W + 30.0, 36.0
        self.log(f"{self.path}/colour_bar", rr.Transform3D(translation=[x0, 0.0, 0.0],
                                                         scale=[bw / 4, H / 64, 1.0]), static=static)
        self.log(f"{self.path}/colour_bar", rr.Image(bar), static=static)
        ticks = nice_ticks(lo, hi, 5)
        ticks = ticks[(ticks >= lo - 1e-9) & (ticks <= hi + 1e-9)]
        self.log(f"{self.path}/colour_bar_labels", rr.Points2D(
            [(x0 + bw + 75.0, H * (hi - t) / (hi - lo if hi > lo else 1.0)) for t in ticks]
            + [(x0 + bw + 60.0, -35.0)],
            labels=[_fmt(float(t)) for t in ticks] + [unit], colors=[TEXT],
            radii=rr.Radius.ui_points(0.01), show_labels=True), static=static)

    def _ticks(self, a, b, log):
        if log:
            ks = range(math.ceil(a - 1e-9), math.floor(b + 1e-9) + 1)
            return [((k - a) / (b - a), _log_label(k)) for k in ks]
        return [((t - a) / (b - a), _fmt(float(t))) for t in nice_ticks(a, b)]

"""Rerun sinks of a run: the per-node files, their merge, and the default blueprint.

Every node logs under ``/<node_id>/...`` on the timeline ``sensor_time`` into the run's one
recording id, each process saving its own ``.rrd`` (a process that dies keeps what it flushed),
in parts of at most :data:`PART_CHUNKS` chunks (:class:`PartedSave`). At the end the runner
merges the parts with ``rerun rrd merge`` into one file that opens in ``rerun`` and passes
``rerun rrd verify``.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path


def rerun_cli() -> str:
    """Path of the ``rerun`` command of this environment."""
    local = Path(sys.executable).parent / "rerun"
    return str(local) if local.exists() else (shutil.which("rerun") or "rerun")


PART_CHUNKS = 4096
"""Chunks a node logs into one ``.rrd`` part before it closes it and opens the next, chunks.

Rerun's file sink keeps a manifest row of every chunk it has written, one entry per timeline
and component column the recording has, for the footer it writes when the file is closed
(``re_log_encoding`` ``RrdManifestBuilder``): memory that grows with the chunks logged until
then. For the fusion (six time series a batch beside its map and track figures: about 2.9 kB a
chunk) that was about 60 MB per hour of sensor time at one batch a second (issue 17). A part
closed every ``PART_CHUNKS`` keeps at most that many rows (about 12 MB for the fusion); the
parts merge into the same recording (benchmarks/bench_fusion_memory.py). What is counted is
the node's time series (``Node.plot``: one ``send_columns``, one chunk), the bulk of its
chunks; its other ``log`` calls (text, figures, status documents) go into the open part
uncounted."""


class PartedSave:
    """A node's Rerun file sink in parts: ``path``, then ``<stem>.p1.rrd``, ``<stem>.p2.rrd``,
    ... beside it, a new part (``rr.save``: the previous one closed with its footer) once
    ``part_chunks`` chunks have been counted (:meth:`count`) into the current one.

    Parameters
    ----------
    rr : the rerun module, its global recording initialised
    path : the first part's path (``<node>.<incarnation>.rrd`` in the run's ``rerun`` folder)
    part_chunks : chunks a part holds at most (:data:`PART_CHUNKS`)
    """

    def __init__(self, rr, path, part_chunks: int = PART_CHUNKS):
        if part_chunks < 1:
            raise ValueError(f"part_chunks must be at least 1, got {part_chunks}")
        self.rr, self.path, self.part_chunks = rr, Path(path), int(part_chunks)
        self.part = 0       # index of the part being written
        self.chunks = 0     # chunks counted into it
        rr.save(str(self.path))

    def part_path(self, k: int) -> Path:
        """The path of part ``k`` (0: ``path`` itself)."""
        if k == 0:
            return self.path
        return self.path.with_name(f"{self.path.stem}.p{k}{self.path.suffix}")

    def count(self, n: int = 1) -> None:
        """``n`` more chunks logged (one ``send_columns`` call is one); opens the next part
        when the current one is full."""
        self.chunks += n
        if self.chunks >= self.part_chunks:
            self.part += 1
            self.chunks = 0
            self.rr.save(str(self.part_path(self.part)))


def merge(parts: list[Path], out: Path) -> tuple[bool, str]:
    """Merge ``parts`` into ``out`` and verify it; (ok, message)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    r = subprocess.run([rerun_cli(), "rrd", "merge", "--continue-on-error", *map(str, parts),
                        "-o", str(out)], capture_output=True, text=True)
    if r.returncode != 0:
        return False, (r.stderr or r.stdout).strip()[-2000:]
    return verify(out)


def verify(path: Path) -> tuple[bool, str]:
    r = subprocess.run([rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True)
    return r.returncode == 0, (r.stderr or r.stdout).strip()[-2000:]


# colours of the stages overlaid in one overview plot, in graph order (raw first)
STAGE_COLORS = [((150, 150, 150), "grey"), ((255, 140, 0), "orange"), ((40, 140, 255), "blue"),
                ((60, 200, 90), "green"), ((220, 50, 80), "red"), ((190, 90, 230), "violet")]
ROLE_ORDER = ["signal", "error", "difference", "allan", "track", "map", "accel", "spectrum",
              "status"]
WINDOW_S = 20.0
"""Time series of high-rate signals (roles ``signal``, ``accel``, or a view's ``window_s``)
show this much sensor time before the cursor: 100 Hz noise over 300 s is a grey band."""
MAX_CELLS = 6
OPTIONAL = ("accel", "spectrum", "difference")
"""Roles left out of the overview, in this order, while it has more than ``MAX_CELLS`` cells
(each node's tab still shows them)."""
SEPARATE = ("figure", "document", "spatial2d", "tensor")
"""View kinds shown side by side in the overview, one per node, never overlaid (a figure's
axes are its own: gyro and accel Allan deviations, say)."""


def blueprint(pipe):
    """The default layout: an overview tab, then one tab per node.

    A service's manifest may list ``rerun_views`` (``{kind: timeseries|map|figure|document|
    spatial2d|text|tensor, origin: path, name: title, role: ROLE, input: NAME, window_s: S}``;
    with ``input`` only where the node has that input wired). A ``figure`` is a 2D view of an
    ``imuflow.runtime.figure.Figure`` (titled axes drawn as primitives), framed to the figure's
    canvas. Views with the same ``role`` from different nodes go into one cell of the
    overview, in graph order: time series and maps overlaid in one view (``signal``: raw,
    low-passed and de-noised gyro x; ``map``: truth, GNSS and fused track; ``error``,
    ``difference``), the other kinds one view each (``allan``: one Allan figure per sensor;
    ``track``: the local north/east plot; ``status``: the alignment, counters and warnings).

    Time series of high-rate signals show the last ``WINDOW_S`` seconds before the time
    cursor (it follows the newest data, so a finished recording opens at its end); slower
    series (errors, biases, 3-sigma) span the whole recording. Every node's tab ends with its
    status document (state, facts, counters, warnings: wrapped text) and its log. The overview
    is a grid of three columns: signal, error, Allan deviation on top; track, accel (or
    spectrum), status below.
    """
    import rerun as rr
    import rerun.blueprint as rrb

    from imuflow.runtime.figure import VISUAL_BOUNDS

    def figure_view(**kw):
        return rrb.Spatial2DView(visual_bounds=rrb.VisualBounds2D(
            x_range=VISUAL_BOUNDS[0], y_range=VISUAL_BOUNDS[1]), **kw)

    kinds = {"timeseries": rrb.TimeSeriesView, "map": rrb.MapView, "spatial2d": rrb.Spatial2DView,
             "figure": figure_view, "document": rrb.TextDocumentView,
             "text": rrb.TextLogView, "tensor": rrb.TensorView, "barchart": rrb.BarChartView}
    titles = {"signal": "gyro x (rad/s), {w:g} s",
              "accel": "accel x (m/s²), {w:g} s",
              "map": "track on the map: truth green, GNSS orange, fused blue",
              "error": "position error and its 3σ bound (m)",
              "difference": "difference from the autopilot's estimate (m): horizontal red, "
                            "|down| blue, the filter's 3σ thin",
              "spectrum": "spectrogram"}

    def series_kw(window_s):
        if not window_s:
            return {"axis_x": rrb.TimeAxis(view_range=rrb.TimeRange(
                start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()))}
        start = rrb.TimeRangeBoundary.cursor_relative(seconds=-float(window_s))
        end = rrb.TimeRangeBoundary.cursor_relative(seconds=0.0)
        return {"axis_x": rrb.TimeAxis(view_range=rrb.TimeRange(start=start, end=end)),
                "time_ranges": [rrb.VisibleTimeRange("sensor_time", start=start, end=end)]}

    roles: dict[str, list] = {}
    tabs = []
    from imuflow.runtime.fleet import node_path

    for nid in pipe.order():
        n = pipe.nodes[nid]
        root = node_path(n.id)     # a fleet's uav1.lpf logs under /uav1/lpf
        views = []
        for v in n.manifest.rerun_views or []:
            if v.get("input") and v["input"] not in n.inputs:
                continue        # a view of what an unwired input would have brought
            kind = v.get("kind", "timeseries")
            cls = kinds.get(kind, rrb.TimeSeriesView)
            origin = f"/{root}/{v.get('origin', '')}".rstrip("/")
            window = v.get("window_s", WINDOW_S if v.get("role") in ("signal", "accel") else 0)
            extra = series_kw(window) if cls is rrb.TimeSeriesView else {}
            name = v.get("name", f"{n.id} {v.get('origin', '')}")
            if window and cls is rrb.TimeSeriesView:
                name += f", last {window:g} s"
            if not (kind == "document" and v.get("origin") == "status"):   # the tab has it below
                views.append(cls(origin=origin, name=name, **extra))
            if v.get("role"):
                roles.setdefault(v["role"], [kind, cls, []])[2].append((n.id, origin, name))
        status = rrb.Vertical(
            rrb.TextDocumentView(origin=f"/{root}/status", name=f"{n.id} status"),
            rrb.TextLogView(origin=f"/{root}/log", name=f"{n.id} log", **_log_columns(rrb)),
            row_shares=[3, 2])
        tabs.append(_node_tab(rrb, n.id, views, status))

    if "track" in roles:
        roles.pop("map", None)     # the local north/east plot needs no tiles; maps stay in tabs
    overview = []      # (role, view or container), one a cell
    for role in sorted(roles, key=lambda r: ROLE_ORDER.index(r) if r in ROLE_ORDER else len(ROLE_ORDER)):
        kind, cls, members = roles[role]
        contents = [f"+ {o}/**" for _, o, _ in members]
        name = titles.get(role, role).format(w=WINDOW_S)
        if role in ("signal", "accel") and cls is rrb.TimeSeriesView:
            overrides, legend = {}, []
            # grey for the raw source under the stages' colours; a lone signal in colour
            first = 0 if not pipe.nodes[members[0][0]].inputs and len(members) > 1 else 1
            for k, (nid, origin, _) in enumerate(members, start=first):
                color, cname = STAGE_COLORS[k % len(STAGE_COLORS)]
                overrides[origin] = rr.SeriesLines(
                    names=[f"{nid} x", f"{nid} y", f"{nid} z"], colors=[color] * 3,
                    widths=[1.0 if k == first == 0 else 1.6] * 3, visible_series=[True, False, False]).visualizer()
                legend.append(f"{nid} {cname}")
            # the legend in the title: Rerun's would list the hidden y and z too
            overview.append((role, rrb.TimeSeriesView(
                origin="/", contents=contents, name=f"{name}: " + ", ".join(legend),
                overrides=overrides, plot_legend=rrb.PlotLegend(visible=False),
                **series_kw(WINDOW_S))))
        elif cls is rrb.TimeSeriesView:
            overview.append((role, rrb.TimeSeriesView(
                origin="/", contents=contents, name=name, **series_kw(0),
                plot_legend=rrb.PlotLegend("LeftTop", visible=True))))
        elif role == "status":
            cells = [cls(origin=o, name=nm) for _, o, nm in members]
            cells.append(rrb.TextLogView(
                origin="/", contents=[f"+ /{node_path(nid)}/log" for nid in pipe.order()],
                name="status log (every node)", **_log_columns(rrb)))
            overview.append((role, rrb.Vertical(*cells, row_shares=[3] * len(members) + [2])))
        elif kind in SEPARATE:
            overview += [(role, cls(origin=o, name=nm)) for _, o, nm in members]
        else:
            overview.append((role, cls(origin="/", contents=contents, name=name)))
    if overview:
        if "status" not in roles:
            # every node's log entity (an entity filter takes ** only at its end)
            overview.append(("status", rrb.TextLogView(
                origin="/", contents=[f"+ /{node_path(nid)}/log" for nid in pipe.order()],
                name="status log (every node)", **_log_columns(rrb))))
        for spare in OPTIONAL:     # six cells stay readable on a laptop screen
            if len(overview) > MAX_CELLS:
                overview = [c for c in overview if c[0] != spare]
        tabs.insert(0, rrb.Grid(*[v for _, v in overview], grid_columns=3, name="overview"))
    return rrb.Blueprint(rrb.Tabs(*tabs),
                         rrb.TimePanel(state="collapsed", timeline="sensor_time", play_state="following"),
                         collapse_panels=True)


def _node_tab(rrb, name, views, status):
    """A node's tab: its figures and maps in a row on top (they need room: tick labels and a
    legend), its time series below, its status (wrapped text) and log in a column on the
    right, the height of the tab."""
    spatial = [v for v in views if not isinstance(v, rrb.TimeSeriesView)]
    series = [v for v in views if isinstance(v, rrb.TimeSeriesView)]
    rows = []
    if spatial:
        rows.append(spatial[0] if len(spatial) == 1 else rrb.Horizontal(*spatial) if len(spatial) == 2
                    else rrb.Grid(*spatial, grid_columns=2))
    if series:
        rows.append(rrb.Horizontal(*series) if len(series) <= 2 or (spatial and len(series) <= 3)
                    else rrb.Grid(*series, grid_columns=3 if len(series) > 4 else 2))
    if not rows:
        return rrb.Horizontal(status, name=name)
    main = rows[0] if len(rows) == 1 else rrb.Vertical(
        *rows, row_shares=[2, 1] if len(spatial) > 2 and len(series) <= 3 else [1, 1])
    return rrb.Horizontal(main, status, column_shares=[3, 1], name=name)


def _log_columns(rrb) -> dict:
    """Text log columns: time, level, message, then the entity (the message readable in a
    narrow view); nothing (Rerun's default) if this Rerun has no such (unstable) option."""
    try:
        col = rrb.components.TextLogColumn
        return {"columns": rrb.archetypes.TextLogColumns(
            text_log_columns=[col("loglevel"), col("body"), col("entitypath")])}
    except Exception:
        return {}


def write_blueprint(path: Path, pipe, run_id: str) -> None:
    """Save the default blueprint of ``pipe`` for recording ``run_id`` into ``path``."""
    import rerun as rr

    rec = rr.RecordingStream(f"imuflow-{pipe.name}", recording_id=run_id, send_properties=False)
    rec.save(str(path), default_blueprint=blueprint(pipe))
    rec.disconnect()

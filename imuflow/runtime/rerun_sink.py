"""Rerun sinks of a run: the per-node files, their merge, and the default blueprint.

Every node logs under ``/<node_id>/...`` on the timeline ``sensor_time`` into the run's one
recording id, each process saving its own ``.rrd`` (a process that dies keeps what it flushed).
At the end the runner merges the parts with ``rerun rrd merge`` into one file that opens in
``rerun`` and passes ``rerun rrd verify``.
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
ROLE_ORDER = ["signal", "error", "difference", "allan", "map", "accel", "spectrum"]


def blueprint(pipe):
    """The default layout: an overview tab, then one tab per node.

    A service's manifest may list ``rerun_views`` (``{kind: timeseries|map|spatial2d|text,
    origin: path, name: title, role: ROLE, input: NAME}``; with ``input`` only where the node
    has that input wired). Views with the same ``role`` from different
    nodes are overlaid in one overview view, in graph order: ``signal`` (raw, low-passed and
    de-noised gyro on one plot), ``map`` (truth, GNSS and fused track), ``error`` (position
    errors with their 3-sigma bounds), ``difference`` (the same from the autopilot's estimate,
    not an error), ``allan`` (Allan deviation), ``spectrum``.

    In the overview the overlaid signals (``signal``, ``accel``) get one colour per stage, named
    in the title, and show their x axis (y and z are in the legend, one click away; each
    node's own tab shows all three); time series span the whole recording; the time cursor
    follows the newest data, so a finished recording opens at its end (the map, the Allan
    deviation and the status log show their latest state). The overview is a grid of three
    columns: signal, error, Allan deviation on top; map, accel (or spectrum), status log below.
    """
    import rerun as rr
    import rerun.blueprint as rrb

    kinds = {"timeseries": rrb.TimeSeriesView, "map": rrb.MapView, "spatial2d": rrb.Spatial2DView,
             "text": rrb.TextLogView, "tensor": rrb.TensorView, "barchart": rrb.BarChartView}
    titles = {"signal": "gyro x (rad/s)", "accel": "accel x (m/s²)",
              "map": "track: truth green, GNSS orange, fused blue",
              "error": "error (m): horizontal red, |down| blue, 3σ thin",
              "difference": "difference from the autopilot's estimate (m): horizontal red, "
                            "|down| blue, the filter's 3σ thin",
              "allan": "Allan deviation (log-log)",
              "spectrum": "spectrogram"}
    whole = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                  end=rrb.TimeRangeBoundary.infinite()))
    roles: dict[str, list] = {}
    tabs = []
    for nid in pipe.order():
        n = pipe.nodes[nid]
        views = []
        for v in n.manifest.rerun_views or []:
            if v.get("input") and v["input"] not in n.inputs:
                continue        # a view of what an unwired input would have brought
            cls = kinds.get(v.get("kind", "timeseries"), rrb.TimeSeriesView)
            origin = f"/{n.id}/{v.get('origin', '')}".rstrip("/")
            extra = {"axis_x": whole} if cls is rrb.TimeSeriesView else {}
            views.append(cls(origin=origin, name=v.get("name", f"{n.id} {v.get('origin', '')}"), **extra))
            if v.get("role"):
                roles.setdefault(v["role"], [cls, []])[1].append((n.id, origin))
        if not views:
            views = [rrb.TimeSeriesView(origin=f"/{n.id}", name=n.id, axis_x=whole)]
        views.append(rrb.TextLogView(origin=f"/{n.id}/log", name=f"{n.id} log"))
        tabs.append(rrb.Grid(*views, name=n.id))

    overview = []
    for role in sorted(roles, key=lambda r: ROLE_ORDER.index(r) if r in ROLE_ORDER else len(ROLE_ORDER)):
        cls, members = roles[role]
        contents = [f"+ {o}/**" for _, o in members]
        name = titles.get(role, role)
        if role in ("signal", "accel") and cls is rrb.TimeSeriesView:
            overrides, legend = {}, []
            for k, (nid, origin) in enumerate(members):
                color, cname = STAGE_COLORS[k % len(STAGE_COLORS)]
                overrides[origin] = rr.SeriesLines(
                    names=[f"{nid} x", f"{nid} y", f"{nid} z"], colors=[color] * 3,
                    widths=[1.0 if k == 0 else 1.6] * 3, visible_series=[True, False, False]).visualizer()
                legend.append(f"{nid} {cname}")
            overview.append(rrb.TimeSeriesView(
                origin="/", contents=contents, name=f"{name}: " + ", ".join(legend),
                overrides=overrides, axis_x=whole, plot_legend=rrb.PlotLegend(visible=False)))
        elif cls is rrb.TimeSeriesView:
            overview.append(rrb.TimeSeriesView(
                origin="/", contents=contents, name=name, axis_x=whole,
                plot_legend=rrb.PlotLegend("LeftTop", visible=role != "error")))
        else:
            overview.append(cls(origin="/", contents=contents, name=name))
    if overview:
        # every node's log entity (an entity filter takes ** only at its end)
        log = rrb.TextLogView(origin="/", contents=[f"+ /{nid}/log" for nid in pipe.order()],
                              name="status log (every node)", **_log_columns(rrb))
        overview.append(log)
        tabs.insert(0, rrb.Grid(*overview, grid_columns=3, name="overview"))
    return rrb.Blueprint(rrb.Tabs(*tabs),
                         rrb.TimePanel(state="collapsed", timeline="sensor_time", play_state="following"),
                         collapse_panels=True)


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

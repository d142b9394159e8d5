"""Every tab of the Rerun recording, looked at as a user looks: rendered by a headless viewer
(scripts/screenshot.py, Mesa's software Vulkan) and checked from its pixels and from the
viewer's own state (no view reporting a problem, no blank view, no grey or single-colour error
screen). The default pipeline's recording, and a live MAVLink run in which the fusion cannot
align (a vehicle at rest, told to align on the GNSS course): its status panel says so on
screen.

The check itself is tested first on pictures whose verdict is known: a blank one, a grey
empty layout, one red error line, and the viewer's own picture of a recording whose blueprint
names entities that do not exist, all failing; a picture with coloured curves passing.
"""

from __future__ import annotations

import importlib.util
import io
import subprocess
import sys

import numpy as np
import pytest
import yaml

from conftest import REPO
from test_source_mavlink import free_udp_port

spec = importlib.util.spec_from_file_location("screenshot", REPO / "scripts" / "screenshot.py")
shot = importlib.util.module_from_spec(spec)
sys.modules["screenshot"] = shot          # its dataclasses look their module up
spec.loader.exec_module(shot)

VULKAN, WHY = shot.vulkan_available()
needs_vulkan = pytest.mark.skipif(not VULKAN, reason=WHY)


def png(img: np.ndarray) -> bytes:
    from PIL import Image

    b = io.BytesIO()
    Image.fromarray(img.astype(np.uint8)).save(b, format="PNG")
    return b.getvalue()


def canvas(h=300, w=400):
    return np.full((h, w, 3), 15, dtype=np.uint8)     # Rerun's dark background


def plot_picture():
    img = canvas()
    img[::30, :] = 60                                 # grey grid lines
    x = np.arange(400)
    for k, c in enumerate([(235, 75, 75), (75, 200, 95), (80, 140, 255)]):
        y = (150 + 60 * np.sin(x / 25.0 + k)).astype(int)
        for d in (-1, 0, 1):
            img[np.clip(y + d, 0, 299), x] = c
    return img


def test_check_passes_a_plot_and_fails_blank_grey_and_error_pictures():
    good = png(plot_picture())
    assert shot.check_pictures("t", good, [("plot", "TimeSeries", [], good)]).ok

    blank = png(canvas())
    chk = shot.check_pictures("t", blank, [("plot", "TimeSeries", [], blank)])
    assert not chk.ok and any("blank" in p for p in chk.problems)

    grey = canvas()
    grey[::30, :] = 60
    grey[:, ::40] = 60
    g = png(grey)
    chk = shot.check_pictures("t", g, [("plot", "TimeSeries", [], g)])
    assert not chk.ok and any("draws no data" in p for p in chk.problems)

    err = canvas()
    err[140:152, 40:360:2] = (220, 50, 50)            # one line of red error text
    e = png(err)
    chk = shot.check_pictures("t", e, [("view", "Spatial2D", [], e)])
    assert not chk.ok and any("distinct colour" in p for p in chk.problems)

    chk = shot.check_pictures("t", good, [("plot", "TimeSeries", ["error: no such entity"], good)])
    assert not chk.ok and any("viewer reports" in p for p in chk.problems)


def check_all(results, tabs):
    names = [chk.tab for _, chk in results]
    assert names[0] == "overview" and sorted(names) == sorted(tabs), names
    bad = {chk.tab: chk.problems for _, chk in results if not chk.ok}
    assert not bad, bad
    for path, _ in results:
        assert 20e3 < path.stat().st_size < 600e3, (path, path.stat().st_size)


@needs_vulkan
def test_check_fails_the_viewer_picture_of_views_of_nothing(tmp_path):
    """A recording whose blueprint's views name entities nobody logged: the viewer draws
    empty views, and the check says so."""
    import rerun as rr
    import rerun.blueprint as rrb

    rrd = tmp_path / "nothing.rrd"
    rec = rr.RecordingStream("imuflow-test-nothing", send_properties=False)
    rec.save(str(rrd), default_blueprint=rrb.Blueprint(rrb.Tabs(rrb.Grid(
        rrb.TimeSeriesView(origin="/nobody/gyro", name="gyro"),
        rrb.Spatial2DView(origin="/nobody/figure", name="figure"), name="empty"))))
    rec.set_time("sensor_time", duration=1.0)
    rec.log("/somebody/else", rr.Scalars(1.0))
    rec.disconnect()
    (_, chk), = shot.screenshot_tabs(rrd, tmp_path / "shots", settle_s=10)
    assert not chk.ok, chk
    assert any("blank" in p or "draws no data" in p or "colour" in p for p in chk.problems), chk.problems


@needs_vulkan
def test_every_tab_of_the_default_run_is_a_readable_figure(tmp_path):
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "imuflow", "run", str(REPO / "pipeline.yaml"),
                        "--out", str(run), "--quiet"], cwd=REPO, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    results = shot.screenshot_tabs(run / "pipeline.rrd", tmp_path / "shots", settle_s=15)
    nodes = [n["id"] for n in yaml.safe_load((REPO / "pipeline.yaml").read_text())["nodes"]]
    check_all(results, ["overview", *nodes, "record"])


def status_texts(rrd, entity):
    """Every text logged to ``entity`` (a TextDocument's or TextLog's) in a recording."""
    from rerun.chunk import RrdReader

    out = []
    for chunk in RrdReader(str(rrd)).stream().to_chunks():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith(":text"):
                for cell in batch.column(name).to_pylist():
                    out += [str(v) for v in (cell or [])]
    return out


def live_run(pipeline_run, scenario, align):
    """pipelines/mavlink-live.yaml over real UDP while the emulator flies ``scenario`` for 40 s
    of vehicle time (at 4x); the fusion aligning as ``align`` says. The Rerun recording and
    the pipeline's node ids."""
    pipe = yaml.safe_load((REPO / "pipelines" / "mavlink-live.yaml").read_text())
    port = free_udp_port()
    pipe["rerun"] = {"save": "run/pipeline.rrd"}
    pipe["record"] = {"path": "run/topics.mcap", "topics": ["**"]}
    nodes = {n["id"]: n for n in pipe["nodes"]}
    nodes["mav"]["params"]["url"] = f"udpin:127.0.0.1:{port}"
    nodes["ins"]["params"]["align"] = align
    run = pipeline_run(pipe)
    with run:
        run.wait_status("mav", lambda st: st.state == "running", what="the MAVLink source")
        emu = subprocess.run([sys.executable, "-m", "imuflow", "mavlink-emulate", "--udp-out",
                              f"127.0.0.1:{port}", "--scenario", scenario, "--duration", "40",
                              "--speed", "4"], capture_output=True, text=True, timeout=300)
        assert emu.returncode == 0, emu.stderr
        run.wait_status("ins", lambda st: st.counters.get("messages_in", 0) > 0, timeout=60,
                        what="the fusion receiving")
        run.proc.send_signal(2)   # SIGINT: stop the live source, drain
        code, out = run.wait()
    assert code == 0, out
    return run.run_dir / "pipeline.rrd", list(nodes)


@needs_vulkan
def test_every_tab_of_a_live_mavlink_run_is_a_readable_figure(pipeline_run, tmp_path):
    rrd, nodes = live_run(pipeline_run, "level", "auto")
    assert "**Alignment: ALIGNED" in status_texts(rrd, "/ins/status")[-1]
    results = shot.screenshot_tabs(rrd, tmp_path / "shots", settle_s=15, prefix="live-")
    check_all(results, ["overview", *nodes, "record"])


@needs_vulkan
def test_live_mavlink_run_without_alignment_says_so_on_screen(pipeline_run, tmp_path):
    """The emulator's vehicle at rest, the fusion told to align on the GNSS course: it never
    aligns. The fusion's status panel on the overview says NOT ALIGNED and why; the overview
    is no error screen; what stays empty is only what the navigation output would draw."""
    rrd, nodes = live_run(pipeline_run, "static", "gnss_velocity")
    last = status_texts(rrd, "/ins/status")[-1]
    assert "**Alignment: NOT ALIGNED**" in last and "GNSS speed" in last, last
    (_, chk), = shot.screenshot_tabs(rrd, tmp_path / "shots", settle_s=15, only=["overview"])
    status = [v for v in chk.views if v.startswith("fusion status")]
    assert status and chk.views[status[0]].ink > shot.MIN_INK, chk.views
    for p in chk.problems:
        assert "viewer reports" not in p and "distinct colour" not in p, chk.problems
        assert "error" in p, chk.problems      # only the position error has nothing to draw

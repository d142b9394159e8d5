"""Screenshots of a Rerun recording without a display (Mesa's software Vulkan), as a user sees it
on opening the file: the recording's default blueprint, after everything has loaded, one
picture per tab, each checked for being a readable figure rather than a blank or an error.

    .venv/bin/python scripts/screenshot.py RUN.rrd OUT_DIR [--size 1280x800] [--settle-s 20]
        [--tabs overview,ins] [--prefix NAME-] [--small]

writes OUT_DIR/<prefix><tab>.png for every tab of the blueprint (or those named) and prints,
per tab, what the check found; exits 1 if a tab failed it.

Why not `rerun --headless --screenshot-to OUT.png RUN.rrd` alone: with Rerun 0.41 that takes
the picture as soon as the first frame is drawn, before the recording has loaded, and every
view comes out empty (seen here with the default pipeline's 15 MB recording). So this starts
the same headless viewer (`--renderer vulkan --window-size ...`), opens the file through the
viewer's control API (`rerun.experimental.ViewerClient`), waits until nothing is loading,
makes each tab the active one in turn (`get_blueprint`/`set_blueprint` of the Tabs
container's `active_tab`), takes pictures once a second until two in a row are identical (the
rendering has settled), and saves the last.

The check (`check_tab`) is what a user would notice at a glance:

- the viewer's own state: every view of the tab is visible and reports no warning or error
  (an entity path that matches nothing, a visualizer that failed: `View.reports`);
- each view's own picture (`take_screenshot(view_id)`) has ink: at least `MIN_INK` of its
  pixels differ clearly from the view's background (blank or empty views have only their
  frame), and, for a view that draws data, at least `MIN_COLOURED` of them are coloured
  (saturation above 0.35; Rerun's grid lines, axes and text are grey, its error text is one
  red);
- the whole tab shows at least `MIN_HUES` distinct hues in quantity (the per-axis colours,
  the colour scales): a screen of one red error text or a grey empty layout has one or none
  (a tab of text views only, a recorder's status and log, needs ink, not colours).

`tests/test_screenshots.py` feeds the check a blank picture, a picture of a view whose entity
path matches nothing, and the viewer's picture of a recording whose blueprint names entities
that do not exist, and expects it to fail on each.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

MIN_INK = 0.004        # fraction of a view's pixels unlike its background
MIN_COLOURED = 0.0008  # fraction of a data view's pixels that are coloured (saturated)
MIN_HUES = 3           # distinct 30-degree hue bins, each with >= HUE_PIXELS pixels, per tab
HUE_PIXELS = 150
TEXT_VIEWS = ("TextLog", "TextDocument")


def rerun_cli() -> str:
    local = Path(sys.executable).parent / "rerun"
    return str(local) if local.exists() else "rerun"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def vulkan_available() -> tuple[bool, str]:
    """Whether a software (or any) Vulkan driver is installed: (ok, reason if not)."""
    icd_dirs = [Path("/usr/share/vulkan/icd.d"), Path("/etc/vulkan/icd.d")]
    icds = [p for d in icd_dirs if d.is_dir() for p in d.glob("*.json")]
    if os.environ.get("VK_ICD_FILENAMES") or icds:
        return True, ""
    return False, ("no Vulkan driver (no ICD in /usr/share/vulkan/icd.d): install Mesa's software "
                   "Vulkan, Debian package mesa-vulkan-drivers")


# ---------------------------------------------------------------------------------- the check

@dataclass
class PictureStats:
    """What a picture shows, in numbers (pixels of an RGB(A) PNG)."""

    pixels: int
    ink: float            # fraction of pixels unlike the background (the most common colour)
    coloured: float       # fraction of pixels with saturation > 0.35 and value > 0.25
    hues: list[int]       # 30-degree hue bins with >= HUE_PIXELS coloured pixels


def picture_stats(png: bytes) -> PictureStats:
    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)
    flat = img.reshape(-1, 3)
    n = len(flat)
    if n == 0:
        return PictureStats(0, 0.0, 0.0, [])
    codes = (flat[:, 0] >> 3) * 1024 + (flat[:, 1] >> 3) * 32 + (flat[:, 2] >> 3)
    bg_code = np.bincount(codes).argmax()
    bg = np.array([bg_code // 1024, (bg_code // 32) % 32, bg_code % 32]) * 8 + 4
    ink = float((np.abs(flat - bg).max(axis=1) > 24).mean())
    rgb = flat / 255.0
    mx, mn = rgb.max(axis=1), rgb.min(axis=1)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0.0)
    col = (sat > 0.35) & (mx > 0.25)
    # hue of the coloured pixels (HSV), in 12 bins of 30 degrees
    r, g, b = rgb[col].T
    c = (mx - mn)[col]
    h = np.where(mx[col] == r, ((g - b) / c) % 6, np.where(mx[col] == g, (b - r) / c + 2, (r - g) / c + 4))
    counts = np.bincount((h * 2).astype(int) % 12, minlength=12) if col.any() else np.zeros(12, int)
    return PictureStats(n, ink, float(col.mean()), [int(k) for k in np.nonzero(counts >= HUE_PIXELS)[0]])


@dataclass
class TabCheck:
    tab: str
    problems: list[str] = field(default_factory=list)
    views: dict = field(default_factory=dict)  # view name -> PictureStats
    hues: list[int] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def check_pictures(tab: str, whole: bytes, views: list[tuple[str, str, list[str], bytes]]) -> TabCheck:
    """Check one tab: ``whole`` its picture, ``views`` (name, view class, reports, picture)."""
    out = TabCheck(tab)
    if not views:
        out.problems.append("no view is shown")
    for name, cls, reports, png in views:
        for r in reports:
            out.problems.append(f"view {name!r}: the viewer reports {r}")
        st = picture_stats(png)
        out.views[name] = st
        if st.ink < MIN_INK:
            out.problems.append(f"view {name!r} is blank ({st.ink:.2%} of its pixels drawn, "
                                f"fewer than {MIN_INK:.1%})")
        elif cls not in TEXT_VIEWS and st.coloured < MIN_COLOURED:
            out.problems.append(f"view {name!r} draws no data ({st.coloured:.3%} of its pixels "
                                f"coloured, fewer than {MIN_COLOURED:.2%})")
    w = picture_stats(whole)
    out.hues = w.hues
    text_only = bool(views) and all(cls in TEXT_VIEWS for _, cls, _, _ in views)
    if not text_only and len(w.hues) < MIN_HUES:
        out.problems.append(f"the tab shows {len(w.hues)} distinct colour(s), fewer than {MIN_HUES}: "
                            "a blank, grey or single-colour (error text) screen")
    return out


# ---------------------------------------------------------------------------------- the viewer

class HeadlessViewer:
    """A headless Rerun viewer on a free port, driven by ``rerun.experimental.ViewerClient``."""

    def __init__(self, size: str = "1280x800"):
        self.size = size

    def __enter__(self):
        from rerun.experimental import ViewerClient

        port = free_port()
        self.proc = subprocess.Popen(
            [rerun_cli(), "--headless", "--renderer", "vulkan", "--window-size", self.size,
             "--port", str(port), "--hide-welcome-screen"], stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, start_new_session=True)
        client, deadline = None, time.monotonic() + 90
        while client is None:
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                client.get_state()
            except Exception:
                client = None
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    err = (self.proc.stderr.read().decode(errors="replace")[-2000:]
                           if self.proc.poll() is not None else "no answer within 90 s")
                    self.close()
                    raise RuntimeError("the headless viewer did not start: " + err)
                time.sleep(0.2)
        self.client = client
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(10)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def open(self, rrd: Path, timeout_s: float = 180.0) -> None:
        self.client.open(str(rrd.resolve()))
        deadline = time.monotonic() + timeout_s
        while self.client.get_state().loading:
            if time.monotonic() > deadline:
                raise RuntimeError(f"{rrd}: still loading after {timeout_s:.0f} s")
            time.sleep(0.2)

    def tabs(self) -> tuple[dict, str | None, dict[str, str]]:
        """The blueprint, the key of its Tabs container and {tab name: container key}."""
        deadline = time.monotonic() + 30
        while True:
            bp = self.client.get_blueprint().blueprint
            if any("ContainerBlueprint" in v for v in bp.values()) or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        containers = {k: v["ContainerBlueprint"] for k, v in bp.items() if "ContainerBlueprint" in v}
        for key, c in containers.items():
            if c.get("container_kind") == "Tabs":
                return bp, key, {containers.get(k, {}).get("display_name", k): k
                                 for k in _contents(c)}
        return bp, None, {"overview": ""}

    def show_tab(self, bp: dict, tabs_key: str | None, tab_key: str) -> None:
        if tabs_key is None:
            return
        bp = json.loads(json.dumps(bp))
        bp[tabs_key]["ContainerBlueprint"]["active_tab"] = tab_key
        self.client.set_blueprint(bp, of="recording")

    def settled_picture(self, settle_s: float, view_id: str | None = None) -> bytes:
        prev, png, t_end = None, b"", time.monotonic() + settle_s
        while time.monotonic() < t_end:
            time.sleep(1.0)
            png = self.client.take_screenshot(view_id)
            if png == prev:
                break
            prev = png
        return png

    def visible_views(self, container_key: str, bp: dict):
        """The views of the current state that are inside ``container_key`` (all if empty)."""
        inside: set[str] = set()

        def walk(key):
            c = bp.get(key, {}).get("ContainerBlueprint")
            if c is None:
                inside.add(key.rsplit("/", 1)[-1])
                return
            for k in _contents(c):
                walk(k)

        if container_key:
            walk(container_key)
        return [v for v in self.client.get_state().views
                if (not container_key or v.view_id in inside) and v.visible]


def small_png(png: bytes, colours: int = 256) -> bytes:
    """The picture with an adaptive palette of ``colours``: a quarter of the size, the same to
    the eye (plots are few colours on a flat background). Maximum coverage keeps a curve's
    colour that few pixels have (median cut, the default, turned a green curve grey here)."""
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB").quantize(
        colors=colours, method=Image.Quantize.MAXCOVERAGE, dither=Image.Dither.NONE)
    out = io.BytesIO()
    img.save(out, format="PNG", optimize=True)
    return out.getvalue()


def screenshot_tabs(rrd: Path, out_dir: Path, size: str = "1280x800", settle_s: float = 20.0,
                    only: list[str] | None = None, prefix: str = "",
                    small: bool = False) -> list[tuple[Path, TabCheck]]:
    """Render every tab of ``rrd`` (or those named in ``only``) into ``out_dir``; check each
    (on the picture as rendered; ``small`` writes it with a palette, :func:`small_png`)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    results = []
    with HeadlessViewer(size) as viewer:
        viewer.open(rrd)
        bp, tabs_key, tabs = viewer.tabs()
        missing = [t for t in only or [] if t not in tabs]
        if missing:
            raise SystemExit(f"{rrd}: no tab {', '.join(missing)} (tabs: {', '.join(tabs)})")
        for name, key in tabs.items():
            if only and name not in only:
                continue
            viewer.show_tab(bp, tabs_key, key)
            whole = viewer.settled_picture(settle_s)
            views = [(v.name, v.view_class, [f"{r.severity}: {r.summary}" for r in v.reports],
                      viewer.client.take_screenshot(v.view_id))
                     for v in viewer.visible_views(key, bp)]
            path = out_dir / f"{prefix}{file_name(name)}.png"
            path.write_bytes(small_png(whole) if small else whole)
            results.append((path, check_pictures(name, whole, views)))
    return results


def _contents(container: dict) -> list[str]:
    """A container's children (the viewer gives a single child as a string, not a list)."""
    c = container.get("contents", [])
    return [c] if isinstance(c, str) else list(c)


def file_name(tab: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in tab)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("out_dir", type=Path, help="directory for <prefix><tab>.png")
    ap.add_argument("--size", default="1280x800", help="window size in logical points (WxH)")
    ap.add_argument("--settle-s", type=float, default=20.0, help="longest wait for a picture to settle")
    ap.add_argument("--tabs", help="comma-separated tab names (default: every tab)")
    ap.add_argument("--prefix", default="", help="prefix of the file names")
    ap.add_argument("--small", action="store_true", help="write palette PNGs (about a third of the size)")
    a = ap.parse_args(argv)
    if not a.rrd.exists():
        raise SystemExit(f"{a.rrd}: no such recording")
    ok, why = vulkan_available()
    if not ok:
        raise SystemExit(why)
    failed = 0
    for path, chk in screenshot_tabs(a.rrd, a.out_dir, a.size, a.settle_s,
                                     a.tabs.split(",") if a.tabs else None, a.prefix, a.small):
        print(f"{path}: {path.stat().st_size / 1e3:.0f} kB, {len(chk.views)} views, "
              f"{len(chk.hues)} hues: {'ok' if chk.ok else 'FAILED'}")
        for p in chk.problems:
            print("   problem:", p)
        failed += not chk.ok
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()

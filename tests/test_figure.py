"""The 2D figure helper of the Rerun views (imuflow/runtime/figure.py): where data land on the
canvas (closed forms: a linear map, log10 for a log axis, y down), the ticks it labels, its
colour scale, and what it logs (read back from a recording with Rerun's own reader)."""

import math

import numpy as np
import pytest

from imuflow.runtime import figure as F


class Log:
    """Collects what a Figure logs, in place of ``rr.log``."""

    def __init__(self):
        self.entries = {}

    def log(self, path, value, static=False):
        self.entries[path] = value


def test_data_land_where_the_linear_and_log_maps_put_them_y_down_and_clipped():
    import rerun as rr

    fig = F.Figure(rr, "/f", (0.0, 50.0), (-120.0, 10.0), "f (Hz)", "gain (dB)", rec=Log())
    p = fig.xy([0.0, 25.0, 50.0, 80.0], [10.0, -55.0, -120.0, -500.0])
    np.testing.assert_allclose(p[:, 0], [0.0, F.W / 2, F.W, F.W])          # 80 Hz clipped to the frame
    np.testing.assert_allclose(p[:, 1], [0.0, F.H / 2, F.H, F.H])          # top is the high end
    fig = F.Figure(rr, "/a", (1e-2, 1e2), (1e-4, 1e-1), "tau", "adev", x_log=True, y_log=True, rec=Log())
    tau, dev = np.array([1e-2, 1.0, 1e2, 0.0]), np.array([1e-1, 10 ** -2.5, 1e-4, 1e-3])
    p = fig.xy(tau, dev)
    assert len(p) == 3                                                     # tau 0 has no log
    np.testing.assert_allclose(p[:, 0], F.W * (np.log10(tau[:3]) + 2) / 4)
    np.testing.assert_allclose(p[:, 1], F.H * (1 - (np.log10(dev[:3]) + 4) / 3))


@pytest.mark.parametrize("lo,hi", [(0.0, 50.0), (-120.0, 10.0), (0.013, 0.087), (-3e4, 1.2e5), (2.0, 2.0)])
def test_nice_ticks_are_round_evenly_spaced_and_inside_the_nice_range(lo, hi):
    a, b = F.nice_range(lo, hi)
    assert a <= lo and b >= hi and b > a
    t = F.nice_ticks(a, b)
    assert 3 <= len(t) <= 12 and t[0] >= a - 1e-9 and t[-1] <= b + 1e-9
    step = np.diff(t)
    np.testing.assert_allclose(step, step[0])
    mantissa = step[0] / 10 ** math.floor(math.log10(step[0]))
    assert min(abs(mantissa - m) for m in (1, 2, 2.5, 5, 10)) < 1e-9


def test_decade_range_encloses_the_positive_values():
    assert F.decade_range([3e-4, 0.02, -1.0, np.nan]) == (1e-4, 1e-1)
    assert F.decade_range([5.0]) == (1.0, 10.0)


def test_colour_scale_runs_from_its_first_to_its_last_anchor_and_clips():
    c = F.colour_map(np.array([-1.0, 0.0, 0.5, 1.0, 2.0, np.nan]))
    np.testing.assert_array_equal(c[0], F.CMAP[0]) and np.testing.assert_array_equal(c[1], F.CMAP[0])
    np.testing.assert_array_equal(c[2], F.CMAP[2])
    np.testing.assert_array_equal(c[3], F.CMAP[-1]) and np.testing.assert_array_equal(c[4], F.CMAP[-1])
    np.testing.assert_array_equal(c[5], F.CMAP[0])


def test_a_figure_logs_titled_axes_legend_lines_and_a_colour_bar(tmp_path):
    import rerun as rr
    from rerun.chunk import RrdReader

    path = tmp_path / "f.rrd"
    rec = rr.RecordingStream("imuflow-test-figure", send_properties=False)
    rec.save(str(path))
    fig = F.Figure(rr, "/f", (1e-2, 1e2), (1e-4, 1e-1), "cluster time τ (s)", "σ (rad/s)",
                   x_log=True, y_log=True, rec=rec)
    fig.axes(legend=[("x", F.AXIS_COLORS[0]), ("model", (235, 235, 235))])
    fig.lines("measured", [(np.geomspace(1e-2, 1e2, 20), np.geomspace(1e-1, 1e-4, 20))], [F.AXIS_COLORS[0]])
    fig.image("image", np.random.default_rng(1).random((8, 16)), 0.0, 1.0, "dB")
    rec.disconnect()
    texts = []
    entities = set()
    for chunk in RrdReader(str(path)).stream().to_chunks():
        entities.add(chunk.entity_path)
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith(":labels"):
                texts += [str(v) for cell in batch.column(name).to_pylist() for v in (cell or [])]
    assert {"/f/axes/grid", "/f/axes/frame", "/f/axes/labels", "/f/axes/legend", "/f/measured",
            "/f/image", "/f/colour_bar", "/f/colour_bar_labels"} <= entities, entities
    for label in ("cluster time τ (s)", "σ (rad/s)", "0.01", "100", "1e-4", "x", "model", "dB"):
        assert label in texts, (label, texts)


def test_a_track_is_drawn_at_one_scale_unless_that_squeezes_it_flat():
    import rerun as rr

    east, north = np.array([-150.0, 100.0]), np.array([-200.0, 250.0])
    xr, yr, stretch = F.track_ranges(east, north)
    assert stretch == 1.0
    assert (xr[1] - xr[0]) / F.W == pytest.approx((yr[1] - yr[0]) / F.H)     # metres per unit alike
    assert xr[0] <= east.min() and xr[1] >= east.max() and yr[0] <= north.min() and yr[1] >= north.max()
    fig = F.Figure(rr, "/t", xr, yr, "east (m)", "north (m)", rec=Log())
    p = fig.xy(east, north)
    # a 45-degree leg is drawn at 45 degrees (y down on the canvas)
    leg = fig.xy([0.0, 50.0], [0.0, 50.0])
    assert leg[1, 0] - leg[0, 0] == pytest.approx(leg[0, 1] - leg[1, 1])
    assert p.shape == (2, 2)
    # 90 km north with a 40 m excursion east: each axis its own range, the stretch stated
    xr, yr, stretch = F.track_ranges(np.array([0.0, 40.0]), np.array([0.0, 9e4]))
    assert stretch > 20 and "east magnified" in F.scale_note(stretch)
    assert xr[1] - xr[0] < 100 and yr[1] - yr[0] >= 9e4
    # a straight leg of 1 km wobbling by a centimetre: east spans the 20 m floor, not 1 cm
    xr, yr, stretch = F.track_ranges(np.array([0.0, 0.01]), np.array([0.0, 1000.0]))
    assert xr[1] - xr[0] >= 20.0 and stretch < 200

"""Navigation-error evaluation: errors, summaries and NEES against constructed cases."""

import math

import numpy as np
import pytest

from imuflow.ins import earth, evaluate
from imuflow.ins.attitude import quat_multiply, rotvec_to_quat
from imuflow.ins.strapdown import NavSolution
from imuflow.sim.trajectory import from_segments


def test_compare_and_summary_against_known_errors():
    tr = from_segments([{"kind": "straight", "duration_s": 10}], {"speed_mps": 20}, 10.0)
    rm, rn = earth.radii(tr.lat_rad)
    off = np.where(tr.t_s > 5, 10.0, 1.0)
    nav = NavSolution(tr.t_ns, tr.lat_rad + off / (rm + tr.alt_m), tr.lon_rad,
                      tr.alt_m - 2.0, tr.vel_ned + [0.1, 0, 0],
                      quat_multiply(rotvec_to_quat([0, 0, 0.01]), tr.quat))
    e = evaluate.compare(nav, tr)
    np.testing.assert_allclose(e.ned[:, 0], off, rtol=1e-9)
    np.testing.assert_allclose(e.ned[:, 2], 2.0, atol=1e-9)
    np.testing.assert_allclose(e.vel[:, 0], 0.1, atol=1e-12)
    np.testing.assert_allclose(e.att, np.tile([0, 0, 0.01], (len(tr), 1)), atol=1e-12)
    s = evaluate.summarize(e, outages=[(tr.t_ns[50], tr.t_ns[-1])])
    assert s["rms_horizontal_gnss_m"] == pytest.approx(1.0)
    assert s["outages"][0]["ned_m"][0] == pytest.approx(10.0)
    assert s["max_3d_m"] == pytest.approx(math.hypot(10, 2))
    text = evaluate.format_summary(s)
    assert "outage" in text and "3D 10.20 m" in text
    # a truth without heights (SIMSTATE): the text is horizontal only and says why, no "nan"
    flat = dict(s, rms_3d_gnss_m=math.nan, max_3d_m=math.nan,
                rms_ned_gnss_m=[*s["rms_ned_gnss_m"][:2], math.nan],
                outages=[dict(o, ned_m=[*o["ned_m"][:2], math.nan], d3_m=math.nan)
                         for o in s["outages"]],
                vertical="not compared: the truth has no height")
    text = evaluate.format_summary(flat)
    assert "nan" not in text and "3D" not in text, text
    assert "vertical not compared: the truth has no height" in text
    assert "horizontal 1.00 m (N/E" in text
    assert evaluate.outages_from_fixes([0, 10**9, 5 * 10**9, 6 * 10**9]) == [(10**9, 5 * 10**9)]


def test_nees_of_gaussian_samples_averages_to_its_dimension():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(6, 6))
    P = a @ a.T + 6 * np.eye(6)
    x = rng.multivariate_normal(np.zeros(6), P, 20000)
    assert evaluate.nees(x, P).mean() == pytest.approx(6.0, rel=0.02)
    lo, hi = evaluate.nees_bounds(6, 50)
    assert lo < 6 < hi and hi - lo < evaluate.nees_bounds(6, 10)[1] - evaluate.nees_bounds(6, 10)[0]


def _blocks(n, rng):
    cuts = np.sort(rng.choice(np.arange(1, n), size=12, replace=False))
    return np.split(np.arange(n), cuts)


@pytest.mark.parametrize("horizontal_only", [False, True])
def test_running_summary_of_blocks_equals_the_summary_of_all_rows(horizontal_only):
    """RunningSummary (bounded memory) against summarize() on the concatenated rows, with the
    outages of outage_intervals() and the NEES computed here: rows with NaN, a flagged run at
    the start (not an outage), outages across block edges, one running to the last row."""
    rng = np.random.default_rng(7)
    n = 3000
    t = np.arange(n, dtype=np.int64) * 100_000_000 + 5_000_000_000
    ned = rng.normal(0, 3, (n, 3))
    vel = rng.normal(0, 0.2, (n, 3))
    ned[rng.random(n) < 0.03] = np.nan
    ned[rng.random(n) < 0.05, 2] = np.nan          # rows without a height
    horizontal = np.hypot(ned[:, 0], ned[:, 1])
    err = evaluate.NavErrors(t, ned, horizontal, np.linalg.norm(ned, axis=1), vel,
                             np.zeros((n, 3)))
    std = np.abs(rng.normal(2, 0.5, (n, 15)))
    flags = np.zeros(n, bool)
    for a, b in ((0, 40), (700, 1012), (1500, 1502), (2100, 2500), (2950, 3000)):
        flags[a:b] = True
    cols = [0, 1] + ([] if horizontal_only else [2]) + [3, 4, 5]

    ref_err = err
    if horizontal_only:
        z = ned.copy()
        z[:, 2] = 0.0
        ref_err = evaluate.NavErrors(t, z, horizontal, horizontal, vel, err.att)
    e6 = np.column_stack([ref_err.ned, vel])
    nees = np.sum((e6[:, cols] / std[:, cols]) ** 2, axis=1)
    outages = evaluate.outage_intervals(t, flags)
    assert len(outages) == 4
    ref = evaluate.summarize(ref_err, outages, nees, settle_s=10.0)

    running = evaluate.RunningSummary(settle_s=10.0)
    for idx in _blocks(n, rng):
        running.add(evaluate.NavErrors(t[idx], ned[idx], horizontal[idx], err.d3[idx], vel[idx],
                                       err.att[idx]), std[idx], flags[idx])
    got = running.result(horizontal_only, cols)
    assert len(got["outages"]) == len(ref["outages"]) == 4
    for k in ("rms_horizontal_gnss_m", "rms_3d_gnss_m", "max_horizontal_m", "max_3d_m", "mean_nees"):
        assert got[k] == pytest.approx(ref[k], rel=1e-12), k
    np.testing.assert_allclose(got["rms_ned_gnss_m"], ref["rms_ned_gnss_m"], rtol=1e-12)
    for g, r in zip(got["outages"], ref["outages"]):
        assert g["start_s"] == pytest.approx(r["start_s"], abs=1e-9)
        assert g["end_s"] == pytest.approx(r["end_s"], abs=1e-9)
        np.testing.assert_allclose(g["ned_m"], r["ned_m"], rtol=0, atol=0)
        assert (g["horizontal_m"], g["d3_m"]) == (r["horizontal_m"], r["d3_m"])
